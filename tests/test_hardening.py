"""What a new user hits at the edges (issue 8): output paths, interrupts, file modes, config
paths, degenerate orbits, model identity."""
import csv
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from problems.cruise import CruiseModel
from transcription.cli import main as optimize_main
from core.output import write_atomic
from core.solution import load_solution, save_solution
from families.cli import main as family_main
from verify.cli import main as verify_main
from .conftest import FLAT_CONFIG, ROOT


def _no_work(*args, **kwargs):
    raise AssertionError("the run started although its output cannot be written")


def _one_line(capsys):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    return err


# -- 1. output locations are checked before any work -------------------------------------

def test_optimize_refuses_an_output_under_a_regular_file_before_solving(tmp_path, capsys,
                                                                        monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    monkeypatch.setattr("transcription.run.solve", _no_work)
    assert optimize_main([FLAT_CONFIG, "--out", str(blocker / "run"), "--quiet"]) == 2
    err = _one_line(capsys)
    assert str(blocker / "run") in err and "--out" in err


def test_family_refuses_an_output_that_is_a_file_before_tracing(tmp_path, capsys, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    monkeypatch.setattr("families.run.run_family", _no_work)
    cfg = os.path.join(ROOT, "configs", "flat_family.yaml")
    assert family_main([cfg, "--out", str(blocker), "--quiet"]) == 2
    err = _one_line(capsys)
    assert str(blocker) in err and "not a directory" in err


def test_verify_says_where_the_report_can_go_when_it_cannot_be_written(flat_run, tmp_path, capsys,
                                                                       monkeypatch):
    # verification.json beside the solution is taken by a directory: the default report
    # location cannot be written (a read-only folder behaves the same, but root ignores
    # chmod).  Nothing is computed, and the message points at --json.
    d = tmp_path / "solution_here"
    d.mkdir()
    shutil.copy(flat_run[1], d / "solution.npz")
    (d / "verification.json").mkdir()
    monkeypatch.setattr("verify.api.verify_solution", _no_work)
    assert verify_main([str(d / "solution.npz")]) == 2
    err = _one_line(capsys)
    assert "verification.json" in err and "--json" in err
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    assert verify_main([str(d / "solution.npz"), "--json", str(blocker / "v.json")]) == 2
    err = _one_line(capsys)
    assert str(blocker) in err


def test_a_write_that_fails_after_the_solve_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    """The output folder disappears during the run and a file takes its place: the
    write fails for real, and the user gets one line, not a traceback."""
    import transcription.run as run
    out = tmp_path / "run"
    real_solve = run.solve

    def solve_then_break_the_output(cfg, **kw):
        result = real_solve(cfg, **kw)
        shutil.rmtree(out)
        out.write_text("now a file")
        return result
    monkeypatch.setattr(run, "solve", solve_then_break_the_output)
    assert optimize_main([FLAT_CONFIG, "--out", str(out), "--quiet", "--no-plots"]) == 2
    err = _one_line(capsys)
    assert "cannot write" in err and str(out) in err


# -- 3. Ctrl-C stops a family at any moment, with what was traced kept ---------------------

@pytest.mark.slow
@pytest.mark.parametrize("delay", [1.0, 2.0, 3.0])
def test_sigint_stops_a_family_at_once_and_keeps_the_members(tmp_path, delay):
    """A long family on CVODES, where CasADi used to swallow the interrupt inside its
    integrator ("rhs failed: KeyboardInterrupt") and the run went on."""
    out = tmp_path / "fam"
    cfg = tmp_path / "long_family.yaml"
    cfg.write_text(yaml.safe_dump({"start": {"config": FLAT_CONFIG}, "integrator": "cvodes",
                                   "continuation": {"direction": "both", "members": 600},
                                   "limits": {"mach": [2.0, 40.0]}}))
    cmd = [sys.executable, "-m", "families.cli", str(cfg), "--out", str(out), "--no-plots", "--quiet"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    assert proc.poll() is None, "the family finished before the signal"
    proc.send_signal(signal.SIGINT)
    t0 = time.perf_counter()
    stdout, stderr = proc.communicate(timeout=60)
    waited = time.perf_counter() - t0
    assert proc.returncode == 130, stderr
    # A swallowed interrupt runs on for the whole family (tens of seconds).
    assert waited < 3.0, f"the run went on for {waited:.1f} s after SIGINT"
    assert "Traceback" not in stderr
    assert "interrupted" in stderr
    if "kept" in stderr:
        kept = int(stderr.split("kept ")[1].split()[0])
        rows = list(csv.DictReader(open(out / "family.csv")))
        summary = json.loads((out / "summary.json").read_text())
        assert len(rows) == summary["members"] >= kept - 10 and kept >= 1
        assert summary["complete"] is False
        with np.load(out / "family.npz", allow_pickle=False) as z:
            assert z["J"].shape == (summary["members"],)
    else:
        assert "nothing traced yet" in stderr
    assert not [f for f in os.listdir(out) if f.startswith(".tmp")] if out.exists() else True


# -- 2. members are stored while the family is traced ------------------------------------

def test_family_is_stored_every_few_members(flat_run, tmp_path):
    from families.config import load_family_config
    from families.run import run_family
    from families.store import write_family
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump({"start": {"solution": flat_run[1]}, "integrator": "dop853",
                                    "continuation": {"direction": "decreasing_mach", "members": 12},
                                    "crossings": False}))
    cfg = load_family_config(str(path))
    seen = []

    def checkpoint(run):
        write_family(run, cfg, str(tmp_path / "out"))
        seen.append((len(run.members), json.loads((tmp_path / "out" / "summary.json").read_text())))
    run = run_family(cfg, log=lambda *a: None, checkpoint=checkpoint, every=5)
    assert [n for n, _ in seen[:2]] == [5, 10]
    assert all(s["complete"] is False and s["members"] == n for n, s in seen)
    assert run.complete and len(run.members) == 12


# -- 4. files respect the umask ------------------------------------------------------------

@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_atomic_files_get_the_umask_mode(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        path = tmp_path / "result.json"
        write_atomic(str(path), b"{}")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == mode


def test_optimize_outputs_are_readable_like_the_figures(tmp_path, capsys):
    out = tmp_path / "run"
    old = os.umask(0o022)
    try:
        assert optimize_main([FLAT_CONFIG, "--out", str(out), "--quiet"]) == 0
    finally:
        os.umask(old)
    capsys.readouterr()
    fig = out / "figures" / "fig3_altitude_vs_mach.png"
    for f in (out / "solution.npz", out / "summary.json", fig):
        assert stat.S_IMODE(f.stat().st_mode) == 0o644, f


# -- 5. the default output folder is the config file's name ------------------------------

def test_a_copied_config_writes_its_own_folder(tmp_path):
    data = yaml.safe_load(open(FLAT_CONFIG))
    data["problem"]["parameters"] = {"T_max": 51000.0}
    (tmp_path / "my_variant.yaml").write_text(yaml.safe_dump(data))     # name: flat_earth inside
    proc = subprocess.run([sys.executable, "-m", "transcription.cli", "my_variant.yaml", "--quiet",
                           "--no-plots"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "runs" / "my_variant" / "solution.npz").exists()
    assert not (tmp_path / "runs" / "flat_earth").exists()
    assert f"written to          {os.path.join('runs', 'my_variant')}" in proc.stdout


# -- 6. paths inside a config are relative to the config -----------------------------------

def test_config_paths_are_relative_to_the_config_file(flat_run, tmp_path, capsys):
    cfg_dir = tmp_path / "studies"
    cfg_dir.mkdir()
    shutil.copy(flat_run[1], cfg_dir / "start.npz")
    data = yaml.safe_load(open(FLAT_CONFIG))
    data["guess"] = {"from": "start.npz"}
    (cfg_dir / "warm.yaml").write_text(yaml.safe_dump(data))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    proc = subprocess.run([sys.executable, "-m", "transcription.cli", str(cfg_dir / "warm.yaml"),
                           "--quiet", "--no-plots", "--out", str(elsewhere / "o")], cwd=elsewhere,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    fam = {"start": {"config": "../configs_missing/flat_earth.yaml"}}
    (cfg_dir / "fam.yaml").write_text(yaml.safe_dump(fam))
    assert family_main([str(cfg_dir / "fam.yaml"), "--out", str(tmp_path / "f")]) == 2
    err = _one_line(capsys)
    assert "start.config" in err and "configs_missing" in err
    data["guess"] = {"from": "missing.npz"}
    (cfg_dir / "warm2.yaml").write_text(yaml.safe_dump(data))
    assert optimize_main([str(cfg_dir / "warm2.yaml"), "--out", str(tmp_path / "o2")]) == 2
    err = _one_line(capsys)
    assert "guess.from" in err and str(cfg_dir / "missing.npz") in err


def test_shipped_family_config_runs_from_another_directory(tmp_path):
    from families.config import load_family_config
    cfg = load_family_config(os.path.join(ROOT, "configs", "flat_family.yaml"))
    assert cfg.start_config == os.path.join(ROOT, "configs", "flat_earth.yaml")


# -- 7. a collapsed period is degenerate whatever the bounds -------------------------------

def test_an_orbit_that_collapses_to_rest_is_degenerate_and_keeps_the_earlier_solution(tmp_path, capsys):
    """The pumped oscillator with its amplitude penalized (k < 0): pushing costs fuel and
    buys what is penalized, so the optimum is the rest point, every arc collapsing onto it
    whatever the guess.  That is no orbit: degenerate, exit 1, and the solution.npz of an
    earlier run in the folder is left as it was."""
    shutil.copy(os.path.join(ROOT, "configs", "problems", "pumped_oscillator.py"), tmp_path)
    data = yaml.safe_load(open(os.path.join(ROOT, "configs", "pumped_oscillator.yaml")))
    data["problem"] = {"file": "pumped_oscillator.py", "parameters": {"k": -0.3}}
    data["phases"] = ["push", "coast"]
    # the push arc shrinks to its floor: at 1e-8 it moves the states by ~1e-9, rest
    data["bounds"]["phase_duration"] = [1e-8, 100]
    cfg = tmp_path / "rest.yaml"
    cfg.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    out.mkdir()
    (out / "solution.npz").write_bytes(b"an earlier result")
    assert optimize_main([str(cfg), "--out", str(out), "--quiet", "--no-plots"]) == 1
    text = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["degenerate_period"] and summary["status"] == "degenerate"
    assert any("no state moves" in r for r in summary["degenerate_reasons"])
    assert "collapsed" in text
    assert (out / "solution.npz").read_bytes() == b"an earlier result"


def test_a_real_orbit_is_far_from_the_degenerate_limits(flat_run):
    s = flat_run[0].summary
    assert s["degenerate_reasons"] == []
    assert s["period"] / s["natural_period"] > 0.5
    assert max(s["state_excursion"]) > 0.1


# -- 8. integrator cache keyed on the model, not on id() --------------------------------

def test_segment_integrators_are_keyed_by_the_model_not_its_id(flat_run, monkeypatch):
    import transcription.refine as refine
    from problems import ProblemSpec, build_problem
    sol = flat_run[0].solution
    grid = sol.grid
    T = np.asarray(sol.level_values)[grid.phase_index]
    # Every model gets the same id, as two models do when one is collected before the
    # other is built.
    monkeypatch.setattr(refine, "id", lambda obj: 4242, raising=False)
    monkeypatch.setattr(refine, "_INTEGRATORS", {})
    flat = build_problem(ProblemSpec(builtin="cruise"))
    sph = build_problem(ProblemSpec(builtin="cruise", options={"earth": "spherical"}))
    e_flat = refine.segment_errors(flat, grid, sol.durations, sol.X, sol.U, T)
    e_sph = refine.segment_errors(sph, grid, sol.durations, sol.X, sol.U, T)
    monkeypatch.setattr(refine, "_INTEGRATORS", {})
    e_sph_alone = refine.segment_errors(sph, grid, sol.durations, sol.X, sol.U, T)
    assert e_sph == e_sph_alone
    assert max(e_sph) > 100 * max(e_flat)      # the flat orbit is not a spherical one


# -- 9. a solution of another model is refused --------------------------------------------

class QuarticDrag(CruiseModel):
    """A user's modified vehicle: a quartic term in the drag polar, same parameters."""

    def drag_coefficient(self, C_L):
        return super().drag_coefficient(C_L) + 0.5 * C_L**4


def _as_builtin(problem, like):
    """Dress a problem up as the stock builtin (as a patched package would)."""
    problem.spec = like.spec
    return problem


def test_verify_refuses_a_solution_of_a_modified_model(tmp_path, capsys):
    import transcription.run as run
    from problems.cruise import problem_of
    from transcription.config import load_config
    cfg = load_config(FLAT_CONFIG)
    cfg.solver["print_level"] = 0
    cfg.problem = _as_builtin(problem_of(QuarticDrag()), cfg.problem)
    res = run.solve(cfg)
    assert res.summary["status"] == "optimal"
    path = tmp_path / "solution.npz"
    save_solution(res.solution, str(path))
    stored = load_solution(str(path)).problem
    assert stored["builtin"] == "cruise" and stored["fingerprint"] == cfg.problem.fingerprint
    assert verify_main([str(path)]) == 2
    err = _one_line(capsys)
    assert str(path) in err and "physics was changed" in err
    assert not (tmp_path / "verification.json").exists()
    fam = tmp_path / "fam.yaml"
    fam.write_text(yaml.safe_dump({"start": {"solution": str(path)}}))
    assert family_main([str(fam), "--out", str(tmp_path / "f")]) == 2
    assert "physics was changed" in _one_line(capsys)


def test_fingerprint_tells_models_apart():
    from problems import ProblemSpec, build_problem
    from problems.cruise import VehicleParameters
    from problems.cruise import problem_of
    base = build_problem(ProblemSpec(builtin="cruise")).fingerprint
    assert build_problem(ProblemSpec(builtin="cruise")).fingerprint == base
    assert build_problem(ProblemSpec(builtin="cruise", options={"earth": "spherical"})).fingerprint != base
    assert problem_of(CruiseModel(VehicleParameters(C_D0=0.02 * (1 + 1e-15)))).fingerprint != base
    assert problem_of(QuarticDrag()).fingerprint != base
    # The levels are part of the problem: T_max enters no expression but changes the fingerprint.
    assert problem_of(CruiseModel(VehicleParameters(T_max=50001.0))).fingerprint != base
