"""Direct (collocation) against indirect (shooting) results on the same orbit."""
from __future__ import annotations

import numpy as np

from core.solution import OrbitSolution
from .flow import DenseOrbit
from .hamiltonian import HamiltonianSystem
from .shooting import Orbit


def _relative(a: np.ndarray, ref: np.ndarray, floor=0.0) -> np.ndarray:
    """max |a - ref| per component, relative to the component's size (floored at 1e-6 of
    the largest component, so that a state that is ~0 all along does not divide by ~0, and
    at `floor`, per component, where every component may be ~0)."""
    size = np.max(np.abs(ref), axis=1)
    return np.max(np.abs(a - ref), axis=1) / np.maximum(
        np.maximum(size, 1e-6 * max(np.max(size), 1e-300)), floor)


def costate_scales(hs: HamiltonianSystem, sol: OrbitSolution, period: float) -> np.ndarray:
    """The size a costate has when J moves by its own scale: lam_i f_i has the units of the
    running cost, so lam_i ~ J_scale * period / (the state's scale).  A floor for comparing
    costates that are ~0 all along (an optimum with J = 0)."""
    scales = sol.record.scaling
    pr = hs.problem
    x_scale = np.array([scales.get(n, max(float(np.ptp(sol.X[i])), 1e-300))
                        for i, n in enumerate(pr.state_names)])
    return hs.J_scale * period / x_scale


def indirect_at(hs: HamiltonianSystem, orbit: Orbit, *r_queries: np.ndarray, dense=None) -> list:
    """y of the indirect orbit at ranges in [0, r_p]: one (6, q) array per query."""
    dense = dense if dense is not None else DenseOrbit(hs, orbit)
    return [dense(r) for r in r_queries]


def direct_vs_indirect(hs: HamiltonianSystem, sol: OrbitSolution, orbit: Orbit,
                       J_indirect: float, samples: int = 2000, dense=None) -> dict:
    """Relative differences of J, period, switch ranges, states and costates.

    States: the collocation polynomials against the indirect orbit on a
    uniform grid of the whole orbit, each component relative to its largest
    magnitude.  Costates: the multiplier estimates at the collocation points
    against the indirect costates at the same ranges, likewise.
    """
    period_i = orbit.period
    r = np.linspace(0.0, period_i, samples)
    # The direct grid is stretched arc by arc onto the indirect arc lengths, so
    # the comparison is not polluted by the ~1e-8 difference of the switches.
    def to_direct(rr):
        out = np.empty_like(rr)
        si = np.concatenate([[0.0], np.cumsum(orbit.durations)])
        sd = np.concatenate([[0.0], np.cumsum(sol.durations)])
        for k in range(len(orbit.durations)):
            m = (rr >= si[k]) & (rr <= si[k + 1])
            out[m] = sd[k] + (rr[m] - si[k]) * sol.durations[k] / orbit.durations[k]
        return out

    r_nodes_d = sol.grid.ranges(sol.durations)
    si = np.concatenate([[0.0], np.cumsum(orbit.durations)])
    sd = np.concatenate([[0.0], np.cumsum(sol.durations)])
    p = sol.grid.phase_index
    r_nodes_i = si[p] + (r_nodes_d - sd[p]) * orbit.durations[p] / sol.durations[p]
    Y, Yn = indirect_at(hs, orbit, r, r_nodes_i, dense=dense)
    from core.solution import orbit_end
    pr = hs.problem
    n_x, n = pr.n_x, hs.n_x
    Xd = sol.grid.interpolate(sol.X, sol.durations, to_direct(r), end=orbit_end(pr, sol))
    state_rel = _relative(Xd, Y[:n_x])
    costate_rel = _relative(sol.lam, Yn[n:n + n_x], costate_scales(hs, sol, period_i))

    sw_d = np.cumsum(sol.durations)[:-1]
    sw_i = np.cumsum(orbit.durations)[:-1]
    return {
        "J": float(abs(sol.J - J_indirect) / max(abs(J_indirect), hs.J_scale, 1e-300)),
        "period": float(abs(sol.period - period_i) / period_i),
        "switch_ranges": float(np.max(np.abs(sw_d - sw_i)) / period_i) if sw_i.size else 0.0,
        "arc_lengths": float(np.max(np.abs(sol.durations - orbit.durations) / orbit.durations)),
        "states": float(np.max(state_rel)),
        "states_by_component": {k: float(v) for k, v in zip(pr.state_names, state_rel)},
        "costates": float(np.max(costate_rel)),
        "costates_by_component": {f"lam_{k}": float(v) for k, v in zip(pr.state_names, costate_rel)},
    }
