"""The second-order sufficiency tests of Sec. II on a closed extremal.

Conditions (Sec. II of the paper):
  (i)   first-order conditions (5)-(7) hold and H_uu > 0 (Legendre-Clebsch);
  (ii)  a real, bounded, periodic, symmetric solution P of the Riccati
        equation exists;
  (iii) no monodromy eigenvalue is on the unit circle except the coupled
        unity pair (d s_p / dH != 0);
  (iv)  the eigenvalues off the unit circle are distinct;
  (v)   J_{r_i r_i} > 0 at every switch (Eq. 47/51).

(ii)-(v) are the paper's theory for a periodic orbit with smooth unconstrained
controls and bang-bang switches; for another problem (a boundary that is not
periodic or shifted, design parameters, a control law that depends on the
switched level) they are reported as not applicable, and the verdict rests on
what still holds (verdict.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.interrupt import check as check_interrupt
from core.records import VerificationReport
from .boundary import boundary_conditions
from .flow import DenseOrbit
from .hamiltonian import HamiltonianSystem
from .monodromy import (flow_eigenvector_defect, monodromy, monodromy_from_grid, spectrum,
                        symplectic_defect, transition_grid)
from .riccati import candidates, propagate_candidate
from .second_variation import direct_second_variation
from .shooting import Orbit, ShootingResult
from .verdict import verdict_of

# Tolerances of the tests, each with the reason for its size.
CLOSURE_TOL = 1e-10        # DOP853 at rtol 3e-14 reproduces y(r_p) to ~1e-12
H_TOL = 1e-10              # relative to H_scale; H is conserved to the integration tolerance
CIRCLE_TOL = 1e-6          # simple eigenvalues are accurate to ~1e-10 here
DISTINCT_TOL = 1e-6
SECOND_ORDER = ("riccati", "eigenvalues_off_unit_circle", "eigenvalues_distinct", "switch_curvature")


def indirect_applicability(hs: HamiltonianSystem) -> list:
    """Why conditions (ii)-(v) do not apply to this problem (empty when they do)."""
    pr, reasons = hs.problem, []
    if getattr(pr, "forced", False) and pr.switched:
        reasons.append(f"the problem is forced (by {pr.clock_name}) and switched: the jump "
                       "conditions of a non-autonomous switch are not implemented")
    other = [f"{n} ({b.kind})" for n, b in pr.boundary.items()
             if b.kind not in ("periodic", "shift") and n != getattr(pr, "clock_name", None)]
    kinds = {b.kind for b in pr.boundary.values()}
    why = {"initial_periodic": "a state pinned at s = 0 admits only variations with dx(0) = "
                               "dx(s_p) = 0",
           "initial": "a state fixed at s = 0 and free at s_p admits dx(0) = 0 and any dx(s_p)",
           "free": "a state free at both ends admits any dx(0), dx(s_p)"}
    if other:
        reasons.append("the periodic Riccati and monodromy tests need every state periodic or "
                       f"shifted; {', '.join(other)} is not ("
                       + "; ".join(why[k] for k in why if k in kinds)
                       + ", a second variation the paper's periodic theory does not cover)")
    if pr.n_p:
        reasons.append(f"design parameters ({', '.join(pr.design_names)}) are not covered by the "
                       "paper's periodic theory")
    if hs.control_depends_on_level:
        reasons.append("the control law depends on the switched level, so the switch conditions "
                       "are not H_T = 0")
    return reasons


@dataclass
class OrbitCheck:
    """An independent re-integration of the converged orbit (state only)."""

    closure: float
    J: float
    H_variation: float
    H_scale: float
    switch_residual: float
    sign_consistent: bool
    missed_switches: list
    min_H_uu: float
    r: np.ndarray
    y: np.ndarray
    arc: np.ndarray
    violation: str = ""


def _sign_law(hs, orbit, k, HT_inner):
    """Samples where the arc's level does not minimize H (affine in T): the highest level
    needs H_T <= 0, the lowest H_T >= 0."""
    values = orbit.level_values
    if len(values) < 2:
        return np.zeros(HT_inner.shape, dtype=bool)
    if values[k] == np.max(values):
        return HT_inner > 0
    if values[k] == np.min(values):
        return HT_inner < 0
    return np.zeros(HT_inner.shape, dtype=bool)


def _closure(hs, orbit, dense) -> float:
    """The continuity of the pieces and the boundary rows (y(s_p) - y(0) - shift for an orbit)."""
    if hs.problem.all_closed and hs.n_design == 0:
        return dense.continuity_defect
    internal = [np.max(np.abs(p["y_end"] - q["y_start"])) for p, q in zip(dense.pieces, dense.pieces[1:])]
    bc = boundary_conditions(hs).max_residual(orbit.y0, dense.y_end, orbit.period)
    return float(max(internal + [bc]))


def hamiltonian_terms(hs: HamiltonianSystem, Y: np.ndarray, T: float) -> float:
    """The largest |ell| + sum_i |lam_i f_i| over the samples: the size of what H is the sum
    of, against which its constancy and H = J are judged (J itself may be ~0)."""
    m, n = Y.shape[1], hs.n_x
    ell = np.abs(np.asarray(hs.ell.map(m)(Y, T)).ravel())
    f = np.asarray(hs.f.map(m)(Y, T)).reshape(n, m)
    return float(np.max(ell + np.sum(np.abs(Y[n:] * f), axis=0)))


def H_scale(hs: HamiltonianSystem, J: float, H: float, terms: float) -> float:
    """The size H and J are compared at: |J|, |H|, the terms of H, and the problem's own
    scale of J (the NLP's objective scale, hs.J_scale), whichever is largest."""
    return max(abs(J), abs(H), terms, getattr(hs, "J_scale", 0.0), 1e-300)


def check_orbit(hs: HamiltonianSystem, orbit: Orbit, samples_per_arc: int = 400,
                dense: DenseOrbit | None = None) -> OrbitCheck:
    """Integrate the orbit again on its own (state only, DOP853, not the shooting's
    variational pass) and test closure, H and the switching law along it."""
    dense = dense if dense is not None else DenseOrbit(hs, orbit)
    P = len(orbit.level_values)
    sw_scale = float(np.ptp(orbit.level_values)) if P > 1 else 0.0
    r0, Q = 0.0, 0.0
    rs, ys, arcs, Hs, Huu, missed, sw = [], [], [], [], [], [], []
    sign_ok, violation, terms = True, "", 0.0
    for k in range(P):
        L, T = orbit.durations[k], orbit.level_values[k]
        t = np.linspace(0.0, L, samples_per_arc)
        Y = dense(r0 + t)
        Y[:, -1] = dense.ends[k]
        m = Y.shape[1]
        inner = np.asarray(hs.H_T.map(m)(Y, T)).ravel()[1:-1]
        bad = _sign_law(hs, orbit, k, inner)
        if np.any(bad):
            sign_ok = False
            missed += [float(r0 + t[1 + j]) for j in np.nonzero(np.diff(np.sign(inner)))[0]]
            i = int(np.argmax(np.abs(np.where(bad, inner, 0.0))))
            violation = f"H_T = {inner[i]:+.2e} inside arc {k}, at {(i + 1) / (m - 1):.3f} of its length"
        Hs += list(np.asarray(hs.H.map(m)(Y, T)).ravel())
        terms = max(terms, hamiltonian_terms(hs, Y, T))
        Huu += list(hs.min_H_uu(Y, T))
        rs.append(r0 + t)
        ys.append(Y)
        arcs.append(np.full(t.size, k))
        Q += dense.costs[k]
        if orbit.level_values[(k + 1) % P] != T:         # a switch ends this arc
            sw.append(abs(hs.switching(dense.ends[k], T)) * sw_scale)
        r0 += L
    Hs = np.array(Hs)
    J = boundary_conditions(hs).mayer(orbit.y0, orbit.period)["phi"] + Q / orbit.period
    scale = H_scale(hs, J, orbit.H, terms)
    return OrbitCheck(
        closure=_closure(hs, orbit, dense), J=J,
        H_variation=float((Hs.max() - Hs.min()) / scale), H_scale=scale,
        switch_residual=float(max(sw, default=0.0)),
        sign_consistent=sign_ok, missed_switches=missed, min_H_uu=float(np.min(Huu)),
        r=np.concatenate(rs), y=np.hstack(ys), arc=np.concatenate(arcs), violation=violation)


def period_sensitivity(shot: ShootingResult) -> float:
    """d s_p / dH along the family of orbits, from the fixed-H shooting Jacobian.

    Differentiating R(w(H), H) = 0 with dR/dH_target = -e_H gives
    Jac dw/dH = e_H, solved in the least-squares sense like the shooting.
    """
    Jac = shot.fixed_H_jacobian()
    rhs = np.zeros(Jac.shape[0])
    rhs[shot.H_row] = 1.0
    dw = np.linalg.lstsq(Jac, rhs, rcond=None)[0]
    return float(np.sum(dw[-len(shot.orbit.level_values):]))


def switch_curvature(hs: HamiltonianSystem, y: np.ndarray, T_before: float, T_after: float,
                     P_after: np.ndarray) -> dict:
    """J_{r_i r_i} of Eq. (47) and, independently, of Eq. (51), at one switch.

    Eq. (47): Delta_T {[H_Tx + H_Tlam P+](f- - f+) + H_Ty ydot+},  Delta_T = T- - T+.
    Eq. (51): [lam(f_x- - f_x+) + L_x- - L_x+] f- + (f- - f+)^T P+ (f- - f+)
              - (f- - f+)^T [lam f_x+ + L_x+]^T.
    """
    n = hs.n_x
    dT = T_before - T_after
    g = hs.switching_gradient(y, T_before)
    H_Tx, H_Tl = g[:n], g[n:]
    f_m = np.asarray(hs.f(y, T_before)).ravel()
    f_p = np.asarray(hs.f(y, T_after)).ravel()
    df = f_m - f_p
    eq47 = dT * ((H_Tx + H_Tl @ P_after) @ df + g @ hs.dy(y, T_after))
    lam = y[n:]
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
    orbit: Orbit | None
    report: VerificationReport
    riccati: list = field(default_factory=list)
    transition: tuple | None = None
    dense: object = None          # the orbit's DenseOrbit, for reuse

    @property
    def verdict(self) -> str:
        return self.report.verdict

    @property
    def reason(self) -> str:
        return self.report.reason

    def to_dict(self) -> dict:
        """The report: plain numbers, lists and strings (what verification.json holds)."""
        return self.report.to_dict()


def _curvatures(hs, orbit, cand, mono, Phi_grid, arc_grid, Phi_end) -> list:
    """J_riri at each switch, with P(r_i^+) from a candidate's P(0)."""
    n, P, values = hs.n_x, len(orbit.level_values), orbit.level_values
    last_of_arc = [int(np.nonzero(arc_grid == k)[0][-1]) for k in range(P)]
    out = []
    for k in range(P):
        Phi_plus = Phi_grid[last_of_arc[k] + 1] if k < P - 1 else Phi_end
        X1 = Phi_plus[:n, :n] + Phi_plus[:n, n:] @ cand.P0
        X2 = Phi_plus[n:, :n] + Phi_plus[n:, n:] @ cand.P0
        val = switch_curvature(hs, mono.y_starts[k + 1], values[k], values[(k + 1) % P],
                               X2 @ np.linalg.inv(X1))
        out.append({"switch": k, "range": float(np.sum(orbit.durations[:k + 1])),
                    "from": orbit.levels[k], "to": orbit.levels[(k + 1) % P],
                    "J_riri": val["eq47"], "J_riri_eq51": val["eq51"]})
    return out


def second_order_tests(hs, shot, grid_points_per_arc) -> dict:
    """Monodromy, spectrum, the Riccati candidates and J_riri: conditions (ii)-(v)."""
    orbit = shot.orbit
    P = len(orbit.level_values)
    r_grid, Phi_grid, arc_grid, Phi_end, y_starts = transition_grid(hs, orbit, grid_points_per_arc)
    mono = monodromy_from_grid(hs, orbit, Phi_grid, arc_grid, Phi_end, y_starts)
    spec = spectrum(mono.Phi)
    drp_dH = period_sensitivity(shot)
    cands = candidates(mono.Phi, spec.others, mono.flow[:, None])
    for c in cands:
        check_interrupt()
        propagate_candidate(c, Phi_grid, r_grid, arc_grid, Phi_end, n=hs.n_x)
    good = [c for c in cands if c.real and c.symmetric and c.bounded]
    real_sym = [c for c in cands if c.real and c.symmetric]
    chosen = max(good, key=lambda c: c.min_graph_sigma) if good else (
        max(real_sym, key=lambda c: c.min_graph_sigma) if real_sym else None)
    curv = _curvatures(hs, orbit, chosen, mono, Phi_grid, arc_grid, Phi_end) \
        if (P > 1 and chosen is not None) else []
    by_cand = [{"candidate": c.describe(), "bounded": c.bounded,
                "J_riri": [v["J_riri"] for v in _curvatures(hs, orbit, c, mono, Phi_grid, arc_grid, Phi_end)]}
               for c in real_sym] if P > 1 else []
    conditions = _second_order_conditions(good, chosen, cands, spec, drp_dH, curv, P)
    sym = symplectic_defect(mono.Phi, hs.K)
    report = {
        "symplectic_defect": sym,
        # Relative to |Phi|^2: the absolute defect grows with the monodromy of unstable orbits.
        "symplectic_defect_relative": sym / max(1.0, float(np.linalg.norm(mono.Phi, 2)) ** 2),
        "flow_eigenvector_defect": flow_eigenvector_defect(mono),
        "eigenvalues": [[float(z.real), float(z.imag)] for z in spec.eigenvalues],
        "unity_pair": [[float(z.real), float(z.imag)] for z in spec.unity_pair],
        "reciprocal_defect": spec.reciprocal_defect, "d_period_d_H": drp_dH,
        "switch_curvature": curv, "switch_curvature_by_candidate": by_cand,
        "riccati_candidates": [
            {"eigenvalues": c.describe(), "real": c.real, "graph": c.P0 is not None,
             "symmetry_defect": c.symmetry_defect if c.P0 is not None else None,
             "residual_eq16": c.residual if c.P0 is not None else None,
             "bounded": c.bounded, "min_graph_sigma": c.min_graph_sigma if c.P0 is not None else None,
             "det_sign_changes": c.det_sign_changes} for c in cands]}
    return {"conditions": conditions, "report": report, "candidates": cands,
            "transition": (r_grid, Phi_grid, arc_grid, Phi_end)}


def _without_clock(hs) -> np.ndarray:
    """Indices of y = (x, lam) without a forced problem's clock and its costate: a clock's
    variation vanishes (dt' = 0, dt(0) = 0) and its costate drives nothing (H is affine in
    it with a constant coefficient), so the rest is the variational system of the
    non-autonomous problem itself."""
    c = hs.problem.state_names.index(hs.problem.clock_name)
    keep = [i for i in range(hs.n_x) if i != c]
    return np.array(keep + [hs.n_x + i for i in keep])


def forced_second_order_tests(hs, shot, grid_points_per_arc) -> dict:
    """A forced orbit of fixed period on one smooth arc: its second variation over periodic
    variations is positive definite if the Riccati equation has a bounded symmetric periodic
    solution P (then d2J = integral |H_uu^(1/2) (du + K dx)|^2, the boundary term of P
    cancelling between 0 and T) and the closed loop dx' = (A - B K) dx, whose multipliers are
    the eigenvalues chosen for P, has no periodic solution (none of them is 1).  With no
    autonomy there is no flow vector: P(0) comes from any n eigenvalues of the monodromy."""
    orbit = shot.orbit
    r_grid, Phi_grid, arc_grid, Phi_end, _ = transition_grid(hs, orbit, grid_points_per_arc)
    idx = _without_clock(hs)
    n = idx.size // 2
    Phi = Phi_end[np.ix_(idx, idx)]
    grid = Phi_grid[:, idx][:, :, idx]
    ev = np.linalg.eigvals(Phi)
    cands = candidates(Phi, ev, None)
    for c in cands:
        check_interrupt()
        propagate_candidate(c, grid, r_grid, arc_grid, Phi, n=n)
    good = [c for c in cands if c.real and c.symmetric and c.bounded]
    chosen = max(good, key=lambda c: c.min_graph_sigma) if good else None
    unit = (float(np.min(np.abs(np.asarray(chosen.chosen) - 1.0))) if chosen else None)
    conditions = {
        "riccati": _riccati_condition(good, chosen, cands),
        "closed_loop_not_periodic": {"pass": bool(chosen is not None and unit > CIRCLE_TOL),
                                     "min_distance_of_chosen_to_1": unit},
    }
    report = {"eigenvalues": [[float(z.real), float(z.imag)] for z in ev],
              "forced": True, "riccati_P0": chosen.P0.tolist() if chosen else None,
              "symplectic_defect": symplectic_defect(Phi, hs.K[np.ix_(idx, idx)]),
              "riccati_candidates": [
                  {"eigenvalues": c.describe(), "real": c.real, "graph": c.P0 is not None,
                   "bounded": c.bounded} for c in cands]}
    return {"conditions": conditions, "report": report, "candidates": cands,
            "transition": (r_grid, Phi_grid, arc_grid, Phi_end)}


def _riccati_condition(good, chosen, cands) -> dict:
    """Condition (ii): a bounded real symmetric periodic P, with the chosen candidate's figures."""
    fig = lambda name: getattr(chosen, name) if chosen else None
    return {"pass": bool(good), "chosen": chosen.describe() if chosen else None,
            "min_sigma_X1": fig("min_sigma_X1"), "min_graph_sigma": fig("min_graph_sigma"),
            "det_sign_changes": fig("det_sign_changes"), "max_norm_P": fig("max_norm_P"),
            "symmetry_defect": fig("symmetry_defect"), "residual_eq16": fig("residual"),
            "periodicity_defect": fig("periodicity_defect"), "candidates_tried": len(cands)}


def _second_order_conditions(good, chosen, cands, spec, drp_dH, curv, P) -> dict:
    """Conditions (ii)-(v) with their figures."""
    coupled = np.isfinite(drp_dH) and abs(drp_dH) > 1e-8
    return {
        "riccati": _riccati_condition(good, chosen, cands),
        "eigenvalues_off_unit_circle": {
            "pass": bool(spec.min_distance_to_circle > CIRCLE_TOL and coupled),
            "min_distance_to_unit_circle": spec.min_distance_to_circle,
            "unity_pair_deviation": spec.unity_deviation, "d_period_d_H": drp_dH},
        "eigenvalues_distinct": {"pass": bool(spec.min_separation > DISTINCT_TOL),
                                 "min_separation": spec.min_separation},
        "switch_curvature": {"pass": bool(P == 1 or (curv and all(c["J_riri"] > 0 for c in curv))),
                             "values": [c["J_riri"] for c in curv], "with_bounded_P": bool(good)},
    }


def flow_spectrum(hs: HamiltonianSystem, orbit: Orbit) -> dict:
    """The monodromy of the state-costate flow where (ii)-(v) do not apply but every state
    returns to its start (pinned, shifted or periodic states, no design parameter): its
    eigenvalues are reported, not tested.  Where the costates vanish (an optimum at which no
    control acts), the flow's multipliers are the Floquet multipliers of the state equations
    and their reciprocals."""
    pr = hs.problem
    if pr.n_p or not all(b.closes for b in pr.boundary.values()):
        return {}
    mono = monodromy(hs, orbit)
    ev = np.linalg.eigvals(mono.Phi)
    ev = ev[np.argsort(np.abs(ev - 1.0))]
    return {"eigenvalues": [[float(z.real), float(z.imag)] for z in ev],
            "eigenvalues_tested": False,
            "symplectic_defect": symplectic_defect(mono.Phi, hs.K),
            "symplectic_defect_relative": symplectic_defect(mono.Phi, hs.K)
            / max(1.0, float(np.linalg.norm(mono.Phi, 2)) ** 2)}


def _not_applicable(reasons: list) -> dict:
    why = "; ".join(reasons)
    return {name: {"pass": None, "applies": False, "why": why} for name in SECOND_ORDER}


def first_order(hs, shot, check, free_period: bool) -> tuple:
    """(conditions dict, H - H_free): closure, switches, H constant, transversality, LC."""
    orbit = shot.orbit
    mayer = boundary_conditions(hs).mayer(orbit.y0, orbit.period)
    H_free = check.J - mayer["phi"] - mayer["psi"]
    H_minus_J = orbit.H - H_free
    ok = bool(shot.success and check.closure <= CLOSURE_TOL and check.switch_residual <= CLOSURE_TOL
              and check.H_variation <= H_TOL and check.sign_consistent
              and (not free_period or abs(H_minus_J) <= H_TOL * check.H_scale))
    return {
        "first_order": {"closure": check.closure, "switch_residual": check.switch_residual,
                        "H_minus_J": H_minus_J if free_period else None,
                        "H_variation": check.H_variation,
                        "switching_law_holds": check.sign_consistent,
                        "missed_switches": check.missed_switches, "pass": ok},
        "legendre_clebsch": {"pass": bool(check.min_H_uu > 0), "min_H_CL_CL": check.min_H_uu,
                             "min_eigenvalue_H_uu": check.min_H_uu},
    }, H_minus_J


def necessary_failures(check, H_minus_J, free_period, conditions, direct) -> list:
    out = []
    if not check.sign_consistent:
        out.append("the switching function changes sign inside an arc (Pontryagin)")
    if free_period and abs(H_minus_J) > 1e-6 * check.H_scale:
        out.append(f"transversality H = J fails (H - J = {H_minus_J:.3e}, against the size "
                   f"{check.H_scale:.3e} of H's terms and of J)")
    if check.min_H_uu < 0:
        out.append(f"Legendre-Clebsch fails (min eigenvalue of H_uu = {check.min_H_uu:.3e} < 0)")
    ric, curv = conditions.get("riccati", {}), conditions.get("switch_curvature", {})
    if ric.get("pass") and curv.get("pass") is False:
        out.append("J_riri < 0 along a bounded periodic Riccati solution")
    if direct is not None and direct["negative"]:
        out.append("the direct second variation has a descent direction (scaled eigenvalue "
                   f"{direct['lowest_scaled_eigenvalue'][-1]:.3e}, converged on two meshes)")
    return out


def verify_orbit(hs: HamiltonianSystem, shot: ShootingResult, free_period: bool = True,
                 grid_points_per_arc: int = 200, direct_check: bool = True,
                 not_applicable: list | None = None, progress=None) -> Verification:
    """Run conditions (i)-(v) on a converged orbit and form the verdict.

    direct_check adds the direct second-variation test (second_variation.py):
    a descent direction found there proves the orbit is not a minimum, and it
    must agree with a locally_minimizing verdict.  not_applicable (default: from
    indirect_applicability) lists why (ii)-(v) do not apply.
    """
    orbit = shot.orbit
    say = progress or (lambda text: None)
    not_applicable = indirect_applicability(hs) if not_applicable is None else not_applicable
    say("integrating the closed orbit again on its own (first-order conditions)")
    dense = DenseOrbit(hs, orbit)
    check = check_orbit(hs, orbit, dense=dense)
    conditions, H_minus_J = first_order(hs, shot, check, free_period)
    extra, cands, transition = {}, [], None
    if not_applicable:
        conditions.update(_not_applicable(not_applicable))
        say("the monodromy of the state-costate flow")
        extra = flow_spectrum(hs, orbit)
    else:
        say("the monodromy, its spectrum and the periodic Riccati solutions (ii)-(v)")
        tests = forced_second_order_tests if getattr(hs.problem, "forced", False) \
            else second_order_tests
        second = tests(hs, shot, grid_points_per_arc)
        conditions.update(second["conditions"])
        extra, cands, transition = second["report"], second["candidates"], second["transition"]
    check_interrupt()
    if direct_check:
        say("the direct second variation on two meshes")
    direct = direct_second_variation(hs, orbit, fixed_period=not free_period, dense=dense) \
        if direct_check else None
    failed = [k for k, v in conditions.items() if v["pass"] is False]
    verdict, reason = verdict_of(shot.success, shot.message,
                                 necessary_failures(check, H_minus_J, free_period, conditions, direct),
                                 failed, not_applicable, direct["positive"] if direct else None)
    report = {
        "converged": bool(shot.success), "message": shot.message,
        "shooting_iterations": shot.iterations, "shooting_history": shot.history,
        "closure": check.closure, "switch_residual": check.switch_residual,
        "H_minus_J": H_minus_J, "H": orbit.H, "J": check.J, "J_shooting": orbit.J,
        "period": orbit.period,
        "switch_ranges": [float(v) for v in np.cumsum(orbit.durations)[:-1]],
        "arc_lengths": [float(v) for v in orbit.durations], "arcs": list(orbit.levels),
        "y0": [float(v) for v in orbit.y0],
        "design": {n: float(orbit.y0[hs.problem.n_x + j]) for j, n in enumerate(hs.problem.design_names)},
        "elimination": hs.elimination, "indirect_conditions_apply": not not_applicable,
        "not_applicable": not_applicable, **extra,
        "conditions": conditions, "direct_second_variation": direct,
        "verdict": verdict, "reason": reason,
    }
    return Verification(bool(shot.success), shot.message, orbit, VerificationReport.from_dict(report),
                        cands, transition, dense)
