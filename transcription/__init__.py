"""The direct half: LGR collocation of periodic orbits, stored solutions and the optimize command.

Public names (imported on first use, so that the command starts fast):
optimize, RunResult, RunConfig, load_config, parse_config, OrbitSolution, load_solution,
save_solution.
"""
__all__ = ["optimize", "RunResult", "RunConfig", "load_config", "parse_config", "OrbitSolution",
           "load_solution", "save_solution"]

_WHERE = {"optimize": "api", "RunResult": "run", "RunConfig": "config", "load_config": "config",
          "parse_config": "config", "OrbitSolution": "core.solution", "load_solution": "core.solution",
          "save_solution": "core.solution"}


def __getattr__(name):
    if name in _WHERE:
        import importlib
        where = _WHERE[name]
        return getattr(importlib.import_module(where if "." in where else f"{__name__}.{where}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
