"""Sweeps with their own mesh settings, and failed points that keep every attempt (issue 18,
item 4): `mesh:` in a sweep file sets the base run's mesh keys for the whole sweep,
`mesh.<key>` in the grid sweeps them; the sweep's key follows the mesh; warm starts cross
meshes; a point whose warm and cold solves both fail records both.  Real runs of the pumped
oscillator (configs/pumped_oscillator.yaml) and of the forced oscillator of
tests/problems."""
import csv
import hashlib
import json
import os
import shutil
import subprocess
import sys

import pytest
import yaml

from sweeps.cli import main as sweep_main
from .conftest import ROOT

BIN = os.path.dirname(sys.executable)
HERE = os.path.dirname(os.path.abspath(__file__))
# The columns of sweep.csv users rely on (a sweep over zeta; the pumped oscillator has no label).
COLUMNS = ["id", "zeta", "status", "J", "saving_percent", "period", "label", "reason", "verdict",
           "verdict_reason", "active_bounds", "warm_start", "seconds"]


def oscillator_folder(tmp_path, name="sw", **sweep_keys):
    """The pumped oscillator's problem file and base config in tmp_path, and a sweep over zeta."""
    shutil.copytree(os.path.join(ROOT, "configs", "problems"), tmp_path / "problems", dirs_exist_ok=True)
    shutil.copy(os.path.join(ROOT, "configs", "pumped_oscillator.yaml"), tmp_path / "osc.yaml")
    data = {"name": name, "base": "osc.yaml", "grid": {"zeta": {"values": [0.07, 0.09]}},
            "verify": False, "output": {"plots": False}}
    data.update(sweep_keys)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))      # the grid's order is the table's
    return path


def sweep(args, cwd):
    return subprocess.run([os.path.join(BIN, "sweep")] + [str(a) for a in args], cwd=cwd,
                          capture_output=True, text=True)


def rows(out) -> list:
    with open(os.path.join(out, "sweep.csv")) as fh:
        return list(csv.DictReader(fh))


def header(out) -> list:
    with open(os.path.join(out, "sweep.csv")) as fh:
        return next(csv.reader(fh))


def segments(out, pid="") -> list:
    """The segments of each arc of a stored solution (a point's, or the base run's)."""
    from core.solution import load_solution
    where = os.path.join(out, "points", pid) if pid else os.path.join(out, "base")
    return [len(ph.fractions) for ph in load_solution(os.path.join(where, "solution.npz")).grid.phases]


def summary_of(out, pid) -> dict:
    with open(os.path.join(out, "points", pid, "summary.json")) as fh:
        return json.load(fh)


def test_a_sweep_with_mesh_settings_solves_the_base_and_every_point_on_that_mesh(tmp_path):
    cfg = oscillator_folder(tmp_path, mesh={"segments": 8, "tolerance": 1e-5})
    out = tmp_path / "out"
    proc = sweep([cfg, "--workers", "1", "--out", out], tmp_path)
    assert proc.returncode == 0, proc.stderr
    table = rows(out)
    assert header(out) == COLUMNS and {r["status"] for r in table} == {"optimal"}
    # The base config says 20 segments per arc and the default tolerance 1e-6.
    assert segments(out) == [8, 8]
    for r in table:
        assert segments(out, r["id"]) == [8, 8]
        assert summary_of(out, r["id"])["mesh_tolerance"] == 1e-5
    with open(out / "sweep.json") as fh:
        assert json.load(fh)["mesh"] == {"segments": 8, "tolerance": 1e-5}


def test_swept_mesh_segments_warm_start_across_meshes(tmp_path):
    cfg = oscillator_folder(tmp_path, grid={"zeta": {"values": [0.07, 0.09]},
                                            "mesh.segments": {"values": [8, 12]}},
                            mesh={"tolerance": 1e-5})
    out = tmp_path / "out"
    proc = sweep([cfg, "--workers", "1", "--out", out], tmp_path)
    assert proc.returncode == 0, proc.stderr
    table = {r["id"]: r for r in rows(out)}
    assert len(table) == 4 and {r["status"] for r in table.values()} == {"optimal"}
    assert header(out) == COLUMNS[:2] + ["mesh.segments"] + COLUMNS[2:]
    for pid, r in table.items():
        assert r["mesh.segments"] in ("8", "12")               # an integer, as the run config takes it
        assert segments(out, pid) == [int(r["mesh.segments"])] * 2
    # The points on 8 segments start from their neighbour on 12 (warm, interpolated onto the
    # new mesh), and both meshes give the same optimum.
    across = [r for r in table.values() if r["warm_start"] in table
              and table[r["warm_start"]]["mesh.segments"] != r["mesh.segments"]]
    assert len(across) == 2, table
    for r in across:
        parent = table[r["warm_start"]]
        assert r["zeta"] == parent["zeta"]
        assert float(r["J"]) == pytest.approx(float(parent["J"]), abs=1e-9)
        with open(out / "points" / r["id"] / "status.json") as fh:
            attempts = json.load(fh)["attempts"]
        assert [(a["start"], a["status"]) for a in attempts] == [(f"warm from {parent['id']}", "optimal")]


def test_the_key_follows_the_mesh_and_a_folder_of_another_mesh_is_refused(tmp_path):
    from sweeps.config import load_sweep_config
    plain = load_sweep_config(str(oscillator_folder(tmp_path, "plain")))
    # Without mesh settings the key is what it was before they existed (old folders stay valid).
    old = {"name": "plain", "base": plain.base_data, "problem": plain.problem_ref,
           "guess": plain.guess_sha256, "verify": plain.verify}
    assert plain.key == hashlib.sha256(json.dumps(old, sort_keys=True, default=repr).encode()).hexdigest()
    keys = {load_sweep_config(str(oscillator_folder(tmp_path, "plain", mesh=m))).key
            for m in ({"segments": 8}, {"segments": 10}, {"segments": 8, "tolerance": 1e-5},
                      {"degree": 5}, {"refine": False})}
    assert len(keys | {plain.key}) == 6
    assert plain.run_data == plain.base_data and plain.run_data is not plain.base_data

    cfg = oscillator_folder(tmp_path, "sw", mesh={"segments": 8, "tolerance": 1e-5})
    out = tmp_path / "out"
    assert sweep([cfg, "--workers", "1", "--out", out], tmp_path).returncode == 0
    oscillator_folder(tmp_path, "sw", mesh={"segments": 10, "tolerance": 1e-5})
    refused = sweep([cfg, "--workers", "1", "--out", out], tmp_path)
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    assert "another base config, mesh" in refused.stderr and "Traceback" not in refused.stderr
    again = sweep([cfg, "--workers", "1", "--out", out, "--restart"], tmp_path)
    assert again.returncode == 0 and "already finished" not in again.stdout, again.stderr
    assert segments(out) == [10, 10]
    assert all(segments(out, r["id"]) == [10, 10] for r in rows(out))


@pytest.mark.parametrize("keys,where", [
    ({"mesh": {"segments": 0}}, "'mesh.segments'"),
    ({"mesh": {"segments": 2.5}}, "'mesh.segments'"),
    ({"mesh": {"tolerance": -1e-6}}, "'mesh.tolerance'"),
    ({"mesh": {"refine": "maybe"}}, "'mesh.refine'"),
    ({"mesh": {"colour": 3}}, "'mesh.colour'"),
    ({"mesh": [8]}, "'mesh'"),
    ({"mesh": {"min_degree": 14}}, "'mesh.min_degree'"),           # above the default max_degree 12
    ({"mesh": {"segments": 8}, "grid": {"mesh.segments": {"values": [8, 12]}}}, "'mesh.segments'"),
    ({"grid": {"mesh.segments": [4, 9, 3]}}, "'grid.mesh.segments'"),    # 4, 6.5, 9
    ({"grid": {"mesh.degree": {"values": [0, 4]}}}, "'grid.mesh.degree'"),
    ({"grid": {"mesh.tolerance": {"values": [1e-5, 0]}}}, "'grid.mesh.tolerance'"),
    ({"grid": {"mesh.refine": {"values": [0, 1]}}}, "'grid.mesh.refine'"),
    ({"grid": {"mesh.max_degree": {"values": [2, 12]}}}, "'grid.mesh.max_degree'"),   # < min_degree 3
    ({"grid": None, "points": [{"zeta": 0.07, "mesh.segments": 8}, {"zeta": 0.08, "mesh.segments": -8}]},
     "'points[1].mesh.segments'"),
])
def test_a_bad_mesh_value_is_one_line_and_exit_2(tmp_path, capsys, keys, where):
    cfg = oscillator_folder(tmp_path, "bad", **keys)
    data = yaml.safe_load(cfg.read_text())
    if data.get("grid") is None:
        data.pop("grid")
        cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    assert sweep_main([str(cfg), "--out", str(tmp_path / "o"), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert str(cfg) in err and where in err and "expected" in err, err
    assert not (tmp_path / "o").exists()


def test_a_mesh_setting_an_arc_of_the_base_overrides_is_refused(tmp_path, capsys):
    cfg = oscillator_folder(tmp_path, "arcs", mesh={"segments": 8})
    base = yaml.safe_load((tmp_path / "osc.yaml").read_text())
    base["phases"] = [{"level": "push", "segments": 6}, "coast"]
    (tmp_path / "osc.yaml").write_text(yaml.safe_dump(base))
    assert sweep_main([str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'mesh.segments'" in err and "phases[0].segments" in err, err


# -- a failed point keeps every attempt ------------------------------------------------------

def forced_folder(tmp_path, points):
    """The forced oscillator (steady optimum, fixed period 2 pi) and a sweep of explicit points."""
    shutil.copy(os.path.join(HERE, "problems", "forced_oscillator.py"), tmp_path / "forced.py")
    base = {"problem": {"file": "forced.py"}, "mesh": {"segments": 6, "degree": 6},
            "bounds": {"period": [6.283185307179586, 6.283185307179586]},
            "guess": {"period": 6.283185307179586}}
    (tmp_path / "forced.yaml").write_text(yaml.safe_dump(base))
    path = tmp_path / "fsw.yaml"
    path.write_text(yaml.safe_dump({"name": "fsw", "base": "forced.yaml", "points": points, "verify": False,
                                    "output": {"plots": False}}))
    return path


def test_a_point_whose_warm_and_cold_solves_fail_records_both(tmp_path):
    # w(0) = 0 is fixed: w >= 5 cannot hold at the second point, warm or cold.
    cfg = forced_folder(tmp_path, [{"a": 1.0, "bounds.w.lower": -100.0}, {"a": 1.1, "bounds.w.lower": 5.0}])
    out = tmp_path / "out"
    proc = sweep([cfg, "--workers", "1", "--out", out], tmp_path)
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    ok, bad = rows(out)
    assert header(out) == ["id", "a", "bounds.w.lower"] + COLUMNS[2:]
    assert ok["status"] == "optimal" and ok["reason"] == ""
    assert bad["status"] == "infeasible" and bad["warm_start"] == "cold (warm from base failed)"
    assert bad["reason"] == ("warm from base: infeasible: Infeasible_Problem_Detected; "
                             "cold: infeasible: Infeasible_Problem_Detected"), bad
    with open(out / "points" / bad["id"] / "status.json") as fh:
        status = json.load(fh)
    assert [(a["start"], a["status"]) for a in status["attempts"]] == [("warm from base", "infeasible"),
                                                                      ("cold", "infeasible")]
    assert all(a["message"] == "Infeasible_Problem_Detected" for a in status["attempts"])
    assert status["message"] == "Infeasible_Problem_Detected"           # the last attempt's, as before
    with open(out / "summary.json") as fh:
        assert json.load(fh)["failed"] == {bad["id"]: bad["reason"]}
    assert bad["reason"] in proc.stderr
    # A rerun keeps the failed point (the problem's own failure) and its record.
    again = sweep([cfg, "--workers", "1", "--out", out], tmp_path)
    assert "2 already finished" in again.stdout and again.returncode == 1
    assert rows(out)[1]["reason"] == bad["reason"]


def test_a_warm_solve_that_raises_is_retried_cold_and_both_messages_are_kept(tmp_path, monkeypatch):
    """The issue's case: the warm solve ends in a CVODES error, the cold retry at max_iter;
    the record says both, not only the last."""
    import transcription
    from sweeps.config import load_sweep_config
    from sweeps.point import run_point
    from sweeps.store import row_values
    cfg = load_sweep_config(str(forced_folder(tmp_path, [{"a": 1.0}])))
    real = transcription.optimize
    base = real(transcription.config.parse_config(cfg.run_data, cfg.base_path, cfg.base_dir))
    from core.solution import solution_bytes

    def optimize(run_cfg, **kw):
        if run_cfg.guess.source and run_cfg.guess.source.endswith("warm_start.npz"):
            raise RuntimeError("Error in Function::call for 'F' [IntegratorInternal] at .../casadi:\n"
                               ".../cvodes_interface.cpp:604: CVode returned \"CV_TOO_MUCH_WORK\"")
        run_cfg.solver["max_iter"] = 1
        return real(run_cfg, **kw)

    monkeypatch.setattr(transcription, "optimize", optimize)
    task = {"id": "p1", "values": {"a": 1.3}, "data": cfg.run_data, "base_bounds": cfg.base_bounds,
            "source": cfg.path, "base_dir": cfg.base_dir, "verify": False,
            "base_solution": solution_bytes(base.solution), "problem_sources": cfg.problem_sources}
    got = run_point(task)
    assert got["status"] == "max_iterations" and got["failure"] == "problem", got["message"]
    assert got["warm_start"] == "cold (warm from base failed)"
    warm, cold = got["attempts"]
    assert warm["start"] == "warm from base" and warm["status"] == "error"
    assert warm["message"].startswith("RuntimeError: ") and "CV_TOO_MUCH_WORK" in warm["message"]
    assert "\n" not in warm["message"]
    assert cold == {"start": "cold", "status": "max_iterations", "message": "Maximum_Iterations_Exceeded",
                    "qualifications": []}
    reason = row_values(got)["reason"]
    assert reason.startswith("warm from base: error: RuntimeError: ") and "CV_TOO_MUCH_WORK" in reason
    assert reason.endswith("; cold: max_iterations: Maximum_Iterations_Exceeded"), reason


def test_a_qualified_warm_result_is_kept_when_the_cold_retry_fails(tmp_path, monkeypatch):
    """The issue's delta = 1/64 point: the warm solve ended acceptable, the cold retry
    failed, and the point kept only the failure.  The stored warm result is the point's."""
    import transcription
    from sweeps.config import load_sweep_config
    from sweeps.point import run_point
    cfg = load_sweep_config(str(forced_folder(tmp_path, [{"a": 1.0}])))
    real = transcription.optimize
    base = real(transcription.config.parse_config(cfg.run_data, cfg.base_path, cfg.base_dir))
    from core.solution import solution_bytes

    def optimize(run_cfg, **kw):
        if run_cfg.guess.source and run_cfg.guess.source.endswith("warm_start.npz"):
            res = real(run_cfg, **kw)
            res.summary["status"] = "acceptable"       # as Ipopt's Solved_To_Acceptable_Level
            return res
        raise RuntimeError("CVode returned \"CV_TOO_MUCH_WORK\"")

    monkeypatch.setattr(transcription, "optimize", optimize)
    task = {"id": "p1", "values": {"a": 1.3}, "data": cfg.run_data, "base_bounds": cfg.base_bounds,
            "source": cfg.path, "base_dir": cfg.base_dir, "verify": False,
            "base_solution": solution_bytes(base.solution), "problem_sources": cfg.problem_sources}
    got = run_point(task)
    assert got["status"] == "acceptable" and got["solution"] is not None
    assert got["warm_start"] == "base"
    assert [a["status"] for a in got["attempts"]] == ["acceptable", "error"]


@pytest.mark.slow
def test_a_mesh_sweep_on_a_local_cluster_gives_the_serial_table(tmp_path):
    cfg = oscillator_folder(tmp_path, grid={"zeta": {"values": [0.07, 0.09]},
                                            "mesh.segments": {"values": [8, 12]}},
                            mesh={"tolerance": 1e-5})
    keep = ("id", "zeta", "mesh.segments", "status", "J", "period", "reason", "warm_start")
    tables = []
    for workers in ("1", "2"):
        out = tmp_path / f"out{workers}"
        proc = sweep([cfg, "--workers", workers, "--out", out], tmp_path)
        assert proc.returncode == 0, proc.stderr
        tables.append([tuple(r[k] for k in keep) for r in rows(out)])
    assert tables[0] == tables[1]
