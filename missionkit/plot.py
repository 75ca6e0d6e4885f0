"""plan.png: the field, the working area, the virtual robot's path and each robot's path."""
from __future__ import annotations

import io

import numpy as np

from missionkit.planner.plan import FleetPlan
from missionkit.planner.trajectory import SEGMENT_KINDS


def _rings(ax, geom, **style) -> None:
    for part in getattr(geom, "geoms", [geom]):
        for ring in [part.exterior, *part.interiors]:
            x, y = np.asarray(ring.coords).T
            ax.plot(x, y, **style)


def _png(fig, dpi: int) -> bytes:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


_STYLE = {"pass": {}, "headland": {"alpha": 0.55}, "turn": {"color": "0.55"}, "connection": {"color": "0.55"},
          "transit": {"color": "tab:red", "ls": ":"}}


def _by_kind(ax, traj, colour: str, lw: float) -> None:
    """One robot's path, a line per run of one segment kind: passes and headland rounds in the
    robot's colour (rounds lighter), turns grey, transits red dotted."""
    seg = traj.segment
    cuts = np.flatnonzero(np.diff(seg.astype(int)) != 0) + 1
    for a, b in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(seg)]])):
        style = {"color": colour, "lw": lw, **_STYLE[SEGMENT_KINDS[int(seg[a])]]}
        ax.plot(traj.x[a : b + 1], traj.y[a : b + 1], **style)


def _draw(ax, plan: FleetPlan, zoom: bool) -> None:
    _rings(ax, plan.field.polygon, color="black", lw=1.2)
    _rings(ax, plan.mainland, color="tab:green", lw=0.8, ls="--")
    colours = [f"C{i % 10}" for i in range(plan.fleet.n)]
    for traj, colour in zip(plan.robots, colours):
        _by_kind(ax, traj, colour, 0.6 if zoom else 0.3)
    ax.plot(plan.virtual.x, plan.virtual.y, color="black", lw=0.8, ls="-." if zoom else "-")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _zoom_window(plan: FleetPlan) -> tuple[float, float, float, float]:
    """A square around the turns of the middle pass end, robots included."""
    turn = np.flatnonzero(plan.virtual.segment == 1)
    if len(turn) == 0:
        c = plan.virtual.xy()[len(plan.virtual.x) // 2]
        r = 2 * plan.fleet.n * plan.fleet.vehicle.working_width_m
        return c[0] - r, c[0] + r, c[1] - r, c[1] + r
    breaks = np.flatnonzero(np.diff(turn) > 1)
    groups = np.split(turn, breaks + 1)
    middle = groups[len(groups) // 2]
    pick = [g for g in groups[len(groups) // 2 - 1 : len(groups) // 2 + 2 : 2]] or [middle]
    idx = np.concatenate(pick)
    xs = np.concatenate([t.x[idx] for t in plan.robots])
    ys = np.concatenate([t.y[idx] for t in plan.robots])
    cx, cy = (xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2
    r = 0.5 * max(np.ptp(xs), np.ptp(ys)) + plan.headland_m
    return cx - r, cx + r, cy - r, cy + r


def plan_png(plan: FleetPlan, dpi: int = 120) -> bytes:
    """Render the plan as PNG bytes: the whole field, and a zoom on the headland at the first pass end."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (whole, zoom) = plt.subplots(1, 2, figsize=(13, 6.5))
    _draw(whole, plan, zoom=False)
    cells = f"{len(plan.cells)} cells" if len(plan.cells) > 1 else f"direction {plan.azimuth_deg:.1f}° from north"
    fig.suptitle(f"{plan.field.name}: {plan.fleet.n} robots, {plan.pass_count} passes, "
                 f"{plan.headland_rounds} headland rounds, {cells}")
    whole.set_title("passes, U-turns, headland rounds (lighter), mainland (dashed)", fontsize=9)
    _draw(zoom, plan, zoom=True)
    x0, x1, y0, y1 = _zoom_window(plan)
    zoom.set_xlim(x0, x1)
    zoom.set_ylim(y0, y1)
    zoom.set_title("robots working (colours), turns (grey), transits (red dots), virtual robot (dash-dot)",
                   fontsize=9)
    return _png(fig, dpi)


def drive_png(plan: FleetPlan, x: np.ndarray, y: np.ndarray, title: str, dpi: int = 120) -> bytes:
    """Planned against driven paths as PNG bytes: `x`, `y` are the driven positions (steps × robots, the
    plan's frame); the whole of what was driven, and a zoom on the turn where the robots strayed most."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (whole, zoom) = plt.subplots(1, 2, figsize=(13, 6.5))
    for ax in (whole, zoom):
        _rings(ax, plan.field.polygon, color="black", lw=1.0)
        for i, traj in enumerate(plan.robots):
            ax.plot(traj.x, traj.y, color="0.6", lw=0.8, ls="--")
            ax.plot(x[:, i], y[:, i], color=f"C{i % 10}", lw=0.9)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    pad = 3.0
    whole.set_xlim(np.nanmin(x) - pad, np.nanmax(x) + pad)
    whole.set_ylim(np.nanmin(y) - pad, np.nanmax(y) + pad)
    whole.set_title(title)
    k = len(x) // 2
    if len(plan.robots) and len(x):
        turn = [np.flatnonzero(t.segment == 1) for t in plan.robots]
        if len(turn[0]):
            mid = np.array([np.nanmean(x, axis=1), np.nanmean(y, axis=1)]).T
            tx, ty = plan.robots[len(plan.robots) // 2].x[turn[0]], plan.robots[len(plan.robots) // 2].y[turn[0]]
            near = np.hypot(mid[:, 0, None] - tx[None, ::20], mid[:, 1, None] - ty[None, ::20]).min(axis=1)
            k = int(np.argmin(near))
    cx, cy = float(np.nanmean(x[k])), float(np.nanmean(y[k]))
    r = 2.0 + 2.0 * plan.fleet.n
    zoom.set_xlim(cx - r, cx + r)
    zoom.set_ylim(cy - r, cy + r)
    zoom.set_title("a turn: planned (grey dashes), driven (colours)")
    return _png(fig, dpi)
