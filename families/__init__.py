"""Families of periodic extremals: continuation, bifurcations and the `family` command.

Public names (imported on first use, so that the command starts fast):
trace_family, FamilyResult, FamilyConfig, load_family_config, write_family.
"""
__all__ = ["trace_family", "FamilyResult", "FamilyConfig", "load_family_config", "write_family"]

_WHERE = {"trace_family": "run", "FamilyResult": "result", "FamilyConfig": "config",
          "load_family_config": "config", "write_family": "store"}


def __getattr__(name):
    if name in _WHERE:
        import importlib
        return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
