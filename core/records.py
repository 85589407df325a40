"""Typed records of what crosses between the halves.

RunRecord: how a stored orbit was computed (the solver's counters and settings, the
bounds and the active set, the mesh error, whether the period was held): what `verify`
needs to judge a solution as it was computed.  It is stored with the orbit (the
`stats_json` of core/solution.py) and never changed after it is built.

The run statuses: a run whose status is in STORED produced a solution worth storing
and verifying; the QUALIFIED ones say why it is not plainly `optimal`.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from types import MappingProxyType

QUALIFIED = ("acceptable", "mesh_too_coarse", "at_bound")
STORED = ("optimal",) + QUALIFIED


def is_stored(status: str) -> bool:
    """The run produced a solution worth storing and verifying."""
    return status in STORED


@dataclass(frozen=True)
class RunRecord:
    """How an orbit was computed.

    source : "collocation", "pseudo-arclength" or "indirect shooting"
    guess : what the solve started from
    iterations, solve_seconds, build_seconds : the NLP solver's totals (s)
    stages : per stage: stage, status, iterations, solve_seconds, J
    ipopt_status : the solver's own last word
    scaling : the NLP's scales (objective, variables, constraints)
    period_fixed : the config held the period (lower = upper)
    mesh_controls : "points" or "piecewise_constant"
    active_bounds : the bounds and path constraints at their limits ("name lower|upper")
    bounds : the run config's bounds, name -> [lower, upper]
    solver : the run config's solver options
    mesh_error : the estimated relative mesh error of the orbit (None: not estimated)
    extra : anything else the writer recorded (a family's name, the members around a
        crossing)
    """

    source: str = "collocation"
    guess: str = ""
    iterations: int = 0
    solve_seconds: float = 0.0
    build_seconds: float = 0.0
    stages: tuple = ()
    ipopt_status: str = ""
    scaling: dict = field(default_factory=dict)
    period_fixed: bool = False
    mesh_controls: str = "points"
    active_bounds: tuple = ()
    bounds: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)
    mesh_error: float | None = None
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready: the fields by name, `extra`'s entries beside them."""
        out = {k: v for k, v in asdict(self).items() if k != "extra"}
        out["stages"], out["active_bounds"] = list(self.stages), list(self.active_bounds)
        out["bounds"] = {k: list(v) for k, v in self.bounds.items()}
        out.update(self.extra)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "RunRecord":
        """From a stored dict (files of every version: missing keys take the defaults,
        unknown ones go to `extra`)."""
        names = {f.name for f in fields(cls)} - {"extra"}
        known = {k: v for k, v in data.items() if k in names}
        known["stages"] = tuple(known.get("stages", ()))
        known["active_bounds"] = tuple(known.get("active_bounds", ()))
        known["bounds"] = {k: tuple(v) for k, v in (known.get("bounds") or {}).items()}
        return cls(**known, extra={k: v for k, v in data.items() if k not in names})


# The report's headline: typed fields.  Everything else a route of `verify` computes (the
# shooting history, the conditions, eigenvalues, Riccati solutions, the direct second
# variation...) is in `details`, under the names verification.json gives them.
_OPTIONAL = ("period_mode", "seconds", "solution")
_FLAGS = ("interrupted", "declined")


@dataclass(frozen=True)
class VerificationReport(Mapping):
    """What `verify` found about one orbit, built once and never changed (`extended`
    returns a new report).  A read-only mapping as well: report[key] is a headline field or
    an entry of `details`, exactly as verification.json (to_dict()) has them.

    verdict : "locally_minimizing", "not_minimizing" or "inconclusive"
    reason : why, in one sentence
    converged : the orbit was closed (shooting) or re-solved (direct route)
    message : the closing solver's last word
    period_mode : "free" or "fixed" (None: not said, an orbit verified inside a family)
    warnings : what the verdict does not cover
    seconds : the verification's wall time (s)
    solution : the verified file's absolute path
    interrupted : a signal stopped the tests after the orbit was closed
    declined : the problem is outside what verify treats (the reason says why)
    details : the tests' figures, JSON-ready
    """

    verdict: str
    reason: str
    converged: bool
    message: str
    period_mode: str | None = None
    warnings: tuple = ()
    seconds: float | None = None
    solution: str | None = None
    interrupted: bool = False
    declined: bool = False
    details: Mapping = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "details", MappingProxyType(dict(self.details)))
        object.__setattr__(self, "warnings", tuple(self.warnings))

    @classmethod
    def from_dict(cls, data: dict) -> "VerificationReport":
        """From a route's draft (or a verification.json): the headline keys become fields."""
        head = {"verdict", "reason", "converged", "message", "warnings"} | set(_OPTIONAL) | set(_FLAGS)
        d = dict(data)
        return cls(verdict=d.pop("verdict", "inconclusive"), reason=d.pop("reason", ""),
                   converged=bool(d.pop("converged", False)), message=str(d.pop("message", "")),
                   warnings=tuple(d.pop("warnings", ())),
                   **{k: d.pop(k) for k in set(_OPTIONAL) | set(_FLAGS) if k in d},
                   details={k: v for k, v in d.items() if k not in head})

    def extended(self, *, reason_suffix: str = "", warnings=(), details=None, **fields_) -> "VerificationReport":
        """A new report: this one with more warnings, details, a longer reason or new fields."""
        return replace(self, reason=self.reason + reason_suffix,
                       warnings=self.warnings + tuple(warnings),
                       details={**self.details, **(details or {})}, **fields_)

    def to_dict(self) -> dict:
        out = {"converged": self.converged, "message": self.message}
        out.update(self.details)
        out.update({k: getattr(self, k) for k in _FLAGS if getattr(self, k)})
        out.update(verdict=self.verdict, reason=self.reason)
        if self.warnings:
            out["warnings"] = list(self.warnings)
        out.update({k: getattr(self, k) for k in _OPTIONAL if getattr(self, k) is not None})
        return out

    def __getitem__(self, key):
        return self.to_dict()[key]

    def __iter__(self):
        return iter(self.to_dict())

    def __len__(self):
        return len(self.to_dict())
