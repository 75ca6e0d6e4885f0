"""What a drive records, one row per robot per control step, and the summary computed from those rows
alone, so that the summary can always be recomputed from the CSV files `--log` writes."""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from missionkit.drive.watch import pair_distances

COLUMNS = ("vehicle_time_s", "fleet_clock_s", "lat", "lon", "x_m", "y_m", "progress_m", "plan_time_s",
           "cross_track_m", "segment", "speed_m_s", "commanded_m_s", "mode", "formation_error_m")
TEXT_COLUMNS = ("segment", "mode")


class DriveLog:
    """Rows appended at every control step (`add`), kept per column as Python lists until read."""

    def __init__(self, names: Sequence[str]):
        self.names = tuple(names)
        self._rows: list[list[tuple]] = [[] for _ in names]

    def add(self, robot: int, row: tuple) -> None:
        if len(row) != len(COLUMNS):
            raise ValueError(f"a drive log row has {len(COLUMNS)} columns, got {len(row)}")
        self._rows[robot].append(row)

    @property
    def steps(self) -> int:
        return min((len(r) for r in self._rows), default=0)

    def column(self, name: str) -> np.ndarray:
        """One column for every robot: steps × robots (the steps all robots have)."""
        k = COLUMNS.index(name)
        n = self.steps
        values = [[row[k] for row in rows[:n]] for rows in self._rows]
        return np.array(values, dtype=object if name in TEXT_COLUMNS else float).T.reshape(n, len(self.names))

    def csv_text(self, robot: int) -> str:
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        w.writerow(COLUMNS)
        for row in self._rows[robot][: self.steps]:
            w.writerow([v if isinstance(v, str) else f"{v:.7f}" if k in (2, 3) else f"{v:.4f}"
                        for k, v in enumerate(row)])
        return out.getvalue()


def read_csv(text: str) -> dict[str, np.ndarray]:
    """A robot's CSV back as columns (floats, except `segment` and `mode`)."""
    rows = list(csv.DictReader(io.StringIO(text)))
    return {c: np.array([r[c] for r in rows], dtype=object if c in TEXT_COLUMNS else float) for c in COLUMNS}


@dataclass(frozen=True)
class Percentiles:
    p50: float
    p95: float
    max: float

    def as_dict(self) -> dict:
        return {"p50": round(self.p50, 3), "p95": round(self.p95, 3), "max": round(self.max, 3)}


def percentiles(values: np.ndarray) -> Percentiles:
    """p50, p95 and max of |values| (NaN dropped; zeros when none)."""
    v = np.abs(np.asarray(values, dtype=float))
    v = v[np.isfinite(v)]
    if v.size == 0:
        return Percentiles(0.0, 0.0, 0.0)
    return Percentiles(float(np.percentile(v, 50)), float(np.percentile(v, 95)), float(v.max()))


def summarise(names: Sequence[str], sysids: Sequence[int], completed: Sequence[bool],
              columns: dict[str, np.ndarray], planned_duration_s: float, result: str, reason: str | None,
              **extra) -> dict:
    """The drive's summary from its log columns (each steps × robots): cross-track per robot and per kind
    of segment, formation error, closest approach, how long it took against the plan."""
    xte = columns["cross_track_m"]
    seg = columns["segment"]
    x, y = columns["x_m"], columns["y_m"]
    robots = []
    for i, (name, sysid) in enumerate(zip(names, sysids)):
        robots.append({"name": name, "sysid": int(sysid), "completed": bool(completed[i]),
                       "cross_track_m": percentiles(xte[:, i]).as_dict(),
                       "progress_m": round(float(columns["progress_m"][-1, i]), 2) if len(xte) else 0.0})
    by_segment = {}
    for kind in sorted(set(seg.ravel().tolist())):
        by_segment[kind] = percentiles(xte[seg == kind]).as_dict()
    fe = columns["formation_error_m"]
    if len(x) and x.shape[1] > 1:
        seps = [float(np.min(pair_distances(x[k], y[k]))) for k in range(len(x))]
        min_sep = round(min(seps), 3)
    else:
        min_sep = None
    vt = columns["vehicle_time_s"]
    duration = float(np.nanmax(vt[-1] - vt[0])) if len(vt) else 0.0
    return {
        "result": result,
        "reason": reason,
        "robots": robots,
        "cross_track_m": by_segment,
        "formation_error_m": percentiles(fe).as_dict(),
        "min_separation_m": min_sep,
        "duration_s": round(duration, 2),
        "planned_duration_s": round(float(planned_duration_s), 2),
        **extra,
    }
