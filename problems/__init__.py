"""The physics of periodic cruise: parameters, the symbolic model and steady cruise."""
from .parameters import VehicleParameters
from .vehicle import CruiseModel, EARTH_MODELS
from .steady import SteadyCruise, steady_cruise, steady_cruise_at_energy, flat_steady_cost

__all__ = ["VehicleParameters", "CruiseModel", "EARTH_MODELS", "SteadyCruise",
           "steady_cruise", "steady_cruise_at_energy", "flat_steady_cost"]
