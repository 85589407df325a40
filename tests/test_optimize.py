"""The direct optimizer on the paper's flat-Earth case."""
import json
import os

import numpy as np
import pytest

from transcription.analysis import problem_of
from transcription.cli import main as optimize_main
from transcription.config import load_config
from transcription.run import solve
from core.solution import load_solution, save_solution, write_atomic
from .conftest import FLAT_CONFIG


def test_flat_earth_orbit_matches_the_issue_targets(flat_run):
    s = flat_run[0].summary
    assert s["status"] == "optimal"
    assert s["thrust_sequence"] == ["max", "min"]
    assert 3.8 <= s["saving_percent"] <= 4.4
    assert 6.25 <= s["peak_altitude_mach"] <= 6.50
    lo, hi = s["lambda_M_range"]
    assert -2.85 <= lo <= hi <= -2.20
    assert 2.8 <= s["max_load_factor"] <= 3.6
    assert s["active_bounds"] == []
    assert not s["degenerate_period"]


def test_hamiltonian_is_constant_and_equals_J(flat_run):
    s = flat_run[0].summary
    assert s["H_variation"] < 1e-6
    assert abs(s["H_minus_J"]) < 1e-6
    # Pontryagin: H_T < 0 on the max arc, > 0 on the coast, ~0 at the switches.
    assert s["switching_sign_consistent"]
    assert max(abs(v) for v in s["switching_function_at_switches"]) < 1e-8


def test_summary_has_the_documented_keys(flat_run):
    keys = {"status", "J", "J_steady", "saving_percent", "period", "phase_durations",
            "thrust_sequence", "peak_altitude_mach", "lambda_M_range", "max_load_factor",
            "H_minus_J", "H_variation", "active_bounds", "iterations", "solve_seconds"}
    assert keys <= set(flat_run[0].summary)


def test_mesh_doubling_changes_J_by_less_than_1e_8(flat_run):
    base = flat_run[0].solution
    cfg = load_config(FLAT_CONFIG)
    cfg.solver["print_level"] = 0
    for ph in cfg.phases:
        ph.segments *= 2
    fine = solve(cfg)
    assert fine.summary["status"] == "optimal"
    assert abs(fine.solution.J - base.J) / base.J < 1e-8


def test_stored_solution_round_trips(flat_run, tmp_path):
    sol = flat_run[0].solution
    path = tmp_path / "s.npz"
    save_solution(sol, str(path))
    back = load_solution(str(path))
    np.testing.assert_array_equal(back.X, sol.X)
    np.testing.assert_array_equal(back.U, sol.U)
    np.testing.assert_array_equal(back.lam, sol.lam)
    np.testing.assert_array_equal(back.durations, sol.durations)
    assert back.J == sol.J and back.levels == ["max", "min"]
    with np.load(path, allow_pickle=False) as z:    # no pickles anywhere
        assert int(z["format_version"]) == 3
        assert json.loads(str(z["problem_json"]))["fingerprint"] == problem_of(sol).fingerprint
        ph0 = z["phase0_states"]
        assert ph0.shape[0] == 3 and z["phase0_range"].shape == (ph0.shape[1],)


def test_warm_start_from_stored_solution_on_a_new_mesh(flat_run, tmp_path):
    _, path = flat_run
    cfg_text = open(FLAT_CONFIG).read().replace("segments: 8", "segments: 6")
    import yaml
    data = yaml.safe_load(cfg_text)
    data["guess"] = {"from": path}
    data["solver"]["print_level"] = 0
    cfg_path = tmp_path / "warm.yaml"
    cfg_path.write_text(yaml.safe_dump(data))
    res = solve(load_config(str(cfg_path)))
    assert res.summary["status"] == "optimal"
    assert res.summary["iterations"] < 15
    assert abs(res.solution.J - flat_run[0].solution.J) / res.solution.J < 1e-8


def test_optimize_command_writes_solution_summary_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    code = optimize_main([FLAT_CONFIG, "--out", str(out), "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert "saving" in text and "peak-altitude Mach" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "optimal"
    sol = load_solution(str(out / "solution.npz"))
    assert sol.J == pytest.approx(summary["J"], rel=1e-15)
    figs = sorted(os.listdir(out / "figures"))
    assert figs == ["controls.png", "fig3_altitude_vs_mach.png", "fig4_gamma_vs_mach.png",
                    "fig5_CL_vs_range.png", "fig6_load_vs_time.png", "outputs.png",
                    "phase_portrait.png", "states.png"]
    assert all((out / "figures" / f).stat().st_size > 10000 for f in figs)
    assert not [f for f in os.listdir(out) if f.startswith(".tmp")]


def test_failed_solve_keeps_the_earlier_solution(tmp_path, capsys, flat_run):
    out = tmp_path / "run"
    out.mkdir()
    good = out / "solution.npz"
    save_solution(flat_run[0].solution, str(good))
    before = good.read_bytes()
    import yaml
    data = yaml.safe_load(open(FLAT_CONFIG))
    data["solver"]["max_iter"] = 2
    cfg = tmp_path / "short.yaml"
    cfg.write_text(yaml.safe_dump(data))
    code = optimize_main([str(cfg), "--out", str(out), "--no-plots", "--quiet"])
    assert code == 1
    assert good.read_bytes() == before
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "max_iterations"


def test_atomic_write_leaves_old_file_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "file.bin"
    target.write_bytes(b"old")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        write_atomic(str(target), b"new contents")
    assert target.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["file.bin"]


def test_costates_from_multipliers_satisfy_the_control_law(flat_run):
    """H_CL = 0 at every node with the rescaled multipliers lam = -r_p mu / w."""
    from transcription.analysis import node_arguments
    sol = flat_run[0].solution
    problem = problem_of(sol)
    import casadi as ca
    args = [problem.x, problem.u, problem.lam, problem.p, problem.T]
    H_u = ca.Function("H_u", args, [ca.gradient(problem.H, problem.u)])
    X, U, P, T = node_arguments(problem, sol)
    vals = np.array(H_u.map(sol.grid.n)(X, U, sol.lam, P, T)).ravel()
    scale = np.max(np.abs(np.array(problem.control_hessian.map(sol.grid.n)(X, U, sol.lam, P, T))))
    assert np.max(np.abs(vals)) / scale < 1e-8


def test_arcs_that_vanish_are_reported(tmp_path):
    """Four configured arcs on an orbit that has two: the extra ones shrink to the floor
    and the summary says so (an active bound, so not an extremal of the 4-arc problem)."""
    import yaml
    data = yaml.safe_load(open(FLAT_CONFIG))
    data["phases"] = ["max", "min", "max", "min"]
    data["mesh"] = {"segments": 4, "degree": 6}
    data["solver"]["print_level"] = 0
    res = solve(load_config_from(tmp_path, data))
    s = res.summary
    assert s["status"] == "at_bound" and not s["degenerate_period"]
    assert any("minimum phase duration" in q["reason"] for q in s["qualifications"])
    assert len(s["vanishing_arcs"]) == 2
    assert "phase_duration lower" in s["active_bounds"]
    assert any("shrank" in w for w in s["warnings"])
    assert abs(s["J"] - 1.7570834) < 1e-5


def load_config_from(tmp_path, data):
    import yaml
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(data))
    return load_config(str(path))


def test_flat_model_scaling_symmetry(flat_run, tmp_path):
    """Over a flat Earth, x -> (beta h, beta r, V sqrt(beta/g)) maps orbits onto orbits:
    J is unchanged by beta, the period scales like 1/beta and the peak Mach like
    beta^(-1/2); rho0 only shifts the altitude; J scales like 1/a, the saving not."""
    import yaml
    base = flat_run[0].summary
    data = yaml.safe_load(open(FLAT_CONFIG))
    data["solver"]["print_level"] = 0
    factor = 0.8
    beta0 = 4.8100264e-5

    def run(params, **bounds):
        d = yaml.safe_load(yaml.safe_dump(data))
        d["problem"]["parameters"] = params
        d["guess"]["period"] = d["guess"]["period"] * bounds.pop("period_factor", 1.0)
        d["guess"]["mach"] = d["guess"]["mach"] * bounds.pop("mach_factor", 1.0)
        return solve(load_config_from(tmp_path, d)).summary

    s = run({"beta": factor * beta0}, period_factor=1 / factor, mach_factor=factor**-0.5)
    assert s["status"] == "optimal" and s["active_bounds"] == []
    assert abs(s["J"] - base["J"]) / base["J"] < 1e-12
    assert s["period"] == pytest.approx(base["period"] / factor, rel=1e-8)
    assert s["peak_altitude_mach"] == pytest.approx(base["peak_altitude_mach"] / factor**0.5, rel=1e-8)
    s = run({"rho0": 3.0e-3})
    assert abs(s["J"] - base["J"]) / base["J"] < 1e-12
    s = run({"a": 900.0}, mach_factor=967.705 / 900.0)
    assert s["J"] == pytest.approx(base["J"] * 967.705 / 900.0, rel=1e-10)
    assert s["saving_percent"] == pytest.approx(base["saving_percent"], rel=1e-9)



def test_collapsed_period_is_flagged_degenerate(tmp_path, capsys):
    """A Mach box narrower than the optimum's swing (M in [6.0, 6.4]; the optimum's Mach runs
    from 5.81 to 6.45), the period free from the start: the period runs onto its floor, the
    limit of ever faster switching between the arcs, reported as degenerate with exit code 1."""
    import yaml
    data = yaml.safe_load(open(FLAT_CONFIG))
    data["bounds"] = {"period": [0.5, 10.0], "M": [6.0, 6.4]}
    data["guess"].update(mach=6.2, period=2.2, amplitude=0.07, fix_period_first=False)
    cfg = tmp_path / "collapse.yaml"
    cfg.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    assert optimize_main([str(cfg), "--out", str(out), "--no-plots", "--quiet"]) == 1
    text = capsys.readouterr().out
    assert "collapsed" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "degenerate" and summary["degenerate_period"]
    assert any("lower bound" in r for r in summary["degenerate_reasons"])
    # Towards steady cruise from above: the shortest orbit the bound allows costs a little more.
    assert summary["J_steady"] <= summary["J"] < summary["J_steady"] * (1 + 1e-3)
    assert not (out / "solution.npz").exists()
