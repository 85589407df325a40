"""Finding a problem: the builtins and user problem files, and a problem's identity.

A problem file is a Python module with two names: PARAMETERS, a dict of
default parameter values (numbers), and build(p), which takes a dict of
parameter values and returns a PeriodicProblem.  A builtin is a module of
this package with the same two names (and OPTIONS for extra keys, such as
the cruise problem's `earth`).

A stored result carries its problem's identity: the builtin name and options
or the file's path and sha256, the parameters, and the fingerprint of the
symbolic problem.  `rebuild` builds the problem again and refuses one that
is not the same (a changed file, a changed model).
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import math
import os
import sys
from dataclasses import dataclass, field

from .periodic import PeriodicProblem

BUILTINS = {"cruise": "problems.cruise"}


class ProblemError(ValueError):
    """A problem that cannot be loaded or built; the message is one line."""


class ProblemIdentityError(ProblemError):
    """A stored result whose problem cannot be rebuilt exactly as it was."""


@dataclass
class ProblemSpec:
    """Which problem, with which parameters.

    Attributes
    ----------
    builtin : str or None
    file : str or None
        Absolute path of a problem file.
    options : dict
        Builtin options (e.g. {"earth": "flat"}).
    parameters : dict
        Every parameter value (the defaults with the overrides applied).
    """

    builtin: str | None = None
    file: str | None = None
    options: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        return self.builtin or (os.path.basename(self.file) if self.file else "?")


def file_sha256(path: str) -> str:
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def load_module(spec: ProblemSpec):
    """The module of a builtin or of a problem file; ProblemError if it cannot be imported."""
    if spec.builtin is not None:
        if spec.builtin not in BUILTINS:
            raise ProblemError(f"unknown builtin problem {spec.builtin!r} (known: {sorted(BUILTINS)})")
        return importlib.import_module(BUILTINS[spec.builtin])
    path = spec.file
    if not path or not os.path.isfile(path):
        raise ProblemError(f"{path}: no such problem file")
    name = "periodic_problem_" + hashlib.sha256(os.path.abspath(path).encode()).hexdigest()[:16]
    module_spec = importlib.util.spec_from_file_location(name, path)
    if module_spec is None or module_spec.loader is None:
        raise ProblemError(f"{path}: not an importable Python file")
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[name] = module
    try:
        module_spec.loader.exec_module(module)
    except BaseException as exc:     # the user's code: any failure is bad input
        sys.modules.pop(name, None)
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        raise ProblemError(f"{path}: failed to import ({_one_line(exc)})") from None
    return module


def default_parameters(module, where: str) -> dict:
    params = getattr(module, "PARAMETERS", None)
    if not isinstance(params, dict) or not callable(getattr(module, "build", None)):
        raise ProblemError(f"{where}: a problem file must define PARAMETERS (a dict) and build(p)")
    for k, v in params.items():
        if not isinstance(k, str) or isinstance(v, bool) or not isinstance(v, (int, float)) \
                or not math.isfinite(v):
            raise ProblemError(f"{where}: PARAMETERS[{k!r}] must be a finite number, got {v!r}")
    return {k: float(v) for k, v in params.items()}


def build_problem(spec: ProblemSpec) -> PeriodicProblem:
    """Build the problem of a spec; ProblemError (one line) if the user's code fails."""
    module = load_module(spec)
    where = spec.file or f"builtin {spec.builtin}"
    defaults = default_parameters(module, where)
    params = dict(defaults, **spec.parameters)
    try:
        problem = module.build(params, **spec.options)
    except BaseException as exc:
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        raise ProblemError(f"{where}: build(p) failed ({_one_line(exc)})") from None
    if not isinstance(problem, PeriodicProblem):
        raise ProblemError(f"{where}: build(p) must return a problems.PeriodicProblem, got "
                           f"{type(problem).__name__}")
    spec.parameters = params
    problem.spec = spec
    return problem


def identity(problem: PeriodicProblem) -> dict:
    """What identifies a built problem in a stored result."""
    import casadi as ca
    spec = problem.spec
    out = {"name": problem.name, "parameters": dict(spec.parameters),
           "fingerprint": problem.fingerprint, "casadi": ca.__version__}
    if spec.builtin is not None:
        out.update(builtin=spec.builtin, options=dict(spec.options))
    else:
        out.update(file=os.path.abspath(spec.file), sha256=file_sha256(spec.file))
    return out


def rebuild(ident: dict, what: str) -> PeriodicProblem:
    """The problem a stored result was computed with, built again and checked.

    Raises ProblemIdentityError when the file is missing or changed, or when the
    problem built now is not the one that produced the result.
    """
    if not isinstance(ident, dict) or "fingerprint" not in ident:
        raise ProblemIdentityError(f"{what}: carries no problem identity")
    if ident.get("builtin") is not None:
        spec = ProblemSpec(builtin=ident["builtin"], options=dict(ident.get("options", {})),
                           parameters=dict(ident.get("parameters", {})))
    else:
        path = ident.get("file")
        if not path or not os.path.isfile(path):
            raise ProblemIdentityError(f"{what}: its problem file {path} is missing")
        if file_sha256(path) != ident.get("sha256"):
            raise ProblemIdentityError(f"{what}: its problem file {path} has changed since the "
                                       "result was computed (sha256 differs)")
        spec = ProblemSpec(file=path, parameters=dict(ident.get("parameters", {})))
    try:
        problem = build_problem(spec)
    except ProblemError as exc:
        raise ProblemIdentityError(f"{what}: cannot rebuild its problem: {exc}") from None
    if problem.fingerprint != ident["fingerprint"]:
        note = ""
        if ident.get("casadi") not in (None, __import__("casadi").__version__):
            note = f"; it was written with CasADi {ident['casadi']}"
        raise ProblemIdentityError(
            f"{what}: the stored problem (fingerprint {str(ident['fingerprint'])[:12]}) is not "
            f"the one built now from its parameters (fingerprint {problem.fingerprint[:12]}): "
            f"the physics was changed{note}")
    return problem
