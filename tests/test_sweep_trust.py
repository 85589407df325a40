"""Sweeps you can trust on a cluster (issue 16, items 1-3 and 6): the workers build the
problem the sweep read, results carry their identity and are checked, a sweep folder is keyed
by everything that determines its points, failures a rerun can fix are retried, and the
Dask side is closed.  Real `dask scheduler` and `dask worker` processes, started here; a
worker whose file system holds another copy of the problem file (or none) runs in its own
mount namespace."""
import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time

import pytest
import yaml

from .conftest import ROOT
from .test_sweep import _wait_for

BIN = os.path.dirname(sys.executable)
ZETAS = [0.06, 0.08, 0.10]


def dask_exe():
    return shutil.which("dask") or os.path.join(BIN, "dask")


def user_folder(tmp_path, name="sw", zetas=ZETAS, **base_changes):
    """A user's folder: the pumped oscillator's problem file, a base config, a sweep over zeta."""
    shutil.copytree(os.path.join(ROOT, "configs", "problems"), tmp_path / "problems", dirs_exist_ok=True)
    base = yaml.safe_load(open(os.path.join(ROOT, "configs", "pumped_oscillator.yaml")))
    base.update(base_changes)
    (tmp_path / "osc.yaml").write_text(yaml.safe_dump(base))
    sweep = {"name": name, "base": "osc.yaml", "grid": {"zeta": {"values": zetas}}, "verify": True,
             "output": {"plots": False}}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(sweep))
    return path


def sweep(args, cwd, **kw):
    return subprocess.run([os.path.join(BIN, "sweep")] + [str(a) for a in args], cwd=cwd,
                          capture_output=True, text=True, **kw)


def table(out) -> dict:
    with open(os.path.join(out, "sweep.csv")) as fh:
        return {r["id"]: r for r in csv.DictReader(fh)}


def numbers(out) -> dict:
    return {pid: (r["zeta"], r["status"], r["J"], r["period"], r["verdict"]) for pid, r in table(out).items()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The serial sweep on the true file: the table every other run must give."""
    tmp = tmp_path_factory.mktemp("ref")
    cfg = user_folder(tmp)
    proc = sweep([cfg, "--workers", "1", "--out", tmp / "out"], tmp)
    assert proc.returncode == 0, proc.stderr
    rows = numbers(tmp / "out")
    assert {r[1] for r in rows.values()} == {"optimal"}
    return rows


class Cluster:
    """A real scheduler and workers, each a process started here."""

    def __init__(self, tmp_path, tls: tuple = ()):
        self.tmp, self.procs, self.tls = tmp_path, [], list(tls)
        sched_file = tmp_path / "scheduler.json"
        self.env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        self.scheduler = self._start([dask_exe(), "scheduler", "--scheduler-file", str(sched_file),
                                      "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                      *(["--protocol", "tls"] + self.tls if tls else [])])
        assert wait_for(lambda: sched_file.exists() and sched_file.stat().st_size > 0)
        self.address = json.loads(sched_file.read_text())["address"]

    def _start(self, cmd, cwd=None):
        log = open(self.tmp / f"proc{len(self.procs)}.log", "w")
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=self.env,
                             cwd=cwd or self.tmp, start_new_session=True)
        self.procs.append(p)
        return p

    def worker(self, *extra, namespace_setup: str = ""):
        """A worker; with namespace_setup, inside its own mount namespace after those mounts."""
        cmd = [dask_exe(), "worker", self.address, "--nthreads", "1", "--no-dashboard", *self.tls, *extra]
        if namespace_setup:
            script = f"{namespace_setup} && exec {' '.join(cmd)}"
            cmd = ["unshare", "-m", "--propagation", "private", "sh", "-c", script]
        worker_dir = self.tmp / f"worker{len(self.procs)}"
        worker_dir.mkdir()
        return self._start(cmd, cwd=worker_dir)

    def wait_workers(self, n):
        code = ("import sys\nfrom distributed import Client\n"
                "with Client(sys.argv[1], timeout='20s') as c:\n    c.wait_for_workers(int(sys.argv[2]), timeout=60)")
        subprocess.run([sys.executable, "-c", code, self.address, str(n)], env=self.env, check=True,
                       capture_output=True, timeout=120)

    def close(self):
        for p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path)
    yield c
    c.close()


def wait_for(predicate, timeout=60.0):
    return _wait_for(predicate, timeout)


def can_unshare() -> bool:
    try:
        return subprocess.run(["unshare", "-m", "--propagation", "private", "true"],
                              capture_output=True).returncode == 0
    except OSError:
        return False


def altered(text: str) -> str:
    """The problem file with other physics (the spring 10 % stiffer)."""
    out = text.replace('"x2": -x1 -', '"x2": -1.1 * x1 -')
    assert out != text
    return out


# -- 1. the workers build what the sweep read ------------------------------------------------

@pytest.mark.slow
@pytest.mark.skipif(not can_unshare(), reason="needs mount namespaces (unshare -m)")
@pytest.mark.parametrize("copy", ["different", "absent"])
def test_a_worker_with_another_or_no_problem_file_computes_the_sweeps_problem(reference, cluster,
                                                                               tmp_path, copy):
    cfg = user_folder(tmp_path)
    target = tmp_path / "problems" / "pumped_oscillator.py"
    if copy == "different":
        other = tmp_path / "other.py"
        other.write_text(altered(target.read_text()))
        setup = f"mount --bind {other} {target}"
    else:
        setup = f"mount -t tmpfs none {tmp_path / 'problems'}"
    cluster.worker(namespace_setup=setup)
    cluster.wait_workers(1)
    proc = sweep([cfg, "--scheduler", cluster.address, "--out", tmp_path / "out"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert numbers(tmp_path / "out") == reference


@pytest.mark.slow
def test_the_problem_file_changed_after_the_sweep_read_it_does_not_reach_the_points(reference, tmp_path):
    """The file is rewritten while the sweep runs (on a LocalCluster): the sweep, its base run
    and every worker use the source read at the start."""
    cfg = user_folder(tmp_path)
    target = tmp_path / "problems" / "pumped_oscillator.py"
    true_text = target.read_text()
    proc = subprocess.Popen([os.path.join(BIN, "sweep"), str(cfg), "--workers", "2", "--out",
                             str(tmp_path / "out")], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().startswith("sweep sw: 3 points")
    target.write_text(altered(true_text))
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert numbers(tmp_path / "out") == reference


PRELOAD = '''
"""A worker that computes other physics: zeta 1 % larger than asked, whatever the task says."""
import transcription.config as config
_build = getattr(config.build_problem, "original", config.build_problem)   # Dask imports it twice
def build_problem(spec):
    spec.parameters = dict(spec.parameters, zeta=spec.parameters.get("zeta", 0.08) * 1.01)
    return _build(spec)
build_problem.original = _build
config.build_problem = build_problem
'''


@pytest.mark.slow
def test_a_result_computed_with_other_physics_is_refused_and_retried(reference, cluster, tmp_path):
    cfg = user_folder(tmp_path)
    (tmp_path / "preload").mkdir()        # Dask puts its folder on sys.path: not next to problems/
    preload = tmp_path / "preload" / "other_physics.py"
    preload.write_text(PRELOAD)
    bad = cluster.worker("--preload", str(preload))
    cluster.wait_workers(1)
    out = tmp_path / "out"
    proc = sweep([cfg, "--scheduler", cluster.address, "--out", out], tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr and "3 of 3 points failed" in proc.stderr
    rows = table(out)
    assert {r["status"] for r in rows.values()} == {"error"}
    assert all("worker computed another problem" in r["reason"] for r in rows.values())
    assert not any((out / "points" / pid / "solution.npz").exists() for pid in rows)
    # The same command with a good worker: the refused points are run again.
    os.killpg(bad.pid, signal.SIGTERM)
    bad.wait(timeout=30)
    cluster.worker()
    cluster.wait_workers(1)
    proc = sweep([cfg, "--scheduler", cluster.address, "--out", out], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "already finished" not in proc.stdout
    assert numbers(out) == reference


# -- 6. a lost scheduler; a closed LocalCluster ---------------------------------------------

@pytest.mark.slow
def test_a_lost_scheduler_is_one_line_and_the_folder_resumes(reference, cluster, tmp_path):
    zetas = [0.05, 0.06, 0.07, 0.08, 0.09, 0.10]
    cfg = user_folder(tmp_path, zetas=zetas)
    cluster.worker()
    cluster.wait_workers(1)
    out = tmp_path / "out"
    proc = subprocess.Popen([os.path.join(BIN, "sweep"), str(cfg), "--scheduler", cluster.address,
                             "--out", str(out)], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert wait_for(lambda: len(list(out.glob("points/*/status.json"))) >= 1, timeout=120)
    os.killpg(cluster.scheduler.pid, signal.SIGKILL)
    t0 = time.time()
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, (stdout, stderr)
    assert "Traceback" not in stderr and "lost the Dask scheduler" in stderr, stderr
    assert time.time() - t0 < 60
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["finished"] >= 1
    again = sweep([cfg, "--workers", "1", "--out", out], tmp_path)
    assert again.returncode == 0, again.stderr
    assert f"{summary['finished']} already finished" in again.stdout
    rows = numbers(out)
    assert len(rows) == 6 and {r[1] for r in rows.values()} == {"optimal"}
    # The points the reference shares, warm-started from other neighbours here: the same
    # optimum to the NLP's tolerance (1e-10 in scaled units).
    by_zeta = {r[0]: r for r in rows.values()}
    for z, status, J, period, verdict in reference.values():
        assert by_zeta[z][1] == status and by_zeta[z][4] == verdict
        assert float(by_zeta[z][2]) == pytest.approx(float(J), rel=1e-9, abs=1e-9)
        assert float(by_zeta[z][3]) == pytest.approx(float(period), rel=1e-8)


def _listening_ports(pid: int) -> set:
    """TCP ports in LISTEN state whose sockets process `pid` holds (from /proc)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    ports = set()
    for table_path in (f"/proc/{pid}/net/tcp", f"/proc/{pid}/net/tcp6"):
        with open(table_path) as fh:
            for line in fh.readlines()[1:]:
                f = line.split()
                if f[3] == "0A" and f[9] in inodes:
                    ports.add(int(f[1].split(":")[1], 16))
    return ports


def _speaks_http(port: int) -> bool:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(b"GET /health HTTP/1.0\r\nHost: x\r\n\r\n")
        s.settimeout(5)
        try:
            return s.recv(16).startswith(b"HTTP")
        except (socket.timeout, ConnectionError):
            return False


STRANGER = """
import sys
from distributed import Client
from distributed.security import Security
address = sys.argv[1]
for security in (None, Security.temporary()):     # no TLS, and TLS with a key pair of its own
    try:
        with Client(address, timeout="5s", security=security) as c:
            c.submit(sum, [1, 2]).result(timeout=10)
        print("accepted")
    except Exception as exc:
        print("refused", type(exc).__name__)
"""


def _accepts_a_stranger(address: str) -> bool:
    """Can a Dask client of another local process, without the run's key pair, submit work?"""
    proc = subprocess.run([sys.executable, "-c", STRANGER, address], capture_output=True, text=True,
                          timeout=120)
    lines = proc.stdout.split()
    assert lines.count("refused") + lines.count("accepted") == 2, proc.stdout + proc.stderr
    return "accepted" in lines


def test_the_local_cluster_serves_no_http_and_takes_no_stranger(tmp_path):
    """Every port the scheduler (in this process) and the workers listen on is Dask's TLS comm:
    none answers HTTP, and a client without the run's key pair cannot connect."""
    script = tmp_path / "probe.py"
    script.write_text(f'''
import json, os, sys
sys.path.insert(0, {ROOT!r})
from sweeps.engine import start_cluster
if __name__ == "__main__":
    client, cluster, what = start_cluster(2, None)
    pids = list(client.run(os.getpid).values())
    print(json.dumps({{"address": cluster.scheduler_address, "pids": [os.getpid()] + pids}}), flush=True)
    sys.stdin.readline()                 # the test kills a worker: its nanny starts another
    client.wait_for_workers(2, timeout=60)
    import time
    time.sleep(1.0)
    pids = [p for p in client.run(os.getpid).values() if p not in pids]
    print(json.dumps({{"pids": pids}}), flush=True)
    sys.stdin.readline()
    client.close(); cluster.close()
''')
    proc = subprocess.Popen([sys.executable, str(script)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, cwd=tmp_path)
    try:
        info = json.loads(proc.stdout.readline())
        assert not _accepts_a_stranger(info["address"])
        assert info["address"].startswith("tls://127.0.0.1:")
        ports = set().union(*(_listening_ports(pid) for pid in info["pids"]))
        assert ports and 8787 not in ports
        assert not any(_speaks_http(p) for p in ports), ports
        # A worker that dies is restarted by its nanny without an HTTP server either.
        os.kill(info["pids"][1], signal.SIGKILL)
        proc.stdin.write("\n")
        proc.stdin.flush()
        restarted = json.loads(proc.stdout.readline())["pids"]
        assert len(restarted) == 1
        ports = _listening_ports(restarted[0])
        assert ports and not any(_speaks_http(p) for p in ports), ports
    finally:
        proc.stdin.write("\n")
        proc.stdin.close()
        proc.wait(timeout=60)


# -- 2 and 3. a sweep folder keyed by everything; retries and cold starts ------------------------

def test_a_changed_base_config_is_refused_until_restart(tmp_path):
    cfg = user_folder(tmp_path, zetas=[0.08])
    out = tmp_path / "out"
    assert sweep([cfg, "--workers", "1", "--out", out], tmp_path).returncode == 0
    user_folder(tmp_path, zetas=[0.08], bounds={"period": [2, 12]})       # the base narrowed
    proc = sweep([cfg, "--workers", "1", "--out", out], tmp_path)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1 and "--restart" in err and str(cfg) in err, err
    proc = sweep([cfg, "--workers", "1", "--out", out, "--restart"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "already finished" not in proc.stdout
    # A changed problem file is another sweep too.
    f = tmp_path / "problems" / "pumped_oscillator.py"
    f.write_text(f.read_text() + "\n# a comment changes the code's sha256\n")
    assert sweep([cfg, "--workers", "1", "--out", out], tmp_path).returncode == 2
    # Another sweep's config with the same --out:
    f.write_text(f.read_text().replace("\n# a comment changes the code's sha256\n", ""))
    other = user_folder(tmp_path, name="other", zetas=[0.08], bounds={"period": [2, 12]})
    proc = sweep([other, "--workers", "1", "--out", out], tmp_path)
    assert proc.returncode == 2 and "'sw'" in proc.stderr


def test_unreadable_parents_and_statuses_mean_a_cold_start_not_a_failure(tmp_path):
    cfg = user_folder(tmp_path, zetas=[0.04, 0.06, 0.08])      # 0.04 is warm from 0.06
    reference = None
    out = tmp_path / "out"
    assert sweep([cfg, "--workers", "1", "--out", out], tmp_path).returncode == 0
    rows = table(out)
    assert reference is None
    child = next(pid for pid, r in rows.items() if r["warm_start"] not in ("base", "cold"))
    parent = rows[child]["warm_start"]
    sol = out / "points" / parent / "solution.npz"
    sol.write_bytes(sol.read_bytes()[: sol.stat().st_size // 2])      # truncated
    (out / "points" / child / "status.json").unlink()                 # the child to do again
    base = out / "base" / "solution.npz"
    base.write_bytes(b"not a zip")
    third = next(pid for pid in rows if pid not in (child, parent))
    (out / "points" / third / "status.json").write_text("{}")        # malformed: not finished
    proc = sweep([cfg, "--workers", "1", "--out", out], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "1 already finished" in proc.stdout
    assert "the stored base run is unreadable" in proc.stdout
    again = table(out)
    assert again[child]["status"] == "optimal" and "unreadable" in again[child]["warm_start"]
    for pid, r in rows.items():
        assert float(again[pid]["J"]) == pytest.approx(float(r["J"]), rel=1e-9, abs=1e-9)


def test_an_infrastructure_failure_is_retried_and_the_problems_own_is_kept(tmp_path):
    from sweeps.store import load_finished
    out = tmp_path
    for pid, failure in (("pa", "infrastructure"), ("pb", "problem"), ("pc", None)):
        d = out / "points" / pid
        d.mkdir(parents=True)
        (d / "status.json").write_text(json.dumps({
            "id": pid, "values": {"zeta": 0.1}, "status": "error" if failure else "optimal",
            "failure": failure, "key": "K", "row": {"status": "x"}}))
    assert sorted(load_finished(str(out), ["pa", "pb", "pc"], "K")) == ["pb", "pc"]
    assert load_finished(str(out), ["pa", "pb", "pc"], "another key") == {}


def test_failed_points_exit_1_and_say_why(tmp_path):
    """A point whose problem cannot be solved (a period box the orbit cannot fit) is the
    problem's own failure: kept, in the table with its reason, and the sweep exits 1."""
    cfg = user_folder(tmp_path, zetas=[0.08])
    data = yaml.safe_load(cfg.read_text())
    data["grid"] = {"bounds.period.both": {"values": [0.05]}}
    cfg.write_text(yaml.safe_dump(data))
    proc = sweep([cfg, "--workers", "1", "--out", tmp_path / "out"], tmp_path)
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert "1 of 1 points failed" in proc.stderr and "Traceback" not in proc.stderr
    row = next(iter(table(tmp_path / "out").values()))
    assert row["status"] not in ("optimal", "") and row["reason"], row
    again = sweep([cfg, "--workers", "1", "--out", tmp_path / "out"], tmp_path)
    assert "1 already finished" in again.stdout and again.returncode == 1


def test_sigterm_stops_a_sweep_keeping_its_finished_points(tmp_path):
    cfg = user_folder(tmp_path, zetas=[0.05, 0.06, 0.07, 0.08, 0.09, 0.10])
    out = tmp_path / "out"
    proc = subprocess.Popen([os.path.join(BIN, "sweep"), str(cfg), "--workers", "1", "--out", str(out)],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert wait_for(lambda: len(list(out.glob("points/*/status.json"))) >= 1, timeout=120)
    proc.send_signal(signal.SIGTERM)
    t0 = time.time()
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, stderr
    assert time.time() - t0 < 2.0
    err = stderr.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1 and "SIGTERM" in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and 1 <= summary["finished"] < 6


@pytest.mark.slow
def test_the_readmes_tls_cluster_runs_a_sweep_and_refuses_strangers(reference, tmp_path):
    """The README's remote cluster: a scheduler bound to one interface, TLS with certificates
    from files for the scheduler, the workers and the sweep (Dask's config by environment)."""
    from distributed.security import Security
    pair = Security.temporary()                 # a self-signed certificate: its own CA
    (tmp_path / "ca.pem").write_text(pair.tls_ca_file)
    (tmp_path / "cert.pem").write_text(pair.tls_scheduler_cert)
    (tmp_path / "key.pem").write_text(pair.tls_scheduler_key)
    tls = ["--tls-ca-file", str(tmp_path / "ca.pem"), "--tls-cert", str(tmp_path / "cert.pem"),
           "--tls-key", str(tmp_path / "key.pem")]
    c = Cluster(tmp_path, tls=tls)
    try:
        assert c.address.startswith("tls://127.0.0.1:")
        c.worker()
        env = dict(os.environ, DASK_DISTRIBUTED__COMM__TLS__CA_FILE=str(tmp_path / "ca.pem"),
                   DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT=str(tmp_path / "cert.pem"),
                   DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY=str(tmp_path / "key.pem"),
                   DASK_DISTRIBUTED__COMM__REQUIRE_ENCRYPTION="true")
        c.env = env
        c.wait_workers(1)
        assert not _accepts_a_stranger(c.address)
        cfg = user_folder(tmp_path)
        proc = sweep([cfg, "--scheduler", c.address, "--out", tmp_path / "out"], tmp_path, env=env)
        assert proc.returncode == 0, proc.stderr
        assert numbers(tmp_path / "out") == reference
    finally:
        c.close()


def test_a_point_listed_twice_is_bad_input(tmp_path):
    cfg = user_folder(tmp_path)
    data = yaml.safe_load(cfg.read_text())
    del data["grid"]
    data["points"] = [{"zeta": 0.08}, {"zeta": 0.1}, {"zeta": 0.08}]
    cfg.write_text(yaml.safe_dump(data))
    proc = sweep([cfg, "--out", tmp_path / "out"], tmp_path)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1 and "points[2]" in err and "repeats point 0" in err, err


def test_a_point_whose_verification_was_interrupted_is_not_finished(tmp_path, monkeypatch):
    """A signal that cuts a point's tests after its orbit was closed leaves the point to be
    done again, not an 'inconclusive' verdict kept as finished."""
    import verify
    from sweeps.config import load_sweep_config
    from sweeps.engine import SweepRun
    from sweeps.point import run_point
    from verify.api import Verification
    cfg = load_sweep_config(str(user_folder(tmp_path, zetas=[0.08])))
    cut = Verification(True, "closed", None, {"interrupted": True, "verdict": "inconclusive"})
    monkeypatch.setattr(verify, "verify_solution", lambda sol: cut)
    task = {"id": "p1", "values": {"zeta": 0.08}, "data": cfg.base_data, "base_bounds": {},
            "source": cfg.path, "base_dir": cfg.base_dir, "verify": True, "base_solution": None,
            "problem_sources": cfg.problem_sources}
    with pytest.raises(KeyboardInterrupt):
        run_point(task)


def test_a_stored_result_that_does_not_say_its_problem_is_refused(tmp_path):
    """A result with a solution but no identity (a worker of an older version, say) is not
    stored: it could be other physics."""
    from sweeps.config import load_sweep_config
    from sweeps.engine import SweepRun
    cfg = load_sweep_config(str(user_folder(tmp_path, zetas=[0.08])))
    run = SweepRun(cfg, str(tmp_path / "out"), [])
    got = run.checked({"id": "p1", "values": {"zeta": 0.08}, "status": "optimal", "identity": None,
                       "solution": b"..."})
    assert got["status"] == "error" and got["failure"] == "infrastructure" and got["solution"] is None
    assert "does not say which problem" in got["message"]
    failed = {"id": "p1", "values": {"zeta": 0.08}, "status": "error", "identity": None}
    assert run.checked(failed) is failed


def test_two_sweeps_never_write_one_folder_at_once(tmp_path):
    cfg = user_folder(tmp_path, zetas=[0.05, 0.06, 0.07, 0.08, 0.09, 0.10])
    out = tmp_path / "out"
    first = subprocess.Popen([os.path.join(BIN, "sweep"), str(cfg), "--workers", "1", "--out", str(out)],
                             cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert first.stdout.readline().startswith("sweep sw:")        # it holds the folder
        for extra in ([], ["--restart"]):
            second = sweep([cfg, "--workers", "1", "--out", out, *extra], tmp_path)
            assert second.returncode == 2
            err = second.stderr.strip()
            assert len(err.splitlines()) == 1 and "another sweep is running" in err, err
    finally:
        stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    assert len(table(out)) == 6
