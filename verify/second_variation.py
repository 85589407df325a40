"""An independent test of the second variation: the direct (collocation) reduced Hessian.

The verified orbit is sampled onto an LGR grid, with the NLP multipliers
from its costates (mu = -w lam / r_p), and the Hessian of the NLP Lagrangian
is projected onto the null space of the constraint Jacobian.  Its inertia
does not depend on the basis of the null space.  A negative eigenvalue is an
admissible direction (controls, initial state, arc lengths, period) along
which the cost decreases to second order: if it persists, scaled by the
number of points, on two meshes, the orbit is not a local minimum.  On the
flat-Earth optimum the reduced Hessian is positive definite, in agreement with
the indirect sufficiency test.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from transcription.nlp import PeriodicCollocationNLP
from .flow import DenseOrbit
from .hamiltonian import HamiltonianSystem
from .shooting import Orbit
from .store import orbit_to_solution

MESHES = ((5, 7), (10, 7))


def reduced_hessian(hs: HamiltonianSystem, orbit: Orbit, segments: int, degree: int,
                    fixed_period: bool = False, dense=None) -> dict:
    """Lowest eigenvalues of the reduced Hessian on one mesh, scaled by the grid size.

    With fixed_period the NLP also holds sum(durations) = r_p; its multiplier
    is (J - H)/r_p, from stationarity in the phase durations.
    """
    sol = orbit_to_solution(hs, orbit, segments, degree, dense=dense)
    grid = sol.grid
    bounds = {"period": (sol.period, sol.period)} if fixed_period else {}
    nlp = PeriodicCollocationNLP(hs.model, grid, sol.thrust, bounds, build_solver=False)
    lam_g = ca.MX.sym("lam_g", nlp.g.shape[0])
    L = nlp.f + ca.dot(lam_g, nlp.g)
    fun = ca.Function("second_order", [nlp.z, lam_g],
                      [ca.hessian(L, nlp.z)[0], ca.jacobian(nlp.g, nlp.z),
                       ca.gradient(nlp.f, nlp.z)])
    z = nlp.pack(sol.durations, sol.X, sol.U)
    mu = (-sol.lam * grid.weights[None, :] / sol.period).ravel(order="F")
    if fixed_period:
        mu = np.append(mu, (orbit.J - orbit.H) / sol.period)
    H, Jg, gf = (np.asarray(v) for v in fun(z, mu))
    kkt = float(np.max(np.abs(gf.ravel() + Jg.T @ mu)))
    _, sv, Vt = np.linalg.svd(Jg)
    rank = int(np.sum(sv > 1e-10 * sv[0]))
    Z = Vt[rank:].T
    ev = np.linalg.eigvalsh(Z.T @ H @ Z)
    return {"segments": segments, "degree": degree, "n_points": int(grid.n),
            "null_space_dimension": int(Z.shape[1]), "kkt_residual": kkt,
            "lowest_scaled": [float(v * grid.n) for v in ev[:3]],
            "negative_count": int(np.sum(ev < -1e-9 * np.max(np.abs(ev))))}


def direct_second_variation(hs: HamiltonianSystem, orbit: Orbit, meshes=MESHES,
                            fixed_period: bool = False, dense=None) -> dict:
    """The reduced-Hessian test on two meshes; negative only if both agree.

    Returns a dict with "negative" (a converged descent direction exists),
    "positive" (positive definite on both meshes) and the per-mesh figures.
    """
    dense = dense if dense is not None else DenseOrbit(hs, orbit)
    results = [reduced_hessian(hs, orbit, s, d, fixed_period, dense) for s, d in meshes]
    lows = [r["lowest_scaled"][0] for r in results]
    agree = abs(lows[0] - lows[1]) <= 0.2 * max(abs(lows[0]), abs(lows[1]))
    negative = all(v < 0 for v in lows) and agree
    positive = all(v > 0 for v in lows)
    return {"negative": bool(negative), "positive": bool(positive),
            "lowest_scaled_eigenvalue": lows, "meshes": results,
            "converged": bool(agree)}
