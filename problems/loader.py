"""Finding a problem: the builtins and user problem files, and a problem's identity.

A problem file is a Python module with two names: PARAMETERS, a dict of
default parameter values (numbers), and build(p), which takes a dict of
parameter values and returns a PeriodicProblem.  A builtin is a module of
this package with the same two names (and OPTIONS for extra keys, such as
the cruise problem's `earth`).

A stored result carries its problem's identity: the builtin name and options
or the file's path, its source text and sha256, the parameters, and the
fingerprint of the symbolic problem.  `rebuild` builds the problem again,
running only code the user chose (sources.py), and refuses one that is not
the same (a changed file, a changed model).
"""
from __future__ import annotations

import importlib
import math
import os
import sys
import types
from dataclasses import dataclass, field

from . import sources
from .periodic import PeriodicProblem

# The registry of builtin problems, and the one a config without a problem section runs.
BUILTINS = {"cruise": "problems.cruise"}
DEFAULT_BUILTIN = "cruise"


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
    source : str or None
        The problem file's text, read once: the code that runs is the code hashed.
    """

    builtin: str | None = None
    file: str | None = None
    options: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)
    source: str | None = field(default=None, repr=False)

    @property
    def sha256(self) -> str | None:
        return sources.source_sha256(self.source) if self.source is not None else None

    @property
    def label(self) -> str:
        return self.builtin or (os.path.basename(self.file) if self.file else "?")


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


_modules: dict = {}        # (path, sha256) -> module: a source runs once per process


def load_module(spec: ProblemSpec):
    """The module of a builtin or of a problem file; ProblemError if it cannot be imported.

    A file's text comes from spec.source when set (a stored result's, checked by the
    caller), else from a sweep task (sources.provided), else from the file, which the
    user named: it is then remembered as trusted."""
    if spec.builtin is not None:
        if spec.builtin not in BUILTINS:
            raise ProblemError(f"unknown builtin problem {spec.builtin!r} (known: {sorted(BUILTINS)})")
        return importlib.import_module(BUILTINS[spec.builtin])
    path = spec.file
    if spec.source is None:
        spec.source = sources.provided_source(path) if path else None
    if spec.source is None:
        if not path or not os.path.isfile(path):
            raise ProblemError(f"{path}: no such problem file")
        try:
            spec.source = sources.read_source(path)
        except (OSError, ValueError) as exc:
            raise ProblemError(f"{path}: cannot read the problem file ({_one_line(exc)})") from None
        sources.remember(spec.sha256, os.path.abspath(path))
    key = (os.path.abspath(path), spec.sha256)
    if key not in _modules:
        _modules[key] = _exec_source(path, spec.source, spec.sha256)
    return _modules[key]


def _exec_source(path: str, source: str, sha256: str):
    name = "periodic_problem_" + sha256[:16]
    module = types.ModuleType(name)
    module.__file__ = os.path.abspath(path)
    sys.modules[name] = module
    try:
        exec(compile(source, module.__file__, "exec"), module.__dict__)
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
        if spec.source is None:
            load_module(spec)
        out.update(file=os.path.abspath(spec.file), sha256=spec.sha256, source=spec.source)
    return out


def rebuild(ident: dict, what: str, problem_file: str | None = None,
            trust_source: bool = False) -> PeriodicProblem:
    """The problem a stored result was computed with, built again and checked.

    A problem file's code runs only if the user chose it (sources.py): `problem_file`
    (a copy of the file, whose sha256 must match), or the stored source when its sha256
    was run before on this machine or `trust_source` confirms it.  Raises
    ProblemIdentityError when none applies, or when the problem built now is not the
    one that produced the result.
    """
    if not isinstance(ident, dict) or not isinstance(ident.get("fingerprint"), str):
        raise ProblemIdentityError(f"{what}: carries no problem identity")
    for key in ("parameters", "options"):
        value = ident.get(key) or {}
        if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
            raise ProblemIdentityError(f"{what}: its problem identity's {key} is not a mapping of names")
    if ident.get("builtin") is not None:
        if problem_file is not None:
            raise ProblemIdentityError(f"{what}: its problem is the builtin {ident['builtin']!r}, "
                                       "not a file: --problem does not apply")
        spec = ProblemSpec(builtin=str(ident["builtin"]), options=dict(ident.get("options") or {}),
                           parameters=dict(ident.get("parameters") or {}))
    else:
        spec = ProblemSpec(file=str(ident.get("file") or "problem.py"),
                           parameters=dict(ident.get("parameters") or {}),
                           source=_chosen_source(ident, what, problem_file, trust_source))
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


def _chosen_source(ident: dict, what: str, problem_file: str | None, trust_source: bool) -> str:
    """The text of the problem file a result names, from a source the user chose."""
    sha, path = ident.get("sha256"), ident.get("file")
    stored = ident.get("source")
    if not isinstance(sha, str) or (stored is not None and not isinstance(stored, str)):
        raise ProblemIdentityError(f"{what}: its problem identity is malformed (file, sha256, source)")
    if stored is not None and sources.source_sha256(stored) != sha:
        raise ProblemIdentityError(f"{what}: its stored problem source does not match its sha256")
    if problem_file is not None:
        try:
            text = sources.read_source(problem_file)
        except (OSError, ValueError) as exc:
            raise ProblemIdentityError(f"--problem {problem_file}: cannot read it ({_one_line(exc)})") from None
        if sources.source_sha256(text) != sha:
            raise ProblemIdentityError(f"--problem {problem_file}: not the problem file {what} was "
                                       f"computed with (sha256 {sources.source_sha256(text)[:12]}, "
                                       f"stored {sha[:12]})")
        sources.remember(sha, os.path.abspath(problem_file))
        return text
    if stored is not None and (trust_source or sources.trusted(sha)):
        sources.remember(sha, str(path))
        return stored
    if stored is None and sources.trusted(sha) and path and os.path.isfile(path):
        # An older result without its source: the file the user ran, if still unchanged.
        try:
            text = sources.read_source(path)
        except (OSError, ValueError):
            text = None
        if text is not None and sources.source_sha256(text) == sha:
            return text
    if stored is None:
        raise ProblemIdentityError(f"{what}: its problem file {path} (sha256 {sha[:12]}) is not "
                                   "stored in it: pass --problem FILE, a copy of that file")
    raise ProblemIdentityError(
        f"{what}: its problem is the file {path} (sha256 {sha[:12]}), which has not been run on "
        f"this machine: a data file never runs code by itself; pass --problem FILE (a copy, "
        "checked by sha256) or --trust-source to run the source stored in it")
