"""The upload's table (or JSON) and its progress bars on a terminal."""
from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from typing import Iterator

from missionkit.link.fleet import Progress, RobotResult


def results_table(results: list[RobotResult]) -> str:
    """robot, sysid, items, result, seconds, attempts, and the error of each failed robot."""
    rows = [("robot", "sysid", "items", "result", "seconds", "attempts")]
    rows += [(r.robot, str(r.sysid), str(r.items), r.result, f"{r.seconds:.1f}", str(r.attempts)) for r in results]
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) if i in (0, 3) else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))) for row in rows]
    lines += [f"{r.robot}: {r.error}" for r in results if r.error]
    return "\n".join(lines)


def print_results(results: list[RobotResult], as_json: bool = False) -> None:
    if as_json:
        print(json.dumps([r.as_dict() for r in results], indent=2))
    else:
        print(results_table(results))


@contextmanager
def progress_bars(robots: list[str], enabled: bool) -> Iterator[Progress | None]:
    """One rich progress bar per robot on a terminal; nothing otherwise."""
    if not enabled:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress as Bars, TextColumn

    bars = Bars(TextColumn("{task.fields[robot]:>6}"), TextColumn("{task.fields[phase]:<12}"), BarColumn(),
                MofNCompleteColumn(), transient=False, file=sys.stderr)
    tasks = {name: bars.add_task("", robot=name, phase="heartbeat", total=1) for name in robots}

    def update(robot: str, phase: str, done: int, total: int) -> None:
        bars.update(tasks[robot], phase=phase, completed=done, total=max(total, 1))

    with bars:
        yield update
