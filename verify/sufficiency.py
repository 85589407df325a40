"""The second-order sufficiency tests of Sec. II and the verdict.

Conditions (Sec. II of the paper):
  (i)   first-order conditions (5)-(7) hold and H_{C_L C_L} > 0;
  (ii)  a real, bounded, periodic, symmetric solution P of the Riccati
        equation exists;
  (iii) no monodromy eigenvalue is on the unit circle except the coupled
        unity pair (d r_p / dH != 0);
  (iv)  the eigenvalues off the unit circle are distinct;
  (v)   J_{r_i r_i} > 0 at every switch (Eq. 47/51).

All pass: locally_minimizing.  A failed necessary condition (Pontryagin's
switching law, transversality H = J, the Legendre-Clebsch condition
H_uu >= 0, J_riri < 0 along a bounded periodic Riccati field, or a descent
direction of the direct second variation): not_minimizing.
Otherwise the sufficient test failed without a proof of the contrary:
inconclusive.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .flow import DenseOrbit
from .hamiltonian import HamiltonianSystem, N_X
from .monodromy import (flow_eigenvector_defect, monodromy_from_grid, spectrum,
                        symplectic_defect, transition_grid)
from .riccati import candidates, propagate_candidate
from .second_variation import direct_second_variation
from .shooting import Orbit, ShootingResult

# Tolerances of the tests, each with the reason for its size.
CLOSURE_TOL = 1e-10        # DOP853 at rtol 1e-13 reproduces y(r_p) to ~1e-12
H_TOL = 1e-10              # relative; H is conserved to the integration tolerance
CIRCLE_TOL = 1e-6          # simple eigenvalues are accurate to ~1e-10 here
DISTINCT_TOL = 1e-6


@dataclass
class OrbitCheck:
    """An independent re-integration of the converged orbit (state only)."""

    closure: float
    J: float
    H_variation: float
    switch_residual: float
    sign_consistent: bool
    missed_switches: list
    min_H_uu: float
    r: np.ndarray
    y: np.ndarray
    arc: np.ndarray
    violation: str = ""


def check_orbit(hs: HamiltonianSystem, orbit: Orbit, samples_per_arc: int = 400,
                dense: DenseOrbit | None = None) -> OrbitCheck:
    """Integrate the orbit again on its own (state only, DOP853, not the shooting's
    variational pass) and test closure, H and the switching law along it."""
    dense = dense if dense is not None else DenseOrbit(hs, orbit)
    P = len(orbit.thrust)
    y = orbit.y0
    r0, Q = 0.0, 0.0
    rs, ys, arcs, Hs, Huu = [], [], [], [], []
    missed, sign_ok, sw, violation = [], True, [], ""
    T_hi = float(np.max(orbit.thrust))
    for k in range(P):
        L = orbit.durations[k]
        t = np.linspace(0.0, L, samples_per_arc)
        Y = dense(r0 + t)
        Y[:, -1] = dense.ends[k]
        m = Y.shape[1]
        HT = np.asarray(hs.H_T.map(m)(Y)).ravel()
        inner = HT[1:-1]
        want_negative = orbit.thrust[k] == T_hi and P > 1
        bad = inner > 0 if want_negative else inner < 0
        if P > 1 and np.any(bad):
            sign_ok = False
            missed += [float(r0 + t[1 + j]) for j in np.nonzero(np.diff(np.sign(inner)))[0]]
            i = int(np.argmax(np.abs(np.where(bad, inner, 0.0))))
            violation = (f"H_T = {inner[i]:+.2e} inside arc {k}, at {(i + 1) / (m - 1):.3f} "
                         f"of its length")
        Hs += list(np.asarray(hs.H.map(m)(Y, orbit.thrust[k])).ravel())
        Huu += list(np.asarray(hs.H_uu.map(m)(Y, orbit.thrust[k])).ravel())
        rs.append(r0 + t)
        ys.append(Y)
        arcs.append(np.full(t.size, k))
        Q += dense.costs[k]
        y = dense.ends[k]
        sw.append(abs(hs.switching(y)) * float(np.ptp(orbit.thrust)) if P > 1 else 0.0)
        r0 += L
    Hs = np.array(Hs)
    J = Q / orbit.period
    return OrbitCheck(
        closure=dense.continuity_defect, J=J,
        H_variation=float((Hs.max() - Hs.min()) / abs(J)),
        switch_residual=float(max(sw + [abs(hs.switching(orbit.y0)) * float(np.ptp(orbit.thrust))
                                         if P > 1 else 0.0])),
        sign_consistent=sign_ok, missed_switches=missed, min_H_uu=float(np.min(Huu)),
        r=np.concatenate(rs), y=np.hstack(ys), arc=np.concatenate(arcs), violation=violation)


def period_sensitivity(shot: ShootingResult) -> float:
    """d r_p / dH along the family of orbits, from the fixed-H shooting Jacobian.

    Differentiating R(w(H), H) = 0 with dR/dH_target = -e_H gives
    Jac dw/dH = e_H, solved in the least-squares sense like the shooting.
    """
    Jac = shot.fixed_H_jacobian()
    rhs = np.zeros(Jac.shape[0])
    rhs[shot.H_row] = 1.0
    dw = np.linalg.lstsq(Jac, rhs, rcond=None)[0]
    return float(np.sum(dw[-len(shot.orbit.thrust):]))


def switch_curvature(hs: HamiltonianSystem, y: np.ndarray, T_before: float, T_after: float,
                     P_after: np.ndarray) -> dict:
    """J_{r_i r_i} of Eq. (47) and, independently, of Eq. (51), at one switch.

    Eq. (47): Delta_T {[H_Tx + H_Tlam P+](f- - f+) + H_Ty ydot+},  Delta_T = T- - T+.
    Eq. (51): [lam(f_x- - f_x+) + L_x- - L_x+] f- + (f- - f+)^T P+ (f- - f+)
              - (f- - f+)^T [lam f_x+ + L_x+]^T.
    """
    dT = T_before - T_after
    g = hs.switching_gradient(y)
    H_Tx, H_Tl = g[:N_X], g[N_X:]
    f_m = np.asarray(hs.f(y, T_before)).ravel()
    f_p = np.asarray(hs.f(y, T_after)).ravel()
    df = f_m - f_p
    ydot_p = hs.dy(y, T_after)
    eq47 = dT * ((H_Tx + H_Tl @ P_after) @ df + g @ ydot_p)
    lam = y[N_X:]
    fx_m, fx_p = np.asarray(hs.f_x(y, T_before)), np.asarray(hs.f_x(y, T_after))
    Lx_m = np.asarray(hs.ell_x(y, T_before)).ravel()
    Lx_p = np.asarray(hs.ell_x(y, T_after)).ravel()
    eq51 = ((lam @ (fx_m - fx_p) + Lx_m - Lx_p) @ f_m + df @ P_after @ df
            - df @ (lam @ fx_p + Lx_p))
    return {"eq47": float(eq47), "eq51": float(eq51)}


@dataclass
class Verification:
    """Everything `verify` found about one orbit (plain numbers, JSON-ready)."""

    converged: bool
    message: str
    orbit: Orbit
    report: dict = field(default_factory=dict)
    riccati: list = field(default_factory=list)
    transition: tuple | None = None
    dense: object = None          # the orbit's DenseOrbit, for reuse

    @property
    def verdict(self) -> str:
        return self.report.get("verdict", "inconclusive")

    @property
    def reason(self) -> str:
        return self.report.get("reason", "")

    def to_dict(self) -> dict:
        """The report: plain numbers, lists and strings (what verification.json holds)."""
        return self.report


def verify_orbit(hs: HamiltonianSystem, shot: ShootingResult, free_period: bool = True,
                 grid_points_per_arc: int = 200, direct_check: bool = True) -> Verification:
    """Run conditions (i)-(v) on a converged orbit and form the verdict.

    direct_check adds the direct second-variation test (second_variation.py):
    a descent direction found there proves the orbit is not a minimum, and it
    must agree with a locally_minimizing verdict.
    """
    orbit = shot.orbit
    P = len(orbit.thrust)
    dense = DenseOrbit(hs, orbit)
    check = check_orbit(hs, orbit, dense=dense)
    r_grid, Phi_grid, arc_grid, Phi_end, y_starts = transition_grid(hs, orbit, grid_points_per_arc)
    mono = monodromy_from_grid(hs, orbit, Phi_grid, arc_grid, Phi_end, y_starts)
    spec = spectrum(mono.Phi)
    sym = symplectic_defect(mono.Phi, hs.K)
    flow_def = flow_eigenvector_defect(mono)
    drp_dH = period_sensitivity(shot)

    cands = candidates(mono.Phi, spec.others, mono.flow[:, None])
    for c in cands:
        propagate_candidate(c, Phi_grid, r_grid, arc_grid, Phi_end)
    good = [c for c in cands if c.real and c.symmetric and c.bounded]
    real_sym = [c for c in cands if c.real and c.symmetric]
    chosen = max(good, key=lambda c: c.min_graph_sigma) if good else (
        max(real_sym, key=lambda c: c.min_graph_sigma) if real_sym else None)

    # J_riri at each switch, with P(r_i^+) from a candidate's P(0).
    last_of_arc = [int(np.nonzero(arc_grid == k)[0][-1]) for k in range(P)]

    def curvatures(cand):
        out = []
        n = N_X
        for k in range(P):
            Phi_plus = Phi_grid[last_of_arc[k] + 1] if k < P - 1 else Phi_end
            X1 = Phi_plus[:n, :n] + Phi_plus[:n, n:] @ cand.P0
            X2 = Phi_plus[n:, :n] + Phi_plus[n:, n:] @ cand.P0
            P_plus = X2 @ np.linalg.inv(X1)
            val = switch_curvature(hs, mono.y_starts[k + 1], orbit.thrust[k],
                                   orbit.thrust[(k + 1) % P], P_plus)
            out.append({"switch": k, "range": float(np.sum(orbit.durations[:k + 1])),
                        "from": orbit.thrust_levels[k], "to": orbit.thrust_levels[(k + 1) % P],
                        "J_riri": val["eq47"], "J_riri_eq51": val["eq51"]})
        return out

    curv = curvatures(chosen) if (P > 1 and chosen is not None) else []
    curv_by_candidate = [{"candidate": c.describe(), "bounded": c.bounded,
                          "J_riri": [v["J_riri"] for v in curvatures(c)]}
                         for c in real_sym] if P > 1 else []

    H_minus_J = orbit.H - check.J
    first_order_checks = {
        "closure": check.closure,
        "switch_residual": check.switch_residual,
        "H_minus_J": H_minus_J if free_period else None,
        "H_variation": check.H_variation,
        "switching_law_holds": check.sign_consistent,
        "missed_switches": check.missed_switches,
    }
    first_order_pass = bool(shot.success and check.closure <= CLOSURE_TOL
                            and check.switch_residual <= CLOSURE_TOL
                            and check.H_variation <= H_TOL
                            and (not free_period or abs(H_minus_J) <= H_TOL * abs(check.J))
                            and check.sign_consistent)
    lc_pass = check.min_H_uu > 0
    coupled = np.isfinite(drp_dH) and abs(drp_dH) > 1e-8
    circle_pass = bool(spec.min_distance_to_circle > CIRCLE_TOL and coupled)
    distinct_pass = bool(spec.min_separation > DISTINCT_TOL)
    riccati_pass = bool(good)
    curvature_pass = bool(P == 1 or (curv and all(c["J_riri"] > 0 for c in curv)))

    conditions = {
        "first_order": dict(first_order_checks, **{"pass": first_order_pass}),
        "legendre_clebsch": {"pass": bool(lc_pass), "min_H_CL_CL": check.min_H_uu},
        "riccati": {
            "pass": riccati_pass,
            "chosen": chosen.describe() if chosen else None,
            "min_sigma_X1": chosen.min_sigma_X1 if chosen else None,
            "min_graph_sigma": chosen.min_graph_sigma if chosen else None,
            "det_sign_changes": chosen.det_sign_changes if chosen else None,
            "max_norm_P": chosen.max_norm_P if chosen else None,
            "symmetry_defect": chosen.symmetry_defect if chosen else None,
            "residual_eq16": chosen.residual if chosen else None,
            "periodicity_defect": chosen.periodicity_defect if chosen else None,
            "candidates_tried": len(cands),
        },
        "eigenvalues_off_unit_circle": {
            "pass": circle_pass,
            "min_distance_to_unit_circle": spec.min_distance_to_circle,
            "unity_pair_deviation": spec.unity_deviation,
            "d_period_d_H": drp_dH,
        },
        "eigenvalues_distinct": {"pass": distinct_pass, "min_separation": spec.min_separation},
        "switch_curvature": {"pass": curvature_pass,
                             "values": [c["J_riri"] for c in curv],
                             "with_bounded_P": riccati_pass},
    }

    direct = direct_second_variation(hs, orbit, fixed_period=not free_period, dense=dense) \
        if direct_check else None
    necessary_failures = []
    if not check.sign_consistent:
        necessary_failures.append("the switching function changes sign inside an arc (Pontryagin)")
    if free_period and abs(H_minus_J) > 1e-6 * abs(check.J):
        necessary_failures.append(f"transversality H = J fails (H - J = {H_minus_J:.3e})")
    if check.min_H_uu < 0:
        necessary_failures.append(f"Legendre-Clebsch fails (min H_CLCL = {check.min_H_uu:.3e} < 0)")
    if riccati_pass and not curvature_pass:
        necessary_failures.append("J_riri < 0 along a bounded periodic Riccati solution")
    if direct is not None and direct["negative"]:
        necessary_failures.append(
            "the direct second variation has a descent direction (scaled eigenvalue "
            f"{direct['lowest_scaled_eigenvalue'][-1]:.3e}, converged on two meshes)")
    failed = [k for k, v in conditions.items() if not v["pass"]]
    if not shot.success:
        verdict, reason = "inconclusive", f"shooting did not converge: {shot.message}"
    elif necessary_failures:
        verdict, reason = "not_minimizing", "; ".join(necessary_failures)
    elif not failed and direct is not None and not direct["positive"]:
        verdict, reason = "inconclusive", ("conditions (i)-(v) hold but the direct reduced Hessian "
                                           "is not positive definite")
    elif not failed:
        verdict, reason = "locally_minimizing", "conditions (i)-(v) hold" + (
            "; the direct reduced Hessian is positive definite" if direct is not None else "")
    else:
        verdict, reason = "inconclusive", "sufficient condition(s) fail: " + ", ".join(failed)
        if direct is not None and direct["positive"]:
            reason += ("; the direct reduced Hessian is positive definite on both meshes, which "
                       "supports but does not prove a minimum")

    report = {
        "converged": bool(shot.success),
        "message": shot.message,
        "shooting_iterations": shot.iterations,
        "shooting_history": shot.history,
        "closure": check.closure,
        "switch_residual": check.switch_residual,
        "H_minus_J": H_minus_J,
        "H": orbit.H,
        "J": check.J,
        "J_shooting": orbit.J,
        "period": orbit.period,
        "switch_ranges": [float(v) for v in np.cumsum(orbit.durations)[:-1]],
        "arc_lengths": [float(v) for v in orbit.durations],
        "thrust_sequence": list(orbit.thrust_levels),
        "y0": [float(v) for v in orbit.y0],
        "symplectic_defect": sym,
        # Relative to |Phi|^2: the absolute defect grows with the monodromy of unstable orbits.
        "symplectic_defect_relative": sym / max(1.0, float(np.linalg.norm(mono.Phi, 2)) ** 2),
        "flow_eigenvector_defect": flow_def,
        "eigenvalues": [[float(z.real), float(z.imag)] for z in spec.eigenvalues],
        "unity_pair": [[float(z.real), float(z.imag)] for z in spec.unity_pair],
        "reciprocal_defect": spec.reciprocal_defect,
        "d_period_d_H": drp_dH,
        "conditions": conditions,
        "switch_curvature": curv,
        "switch_curvature_by_candidate": curv_by_candidate,
        "direct_second_variation": direct,
        "riccati_candidates": [
            {"eigenvalues": c.describe(), "real": c.real, "graph": c.P0 is not None,
             "symmetry_defect": c.symmetry_defect if c.P0 is not None else None,
             "residual_eq16": c.residual if c.P0 is not None else None,
             "bounded": c.bounded, "min_graph_sigma": c.min_graph_sigma if c.P0 is not None else None,
             "det_sign_changes": c.det_sign_changes}
            for c in cands],
        "verdict": verdict,
        "reason": reason,
    }
    return Verification(bool(shot.success), shot.message, orbit, report, cands,
                        (r_grid, Phi_grid, arc_grid, Phi_end), dense)
