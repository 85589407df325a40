"""Families of periodic extremals by pseudo-arclength continuation (Sec. IV).

A member of the family is v = (w, H) with w = [y(0), arc lengths]; it
satisfies the fixed-H shooting conditions R(w; H) = 0 (closure, H_T = 0 at
the switches, H(y(0)) = H).  These are 2n+P+1 equations in 2n+P+1 unknowns
with one redundancy, so their solutions form a curve: the one-parameter
family of orbits.  Continuation follows it by arclength, so it passes folds
in the family label or in H alike:

    predictor  v_pred = v_k + ds t_k      (t the unit tangent, or the secant)
    corrector  R(w; H) = 0,  t_k . (v - v_pred) = 0      (Gauss-Newton)

The first tangent is the null vector of dR/dv at the starting orbit; its
y(0) part is the generalized eigenvector y_H of the unity Jordan pair of the
monodromy (checked and reported).  Each member is labelled by the problem's
family label (the cruise: the peak-altitude Mach number), or by its period.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from problems import OrbitView
from core.interrupt import check as check_interrupt
from verify.flow import DenseOrbit
from verify.hamiltonian import HamiltonianSystem
from verify.monodromy import compose_monodromy
from verify.shooting import Orbit, default_anchor, residual_and_jacobian, switch_arcs
from verify.sufficiency import check_orbit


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
    label: float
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
    extras: dict | None = None         # the problem's summary values, computed when stored

    @property
    def switch_ranges(self) -> np.ndarray:
        return np.cumsum(self.durations)[:-1]


@dataclass
class ContinuationSettings:
    step: float = 0.02
    min_step: float = 1e-5
    max_step: float = 0.2
    max_members: int = 200
    label_range: tuple = (-np.inf, np.inf)
    H_range: tuple = (-np.inf, np.inf)
    direction: int = -1               # sign of d(label)/ds on the first step
    label_words: dict = field(default_factory=dict)   # config key -> the problem's word used
    tol: float = 1e-12
    max_newton: int = 6
    # (index, value): the phase of a single-arc family, held at y_k(0) = value for every member
    # (set by continue_family); with switches the switch at s = 0 fixes it
    anchor: tuple | None = None


@dataclass
class Event:
    kind: str
    index: int
    label: float
    H: float
    detail: str = ""

    def as_dict(self) -> dict:
        return {"kind": self.kind, "index": self.index, "label": self.label, "H": self.H,
                "detail": self.detail}


@dataclass
class BranchResult:
    """One branch of a family: its members, events and why it stopped."""

    members: list
    events: list = field(default_factory=list)
    stop_reason: str = ""
    tangent_check: dict = field(default_factory=dict)


def fixed_H_system(hs, v, values, anchor=None):
    """R(w; H) and dR/d(w, H) (with the phase row of a single-arc family, if anchored)."""
    w, H = v[:-1], v[-1]
    R, Jw, prop, J, H0 = residual_and_jacobian(hs, w, values, H_target=H, anchor=anchor)
    JH = np.zeros((R.size, 1))
    JH[hs.n_y + len(switch_arcs(values))] = -1.0
    return R, np.hstack([Jw, JH]), prop, J


def tangent(Jac: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
    """Unit null vector of the (rank-deficient by one) continuation Jacobian."""
    t = np.linalg.svd(Jac)[2][-1]
    if previous is not None and t @ previous < 0:
        t = -t
    return t


def monodromy_from_prop(hs, values, prop) -> np.ndarray:
    """The monodromy (jumps included) from the arc transitions of a shooting pass."""
    return compose_monodromy(hs, values, prop.y_starts, prop.Phis)


def generalized_eigenvector(hs: HamiltonianSystem, orbit_y0, values, prop) -> tuple:
    """y_H with (Phi - I) y_H = ydot(0), from the monodromy with jumps (least squares)."""
    Phi = monodromy_from_prop(hs, values, prop)
    v = hs.dy(orbit_y0, values[0])
    return np.linalg.lstsq(Phi - np.eye(hs.n_y), v, rcond=None)[0], Phi


def orbit_view(hs: HamiltonianSystem, orbit: Orbit, check, dense) -> OrbitView:
    """The problem's view of an indirect orbit, from the samples of its check."""
    pr, n = hs.problem, hs.n_x
    Y, arc = check.y, check.arc
    T = np.asarray(orbit.level_values, float)[arc][None, :]
    U = np.asarray(hs.control.map(Y.shape[1])(Y, T)).reshape(pr.n_u, Y.shape[1])
    design = {name: float(orbit.y0[pr.n_x + j]) for j, name in enumerate(pr.design_names)}
    return OrbitView(pr, check.r, Y[:pr.n_x], U, Y[n:n + pr.n_x], arc, orbit.period,
                     np.asarray(orbit.durations, float), list(orbit.levels),
                     np.asarray(orbit.level_values, float), design, check.J,
                     dense=lambda s: dense(s)[:pr.n_x])


def label_of(problem, view: OrbitView) -> float:
    """The family label of an orbit: the problem's, or its period."""
    return float(problem.family_label[1](view)) if problem.family_label else float(view.period)


def label_name(problem) -> str:
    return problem.family_label[0] if problem.family_label else "period"


def member_look(hs: HamiltonianSystem, y0, durations, values, levels=None, samples_per_arc: int = 121):
    """(label, check, view) of an orbit: the verifier's own orbit check (H drift, switching law,
    Legendre-Clebsch, closure by a DOP853 pass that is not the corrector's) and the label."""
    orbit = Orbit(np.asarray(y0, float), np.asarray(durations, float), np.asarray(values, float),
                  list(levels) if levels is not None else [""] * len(values))
    dense = DenseOrbit(hs, orbit)
    check = check_orbit(hs, orbit, samples_per_arc, dense=dense)
    view = orbit_view(hs, orbit, check, dense)
    return label_of(hs.problem, view), check, view


def _member(hs, v, values, levels, prop, J, index, s, its, step) -> Member:
    P = len(values)
    y0, durations, H = v[:hs.n_y], v[hs.n_y:hs.n_y + P], v[-1]
    label, check, view = member_look(hs, y0, durations, values, levels)
    ev = np.linalg.eigvals(monodromy_from_prop(hs, values, prop))
    return Member(index, s, float(H), float(J), float(durations.sum()), durations.copy(), y0.copy(),
                  label, ev, check.closure, check.H_variation, check.sign_consistent, its, step,
                  switching_note=check.violation, min_H_uu=check.min_H_uu,
                  extras=numeric_extras(hs.problem, view))


def numeric_extras(problem, view) -> dict:
    """The problem's numeric summary values of an orbit (the cruise: its steady reference,
    saving, minimum specific energy), stored with each member."""
    if problem.summary_hook is None:
        return {}
    return {k: float(v) for k, v in problem.summary_hook(view).items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)}


def correct(hs, v_pred, t, values, settings: ContinuationSettings):
    """Gauss-Newton on [R(w; H); t.(v - v_pred)] = 0 on the variational pass, to settings.tol
    scaled by |y|; then chord steps on the residual of the state-only DOP853 pass, the one the
    member's own check integrates again, to a tenth of settings.tol (absolute), so that every
    member's closure stays below settings.tol though |y| reaches ~17 at high Mach."""
    v = v_pred.copy()
    P, n_y = len(values), hs.n_y
    scale = max(1.0, np.max(np.abs(v[:n_y])))
    for it in range(settings.max_newton + 1):
        if np.any(v[n_y:n_y + P] <= 0):
            return None, it, None, None, None
        try:
            R, Jac, prop, J = fixed_H_system(hs, v, values, settings.anchor)
        except (RuntimeError, ValueError):
            check_interrupt()
            return None, it, None, None, None
        F = np.append(R, t @ (v - v_pred))
        if not np.all(np.isfinite(F)):
            return None, it, None, None, None
        if np.max(np.abs(R)) <= settings.tol * scale:
            return (_polish_with_dop853(hs, v, v_pred, t, values, Jac, 0.1 * settings.tol,
                                        settings.anchor), it, Jac, prop, J)
        if it == settings.max_newton:
            break
        v = v - np.linalg.lstsq(np.vstack([Jac, t]), F, rcond=None)[0]
    return None, settings.max_newton, None, None, None


def _polish_with_dop853(hs, v, v_pred, t, values, Jac, tol, anchor=None):
    """Chord steps on the residual of a state-only DOP853 pass.

    After CVODES (whose closure stops near 1e-11) they bring the closure to the DOP853
    level; after a DOP853 variational pass they make it the closure of the very pass the
    member's check repeats (the variational pass rounds differently, and on an unstable
    orbit that difference grows to ~1e-11).  One pass each, at most three.
    """
    A = np.vstack([Jac, t])
    for _ in range(3):
        R = residual_and_jacobian(hs, v[:-1], values, H_target=v[-1], anchor=anchor,
                                  want_jacobian=False)[0]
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


def _start_direction(hs, v, t, values, levels, settings, first_label, initial_direction):
    """The first step's direction: the given one, or the null vector oriented by the sign of
    d(label)/ds, probed with a small step."""
    if initial_direction is not None:
        return np.asarray(initial_direction, float) / np.linalg.norm(initial_direction)
    probe, *_ = correct(hs, v + 1e-3 * t, t, values, settings)
    if probe is not None:
        P = len(values)
        label = member_look(hs, probe[:hs.n_y], probe[hs.n_y:hs.n_y + P], values, levels)[0]
        if np.sign(label - first_label) != np.sign(settings.direction):
            t = -t
    return t


def _tangent_check(hs, start, values, prop, t) -> dict:
    """The cosine between the y(0) part of the tangent and the generalized eigenvector."""
    yH, _ = generalized_eigenvector(hs, start.y0, values, prop)
    ydot = hs.dy(start.y0, values[0])

    def perp(a):
        return a - (a @ ydot) / (ydot @ ydot) * ydot
    ty, gy = perp(t[:hs.n_y]), perp(yH)
    return {"cos_angle_tangent_vs_y_H": float(abs(ty @ gy) / (np.linalg.norm(ty) * np.linalg.norm(gy)))}


def _events(result: BranchResult, members: list, prev_class: tuple) -> tuple:
    """Events between the newest member and the ones before; returns (class, stop reason)."""
    m, prev_m = members[-1], members[-2]
    if len(members) >= 3:
        d1 = members[-2].label - members[-3].label
        d2 = m.label - prev_m.label
        if d1 * d2 < 0:
            result.events.append(Event("fold", prev_m.index, prev_m.label, prev_m.H, "the label turns"))
    cls = eigen_class(m.eigenvalues)
    if cls != prev_class:
        result.events.append(Event("unit_circle", m.index, m.label, m.H, describe_transition(prev_class, cls)))
    if m.min_H_uu <= 0 < prev_m.min_H_uu:
        result.events.append(Event("legendre_clebsch", m.index, m.label, m.H,
                                   f"H_uu reaches {m.min_H_uu:.3e} <= 0 on the orbit"))
    if (m.H - m.J) * (prev_m.H - prev_m.J) < 0:
        result.events.append(Event("H_equals_J", m.index, m.label, m.H, "H - J changes sign"))
    stop = ""
    if not m.switching_ok:
        result.events.append(Event("switch_structure", m.index, m.label, m.H,
                                   f"the switching function touches zero inside an arc ({m.switching_note})"))
        stop = f"switch structure changes at member {m.index} (label {m.label:.4f}): {m.switching_note}"
    return cls, stop


def _limits(m: Member, settings: ContinuationSettings) -> str:
    if not (settings.label_range[0] <= m.label <= settings.label_range[1]):
        return f"the label {m.label:.4g} left the range"
    if not (settings.H_range[0] <= m.H <= settings.H_range[1]):
        return f"H {m.H:.6g} left the range"
    return ""


def continue_family(hs: HamiltonianSystem, start: Orbit, settings: ContinuationSettings,
                    progress=None, initial_direction: np.ndarray | None = None) -> BranchResult:
    """Trace the family through `start` (a converged orbit, any H).

    initial_direction, if given, is the first step's direction in (w, H)
    (e.g. the new branch's tangent after a branch switch); otherwise the
    Jacobian's null vector, oriented by settings.direction.
    """
    values, levels = np.asarray(start.level_values, float), list(start.levels)
    v = np.concatenate([start.y0, start.durations, [start.H]])
    # A single-arc orbit slides along itself: its phase is a section y_k(0) = const through
    # the start orbit's fastest-moving state (as in shooting), or the tangent is arbitrary.
    settings.anchor = default_anchor(hs, start.y0, values)
    R, Jac, prop, J = fixed_H_system(hs, v, values, settings.anchor)
    t = tangent(Jac)
    members = [_member(hs, v, values, levels, prop, J, 0, 0.0, 0, 0.0)]
    result = BranchResult(members, tangent_check=_tangent_check(hs, start, values, prop, t))
    t = _start_direction(hs, v, t, values, levels, settings, members[0].label, initial_direction)
    if progress:
        progress(members[0])
    ds, s = settings.step, 0.0
    prev_v, prev_class, direction_t = v, eigen_class(members[0].eigenvalues), t
    while len(members) < settings.max_members:
        check_interrupt()
        new, its, Jac_new, prop_new, J_new = correct(hs, prev_v + ds * direction_t, direction_t,
                                                     values, settings)
        if new is None:
            ds *= 0.5
            if ds < settings.min_step:
                result.stop_reason = (f"corrector failed to converge at step {ds * 2:.2e} (below "
                                      f"min_step {settings.min_step:g}) after member {members[-1].index}")
                break
            continue
        s += ds
        members.append(_member(hs, new, values, levels, prop_new, J_new, len(members), s, its, ds))
        if progress:
            progress(members[-1])
        prev_class, stop = _events(result, members, prev_class)
        stop = stop or _limits(members[-1], settings)
        if stop:
            result.stop_reason = stop
            break
        # Secant predictor; the step grows after easy corrections, shrinks after hard ones.
        sec = new - prev_v
        direction_t, prev_v = sec / np.linalg.norm(sec), new
        # Three Gauss-Newton iterations is an easy correction (the third only
        # confirms convergence): grow then; keep after four, shrink after more.
        ds = min(settings.max_step, ds * (1.5 if its <= 3 else (1.0 if its <= 4 else 0.5)))
    else:
        result.stop_reason = f"reached max_members = {settings.max_members}"
    return result
