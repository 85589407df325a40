"""The indirect half: the Hamiltonian system, shooting, the second-order sufficiency tests and
the verdict.

Public names (imported on first use, so that the command starts fast):
verify_solution, Verification, HamiltonianSystem, shoot, verdict_of.
"""
__all__ = ["verify_solution", "Verification", "HamiltonianSystem", "shoot", "verdict_of"]

_WHERE = {"verify_solution": "api", "Verification": "sufficiency", "HamiltonianSystem": "hamiltonian",
          "shoot": "shooting", "verdict_of": "verdict"}


def __getattr__(name):
    if name in _WHERE:
        import importlib
        return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
