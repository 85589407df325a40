"""Any periodic problem (issue 9): the problem class, problem files, every boundary kind,
the library API, and the examples (the cruise as a file, a variant vehicle, dynamic soaring)."""
import json
import os
import shutil
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
import yaml

from problems import PeriodicProblem
from transcription.cli import main as optimize_main
from verify.cli import main as verify_main
from verify.verdict import verdict_of
from .conftest import ROOT

CONFIGS = os.path.join(ROOT, "configs")
HERE = os.path.dirname(os.path.abspath(__file__))


def _sym(*names):
    return [ca.SX.sym(n) for n in names]


# -- the class checks what it is given --------------------------------------------------

def _minimal(**changes):
    x, v, u, T = _sym("x", "v", "u", "T")
    kw = dict(name="toy", states={"x": x, "v": v}, dynamics={"x": v, "v": -x + u},
              controls={"u": u}, running_cost=u**2)
    kw.update(changes)
    return kw


@pytest.mark.parametrize("change,words", [
    (lambda kw: kw["dynamics"].pop("v"), "dynamics: no entry for state(s) ['v']"),
    (lambda kw: kw["dynamics"].update(z=1.0), "undeclared state(s) ['z']"),
    (lambda kw: kw.update(controls={"x": ca.SX.sym("w")}), "names must be unique"),
    (lambda kw: kw.update(switched={"symbol": ca.SX.sym("T"), "levels": {"hi": "big", "lo": 0}}),
     "switched['levels']['hi']: expected a number"),
    (lambda kw: kw["dynamics"].update(v=-kw["states"]["x"] + ca.SX.sym("stray")),
     "dynamics['v']: depends on undeclared symbol(s) stray"),
    (lambda kw: kw.update(boundary={"x": "sometimes"}), "boundary['x']"),
    (lambda kw: kw.update(boundary={"z": "free"}), "boundary: entries for undeclared state(s) ['z']"),
    (lambda kw: kw.update(design={"c": (ca.SX.sym("c"), [2.0, 1.0])}), "design['c']"),
    (lambda kw: kw.update(path={"g": (kw["controls"]["u"], [1.0])}), "path['g']"),
    (lambda kw: kw.update(mayer=kw["states"]["x"]), "mayer: depends on undeclared symbol(s) x"),
])
def test_problem_construction_errors_name_the_entry(change, words):
    kw = _minimal()
    change(kw)
    with pytest.raises(ValueError) as err:
        PeriodicProblem(**kw)
    assert words in str(err.value), str(err.value)


def test_switched_symbol_must_enter_affinely():
    kw = _minimal()
    T = ca.SX.sym("T")
    kw["dynamics"]["v"] = -kw["states"]["x"] + T**2
    kw["switched"] = {"symbol": T, "levels": {"max": 1.0, "min": 0.0}}
    with pytest.raises(ValueError, match="affine in the switched symbol"):
        PeriodicProblem(**kw)


# -- the verdict is a pure function of what the tests found ---------------------------

@pytest.mark.parametrize("args,verdict,words", [
    ((False, "diverged", [], [], [], None), "inconclusive", "shooting did not converge: diverged"),
    ((True, "", ["Legendre-Clebsch fails"], [], [], True), "not_minimizing", "Legendre-Clebsch"),
    ((True, "", [], [], [], True), "locally_minimizing", "conditions (i)-(v) hold"),
    ((True, "", [], [], [], None), "locally_minimizing", "conditions (i)-(v) hold"),
    ((True, "", [], [], [], False), "inconclusive", "not positive definite"),
    ((True, "", [], ["riccati"], [], True), "inconclusive", "supports but does not prove"),
    ((True, "", [], ["riccati"], [], None), "inconclusive", "fail: riccati"),
    ((True, "", [], [], ["load_factor upper is active"], True), "inconclusive", "do not apply"),
    ((True, "", ["descent"], [], ["load_factor upper is active"], False), "not_minimizing", "descent"),
])
def test_verdict_table(args, verdict, words):
    v, reason = verdict_of(*args)
    assert v == verdict and words in reason


# -- boundary kinds, a design parameter and a Mayer term, against a known answer --------

@pytest.fixture(scope="module")
def oscillator(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("osc")
    shutil.copy(os.path.join(HERE, "problems", "forced_oscillator.py"), tmp / "forced_oscillator.py")
    cfg = {"problem": {"file": "forced_oscillator.py"}, "mesh": {"segments": 6, "degree": 6},
           "bounds": {"period": [2 * np.pi, 2 * np.pi]},
           "guess": {"period": 2 * np.pi, "states": {"x": {"mean": 0.2, "amplitude": 0.1},
                                                      "w": {"drift": 1.0}},
                     "controls": {"u": 0.3}, "design": {"c": 0.5}},
           # the analytic answer is checked to 1e-10..1e-12: ask the NLP for it
           "solver": {"print_level": 0, "tol": 1e-12}}
    (tmp / "osc.yaml").write_text(yaml.safe_dump(cfg))
    from transcription import optimize
    return optimize(str(tmp / "osc.yaml")), tmp


def test_direct_solution_of_the_oscillator_is_the_analytic_one(oscillator):
    res, _ = oscillator
    s, sol = res.summary, res.solution
    assert s["status"] == "optimal"
    assert s["J"] == pytest.approx(1 / 3, abs=1e-12)
    assert s["design"]["c"] == pytest.approx(2 / 3, abs=1e-10)
    x, y, q, w = sol.X
    assert np.max(np.abs(x - 1 / 3)) < 1e-10 and np.max(np.abs(y)) < 1e-10
    assert np.max(np.abs(q - 1 / 3)) < 1e-10
    assert w[0] == 0.0                                          # initial value held
    # The open ends: q(T) = 1/3, w(T) = T/3 (w' = u = 1/3).
    assert sol.X_end == pytest.approx([1 / 3, 2 * np.pi / 3], abs=1e-9)
    lam_x, lam_y, lam_q, lam_w = sol.lam
    assert np.max(np.abs(lam_y - 2 / 3)) < 1e-8 and np.max(np.abs(lam_q)) < 1e-8
    assert np.max(np.abs(lam_w)) < 1e-8


def test_indirect_half_closes_the_oscillator_with_its_boundary_conditions(oscillator, tmp_path):
    res, _ = oscillator
    from core.solution import save_solution
    from verify import verify_solution
    path = tmp_path / "solution.npz"
    save_solution(res.solution, str(path))
    ver = verify_solution(str(path))
    rep = ver.to_dict()
    assert rep["converged"] and rep["closure"] < 1e-12
    assert rep["J"] == pytest.approx(1 / 3, abs=1e-13)
    assert rep["design"]["c"] == pytest.approx(2 / 3, abs=1e-12)
    # lam_c runs from 4 pi / 3 to 0: the design transversality of verify/boundary.py.
    # y = (x, y, q, w, c, lam_x, lam_y, lam_q, lam_w, lam_c)
    assert rep["y0"][9] == pytest.approx(4 * np.pi / 3, abs=1e-10)
    assert rep["indirect_conditions_apply"] is False
    assert any("q (free)" in w for w in rep["not_applicable"])
    assert ver.verdict == "inconclusive"
    assert "supports but does not prove" in ver.reason
    # y is 0 all along: the direct y is zero to the NLP's tolerance on its scale (tol 1e-12 on
    # the scaled NLP, y's scale its bound width 20), and its relative difference is taken
    # against a floor of 1e-6 of the largest component (w, up to 2 pi / 3), not against ~0.
    comp = rep["direct_vs_indirect"]["states_by_component"]
    assert max(comp["x"], comp["q"], comp["w"]) < 1e-10
    assert comp["y"] < 1e-12 * 20 / (1e-6 * 2 * np.pi / 3)


# -- Newton elimination of the controls against the closed form --------------------------

def test_newton_elimination_matches_the_closed_form(flat_run, flat_system):
    from verify.hamiltonian import HamiltonianSystem
    from verify.shooting import shoot
    sol = flat_run[0].solution
    newton = HamiltonianSystem(flat_system.problem, control_guess=[0.15], elimination="newton")
    assert flat_system.elimination == "closed form" and newton.elimination == "newton"
    y = np.concatenate([sol.X[:, 0], sol.lam[:, 0]])
    for T in sol.level_values:
        np.testing.assert_allclose(newton.dy(y, T), flat_system.dy(y, T), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(np.asarray(newton.jac(y, T)), np.asarray(flat_system.jac(y, T)),
                                   rtol=1e-12, atol=1e-12)
    a = shoot(flat_system, y, sol.durations, sol.level_values, sol.levels)
    b = shoot(newton, y, sol.durations, sol.level_values, sol.levels)
    assert a.success and b.success
    assert b.orbit.J == pytest.approx(a.orbit.J, rel=1e-13)


# -- the paper's vehicle as a problem file reproduces the builtin ------------------------

def test_cruise_written_as_a_file_reproduces_the_builtin(flat_run, flat_verification, tmp_path):
    """J to 1e-12.  The period is ill-conditioned (J is flat along the family, dr_p/dH =
    1432): two runs that differ only in round-off give periods 8e-12 apart, so it is
    checked to 5e-11, and the verdict must be the same."""
    from transcription import optimize
    from verify import verify_solution
    res = optimize(os.path.join(CONFIGS, "cruise_as_file.yaml"))
    assert res.summary["status"] == "optimal" and res.summary["problem"] == "cruise_vehicle"
    base = flat_run[0].summary
    assert res.summary["J"] == pytest.approx(base["J"], rel=1e-12)
    assert res.summary["period"] == pytest.approx(base["period"], rel=5e-11)
    assert res.summary["peak_altitude_mach"] == pytest.approx(base["peak_altitude_mach"], rel=1e-9)
    ver = verify_solution(res.solution)
    ref = flat_verification.report
    assert ver.verdict == ref["verdict"] == "locally_minimizing"
    assert ver.report["J"] == pytest.approx(ref["J"], rel=1e-12)
    assert ver.report["period"] == pytest.approx(ref["period"], rel=5e-11)


# -- a new problem file, from the command line, with no edit to the package -------------

def _run(args, cwd):
    proc = subprocess.run([sys.executable, "-m"] + args, cwd=cwd, capture_output=True, text=True)
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


@pytest.mark.slow
def test_a_new_problem_file_runs_optimize_verify_and_family(tmp_path):
    src = open(os.path.join(CONFIGS, "problems", "thrust_lapse.py")).read()
    (tmp_path / "my_vehicle.py").write_text(src.replace('"thrust_lapse"', '"my_vehicle"'))
    run = yaml.safe_load(open(os.path.join(CONFIGS, "thrust_lapse.yaml")))
    run["problem"]["file"] = "my_vehicle.py"
    (tmp_path / "my_vehicle.yaml").write_text(yaml.safe_dump(run))
    fam = {"start": {"config": "my_vehicle.yaml"}, "integrator": "dop853",
           "continuation": {"direction": "both", "members": 6}, "limits": {"label": [2.0, 12.0]}}
    (tmp_path / "my_family.yaml").write_text(yaml.safe_dump(fam))
    p = _run(["transcription.cli", "my_vehicle.yaml", "--quiet", "--no-plots"], tmp_path)
    assert p.returncode == 0, p.stderr
    sol = tmp_path / "runs" / "my_vehicle" / "solution.npz"
    p = _run(["verify.cli", str(sol)], tmp_path)
    assert p.returncode == 0 and "verdict: locally_minimizing" in p.stdout, p.stdout + p.stderr
    rep = json.loads((sol.parent / "verification.json").read_text())
    assert rep["J"] == pytest.approx(1.7566004309614, rel=1e-11)
    p = _run(["families.cli", "my_family.yaml", "--quiet", "--no-plots"], tmp_path)
    assert p.returncode == 0, p.stderr
    summary = json.loads((tmp_path / "runs" / "my_family" / "summary.json").read_text())
    assert summary["label"] == "peak_altitude_mach" and summary["members"] == 11
    best = [c for c in summary["crossings"] if c["verdict"] == "locally_minimizing"]
    assert len(best) == 1 and best[0]["J"] == pytest.approx(rep["J"], rel=1e-12)
    # The file changes after the run: the solution is verified against the physics it was
    # computed with (the source stored in it), never against the new file, and says so;
    # the changed file named with --problem is refused.
    (tmp_path / "my_vehicle.py").write_text(src.replace('"k": 0.02', '"k": 0.03'))
    p = _run(["verify.cli", str(sol)], tmp_path)
    assert p.returncode == 0, p.stderr
    assert "has changed since" in p.stdout and "verdict: locally_minimizing" in p.stdout
    again = json.loads((sol.parent / "verification.json").read_text())
    assert again["J"] == pytest.approx(rep["J"], rel=1e-13)
    p = _run(["verify.cli", str(sol), "--problem", str(tmp_path / "my_vehicle.py")], tmp_path)
    assert p.returncode == 2 and "sha256" in p.stderr and len(p.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("body,words", [
    ("import nonexistent_module_xyz\n", "failed to import (ModuleNotFoundError"),
    ("PARAMETERS = {'a': 1.0}\n", "must define PARAMETERS (a dict) and build(p)"),
    ("PARAMETERS = {'a': 'one'}\ndef build(p):\n    return None\n", "PARAMETERS['a'] must be a finite number"),
    ("PARAMETERS = {'a': 1.0}\ndef build(p):\n    raise RuntimeError('no wings')\n", "build(p) failed (RuntimeError: no wings)"),
    ("PARAMETERS = {'a': 1.0}\ndef build(p):\n    return 42\n", "must return a problems.PeriodicProblem"),
    ("def broken(:\n", "failed to import (SyntaxError"),
])
def test_a_problem_file_that_fails_is_one_line_and_exit_2(tmp_path, capsys, body, words):
    (tmp_path / "bad_problem.py").write_text(body)
    (tmp_path / "run.yaml").write_text(yaml.safe_dump({"problem": {"file": "bad_problem.py"}}))
    assert optimize_main([str(tmp_path / "run.yaml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "problem.file" in err and words in err, err


def test_unknown_parameter_of_a_problem_file_is_named(tmp_path, capsys):
    shutil.copy(os.path.join(HERE, "problems", "forced_oscillator.py"), tmp_path / "osc.py")
    (tmp_path / "run.yaml").write_text(yaml.safe_dump({"problem": {"file": "osc.py",
                                                                   "parameters": {"b": 2.0}}}))
    assert optimize_main([str(tmp_path / "run.yaml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "problem.parameters.b" in err and "['a']" in err


def test_problem_file_paths_and_bound_names_are_checked(tmp_path, capsys):
    shutil.copy(os.path.join(HERE, "problems", "forced_oscillator.py"), tmp_path / "osc.py")
    for data, key in [({"problem": {"file": "missing.py"}}, "problem.file"),
                      ({"problem": {"file": "osc.py"}, "bounds": {"M": [0, 1]}}, "bounds.M"),
                      ({"problem": {"file": "osc.py"}, "phases": ["max", "min"]}, "phases"),
                      ({"problem": {"file": "osc.py"}, "guess": {"states": {"zz": 1}}}, "guess.states.zz"),
                      ({"problem": {"file": "osc.py", "earth": "flat"}}, "problem.earth")]:
        (tmp_path / "run.yaml").write_text(yaml.safe_dump(data))
        assert optimize_main([str(tmp_path / "run.yaml"), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and key in err, err


# -- dynamic soaring: a design parameter, a Mayer cost, positions that return, a
#    shifted heading and a path constraint that is active ----------------------------

@pytest.fixture(scope="module")
def soaring(tmp_path_factory):
    from transcription import optimize
    from core.solution import save_solution
    res = optimize(os.path.join(CONFIGS, "dynamic_soaring.yaml"))
    path = tmp_path_factory.mktemp("soaring") / "solution.npz"
    save_solution(res.solution, str(path))
    return res, str(path)


@pytest.mark.slow
def test_dynamic_soaring_reaches_the_published_wind_gradient(soaring):
    res, _ = soaring
    s = res.summary
    assert s["status"] == "optimal"
    assert s["mesh_history"][-1]["converged"]
    # Zhao (2004) / GPOPS-II: beta* = 0.0635870 (YAPSS's test: 0.0635869566).
    assert abs(s["design"]["beta"] - 0.0635870) < 2e-6
    assert s["J"] == s["design"]["beta"]
    assert 24.0 < s["period"] < 27.0
    assert "load_factor upper" in s["active_bounds"]
    sol = res.solution
    x, y, h, v, gamma, psi = sol.X
    assert (x[0], y[0], h[0]) == (0.0, 0.0, 0.0)
    # psi(T) = psi(0) + 2 pi is built into the grid; the loop turns once.
    assert np.ptp(psi) == pytest.approx(2 * np.pi, rel=0.05)


@pytest.mark.slow
def test_verify_on_dynamic_soaring_says_what_it_can_conclude(tmp_path, capsys):
    # A coarser mesh than the config's (24 x 6, not refined): the test is of what verify
    # concludes, and its direct re-solves on this mesh and twice it cost a fifth.
    from transcription import optimize
    from core.solution import save_solution
    data = yaml.safe_load(open(os.path.join(CONFIGS, "dynamic_soaring.yaml")))
    data["mesh"] = {"segments": 24, "degree": 6}
    data["problem"]["file"] = os.path.join(CONFIGS, "problems", "dynamic_soaring.py")
    res = optimize(data)
    assert res.summary["status"] == "optimal"
    path = str(tmp_path / "solution.npz")
    save_solution(res.solution, path)
    assert verify_main([path, "--json", str(tmp_path / "v.json")]) == 0
    out = capsys.readouterr().out
    rep = json.loads((tmp_path / "v.json").read_text())
    assert rep["basis"] == "direct" and rep["indirect_conditions_apply"] is False
    names = [a["name"] for a in rep["active_constraints"]]
    assert "load_factor upper" in names
    n5 = rep["active_constraints"][names.index("load_factor upper")]
    assert 0.05 < n5["fraction_of_period"] < 0.3 and n5["intervals"]
    assert rep["verdict"] == "inconclusive"            # never a silent locally_minimizing
    assert rep["direct_second_variation"]["positive"]
    assert rep["kkt_residual"] < 1e-8
    assert "load_factor upper is active" in out and "do not apply" in out


@pytest.mark.slow
def test_the_readme_python_api_example_runs(monkeypatch, capsys):
    text = open(os.path.join(ROOT, "README.md")).read()
    section = text[text.index("## Python API"):]
    code = section[section.index("```python") + len("```python"):section.index("```", section.index("```python") + 9)]
    monkeypatch.chdir(ROOT)
    namespace = {}
    exec(compile(code, "README.md (Python API)", "exec"), namespace)
    out = capsys.readouterr().out.splitlines()
    assert float(out[0].split()[0]) == pytest.approx(1.7570834181366, rel=1e-11)
    assert out[1].startswith("locally_minimizing - conditions (i)-(v) hold")
    assert namespace["family"].complete and len(namespace["family"].members) == 15
    assert namespace["run"].to_dict()["status"] == "optimal"
    assert namespace["check"].to_dict()["verdict"] == "locally_minimizing"
