"""The `family` run: continuation from a start orbit, H = J crossings, and the FamilyResult."""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import numpy as np

from core.checks import ConfigError
from core.solution import SolutionFileError, load_solution
from verify.api import close_orbit, system_for
from verify.hamiltonian import HamiltonianSystem
from verify.shooting import Orbit, shoot
from verify.sufficiency import verify_orbit
from .config import FamilyConfig, check_label_words
from .result import FAMILY_FORMAT, FAMILY_VERSION, LEGACY_FAMILY_FORMATS, Crossing, FamilyResult  # noqa: F401
from .continuation import (ContinuationSettings, Member, continue_family, fixed_H_system, label_name,
                           member_look, numeric_extras)

def period_doubling_start(cfg: FamilyConfig, log=print):
    """The first two-period orbit next to a period-doubling point of a stored family."""
    from problems import ProblemIdentityError, rebuild
    from .bifurcation import locate_period_doubling, switch_to_two_period
    path = cfg.period_doubling
    fam, ident, events = _read_family_file(cfg, path)
    try:
        problem = rebuild(ident, path, cfg.problem_file, cfg.trust_source)
    except ProblemIdentityError as exc:
        raise ConfigError(cfg.path, "start.period_doubling", "a family of a problem this program "
                          "builds", str(exc)) from None
    check_label_words(cfg.path, cfg.settings, problem)
    if cfg.pd_event >= len(events):
        raise ConfigError(cfg.path, "start.event", f"an index below {len(events)} (the family's "
                          "period-doubling points)", cfg.pd_event)
    e = events[cfg.pd_event]
    key = list(zip(fam["branch"].tolist(), fam["index"].tolist()))
    a, b = key.index((e["branch"], e["index"] - 1)), key.index((e["branch"], e["index"]))
    hs = HamiltonianSystem(problem)
    if cfg.integrator:
        hs.integrator = cfg.integrator
    values = np.asarray(fam["level_values"], float)
    v = lambda i: np.concatenate([fam["y0"][i], fam["arc_lengths"][i], [fam["H"][i]]])
    v_bif, Phi, mu = locate_period_doubling(hs, v(a), v(b), values)
    log(f"period doubling at {fam['label_name']} between {fam['label'][a]:.5f} and "
        f"{fam['label'][b]:.5f}: eigenvalue {mu.real:+.10f}{mu.imag:+.1e}j")
    v2, values2, t_new, asym = switch_to_two_period(hs, v_bif, values, cfg.pd_epsilon)
    log(f"two-period branch reached: halves differ by {asym:.3e} in arc length")
    levels = [str(s) for s in fam["levels"]] * 2
    P2 = values2.size
    R, Jac, prop, J = fixed_H_system(hs, v2, values2)
    orbit = Orbit(v2[:hs.n_y], v2[hs.n_y:hs.n_y + P2], values2, levels, J=float(J), H=float(v2[-1]))
    return hs, orbit, None, t_new


FAMILY_ARRAYS = ("branch", "index", "level_values", "y0", "arc_lengths", "H", "label", "label_name",
                 "levels")


def _read_family_file(cfg: FamilyConfig, path: str) -> tuple:
    """(arrays, problem identity, period-doubling events) of a stored family.npz, every
    member checked before it is read (core/npzfile.py); ConfigError if it is not
    a family file of this version."""
    from core.npzfile import CheckedNpz, NpzError
    bad = lambda why: ConfigError(cfg.path, "start.period_doubling", "a family.npz written by "
                                  "this version of family", f"{path}: {why}")
    try:
        with CheckedNpz(path) as z:     # headers checked first: bounded, passive data
            if z.text("format") not in (FAMILY_FORMAT,) + LEGACY_FAMILY_FORMATS or int(z.scalar("format_version", "iu")) != FAMILY_VERSION:
                raise bad("another format or version")
            ident = json.loads(z.text("problem_json"))
            events = [e for e in json.loads(z.text("events_json"))
                      if e["kind"] == "unit_circle" and "period doubling" in e["detail"]]
            for e in events:
                e["branch"], e["index"] = int(e["branch"]), int(e["index"])
            fam = {k: z.get(k) for k in FAMILY_ARRAYS}
    except KeyError as exc:
        raise bad(f"key {exc.args[0]!r} missing") from None
    except (NpzError, TypeError, RecursionError) as exc:
        raise bad(str(exc) or type(exc).__name__) from None
    except (OSError, ValueError) as exc:
        raise bad(type(exc).__name__) from None
    return fam, ident, events


def _start_solution(cfg: FamilyConfig):
    if cfg.start_config:
        from transcription.config import load_config
        from transcription.run import solve
        try:
            run_cfg = load_config(cfg.start_config)
        except ConfigError as exc:
            raise ConfigError(cfg.path, "start.config", "a valid run config", str(exc)) from None
        check_label_words(cfg.path, cfg.settings, run_cfg.problem)    # before the solve
        run_cfg.solver["print_level"] = 0
        res = solve(run_cfg)
        from core.records import is_stored
        if not is_stored(res.summary["status"]):
            raise RuntimeError(f"start.config {cfg.start_config}: the direct solve failed "
                               f"({res.summary['status']})")
        return res.solution     # a qualified one is a start: the family is shot from it
    try:
        return load_solution(cfg.start_solution)
    except SolutionFileError as exc:
        raise ConfigError(cfg.path, "start.solution", "a readable stored solution", str(exc)) from None


def family_blockers(hs) -> list:
    """Why the extremals of a problem do not form a family in H that this continuation can
    follow.  Pinned, fixed-start and free states are fine (shooting closes them as verify does;
    their second-order tests are then not the paper's, and the crossings say so)."""
    pr, out = hs.problem, []
    if getattr(pr, "forced", False):
        out.append(f"the problem is forced (by {pr.clock_name}): its period is fixed")
    if pr.n_p:
        out.append(f"design parameters ({', '.join(pr.design_names)}) move with H as well")
    if hs.control_depends_on_level:
        out.append("the control law depends on the switched level")
    return out


def start_orbit(cfg: FamilyConfig, log=print):
    """The start orbit (shot to H = J, at start.H, or at the stored period) and its system."""
    from problems import ProblemIdentityError
    from transcription.analysis import problem_of
    sol = _start_solution(cfg)
    key = "start.solution" if cfg.start_solution else "start.config"
    try:
        problem = problem_of(sol, cfg.start_solution or cfg.start_config, cfg.problem_file,
                             cfg.trust_source)
    except (ProblemIdentityError, SolutionFileError) as exc:
        raise ConfigError(cfg.path, key, "a solution of a problem this program builds", str(exc)) from None
    check_label_words(cfg.path, cfg.settings, problem)
    if sol.record.active_bounds:
        raise ConfigError(cfg.path, key, "an orbit with no active constraint (continuation shoots "
                          "on the unconstrained Hamiltonian system)", list(sol.record.active_bounds))
    hs = system_for(problem, sol)
    blockers = family_blockers(hs)
    if blockers:
        raise ConfigError(cfg.path, key, "a problem whose extremals form a family in H (without "
                          "design parameters, with a free period; continuation.parameter follows "
                          "the optimum of any problem by direct solves)", "; ".join(blockers))
    if cfg.integrator:
        hs.integrator = cfg.integrator
    if cfg.start_fix == "H":
        y0 = np.concatenate([sol.X[:, 0], sol.lam[:, 0]])
        shot = shoot(hs, y0, sol.durations, sol.level_values, sol.levels, H_target=cfg.start_H)
    else:
        shot = close_orbit(hs, sol, fixed=cfg.start_fix == "period")
    if not shot.success:
        raise RuntimeError(f"the start orbit did not close: {shot.message}")
    return hs, shot.orbit, sol


def locate_crossing(hs: HamiltonianSystem, a: Member, b: Member, values, levels):
    """Free-period shooting (H = J) from the orbit interpolated between two members."""
    fa, fb = a.H - a.J, b.H - b.J
    alpha = fa / (fa - fb) if fa != fb else 0.5
    y0 = a.y0 + alpha * (b.y0 - a.y0)
    d = a.durations + alpha * (b.durations - a.durations)
    return shoot(hs, y0, d, values, levels)


def _member_line(direction: int, m: Member, label: str) -> str:
    shown = "" if label == "period" else f"{label} {m.label:8.5f}  "    # the period comes anyway
    return (f"[{'+' if direction > 0 else '-'}] {m.index:4d}  {shown}"
            f"H {m.H:.10f}  J {m.J:.10f}  H-J {m.H - m.J:+.3e}  period {m.period:.6f}  "
            f"step {m.step:.3g}  newton {m.newton_iterations}")


def _assemble(state: dict) -> FamilyResult:
    """The run so far: one list of members ordered along the family (the decreasing
    branch reversed, then the increasing one), events and branch stops."""
    members, events, stops = [], [], []
    for direction, traced, fam in state["branches"]:
        ms = traced if direction > 0 else traced[::-1]
        if direction > 0 and members:
            ms = ms[1:]                 # the start orbit is already in the list
        members += ms
        if fam is not None:
            events += [dict(e.as_dict(), branch=int(direction)) for e in fam.events]
            stops.append({"branch": int(direction), "reason": fam.stop_reason, **fam.tangent_check})
        else:
            stops.append({"branch": int(direction), "reason": "not finished"})
    return FamilyResult(state.get("hs"), list(state.get("levels", [])), members, events, stops,
                        state.get("values"),
                        list(state["crossings"]), list(state["failed_crossings"]),
                        state.get("start_solution"), state["complete"],
                        time.perf_counter() - state["t0"])


def _trace_branches(cfg, state, orbit, first_step, directions, log, checkpoint, every) -> None:
    hs = state["hs"]
    label = label_name(hs.problem)
    for direction in directions:
        st = ContinuationSettings(**{**cfg.settings.__dict__, "direction": direction})
        traced = []
        state["branches"].append((direction, traced, None))

        def progress(m, direction=direction, traced=traced):
            m.branch = int(direction)
            traced.append(m)
            log(_member_line(direction, m, label))
            if checkpoint is not None and len(traced) % every == 0:
                checkpoint(_assemble(state))
        fam = continue_family(hs, orbit, st, progress, initial_direction=first_step)
        state["branches"][-1] = (direction, traced, fam)


def crossing_pairs(members: list) -> list:
    """Neighbours between which H - J changes sign, and the start if it is a crossing."""
    f = np.array([m.H - m.J for m in members])
    pairs = [(i, i + 1) for i in range(len(members) - 1) if f[i] * f[i + 1] < 0]
    start_idx = [i for i, m in enumerate(members) if m.index == 0][0]
    if abs(f[start_idx]) < 1e-9 * abs(members[start_idx].J):
        pairs = [(i, j) for i, j in pairs if start_idx not in (i, j)] + [(start_idx, start_idx)]
    return sorted(pairs)


def _find_crossings(state: dict, members: list, levels, log) -> None:
    hs, values = state["hs"], state["values"]
    crossings = state["crossings"]
    for i, j in crossing_pairs(members):
        log(f"locating the H = J crossing between members {i} and {j}")
        shot = locate_crossing(hs, members[i], members[j], values, levels)
        if not shot.success:
            state["failed_crossings"].append({"between_members": [i, j], "message": shot.message})
            log(f"H = J crossing between members {i} and {j} did not converge: {shot.message}")
            continue
        if any(np.allclose(shot.orbit.y0, c.orbit.y0, rtol=1e-8, atol=1e-10) for c in crossings):
            continue
        try:
            ver = verify_orbit(hs, shot)
        except KeyboardInterrupt:
            from core import interrupt
            state["failed_crossings"].append(
                {"between_members": [i, j], "J": shot.orbit.J, "period": shot.orbit.period,
                 "message": f"{interrupt.name()} while it was verified (the orbit was closed)"})
            raise
        label, _, view = member_look(hs, shot.orbit.y0, shot.orbit.durations, values, levels)
        extras = numeric_extras(hs.problem, view)
        crossings.append(Crossing(len(crossings), shot.orbit, ver.report, (i, j), label, extras))
        log(f"H = J crossing {len(crossings) - 1}: {label_name(hs.problem)} {label:.5f}  J "
            f"{shot.orbit.J:.12f}  verdict {ver.report['verdict']} ({ver.report['reason']})")


def _test_members(hs, members: list, values, levels) -> None:
    """tests: full.  Members with H != J are not extremals of the free-period problem, so
    they get no verdict: only the Legendre-Clebsch and second-order conditions (ii)-(v),
    as tests of the orbit, with the ones that fail named."""
    for m in members:
        closed = shoot(hs, m.y0, m.durations, values, levels, H_target=m.H)
        rep = verify_orbit(hs, closed, free_period=False, direct_check=False).report
        failing = [k for k, v in rep["conditions"].items() if k != "first_order" and v["pass"] is False]
        m.verdict = "second-order tests pass" if not failing else "fail: " + " ".join(failing)


def run_family(cfg: FamilyConfig, log=print, checkpoint=None, every: int = 10) -> FamilyResult:
    """Trace the family of a config, locate and verify its H = J orbits.

    checkpoint(run) is called with the run so far every `every` members (to store it);
    an exception leaves run_family with the run so far as its `partial` attribute (None
    before the first member), so that nothing traced is lost.
    """
    state = {"t0": time.perf_counter(), "branches": [], "crossings": [], "failed_crossings": [],
             "complete": False}
    try:
        if cfg.period_doubling:
            hs, orbit, sol, first_step = period_doubling_start(cfg, log)
            directions = (1,)        # away from the bifurcation, along the new branch
        else:
            (hs, orbit, sol), first_step, directions = start_orbit(cfg, log), None, cfg.directions
        state.update(hs=hs, values=np.asarray(orbit.level_values, float), start_solution=sol,
                     levels=list(orbit.levels))
        _trace_branches(cfg, state, orbit, first_step, directions, log, checkpoint, every)
        traced = _assemble(state)
        members = traced.members
        if checkpoint is not None:
            checkpoint(traced)
        if cfg.crossings:
            _find_crossings(state, members, orbit.levels, log)
        if cfg.tests == "full":
            _test_members(hs, members, state["values"], orbit.levels)
        state["complete"] = True
        return _assemble(state)
    except (KeyboardInterrupt, RuntimeError, ValueError, ArithmeticError) as exc:
        run = _assemble(state)
        exc.partial = run if run.members else None
        raise


def trace_family(config, log=None, checkpoint=None, every: int = 10,
                 members: int | None = None) -> FamilyResult:
    """The library entry point: a family config (a path or a FamilyConfig) in, a FamilyResult
    out.  members caps the members per branch (the config's continuation.members)."""
    import os
    from .config import load_family_config
    cfg = load_family_config(os.fspath(config)) if isinstance(config, (str, os.PathLike)) else config
    if members is not None:
        cfg.settings.max_members = int(members)
    return run_family(cfg, log or (lambda *a: None), checkpoint, every)
