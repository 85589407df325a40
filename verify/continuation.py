"""Families of periodic extremals by pseudo-arclength continuation (Sec. IV).

A member of the family is v = (w, H) with w = [y(0), arc lengths]; it
satisfies the fixed-H shooting conditions R(w; H) = 0 (closure, H_T = 0 at
the switches, H(y(0)) = H).  These are 2n+P+1 equations in 2n+P+1 unknowns
with one redundancy, so their solutions form a curve: the one-parameter
family of orbits.  Continuation follows it by arclength, so it passes folds
in Mach number or in H alike:

    predictor  v_pred = v_k + ds t_k      (t the unit tangent, or the secant)
    corrector  R(w; H) = 0,  t_k . (v - v_pred) = 0      (Gauss-Newton)

The first tangent is the null vector of dR/dv at the starting orbit; its
y(0) part is the generalized eigenvector y_H of the unity Jordan pair of the
monodromy (checked and reported).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from transcription.interrupt import check as check_interrupt
from .hamiltonian import HamiltonianSystem, N_Y
from .monodromy import compose_monodromy
from .shooting import Orbit, residual_and_jacobian
from .sufficiency import check_orbit


@dataclass
class Member:
    """One converged orbit of the family (plain numbers)."""

    index: int
    s: float
    H: float
    J: float
    period: float
    durations: np.ndarray
    y0: np.ndarray
    peak_altitude_mach: float
    min_energy_bar: float
    eigenvalues: np.ndarray
    closure: float
    H_variation: float
    switching_ok: bool
    newton_iterations: int
    step: float
    verdict: str | None = None
    switching_note: str = ""
    branch: int = 0
    min_H_uu: float = float("nan")
    J_steady: float = float("nan")

    @property
    def switch_ranges(self) -> np.ndarray:
        return np.cumsum(self.durations)[:-1]


@dataclass
class ContinuationSettings:
    step: float = 0.02
    min_step: float = 1e-5
    max_step: float = 0.2
    max_members: int = 200
    mach_range: tuple = (0.0, np.inf)
    H_range: tuple = (-np.inf, np.inf)
    direction: int = -1               # sign of d(peak Mach)/ds on the first step
    tol: float = 1e-12
    max_newton: int = 6


@dataclass
class Event:
    kind: str
    index: int
    peak_altitude_mach: float
    H: float
    detail: str = ""

    def as_dict(self) -> dict:
        return {"kind": self.kind, "index": self.index, "peak_altitude_mach": self.peak_altitude_mach,
                "H": self.H, "detail": self.detail}


@dataclass
class FamilyResult:
    members: list
    events: list = field(default_factory=list)
    stop_reason: str = ""
    tangent_check: dict = field(default_factory=dict)


def _fixed_H_system(hs, v, thrust):
    """R(w; H) and dR/d(w, H)."""
    P = len(thrust)
    w, H = v[:-1], v[-1]
    R, Jw, prop, J, H0 = residual_and_jacobian(hs, w, thrust, H_target=H)
    JH = np.zeros((R.size, 1))
    JH[N_Y + (P if P > 1 else 0)] = -1.0
    return R, np.hstack([Jw, JH]), prop, J


def tangent(Jac: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
    """Unit null vector of the (rank-deficient by one) continuation Jacobian."""
    t = np.linalg.svd(Jac)[2][-1]
    if previous is not None and t @ previous < 0:
        t = -t
    return t


def generalized_eigenvector(hs: HamiltonianSystem, orbit_y0, thrust, durations, prop) -> np.ndarray:
    """y_H with (Phi - I) y_H = ydot(0), from the monodromy with jumps (least squares)."""
    Phi = monodromy_from_prop(hs, thrust, prop)
    v = hs.dy(orbit_y0, thrust[0])
    return np.linalg.lstsq(Phi - np.eye(N_Y), v, rcond=None)[0], Phi


def monodromy_from_prop(hs, thrust, prop) -> np.ndarray:
    """The monodromy (jumps included) from the arc transitions of a shooting pass."""
    return compose_monodromy(hs, thrust, prop.y_starts, prop.Phis)


def orbit_samples(hs: HamiltonianSystem, y0, durations, thrust, samples_per_arc: int = 121):
    """A sampled look at a member: peak-altitude Mach, min energy, and the verifier's own
    orbit check (H drift, switching law, Legendre-Clebsch, closure by a DOP853 pass that is
    not the corrector's).

    The crest is refined by interpolating gamma through the five samples of one arc
    around the highest one (error ~ h^5).
    """
    orbit = Orbit(np.asarray(y0, float), np.asarray(durations, float), np.asarray(thrust, float), [])
    check = check_orbit(hs, orbit, samples_per_arc)
    Y, t, arc = check.y, check.r, check.arc
    e_min = float(np.min(hs.model.specific_energy_bar(Y[0], Y[1])))
    j = int(np.argmax(Y[0]))
    idx = np.nonzero(arc == arc[j])[0]
    lo = min(max(j - 2, idx[0]), idx[-1] - 4)
    sl = slice(lo, lo + 5)
    # gamma is smooth across the crest: the root of its quartic interpolant.
    roots = np.roots(np.polyfit(t[sl] - t[j], Y[2, sl], 4))
    real = roots[np.abs(roots.imag) < 1e-12].real + t[j]
    inside = real[(real >= t[sl][0]) & (real <= t[sl][-1])]
    r_peak = inside[np.argmin(np.abs(inside - t[j]))] if inside.size else t[j]
    M_peak = float(np.polyval(np.polyfit(t[sl] - t[j], Y[1, sl], 4), r_peak - t[j]))
    return (M_peak, e_min, check.H_variation, check.sign_consistent, check.closure,
            check.violation, check.min_H_uu)


def _member(hs, v, thrust, prop, J, index, s, its, step) -> Member:
    P = len(thrust)
    y0, durations, H = v[:N_Y], v[N_Y:N_Y + P], v[-1]
    M_peak, e_min, H_var, ok, closure, violation, min_Huu = orbit_samples(hs, y0, durations, thrust)
    ev = np.linalg.eigvals(monodromy_from_prop(hs, thrust, prop))
    return Member(index, s, float(H), float(J), float(durations.sum()), durations.copy(), y0.copy(),
                  M_peak, e_min, ev, closure, H_var, ok, its, step, switching_note=violation,
                  min_H_uu=min_Huu)


def correct(hs, v_pred, t, thrust, settings: ContinuationSettings):
    """Gauss-Newton on [R(w; H); t.(v - v_pred)] = 0."""
    v = v_pred.copy()
    P = len(thrust)
    scale = max(1.0, np.max(np.abs(v[:N_Y])))
    for it in range(settings.max_newton + 1):
        if np.any(v[N_Y:N_Y + P] <= 0):
            return None, it, None, None, None
        try:
            R, Jac, prop, J = _fixed_H_system(hs, v, thrust)
        except (RuntimeError, ValueError):
            check_interrupt()
            return None, it, None, None, None
        F = np.append(R, t @ (v - v_pred))
        if not np.all(np.isfinite(F)):
            return None, it, None, None, None
        if np.max(np.abs(R)) <= settings.tol * scale:
            if getattr(hs, "integrator", "dop853") == "cvodes":
                # A tenth of the corrector's tolerance: the member's closure is then
                # below 1e-11 even on the long orbits at high Mach.
                v = _polish_with_dop853(hs, v, v_pred, t, thrust, Jac, 0.1 * settings.tol * scale)
            return v, it, Jac, prop, J
        if it == settings.max_newton:
            break
        A = np.vstack([Jac, t])
        v = v - np.linalg.lstsq(A, F, rcond=None)[0]
    return None, settings.max_newton, None, None, None


def _polish_with_dop853(hs, v, v_pred, t, thrust, Jac, tol):
    """Chord steps on the DOP853 residual after a CVODES correction.

    CVODES closes an orbit only to ~1e-11 (its global error); a chord step
    with the CVODES Jacobian on the residual of a state-only DOP853 pass brings
    the closure to the DOP853 level (~1e-13) for the price of one pass.
    """
    A = np.vstack([Jac, t])
    for _ in range(3):
        R = residual_and_jacobian(hs, v[:-1], thrust, H_target=v[-1], want_jacobian=False)[0]
        if np.max(np.abs(R)) <= tol:
            break
        v = v - np.linalg.lstsq(A, np.append(R, t @ (v - v_pred)), rcond=None)[0]
    return v


def eigen_class(ev: np.ndarray, circle_tol: float = 1e-6) -> tuple:
    """(on circle, real positive, real negative, complex off circle) among the non-unity values."""
    order = np.argsort(np.abs(ev - 1.0))
    others = ev[order[2:]]
    on = int(np.sum(np.abs(np.abs(others) - 1.0) < circle_tol))
    real = np.abs(others.imag) < 1e-9 * np.maximum(1, np.abs(others))
    off = np.abs(np.abs(others) - 1.0) >= circle_tol
    return (on, int(np.sum(real & (others.real > 0) & off)), int(np.sum(real & (others.real < 0) & off)),
            int(np.sum(~real & off)))


def describe_transition(before: tuple, after: tuple) -> str:
    """Name a change of the eigenvalue classes (on circle, real+, real-, complex quadruple)."""
    text = f"eigenvalue class (on circle, real+, real-, complex) {before} -> {after}"
    d_on, d_pos, d_neg, d_quad = (a - b for a, b in zip(after, before))
    if d_on * d_neg < 0:
        text += ": a pair passes through -1 (period doubling)"
    elif d_on * d_pos < 0:
        text += ": a pair passes through +1"
    elif d_on * d_quad < 0:
        text += ": Krein collision (a complex quadruple leaves or joins the circle)"
    elif d_pos * d_quad < 0 or d_neg * d_quad < 0:
        text += ": two real pairs collide off the circle"
    return text


def continue_family(hs: HamiltonianSystem, start: Orbit, settings: ContinuationSettings,
                    progress=None, initial_direction: np.ndarray | None = None) -> FamilyResult:
    """Trace the family through `start` (a converged orbit, any H).

    initial_direction, if given, is the first step's direction in (w, H)
    (e.g. the new branch's tangent after a branch switch); otherwise the
    Jacobian's null vector, oriented by settings.direction.
    """
    thrust = np.asarray(start.thrust, float)
    P = len(thrust)
    v = np.concatenate([start.y0, start.durations, [start.H]])
    R, Jac, prop, J = _fixed_H_system(hs, v, thrust)
    t = tangent(Jac)
    # The y(0) part of the tangent against the generalized eigenvector of the monodromy.
    yH, Phi = generalized_eigenvector(hs, start.y0, thrust, start.durations, prop)
    ydot = hs.dy(start.y0, thrust[0])
    def _perp(a):
        return a - (a @ ydot) / (ydot @ ydot) * ydot
    ty, gy = _perp(t[:N_Y]), _perp(yH)
    cosine = float(abs(ty @ gy) / (np.linalg.norm(ty) * np.linalg.norm(gy)))
    members = [_member(hs, v, thrust, prop, J, 0, 0.0, 0, 0.0)]
    if initial_direction is not None:
        t = np.asarray(initial_direction, float) / np.linalg.norm(initial_direction)
    # Orient the first step by the sign of d(peak Mach)/ds, probed with a small step.
    probe, *_ = correct(hs, v + 1e-3 * t, t, thrust, settings) if initial_direction is None \
        else (None,)
    if probe is not None:
        M_probe = orbit_samples(hs, probe[:N_Y], probe[N_Y:N_Y + P], thrust)[0]
        if np.sign(M_probe - members[0].peak_altitude_mach) != np.sign(settings.direction):
            t = -t
    result = FamilyResult(members, tangent_check={"cos_angle_tangent_vs_y_H": cosine})
    if progress:
        progress(members[0])
    ds = settings.step
    s = 0.0
    prev_v, prev_class = v, eigen_class(members[0].eigenvalues)
    direction_t = t
    while len(members) < settings.max_members:
        check_interrupt()
        v_pred = prev_v + ds * direction_t
        new, its, Jac_new, prop_new, J_new = correct(hs, v_pred, direction_t, thrust, settings)
        if new is None:
            ds *= 0.5
            if ds < settings.min_step:
                result.stop_reason = (f"corrector failed to converge at step {ds * 2:.2e} "
                                      f"(below min_step {settings.min_step:g}) after member "
                                      f"{members[-1].index}")
                break
            continue
        s += ds
        m = _member(hs, new, thrust, prop_new, J_new, len(members), s, its, ds)
        members.append(m)
        if progress:
            progress(m)
        prev_m = members[-2]
        # Events between the last two members.
        if len(members) >= 3:
            d1 = members[-2].peak_altitude_mach - members[-3].peak_altitude_mach
            d2 = m.peak_altitude_mach - prev_m.peak_altitude_mach
            if d1 * d2 < 0:
                result.events.append(Event("fold_in_mach", prev_m.index, prev_m.peak_altitude_mach,
                                           prev_m.H, "peak-altitude Mach turns"))
        cls = eigen_class(m.eigenvalues)
        if cls != prev_class:
            result.events.append(Event("unit_circle", m.index, m.peak_altitude_mach, m.H,
                                       describe_transition(prev_class, cls)))
            prev_class = cls
        if m.min_H_uu <= 0 < prev_m.min_H_uu:
            result.events.append(Event("legendre_clebsch", m.index, m.peak_altitude_mach, m.H,
                                       f"H_CLCL reaches {m.min_H_uu:.3e} <= 0 on the orbit"))
        if (m.H - m.J) * (prev_m.H - prev_m.J) < 0:
            result.events.append(Event("H_equals_J", m.index, m.peak_altitude_mach, m.H,
                                       "H - J changes sign"))
        if not m.switching_ok:
            where = m.switching_note
            result.events.append(Event("switch_structure", m.index, m.peak_altitude_mach, m.H,
                                       f"the switching function touches zero inside an arc ({where})"))
            result.stop_reason = (f"switch structure changes at member {m.index} "
                                  f"(M {m.peak_altitude_mach:.4f}): {where}")
            break
        if not (settings.mach_range[0] <= m.peak_altitude_mach <= settings.mach_range[1]):
            result.stop_reason = f"peak-altitude Mach {m.peak_altitude_mach:.4g} left the range"
            break
        if not (settings.H_range[0] <= m.H <= settings.H_range[1]):
            result.stop_reason = f"H {m.H:.6g} left the range"
            break
        # Secant predictor; the step grows after easy corrections, shrinks after hard ones.
        sec = new - prev_v
        direction_t = sec / np.linalg.norm(sec)
        prev_v = new
        # Three Gauss-Newton iterations is an easy correction (the third only
        # confirms convergence): grow then; keep after four, shrink after more.
        ds = min(settings.max_step, ds * (1.5 if its <= 3 else (1.0 if its <= 4 else 0.5)))
    else:
        result.stop_reason = f"reached max_members = {settings.max_members}"
    return result
