"""`PeriodicProblem`: any periodic optimal control problem, written once in CasADi.

A problem is its symbols and expressions: states x with their dynamics
dx/ds = f(x, u, p, T), smooth controls u, an optional switched symbol T that
takes one of a few named levels on each arc (bang-bang), free design
parameters p, the cost

    J = mayer(p, s_p) + (1 / s_p) * integral_0^{s_p} running_cost(x, u, p, T) ds

over the free period s_p, boundary conditions per state, and path
constraints.  It knows nothing of how it is discretized: the collocation NLP
(transcription/) and the Hamiltonian system of the verifier (verify/) are
both built from these expressions, and every derivative comes from CasADi.

Hooks let a problem add what only it knows: extra summary values, extra
figures, a family label (the quantity families are traced against) and its
own initial guess.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

BOUNDARY_KINDS = ("periodic", "shift", "free", "initial", "initial_periodic")


@dataclass(frozen=True)
class Boundary:
    """The boundary condition of one state.

    kind : "periodic"          x(s_p) = x(0)
           "shift"             x(s_p) = x(0) + shift
           "free"              no condition at either end
           "initial"           x(0) = initial, x(s_p) free
           "initial_periodic"  x(0) = x(s_p) = initial
    initial_range : (lo, hi) or None
        A periodic state whose start is bounded, lo <= x(0) = x(s_p) <= hi (either may be
        infinite): {"initial": [lo, hi], "periodic": True}.
    """

    kind: str = "periodic"
    shift: float = 0.0
    initial: float = 0.0
    initial_range: tuple | None = None

    @property
    def closes(self) -> bool:
        """The end is tied to the start (periodic or shifted): the orbit's part."""
        return self.kind in ("periodic", "shift", "initial_periodic")

    @property
    def fixes_start(self) -> bool:
        return self.kind in ("initial", "initial_periodic")

    def as_dict(self) -> dict:
        out = {"kind": self.kind}
        if self.kind == "shift":
            out["shift"] = self.shift
        if self.fixes_start:
            out["initial"] = self.initial
        if self.initial_range is not None:
            out["initial_range"] = list(self.initial_range)
        return out


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def parse_boundary(name: str, spec) -> Boundary:
    """One entry of PeriodicProblem(boundary=...); ValueError naming the state."""
    if spec is None or spec == "periodic":
        return Boundary("periodic")
    if spec == "free":
        return Boundary("free")
    if isinstance(spec, dict):
        keys = set(spec)
        if keys == {"shift"} and _is_number(spec["shift"]):
            return Boundary("shift", shift=float(spec["shift"]))
        if keys == {"initial", "periodic"} and isinstance(spec["initial"], (list, tuple)):
            rng = spec["initial"]
            if (spec["periodic"] is not True or len(rng) != 2 or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v)
                    for v in rng) or not rng[0] <= rng[1]):
                raise ValueError(f"boundary[{name!r}]: a bounded start is {{'initial': [lo, hi], "
                                 f"'periodic': True}} with lo <= hi (either may be inf), got {spec!r}")
            return Boundary("periodic", initial_range=(float(rng[0]), float(rng[1])))
        if "initial" in keys and keys <= {"initial", "periodic"} and _is_number(spec["initial"]):
            periodic = spec.get("periodic", False)
            if not isinstance(periodic, bool):
                raise ValueError(f"boundary[{name!r}]: 'periodic' must be true or false")
            return Boundary("initial_periodic" if periodic else "initial", initial=float(spec["initial"]))
    raise ValueError(f"boundary[{name!r}]: expected 'periodic', 'free', {{'shift': c}}, "
                     f"{{'initial': v}}, {{'initial': v, 'periodic': True}} or "
                     f"{{'initial': [lo, hi], 'periodic': True}}, got {spec!r}")


def _column(symbols: list) -> ca.SX:
    return ca.vertcat(*symbols) if symbols else ca.SX(0, 1)


def _check_symbol(kind: str, name, sym) -> None:
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"{kind}: name {name!r} must be an identifier")
    if not isinstance(sym, ca.SX) or not sym.is_symbolic() or sym.numel() != 1:
        raise ValueError(f"{kind}[{name!r}]: expected one scalar casadi.SX symbol, got {sym!r}")


def _as_expression(kind: str, value) -> ca.SX:
    if _is_number(value):
        return ca.SX(float(value))
    if isinstance(value, (ca.SX, ca.DM)) and ca.SX(value).numel() == 1:
        return ca.SX(value)
    raise ValueError(f"{kind}: expected a scalar casadi.SX expression or a number, got {value!r}")


def _check_depends_only_on(kind: str, expr: ca.SX, allowed: list) -> None:
    allowed_ids = {s.element_hash() for s in allowed}
    foreign = [str(s) for s in ca.symvar(expr) if s.element_hash() not in allowed_ids]
    if foreign:
        raise ValueError(f"{kind}: depends on undeclared symbol(s) {', '.join(sorted(set(foreign)))}")


def _check_bounds(kind: str, value) -> tuple:
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            or any(math.isnan(v) for v in value) or not value[0] <= value[1]):
        raise ValueError(f"{kind}: expected bounds [lower, upper] with lower <= upper, got {value!r}")
    return (float(value[0]), float(value[1]))


class PeriodicProblem:
    """A periodic optimal control problem (see the module docstring).

    Parameters
    ----------
    name : str
    states : dict name -> casadi.SX symbol, ordered (the order of x)
    dynamics : dict name -> expression, dx/ds for every state
    independent : str or casadi.SX symbol
        Name of the independent variable s (for labels), or its symbol: then `dynamics`,
        `running_cost`, `path` and `outputs` may depend on it and the problem is *forced*
        (periodic because something outside it is).  A forced problem's period is fixed:
        `forcing_period`, or bounds.period with lower = upper in the run config.  Inside,
        the independent variable becomes a clock state (dynamics 1, starting at 0, its end
        free), so that every part of the tool sees an autonomous problem.
    controls : dict name -> symbol, optional
        Smooth controls; may be empty.
    switched : dict, optional
        {"symbol": T, "levels": {"max": 5e4, "min": 0.0}}: T is constant on each
        arc at one of the levels.  The Hamiltonian must be affine in T.
    running_cost, mayer : expression or number
        J = mayer + (1/s_p) * integral of running_cost ds.  mayer may depend on the
        design parameters and on the period (the symbol passed as `period`, or a
        symbol named "period").
    design : dict name -> (symbol, [lower, upper]), optional
        Free static parameters.
    boundary : dict state name -> spec, optional
        "periodic" (default), {"shift": c}, "free", {"initial": v} or
        {"initial": v, "periodic": True}.
    path : dict name -> (expression, [lower, upper]), optional
        Path constraints, imposed at every collocation point.
    outputs : dict name -> expression, optional
        Quantities reported along the orbit (summary min/max, figures).
    period : casadi.SX symbol, optional
        The symbol that stands for s_p in `mayer`.
    bounds : dict state/control name -> [lower, upper], optional
        Default bounds (a run config may override them).
    summary, figures, family_label, guess, family_figures : hooks, optional
        summary(view) -> dict of extra summary values; figures(view, out_dir, title)
        -> list of paths; family_label = (name, function(view) -> float); guess(settings,
        levels) -> (durations, states(s), controls(s), fraction on the highest level) for
        problem-specific guess keys; family_figures(family arrays, summary, out_dir)
        -> list of paths.
    guess_keys : iterable of str
        The extra `guess:` keys the guess hook understands.
    guess_check : callable, optional
        guess_check(settings) -> list of (key, expected, value) for the guess keys whose
        values the guess hook cannot use (the config reports the first).
    summary_lines : callable, optional
        summary_lines(summary) -> lines that `optimize` prints for the summary hook's values.
    level_key, label_key : str, optional
        The problem's own names in a config: a phase may give its level as {level_key: ...};
        a family's `limits` may bound the label as `label_key`, and `direction` may say
        increasing_<label_key> or decreasing_<label_key>.
    forcing_period : float, optional
        The period of a forced problem's forcing (the run's period is held there).
    """

    def __init__(self, name, states, dynamics, *, independent="t", controls=None, switched=None,
                 running_cost=0, mayer=0, design=None, boundary=None, path=None, outputs=None,
                 period=None, bounds=None, summary=None, figures=None, family_label=None,
                 guess=None, guess_keys=(), family_figures=None, description="",
                 forcing_period=None, guess_check=None, summary_lines=None, level_key=None,
                 label_key=None):
        if not isinstance(name, str) or not name:
            raise ValueError("name: expected a non-empty string")
        states, dynamics, boundary = self._clock(independent, states, dynamics, boundary,
                                                 forcing_period)
        self.name, self.independent, self.description = name, str(independent), description
        self._set_symbols(states, controls or {}, design or {})
        self._set_switched(switched)
        self.period_symbol = self._period_symbol(period, mayer)
        self._set_expressions(dynamics, running_cost, mayer, path or {}, outputs or {})
        self._set_boundary(boundary or {})
        self.default_bounds = self._check_default_bounds(bounds or {})
        self.summary_hook, self.figures_hook, self.guess_hook = summary, figures, guess
        self.family_figures_hook = family_figures
        self.guess_keys = tuple(guess_keys)
        self.guess_check, self.summary_lines = guess_check, summary_lines
        self.level_key, self.label_key = level_key, label_key
        if family_label is not None and (not isinstance(family_label, tuple) or len(family_label) != 2
                                         or not callable(family_label[1])):
            raise ValueError("family_label: expected (name, function(view) -> float)")
        self.family_label = family_label
        self._build_functions()
        self._fingerprint = None

    # -- construction steps ----------------------------------------------------------------
    def _clock(self, independent, states, dynamics, boundary, forcing_period):
        """A forced problem's independent variable as a clock state: t' = 1, t(0) = 0."""
        self.clock_name, self.forcing_period = None, None
        if isinstance(independent, str):
            if forcing_period is not None:
                raise ValueError("forcing_period: only for a forced problem (independent given "
                                 "as its symbol)")
            return states, dynamics, boundary
        if not isinstance(independent, ca.SX) or not independent.is_symbolic() \
                or independent.numel() != 1:
            raise ValueError(f"independent: expected a name or a scalar casadi.SX symbol, got "
                             f"{independent!r}")
        name = str(independent)
        if not isinstance(states, dict) or not isinstance(dynamics, dict):
            return states, dynamics, boundary          # reported by _set_symbols
        if name in states or (boundary and name in boundary):
            raise ValueError(f"independent: {name!r} is also a state's name")
        if forcing_period is not None:
            if not _is_number(forcing_period) or forcing_period <= 0:
                raise ValueError(f"forcing_period: expected a positive number, got {forcing_period!r}")
            self.forcing_period = float(forcing_period)
        self.clock_name = name
        return ({**states, name: independent}, {**dynamics, name: 1.0},
                {**(boundary or {}), name: {"initial": 0.0}})

    @property
    def forced(self) -> bool:
        """The dynamics or costs depend on the independent variable (see `independent`)."""
        return self.clock_name is not None

    def _set_symbols(self, states, controls, design):
        for kind, entries in (("states", states), ("controls", controls), ("design", design)):
            if not isinstance(entries, dict):
                raise ValueError(f"{kind}: expected a mapping of names")
        if not states:
            raise ValueError("states: a problem needs at least one state")
        names = list(states) + list(controls) + list(design)
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"names must be unique across states, controls and design: {dup}")
        for n, s in states.items():
            _check_symbol("states", n, s)
        for n, s in controls.items():
            _check_symbol("controls", n, s)
        self.design_bounds = {}
        design_syms = {}
        for n, entry in design.items():
            if not isinstance(entry, tuple) or len(entry) != 2:
                raise ValueError(f"design[{n!r}]: expected (symbol, [lower, upper])")
            _check_symbol("design", n, entry[0])
            design_syms[n] = entry[0]
            self.design_bounds[n] = _check_bounds(f"design[{n!r}]", entry[1])
        syms = list(states.values()) + list(controls.values()) + list(design_syms.values())
        if len({s.element_hash() for s in syms}) != len(syms):
            raise ValueError("every state, control and design parameter needs its own symbol")
        self.state_names, self.control_names = tuple(states), tuple(controls)
        self.design_names = tuple(design)
        self.x = _column(list(states.values()))
        self.u = _column(list(controls.values()))
        self.p = _column(list(design_syms.values()))
        self.n_x, self.n_u, self.n_p = len(states), len(controls), len(design)

    def _set_switched(self, switched):
        if switched is None:
            self.T = ca.SX.sym("switched_level")
            self.levels, self.switched_name = {}, None
            return
        if not isinstance(switched, dict) or set(switched) != {"symbol", "levels"}:
            raise ValueError("switched: expected {'symbol': T, 'levels': {name: value, ...}}")
        _check_symbol("switched", "symbol", switched["symbol"])
        levels = switched["levels"]
        if not isinstance(levels, dict) or len(levels) < 2:
            raise ValueError("switched['levels']: expected at least two named levels")
        for k, v in levels.items():
            if not isinstance(k, str) or not k:
                raise ValueError(f"switched['levels']: level name {k!r} must be a string")
            if not _is_number(v):
                raise ValueError(f"switched['levels'][{k!r}]: expected a number, got {v!r}")
        if len({float(v) for v in levels.values()}) != len(levels):
            raise ValueError("switched['levels']: the levels must have distinct values")
        self.T = switched["symbol"]
        self.switched_name = str(self.T)
        self.levels = {k: float(v) for k, v in levels.items()}
        if self.T.element_hash() in {s.element_hash() for s in ca.symvar(ca.vertcat(self.x, self.u, self.p))}:
            raise ValueError("switched['symbol'] must not be a state, control or design symbol")

    @staticmethod
    def _period_symbol(period, mayer):
        if period is not None:
            _check_symbol("period", "period", period)
            return period
        if isinstance(mayer, ca.SX):
            for s in ca.symvar(mayer):
                if str(s) == "period":
                    return s
        return ca.SX.sym("period")

    def _set_expressions(self, dynamics, running_cost, mayer, path, outputs):
        if not isinstance(dynamics, dict):
            raise ValueError("dynamics: expected a mapping state name -> expression")
        missing = [n for n in self.state_names if n not in dynamics]
        extra = [n for n in dynamics if n not in self.state_names]
        if missing:
            raise ValueError(f"dynamics: no entry for state(s) {missing}")
        if extra:
            raise ValueError(f"dynamics: entries for undeclared state(s) {extra}")
        inner = [*ca.symvar(self.x), *ca.symvar(self.u), *ca.symvar(self.p), self.T]
        exprs = []
        for n in self.state_names:
            e = _as_expression(f"dynamics[{n!r}]", dynamics[n])
            _check_depends_only_on(f"dynamics[{n!r}]", e, inner)
            exprs.append(e)
        self.f = ca.vertcat(*exprs)
        self.ell = _as_expression("running_cost", running_cost)
        _check_depends_only_on("running_cost", self.ell, inner)
        self.mayer = _as_expression("mayer", mayer)
        _check_depends_only_on("mayer", self.mayer, [*ca.symvar(self.p), self.period_symbol])
        self.path_names, self.path_bounds, path_exprs = [], {}, []
        for n, entry in path.items():
            if not isinstance(n, str) or not isinstance(entry, tuple) or len(entry) != 2:
                raise ValueError(f"path[{n!r}]: expected (expression, [lower, upper])")
            e = _as_expression(f"path[{n!r}]", entry[0])
            _check_depends_only_on(f"path[{n!r}]", e, inner)
            self.path_names.append(n)
            self.path_bounds[n] = _check_bounds(f"path[{n!r}]", entry[1])
            path_exprs.append(e)
        self.path_names = tuple(self.path_names)
        self.g_path = _column(path_exprs)
        self.output_names, out_exprs = tuple(outputs), []
        for n, e in outputs.items():
            e = _as_expression(f"outputs[{n!r}]", e)
            _check_depends_only_on(f"outputs[{n!r}]", e, inner)
            out_exprs.append(e)
        self.y_out = _column(out_exprs)
        names = set(self.state_names) | set(self.control_names) | set(self.design_names)
        clash = sorted(names & (set(self.path_names) | set(self.output_names)))
        if clash or set(self.path_names) & set(self.output_names):
            raise ValueError(f"path and output names must differ from each other and from the "
                             f"states, controls and design: {clash or sorted(set(self.path_names) & set(self.output_names))}")

    def _set_boundary(self, boundary):
        if not isinstance(boundary, dict):
            raise ValueError("boundary: expected a mapping state name -> condition")
        unknown = [n for n in boundary if n not in self.state_names]
        if unknown:
            raise ValueError(f"boundary: entries for undeclared state(s) {unknown}")
        self.boundary = {n: parse_boundary(n, boundary.get(n)) for n in self.state_names}

    def _check_default_bounds(self, bounds) -> dict:
        out = {}
        for n, b in bounds.items():
            if n not in self.state_names and n not in self.control_names:
                raise ValueError(f"bounds: {n!r} is not a state or a control")
            out[n] = _check_bounds(f"bounds[{n!r}]", b)
        return out

    def _build_functions(self):
        x, u, p, T = self.x, self.u, self.p, self.T
        self.lam = ca.SX.sym("lam", self.n_x)
        self.H = self.ell + ca.dot(self.lam, self.f)
        args, names = [x, u, p, T], ["x", "u", "p", "T"]
        self.dynamics = ca.Function("dynamics", args, [self.f], names, ["f"])
        self.running_cost = ca.Function("running_cost", args, [self.ell], names, ["ell"])
        self.path_function = ca.Function("path", args, [self.g_path], names, ["g"])
        self.outputs_function = ca.Function("outputs", args, [self.y_out], names, ["y"])
        self.mayer_function = ca.Function("mayer", [p, self.period_symbol], [self.mayer],
                                          ["p", "period"], ["mayer"])
        hargs = [x, u, self.lam, p, T]
        hnames = ["x", "u", "lam", "p", "T"]
        self.hamiltonian = ca.Function("hamiltonian", hargs, [self.H], hnames, ["H"])
        self.switching_function = ca.Function("switching_function", hargs,
                                              [ca.jacobian(self.H, T)], hnames, ["H_T"])
        H_uu = ca.hessian(self.H, u)[0] if self.n_u else ca.SX(0, 0)
        self.control_hessian = ca.Function("H_uu", hargs, [H_uu], hnames, ["H_uu"])
        if self.switched_name is not None and not ca.jacobian(ca.jacobian(self.H, T), T).is_zero():
            raise ValueError("switched: the Hamiltonian must be affine in the switched symbol "
                             f"{self.switched_name} (bang-bang arcs)")

    # -- what downstream code asks -----------------------------------------------------------
    @property
    def switched(self) -> bool:
        return self.switched_name is not None

    def level_value(self, name: str) -> float:
        return self.levels[name] if self.switched else 0.0

    @property
    def extreme_levels(self) -> tuple:
        """(lowest, highest) level names; the Hamiltonian's minimum over T is at one of them."""
        ordered = sorted(self.levels, key=self.levels.get)
        return ordered[0], ordered[-1]

    def optimal_level(self, H_T: float) -> str:
        """The level that minimizes an H affine in T: the highest where H_T < 0."""
        lo, hi = self.extreme_levels
        return hi if H_T < 0 else lo

    @property
    def all_closed(self) -> bool:
        """Every state periodic or shifted: a true orbit, the paper's setting."""
        return all(b.kind in ("periodic", "shift") for b in self.boundary.values())

    def shift_vector(self) -> np.ndarray:
        return np.array([b.shift if b.kind == "shift" else 0.0 for b in self.boundary.values()])

    def bound_names(self) -> set:
        """Names a config's `bounds` may key."""
        return set(self.state_names) | set(self.control_names) | set(self.design_names) \
            | set(self.path_names)

    @property
    def fingerprint(self) -> str:
        """sha256 of the serialized symbolic problem (every expression, the levels and the
        boundary conditions).  Any change to the physics, a constant included, changes it."""
        if self._fingerprint is None:
            f = ca.Function("problem", [self.x, self.u, self.p, self.T, self.period_symbol, self.lam],
                            [self.f, self.ell, self.mayer, self.g_path, self.y_out, self.H])
            meta = json.dumps({"states": self.state_names, "controls": self.control_names,
                               "design": self.design_names, "levels": self.levels,
                               "design_bounds": self.design_bounds, "path_bounds": self.path_bounds,
                               "boundary": {n: b.as_dict() for n, b in self.boundary.items()},
                               **({"clock": self.clock_name, "forcing_period": self.forcing_period}
                                  if self.forced else {})},
                              sort_keys=True)
            self._fingerprint = hashlib.sha256((f.serialize() + meta).encode()).hexdigest()
        return self._fingerprint

    def __repr__(self):
        return (f"PeriodicProblem({self.name!r}: states {list(self.state_names)}, controls "
                f"{list(self.control_names)}, levels {list(self.levels)}, design "
                f"{list(self.design_names)})")


@dataclass
class OrbitView:
    """What a problem's hooks see of an orbit, direct or indirect.

    Attributes
    ----------
    problem : PeriodicProblem
    s : ndarray (q,)
        Sample points in [0, period]; an arc's end and the next arc's start both appear.
    x, u : ndarray (n_x, q), (n_u, q)
    lam : ndarray (n_x, q) or None
        Costates (the paper's convention H = ell + lam' f).
    arc : ndarray of int (q,)
    period : float
    durations : ndarray (P,)
    levels : list of str
    level_values : ndarray (P,)
    design : dict name -> value
    J : float
    dense : callable or None
        s -> x at any ranges (an accurate interpolant), for root finding.
    period_fixed : bool
        The run held the period fixed.
    lam_nodes : ndarray (n_x, k) or None
        The costates where they are known best (a collocation solution's
        collocation points), when they are not simply `lam`.
    """

    problem: PeriodicProblem
    s: np.ndarray
    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray | None
    arc: np.ndarray
    period: float
    durations: np.ndarray
    levels: list
    level_values: np.ndarray
    design: dict = field(default_factory=dict)
    J: float = float("nan")
    dense: object = None
    period_fixed: bool = False
    lam_nodes: np.ndarray | None = None

    def state(self, name: str) -> np.ndarray:
        return self.x[self.problem.state_names.index(name)]

    def costate(self, name: str) -> np.ndarray:
        return self.lam[self.problem.state_names.index(name)]

    def control(self, name: str) -> np.ndarray:
        return self.u[self.problem.control_names.index(name)]

    @property
    def p(self) -> np.ndarray:
        return np.array([self.design[n] for n in self.problem.design_names], dtype=float)

    def outputs(self) -> dict:
        """Every output of the problem at the samples."""
        q = self.s.size
        T = self.level_values[self.arc][None, :]
        P = np.repeat(self.p[:, None], q, axis=1)
        Y = np.asarray(self.problem.outputs_function.map(q)(self.x, self.u, P, T)).reshape(-1, q)
        return {n: Y[i] for i, n in enumerate(self.problem.output_names)}
