"""Every problem shape the contract allows, written as a problem file, optimized and verified:
each gets a verdict with its reason, never a crash (issue 15)."""
from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
import yaml

from .conftest import ROOT

SHAPES = os.path.join(ROOT, "tests", "problems", "shapes")

# shape -> (problem file, config, expected verdict)
CASES = {
    "smooth control, all periodic, free period": (
        "vdp_periodic.py", {"mesh": {"segments": 20, "degree": 8}, "bounds": {"period": [4, 10]},
                            "guess": {"period": 6.6, "states": {"x1": {"amplitude": 2, "phase": -90},
                                                                "x2": {"amplitude": 2}}}},
        "locally_minimizing"),
    "a pinned state": (
        "van_der_pol_pinned.py", {"mesh": {"segments": 20, "degree": 8}, "bounds": {"period": [4, 10]},
                                  "guess": {"period": 6.6, "states": {"x1": {"amplitude": 2, "phase": -90},
                                                                      "x2": {"amplitude": 2}}}},
        "inconclusive"),
    "Mayer-only cost, design parameter, active control bounds": (
        "mayer_only.py", {"mesh": {"segments": 20, "degree": 6}, "bounds": {"period": [2, 10]},
                          "guess": {"period": 6.3, "states": {"x": {"amplitude": 1},
                                                              "v": {"amplitude": 1, "phase": 90}},
                                    "design": {"c": 0.5}}},
        "inconclusive"),
    "a shifted state, fixed period": (
        "shifted.py", {"mesh": {"segments": 16, "degree": 6}, "bounds": {"period": [4, 4]},
                       "guess": {"period": 4, "states": {"theta": {"drift": 2 * np.pi}, "omega": 1.57}}},
        "locally_minimizing"),
    "a control H is not quadratic in (implicit elimination)": (
        "rotor_newton.py", {"mesh": {"segments": 16, "degree": 6}, "bounds": {"period": [4, 4]},
                            "guess": {"period": 4, "states": {"theta": {"drift": 2 * np.pi},
                                                              "omega": 1.57}}},
        "locally_minimizing"),
}


def _solve(tmp_path, name):
    from transcription import optimize
    file, cfg, _ = CASES[name]
    shutil.copy(os.path.join(SHAPES, file), tmp_path / file)
    cfg = dict(cfg, problem={"file": file})
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(cfg))
    return optimize(str(tmp_path / "run.yaml"))


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_shape_is_verified_or_declined_with_a_reason(tmp_path, name):
    from verify import verify_solution
    res = _solve(tmp_path, name)
    assert res.summary["status"] == "optimal", res.summary.get("qualifications")
    ver = verify_solution(res.solution)
    assert ver.converged and ver.reason
    assert ver.verdict == CASES[name][2], ver.reason


def test_a_pinned_van_der_pol_reports_its_floquet_multiplier_and_no_false_verdict(tmp_path):
    """J = 0 (the uncontrolled limit cycle): H - J is ~1e-14 against a J of ~1e-29, which is
    no reason for not_minimizing; the flow's multipliers include exp(int mu (1 - x1^2))."""
    from verify import verify_solution
    res = _solve(tmp_path, "a pinned state")
    assert abs(res.summary["J"]) < 1e-12
    assert res.summary["period"] == pytest.approx(6.6632868593, rel=1e-9)
    rep = verify_solution(res.solution).to_dict()
    assert rep["conditions"]["first_order"]["pass"]
    mu = sorted(abs(complex(*z)) for z in rep["eigenvalues"])
    assert mu[0] == pytest.approx(8.59695064e-4, rel=1e-6)
    assert mu[-1] == pytest.approx(1 / 8.59695064e-4, rel=1e-6)       # the costates' reciprocal
    assert "pinned" in rep["reason"] and "positive definite" in rep["reason"]


def test_the_implicit_control_solves_H_u_to_round_off_and_matches_the_direct_one(tmp_path):
    """The carried, polished control: H_u = 0 at every node of the sampled indirect orbit to
    round-off, and the control agrees with the direct solution's to its accuracy."""
    import casadi as ca
    from transcription.analysis import problem_of
    from verify import verify_solution
    from verify.api import system_for
    from verify.flow import DenseOrbit
    res = _solve(tmp_path, "a control H is not quadratic in (implicit elimination)")
    sol = res.solution
    ver = verify_solution(sol)
    assert ver.report["elimination"] == "newton"
    problem = problem_of(sol)
    hs = system_for(problem, sol)
    dense = DenseOrbit(hs, ver.orbit)
    r = np.linspace(0, ver.orbit.period, 301)
    Y = dense(r)
    U = np.asarray(hs.control.map(r.size)(Y, 0.0)).reshape(1, -1)
    H_u = ca.Function("H_u", [problem.x, problem.u, problem.lam, problem.p, problem.T],
                      [ca.gradient(problem.H, problem.u)])
    g = np.asarray(H_u.map(r.size)(Y[:2], U, Y[2:], np.zeros((0, r.size)), np.zeros((1, r.size))))
    H_uu = np.asarray(problem.control_hessian.map(r.size)(Y[:2], U, Y[2:], np.zeros((0, r.size)),
                                                          np.zeros((1, r.size))))
    assert np.max(np.abs(g)) < 1e-13 * np.max(np.abs(H_uu)) * max(1.0, np.max(np.abs(U)))
    from core.mesh import interpolate_collocated
    U_direct = interpolate_collocated(sol.grid, sol.U, sol.durations, r)
    assert np.max(np.abs(U - U_direct)) < 1e-5 * np.ptp(U)


def test_a_family_of_single_arc_orbits_holds_its_phase(tmp_path):
    """Continuation of orbits without switches (Van der Pol with u^2): the phase is held on a
    section through the start orbit, so the tangent follows the family, not the orbit's
    sliding along itself (which ran the arc lengths negative); the H = J crossing is the
    uncontrolled limit cycle, verified."""
    from families.cli import main as family_main
    file, cfg, _ = CASES["smooth control, all periodic, free period"]
    shutil.copy(os.path.join(SHAPES, file), tmp_path / file)
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(dict(cfg, problem={"file": file})))
    (tmp_path / "fam.yaml").write_text(yaml.safe_dump({
        "start": {"config": "run.yaml"},
        "continuation": {"direction": "both", "step": 0.05, "max_step": 0.2, "members": 12}}))
    assert family_main([str(tmp_path / "fam.yaml"), "--out", str(tmp_path / "out")]) == 0
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["complete"] and s["members"] >= 20 and s["max_closure"] < 1e-11
    (crossing,) = s["crossings"]
    assert crossing["label"] == pytest.approx(6.6632868593, rel=1e-8)
    assert crossing["verdict"] == "locally_minimizing"
