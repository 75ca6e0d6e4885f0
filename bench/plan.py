"""Benchmark: median wall time of missionkit.plan() on F1-F6 with the paper's fleets and on
synthetic rectangles of 1, 10 and 100 ha, with the number of trajectory samples.

Run: python bench/plan.py [--runs N]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from pyproj import Transformer
from shapely.geometry import Polygon

import missionkit
from missionkit.field import field_from_lonlat

PAPER = [("F1", "paper-n4"), ("F2", "paper-n4"), ("F3", "paper-n8"), ("F4", "paper-n8"), ("F5", "paper-n3"), ("F6", "paper-n3")]


def rectangle_field(hectares: float, aspect: float = 2.5, azimuth: float = 17.0):
    """A rectangle of the given area near Montoldre, long side along `azimuth`."""
    width = np.sqrt(hectares * 1e4 / aspect)
    length = width * aspect
    a = np.radians(azimuth)
    u = np.array([np.sin(a), np.cos(a)]) * length / 2
    v = np.array([np.cos(a), -np.sin(a)]) * width / 2
    c = np.array([733200.0, 6582000.0])
    inv = Transformer.from_crs("EPSG:2154", "EPSG:4326", always_xy=True)
    pts = [inv.transform(*p) for p in (c - u - v, c + u - v, c + u + v, c - u + v)]
    return field_from_lonlat(Polygon(pts), name=f"rect-{hectares:g}ha", source="<bench>", crs="EPSG:2154")


def measure(field, fleet, runs: int) -> tuple[float, object]:
    result = missionkit.plan(field, fleet)
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        result = missionkit.plan(field, fleet)
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1000, result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args()
    cases = [(missionkit.load_field(f), missionkit.load_fleet(fl)) for f, fl in PAPER]
    cases += [(rectangle_field(ha), missionkit.load_fleet(fl)) for ha in (1, 10, 100) for fl in ("paper-n4", "paper-n8")]
    print(f"{'field':<12} {'n':>2} {'area ha':>8} {'passes':>6} {'turns':>5} {'samples':>8} {'median ms':>10} {'ms/pass':>8}")
    for field, fleet in cases:
        ms, p = measure(field, fleet, args.runs)
        print(f"{field.name:<12} {fleet.n:>2} {field.area_ha:>8.2f} {p.passes.count:>6} {len(p.layout.turns):>5} "
              f"{len(p.virtual.x):>8} {ms:>10.1f} {ms / p.passes.count:>8.2f}")


if __name__ == "__main__":
    main()
