"""Shared fixtures: the flat-Earth run and its verification, computed once per session."""
from __future__ import annotations

import os

import numpy as np
import pytest

# The tests' own trust file (problems/sources.py), inherited by the commands they start: a
# test run neither reads nor grows the user's.
if "PERIODIC_OC_TRUST_FILE" not in os.environ:
    import tempfile
    os.environ["PERIODIC_OC_TRUST_FILE"] = os.path.join(tempfile.mkdtemp(prefix="pc-trust-"),
                                                            "trusted-sources")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FLAT_CONFIG = os.path.join(ROOT, "configs", "flat_earth.yaml")


@pytest.fixture(scope="session")
def flat_run(tmp_path_factory):
    """(RunResult, path of the stored solution) of configs/flat_earth.yaml."""
    from transcription.config import load_config
    from transcription.run import solve
    from core.solution import save_solution

    cfg = load_config(FLAT_CONFIG)
    cfg.solver["print_level"] = 0
    result = solve(cfg)
    path = tmp_path_factory.mktemp("flat") / "solution.npz"
    save_solution(result.solution, str(path))
    return result, str(path)


@pytest.fixture(scope="session")
def flat_system(flat_run):
    from transcription.analysis import problem_of
    from verify.hamiltonian import HamiltonianSystem

    return HamiltonianSystem(problem_of(flat_run[0].solution))


@pytest.fixture(scope="session")
def flat_shot(flat_run, flat_system):
    from verify.shooting import shoot

    sol = flat_run[0].solution
    y0 = np.concatenate([sol.X[:, 0], sol.lam[:, 0]])
    return shoot(flat_system, y0, sol.durations, sol.level_values, sol.levels)


@pytest.fixture(scope="session")
def flat_verification(flat_system, flat_shot):
    from verify.sufficiency import verify_orbit

    return verify_orbit(flat_system, flat_shot)
