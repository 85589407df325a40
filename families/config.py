"""YAML family configurations of the `family` command, checked key by key."""
from __future__ import annotations

import os
from dataclasses import dataclass

from core.checks import (ConfigError, check_bool, check_document, check_mapping, check_number,
                                  check_pair, check_path, check_run_name, check_string, read_yaml)
from .continuation import ContinuationSettings

# decreasing/increasing refer to the family label; a problem's label_key may follow them
# (increasing_<key>), checked with the problem (check_problem_words).
DIRECTIONS = {"decreasing": (-1,), "increasing": (1,), "both": (-1, 1)}
TOP_KEYS = {"name", "start", "continuation", "limits", "tests", "crossings", "output", "integrator"}
START_KEYS = {"solution", "config", "H", "fix", "period_doubling", "event", "epsilon"}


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
    integrator: str | None = None          # None: the system's default
    period_doubling: str | None = None     # a family.npz to branch from
    pd_event: int = 0
    pd_epsilon: float = 0.01
    problem_file: str | None = None        # --problem: a copy of the start's problem file
    trust_source: bool = False             # --trust-source: run the start's stored source
    parameter: object = None               # ParameterSettings: the optimum followed in a parameter


def _start(src, data, base) -> dict:
    start = check_mapping(src, "start", data.get("start"), START_KEYS)
    if sum(k in start for k in ("solution", "config", "period_doubling")) != 1:
        raise ConfigError(src, "start", "exactly one of start.solution, start.config or "
                          "start.period_doubling", start)
    out = {"event": check_number(src, "start.event", start.get("event", 0), nonneg=True, integer=True),
           "epsilon": check_number(src, "start.epsilon", start.get("epsilon", 0.01), positive=True)}
    for k in ("solution", "config", "period_doubling"):
        out[k] = check_path(src, f"start.{k}", start[k], base, must_exist=False) if k in start else None
    out["H"] = check_number(src, "start.H", start["H"]) if start.get("H") is not None else None
    out["fix"] = check_string(src, "start.fix", start.get("fix", "H" if out["H"] is not None else "H_equals_J"),
                              ("H_equals_J", "H", "period"))
    if out["fix"] == "H" and out["H"] is None:
        raise ConfigError(src, "start.H", "a number when start.fix is H", show_got=False)
    return out


PARAMETER_KEYS = {"parameter", "to", "scale", "step", "min_step", "max_step", "members", "jump"}


def _parameter_settings(src, c: dict):
    """continuation: with `parameter` (the optimum followed in a problem parameter)."""
    from .parameter import ParameterSettings
    extra = sorted(set(c) - PARAMETER_KEYS)
    if extra:
        raise ConfigError(src, f"continuation.{extra[0]}", f"one of {sorted(PARAMETER_KEYS)} "
                          "with continuation.parameter", c[extra[0]])
    name = c["parameter"]
    if not isinstance(name, str) or not name:
        raise ConfigError(src, "continuation.parameter", "the name of one of the problem's "
                          "parameters", name)
    if "to" not in c:
        raise ConfigError(src, "continuation.to", "the parameter's value where the trace ends",
                          show_got=False)
    st = ParameterSettings(name, check_number(src, "continuation.to", c["to"]),
                           check_string(src, "continuation.scale", c.get("scale", "linear"),
                                        ("linear", "log")))
    for k in ("step", "min_step", "max_step", "jump"):
        if k in c:
            setattr(st, k, check_number(src, f"continuation.{k}", c[k], positive=True))
    if "members" in c:
        st.max_members = check_number(src, "continuation.members", c["members"], positive=True,
                                      integer=True)
    if not st.min_step <= st.step <= st.largest_step:
        raise ConfigError(src, "continuation.step", "min_step <= step <= max_step", st.step)
    return st


def _settings(src, data) -> tuple:
    c = check_mapping(src, "continuation", data.get("continuation"),
                      {"direction", "step", "min_step", "max_step", "members"} | PARAMETER_KEYS)
    if "parameter" in c:
        if "limits" in data:
            raise ConfigError(src, "limits", "no limits with continuation.parameter (the trace "
                              "ends at continuation.to)", show_got=False)
        return (), _parameter_settings(src, c)
    extra = sorted(set(c) & (PARAMETER_KEYS - {"step", "min_step", "max_step", "members"}))
    if extra:
        raise ConfigError(src, f"continuation.{extra[0]}", "continuation.parameter with it (a "
                          "family of extremals has direction, step, min_step, max_step, members)",
                          c[extra[0]])
    direction, words = _direction(src, c.get("direction", "both")), {}
    if direction not in DIRECTIONS:
        direction, words["continuation.direction"] = direction.split("_", 1)
    st = ContinuationSettings()
    for k in ("step", "min_step", "max_step"):
        if k in c:
            setattr(st, k, check_number(src, f"continuation.{k}", c[k], positive=True))
    if "members" in c:
        st.max_members = check_number(src, "continuation.members", c["members"], positive=True, integer=True)
    if not st.min_step <= st.step <= st.max_step:
        raise ConfigError(src, "continuation.step", "min_step <= step <= max_step", st.step)
    lim = data.get("limits") or {}
    # One word of the problem's own for its label (a string: any other key is unknown).
    own = sorted(k for k in lim if isinstance(k, str) and k.isidentifier() and k not in ("label", "H")) \
        if isinstance(lim, dict) else []
    lim = check_mapping(src, "limits", data.get("limits"), {"label", "H"} | set(own[:1]))
    if own and "label" in lim:
        raise ConfigError(src, "limits", f"limits.label or limits.{own[0]} (the problem's name "
                          "for its label), not both", show_got=False)
    for k in ["label"] + own[:1]:
        if k in lim:
            st.label_range = check_pair(src, f"limits.{k}", lim[k])
    if own:
        words[f"limits.{own[0]}"] = own[0]
    if "H" in lim:
        st.H_range = check_pair(src, "limits.H", lim["H"])
    st.label_words = words
    return DIRECTIONS[direction], st


def _direction(src, value) -> str:
    """both, increasing or decreasing, or increasing_<word> / decreasing_<word> with the
    problem's own word for its label (checked with the problem: check_label_words)."""
    if isinstance(value, str) and value.split("_", 1)[0] in ("increasing", "decreasing") \
            and value.count("_") >= 1 and value.split("_", 1)[1].isidentifier():
        return value
    return check_string(src, "continuation.direction", value, list(DIRECTIONS))


def check_label_words(src, settings, problem) -> None:
    """The problem's own words for its family label that the config used (limits.<word>,
    direction increasing_<word>) are the problem's label_key."""
    for key, word in getattr(settings, "label_words", {}).items():
        if word != problem.label_key:
            expected = (f"the problem's word for its label, {problem.label_key!r}"
                        if problem.label_key else "label (the problem names no word of its own)")
            raise ConfigError(src, key, expected, word)


def load_family_config(path: str) -> FamilyConfig:
    src = path
    text, data = read_yaml(path)
    check_document(src, data, TOP_KEYS)
    from verify.integrators import METHODS
    # Without the key, the system's default (verify/integrators.py: dop853, or the process's
    # PERIODIC_OC_INTEGRATOR).
    integrator = check_string(src, "integrator", data["integrator"], sorted(METHODS)) \
        if "integrator" in data else None
    name = check_run_name(src, data, path)
    start = _start(src, data, os.path.dirname(os.path.abspath(path)))
    directions, st = _settings(src, data)
    parameter = None
    if not directions:
        parameter, st = st, ContinuationSettings()
        if start["config"] is None:
            raise ConfigError(src, "start.config", "a run config to solve again at each value "
                              "(continuation.parameter traces the optimum by direct solves)",
                              show_got=False)
    tests = check_string(src, "tests", data.get("tests", "eigenvalues"),
                         ("eigenvalues", "full", "none") if parameter else ("eigenvalues", "full"))
    crossings = check_bool(src, "crossings", data.get("crossings", True))
    out = check_mapping(src, "output", data.get("output"), {"plots"})
    plots = check_bool(src, "output.plots", out.get("plots", True))
    for k in ("solution", "config", "period_doubling"):
        if start[k] is not None and not os.path.isfile(start[k]):
            raise ConfigError(src, f"start.{k}", "an existing file (relative paths are relative "
                              "to the config's folder)", start[k])
    cfg = FamilyConfig(name, path, start["solution"], start["config"], start["H"], directions, st,
                       tests, crossings, plots, text, start["fix"], integrator,
                       start["period_doubling"], start["event"], start["epsilon"])
    cfg.parameter = parameter
    return cfg
