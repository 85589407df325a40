"""YAML run configurations of the `optimize` command, checked key by key.

Every error is a ConfigError whose message is one line naming the file,
the key and what was expected.  The problem is built while the config is
checked, so that bounds, phases and guesses are checked against its names.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

from problems import ProblemError, ProblemSpec, build_problem
from problems.loader import BUILTINS, DEFAULT_BUILTIN, default_parameters, load_module
from problems.sources import provided_source
from core.checks import (BOOLEAN_HINT, ConfigError, check_bool, check_document, check_mapping, check_number,
                     check_pair, check_path, check_run_name, check_string, read_yaml, resolve_path)
from .refine import RefinementSettings

TOP_KEYS = {"name", "problem", "phases", "mesh", "bounds", "guess", "solver", "output", "structure",
            "scaling"}
MESH_KEYS = {"segments", "degree", "tolerance", "refine", "min_degree", "max_degree", "max_passes",
             "breaks", "controls"}
SOLVER_KEYS = {"tol": float, "acceptable_tol": float, "max_iter": int, "print_level": int,
               "constr_viol_tol": float, "mu_strategy": str, "hessian_approximation": str,
               "linear_solver": str, "nlp_scaling_method": str, "bound_relax_factor": float}
GUESS_KEYS = {"period", "states", "controls", "design", "phase_fractions", "fix_period_first", "from",
              "steady"}
WAVE_KEYS = {"mean", "amplitude", "phase", "drift"}


@dataclass
class PhaseConfig:
    level: str
    segments: int
    degree: int


@dataclass
class GuessConfig:
    """How the initial guess is built.

    Generic: `period`, and for each state or control a constant or a wave
    mean + amplitude cos(2 pi s/s_p + phase) + drift s/s_p; `design` values;
    `phase_fractions` of the period per arc.  Problem keys (the cruise's
    steady-cruise guess) go to the problem's guess hook, in `extra`.  Or a
    stored solution (`source`), interpolated onto the new mesh.
    """

    period: float | None = None
    states: dict = field(default_factory=dict)
    controls: dict = field(default_factory=dict)
    design: dict = field(default_factory=dict)
    phase_fractions: list | None = None
    extra: dict = field(default_factory=dict)
    fix_period_first: bool = True
    source: str | None = None
    steady: bool = False             # from the optimal steady state and its pi-test


@dataclass
class StructureConfig:
    """The single-phase free-switched NLP that finds the arcs (phases: auto)."""

    segments: int = 24
    degree: int = 5
    min_arc_fraction: float = 0.02


@dataclass
class RunConfig:
    name: str
    path: str
    problem: Any                    # PeriodicProblem
    phases: list
    bounds: dict
    guess: GuessConfig
    solver: dict
    plots: bool
    text: str = ""
    auto_structure: bool = False
    structure: StructureConfig = field(default_factory=StructureConfig)
    mesh_segments: int = 8
    mesh_degree: int = 8
    refinement: RefinementSettings = field(default_factory=RefinementSettings)
    scaling: dict | None = field(default_factory=dict)
    data: dict = field(default_factory=dict)
    mesh_breaks: tuple = ()          # segment boundaries, as fractions of a fixed period
    mesh_controls: str = "points"    # or "piecewise_constant": one value per segment

    @property
    def levels(self) -> list:
        return [ph.level for ph in self.phases]

    @property
    def spec(self) -> ProblemSpec:
        return self.problem.spec


# -- problem ------------------------------------------------------------------------------

def _problem_spec(src, raw, base_dir) -> ProblemSpec:
    raw = {} if raw is None else raw
    # A builtin takes its own options; with a file, a builtin's option is named as such.
    names_builtin = isinstance(raw, dict) and "file" not in raw
    builtin_options = _builtin_options(src, raw.get("builtin", DEFAULT_BUILTIN)) if names_builtin else {}
    known = set(builtin_options) if names_builtin else \
        {k for b in BUILTINS for k in _builtin_options(src, b)}
    problem = check_mapping(src, "problem", raw, {"builtin", "file", "parameters"} | known)
    if "file" in problem and "builtin" in problem:
        raise ConfigError(src, "problem", "either problem.file or problem.builtin, not both",
                          show_got=False)
    if "file" in problem:
        # A sweep's worker builds the source the sweep read, never a file of its own disk.
        provided = provided_source(resolve_path(base_dir, problem["file"])) \
            if isinstance(problem["file"], str) else None
        path = check_path(src, "problem.file", problem["file"], base_dir, must_exist=provided is None,
                          what="a problem file (.py)")
        extra = sorted(set(problem) - {"file", "parameters"})
        if extra:
            raise ConfigError(src, f"problem.{extra[0]}", f"no {extra[0]} key with a problem file "
                              "(it is an option of a builtin problem)", show_got=False)
        return ProblemSpec(file=path)
    builtin = problem.get("builtin", DEFAULT_BUILTIN)
    spec = ProblemSpec(builtin=builtin)
    for key, choices in builtin_options.items():
        if key in problem:
            spec.options[key] = check_string(src, f"problem.{key}", problem[key], choices)
    return spec


def _builtin_options(src, builtin) -> dict:
    """A builtin problem's own keys of the problem section, with their choices."""
    if builtin not in BUILTINS:
        raise ConfigError(src, "problem.builtin", f"one of {sorted(BUILTINS)}", builtin)
    return dict(getattr(load_module(ProblemSpec(builtin=builtin)), "OPTIONS", {}))


def build_from_config(src, data: dict, base_dir: str):
    """The PeriodicProblem a run config names, with its parameter overrides checked."""
    raw = data.get("problem")
    spec = _problem_spec(src, raw, base_dir)
    key = "problem.file" if spec.file else "problem.builtin"
    try:
        defaults = default_parameters(load_module(spec), spec.file or spec.builtin)
    except ProblemError as exc:
        raise ConfigError(src, key, "a problem file that imports and defines PARAMETERS and build(p)",
                          str(exc)) from None
    overrides = check_mapping(src, "problem.parameters", (raw or {}).get("parameters"), set(defaults))
    spec.parameters = {k: check_number(src, f"problem.parameters.{k}", v) for k, v in overrides.items()}
    try:
        return build_problem(spec)
    except ProblemError as exc:
        # Name the parameter when the problem's message names exactly one of those set here.
        named = [k for k in overrides if f"'{k}'" in str(exc)]
        where = f"problem.parameters.{named[0]}" if len(named) == 1 else (
            "problem.parameters" if overrides else key)
        raise ConfigError(src, where, "parameters the problem accepts" if overrides else
                          "a problem that builds", str(exc)) from None


# -- mesh and phases ------------------------------------------------------------------------

def _mesh(src, data):
    """The per-phase defaults and the refinement settings.  Every run estimates its mesh
    error and compares it with mesh.tolerance (default 1e-6); mesh.refine: false keeps
    the mesh as given (the estimate and the status still speak of it)."""
    mesh = check_mapping(src, "mesh", data.get("mesh"), MESH_KEYS)
    segs = check_number(src, "mesh.segments", mesh.get("segments", 8), positive=True, integer=True)
    deg = check_number(src, "mesh.degree", mesh.get("degree", 8), positive=True, integer=True)
    refinement = RefinementSettings()
    if "tolerance" in mesh:
        refinement.tolerance = check_number(src, "mesh.tolerance", mesh["tolerance"], positive=True)
    if "refine" in mesh:
        refinement.refine = check_bool(src, "mesh.refine", mesh["refine"])
    for k in ("min_degree", "max_degree", "max_passes"):
        if k in mesh:
            if not refinement.refine:
                raise ConfigError(src, f"mesh.{k}", "no refinement setting with mesh.refine: false",
                                  mesh[k])
            setattr(refinement, k, check_number(src, f"mesh.{k}", mesh[k], positive=True, integer=True))
    if refinement.min_degree > refinement.max_degree:
        raise ConfigError(src, "mesh.min_degree", f"at most mesh.max_degree = {refinement.max_degree}",
                          refinement.min_degree)
    return segs, deg, refinement


def _scaling(src, data, problem):
    """scaling: false (the NLP unscaled) or a mapping of overrides of the automatic scales."""
    raw = data.get("scaling")
    if raw is False:
        return None
    names = problem.bound_names() | {"time", "objective"}
    raw = check_mapping(src, "scaling", raw, names)
    return {k: check_number(src, f"scaling.{k}", v, positive=True) for k, v in raw.items()}


def _structure(src, data, auto: bool) -> StructureConfig:
    sc = StructureConfig()
    raw = check_mapping(src, "structure", data.get("structure"), {"segments", "degree", "min_arc_fraction"})
    if raw and not auto:
        raise ConfigError(src, "structure", "phases: auto (structure detection settings)", show_got=False)
    for k in ("segments", "degree"):
        if k in raw:
            setattr(sc, k, check_number(src, f"structure.{k}", raw[k], positive=True, integer=True))
    if "min_arc_fraction" in raw:
        sc.min_arc_fraction = check_number(src, "structure.min_arc_fraction", raw["min_arc_fraction"],
                                           nonneg=True)
    return sc


def _phases(src, data, problem, segs, deg) -> list:
    levels = list(problem.levels)
    if not problem.switched:
        if "phases" in data:
            raise ConfigError(src, "phases", "no phases key: the problem has no switched symbol, so "
                              "its orbit is one smooth arc", show_got=False)
        return [PhaseConfig("", segs, deg)]
    if "phases" not in data:
        raise ConfigError(src, "phases", f"a list of levels such as {levels}, or auto", show_got=False)
    raw = data["phases"]
    if raw == "auto":
        return []
    if not isinstance(raw, list) or not raw:
        raise ConfigError(src, "phases", f"a non-empty list of levels such as {levels}, or auto", raw)
    phases = [_phase(src, f"phases[{i}]", item, levels, problem, segs, deg) for i, item in enumerate(raw)]
    _check_alternation(src, phases, problem)
    return phases


def _phase(src, key, item, levels, problem, segs, deg) -> PhaseConfig:
    if isinstance(item, bool):
        raise ConfigError(src, key, f"a level of {problem.switched_name}, one of {levels}"
                          + BOOLEAN_HINT, item)
    # A problem may name the level in its own word (problem.level_key).
    own = problem.level_key
    item = check_mapping(src, key, {"level": item} if isinstance(item, str) else item,
                         {"level", "segments", "degree"} | ({own} if own else set()))
    level = item.get("level", item.get(own))
    if level not in levels:
        raise ConfigError(src, f"{key}.{own if own in item else 'level'}",
                          f"a level of {problem.switched_name}, one of {levels}"
                          + (BOOLEAN_HINT if isinstance(level, bool) else ""), level)
    return PhaseConfig(
        level, check_number(src, f"{key}.segments", item.get("segments", segs), positive=True, integer=True),
        check_number(src, f"{key}.degree", item.get("degree", deg), positive=True, integer=True))


def _check_alternation(src, phases, problem) -> None:
    """Adjacent arcs differ in level, except that the last may continue the first across the
    period's end (a wrapped list such as [off, on, off]) when a state fixes the start: then
    s = 0 lies inside that arc, where the pinned state puts it."""
    pinned = any(b.fixes_start for b in problem.boundary.values())
    for i in range(1, len(phases)):
        if phases[i].level == phases[i - 1].level:
            raise ConfigError(src, f"phases[{i}]", "levels that alternate around the orbit (adjacent "
                              "arcs of the same level are one arc)", phases[i].level)
    if len(phases) > 1 and phases[0].level == phases[-1].level:
        if len(phases) == 2 or not pinned:
            raise ConfigError(src, f"phases[{len(phases) - 1}]", "a level other than the first arc's: "
                              "a list may wrap (last arc = first arc's level) only with a state whose "
                              "initial value is fixed; otherwise start the list at a switch",
                              phases[-1].level)


# -- bounds, guess, solver -------------------------------------------------------------------

def _bounds(src, data, problem) -> dict:
    allowed = problem.bound_names() | {"phase_duration", "period"}
    raw = check_mapping(src, "bounds", data.get("bounds"), allowed)
    bounds = {k: check_pair(src, f"bounds.{k}", v) for k, v in raw.items()}
    if "phase_duration" in bounds and bounds["phase_duration"][0] <= 0:
        raise ConfigError(src, "bounds.phase_duration", "a positive lower bound",
                          list(bounds["phase_duration"]))
    if "period" in bounds and bounds["period"][0] <= 0:
        raise ConfigError(src, "bounds.period", "a positive lower bound", list(bounds["period"]))
    return bounds


def _breaks(src, data, bounds: dict, phases, auto: bool) -> tuple:
    """mesh.breaks: times where segments must meet (a kink of the forcing, such as sunrise
    and sunset), for a single-arc orbit of fixed period; returned as fractions of it."""
    raw = (data.get("mesh") or {}).get("breaks")
    if raw is None:
        return ()
    lo, hi = bounds.get("period", (None, None))
    if lo is None or lo != hi or auto or (phases and len(phases) != 1):
        raise ConfigError(src, "mesh.breaks", "times inside a fixed period (bounds.period [T, T], "
                          "or a forced problem's) of a single-arc orbit", raw)
    if not isinstance(raw, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                            and 0 < v < lo for v in raw):
        raise ConfigError(src, "mesh.breaks", f"a list of times strictly between 0 and the period "
                          f"{lo:g}", raw)
    return tuple(sorted({float(v) / lo for v in raw}))


def _forced_bounds(src, problem, bounds: dict) -> dict:
    """A forced problem's period is its forcing's: held fixed (bounds.period lower = upper,
    or the problem's forcing_period); its clock gets a box that can never bind."""
    if not problem.forced:
        return bounds
    T = problem.forcing_period
    if "period" in bounds:
        lo, hi = bounds["period"]
        if lo != hi or (T is not None and abs(lo - T) > 1e-12 * T):
            raise ConfigError(src, "bounds.period", "a fixed period [T, T] (a forced problem's "
                              "period is its forcing's" + (f": {T:.12g})" if T is not None else ")"),
                              list(bounds["period"]))
        T = lo
    if T is None:
        raise ConfigError(src, "bounds.period", f"a fixed period [T, T]: the problem is forced "
                          f"(its expressions depend on {problem.clock_name}) and gives no "
                          "forcing_period", show_got=False)
    out = dict(bounds, period=(T, T))
    out.setdefault(problem.clock_name, (-T, 2 * T))
    return out


def _wave(src, key, value):
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return {"mean": check_number(src, key, value)}
    entry = check_mapping(src, key, value, WAVE_KEYS)
    return {k: check_number(src, f"{key}.{k}", v) for k, v in entry.items()}


def _guess(src, data, problem, base_dir, n_phases) -> GuessConfig:
    g = check_mapping(src, "guess", data.get("guess"), GUESS_KEYS | set(problem.guess_keys))
    guess = GuessConfig()
    if "period" in g:
        guess.period = check_number(src, "guess.period", g["period"], positive=True)
    for kind, names in (("states", problem.state_names), ("controls", problem.control_names)):
        entries = check_mapping(src, f"guess.{kind}", g.get(kind), set(names))
        setattr(guess, kind, {n: _wave(src, f"guess.{kind}.{n}", v) for n, v in entries.items()})
    design = check_mapping(src, "guess.design", g.get("design"), set(problem.design_names))
    guess.design = {n: check_number(src, f"guess.design.{n}", v) for n, v in design.items()}
    if "phase_fractions" in g:
        fr = g["phase_fractions"]
        if (not isinstance(fr, list) or len(fr) != n_phases or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in fr)
                or abs(sum(fr) - 1.0) > 1e-9):
            raise ConfigError(src, "guess.phase_fractions", f"{n_phases} positive fractions of the "
                              "period, one per arc, summing to 1", fr)
        guess.phase_fractions = [float(v) for v in fr]
    for k in problem.guess_keys:
        if k in g:
            guess.extra[k] = check_number(src, f"guess.{k}", g[k])
    if "fix_period_first" in g:
        guess.fix_period_first = check_bool(src, "guess.fix_period_first", g["fix_period_first"])
    if "from" in g:
        guess.source = check_path(src, "guess.from", g["from"], base_dir, must_exist=False,
                                  what="a stored solution.npz")
    if "steady" in g:
        guess.steady = check_bool(src, "guess.steady", g["steady"])
        if guess.steady and guess.source:
            raise ConfigError(src, "guess.steady", "no stored solution with it (guess.from)",
                              show_got=False)
    if problem.guess_hook is not None:
        _check_problem_guess(src, problem, guess)
    return guess


def _check_problem_guess(src, problem, guess: GuessConfig) -> None:
    """The problem's own range checks of its guess keys (the hook's contract)."""
    bad = problem.guess_check(dict(guess.extra)) if problem.guess_check is not None else []
    if bad:
        key, expected, got = bad[0]
        raise ConfigError(src, f"guess.{key}", expected, got)


# The linear solvers Ipopt 3.14 names; which of them load depends on the build and on the
# libraries installed (HSL's libhsl, Pardiso's), so each is tried before it is accepted.
IPOPT_LINEAR_SOLVERS = ("mumps", "spral", "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso",
                        "pardisomkl", "wsmp")
# A tiny NLP solved with one linear solver, in a child process: an HSL solver whose library
# is missing makes Ipopt fail with Invalid_Option at the first solve, a name this build does
# not know makes nlpsol raise, and ma97 without its library crashed the process (SIGSEGV).
_LINEAR_SOLVER_PROBE = """
import sys
import casadi as ca
x = ca.SX.sym("x")
s = ca.nlpsol("probe", "ipopt", {"x": x, "f": (x - 1) ** 2},
              {"ipopt.linear_solver": sys.argv[1], "ipopt.print_level": 0, "ipopt.sb": "yes",
               "print_time": False})
s(x0=0)
sys.exit(0 if s.stats()["success"] else 3)
"""
_LINEAR_SOLVER_LOADS: dict = {"mumps": True}     # the default every run uses


def linear_solvers_that_load(names) -> list:
    """The names among `names` with which Ipopt solves a tiny NLP here (cached per process;
    every probe runs in its own child process, all at once)."""
    import subprocess
    import sys
    todo = [n for n in names if n not in _LINEAR_SOLVER_LOADS]
    procs = {n: subprocess.Popen([sys.executable, "-c", _LINEAR_SOLVER_PROBE, n],
                                 stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL) for n in todo}
    for n, proc in procs.items():
        try:
            _LINEAR_SOLVER_LOADS[n] = proc.wait(timeout=120) == 0
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            _LINEAR_SOLVER_LOADS[n] = False
    return [n for n in names if _LINEAR_SOLVER_LOADS[n]]


def _check_linear_solver(src, value: str) -> str:
    if linear_solvers_that_load([value]):
        return value
    available = ", ".join(linear_solvers_that_load(IPOPT_LINEAR_SOLVERS))
    why = (f"{value} needs a library that is not installed here" if value in IPOPT_LINEAR_SOLVERS
           else f"Ipopt has no linear solver named {value!r}")
    raise ConfigError(src, "solver.linear_solver", f"a linear solver this Ipopt can load: "
                      f"{available} ({why})", show_got=False)


def _solver(src, data) -> dict:
    s = check_mapping(src, "solver", data.get("solver"), set(SOLVER_KEYS))
    solver = {}
    for k, v in s.items():
        typ = SOLVER_KEYS[k]
        if typ is str:
            solver[k] = check_string(src, f"solver.{k}", v)
        else:
            solver[k] = check_number(src, f"solver.{k}", v, integer=typ is int,
                                     positive=k != "print_level", nonneg=k == "print_level")
    if "linear_solver" in solver:
        solver["linear_solver"] = _check_linear_solver(src, solver["linear_solver"])
    return solver


def parse_config(data: Any, source: str = "<config>", base_dir: str = ".") -> RunConfig:
    """Check a decoded YAML document and build a RunConfig."""
    src = source
    check_document(src, data, TOP_KEYS)
    name = check_run_name(src, data, source)
    problem = build_from_config(src, data, base_dir)
    segs, deg, refinement = _mesh(src, data)
    auto = data.get("phases") == "auto" and problem.switched
    if auto and len(problem.levels) != 2:
        raise ConfigError(src, "phases", "a list of levels (auto finds the arcs of a two-level "
                          "switched symbol only)", "auto")
    structure = _structure(src, data, auto)
    phases = _phases(src, data, problem, segs, deg)
    _check_size(src, problem, phases, structure if auto else None, segs, deg)
    guess = _guess(src, data, problem, base_dir, len(phases) if phases else 1)
    if auto and guess.source:
        raise ConfigError(src, "guess.from", "no stored solution with phases: auto "
                          "(the structure is found from the guess)", show_got=False)
    out = check_mapping(src, "output", data.get("output"), {"plots"})
    plots = check_bool(src, "output.plots", out.get("plots", True))
    bounds = _forced_bounds(src, problem, _bounds(src, data, problem))
    return RunConfig(name=name, path=source, problem=problem, phases=phases,
                     bounds=bounds, guess=guess, solver=_solver(src, data),
                     plots=plots, auto_structure=auto, structure=structure, mesh_segments=segs,
                     mesh_degree=deg, refinement=refinement, scaling=_scaling(src, data, problem),
                     data=data, mesh_breaks=_breaks(src, data, bounds, phases, auto),
                     mesh_controls=check_string(src, "mesh.controls", (data.get("mesh") or {}).get(
                         "controls", "points"), ("points", "piecewise_constant")))


# Peak memory per NLP point and per (n_x + n_u + 2)^2: the flat cruise (n_x + n_u = 6) at
# 2 x 512 and 2 x 1024 segments of degree 4 peaks at 156 and 244 MB, 22 kB a point,
# 340 B per unit; taken at twice that, above a base of 100 MB (the interpreter, CasADi).
# It tells a mesh that cannot fit from one that can, not a run's exact peak (the same
# 2 x 256 run peaked at 110-124 MB here, and once at 467 MB in a CI run, unexplained).
BYTES_PER_POINT_UNIT = 700
BASE_BYTES = 100e6


def nlp_memory_estimate(problem, n_points: int) -> float:
    """Bytes a run of `n_points` collocation points will need at its peak (Jacobian,
    Hessian and factorization, all linear in the points)."""
    return BASE_BYTES + BYTES_PER_POINT_UNIT * n_points * (problem.n_x + problem.n_u + 2) ** 2


def machine_memory() -> float:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return float("inf")


def _check_size(src, problem, phases, structure, segs: int, deg: int) -> None:
    """A mesh that cannot fit in this machine's memory is bad input, said before any work."""
    n = sum(ph.segments * ph.degree for ph in phases) if phases else 0
    if structure is not None:      # the arcs found get mesh.segments each: one arc at least
        n = max(n, structure.segments * structure.degree, segs * deg)
    need, have = nlp_memory_estimate(problem, n), machine_memory()
    if need > have:
        raise ConfigError(src, "mesh", f"a mesh that fits in this machine's {have / 2**30:.1f} GiB: "
                          f"{n} collocation points need about {need / 2**30:.0f} GiB (segments "
                          f"{segs}, degree {deg})", show_got=False)


def with_guess_from(data: dict, path: str, levels=None) -> dict:
    """A copy of a run config's YAML document whose guess is the stored solution at `path`
    (a warm start): the keys that build a guess otherwise (steady) give way to it, and with
    the stored arcs' `levels` they replace `phases: auto` (the structure is found already)."""
    guess = {k: v for k, v in (data.get("guess") or {}).items() if k != "steady"}
    out = dict(data, guess=dict(guess, **{"from": path}))
    if levels is not None and out.get("phases") == "auto":
        out["phases"] = list(levels)
        out.pop("structure", None)
    return out


def load_config(path: str) -> RunConfig:
    """Read and check a YAML config file."""
    text, data = read_yaml(path)
    cfg = parse_config(data, path, os.path.dirname(os.path.abspath(path)))
    cfg.text = text
    return cfg
