"""The boundary conditions of shooting, and the free-period value of H, for any problem.

For every (augmented) state there is one "x row" and one "lambda row", so
that for an all-periodic problem the rows are exactly y(s_p) - y(0):

    periodic          x_e - x_0               lam_e - lam_0
    shift c           x_e - x_0 - c           lam_e - lam_0
    free              lam_0                   lam_e           (transversality)
    initial v         x_0 - v                 lam_e
    initial+periodic  x_0 - v                 x_e - v
    design p_j        lam_p0 + s_p dmayer/dp  lam_pe          (p is constant: p' = 0)

The design rows come from stationarity of J = mayer + (1/s_p) int ell in p:
mayer_p + (1/s_p) int H_p ds = 0 with lam_p' = -H_p, so lam_p(0) = -s_p mayer_p
and lam_p(s_p) = 0.  Stationarity in s_p gives the free-period condition

    H = J - mayer - s_p dmayer/ds_p = Q/s_p - s_p dmayer/ds_p,

with Q the integral of the running cost (H = J without a Mayer term).
"""
from __future__ import annotations

import casadi as ca
import numpy as np


class BoundaryConditions:
    """Residual rows bc(y0, y_end, s_p) and their Jacobians, and the Mayer terms."""

    def __init__(self, hs):
        pr = hs.problem
        n = hs.n_x
        y0, ye, s = ca.SX.sym("y0", hs.n_y), ca.SX.sym("ye", hs.n_y), ca.SX.sym("s_p")
        x0, l0, xe, le = y0[:n], y0[n:], ye[:n], ye[n:]
        p = x0[pr.n_x:]
        mayer = ca.substitute(ca.substitute(pr.mayer, pr.p, p), pr.period_symbol, s)
        x_rows, l_rows = [], []
        for i, name in enumerate(pr.state_names):
            bc = pr.boundary[name]
            rows = {"periodic": (xe[i] - x0[i], le[i] - l0[i]),
                    "shift": (xe[i] - x0[i] - bc.shift, le[i] - l0[i]),
                    "free": (l0[i], le[i]),
                    "initial": (x0[i] - bc.initial, le[i]),
                    "initial_periodic": (x0[i] - bc.initial, xe[i] - bc.initial)}[bc.kind]
            x_rows.append(rows[0])
            l_rows.append(rows[1])
        for j in range(pr.n_p):
            k = pr.n_x + j
            x_rows.append(l0[k] + s * ca.jacobian(mayer, p[j]))
            l_rows.append(le[k])
        r = ca.vertcat(*x_rows, *l_rows)
        self.residual = ca.Function("bc", [y0, ye, s], [r, ca.jacobian(r, y0), ca.jacobian(r, ye),
                                                         ca.jacobian(r, s)])
        psi = s * ca.jacobian(mayer, s)
        self.mayer_terms = ca.Function("mayer_terms", [y0, s], [mayer, ca.jacobian(mayer, y0),
                                                                ca.jacobian(mayer, s), psi,
                                                                ca.jacobian(psi, y0),
                                                                ca.jacobian(psi, s)])
        self.n_rows = hs.n_y
        self.all_periodic = pr.n_p == 0 and all(b.kind == "periodic" for b in pr.boundary.values())
        self.fixes_phase = any(b.fixes_start for b in pr.boundary.values())

    def evaluate(self, y0, ye, s_p):
        """(r, dr/dy0, dr/dy_end, dr/ds_p) as numpy arrays."""
        r, a, b, c = self.residual(y0, ye, s_p)
        return (np.asarray(r).ravel(), np.asarray(a), np.asarray(b), np.asarray(c).ravel())

    def mayer(self, y0, s_p) -> dict:
        """mayer, its gradients, psi = s_p dmayer/ds_p and psi's gradients."""
        vals = self.mayer_terms(y0, s_p)
        return {"phi": float(vals[0]), "phi_y": np.asarray(vals[1]).ravel(), "phi_s": float(vals[2]),
                "psi": float(vals[3]), "psi_y": np.asarray(vals[4]).ravel(), "psi_s": float(vals[5])}

    def max_residual(self, y0, ye, s_p) -> float:
        return float(np.max(np.abs(self.evaluate(y0, ye, s_p)[0])))


def boundary_conditions(hs) -> BoundaryConditions:
    """The (cached) boundary conditions of a Hamiltonian system."""
    bc = getattr(hs, "_boundary", None)
    if bc is None:
        bc = hs._boundary = BoundaryConditions(hs)
    return bc
