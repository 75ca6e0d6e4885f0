"""plan.png: the field, the working area, the virtual robot's path and each robot's path."""
from __future__ import annotations

import io

import numpy as np

from missionkit.planner.plan import FleetPlan


def _rings(ax, geom, **style) -> None:
    for part in getattr(geom, "geoms", [geom]):
        for ring in [part.exterior, *part.interiors]:
            x, y = np.asarray(ring.coords).T
            ax.plot(x, y, **style)


def _draw(ax, plan: FleetPlan, zoom: bool) -> None:
    _rings(ax, plan.field.polygon, color="black", lw=1.2)
    _rings(ax, plan.working_area, color="tab:green", lw=0.8, ls="--")
    colours = [f"C{i % 10}" for i in range(plan.fleet.n)]
    for traj, colour in zip(plan.robots, colours):
        ax.plot(traj.x, traj.y, color=colour, lw=0.6 if zoom else 0.3)
    ax.plot(plan.virtual.x, plan.virtual.y, color="black", lw=0.8, ls="-." if zoom else "-")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def plan_png(plan: FleetPlan, dpi: int = 120) -> bytes:
    """Render the plan as PNG bytes: the whole field, and a zoom on the headland at the first pass end."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (whole, zoom) = plt.subplots(1, 2, figsize=(13, 6.5))
    _draw(whole, plan, zoom=False)
    whole.set_title(
        f"{plan.field.name}: {plan.fleet.n} robots, {plan.passes.count} passes, "
        f"direction {plan.azimuth_deg:.1f}° from north"
    )
    _draw(zoom, plan, zoom=True)
    end = plan.virtual.xy()[1]
    span = 3 * (plan.passes.spacing_m + plan.headland_m)
    zoom.set_xlim(end[0] - span, end[0] + span)
    zoom.set_ylim(end[1] - span, end[1] + span)
    zoom.set_title("headland zoom: robots (colours), virtual robot (dash-dot)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()
