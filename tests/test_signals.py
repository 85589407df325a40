"""SIGINT and SIGTERM at every stage of optimize, verify and family (issue 16, item 5).

Each test starts the real command in a child process, waits for its output to show the
stage, sends a real signal with os.kill, and checks the exit code (130 SIGINT, 143 SIGTERM),
the one-line message, the time from the signal to the exit, and that what the message
says is kept is there and readable.

The small examples pass some stages in a few milliseconds, too fast to be caught: there
the child runs the command through a bootstrap that repeats the stage's own work (the
real code, with its real interrupt checks, run many times over, as on a larger problem),
and has verify say every stage (its progress lines otherwise start after a second).
"""
import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import yaml

from core.solution import load_solution
from .conftest import FLAT_CONFIG, ROOT

PY = sys.executable
LATENCY = 2.0          # seconds from the signal to the exit (measured: 0.05-0.6 s)
EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}
WORD = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated (SIGTERM)"}

BOOT = """
import sys
import verify.cli as cli
cli.Progress.__init__.__defaults__ = (0.0,)     # every stage says so
for module, name, times in {repeat!r}:
    import importlib
    m = importlib.import_module(module)
    def repeated(*a, _real=getattr(m, name), _times=times, **k):
        for _ in range(_times):
            out = _real(*a, **k)
        return out
    setattr(m, name, repeated)
sys.exit(cli.main(sys.argv[1:]))
"""


def verify_cmd(*args, repeat=()):
    return [PY, "-c", BOOT.format(repeat=list(repeat)), *map(str, args)]


def _reader(stream, name, q):
    for line in stream:
        q.put((name, line.rstrip("\n")))
    q.put((name, None))


def signal_at(cmd, marker, sig, then=None, count=1, timeout=120):
    """Run cmd; when the count-th line of its stdout or stderr matches `marker` (a regex;
    then, if given, once then() is true) send `sig`.  Returns (returncode, stdout lines, stderr
    lines after the signal, seconds from the signal to the exit)."""
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, bufsize=1)
    q = queue.Queue()
    for name, stream in (("out", proc.stdout), ("err", proc.stderr)):
        threading.Thread(target=_reader, args=(stream, name, q), daemon=True).start()
    out, err_before, err_after, open_streams = [], [], [], 2
    pattern, deadline, sent = re.compile(marker), time.monotonic() + timeout, None
    try:
        while open_streams:
            name, line = q.get(timeout=max(deadline - time.monotonic(), 0.1))
            if line is None:
                open_streams -= 1
                continue
            (out if name == "out" else err_after if sent else err_before).append(line)
            if sent is None and pattern.search(line):
                count -= 1
            if sent is None and count == 0:
                count = -1
                while then is not None and not then():
                    assert proc.poll() is None, "the run ended before the stage"
                    time.sleep(0.005)
                assert proc.poll() is None, f"the run ended before the signal: {line}"
                os.kill(proc.pid, sig)
                sent = time.perf_counter()
        proc.wait(timeout=max(deadline - time.monotonic(), 1))
        ended = time.perf_counter()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert sent is not None, f"the stage {marker!r} was never reached:\n" + "\n".join(err_before)
    return proc.returncode, out, err_after, ended - sent


def _message(err, sig, code, latency):
    """The one-line message after the signal (verify's progress lines aside)."""
    text = "\n".join(err)
    assert "Traceback" not in text, text
    lines = [l for l in err if not re.search(r"\(\d+\.\d s\)$", l)]
    assert len(lines) == 1, text
    assert code == EXIT[sig], text
    assert latency < LATENCY, f"{latency:.2f} s from the signal to the exit"
    assert lines[0].split(": ", 1)[1].startswith(WORD[sig]), lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def soaring_solution(tmp_path_factory):
    """configs/dynamic_soaring.yaml solved (active constraints: verify's direct path)."""
    from transcription.config import load_config
    from transcription.run import solve
    from core.solution import save_solution
    cfg = load_config(os.path.join(ROOT, "configs", "dynamic_soaring.yaml"))
    cfg.solver["print_level"] = 0
    path = tmp_path_factory.mktemp("soaring") / "solution.npz"
    save_solution(solve(cfg).solution, str(path))
    return path


def _copy_solution(src, tmp_path):
    dst = tmp_path / "solution.npz"
    dst.write_bytes(open(src, "rb").read())
    return dst


# -- optimize ---------------------------------------------------------------------------

@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_optimize_stops_inside_the_ipopt_solve(tmp_path, sig):
    """Ipopt used to run its solve to the end (the handler only recorded the signal)."""
    out = tmp_path / "run"
    cmd = [PY, "-m", "transcription.cli", "configs/dynamic_soaring.yaml", "--out", str(out),
           "--no-plots"]
    code, stdout, err, latency = signal_at(cmd, r"^\s+5\s+[-0-9]", sig)
    line = _message(err, sig, code, latency)
    assert "nothing new written" in line
    assert not (out / "solution.npz").exists()
    assert not any(re.match(r"EXIT:", l) for l in stdout[-3:])       # Ipopt did not finish
    assert latency < 0.5


def test_optimize_stops_during_mesh_refinement(tmp_path):
    data = yaml.safe_load(open(FLAT_CONFIG))
    data["mesh"] = {"segments": 2, "degree": 3, "tolerance": 1e-9}
    cfg = tmp_path / "coarse.yaml"
    cfg.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    cmd = [PY, "-m", "transcription.cli", str(cfg), "--out", str(out), "--no-plots"]
    # Ipopt prints "Total number of variables" once per NLP: the second is refinement pass 1.
    code, stdout, err, latency = signal_at(cmd, r"Total number of variables", signal.SIGINT,
                                           count=2)
    assert "nothing new written" in _message(err, signal.SIGINT, code, latency)
    assert not (out / "solution.npz").exists()


def test_optimize_during_the_figures_keeps_solution_summary_and_says_the_missing_figures(tmp_path):
    """It used to exit 0 with a summary that said nothing of the figures not drawn."""
    out = tmp_path / "run"
    figure = out / "figures" / "states.png"
    cmd = [PY, "-m", "transcription.cli", FLAT_CONFIG, "--out", str(out), "--quiet"]
    code, stdout, err, latency = signal_at(cmd, r"^drawing the figures", signal.SIGINT,
                                           then=figure.exists)
    line = _message(err, signal.SIGINT, code, latency)
    assert "kept solution.npz, summary.json" in line and "figures not written" in line
    assert load_solution(str(out / "solution.npz")).status == "optimal"
    summary = json.loads((out / "summary.json").read_text())
    assert any("interrupted while the figures were drawn" in w for w in summary["warnings"])
    written = line.split("figures/ ")[1].split(" in ")[0].split(", ")
    assert "states.png" in written
    for name in written:
        assert (out / "figures" / name).stat().st_size > 0
    missing = line.split("figures not written: ")[1].split(", ")
    for name in missing:
        assert not (out / "figures" / name).exists()
    assert not [f for f in os.listdir(out / "figures") if f.startswith(".tmp")]


# -- verify -----------------------------------------------------------------------------

@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_verify_stops_during_shooting_and_writes_nothing(flat_run, tmp_path, sig):
    sol = _copy_solution(flat_run[1], tmp_path)
    cmd = verify_cmd(sol, repeat=[("verify.api", "shoot", 400)])
    code, _, err, latency = signal_at(cmd, r"shooting iteration", sig)
    assert "nothing written" in _message(err, sig, code, latency)
    assert not (tmp_path / "verification.json").exists()


def test_verify_stops_during_the_riccati_tests_and_keeps_the_closed_orbit(flat_run, tmp_path):
    sol = _copy_solution(flat_run[1], tmp_path)
    cmd = verify_cmd(sol, repeat=[("verify.sufficiency", "transition_grid", 200)])
    code, _, err, latency = signal_at(cmd, r"periodic Riccati solutions", signal.SIGINT)
    line = _message(err, signal.SIGINT, code, latency)
    assert "after the orbit was closed" in line
    rep = json.loads((tmp_path / "verification.json").read_text())
    assert rep["interrupted"] and rep["converged"] and rep["verdict"] == "inconclusive"
    assert abs(rep["J"] - flat_run[0].summary["J"]) < 1e-8


@pytest.mark.parametrize("mesh", ["first", "second"])
def test_verify_stops_during_the_direct_reduced_hessian(soaring_solution, tmp_path, mesh):
    """Dynamic soaring (active constraints): the reduced Hessian on the stored mesh and on a
    finer one, a second of dense QR each.  The signal used to be ignored (exit 0)."""
    sol = _copy_solution(soaring_solution, tmp_path)
    marker = r"the reduced Hessian on 243 points" if mesh == "first" else \
        r"the reduced Hessian on 323 points"
    code, _, err, latency = signal_at(verify_cmd(sol), marker, signal.SIGINT)
    assert "nothing written" in _message(err, signal.SIGINT, code, latency)
    assert not (tmp_path / "verification.json").exists()
    assert latency < 1.0


# -- family -----------------------------------------------------------------------------

def _family_cmd(out):
    return [PY, "-m", "families.cli", os.path.join("configs", "flat_family.yaml"), "--out",
            str(out), "--no-plots"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_family_stops_while_tracing_and_keeps_the_members(tmp_path, sig):
    out = tmp_path / "fam"
    code, stdout, err, latency = signal_at(_family_cmd(out), r"^\[[+-]\]\s+15\s", sig)
    line = _message(err, sig, code, latency)
    kept = int(line.split("kept ")[1].split()[0])
    assert kept >= 10      # stored every 10 members, and all of them on the signal
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["members"] == kept
    with np.load(out / "family.npz", allow_pickle=False) as z:
        assert z["J"].shape == (kept,)


@pytest.mark.slow
def test_family_stops_during_the_crossings_and_keeps_what_was_verified(tmp_path):
    """It used to say 'nothing written' (storing the partial run went through a check)
    and lost the crossing it was verifying."""
    out = tmp_path / "fam"
    code, stdout, err, latency = signal_at(_family_cmd(out), r"^H = J crossing 0:",
                                           signal.SIGINT)
    line = _message(err, signal.SIGINT, code, latency)
    assert "1 verified H = J crossing" in line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["members"] > 100
    assert len(summary["crossings"]) == 1
    assert load_solution(summary["crossings"][0]["solution"]).period > 0
    json.loads((out / "crossings" / "0" / "verification.json").read_text())
    cut = [c for c in summary["failed_crossings"] if "while it was verified" in c["message"]]
    assert len(cut) <= 1 and all(np.isfinite(c["J"]) for c in cut)
