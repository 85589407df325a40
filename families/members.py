"""The members of a family in a parameter and the structure a step must keep: what the
trace (parameter.py) and the pseudo-arclength corrector (arclength.py) both build."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ParameterMember:
    """One optimum of the trace: the parameter's value and what the direct solve and the
    verifier found there."""

    index: int
    value: float
    J: float
    period: float
    design: dict
    status: str
    structure: str                  # the arcs (level and duration) and the active bounds
    active_bounds: list
    mesh_points: int
    mesh_error: float
    step: float
    kind: str = "direct"            # "direct" (a solve at a fixed value) or "arclength"
    verdict: str = ""
    reason: str = ""                # the verdict's
    note: str = ""                  # why the step was taken although it changed something
    negative_curvature: int | None = None   # of the NLP's reduced Hessian (arclength members)
    seconds: float = 0.0
    solution: object = field(default=None, repr=False)
    summary: dict = field(default_factory=dict, repr=False)
    problem: object = field(default=None, repr=False)   # built at this value

    def as_row(self, name: str) -> dict:
        row = {"index": self.index, name: self.value, "J": self.J, "period": self.period}
        row.update(self.design)
        row.update({"status": self.status, "verdict": self.verdict, "structure": self.structure,
                    "active_bounds": " ".join(self.active_bounds), "mesh_points": self.mesh_points,
                    "mesh_error": self.mesh_error, "step": self.step, "kind": self.kind,
                    "negative_curvature": "" if self.negative_curvature is None
                    else self.negative_curvature,
                    "verdict_reason": self.reason, "note": self.note})
        return row


def structure_of(summary: dict) -> str:
    """The arcs (levels in order) and the active bounds: what a step must not change."""
    arcs = " -> ".join(a["level"] for a in summary.get("structure", []) if a.get("level"))
    bounds = ", ".join(sorted(summary.get("active_bounds", [])))
    vanish = summary.get("vanishing_arcs") or []
    parts = [arcs or "one arc"]
    if bounds:
        parts.append(f"active: {bounds}")
    if vanish:
        parts.append(f"vanishing arcs {vanish}")
    return "; ".join(parts)
