"""The optimum followed through a parameter of the problem (`continuation.parameter`).

Each member is a direct solve at the next value, warm-started from the member before (its
stored solution interpolated onto the run's mesh, the structure of its arcs kept) and
refined to the run's mesh tolerance, then verified.  The step, in the units of the scale
(the parameter itself, or its logarithm), adapts: a step is retried at half the size when
its solve fails or is qualified, when its arcs or active bounds differ from the member's
before, or when J or the period lands farther from the secant's prediction than the
previous steps make plausible.  At the smallest step a structure change that stays is
accepted and reported as an event; a failure that stays ends the trace.

Where the solves fail as the parameter moves on although the steps became small, and the
secant slope of the solution against the parameter grew, the branch has a fold: the
optimum turns back.  The fold is then passed by pseudo-arclength continuation in
(parameter, solution) on the KKT conditions of the collocation NLP (families/arclength.py),
and the members beyond it are extremals of the NLP that are no longer minima, verified and
reported so.
"""
from __future__ import annotations

import copy
import math
import os
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

from core.checks import ConfigError
from .members import ParameterMember, structure_of  # noqa: F401  (the members' names, used here)



@dataclass
class ParameterSettings:
    """continuation: with a parameter.  step, min_step and max_step are in the units of the
    scale: the parameter itself (linear) or its natural logarithm (log)."""

    parameter: str
    to: float
    scale: str = "linear"
    step: float = 0.1
    min_step: float = 1e-4
    max_step: float | None = None     # default: 8 steps
    max_members: int = 200
    jump: float = 0.5      # a step's J and period may miss the secant by this much of its change

    def coordinate(self, value: float) -> float:
        return math.log(value) if self.scale == "log" else float(value)

    def value(self, u: float) -> float:
        return math.exp(u) if self.scale == "log" else float(u)

    @property
    def largest_step(self) -> float:
        return self.max_step if self.max_step is not None else 8.0 * self.step


@dataclass
class ParameterFamilyResult:
    """A trace in a parameter: the members in order, the events (verdict and structure
    changes, folds), why it stopped, and whether it reached `to`."""

    settings: ParameterSettings
    members: list
    events: list
    folds: list
    stop_reason: str
    reached: bool
    complete: bool
    seconds: float
    problem: object = field(default=None, repr=False)

    @property
    def label(self) -> str:
        return self.settings.parameter

    def to_dict(self) -> dict:
        from .parameter_store import parameter_summary
        return parameter_summary(self)


def check_parameter(src: str, settings: ParameterSettings, problem_parameters: dict) -> None:
    """The parameter is one the problem has, a number, and its range suits the scale."""
    name = settings.parameter
    if name not in problem_parameters:
        raise ConfigError(src, "continuation.parameter", f"one of the problem's parameters "
                          f"{sorted(problem_parameters)}", name)
    v0 = problem_parameters[name]
    if isinstance(v0, bool) or not isinstance(v0, (int, float)):
        raise ConfigError(src, "continuation.parameter", "a numeric parameter", f"{name} = {v0!r}")
    if settings.scale == "log" and (v0 <= 0 or settings.to <= 0):
        raise ConfigError(src, "continuation.to", f"a positive value with scale: log (the start "
                          f"has {name} = {v0})", settings.to)
    if settings.to == v0:
        raise ConfigError(src, "continuation.to", f"a value other than the start's {name} = {v0}",
                          settings.to)


class MemberSolver:
    """Solves the start's run config at another value of the parameter, warm from a stored
    member, in a folder of its own for the warm-start files."""

    def __init__(self, run_cfg, settings: ParameterSettings, tmp: str):
        self.run_cfg, self.settings, self.tmp = run_cfg, settings, tmp
        self.base_dir = os.path.dirname(os.path.abspath(run_cfg.path))
        self._count = 0

    def config(self, value: float, warm):
        from transcription.config import parse_config, with_guess_from
        from core.solution import save_solution
        data = copy.deepcopy(self.run_cfg.data)
        problem = dict(data["problem"])
        problem["parameters"] = dict(problem.get("parameters") or {}, **{self.settings.parameter: value})
        data["problem"] = problem
        if warm is not None:
            self._count += 1
            path = os.path.join(self.tmp, f"warm_{self._count}.npz")
            save_solution(warm, path)
            data = with_guess_from(data, path, warm.levels)
        cfg = parse_config(data, f"{self.run_cfg.path} ({self.settings.parameter} = {value:.10g})",
                           self.base_dir)
        cfg.solver["print_level"] = 0
        cfg.text = getattr(self.run_cfg, "text", "")
        return cfg

    def solve(self, value: float, warm):
        from transcription.run import solve
        cfg = self.config(value, warm)
        return cfg, solve(cfg, log=lambda *a, **k: None)


def member_of(index: int, value: float, result, step: float, problem,
              kind: str = "direct") -> ParameterMember:
    s = result.summary
    return ParameterMember(index, float(value), float(s["J"]), float(s["period"]),
                           {k: float(v) for k, v in s.get("design", {}).items()}, s["status"],
                           structure_of(s), list(s.get("active_bounds", [])),
                           int(s.get("n_points", 0)), float(s.get("mesh_error", float("nan"))),
                           float(step), kind, solution=result.solution, summary=s, problem=problem)


def prediction_miss(members: list, u_new: float, m_new: ParameterMember, settings) -> str:
    """Why m_new is not the continuation of the last members ('' if it is): J or the period
    farther from the secant through the last two than `jump` times the change it predicts
    (with a floor of ten times the run's mesh tolerance of the value, at least 1e-6, so that a
    flat branch is not refused its discretization noise)."""
    if len(members) < 2:
        return ""
    a, b = members[-2], members[-1]
    ua, ub = settings.coordinate(a.value), settings.coordinate(b.value)
    c = members[-3] if len(members) >= 3 else None
    for name, key in (("J", "J"), ("period", "period")):
        fa, fb, fn = getattr(a, key), getattr(b, key), getattr(m_new, key)
        slope = (fb - fa) / (ub - ua)
        predicted = fb + slope * (u_new - ub)
        # The parabola through three members says how far a smooth branch bends away from
        # the secant (a branch that turns flat, J' -> 0, bends more than it changes).
        bend = abs(_parabola(members[-3:], key, settings, u_new) - predicted) if c else 0.0
        # The floor: what the mesh tolerance lets J and the period wander (the run's own).
        noise = 10.0 * float(b.summary.get("mesh_tolerance", 1e-7) if b.summary else 1e-7)
        allowed = (settings.jump * abs(slope * (u_new - ub)) + 2.0 * bend
                   + max(noise, 1e-6) * max(abs(fb), 1e-12))
        if abs(fn - predicted) > allowed:
            return (f"{name} = {fn:.10g} is {abs(fn - predicted):.3g} from the secant's "
                    f"{predicted:.10g} (allowed {allowed:.3g})")
    return ""


def continuous(members: list, u_new: float, m_new: ParameterMember, settings,
               factor: float = 10.0) -> bool:
    """J and the period moved by the order of the change the last step's slope predicts: a
    kink (a bound becoming active bends the branch), not a jump to another branch."""
    if len(members) < 2:
        return True
    a, b = members[-2], members[-1]
    du = settings.coordinate(b.value) - settings.coordinate(a.value)
    step = settings.coordinate(m_new.value) - settings.coordinate(b.value)
    for key in ("J", "period"):
        fa, fb, fn = getattr(a, key), getattr(b, key), getattr(m_new, key)
        expected = abs((fb - fa) / du * step) + 1e-6 * max(abs(fb), 1e-12)
        if abs(fn - fb) > factor * expected:
            return False
    return True


def _parabola(ms: list, key: str, settings, u: float) -> float:
    us = [settings.coordinate(m.value) for m in ms]
    return float(np.polyval(np.polyfit(us, [getattr(m, key) for m in ms], 2), u))


def verify_member(m: ParameterMember, tests: str) -> None:
    """The verifier's verdict on one member, with the problem built at its value (tests: full
    adds the direct second variation)."""
    from verify.api import verify_solution
    try:
        rep = verify_solution(m.solution, problem=m.problem, direct_check=tests == "full").report
        m.verdict, m.reason = rep["verdict"], rep["reason"]
    except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        m.verdict, m.reason = "not_verified", f"{type(exc).__name__}: {exc}"


def _events_between(prev: ParameterMember, m: ParameterMember) -> list:
    events = []
    at = {"between": [prev.index, m.index], "values": [prev.value, m.value]}
    if m.structure != prev.structure:
        events.append(dict(at, kind="structure", detail=f"{prev.structure} -> {m.structure}"))
    if m.verdict != prev.verdict:
        events.append(dict(at, kind="verdict", detail=f"{prev.verdict} -> {m.verdict}"))
    if None not in (m.negative_curvature, prev.negative_curvature) and \
            m.negative_curvature != prev.negative_curvature:
        events.append(dict(at, kind="second_order", detail=(
            f"directions of negative curvature of the NLP's reduced Hessian: "
            f"{prev.negative_curvature} -> {m.negative_curvature}"
            + (" (a saddle of the NLP: not a minimum)" if m.negative_curvature > 0 else ""))))
    return events


def _line(m: ParameterMember, name: str) -> str:
    design = "  ".join(f"{k} {v:.10g}" for k, v in m.design.items())
    return (f"[{m.kind[0]}] {m.index:4d}  {name} {m.value:.8g}  J {m.J:.12g}  period {m.period:.8g}"
            f"  {design}  {m.status}  {m.verdict}  step {m.step:.3g}")


class ParameterTrace:
    """The state of a trace: its members, events and folds, and the step."""

    def __init__(self, settings: ParameterSettings, tests: str, problem, log):
        self.settings, self.tests, self.problem, self.log = settings, tests, problem, log
        self.members, self.events, self.folds = [], [], []
        self.stop_reason, self.reached = "", False
        self.t0 = time.perf_counter()

    def add(self, m: ParameterMember, checkpoint=None) -> None:
        if self.tests != "none":
            verify_member(m, self.tests)
        if self.members:
            self.events += _events_between(self.members[-1], m)
        m.seconds = time.perf_counter() - self.t0
        self.members.append(m)
        self.log(_line(m, self.settings.parameter))
        if checkpoint is not None:
            checkpoint(self.result(complete=False))

    def result(self, complete: bool) -> ParameterFamilyResult:
        return ParameterFamilyResult(self.settings, list(self.members), list(self.events),
                                     list(self.folds), self.stop_reason, self.reached, complete,
                                     time.perf_counter() - self.t0, self.problem)


class OutsideConfig(Exception):
    """The start config is not a valid config at a value of the parameter (a mesh break
    beyond a forcing period that shrank, a bound the parameter crosses)."""


def _try_step(solver: MemberSolver, trace: ParameterTrace, u_new: float, h: float):
    """(member, why not) of a step to u_new; member None if the solve itself failed."""
    from core.records import is_stored
    s = trace.settings
    last = trace.members[-1]
    value = s.value(u_new)
    try:
        cfg, result = solver.solve(value, last.solution)
    except ConfigError as exc:        # the start config does not hold there: not a step to retry
        raise OutsideConfig(f"{s.parameter} = {value:.10g}: {exc}") from None
    except (RuntimeError, ValueError, ArithmeticError) as exc:
        return None, f"{type(exc).__name__}: {exc}"
    if not is_stored(result.summary["status"]):
        return None, f"the solve ended {result.summary['status']} ({result.summary.get('message')})"
    m = member_of(len(trace.members), value, result, h, cfg.problem)
    miss = prediction_miss(trace.members, u_new, m, s)
    changed = m.status != "optimal" or m.structure != last.structure
    if miss and not (changed and continuous(trace.members, u_new, m, s)):
        return m, miss      # a jump (to a bound far away is one too), not a change of structure
    if m.status != "optimal":
        return m, f"status {m.status}: " + "; ".join(q.get("reason", "") for q in
                                                      result.summary.get("qualifications", []))
    if m.structure != last.structure:
        return m, f"the structure changed: {last.structure} -> {m.structure}"
    return m, ""


def trace_parameter(run_cfg, settings: ParameterSettings, tests: str = "eigenvalues", log=print,
                    checkpoint=None) -> ParameterFamilyResult:
    """Follow the optimum of run_cfg from its parameter value to settings.to (see the module
    docstring).  An exception leaves with the trace so far as its `partial` attribute."""
    from transcription.run import solve
    from core.records import is_stored
    from problems import identity
    s = settings
    trace = ParameterTrace(s, tests, run_cfg.problem, log)
    try:
        with tempfile.TemporaryDirectory(prefix="parameter-family-") as tmp:
            solver = MemberSolver(run_cfg, s, tmp)
            value0 = float(identity(run_cfg.problem)["parameters"][s.parameter])
            quiet = copy.copy(run_cfg)
            quiet.solver = dict(run_cfg.solver, print_level=0)
            first = solve(quiet, log=lambda *a, **k: None)
            if not is_stored(first.summary["status"]):
                raise RuntimeError(f"the start config's solve failed ({first.summary['status']}: "
                                   f"{first.summary.get('message')})")
            trace.add(member_of(0, value0, first, 0.0, run_cfg.problem), checkpoint)
            _walk(solver, trace, checkpoint)
        return trace.result(complete=True)
    except (KeyboardInterrupt, RuntimeError, ValueError, ArithmeticError) as exc:
        exc.partial = trace.result(complete=False) if trace.members else None
        raise


def _walk(solver: MemberSolver, trace: ParameterTrace, checkpoint) -> None:
    s = trace.settings
    u_end = s.coordinate(s.to)
    direction = 1.0 if u_end > s.coordinate(trace.members[0].value) else -1.0
    h = s.step
    while len(trace.members) < s.max_members:
        u = s.coordinate(trace.members[-1].value)
        if direction * (u_end - u) <= 1e-12 * max(abs(u_end), 1.0):
            trace.reached, trace.stop_reason = True, f"reached {s.parameter} = {s.to:g}"
            return
        h_try = min(h, direction * (u_end - u))
        try:
            m, why = _try_step(solver, trace, u + direction * h_try, h_try)
        except OutsideConfig as exc:
            if h_try / 2 >= s.min_step:       # the edge of where the config holds: closer
                h = h_try / 2
                continue
            trace.stop_reason = f"stopped: the start config is not valid at {exc}"
            return
        if not why:
            trace.add(m, checkpoint)
            if h_try >= h:
                h = min(1.5 * h, s.largest_step)
            continue
        if h_try / 2 >= s.min_step:
            trace.log(f"    step {h_try:.3g} to {s.parameter} = {s.value(u + direction * h_try):.8g} "
                      f"refused ({why}); halved")
            h = h_try / 2
            continue
        if m is not None and not why.startswith(("J ", "period ")):
            # A change of structure (or a qualified solve) that stays at the smallest step
            # is the problem's own: the member is kept, its change an event.
            m.note = why
            trace.add(m, checkpoint)
            continue
        passed = _pass_fold(solver, trace, direction, checkpoint, why)
        if passed:
            trace.stop_reason = passed
            trace.reached = passed.startswith("reached")
            return
        trace.stop_reason = (f"stopped at {s.parameter} = {trace.members[-1].value:.10g}: the step "
                             f"to {s.value(u + direction * h_try):.10g} ({h_try:.3g}) {why}")
        return
    trace.stop_reason = f"{s.max_members} members (continuation.members)"


def _pass_fold(solver, trace, direction, checkpoint, why) -> str:
    """Pseudo-arclength from the last member: the stop reason if it passed a fold, ''
    if it found none."""
    if len(trace.members) < 2:
        return ""
    from .arclength import pass_fold
    return pass_fold(solver, trace, direction, checkpoint, why)


def run_parameter_family(cfg, log=print, checkpoint=None) -> ParameterFamilyResult:
    """The `family` run of a config with continuation.parameter."""
    from problems import identity
    from transcription.config import load_config
    try:
        run_cfg = load_config(cfg.start_config)
    except ConfigError as exc:
        raise ConfigError(cfg.path, "start.config", "a valid run config", str(exc)) from None
    check_parameter(cfg.path, cfg.parameter, identity(run_cfg.problem)["parameters"])
    return trace_parameter(run_cfg, cfg.parameter, cfg.tests, log, checkpoint)
