"""The physics: any periodic optimal control problem (PeriodicProblem), the builtin cruise
vehicle, its parameters and steady cruise, and the loader of user problem files."""
from .parameters import VehicleParameters
from .periodic import Boundary, OrbitView, PeriodicProblem
from .loader import (ProblemError, ProblemIdentityError, ProblemSpec, build_problem, identity,
                     rebuild)
from .vehicle import CruiseModel, EARTH_MODELS
from .steady import SteadyCruise, steady_cruise, steady_cruise_at_energy, flat_steady_cost

__all__ = ["PeriodicProblem", "Boundary", "OrbitView", "ProblemSpec", "ProblemError",
           "ProblemIdentityError", "build_problem", "identity", "rebuild", "VehicleParameters",
           "CruiseModel", "EARTH_MODELS", "SteadyCruise", "steady_cruise", "steady_cruise_at_energy",
           "flat_steady_cost"]
