"""An indirect orbit stored in the collocation solution format, so `verify` accepts it."""
from __future__ import annotations

import numpy as np

from problems import identity
from core.mesh import OrbitGrid, PhaseMesh
from core.records import RunRecord
from core.solution import OrbitSolution
from .flow import DenseOrbit
from .hamiltonian import HamiltonianSystem
from .shooting import Orbit


def orbit_to_solution(hs: HamiltonianSystem, orbit: Orbit, segments: int = 8, degree: int = 10,
                      extra: dict | None = None, config_text: str = "",
                      dense: DenseOrbit | None = None) -> OrbitSolution:
    """Sample an orbit onto an LGR grid: states at the state points, controls (u* from the
    costates, H_u = 0) and costates at the collocation points."""
    pr = hs.problem
    P = len(orbit.level_values)
    grid = OrbitGrid(tuple(PhaseMesh.uniform(segments, degree) for _ in range(P)))
    dense = dense if dense is not None else DenseOrbit(hs, orbit)
    Y = dense(grid.ranges(orbit.durations))
    T = np.asarray(orbit.level_values, float)[grid.phase_index][None, :]
    U = np.asarray(hs.control.map(grid.n)(Y, T)).reshape(pr.n_u, grid.n)
    open_states = [i for i, n in enumerate(pr.state_names) if not pr.boundary[n].closes]
    n = hs.n_x
    return OrbitSolution(
        problem=identity(pr), levels=list(orbit.levels),
        level_values=np.asarray(orbit.level_values, float),
        durations=np.asarray(orbit.durations, float), meshes=list(grid.phases),
        X=Y[:pr.n_x], U=U, lam=Y[n:n + pr.n_x], J=float(orbit.J),
        X_end=np.asarray(dense.y_end[open_states], float),
        design={name: float(orbit.y0[pr.n_x + j]) for j, name in enumerate(pr.design_names)},
        status="optimal", record=RunRecord(source="indirect shooting", extra=dict(extra or {})),
        config_text=config_text)
