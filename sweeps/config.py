"""YAML sweep configurations, checked key by key like every other config.

    name: sweep_tmax_k
    base: flat_earth.yaml            # a run config, relative to this file
    grid:                            # or points: [{T_max: 4.5e4, K: 0.8}, ...]
      T_max: [40000, 60000, 11]      # [lo, hi, n] ...
      K: {values: [0.6, 0.8, 1.0]}   # ... or explicit values (a plain list of any other length)
      bounds.M.upper: [8, 12, 3]     # a bound: bounds.<name>.lower, .upper or .both
      mesh.segments: {values: [16, 32]}   # a mesh setting of the base run (mesh.<key>)
    mesh: {tolerance: 1.0e-7}        # the base run's mesh settings, changed for the whole sweep
    verify: true

A swept name is a parameter of the base run's problem (any builtin or problem file), a
bound of the base run, bounds.<name>.<side> (`both` sets lower = upper, e.g. a fixed
period), or a numeric setting of the base run's `mesh:` section, mesh.<key> (segments,
degree, tolerance, min_degree, max_degree, max_passes).  The sweep's own `mesh:` mapping
sets those keys and `refine` for every point and the base run (a key is either set there or
swept, not both); `breaks` and `controls` stay the base run's own (a list of times and a
choice of transcription, not settings to vary point by point).
"""
from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass, field

import numpy as np

from core.checks import (ConfigError, check_bool, check_document, check_mapping, check_number,
                                  check_run_name, read_yaml)

BOUND_SIDES = ("lower", "upper", "both")
TOP_KEYS = {"name", "base", "grid", "points", "verify", "output", "mesh"}
# The keys of a run config's mesh: section (transcription.config.MESH_KEYS, less breaks and
# controls, which stay the base run's) and their kinds: "int" a positive integer, "float" a
# positive number, "bool" (fixed only: not an axis).
MESH_SETTINGS = {"segments": "int", "degree": "int", "tolerance": "float", "refine": "bool",
                 "min_degree": "int", "max_degree": "int", "max_passes": "int"}
MESH_AXES = tuple(k for k, kind in MESH_SETTINGS.items() if kind != "bool")


@dataclass
class SweepConfig:
    name: str
    path: str
    base_path: str
    base_data: dict
    names: list                      # swept names, in order
    points: list                     # list of dicts name -> value
    verify: bool = True
    plots: bool = True
    text: str = ""
    base_values: dict = field(default_factory=dict)   # the base run's value of each name
    base_bounds: dict = field(default_factory=dict)   # bound name -> the base run's (lo, hi)
    problem_ref: dict = field(default_factory=dict)   # builtin + options, or file + sha256
    problem_sources: dict = field(default_factory=dict)   # file -> the source the workers build
    guess_sha256: str | None = None                   # the base run's stored guess, if any
    guess_bytes: bytes | None = None                  # ... its content, sent with every task
    mesh: dict = field(default_factory=dict)          # the sweep's fixed mesh settings (mesh:)

    @property
    def base_dir(self) -> str:
        return os.path.dirname(os.path.abspath(self.base_path))

    @property
    def run_data(self) -> dict:
        """The base run's YAML document with the sweep's fixed mesh settings: what the base
        run and every point start from (base_data stays the base file's document)."""
        return with_mesh(self.base_data, self.mesh)

    @property
    def key(self) -> str:
        """sha256 of everything that determines the points' results: the base config's
        content, the sweep's fixed mesh settings, the problem's code (or builtin), the base
        run's guess file, and whether points are verified.  Points are then keyed by their
        swept values alone (a swept mesh setting is one of them)."""
        import hashlib
        import json
        what = {"name": self.name, "base": self.base_data, "problem": self.problem_ref,
                "guess": self.guess_sha256, "verify": self.verify}
        if self.mesh:              # absent without one: the keys of earlier sweeps stay valid
            what["mesh"] = self.mesh
        return hashlib.sha256(json.dumps(what, sort_keys=True, default=repr).encode()).hexdigest()


def with_mesh(data: dict, mesh: dict) -> dict:
    """A copy of a run config's YAML document with these mesh settings set."""
    import copy
    out = copy.deepcopy(data)
    if mesh:
        out["mesh"] = dict(out.get("mesh") or {}, **mesh)
    return out


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def axis_values(src: str, key: str, spec) -> list:
    """The values of one grid axis: [lo, hi, n], {values: [...]}, or a plain list."""
    if isinstance(spec, dict):
        spec = check_mapping(src, key, spec, {"values"}).get("values")
        explicit = True
    else:
        explicit = not (isinstance(spec, list) and len(spec) == 3)
    if not isinstance(spec, list) or not spec:
        raise ConfigError(src, key, "[lo, hi, n], {values: [...]} or a non-empty list of numbers", spec)
    if explicit:
        if not all(_number(v) for v in spec):
            raise ConfigError(src, key, "a list of numbers", spec)
        return [float(v) for v in spec]
    lo, hi, n = spec
    if not (_number(lo) and _number(hi)):
        raise ConfigError(src, key, "[lo, hi, n] with numbers lo and hi", spec)
    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        raise ConfigError(src, key, "[lo, hi, n] with n a positive integer (the number of values)", spec)
    if n == 1 and lo != hi:
        raise ConfigError(src, key, "n = 1 only with lo = hi (one value)", spec)
    # 12 significant digits: 0.11, not linspace's 0.11000000000000001 (in the table and the ids)
    return [float(f"{v:.12g}") for v in np.linspace(lo, hi, n)]


def _points(src: str, data: dict) -> tuple:
    if ("grid" in data) == ("points" in data):
        raise ConfigError(src, "grid", "exactly one of grid (axes) or points (a list of mappings)",
                          show_got=False)
    if "grid" in data:
        grid = data["grid"]
        if not isinstance(grid, dict) or not grid:
            raise ConfigError(src, "grid", "a non-empty mapping of swept names to values", grid)
        names = list(grid)
        axes = [axis_values(src, f"grid.{k}", grid[k]) for k in names]
        return names, [dict(zip(names, combo)) for combo in itertools.product(*axes)]
    raw = data["points"]
    if not isinstance(raw, list) or not raw:
        raise ConfigError(src, "points", "a non-empty list of mappings name -> value", raw)
    names = list(raw[0]) if isinstance(raw[0], dict) else []
    points = []
    for i, p in enumerate(raw):
        if not isinstance(p, dict) or not p or set(p) != set(names):
            raise ConfigError(src, f"points[{i}]", f"a mapping with the keys {names}", p)
        for k, v in p.items():
            if not _number(v):
                raise ConfigError(src, f"points[{i}].{k}", "a number", v)
        points.append({k: float(p[k]) for k in names})
    return names, points


def _check_names(src: str, names: list, base_cfg) -> dict:
    """Every swept name is a parameter, a bound or a mesh setting of the base run; returns
    the base values (base_cfg is the base run with the sweep's fixed mesh settings)."""
    from problems.loader import default_parameters, load_module
    problem = base_cfg.problem
    params = default_parameters(load_module(problem.spec), problem.spec.file or problem.spec.builtin)
    bound_names = problem.bound_names() | {"phase_duration", "period"}
    values, bounds = {}, {}
    for name in names:
        if name.startswith("bounds."):
            parts = name.split(".")
            if len(parts) != 3 or parts[1] not in bound_names or parts[2] not in BOUND_SIDES:
                raise ConfigError(src, f"grid.{name}", f"bounds.<name>.<side> with a name of "
                                  f"{sorted(bound_names)} and a side of {list(BOUND_SIDES)}", show_got=False)
            key = parts[1]
            lo, hi = base_cfg.bounds.get(key, problem.default_bounds.get(
                key, problem.design_bounds.get(key, problem.path_bounds.get(key, (-math.inf, math.inf)))))
            if parts[2] != "both" and not math.isfinite(hi if parts[2] == "lower" else lo):
                raise ConfigError(src, f"grid.{name}", f"a finite {'upper' if parts[2] == 'lower' else 'lower'} "
                                  f"bound of {key} in the base config (the other side stays as it is)",
                                  show_got=False)
            bounds[key] = (lo, hi)
            values[name] = hi if parts[2] == "upper" else lo
        elif name.startswith("mesh."):
            key = name[len("mesh."):]
            if key not in MESH_AXES:
                raise ConfigError(src, f"grid.{name}", f"mesh.<key> with a key of {list(MESH_AXES)}"
                                  + (" (mesh.refine is not swept: set it under the sweep's mesh:)"
                                     if key == "refine" else ""), show_got=False)
            values[name] = _mesh_value(base_cfg, key)
        elif name in params:
            values[name] = float(problem.spec.parameters.get(name, params[name]))
        else:
            raise ConfigError(src, f"grid.{name}", f"a parameter of the base problem {sorted(params)}, "
                              "bounds.<name>.<side> or mesh.<key>", show_got=False)
    return values, bounds


def load_sweep_config(path: str) -> SweepConfig:
    from transcription.config import parse_config
    src = path
    text, data = read_yaml(path)
    check_document(src, data, TOP_KEYS)
    name = check_run_name(src, data, path)
    if not isinstance(data.get("base"), str) or not data["base"]:
        raise ConfigError(src, "base", "the path of a run config (relative to this file)", data.get("base"))
    base_path = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), data["base"]))
    if not os.path.isfile(base_path):
        raise ConfigError(src, "base", "an existing run config (relative to this file)", base_path)
    try:
        _, base_data = read_yaml(base_path)
        base_cfg = parse_config(base_data, base_path, os.path.dirname(base_path))
    except ConfigError as exc:
        raise ConfigError(src, "base", "a valid run config", str(exc)) from None
    names, points = _points(src, data)
    mesh = _fixed_mesh(src, data, base_data, base_cfg, names)
    if mesh:
        # The base run as the sweep runs it; an error is its mesh:'s (the base alone parsed).
        base_cfg = _parse_as_read(with_mesh(base_data, mesh), src, base_cfg, os.path.dirname(base_path))
    _check_distinct(src, data, points)
    base_values, base_bounds = _check_names(src, names, base_cfg)
    _check_mesh_points(src, data, names, points, base_data, base_cfg, mesh, base_path)
    if base_cfg.problem.forced:
        _check_forced_points(src, data, points, with_mesh(base_data, mesh) if mesh else base_data,
                             base_cfg, base_bounds, base_path)
    verify = check_bool(src, "verify", data.get("verify", True))
    out = check_mapping(src, "output", data.get("output"), {"plots"})
    plots = check_bool(src, "output.plots", out.get("plots", True))
    cfg = SweepConfig(name, path, base_path, base_data, names, points, verify, plots, text, base_values,
                      base_bounds, mesh=mesh)
    _problem_content(cfg, base_cfg)
    return cfg


# -- mesh settings: fixed for the sweep (mesh:) or swept (grid: mesh.<key>) -----------------

def _check_forced_points(src: str, data: dict, points: list, run_data: dict, base_cfg,
                         base_bounds: dict, base_path: str) -> None:
    """A forced problem's period follows its parameters: every point's config is checked
    before anything runs (a mesh break beyond a shorter period, a period bound that is not
    the forcing's), each problem built from the source as first read."""
    for i, p in enumerate(points):
        try:
            _parse_as_read(apply_overrides(run_data, p, base_bounds), src, base_cfg,
                           os.path.dirname(base_path))
        except ConfigError as exc:
            detail = str(exc).split(": key ", 1)[-1]
            raise ConfigError(src, f"points[{i}]" if "points" in data else "grid",
                              "values at which the base run's config holds: at "
                              + ", ".join(f"{n} = {v:g}" for n, v in p.items())
                              + f", key {detail}", show_got=False) from None


def _parse_as_read(data: dict, src: str, base_cfg, base_dir: str):
    """A run config of the base run's problem, built from the problem file's source as
    first read (not read again)."""
    from problems import sources
    from transcription.config import parse_config
    spec = base_cfg.problem.spec
    provided = {os.path.abspath(spec.file): spec.source} if spec.builtin is None else {}
    with sources.provided(provided):
        return parse_config(data, src, base_dir)


def _mesh_value(base_cfg, key: str):
    """The base run's value of a mesh setting (its config's, or the default)."""
    if key == "segments":
        return base_cfg.mesh_segments
    if key == "degree":
        return base_cfg.mesh_degree
    return getattr(base_cfg.refinement, key)


def _check_mesh_value(src: str, where: str, key: str, value, axis: bool = False):
    kind = MESH_SETTINGS[key]
    if kind == "bool":
        return check_bool(src, where, value)
    if kind == "int":
        if axis and _number(value) and float(value).is_integer():
            value = int(value)       # an axis's values are read as numbers: 16.0 is 16
        return check_number(src, where, value, positive=True, integer=True)
    return check_number(src, where, value, positive=True)


def _fixed_mesh(src: str, data: dict, base_data: dict, base_cfg, names: list) -> dict:
    """The sweep's mesh: mapping, checked key by key (as the base run's own would be)."""
    raw = check_mapping(src, "mesh", data.get("mesh"), set(MESH_SETTINGS))
    mesh = {}
    for k, v in raw.items():
        if f"mesh.{k}" in names:
            raise ConfigError(src, f"mesh.{k}", f"a mesh setting either fixed (mesh.{k}) or swept "
                              f"(mesh.{k} in the grid or the points), not both", show_got=False)
        mesh[k] = _check_mesh_value(src, f"mesh.{k}", k, v)
    _check_phase_meshes(src, "", set(mesh), base_data, base_cfg.path)
    return mesh


def _check_phase_meshes(src: str, prefix: str, keys: set, base_data: dict, base_path: str) -> None:
    """mesh.segments or mesh.degree set by the sweep reaches every arc: refused when the
    base config gives an arc its own (that arc would silently keep it).  prefix: where the
    key is in the sweep file ("" for its mesh:, "grid." for an axis)."""
    phases = base_data.get("phases")
    if not isinstance(phases, list):
        return
    for key in sorted(keys & {"segments", "degree"}):
        for i, ph in enumerate(phases):
            if isinstance(ph, dict) and key in ph:
                raise ConfigError(src, f"{prefix}mesh.{key}",
                                  f"a base config whose arcs take their {key} from mesh.{key} "
                                  f"({base_path} sets phases[{i}].{key})", show_got=False)


def _check_mesh_points(src: str, data: dict, names: list, points: list, base_data: dict, base_cfg,
                       mesh: dict, base_path: str) -> None:
    """Every swept mesh value is one its key accepts (integers stored as integers), and every
    point's mesh is one the base run accepts (e.g. min_degree <= max_degree, a mesh that fits
    in memory): checked here, before anything runs, with the sweep file's key."""
    swept = [n for n in names if n.startswith("mesh.")]
    if not swept:
        return
    _check_phase_meshes(src, "points[0]." if "points" in data else "grid.", {n[len("mesh."):] for n in swept},
                        base_data, base_path)
    seen = set()
    for i, p in enumerate(points):
        where = (lambda n: f"points[{i}].{n}") if "points" in data else (lambda n: f"grid.{n}")
        for n in swept:
            p[n] = _check_mesh_value(src, where(n), n[len("mesh."):], p[n], axis=True)
        combo = tuple(p[n] for n in swept)
        if combo in seen:
            continue
        seen.add(combo)
        point_mesh = dict(mesh, **{n[len("mesh."):]: p[n] for n in swept})
        try:
            _parse_as_read(with_mesh(base_data, point_mesh), src, base_cfg, os.path.dirname(base_path))
        except ConfigError as exc:
            # The message names the run config's key (mesh.min_degree, ...): say where it is set.
            detail = str(exc).split(": key ", 1)[-1]
            raise ConfigError(src, where(swept[0]) if len(swept) == 1 else ("points" if "points" in data
                              else "grid"), f"a mesh the base run accepts at "
                              + ", ".join(f"{n} = {p[n]}" for n in swept) + f" (key {detail})",
                              show_got=False) from None


def _check_distinct(src: str, data: dict, points: list) -> None:
    from .plan import point_id
    seen = {}
    for i, p in enumerate(points):
        pid = point_id(p)
        if pid in seen:
            key = f"points[{i}]" if "points" in data else "grid"
            raise ConfigError(src, key, f"distinct points (point {i} repeats point {seen[pid]})", p)
        seen[pid] = i


def _problem_content(cfg: SweepConfig, base_cfg) -> None:
    """What the points' tasks carry of the problem: its code, read here once."""
    import hashlib
    spec = base_cfg.problem.spec
    if spec.builtin is not None:
        cfg.problem_ref = {"builtin": spec.builtin, "options": dict(spec.options)}
    else:
        cfg.problem_ref = {"file": os.path.abspath(spec.file), "sha256": spec.sha256}
        cfg.problem_sources = {os.path.abspath(spec.file): spec.source}
    if base_cfg.guess.source and os.path.isfile(base_cfg.guess.source):
        with open(base_cfg.guess.source, "rb") as fh:
            cfg.guess_bytes = fh.read()
        cfg.guess_sha256 = hashlib.sha256(cfg.guess_bytes).hexdigest()


def apply_overrides(data: dict, overrides: dict, base_bounds: dict) -> dict:
    """A copy of a run config's YAML document with the swept values set."""
    import copy
    out = copy.deepcopy(data)
    for name, value in overrides.items():
        if name.startswith("mesh."):
            key = name[len("mesh."):]
            out["mesh"] = dict(out.get("mesh") or {}, **{
                key: int(value) if MESH_SETTINGS.get(key) == "int" else value})
        elif name.startswith("bounds."):
            _, key, side = name.split(".")
            bounds = out.get("bounds") or {}
            out["bounds"] = bounds
            lo, hi = bounds.get(key, base_bounds[key])
            bounds[key] = [value, value] if side == "both" else ([value, hi] if side == "lower" else [lo, value])
        else:
            problem = out.setdefault("problem", {}) or {}
            out["problem"] = problem
            params = problem.get("parameters") or {}
            problem["parameters"] = dict(params, **{name: value})
    return out
