"""A traced family of extremals as a result: its members, events and verified H = J
crossings, and the name and version of its stored format."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from verify.hamiltonian import HamiltonianSystem
from verify.shooting import Orbit
from .continuation import label_name

FAMILY_FORMAT = "periodic-family"
LEGACY_FAMILY_FORMATS = ("periodic-cruise-family",)     # read as FAMILY_FORMAT
FAMILY_VERSION = 2     # 2: any problem (label, levels, problem identity)


@dataclass
class Crossing:
    """A free-period (H = J) orbit of the family, verified."""

    index: int
    orbit: Orbit
    report: dict
    between: tuple
    label: float
    extras: dict = field(default_factory=dict)

    def as_dict(self, label: str) -> dict:
        out = {label: self.label, "label": self.label, "J": self.orbit.J, "H": self.orbit.H,
               "period": self.orbit.period,
               "switch_ranges": [float(v) for v in self.orbit.switch_ranges],
               "verdict": self.report["verdict"], "reason": self.report["reason"],
               "between_members": list(self.between), "eigenvalues": self.report.get("eigenvalues"),
               "switch_curvature": [c["J_riri"] for c in self.report.get("switch_curvature", [])],
               "riccati_bounded": self.report["conditions"].get("riccati", {}).get("pass"),
               "closure": self.report["closure"]}
        out.update(self.extras)
        return out


@dataclass
class FamilyResult:
    """A traced family: its members in order along the family, events, branch stops, the
    verified H = J crossings.  `complete` is False for a run that was interrupted or failed."""

    hs: HamiltonianSystem | None
    levels: list
    members: list
    events: list
    stops: list
    level_values: np.ndarray | None
    crossings: list
    failed_crossings: list
    start_solution: object
    complete: bool
    seconds: float

    @property
    def label(self) -> str:
        return label_name(self.hs.problem) if self.hs is not None else "label"

    def to_dict(self) -> dict:
        """The family summary (what summary.json holds)."""
        ms, label = self.members, self.label
        kinds = lambda k: [e for e in self.events if e["kind"] == k]
        return {
            "complete": bool(self.complete), "members": len(ms), "label": label,
            "crossings": [c.as_dict(label) for c in self.crossings],
            "failed_crossings": self.failed_crossings,
            "folds": [e["label"] for e in kinds("fold")],
            "unit_circle_events": kinds("unit_circle"),
            "switch_structure_events": kinds("switch_structure"),
            "legendre_clebsch_events": kinds("legendre_clebsch"),
            "branches": self.stops,
            "label_range": [float(min(m.label for m in ms)), float(max(m.label for m in ms))],
            "max_closure": float(max(m.closure for m in ms)),
            "max_H_variation": float(max(m.H_variation for m in ms)),
            "min_H_uu": float(min(m.min_H_uu for m in ms)),
            "seconds": self.seconds, "seconds_per_member": self.seconds / max(len(ms), 1),
        }
