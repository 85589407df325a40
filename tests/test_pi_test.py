"""The optimal steady state and the π-test (issue 19, in part), on a case whose Π(ω) is
known by hand: x'' + 2 zeta x' + x = u, J = avg(u^2/2 - k x^2/2 + c x^4/4).  The OSS is
rest; Pi(w) = 1 - k / D(w), D = (1 - w^2)^2 + 4 zeta^2 w^2, negative where D(w) < k."""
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

HERE = os.path.dirname(os.path.abspath(__file__))
K = 0.5


def _problem(zeta):
    import importlib.util
    spec = importlib.util.spec_from_file_location("resonant", os.path.join(HERE, "problems", "resonant.py"))
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m.build(dict(m.PARAMETERS, zeta=zeta, k=K))


def _D(w, zeta):
    return (1 - w**2) ** 2 + 4 * zeta**2 * w**2


def test_pi_is_the_hand_computed_one_and_its_bands_are_where_D_is_below_k():
    from transcription.steady import optimal_steady_state
    from transcription.pi_test import linearization, pi_matrix, pi_test
    zeta = 0.1
    pr = _problem(zeta)
    ss = optimal_steady_state(pr)
    assert ss.status == "optimal" and abs(ss.J) < 1e-12 and not ss.continuum
    np.testing.assert_allclose(ss.x, 0.0, atol=1e-10)
    A, B, P, Q, R, names = linearization(pr, ss)
    for w in (0.01, 0.5, 0.99, 1.7, 30.0):
        assert pi_matrix(A, B, P, Q, R, w)[0, 0].real == pytest.approx(1 - K / _D(w, zeta), abs=1e-12)
    t = pi_test(pr, ss)
    assert t.verdict == "proper"
    # D(w) = k <=> w^4 - (2 - 4 zeta^2) w^2 + 1 - k = 0
    ends = np.sqrt(np.sort(np.roots([1, -(2 - 4 * zeta**2), 1 - K]).real))
    assert len(t.negative_bands) == 1
    np.testing.assert_allclose(t.negative_bands[0], ends, rtol=1e-9)
    w_star = math.sqrt(1 - 2 * zeta**2)          # D's minimum
    assert t.omega_most_negative == pytest.approx(w_star, rel=1e-6)
    s2 = 10.0 ** 2           # Pi in the control's size: u in [-5, 5]
    assert t.min_eigenvalue == pytest.approx(s2 * (1 - K / _D(w_star, zeta)), rel=1e-9)
    assert t.period_most_negative == pytest.approx(2 * math.pi / w_star, rel=1e-6)


def test_a_heavily_damped_oscillator_is_not_shown_proper():
    from transcription.steady import optimal_steady_state
    from transcription.pi_test import pi_test
    pr = _problem(0.8)                  # D >= 1 > k for zeta > 1/sqrt(2): Pi > 0 everywhere
    t = pi_test(pr, optimal_steady_state(pr))
    assert t.verdict == "not_shown_proper" and t.negative_bands == []
    assert t.min_eigenvalue == pytest.approx(100.0 * (1 - K), rel=1e-4)  # the grid's low end


def _periodic_run(tmp_path, zeta, period, amplitude):
    shutil.copy(os.path.join(HERE, "problems", "resonant.py"), tmp_path / "resonant.py")
    cfg = {"name": "resonant", "problem": {"file": "resonant.py", "parameters": {"zeta": zeta, "k": K}},
           "mesh": {"segments": 16, "degree": 6}, "bounds": {"period": [period, period]},
           "guess": {"period": period, "states": {"x1": {"amplitude": amplitude},
                                                  "x2": {"amplitude": amplitude, "phase": 90}},
                     "controls": {"u": {"amplitude": amplitude}}}, "output": {"plots": False}}
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(cfg))
    from transcription import optimize
    return optimize(str(tmp_path / "r.yaml"))


def test_where_the_test_says_proper_a_periodic_solve_beats_the_steady_state(tmp_path):
    """At the period of the most negative frequency, from rest plus a small oscillation along
    the test's direction, the direct solve improves on the OSS (J = 0)."""
    from transcription.steady import optimal_steady_state
    from transcription.pi_test import pi_test
    pr = _problem(0.1)
    t = pi_test(pr, optimal_steady_state(pr))
    run = _periodic_run(tmp_path, 0.1, t.period_most_negative, 0.01)
    assert run.summary["status"] == "optimal" and run.summary["J"] < -1e-3


def test_where_the_test_says_not_proper_the_periodic_solve_returns_to_rest(tmp_path):
    run = _periodic_run(tmp_path, 0.8, 2 * math.pi, 0.01)
    assert run.summary["J"] > -1e-10


def test_the_steady_command(tmp_path):
    shutil.copy(os.path.join(HERE, "problems", "resonant.py"), tmp_path / "resonant.py")
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(
        {"problem": {"file": "resonant.py"}, "mesh": {"segments": 8, "degree": 4},
         "bounds": {"period": [1, 20]}, "guess": {"period": 6.3}}))
    proc = subprocess.run([sys.executable, "-m", "transcription.steady_cli", str(tmp_path / "r.yaml"),
                           "--out", str(tmp_path / "out")], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    rep = json.loads((tmp_path / "out" / "steady.json").read_text())
    assert rep["pi_test"]["verdict"] == "proper" and rep["continuum"] is False
    assert (tmp_path / "out" / "figures" / "pi_test.png").stat().st_size > 10000
    forced = subprocess.run([sys.executable, "-m", "transcription.steady_cli",
                             os.path.join(ROOT, "configs", "bioreactor.yaml"), "--out",
                             str(tmp_path / "bio")], cwd=ROOT, capture_output=True, text=True,
                            timeout=120)
    assert forced.returncode == 2 and len(forced.stderr.strip().splitlines()) == 1
    assert "forced" in forced.stderr


def test_the_flat_cruise_steady_line_is_a_continuum_at_the_steady_cost():
    """The flat-Earth steady states form the line of constant dynamic pressure; the OSS's J is
    the cruise's own steady reference J_ss = nu D_min / a."""
    from transcription.config import load_config
    from transcription.steady import steady_report
    from problems.cruise_steady import flat_steady_cost
    cfg = load_config(os.path.join(ROOT, "configs", "flat_earth.yaml"))
    rep = steady_report(cfg)
    assert rep["status"] == "optimal" and rep["continuum"] is True
    assert rep["J"] == pytest.approx(flat_steady_cost(cfg.problem.vehicle), rel=1e-10)
    assert any("singular" in n for n in rep["pi_test"]["notes"])


def test_optimize_with_steady_reports_the_oss_and_the_saving_against_it(tmp_path):
    shutil.copy(os.path.join(HERE, "problems", "resonant.py"), tmp_path / "resonant.py")
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(
        {"problem": {"file": "resonant.py"}, "mesh": {"segments": 16, "degree": 6},
         "bounds": {"period": [2, 20]}, "output": {"plots": False},
         "guess": {"period": 6.3, "states": {"x1": {"amplitude": 1.0}, "x2": {"amplitude": 1.0, "phase": 90}}}}))
    proc = subprocess.run([sys.executable, "-m", "transcription.cli", str(tmp_path / "r.yaml"),
                           "--out", str(tmp_path / "out"), "--quiet", "--steady"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode in (0, 3), proc.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    st = summary["steady"]
    assert st["status"] == "optimal" and abs(st["J"]) < 1e-12
    assert st["pi_test"]["verdict"] == "proper" and "omega" not in st["pi_test"]
    assert summary["J"] < st["J"] - 1e-3          # the periodic optimum beats rest


def test_the_steady_line_of_the_flat_cruise(tmp_path):
    """--line M: the steady states along the constant-dynamic-pressure line, each at the same
    J_ss, each with its π-test."""
    proc = subprocess.run([sys.executable, "-m", "transcription.steady_cli",
                           os.path.join(ROOT, "configs", "flat_earth.yaml"), "--out", str(tmp_path),
                           "--line", "M", "2", "8", "4"], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    import csv
    rows = list(csv.DictReader(open(tmp_path / "steady_line.csv")))
    assert [float(r["M"]) for r in rows] == [2.0, 4.0, 6.0, 8.0]
    assert all(r["status"] == "optimal" for r in rows)
    np.testing.assert_allclose([float(r["J"]) for r in rows], 1.8299745167114898, rtol=1e-10)
    assert (tmp_path / "figures" / "pi_test_line.png").stat().st_size > 10000


def test_the_flat_optimum_is_reached_from_steady_cruise():
    """configs/flat_earth_from_steady.yaml: the OSS at M = 6.5 on the steady line, perturbed
    along the π-test's direction at its period, phases: auto: the flat-Earth optimum."""
    from transcription import optimize
    run = optimize(os.path.join(ROOT, "configs", "flat_earth_from_steady.yaml"))
    assert run.summary["status"] == "optimal" and run.summary["arcs"] == ["max", "min"]
    assert run.summary["J"] == pytest.approx(1.7570834181, abs=1e-10)


def test_a_user_problem_reached_from_its_steady_state(tmp_path):
    shutil.copy(os.path.join(HERE, "problems", "resonant.py"), tmp_path / "resonant.py")
    base = {"problem": {"file": "resonant.py"}, "mesh": {"segments": 20, "degree": 6},
            "bounds": {"period": [1, 20]}, "output": {"plots": False}}
    from transcription import optimize
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(dict(base, guess={"steady": True})))
    (tmp_path / "h.yaml").write_text(yaml.safe_dump(dict(base, guess={
        "period": 6.3, "states": {"x1": {"amplitude": 1.0}, "x2": {"amplitude": 1.0, "phase": 90}}})))
    steady, hand = optimize(str(tmp_path / "s.yaml")), optimize(str(tmp_path / "h.yaml"))
    assert steady.summary["status"] == "optimal"
    assert steady.summary["J"] == pytest.approx(hand.summary["J"], abs=1e-10)
    assert steady.summary["J"] < -0.03


def test_guess_steady_where_the_steady_state_is_not_proper_is_one_line(tmp_path):
    shutil.copy(os.path.join(HERE, "problems", "resonant.py"), tmp_path / "resonant.py")
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(
        {"problem": {"file": "resonant.py", "parameters": {"zeta": 0.8}},
         "mesh": {"segments": 8, "degree": 4}, "bounds": {"period": [1, 20]},
         "guess": {"steady": True}}))
    proc = subprocess.run([sys.executable, "-m", "transcription.cli", str(tmp_path / "s.yaml"),
                           "--no-plots", "--out", str(tmp_path / "out")], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "guess.steady" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def _cruise_periodic_path(eps, omega, v, ss, pr):
    """J of an exactly periodic path of the flat cruise near its steady state: the controls
    u_ss + eps Re(v e^{i w r}), plus a constant thrust correction; x(0) and that correction
    are solved so that x returns to x(0) (the Mach number at r = 0 held: the steady states
    form a line).  Returns (closure, J)."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import fsolve
    from transcription.pi_test import linearization
    A, B, *_ = linearization(pr, ss)
    period, iM = 2 * np.pi / omega, pr.state_names.index("M")
    gx = np.linalg.solve(1j * omega * np.eye(pr.n_x) - A, B @ v)
    M0 = ss.x[iM] + eps * np.real(gx[iM])

    def rhs(t, z, c):
        du = eps * np.real(v * np.exp(1j * omega * t))
        x, u, T = z[:pr.n_x], ss.u + du[:pr.n_u], ss.T + du[pr.n_u] + c
        return np.r_[np.asarray(pr.dynamics(x, u, ss.p, T)).ravel(), float(pr.running_cost(x, u, ss.p, T))]

    def shoot(y):
        x0 = np.r_[y[0], M0, y[1]]
        sol = solve_ivp(rhs, [0, period], np.r_[x0, 0.0], args=(y[2],), rtol=1e-12, atol=1e-14,
                        method="DOP853")
        return sol.y[:pr.n_x, -1] - x0, sol.y[-1, -1] / period

    x0 = ss.x + eps * np.real(gx)
    y = fsolve(lambda y: shoot(y)[0], np.array([x0[0], x0[2], 0.0]), xtol=1e-13)
    res, J = shoot(y)
    return float(np.max(np.abs(res))), J


def test_the_pi_test_sign_on_the_cruise_by_exactly_periodic_nonlinear_paths():
    """On the flat cruise at M = 6.5 (its thrust singular on the steady arc): along the most
    negative direction an exactly periodic path of small amplitude beats steady cruise by
    eps^2 v^H Pi v / 4 (measured ratio 0.9999-1.0000); at w = 10, above the negative band,
    along the smallest eigenvalue's direction, the path costs more, by the same law."""
    from transcription.config import load_config
    from transcription.steady import optimal_steady_state
    from transcription.steady import steady_guess
    from transcription.pi_test import control_scales, linearization, pi_matrix, pi_test
    cfg = load_config(os.path.join(ROOT, "configs", "flat_earth.yaml"))
    pr = cfg.problem
    start = dict(steady_guess(cfg), M=6.5)
    ss = optimal_steady_state(pr, dict(cfg.bounds, M=(6.5, 6.5)), start)
    t = pi_test(pr, ss, bounds=cfg.bounds)
    A, B, P, Q, R, names = linearization(pr, ss)
    S = control_scales(pr, names, cfg.bounds)
    cases = [(t.omega_most_negative, np.array([complex(a, b) for a, b in t.direction]) * S)]
    ev, V = np.linalg.eigh(np.diag(S) @ pi_matrix(A, B, P, Q, R, 10.0) @ np.diag(S))
    assert ev[0] > 0                     # w = 10 is above the negative band
    cases.append((10.0, V[:, 0] / V[np.argmax(np.abs(V[:, 0])), 0] * S))
    for omega, v in cases:
        predicted = 0.25 * np.real(v.conj() @ pi_matrix(A, B, P, Q, R, omega) @ v)
        closure, J = _cruise_periodic_path(0.01, omega, v, ss, pr)
        assert closure < 1e-10
        assert (J - ss.J) / (0.01**2 * predicted) == pytest.approx(1.0, abs=2e-3)
    assert predicted > 0 and t.verdict == "proper"


def test_the_generalized_high_frequency_test_for_a_linear_control():
    """x' = -x + u, J = avg(q x^2 / 2): u enters linearly (R = 0), the OSS is rest with u
    interior, Pi(w) = q / (1 + w^2) (u in [-5, 5]: times 10^2 in the control's size), and
    with du growing like w the limit is 100 q: no gain from ever faster switching."""
    import casadi as ca
    from problems import PeriodicProblem
    from transcription.steady import optimal_steady_state
    from transcription.pi_test import pi_test
    x, u = ca.SX.sym("x"), ca.SX.sym("u")
    q = 2.0
    pr = PeriodicProblem("lin", states={"x": x}, dynamics={"x": -x + u}, controls={"u": u},
                         running_cost=0.5 * q * x**2, bounds={"x": [-5, 5], "u": [-5, 5]})
    ss = optimal_steady_state(pr)
    t = pi_test(pr, ss)
    assert t.verdict == "not_shown_proper"
    assert t.high_frequency["min_eigenvalue"] == pytest.approx(100 * q, rel=1e-6)
    assert any("linearly" in n for n in t.notes)


def test_a_shifted_state_moves_at_a_free_rate_in_steady_operation():
    """theta' = v with theta shifted by 2 pi a period, v' = -v + u, J = avg(u^2/2 + (v - 1)^2/2):
    steady operation turns at any rate, so v = u minimizes v^2/2 + (v - 1)^2/2: v = 1/2, J = 1/4."""
    import casadi as ca
    from problems import PeriodicProblem
    from transcription.steady import optimal_steady_state
    th, v, u = ca.SX.sym("theta"), ca.SX.sym("v"), ca.SX.sym("u")
    pr = PeriodicProblem("rotor", states={"theta": th, "v": v}, dynamics={"theta": v, "v": -v + u},
                         controls={"u": u}, running_cost=0.5 * u**2 + 0.5 * (v - 1) ** 2,
                         boundary={"theta": {"shift": 2 * math.pi}})
    ss = optimal_steady_state(pr)
    assert ss.status == "optimal" and ss.J == pytest.approx(0.25, abs=1e-12)
    assert ss.x[1] == pytest.approx(0.5, abs=1e-10) and ss.u[0] == pytest.approx(0.5, abs=1e-10)


def test_a_family_and_a_sweep_from_a_steady_started_config(tmp_path):
    """guess: {steady: true} builds the start; members and points warm-start from stored
    solutions (the steady key gives way to guess.from)."""
    shutil.copy(os.path.join(HERE, "problems", "resonant.py"), tmp_path / "resonant.py")
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(
        {"problem": {"file": "resonant.py"}, "mesh": {"segments": 16, "degree": 6},
         "bounds": {"period": [1, 20]}, "guess": {"steady": True}, "output": {"plots": False}}))
    (tmp_path / "f.yaml").write_text(yaml.safe_dump(
        {"start": {"config": "s.yaml"}, "continuation": {"parameter": "zeta", "to": 0.15, "step": 0.025},
         "tests": "none", "output": {"plots": False}}))
    (tmp_path / "w.yaml").write_text(yaml.safe_dump(
        {"base": "s.yaml", "grid": {"zeta": {"values": [0.1, 0.12]}}, "verify": False,
         "output": {"plots": False}}))
    fam = subprocess.run([sys.executable, "-m", "families.cli", str(tmp_path / "f.yaml"), "--out",
                          str(tmp_path / "fam"), "--quiet"], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert fam.returncode == 0, fam.stderr + fam.stdout
    sw = subprocess.run([sys.executable, "-m", "sweeps.cli", str(tmp_path / "w.yaml"), "--out",
                         str(tmp_path / "sw"), "--workers", "1"], cwd=ROOT, capture_output=True,
                        text=True, timeout=300)
    assert sw.returncode == 0, sw.stderr


def test_a_period_on_its_bound_is_reported_with_piecewise_constant_controls(tmp_path):
    """The period's row is found by its index, not as the last constraint (the piecewise-
    constant rows come after it): the resonant orbit pressed to a period box [1, 6] is
    at_bound with either control parameterization."""
    shutil.copy(os.path.join(HERE, "problems", "resonant.py"), tmp_path / "resonant.py")
    from transcription import optimize
    statuses = []
    for controls in ("points", "piecewise_constant"):
        (tmp_path / f"{controls}.yaml").write_text(yaml.safe_dump(
            {"problem": {"file": "resonant.py"}, "mesh": {"segments": 16, "degree": 4, "controls": controls},
             "bounds": {"period": [1, 6]}, "output": {"plots": False},
             "guess": {"period": 5.5, "states": {"x1": {"amplitude": 1.0},
                                                 "x2": {"amplitude": 1.0, "phase": 90}}}}))
        run = optimize(str(tmp_path / f"{controls}.yaml"))
        statuses.append((run.summary["status"], run.summary["active_bounds"]))
    assert statuses[0] == statuses[1] == ("at_bound", ["period upper"])
