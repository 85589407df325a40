"""Parameter sweeps of optimize + verify, in this process or on a Dask cluster (the `sweep`
command).  Public names: load_sweep_config, SweepConfig, plan, run_point."""
__all__ = ["load_sweep_config", "SweepConfig", "plan", "run_point"]

_WHERE = {"load_sweep_config": "config", "SweepConfig": "config", "plan": "plan", "run_point": "point"}


def __getattr__(name):
    if name in _WHERE:
        import importlib
        return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
