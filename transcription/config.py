"""YAML run configurations of the `optimize` command, checked key by key.

Every error is a ConfigError whose message is one line naming the file,
the key and what was expected.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from typing import Any

import yaml

from problems import EARTH_MODELS, VehicleParameters
from .nlp import DEFAULT_BOUNDS
from .refine import RefinementSettings

THRUST_LEVELS = ("max", "min")


class YamlLoader(yaml.SafeLoader):
    """SafeLoader that also reads 5e4 and 1e-12 as floats (YAML 1.2 style).

    PyYAML follows YAML 1.1, where a float needs a dot ("5.0e4"); a config
    that writes "T_max: 5e4" would otherwise get a string.
    """


YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


class ConfigError(ValueError):
    """A bad configuration: the message names the file and the key."""

    def __init__(self, source: str, key: str, expected: str, got: Any = None, *, show_got=True):
        detail = f", got {got!r}" if show_got else ""
        super().__init__(f"{source}: key '{key}': expected {expected}{detail}")
        self.source, self.key = source, key


@dataclass
class PhaseConfig:
    thrust: str
    segments: int
    degree: int


@dataclass
class GuessConfig:
    """How the initial guess is built.

    Either from steady cruise (mach, period, amplitude, thrust_fraction, phase)
    or from a stored solution (`from`), interpolated onto the new mesh.
    """

    mach: float = 6.5
    period: float = 2.2
    amplitude: float = 0.01
    thrust_fraction: float = 0.33
    phase: float = 0.0
    fix_period_first: bool = True
    source: str | None = None


@dataclass
class StructureConfig:
    """The single-phase free-thrust NLP that finds the arcs (phases: auto)."""

    segments: int = 24
    degree: int = 5
    min_arc_fraction: float = 0.02


@dataclass
class RunConfig:
    name: str
    path: str
    earth: str
    parameters: VehicleParameters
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
    refinement: RefinementSettings | None = None

    @property
    def thrust_sequence(self) -> list:
        return [ph.thrust for ph in self.phases]


_TOP_KEYS = {"name", "problem", "phases", "mesh", "bounds", "guess", "solver", "output",
             "structure"}
_SOLVER_KEYS = {"tol": float, "acceptable_tol": float, "max_iter": int, "print_level": int,
                "constr_viol_tol": float, "mu_strategy": str, "hessian_approximation": str,
                "linear_solver": str}
_GUESS_KEYS = {"mach", "period", "amplitude", "thrust_fraction", "phase", "fix_period_first", "from"}


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_mapping(src, key, value, allowed):
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(src, key, "a mapping", value)
    for k in value:
        if k not in allowed:
            raise ConfigError(src, f"{key}.{k}" if key else str(k),
                              f"one of {sorted(allowed)} (unknown key)", show_got=False)
    return value


def check_number(src, key, value, *, positive=False, nonneg=False, integer=False):
    if integer:
        ok = isinstance(value, int) and not isinstance(value, bool)
        what = "an integer"
    else:
        ok = _is_number(value)
        what = "a number"
    if ok and positive and not value > 0:
        ok, what = False, f"a positive {what.split()[-1]}"
    elif ok and nonneg and value < 0:
        ok, what = False, f"a non-negative {what.split()[-1]}"
    elif positive:
        what = f"a positive {what.split()[-1]}"
    if not ok:
        raise ConfigError(src, key, what, value)
    return int(value) if integer else float(value)


def check_pair(src, key, value):
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(_is_number(v) for v in value)):
        raise ConfigError(src, key, "a [lower, upper] pair of numbers", value)
    if not value[0] <= value[1]:
        raise ConfigError(src, key, "lower <= upper", value)
    return (float(value[0]), float(value[1]))


def resolve_path(base_dir: str, path: str) -> str:
    """A path written in a config, relative to the config file's folder."""
    return os.path.normpath(os.path.join(base_dir, os.path.expanduser(path)))


def parse_config(data: Any, source: str = "<config>", base_dir: str = ".") -> RunConfig:
    """Check a decoded YAML document and build a RunConfig."""
    src = source
    if not isinstance(data, dict):
        raise ConfigError(src, "<top>", "a mapping of settings", type(data).__name__)
    check_mapping(src, "", data, _TOP_KEYS)

    name = data.get("name", os.path.splitext(os.path.basename(source))[0])
    if not isinstance(name, str) or not name or "/" in name:
        raise ConfigError(src, "name", "a non-empty string without '/'", name)

    problem = check_mapping(src, "problem", data.get("problem"), {"earth", "parameters"})
    earth = problem.get("earth", "flat")
    if earth not in EARTH_MODELS:
        raise ConfigError(src, "problem.earth", f"one of {list(EARTH_MODELS)}", earth)
    overrides = check_mapping(src, "problem.parameters", problem.get("parameters"),
                               set(VehicleParameters.names()))
    values = {}
    for k, v in overrides.items():
        nonneg = k == "T_min"
        values[k] = check_number(src, f"problem.parameters.{k}", v, positive=not nonneg, nonneg=nonneg)
    try:
        parameters = VehicleParameters(**values)
    except ValueError as exc:
        raise ConfigError(src, "problem.parameters", "consistent physical parameters",
                          str(exc), show_got=True) from None

    mesh = check_mapping(src, "mesh", data.get("mesh"),
                          {"segments", "degree", "tolerance", "min_degree", "max_degree", "max_passes"})
    seg_default = check_number(src, "mesh.segments", mesh.get("segments", 8), positive=True, integer=True)
    deg_default = check_number(src, "mesh.degree", mesh.get("degree", 8), positive=True, integer=True)
    refinement = None
    if "tolerance" in mesh:
        refinement = RefinementSettings(
            tolerance=check_number(src, "mesh.tolerance", mesh["tolerance"], positive=True))
        for k in ("min_degree", "max_degree", "max_passes"):
            if k in mesh:
                setattr(refinement, k, check_number(src, f"mesh.{k}", mesh[k], positive=True, integer=True))
        if refinement.min_degree > refinement.max_degree:
            raise ConfigError(src, "mesh.min_degree", f"at most mesh.max_degree = {refinement.max_degree}",
                              refinement.min_degree)
    else:
        for k in ("min_degree", "max_degree", "max_passes"):
            if k in mesh:
                raise ConfigError(src, f"mesh.{k}", "mesh.tolerance to be set as well (refinement)",
                                  mesh[k])

    if "phases" not in data:
        raise ConfigError(src, "phases", "a list of thrust levels such as [max, min], or auto",
                          show_got=False)
    raw_phases = data["phases"]
    auto = raw_phases == "auto"
    sc = StructureConfig()
    raw_structure = check_mapping(src, "structure", data.get("structure"),
                                   {"segments", "degree", "min_arc_fraction"})
    if raw_structure and not auto:
        raise ConfigError(src, "structure", "phases: auto (structure detection settings)",
                          show_got=False)
    for k in ("segments", "degree"):
        if k in raw_structure:
            setattr(sc, k, check_number(src, f"structure.{k}", raw_structure[k], positive=True, integer=True))
    if "min_arc_fraction" in raw_structure:
        sc.min_arc_fraction = check_number(src, "structure.min_arc_fraction",
                                      raw_structure["min_arc_fraction"], nonneg=True)
    if auto:
        raw_phases = ["max"]     # placeholder; the arcs are found at run time
    if not isinstance(raw_phases, list) or len(raw_phases) == 0:
        raise ConfigError(src, "phases", "a non-empty list of thrust levels such as [max, min], "
                          "or auto", raw_phases)
    phases = []
    for i, item in enumerate(raw_phases):
        key = f"phases[{i}]"
        if isinstance(item, str):
            item = {"thrust": item}
        item = check_mapping(src, key, item, {"thrust", "segments", "degree"})
        thrust = item.get("thrust")
        if thrust not in THRUST_LEVELS:
            raise ConfigError(src, f"{key}.thrust", f"a thrust level, one of {list(THRUST_LEVELS)}",
                              thrust)
        segs = check_number(src, f"{key}.segments", item.get("segments", seg_default), positive=True,
                       integer=True)
        deg = check_number(src, f"{key}.degree", item.get("degree", deg_default), positive=True,
                      integer=True)
        phases.append(PhaseConfig(thrust, segs, deg))
    for i in range(len(phases)):
        if len(phases) > 1 and phases[i].thrust == phases[(i + 1) % len(phases)].thrust:
            raise ConfigError(src, f"phases[{(i + 1) % len(phases)}].thrust",
                              "thrust levels that alternate around the orbit (adjacent arcs of "
                              "the same level are one arc)", phases[(i + 1) % len(phases)].thrust)

    allowed_bounds = set(DEFAULT_BOUNDS) | {"period"}
    raw_bounds = check_mapping(src, "bounds", data.get("bounds"), allowed_bounds)
    bounds = {k: check_pair(src, f"bounds.{k}", v) for k, v in raw_bounds.items()}
    if "phase_duration" in bounds and bounds["phase_duration"][0] <= 0:
        raise ConfigError(src, "bounds.phase_duration", "a positive lower bound",
                          list(bounds["phase_duration"]))

    g = check_mapping(src, "guess", data.get("guess"), _GUESS_KEYS)
    guess = GuessConfig()
    for k in ("mach", "period"):
        if k in g:
            setattr(guess, k, check_number(src, f"guess.{k}", g[k], positive=True))
    if "amplitude" in g:
        guess.amplitude = check_number(src, "guess.amplitude", g["amplitude"], nonneg=True)
    if "phase" in g:
        guess.phase = check_number(src, "guess.phase", g["phase"])
    if "thrust_fraction" in g:
        tf = check_number(src, "guess.thrust_fraction", g["thrust_fraction"], positive=True)
        if not tf < 1:
            raise ConfigError(src, "guess.thrust_fraction", "a number in (0, 1)", tf)
        guess.thrust_fraction = tf
    if "fix_period_first" in g:
        if not isinstance(g["fix_period_first"], bool):
            raise ConfigError(src, "guess.fix_period_first", "true or false", g["fix_period_first"])
        guess.fix_period_first = g["fix_period_first"]
    if "from" in g:
        if not isinstance(g["from"], str) or not g["from"]:
            raise ConfigError(src, "guess.from", "a path to a stored solution.npz", g["from"])
        guess.source = resolve_path(base_dir, g["from"])

    s = check_mapping(src, "solver", data.get("solver"), set(_SOLVER_KEYS))
    solver = {}
    for k, v in s.items():
        typ = _SOLVER_KEYS[k]
        if typ is str:
            if not isinstance(v, str):
                raise ConfigError(src, f"solver.{k}", "a string", v)
            solver[k] = v
        else:
            solver[k] = check_number(src, f"solver.{k}", v, integer=typ is int,
                                positive=k != "print_level", nonneg=k == "print_level")

    out = check_mapping(src, "output", data.get("output"), {"plots"})
    plots = out.get("plots", True)
    if not isinstance(plots, bool):
        raise ConfigError(src, "output.plots", "true or false", plots)

    if auto and guess.source:
        raise ConfigError(src, "guess.from", "no stored solution with phases: auto "
                          "(the structure is found from the steady-cruise guess)", show_got=False)
    return RunConfig(name=name, path=source, earth=earth, parameters=parameters,
                     phases=[] if auto else phases, bounds=bounds, guess=guess, solver=solver,
                     plots=plots, auto_structure=auto, structure=sc, mesh_segments=seg_default,
                     mesh_degree=deg_default, refinement=refinement)


def read_yaml(path: str):
    """(text, decoded document) of a YAML file; ConfigError with a one-line reason otherwise."""
    try:
        with open(path, "r", encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise ConfigError(path, "<file>", "an existing YAML file", show_got=False) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "<file>", "a readable UTF-8 YAML file",
                          type(exc).__name__, show_got=True) from None
    try:
        return text, yaml.load(text, Loader=YamlLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ConfigError(path, "<file>", f"valid YAML{where}", show_got=False) from None


def load_config(path: str) -> RunConfig:
    """Read and check a YAML config file."""
    text, data = read_yaml(path)
    cfg = parse_config(data, path, os.path.dirname(os.path.abspath(path)))
    cfg.text = text
    return cfg
