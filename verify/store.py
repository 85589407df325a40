"""An indirect orbit stored in the collocation solution format, so `verify` accepts it."""
from __future__ import annotations

import numpy as np

from transcription.mesh import OrbitGrid, PhaseMesh
from transcription.solution import OrbitSolution
from .flow import DenseOrbit
from .hamiltonian import HamiltonianSystem, N_X
from .shooting import Orbit


def orbit_to_solution(hs: HamiltonianSystem, orbit: Orbit, segments: int = 8, degree: int = 10,
                      stats: dict | None = None, config_text: str = "",
                      dense: DenseOrbit | None = None) -> OrbitSolution:
    """Sample an orbit onto an LGR grid: states at the state points, C_L and costates
    at the collocation points (C_L from the costates, H_CL = 0)."""
    P = len(orbit.thrust)
    grid = OrbitGrid(tuple(PhaseMesh.uniform(segments, degree) for _ in range(P)))
    dense = dense if dense is not None else DenseOrbit(hs, orbit)
    Y = dense(grid.ranges(orbit.durations))
    U = np.asarray(hs.control.map(grid.n)(Y)).reshape(1, -1)
    return OrbitSolution(
        earth=hs.model.earth, parameters=hs.model.params.as_dict(),
        thrust_levels=list(orbit.thrust_levels), thrust=np.asarray(orbit.thrust, float),
        durations=np.asarray(orbit.durations, float), meshes=list(grid.phases),
        X=Y[:N_X], U=U, lam=Y[N_X:], J=float(orbit.J), status="optimal",
        stats=dict(stats or {}, source="indirect shooting"), config_text=config_text,
        model=hs.model.identity())
