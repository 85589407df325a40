"""Vehicle and atmosphere parameters of the periodic-cruise model.

The defaults are the values of Sec. V of the paper (Speyer, Dannemiller and
Walker, "Periodic Optimal Cruise of an Atmospheric Vehicle").  Units are the
paper's: feet, pounds, slugs and seconds.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class VehicleParameters:
    """Physical parameters, in the paper's units.

    Attributes
    ----------
    C_D0 : float
        Zero-lift drag coefficient (-).
    K : float
        Induced-drag factor, C_D = C_D0 + K C_L**2 (-).
    F : float
        Length scale of the scaled variables h/F, r/F, f/F (ft).
    S : float
        Reference area (ft**2).
    g : float
        Gravitational acceleration (ft/s**2).
    W : float
        Vehicle weight, constant (lb).
    nu : float
        Fuel-consumption constant, sigma = nu*M (1/s).
    a : float
        Speed of sound, constant in the isothermal stratosphere (ft/s).
    rho0 : float
        Density at h = 0 of the exponential fit (slug/ft**3).
    beta : float
        Inverse density scale height (1/ft).
    T_max, T_min : float
        Thrust bounds (lb).
    R0 : float
        Earth radius (ft); used only for the spherical Earth.
    """

    C_D0: float = 0.02
    K: float = 0.8
    F: float = 5.0e5
    S: float = 24.0**2
    g: float = 32.174
    W: float = 70000.0
    nu: float = 0.1
    a: float = 967.705
    rho0: float = 4.0009819e-3
    beta: float = 4.8100264e-5
    T_max: float = 50000.0
    T_min: float = 0.0
    R0: float = 2.1e7

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"parameter {f.name!r} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"parameter {f.name!r} must be finite, got {value!r}")
            minimum_ok = value >= 0.0 if f.name == "T_min" else value > 0.0
            if not minimum_ok:
                bound = "non-negative" if f.name == "T_min" else "positive"
                raise ValueError(f"parameter {f.name!r} must be {bound}, got {value!r}")
        if self.T_min >= self.T_max:
            raise ValueError(f"parameter 'T_min' must be below T_max={self.T_max}, got {self.T_min}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes) -> "VehicleParameters":
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return {name: float(getattr(self, name)) for name in self.names()}

    @property
    def R0_bar(self) -> float:
        """Scaled Earth radius R0/F (-)."""
        return self.R0 / self.F
