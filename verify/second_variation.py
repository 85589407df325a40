"""The direct second variation of an indirect orbit: the orbit sampled onto two LGR meshes
and the collocation NLP's reduced Hessian there (transcription/second_variation.py), an
independent test of the verdict.  A negative eigenvalue that persists, scaled by the number
of points, on both meshes is a descent direction: the orbit is not a local minimum."""
from __future__ import annotations

from transcription.second_variation import MESHES, sampled_second_variation, two_mesh_summary
from .flow import DenseOrbit
from .hamiltonian import HamiltonianSystem
from .shooting import Orbit, default_anchor
from .store import orbit_to_solution


def orbit_reduced_hessian(hs: HamiltonianSystem, orbit: Orbit, segments: int, degree: int,
                          fixed_period: bool = False, dense=None) -> dict:
    """The reduced Hessian of an indirect orbit sampled onto one LGR mesh.

    With fixed_period the NLP also holds sum(durations) = s_p; its multiplier
    is (H_free - H)/s_p, from stationarity in the phase durations.
    """
    sol = orbit_to_solution(hs, orbit, segments, degree, dense=dense)
    # A single-arc orbit with no fixed start slides along itself: that direction costs
    # nothing (a zero eigenvalue, not a test of optimality), so its phase is held as in
    # shooting.
    anchor = default_anchor(hs, orbit.y0, orbit.level_values)
    out = sampled_second_variation(hs.problem, sol, fixed_period, (orbit.J - orbit.H) / sol.period,
                                   anchor)
    out.update(segments=segments, degree=degree)
    return out


def direct_second_variation(hs: HamiltonianSystem, orbit: Orbit, meshes=MESHES,
                            fixed_period: bool = False, dense=None) -> dict:
    """The reduced-Hessian test of an indirect orbit on two meshes; negative only if both agree.

    Returns a dict with "negative" (a converged descent direction exists),
    "positive" (positive definite on both meshes) and the per-mesh figures.
    """
    dense = dense if dense is not None else DenseOrbit(hs, orbit)
    return two_mesh_summary([orbit_reduced_hessian(hs, orbit, s, d, fixed_period, dense) for s, d in meshes])
