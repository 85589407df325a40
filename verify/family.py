"""The `family` run: continuation from a start orbit, H = J crossings, stored results."""
from __future__ import annotations

import csv
import io
import json
import os
import time
from dataclasses import dataclass

import numpy as np

from transcription.config import (ConfigError, check_mapping, check_number, check_pair, read_yaml,
                                  resolve_path)
from transcription.solution import SolutionFileError, load_solution, save_solution, write_atomic
from .continuation import (ContinuationSettings, Member, _fixed_H_system, continue_family,
                           orbit_samples)
from .hamiltonian import HamiltonianSystem, N_Y
from .shooting import Orbit, shoot
from .store import orbit_to_solution
from .sufficiency import verify_orbit

FAMILY_FORMAT = "periodic-cruise-family"
FAMILY_VERSION = 1
DIRECTIONS = {"decreasing_mach": (-1,), "increasing_mach": (1,), "both": (-1, 1)}


@dataclass
class FamilyConfig:
    name: str
    path: str
    start_solution: str | None
    start_config: str | None
    start_H: float | None
    directions: tuple
    settings: ContinuationSettings
    tests: str
    crossings: bool
    plots: bool
    text: str = ""
    start_fix: str = "H_equals_J"
    integrator: str = "dop853"
    period_doubling: str | None = None     # a family.npz to branch from
    pd_event: int = 0
    pd_epsilon: float = 0.01


def load_family_config(path: str) -> FamilyConfig:
    src = path
    text, data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(src, "<top>", "a mapping of settings", type(data).__name__)
    check_mapping(src, "", data, {"name", "start", "continuation", "limits", "tests", "crossings",
                                   "output", "integrator"})
    integrator = data.get("integrator", "dop853")
    if integrator not in ("dop853", "cvodes"):
        raise ConfigError(src, "integrator", "dop853 or cvodes", integrator)
    name = data.get("name", os.path.splitext(os.path.basename(path))[0])
    if not isinstance(name, str) or not name or "/" in name:
        raise ConfigError(src, "name", "a non-empty string without '/'", name)
    start = check_mapping(src, "start", data.get("start"),
                          {"solution", "config", "H", "fix", "period_doubling", "event", "epsilon"})
    if sum(k in start for k in ("solution", "config", "period_doubling")) != 1:
        raise ConfigError(src, "start", "exactly one of start.solution, start.config or "
                          "start.period_doubling", start)
    pd_event = check_number(src, "start.event", start.get("event", 0), nonneg=True, integer=True)
    pd_eps = check_number(src, "start.epsilon", start.get("epsilon", 0.01), positive=True)
    base = os.path.dirname(os.path.abspath(path))
    for k in ("solution", "config", "period_doubling"):
        if k in start:
            if not isinstance(start[k], str) or not start[k]:
                raise ConfigError(src, f"start.{k}", "a path", start[k])
            start[k] = resolve_path(base, start[k])
    start_H = check_number(src, "start.H", start["H"]) if start.get("H") is not None else None
    fix = start.get("fix", "H" if start_H is not None else "H_equals_J")
    if fix not in ("H_equals_J", "H", "period"):
        raise ConfigError(src, "start.fix", "H_equals_J, H or period (what closes the start orbit)", fix)
    if fix == "H" and start_H is None:
        raise ConfigError(src, "start.H", "a number when start.fix is H", show_got=False)
    c = check_mapping(src, "continuation", data.get("continuation"),
                       {"direction", "step", "min_step", "max_step", "members"})
    direction = c.get("direction", "both")
    if direction not in DIRECTIONS:
        raise ConfigError(src, "continuation.direction", f"one of {list(DIRECTIONS)}", direction)
    st = ContinuationSettings()
    for k, attr in (("step", "step"), ("min_step", "min_step"), ("max_step", "max_step")):
        if k in c:
            setattr(st, attr, check_number(src, f"continuation.{k}", c[k], positive=True))
    if "members" in c:
        st.max_members = check_number(src, "continuation.members", c["members"], positive=True,
                                 integer=True)
    if not st.min_step <= st.step <= st.max_step:
        raise ConfigError(src, "continuation.step", "min_step <= step <= max_step", st.step)
    lim = check_mapping(src, "limits", data.get("limits"), {"mach", "H"})
    if "mach" in lim:
        st.mach_range = check_pair(src, "limits.mach", lim["mach"])
    if "H" in lim:
        st.H_range = check_pair(src, "limits.H", lim["H"])
    tests = data.get("tests", "eigenvalues")
    if tests not in ("eigenvalues", "full"):
        raise ConfigError(src, "tests", "eigenvalues or full", tests)
    crossings = data.get("crossings", True)
    if not isinstance(crossings, bool):
        raise ConfigError(src, "crossings", "true or false", crossings)
    out = check_mapping(src, "output", data.get("output"), {"plots"})
    plots = out.get("plots", True)
    if not isinstance(plots, bool):
        raise ConfigError(src, "output.plots", "true or false", plots)
    for k in ("solution", "config", "period_doubling"):
        if k in start and not os.path.isfile(start[k]):
            raise ConfigError(src, f"start.{k}", "an existing file (relative paths are relative "
                              "to the config's folder)", start[k])
    return FamilyConfig(name, path, start.get("solution"), start.get("config"), start_H,
                        DIRECTIONS[direction], st, tests, crossings, plots, text, fix, integrator,
                        start.get("period_doubling"), pd_event, pd_eps)


def period_doubling_start(cfg: FamilyConfig, log=print):
    """The first two-period orbit next to a period-doubling point of a stored family."""
    from transcription.analysis import rebuild_model
    from transcription.solution import ModelIdentityError
    from .bifurcation import locate_period_doubling, switch_to_two_period
    path = cfg.period_doubling
    try:
        with np.load(path, allow_pickle=False) as z:
            fam = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(cfg.path, "start.period_doubling", "a readable family.npz",
                          f"{path}: {type(exc).__name__}") from None
    if str(fam.get("format", "")) != FAMILY_FORMAT:
        raise ConfigError(cfg.path, "start.period_doubling", "a family.npz written by family", path)
    events = [e for e in json.loads(str(fam["events_json"]))
              if e["kind"] == "unit_circle" and "period doubling" in e["detail"]]
    if cfg.pd_event >= len(events):
        raise ConfigError(cfg.path, "start.event", f"an index below {len(events)} (the family's "
                          "period-doubling points)", cfg.pd_event)
    e = events[cfg.pd_event]
    key = list(zip(fam["branch"].tolist(), fam["index"].tolist()))
    a, b = key.index((e["branch"], e["index"] - 1)), key.index((e["branch"], e["index"]))
    if "model_json" not in fam:
        raise ConfigError(cfg.path, "start.period_doubling", "a family.npz that records its model "
                          "(written by this version of family)", path)
    try:
        model = rebuild_model(json.loads(str(fam["model_json"])), path)
    except ModelIdentityError as exc:
        raise ConfigError(cfg.path, "start.period_doubling", "a family of a model this program "
                          "builds", str(exc)) from None
    hs = HamiltonianSystem(model)
    hs.integrator = cfg.integrator
    thrust = np.asarray(fam["thrust"], float)
    v = lambda i: np.concatenate([fam["y0"][i], fam["arc_lengths"][i], [fam["H"][i]]])
    v_bif, Phi, mu = locate_period_doubling(hs, v(a), v(b), thrust)
    log(f"period doubling at M between {fam['peak_altitude_mach'][a]:.5f} and "
        f"{fam['peak_altitude_mach'][b]:.5f}: eigenvalue {mu.real:+.10f}{mu.imag:+.1e}j")
    v2, thrust2, t_new, asym = switch_to_two_period(hs, v_bif, thrust, cfg.pd_epsilon)
    log(f"two-period branch reached: halves differ by {asym:.3e} in arc length")
    levels = ["max" if T == model.params.T_max else "min" for T in thrust2]
    P2 = thrust2.size
    R, Jac, prop, J = _fixed_H_system(hs, v2, thrust2)
    orbit = Orbit(v2[:N_Y], v2[N_Y:N_Y + P2], thrust2, levels, J=float(J), H=float(v2[-1]))
    return hs, orbit, None, t_new


def start_orbit(cfg: FamilyConfig, log=print):
    """The start orbit (shot to H = J, or to start.H) and its Hamiltonian system."""
    from transcription.analysis import model_of
    from transcription.solution import ModelIdentityError
    if cfg.start_config:
        from transcription.config import load_config
        from transcription.run import solve
        try:
            run_cfg = load_config(cfg.start_config)
        except ConfigError as exc:
            raise ConfigError(cfg.path, "start.config", "a valid run config", str(exc)) from None
        run_cfg.solver["print_level"] = 0
        res = solve(run_cfg)
        if res.summary["status"] != "optimal":
            raise RuntimeError(f"start.config {cfg.start_config}: the direct solve failed "
                               f"({res.summary['status']})")
        sol = res.solution
    else:
        try:
            sol = load_solution(cfg.start_solution)
        except SolutionFileError as exc:
            raise ConfigError(cfg.path, "start.solution", "a readable stored solution", str(exc)) from None
    try:
        hs = HamiltonianSystem(model_of(sol, cfg.start_solution or cfg.start_config))
    except ModelIdentityError as exc:
        raise ConfigError(cfg.path, "start.solution", "a solution of a model this program builds",
                          str(exc)) from None
    hs.integrator = cfg.integrator
    y0 = np.concatenate([sol.X[:, 0], sol.lam[:, 0]])
    # The start orbit is closed as asked: free period (H = J), at a given H, or at the
    # stored period (a fixed-period direct solution, e.g. on the spherical Earth).
    shot = shoot(hs, y0, sol.durations, sol.thrust, sol.thrust_levels,
                 H_target=cfg.start_H if cfg.start_fix == "H" else None,
                 period_target=sol.period if cfg.start_fix == "period" else None)
    if not shot.success:
        raise RuntimeError(f"the start orbit did not close: {shot.message}")
    return hs, shot.orbit, sol


@dataclass
class Crossing:
    """A free-period (H = J) orbit of the family, verified."""

    index: int
    orbit: Orbit
    report: dict
    between: tuple
    peak_altitude_mach: float
    min_energy_bar: float
    J_steady: float

    @property
    def saving_percent(self) -> float:
        return 100.0 * (1.0 - self.orbit.J / self.J_steady)

    def as_dict(self) -> dict:
        return {"peak_altitude_mach": self.peak_altitude_mach, "J": self.orbit.J,
                "H": self.orbit.H, "period": self.orbit.period,
                "switch_ranges": [float(v) for v in self.orbit.switch_ranges],
                "saving_percent": self.saving_percent, "J_steady": self.J_steady,
                "min_specific_energy_bar": self.min_energy_bar,
                "verdict": self.report["verdict"], "reason": self.report["reason"],
                "between_members": list(self.between),
                "eigenvalues": self.report["eigenvalues"],
                "switch_curvature": [c["J_riri"] for c in self.report["switch_curvature"]],
                "riccati_bounded": self.report["conditions"]["riccati"]["pass"],
                "closure": self.report["closure"]}


def steady_J(model, min_energy_bar: float) -> float:
    """The steady-cruise reference: nu D_min / a (flat), or the best at the orbit's
    minimum specific energy (spherical, the paper's Fig. 8)."""
    from problems import flat_steady_cost, steady_cruise_at_energy
    if model.earth == "flat":
        return flat_steady_cost(model)
    return steady_cruise_at_energy(model, min_energy_bar).J


def member_steady_J(model, m: Member) -> float:
    """steady_J of a member, computed once (a family is stored every few members)."""
    if not np.isfinite(m.J_steady):
        m.J_steady = steady_J(model, m.min_energy_bar)
    return m.J_steady


def locate_crossing(hs: HamiltonianSystem, a: Member, b: Member, thrust, levels):
    """Free-period shooting (H = J) from the orbit interpolated between two members."""
    fa, fb = a.H - a.J, b.H - b.J
    alpha = fa / (fa - fb) if fa != fb else 0.5
    y0 = a.y0 + alpha * (b.y0 - a.y0)
    d = a.durations + alpha * (b.durations - a.durations)
    return shoot(hs, y0, d, thrust, levels)


def _family_start(cfg: FamilyConfig, log):
    """(hs, start orbit, start solution, first-step direction, branch directions)."""
    if cfg.period_doubling:
        hs, orbit, sol, first_step = period_doubling_start(cfg, log)
        return hs, orbit, sol, first_step, (1,)      # away from the bifurcation, on the new branch
    hs, orbit, sol = start_orbit(cfg, log)
    return hs, orbit, sol, None, cfg.directions


def _member_line(direction: int, m: Member) -> str:
    return (f"[{'+' if direction > 0 else '-'}] {m.index:4d}  M {m.peak_altitude_mach:8.5f}  "
            f"H {m.H:.10f}  J {m.J:.10f}  H-J {m.H - m.J:+.3e}  r_p {m.period:.6f}  "
            f"step {m.step:.3g}  newton {m.newton_iterations}")


def _assemble(state: dict) -> dict:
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
    return {"hs": state.get("hs"), "members": members, "events": events, "stops": stops,
            "thrust": state.get("thrust"), "crossings": list(state["crossings"]),
            "failed_crossings": list(state["failed_crossings"]),
            "start_solution": state.get("start_solution"), "complete": state["complete"],
            "seconds": time.perf_counter() - state["t0"]}


def _trace_branches(cfg: FamilyConfig, state: dict, orbit, first_step, directions, log,
                    checkpoint, every: int) -> None:
    hs = state["hs"]
    for direction in directions:
        st = ContinuationSettings(**{**cfg.settings.__dict__, "direction": direction})
        traced = []
        state["branches"].append((direction, traced, None))

        def progress(m, direction=direction, traced=traced):
            m.branch = int(direction)
            traced.append(m)
            log(_member_line(direction, m))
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
    hs, thrust = state["hs"], state["thrust"]
    crossings = state["crossings"]
    for i, j in crossing_pairs(members):
        shot = locate_crossing(hs, members[i], members[j], thrust, levels)
        if not shot.success:
            state["failed_crossings"].append({"between_members": [i, j], "message": shot.message})
            log(f"H = J crossing between members {i} and {j} did not converge: {shot.message}")
            continue
        if any(np.allclose(shot.orbit.y0, c.orbit.y0, rtol=1e-8, atol=1e-10) for c in crossings):
            continue
        ver = verify_orbit(hs, shot)
        M_peak, e_min, *_ = orbit_samples(hs, shot.orbit.y0, shot.orbit.durations, thrust)
        crossings.append(Crossing(len(crossings), shot.orbit, ver.report, (i, j), M_peak, e_min,
                                  steady_J(hs.model, e_min)))
        log(f"H = J crossing {len(crossings) - 1}: M {M_peak:.5f}  J {shot.orbit.J:.12f}  "
            f"verdict {ver.report['verdict']} ({ver.report['reason']})")


def _test_members(hs, members: list, thrust, levels) -> None:
    """tests: full.  Members with H != J are not extremals of the free-period problem, so
    they get no verdict: only the Legendre-Clebsch and second-order conditions (ii)-(v),
    as tests of the orbit, with the ones that fail named."""
    for m in members:
        closed = shoot(hs, m.y0, m.durations, thrust, levels, H_target=m.H)
        rep = verify_orbit(hs, closed, free_period=False, direct_check=False).report
        failing = [k for k, v in rep["conditions"].items() if k != "first_order" and not v["pass"]]
        m.verdict = "second-order tests pass" if not failing else "fail: " + " ".join(failing)


def run_family(cfg: FamilyConfig, log=print, checkpoint=None, every: int = 10) -> dict:
    """Trace the family of a config, locate and verify its H = J orbits.

    checkpoint(run) is called with the run so far every `every` members (to store it);
    a KeyboardInterrupt leaves run_family with the run so far as its `partial`
    attribute (None before the first member), so that nothing traced is lost.
    """
    state = {"t0": time.perf_counter(), "branches": [], "crossings": [], "failed_crossings": [],
             "complete": False}
    try:
        hs, orbit, sol, first_step, directions = _family_start(cfg, log)
        state.update(hs=hs, thrust=np.asarray(orbit.thrust, float), start_solution=sol)
        _trace_branches(cfg, state, orbit, first_step, directions, log, checkpoint, every)
        members = _assemble(state)["members"]
        if checkpoint is not None:
            checkpoint(_assemble(state))
        if cfg.crossings:
            _find_crossings(state, members, orbit.thrust_levels, log)
        if cfg.tests == "full":
            _test_members(hs, members, state["thrust"], orbit.thrust_levels)
        state["complete"] = True
        return _assemble(state)
    except BaseException as exc:
        if isinstance(exc, (KeyboardInterrupt, RuntimeError, ValueError, ArithmeticError)):
            run = _assemble(state)
            exc.partial = run if run["members"] else None
        raise


def family_summary(run: dict) -> dict:
    ms = run["members"]
    return {
        "complete": bool(run.get("complete", True)),
        "members": len(ms),
        "crossings": [c.as_dict() for c in run["crossings"]],
        "failed_crossings": run["failed_crossings"],
        "folds": [e["peak_altitude_mach"] for e in run["events"] if e["kind"] == "fold_in_mach"],
        "unit_circle_events": [e for e in run["events"] if e["kind"] == "unit_circle"],
        "switch_structure_events": [e for e in run["events"] if e["kind"] == "switch_structure"],
        "branches": run["stops"],
        "mach_range": [float(min(m.peak_altitude_mach for m in ms)),
                       float(max(m.peak_altitude_mach for m in ms))],
        "max_closure": float(max(m.closure for m in ms)),
        "max_H_variation": float(max(m.H_variation for m in ms)),
        "min_H_CL_CL": float(min(m.min_H_uu for m in ms)),
        "legendre_clebsch_events": [e for e in run["events"] if e["kind"] == "legendre_clebsch"],
        "seconds": run["seconds"],
        "seconds_per_member": run["seconds"] / max(len(ms), 1),
    }


def write_family(run: dict, cfg: FamilyConfig, out: str) -> dict:
    """Write family.npz, family.csv, crossings/<k>/ and summary.json atomically."""
    os.makedirs(out, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **family_arrays(run))
    write_atomic(os.path.join(out, "family.npz"), buf.getvalue())
    write_atomic(os.path.join(out, "family.csv"), family_csv(run).encode())
    summary = family_summary(run)
    for c, entry in zip(run["crossings"], summary["crossings"]):
        d = os.path.join(out, "crossings", str(c.index))
        sol = orbit_to_solution(run["hs"], c.orbit, stats={"family": cfg.name,
                                                           "between_members": list(c.between)},
                                config_text=cfg.text)
        save_solution(sol, os.path.join(d, "solution.npz"))
        write_atomic(os.path.join(d, "verification.json"),
                     (json.dumps(c.report, indent=2, default=float) + "\n").encode())
        entry["solution"] = os.path.join(d, "solution.npz")
    write_atomic(os.path.join(out, "summary.json"),
                 (json.dumps(summary, indent=2, default=float) + "\n").encode())
    return summary


def family_arrays(run: dict) -> dict:
    ms = run["members"]
    ev = np.array([m.eigenvalues for m in ms])
    return {
        "format": np.array(FAMILY_FORMAT), "format_version": np.array(FAMILY_VERSION),
        "index": np.array([m.index for m in ms]), "s": np.array([m.s for m in ms]),
        "branch": np.array([m.branch for m in ms]),
        "thrust": np.asarray(run["thrust"], float),
        "H": np.array([m.H for m in ms]), "J": np.array([m.J for m in ms]),
        "period": np.array([m.period for m in ms]),
        "arc_lengths": np.array([m.durations for m in ms]),
        "switch_ranges": np.array([m.switch_ranges for m in ms]),
        "y0": np.array([m.y0 for m in ms]),
        "peak_altitude_mach": np.array([m.peak_altitude_mach for m in ms]),
        "min_energy_bar": np.array([m.min_energy_bar for m in ms]),
        "min_H_CL_CL": np.array([m.min_H_uu for m in ms]),
        "J_steady": np.array([member_steady_J(run["hs"].model, m) for m in ms]),
        "eigenvalues_real": ev.real, "eigenvalues_imag": ev.imag,
        "closure": np.array([m.closure for m in ms]),
        "H_variation": np.array([m.H_variation for m in ms]),
        "newton_iterations": np.array([m.newton_iterations for m in ms]),
        "member_tests": np.array([m.verdict or "" for m in ms]),
        "events_json": np.array(json.dumps(run["events"])),
        "earth": np.array(run["hs"].model.earth),
        "model_json": np.array(json.dumps(run["hs"].model.identity(), sort_keys=True)),
        "parameters_json": np.array(json.dumps(run["hs"].model.params.as_dict())),
        "crossing_mach": np.array([c.peak_altitude_mach for c in run["crossings"]]),
        "crossing_J": np.array([c.orbit.J for c in run["crossings"]]),
        "crossing_H": np.array([c.orbit.H for c in run["crossings"]]),
    }


def family_csv(run: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    P = len(run["members"][0].durations)
    w.writerow(["index", "s", "H", "J", "H_minus_J", "period"] + [f"arc{k}" for k in range(P)]
               + [f"switch{k}" for k in range(P - 1)]
               + ["peak_altitude_mach", "min_energy_bar", "min_H_CL_CL", "closure", "H_variation",
                  "newton_iterations"] + [f"eig{k}_{p}" for k in range(6) for p in ("re", "im")]
               + ["member_tests"])
    for m in run["members"]:
        w.writerow([m.index, f"{m.s:.10g}", f"{m.H:.15g}", f"{m.J:.15g}", f"{m.H - m.J:.6e}",
                    f"{m.period:.15g}"] + [f"{d:.15g}" for d in m.durations]
                   + [f"{v:.15g}" for v in m.switch_ranges]
                   + [f"{m.peak_altitude_mach:.10g}", f"{m.min_energy_bar:.10g}",
                      f"{m.min_H_uu:.6g}", f"{m.closure:.3e}",
                      f"{m.H_variation:.3e}", m.newton_iterations]
                   + [f"{v:.12g}" for z in m.eigenvalues for v in (z.real, z.imag)]
                   + [m.verdict or ""])
    return buf.getvalue()
