"""The points of a sweep, their stable ids and a warm-start tree that does not depend on timing.

Every point is warm-started from one earlier point of a fixed order (its nearest
neighbour, in the swept parameters scaled by their ranges, among the points closer to
the base run), or from the base run's own solution.  The tree is decided before anything
runs, so a serial run, a LocalCluster and a remote cluster start every point from the
same solution and give the same J, bit for bit; and a point runs as soon as its parent
has finished, so the branches of the tree run in parallel.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np

BASE = "base"


@dataclass
class PlannedPoint:
    id: str
    index: int              # position in the sweep config's order
    values: dict            # swept name -> value
    parent: str             # id of the point it is warm-started from, or BASE


def point_id(values: dict) -> str:
    """A stable id from the values (the same point keeps its folder across reruns)."""
    text = json.dumps({k: repr(float(v)) for k, v in sorted(values.items())}, sort_keys=True)
    return "p" + hashlib.sha1(text.encode()).hexdigest()[:10]


def _coordinates(points: list, names: list, base_values: dict) -> tuple:
    X = np.array([[p[n] for n in names] for p in points], float)
    base = np.array([base_values.get(n, np.nan) for n in names], float)
    base = np.where(np.isfinite(base), base, X[0])
    span = np.ptp(np.vstack([X, base]), axis=0)
    span[span == 0] = 1.0
    return X / span, base / span


def plan(points: list, names: list, base_values: dict) -> list:
    """The points in the order they may start, each with its warm-start parent."""
    X, base = _coordinates(points, names, base_values)
    ids = [point_id(p) for p in points]
    if len(set(ids)) != len(ids):
        raise ValueError("the sweep lists the same point twice")
    d_base = np.linalg.norm(X - base, axis=1)
    order = sorted(range(len(points)), key=lambda i: (round(float(d_base[i]), 12), i))
    out = []
    for k, i in enumerate(order):
        best, best_d = BASE, float(d_base[i])
        for j in order[:k]:
            d = float(np.linalg.norm(X[i] - X[j]))
            if d < best_d - 1e-12:
                best, best_d = ids[j], d
        out.append(PlannedPoint(ids[i], i, dict(points[i]), best))
    return out
