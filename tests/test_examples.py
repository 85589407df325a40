"""The examples that are not the cruise, against answers computed another way."""
from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
import yaml

from .conftest import ROOT

CONFIGS = os.path.join(ROOT, "configs")


# -- the pumped oscillator: bang-bang, every state periodic, a semi-analytic optimum ---------

def _arc(A: np.ndarray, b: np.ndarray, u: float, tau: float, z0: np.ndarray):
    """End state and integral of x1^2 over an arc of x' = A x + b u, by matrix exponentials
    (Van Loan's block form for the quadratic integral)."""
    from scipy.linalg import expm
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = A, b * u
    Q = np.diag([1.0, 0.0, 0.0])
    C = np.block([[-M.T, Q], [np.zeros((3, 3)), M]])
    E = expm(C * tau)
    gram = E[3:, 3:].T @ E[:3, 3:]
    z0 = np.append(z0, 1.0)
    return (E[3:, 3:] @ z0)[:2], float(z0 @ gram @ z0)


def pumped_cost(durations, zeta, k, u_on):
    """J(a, b) of the two-arc periodic orbit (push a, coast b) and its x(0)."""
    from scipy.linalg import expm
    a, b = durations
    A = np.array([[0.0, 1.0], [-1.0, -2 * zeta]])
    B = np.array([0.0, 1.0])
    # x(T) = Phi_b (Phi_a x0 + c_a) = x0 with c_a the forced part of the push arc
    c_a, _ = _arc(A, B, u_on, a, np.zeros(2))
    Phi_a, Phi_b = expm(A * a), expm(A * b)
    x0 = np.linalg.solve(np.eye(2) - Phi_b @ Phi_a, Phi_b @ c_a)
    xa, I_a = _arc(A, B, u_on, a, x0)
    _, I_b = _arc(A, B, 0.0, b, xa)
    return (u_on * a - k * (I_a + I_b)) / (a + b), x0


@pytest.fixture(scope="module")
def pumped(tmp_path_factory):
    from transcription import optimize
    tmp = tmp_path_factory.mktemp("pump")
    res = optimize(os.path.join(CONFIGS, "pumped_oscillator.yaml"))
    return res, tmp


def test_pumped_oscillator_direct_optimum_is_the_semi_analytic_one(pumped):
    from scipy.optimize import minimize
    res, _ = pumped
    s = res.summary
    assert s["status"] == "optimal" and s["arcs"] == ["push", "coast"]
    p = {"zeta": 0.08, "k": 0.3, "u_on": 0.25}
    fun = lambda d: pumped_cost(d, **p)[0]
    best = minimize(fun, s["phase_durations"], method="Nelder-Mead",
                    options={"xatol": 1e-11, "fatol": 1e-15, "maxiter": 4000})
    # J is stationary in the arc lengths: it agrees to round-off squared of their error
    assert s["J"] == pytest.approx(best.fun, abs=1e-9)
    # the arc lengths are set by J's curvature, so only to ~sqrt(1e-15 / J'') ~ 1e-7
    np.testing.assert_allclose(s["phase_durations"], best.x, rtol=1e-6)
    _, x0 = pumped_cost(best.x, **p)
    np.testing.assert_allclose(res.solution.X[:, 0], x0, atol=1e-6)


def test_pumped_oscillator_is_verified_locally_minimizing(pumped):
    from verify import verify_solution
    res, _ = pumped
    ver = verify_solution(res.solution)
    rep = ver.to_dict()
    assert rep["closure"] < 1e-12 and abs(rep["H_minus_J"]) < 1e-12
    assert rep["J"] == pytest.approx(res.summary["J"], abs=1e-10)
    assert ver.verdict == "locally_minimizing", ver.reason
    assert rep["conditions"]["legendre_clebsch"]["pass"] is True      # no smooth control


# -- Zhao's dynamic soaring from a plain config ------------------------------------------------

PLAIN_SOARING = {
    "problem": {"file": "dynamic_soaring.py"},
    "mesh": {"segments": 100, "degree": 4},
    "bounds": {"period": [10, 30]},
    # the guess of the YAPSS example, in the generic keys
    "guess": {"period": 24,
              "states": {"x": {"mean": -600, "amplitude": 600}, "y": {"amplitude": 200, "phase": 90},
                         "h": {"mean": 420, "amplitude": -420}, "v": 150, "gamma": 0,
                         "psi": {"drift": 2 * np.pi}},
              "controls": {"C_L": 0.5, "phi": np.pi / 4}, "design": {"beta": 0.08}},
}


@pytest.mark.slow
def test_dynamic_soaring_from_a_plain_config_is_optimal(tmp_path, capsys):
    """No solver section, no hand-tuned guess: the scaled NLP converges, the mesh is refined
    to the default tolerance and the solution is stored (published beta* = 0.0635870)."""
    from transcription.cli import main as optimize_main
    shutil.copy(os.path.join(CONFIGS, "problems", "dynamic_soaring.py"), tmp_path)
    (tmp_path / "plain.yaml").write_text(yaml.safe_dump(PLAIN_SOARING))
    out = tmp_path / "run"
    assert optimize_main([str(tmp_path / "plain.yaml"), "--out", str(out), "--quiet", "--no-plots"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "optimal" and s["mesh_error"] <= s["mesh_tolerance"] == 1e-6
    assert abs(s["design"]["beta"] - 0.0635870) < 2e-6
    assert (out / "solution.npz").exists()


# -- the glider of Bousquet, Triantafyllou and Slotine (2017) ----------------------------------

# w0 and the period on meshes refined to 1e-10 (delta = 1/2) and 1e-9 (1/64); the paper gives
# 0.52 / 8.16 and 0.55 / 8.89 at 1/2 (Figs. S2, S5), 0.24 / 3.24 and 0.308 / 6.85 at 1/64
GLIDER = {("travel", 0.5): (0.52057945098, 8.16176965), ("loiter", 0.5): (0.55327842864, 8.88744166),
          ("travel", 1 / 64): (0.24458159388, 3.23743639), ("loiter", 1 / 64): (0.30848412528, 6.84771514)}


@pytest.fixture(scope="module")
def gliders():
    from transcription import optimize
    return {p: optimize(os.path.join(CONFIGS, f"glider_{p}.yaml")) for p in ("travel", "loiter")}


@pytest.mark.parametrize("pattern", ["travel", "loiter"])
def test_glider_patterns_reproduce_the_paper_and_verify(gliders, pattern):
    from verify import verify_solution
    res = gliders[pattern]
    s = res.summary
    w0, period = GLIDER[(pattern, 0.5)]
    assert s["status"] == "optimal" and s["mesh_error"] <= 1e-6
    # the mesh error of 1e-6 in the states moves w0 (a stationary value) by far less
    assert s["design"]["w0"] == pytest.approx(w0, abs=1e-8)
    assert s["period"] == pytest.approx(period, rel=1e-7)
    ver = verify_solution(res.solution)
    rep = ver.to_dict()
    assert ver.converged and rep["closure"] < 1e-12
    assert rep["elimination"] == "newton"          # the bank angle: H is not quadratic in u
    assert rep["conditions"]["legendre_clebsch"]["pass"]
    assert rep["J"] == pytest.approx(s["J"], abs=1e-10)
    # a design parameter and positions that are not periodic: (ii)-(v) do not apply, and the
    # direct reduced Hessian is the ground of the verdict
    assert ver.verdict == "inconclusive" and "positive definite on both meshes" in ver.reason


@pytest.mark.parametrize("pattern", ["travel", "loiter"])
def test_a_warm_jump_to_a_thin_shear_layer_reaches_its_optimum(gliders, tmp_path, pattern):
    """From the delta = 1/2 solution straight to delta = 1/64 on a coarse 40 x 4 mesh: the
    mesh is refined until its error meets the tolerance, and w0 is the thin layer's."""
    from transcription import optimize
    from core.solution import save_solution
    save_solution(gliders[pattern].solution, str(tmp_path / "half.npz"))
    shutil.copy(os.path.join(CONFIGS, "problems", "glider.py"), tmp_path)
    cfg = {"problem": {"file": "glider.py",
                       "parameters": {"delta": 1 / 64, "turns": 0 if pattern == "travel" else -1}},
           "mesh": {"segments": 40, "degree": 4}, "bounds": {"period": [2, 60]},
           "guess": {"from": "half.npz"}}
    (tmp_path / "thin.yaml").write_text(yaml.safe_dump(cfg))
    s = optimize(str(tmp_path / "thin.yaml")).summary
    w0, period = GLIDER[(pattern, 1 / 64)]
    assert s["status"] == "optimal" and s["mesh_error"] <= s["mesh_tolerance"]
    assert s["n_points"] > 40 * 4                           # the 40 x 4 mesh was not enough
    assert s["design"]["w0"] == pytest.approx(w0, abs=2e-7)
    assert s["period"] == pytest.approx(period, rel=1e-5)


def test_a_wrapped_arc_list_puts_a_pin_inside_an_arc(tmp_path, pumped):
    """x1 pinned at 0 (the optimum passes there inside the coast): [coast, push, coast] joins
    its last arc to its first across the period's end, finds the unpinned optimum, and
    verifies with no switch condition at s = 0; auto finds the same wrapped list.  Without a
    pin such a list is refused."""
    from transcription import optimize
    from core.checks import ConfigError
    from verify import verify_solution
    src = open(os.path.join(CONFIGS, "problems", "pumped_oscillator.py")).read()
    src = src.replace('bounds={"x1": [-5, 5], "x2": [-5, 5]})',
                      'boundary={"x1": {"initial": 0.0, "periodic": True}},\n'
                      '        bounds={"x1": [-5, 5], "x2": [-5, 5]})')
    (tmp_path / "pinned.py").write_text(src)
    base = {"problem": {"file": "pinned.py"}, "mesh": {"segments": 10, "degree": 6},
            "bounds": {"period": [2, 15]},
            "guess": {"period": 6.3, "states": {"x1": {"amplitude": 1.2, "phase": 90},
                                                 "x2": {"amplitude": -1.2}}}}
    J_free = pumped[0].summary["J"]
    for phases in (["coast", "push", "coast"], "auto"):
        (tmp_path / "wrap.yaml").write_text(yaml.safe_dump(dict(base, phases=phases)))
        res = optimize(str(tmp_path / "wrap.yaml"))
        s = res.summary
        assert s["status"] == "optimal" and s["arcs"] == ["coast", "push", "coast"]
        assert s["J"] == pytest.approx(J_free, abs=1e-9)
        ver = verify_solution(res.solution)
        assert ver.converged and ver.report["closure"] < 1e-12
        assert ver.report["J"] == pytest.approx(J_free, abs=1e-10)
    shutil.copy(os.path.join(CONFIGS, "problems", "pumped_oscillator.py"), tmp_path)
    (tmp_path / "nopin.yaml").write_text(yaml.safe_dump(dict(
        base, problem={"file": "pumped_oscillator.py"}, phases=["coast", "push", "coast"])))
    with pytest.raises(ConfigError, match="wrap"):
        optimize(str(tmp_path / "nopin.yaml"))


def test_yaml_booleans_where_a_level_belongs_get_a_hint(tmp_path):
    from transcription import optimize
    from core.checks import ConfigError
    shutil.copy(os.path.join(CONFIGS, "problems", "pumped_oscillator.py"), tmp_path)
    (tmp_path / "b.yaml").write_text("problem: {file: pumped_oscillator.py}\nphases: [on, off]\n"
                                     "bounds: {period: [2, 15]}\nguess: {period: 6}\n")
    with pytest.raises(ConfigError, match="quote"):
        optimize(str(tmp_path / "b.yaml"))


# -- statuses: what was achieved, and the exit code that says it -------------------------------

def _pump_run(tmp_path, **changes):
    from transcription.cli import main as optimize_main
    shutil.copy(os.path.join(CONFIGS, "problems", "pumped_oscillator.py"), tmp_path)
    data = yaml.safe_load(open(os.path.join(CONFIGS, "pumped_oscillator.yaml")))
    data["problem"]["file"] = "pumped_oscillator.py"
    data.update(changes)
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    code = optimize_main([str(tmp_path / "run.yaml"), "--out", str(out), "--quiet", "--no-plots"])
    return code, json.loads((out / "summary.json").read_text()), out


def _glider_run(tmp_path, **bounds):
    from transcription.cli import main as optimize_main
    shutil.copy(os.path.join(CONFIGS, "problems", "glider.py"), tmp_path)
    data = yaml.safe_load(open(os.path.join(CONFIGS, "glider_travel.yaml")))
    data["problem"]["file"] = "glider.py"
    data["bounds"].update(bounds)
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    code = optimize_main([str(tmp_path / "run.yaml"), "--out", str(out), "--quiet", "--no-plots"])
    return code, json.loads((out / "summary.json").read_text()), out


@pytest.mark.parametrize("how,status,words", [
    ("coarse", ("mesh_too_coarse",), "mesh error"),
    ("period", ("at_bound",), "the period sits at its upper bound"),
])
def test_a_qualified_result_is_stored_with_its_reason_and_exit_3(tmp_path, how, status, words):
    """A mesh held too coarse (the pumped oscillator on 2 x 3), a period box that ends short of
    the glider's optimal 8.16: stored, verified, exit 3."""
    from verify.cli import main as verify_main
    if how == "coarse":
        code, s, out = _pump_run(tmp_path, mesh={"segments": 2, "degree": 3, "refine": False})
    else:
        code, s, out = _glider_run(tmp_path, period=[2, 7.5])
    assert code == 3 and s["status"] in status
    assert any(words in q["reason"] for q in s["qualifications"]), s["qualifications"]
    assert (out / "solution.npz").exists()
    assert verify_main([str(out / "solution.npz"), "--json", str(tmp_path / "v.json")]) == 0


def test_an_acceptable_solve_is_a_stored_result(tmp_path):
    """Ipopt at its acceptable level (solver.tol out of reach): the status says so, the achieved
    infeasibilities are reported, and the solution is kept."""
    from transcription.config import load_config
    from transcription.run import solve
    _pump_run(tmp_path)
    cfg = load_config(str(tmp_path / "run.yaml"))
    cfg.solver.update(print_level=0, tol=1e-30, acceptable_tol=1e-5, acceptable_iter=2)
    s = solve(cfg).summary
    assert s["status"] == "acceptable" and s["achieved"]["dual_infeasibility"] >= 0
    assert any("acceptable level" in q["reason"] for q in s["qualifications"])


def test_a_model_that_is_not_finite_at_the_guess_is_named(tmp_path):
    from transcription import optimize
    (tmp_path / "nan.py").write_text(
        "import casadi as ca\nfrom problems import PeriodicProblem\nPARAMETERS = {}\n"
        "def build(p):\n    x, v, u = ca.SX.sym('x'), ca.SX.sym('v'), ca.SX.sym('u')\n"
        "    return PeriodicProblem('nan', states={'x': x, 'v': v}, dynamics={'x': v, 'v': -ca.sqrt(x) + u},\n"
        "                           controls={'u': u}, running_cost=u**2 - x,\n"
        "                           bounds={'x': [-2, 2], 'v': [-3, 3], 'u': [-1, 1]})\n")
    (tmp_path / "nan.yaml").write_text("problem: {file: nan.py}\nbounds: {period: [1, 10]}\n"
                                       "guess: {period: 6, states: {x: {amplitude: 1}}}\n")
    with pytest.raises(ValueError, match=r"dynamics\['v'\] is nan at node \d+ \(t = "):
        optimize(str(tmp_path / "nan.yaml"))
