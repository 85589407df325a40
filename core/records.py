"""Typed records of what crosses between the halves.

RunRecord: how a stored orbit was computed (the solver's counters and settings, the
bounds and the active set, the mesh error, whether the period was held): what `verify`
needs to judge a solution as it was computed.  It is stored with the orbit (the
`stats_json` of core/solution.py) and never changed after it is built.

The run statuses: a run whose status is in STORED produced a solution worth storing
and verifying; the QUALIFIED ones say why it is not plainly `optimal`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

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
