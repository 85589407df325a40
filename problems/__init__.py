"""The physics: any periodic optimal control problem (PeriodicProblem) and the loader of
problem files and builtins.  The builtin cruise vehicle, its parameters and its steady
cruise are in problems.cruise."""
from .periodic import Boundary, OrbitView, PeriodicProblem
from .loader import (ProblemError, ProblemIdentityError, ProblemSpec, build_problem, identity,
                     rebuild)

__all__ = ["PeriodicProblem", "Boundary", "OrbitView", "ProblemSpec", "ProblemError",
           "ProblemIdentityError", "build_problem", "identity", "rebuild"]
