"""family in a problem parameter (issue 18): the optimum followed by direct solves, checked
member by member against known optima, and a fold passed by pseudo-arclength."""
import csv
import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml

from .conftest import ROOT
from .test_examples import pumped_cost

HERE = os.path.dirname(os.path.abspath(__file__))
PUMP = {"zeta": 0.08, "k": 0.3, "u_on": 0.25}


def _family(tmp_path, start: dict, continuation: dict, problem_file: str, tests="eigenvalues",
            extra=None):
    shutil.copy(problem_file, tmp_path / os.path.basename(problem_file))
    (tmp_path / "start.yaml").write_text(yaml.safe_dump(start))
    fam = {"start": {"config": "start.yaml"}, "continuation": continuation, "tests": tests,
           "output": {"plots": False}}
    fam.update(extra or {})
    (tmp_path / "family.yaml").write_text(yaml.safe_dump(fam))
    return str(tmp_path / "family.yaml")


def _pump_start(problem="pumped_oscillator.py", **guess):
    with open(os.path.join(ROOT, "configs", "pumped_oscillator.yaml")) as fh:
        cfg = yaml.safe_load(fh)
    cfg["problem"] = {"file": problem}
    cfg["guess"].update(guess)
    return cfg


def _rows(out):
    with open(out / "family.csv") as fh:
        return list(csv.DictReader(fh))


def _run(path, out):
    return subprocess.run([sys.executable, "-m", "families.cli", path, "--out", str(out), "--quiet"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_every_member_in_zeta_is_the_semi_analytic_optimum(tmp_path):
    """The pumped oscillator followed in its damping: each member's J is the minimum of the
    two-arc J(a, b) computed from matrix exponentials at that zeta."""
    from scipy.optimize import minimize
    path = _family(tmp_path, _pump_start(), {"parameter": "zeta", "to": 0.1, "step": 0.005},
                   os.path.join(ROOT, "configs", "problems", "pumped_oscillator.py"))
    out = tmp_path / "out"
    proc = _run(path, out)
    assert proc.returncode == 0, proc.stderr
    rows = _rows(out)
    assert float(rows[0]["zeta"]) == 0.08 and float(rows[-1]["zeta"]) == pytest.approx(0.1, abs=1e-15)
    assert len(rows) >= 4
    for row in rows:
        zeta = float(row["zeta"])
        sol_dir = out / "members" / row["index"]
        from core.solution import load_solution
        sol = load_solution(str(sol_dir / "solution.npz"))
        fun = lambda d: pumped_cost(d, **dict(PUMP, zeta=zeta))[0]
        best = minimize(fun, sol.durations, method="Nelder-Mead",
                        options={"xatol": 1e-11, "fatol": 1e-15, "maxiter": 4000})
        # J is stationary in the arc lengths: equal to the mesh's error squared (the test
        # of the single run in test_examples.py holds it to 1e-9 likewise).
        assert float(row["J"]) == pytest.approx(best.fun, abs=1e-9), zeta
        assert row["status"] == "optimal" and row["verdict"] == "locally_minimizing"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["parameter"] == "zeta" and summary["reached"] and summary["folds"] == []


def _branch(p, sign):
    return (-1 + sign * math.sqrt(1 + 16 * p)) / 4


def test_a_fold_in_the_parameter_is_passed_and_located(tmp_path):
    """J = J_oscillator + a^3/3 + a^2/4 - p a: the minimum a+ = (-1 + sqrt(1 + 16 p))/4 meets
    the saddle a- at p = -1/16.  The trace from p = 1 towards -0.5 must reach the fold, pass
    it onto a-, say where it is, and say that the members beyond it are saddles."""
    problem = os.path.join(HERE, "problems", "oscillator_fold.py")
    start = _pump_start("oscillator_fold.py", design={"a": 0.8})
    path = _family(tmp_path, start, {"parameter": "p", "to": -0.5, "step": 0.1}, problem,
                   tests="none")
    out = tmp_path / "out"
    proc = _run(path, out)
    assert proc.returncode == 3, proc.stderr         # `to` is not reached on this branch
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["reached"] and "passed a fold" in summary["stop_reason"]
    assert len(summary["folds"]) == 1
    # The vertex of a parabola through three members a few 1e-3 apart in arclength.
    assert summary["folds"][0] == pytest.approx(-1 / 16, abs=1e-6)
    kinds = [e["kind"] for e in summary["events"]]
    assert "fold" in kinds and "second_order" in kinds
    rows = _rows(out)
    J_osc = None
    for row in rows:
        p, a = float(row["p"]), float(row["a"])
        sign = 1 if a > -0.25 else -1
        assert a == pytest.approx(_branch(p, sign), abs=1e-7), (p, a)
        osc = float(row["J"]) - (a**3 / 3 + a**2 / 4 - p * a)
        J_osc = osc if J_osc is None else J_osc
        assert osc == pytest.approx(J_osc, abs=1e-9)   # the orbit's part does not move
        if row["kind"] == "arclength":
            assert row["status"] == "stationary"
            assert int(row["negative_curvature"]) == (1 if a < -0.25 else 0)
        else:
            assert row["status"] == "optimal" and sign == 1
    assert J_osc == pytest.approx(-0.0384893085, abs=1e-9)   # the pumped oscillator's optimum
    assert sum(1 for r in rows if float(r["a"]) < -0.25) >= 3   # members past the fold


@pytest.mark.parametrize("continuation, words", [
    ({"parameter": "nope", "to": 1.0}, "continuation.parameter"),
    ({"parameter": "zeta", "to": -1.0, "scale": "log"}, "continuation.to"),
    ({"parameter": "zeta", "to": 0.1, "direction": "both"}, "continuation.direction"),
    ({"parameter": "zeta"}, "continuation.to"),
    ({"parameter": "zeta", "to": 0.1, "scale": "cubic"}, "continuation.scale"),
])
def test_bad_parameter_continuations_are_one_line_errors(tmp_path, continuation, words):
    path = _family(tmp_path, _pump_start(), continuation,
                   os.path.join(ROOT, "configs", "problems", "pumped_oscillator.py"))
    proc = _run(path, tmp_path / "out")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "family.yaml" in lines[0], proc.stderr


def test_a_parameter_family_needs_a_run_config(tmp_path):
    path = tmp_path / "family.yaml"
    path.write_text(yaml.safe_dump({"start": {"solution": "x.npz"},
                                    "continuation": {"parameter": "zeta", "to": 0.1}}))
    proc = _run(str(path), tmp_path / "out")
    assert proc.returncode == 2 and "start.config" in proc.stderr


def test_a_family_of_extremals_with_a_pinned_state(tmp_path):
    """Pinned states are allowed in a family of extremals too: the pin fixes the phase, and
    the family's H = J orbit is the direct optimum."""
    from transcription import optimize
    shutil.copy(os.path.join(HERE, "problems", "pinned_oscillator.py"), tmp_path / "pinned.py")
    start = {"name": "pinned", "problem": {"file": "pinned.py"}, "mesh": {"segments": 20, "degree": 6},
             "bounds": {"period": [1, 20]},
             "guess": {"period": 5.0, "states": {"x1": {"amplitude": 0.8, "phase": 90},
                                                 "x2": {"amplitude": 0.8}}, "controls": {"u": 0.0}}}
    (tmp_path / "start.yaml").write_text(yaml.safe_dump(start))
    direct = optimize(str(tmp_path / "start.yaml"))
    (tmp_path / "family.yaml").write_text(yaml.safe_dump(
        {"start": {"config": "start.yaml"}, "output": {"plots": False},
         "continuation": {"direction": "both", "step": 0.02, "members": 30}}))
    out = tmp_path / "out"
    proc = _run(str(tmp_path / "family.yaml"), out)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["members"] >= 50 and summary["max_closure"] < 1e-11
    (c,) = summary["crossings"]
    assert c["J"] == pytest.approx(direct.summary["J"], abs=1e-9)
    assert c["period"] == pytest.approx(direct.summary["period"], rel=1e-6)
    assert c["verdict"] == "inconclusive" and "pinned" in c["reason"]


def test_a_bound_that_becomes_active_is_a_structure_event_not_a_jump(tmp_path):
    """The resonant oscillator's amplitude grows with k (0.59 at k = 0.3, 0.94 at 0.7): with
    |x1| <= 0.8 the bound becomes active on the way, the branch kinks there, and the trace
    passes it as an event with direct solves to the end (no pseudo-arclength)."""
    shutil.copy(os.path.join(HERE, "problems", "resonant.py"), tmp_path / "resonant.py")
    (tmp_path / "start.yaml").write_text(yaml.safe_dump(
        {"problem": {"file": "resonant.py", "parameters": {"k": 0.3}},
         "mesh": {"segments": 16, "degree": 5}, "bounds": {"period": [2, 20], "x1": [-0.8, 0.8]},
         "guess": {"steady": True}}))
    (tmp_path / "family.yaml").write_text(yaml.safe_dump(
        {"start": {"config": "start.yaml"}, "continuation": {"parameter": "k", "to": 0.7, "step": 0.1},
         "tests": "none", "output": {"plots": False}}))
    out = tmp_path / "out"
    proc = _run(str(tmp_path / "family.yaml"), out)
    assert proc.returncode == 0, proc.stderr + proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["reached"] and summary["folds"] == []
    events = [e for e in summary["events"] if e["kind"] == "structure"]
    assert events and "x1" in events[0]["detail"]
    rows = _rows(out)
    assert all(r["kind"] == "direct" for r in rows)
    assert "x1 upper" in rows[-1]["active_bounds"] or "x1 lower" in rows[-1]["active_bounds"]
