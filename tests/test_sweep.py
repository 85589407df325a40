"""Parameter sweeps on Dask (issue 10): the same table in-process, on a LocalCluster and on a
scheduler and workers started here as separate processes; Ctrl-C and resume; a killed worker;
bad sweep configs."""
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
import yaml

from sweeps.cli import main as sweep_main
from sweeps.plan import BASE, plan
from .conftest import FLAT_CONFIG, ROOT

GRID = {"T_max": [48000, 52000, 3], "K": [0.75, 0.85, 2]}      # 6 points


def sweep_file(tmp_path, name="small", **changes) -> str:
    data = {"name": name, "base": FLAT_CONFIG, "grid": GRID, "verify": True}
    data.update(changes)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def table(out) -> dict:
    with open(os.path.join(out, "sweep.csv")) as fh:
        return {r["id"]: r for r in csv.DictReader(fh)}


def results(out) -> dict:
    """The computed columns (not the seconds, which vary)."""
    keep = ("T_max", "K", "status", "J", "saving_percent", "period", "peak_altitude_mach", "verdict",
            "reason", "active_bounds", "warm_start")
    return {pid: tuple(r[k] for k in keep) for pid, r in table(out).items()}


def run_cli(args, **kw):
    return subprocess.run([sys.executable, "-m", "sweeps.cli"] + args, cwd=ROOT, capture_output=True,
                          text=True, **kw)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("serial")
    cfg = sweep_file(tmp)
    out = tmp / "out"
    proc = run_cli([cfg, "--workers", "1", "--out", str(out)])
    assert proc.returncode == 0, proc.stderr
    return cfg, out, proc


def test_the_warm_start_tree_does_not_depend_on_timing():
    points = [{"a": float(a), "b": float(b)} for a in range(4) for b in range(3)]
    p1 = plan(points, ["a", "b"], {"a": 1.0, "b": 1.0})
    p2 = plan(points, ["a", "b"], {"a": 1.0, "b": 1.0})
    assert [(p.id, p.parent) for p in p1] == [(p.id, p.parent) for p in p2]
    seen = {BASE}
    for p in p1:                  # every parent comes before its children
        assert p.parent in seen
        seen.add(p.id)
    # The base run's own point hangs from the base; every point from its nearest earlier one
    # (or the base, when that is as near).
    first = p1[0]
    assert first.values == {"a": 1.0, "b": 1.0} and first.parent == BASE
    span = {"a": 3.0, "b": 2.0}
    where = {p.id: p.values for p in p1}
    where[BASE] = {"a": 1.0, "b": 1.0}
    dist = lambda u, v: sum(((u[k] - v[k]) / span[k]) ** 2 for k in span) ** 0.5
    for k, p in enumerate(p1):
        nearest = min(dist(p.values, where[q]) for q in [BASE] + [r.id for r in p1[:k]])
        assert dist(p.values, where[p.parent]) == pytest.approx(nearest, abs=1e-12)


@pytest.mark.slow
def test_serial_sweep_writes_every_point_and_the_table(serial):
    cfg, out, proc = serial
    rows = table(out)
    assert len(rows) == 6 and all(r["status"] == "optimal" for r in rows.values())
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["finished"] == 6
    # The base run's own T_max, between the two K: the saving grows with K (the README's sweep).
    mid = sorted((float(r["K"]), float(r["saving_percent"])) for r in rows.values() if float(r["T_max"]) == 50000)
    assert len(mid) == 2 and mid[0][1] < 3.983 < mid[1][1]
    assert all(r["verdict"] in ("locally_minimizing", "inconclusive") for r in rows.values())
    for pid in rows:
        d = out / "points" / pid
        assert {"point.json", "solution.npz", "summary.json", "verification.json", "status.json"} <= set(os.listdir(d))
    assert (out / "figures" / "sweep_saving_percent.png").stat().st_size > 10000


@pytest.mark.slow
def test_local_cluster_gives_the_serial_table_bit_for_bit(serial, tmp_path):
    cfg, out, _ = serial
    proc = run_cli([cfg, "--workers", "2", "--out", str(tmp_path / "local"), "--no-plots"])
    assert proc.returncode == 0, proc.stderr
    assert "LocalCluster, 2 workers" in proc.stdout
    assert results(tmp_path / "local") == results(out)


def _dask():
    exe = shutil.which("dask") or os.path.join(os.path.dirname(sys.executable), "dask")
    assert os.path.exists(exe), "the dask command (dask[distributed]) is not installed"
    return exe


def _wait_for(predicate, timeout=30.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if predicate():
            return True
        time.sleep(0.1)
    return False


@pytest.mark.slow
def test_a_real_scheduler_and_workers_give_the_serial_table(serial, tmp_path):
    cfg, out, _ = serial
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    scheduler = subprocess.Popen([_dask(), "scheduler", "--scheduler-file", str(sched_file), "--port", "0",
                                  "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                 env=env)
    workers = []
    try:
        assert _wait_for(lambda: sched_file.exists() and sched_file.stat().st_size > 0)
        address = json.loads(sched_file.read_text())["address"]
        workers = [subprocess.Popen([_dask(), "worker", address, "--nthreads", "1", "--no-dashboard"],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
                   for _ in range(2)]
        from distributed import Client
        with Client(address) as c:
            c.wait_for_workers(2, timeout=30)
        proc = run_cli([cfg, "--scheduler", address, "--out", str(tmp_path / "remote"), "--no-plots"])
        assert proc.returncode == 0, proc.stderr
        assert f"Dask scheduler {address}" in proc.stdout
        assert results(tmp_path / "remote") == results(out)
    finally:
        for p in workers + [scheduler]:
            p.terminate()
        for p in workers + [scheduler]:
            p.wait(timeout=30)


@pytest.mark.slow
def test_sigint_keeps_finished_points_and_a_rerun_resumes(serial, tmp_path):
    cfg, out, _ = serial
    part = tmp_path / "part"
    proc = subprocess.Popen([sys.executable, "-m", "sweeps.cli", cfg, "--workers", "1", "--out", str(part),
                             "--no-plots"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert _wait_for(lambda: len(list((part / "points").glob("*/status.json"))) >= 3 if (part / "points").exists()
                     else False, timeout=60)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "run the same command again to resume" in stderr
    finished = {p.parent.name: p.read_bytes() for p in (part / "points").glob("*/status.json")}
    assert 3 <= len(finished) < 6
    summary = json.loads((part / "summary.json").read_text())
    assert summary["complete"] is False and summary["finished"] == len(finished)
    again = run_cli([cfg, "--workers", "2", "--out", str(part), "--no-plots"])
    assert again.returncode == 0, again.stderr
    assert f"{len(finished)} already finished" in again.stdout
    # Nothing that finished was computed again, and the table is the uninterrupted one.
    for pid, content in finished.items():
        assert (part / "points" / pid / "status.json").read_bytes() == content
    assert results(part) == results(out)


@pytest.mark.slow
def test_a_killed_worker_does_not_stop_the_sweep(serial, tmp_path):
    cfg, out, _ = serial
    run = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "sweeps.cli", cfg, "--workers", "2", "--out", str(run),
                             "--no-plots"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert _wait_for(lambda: (run / "workers.json").exists(), timeout=60)
    pids = json.loads((run / "workers.json").read_text())
    assert _wait_for(lambda: len(list((run / "points").glob("*/status.json"))) >= 1 if (run / "points").exists()
                     else False, timeout=60)
    os.kill(sorted(pids.values())[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr
    assert "left the cluster" in stdout or "attempted" in stdout, stdout
    assert len(table(run)) == 6
    assert results(run) == results(out)


@pytest.mark.parametrize("change,key", [
    ({"grid": {"Wingspan": [1, 2, 3]}}, "grid.Wingspan"),
    ({"grid": {}}, "grid"),
    ({"grid": {"T_max": [40000, 60000, 0]}}, "grid.T_max"),
    ({"grid": {"T_max": [40000, 60000, 2.5]}}, "grid.T_max"),
    ({"grid": {"T_max": {"values": []}}}, "grid.T_max"),
    ({"base": "missing.yaml"}, "base"),
    ({"grid": {"bounds.M.middle": [4, 5, 2]}}, "grid.bounds.M.middle"),
    ({"points": [{"T_max": 4e4}]}, "grid"),
    ({"colour": "red"}, "colour"),
])
def test_bad_sweep_configs_are_one_line_and_exit_2(tmp_path, capsys, change, key):
    path = sweep_file(tmp_path, "bad", **change)
    assert sweep_main([path, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert path in err and key in err, err


def test_explicit_points_and_bound_sweeps_are_read(tmp_path):
    from sweeps.config import apply_overrides, load_sweep_config
    path = sweep_file(tmp_path, "pts", grid=None, points=[{"T_max": 4.8e4, "bounds.M.upper": 9.0},
                                                          {"T_max": 5.2e4, "bounds.M.upper": 11.0}])
    data = yaml.safe_load(open(path))
    del data["grid"]
    open(path, "w").write(yaml.safe_dump(data))
    cfg = load_sweep_config(path)
    assert cfg.names == ["T_max", "bounds.M.upper"] and len(cfg.points) == 2
    doc = apply_overrides(cfg.base_data, cfg.points[1], cfg.base_bounds)
    assert doc["bounds"]["M"] == [4.0, 11.0] and doc["problem"]["parameters"]["T_max"] == 5.2e4
    assert cfg.base_data["bounds"]["M"] == [4.0, 10.0]          # the base document is not changed
