"""`optimize`: a run config in, a RunResult out (the library entry point of the direct half)."""
from __future__ import annotations

import os

from .config import RunConfig, load_config, parse_config
from .run import RunResult, solve


def optimize(config, *, quiet: bool = True, base_dir: str | None = None, log=None) -> RunResult:
    """Solve the problem of a run config.

    Parameters
    ----------
    config : str, os.PathLike, dict or RunConfig
        A YAML file, its decoded document (paths inside it are relative to base_dir,
        default the working directory), or a checked RunConfig.
    quiet : bool
        No Ipopt log.

    Raises ConfigError (a ValueError) with a one-line message for bad input.
    """
    if isinstance(config, RunConfig):
        cfg = config
    elif isinstance(config, dict):
        cfg = parse_config(config, "<config>", os.path.abspath(base_dir or os.getcwd()))
    else:
        cfg = load_config(os.fspath(config))
    if quiet:
        cfg.solver["print_level"] = 0
    return solve(cfg, log=log or (lambda *a: None))
