"""Small faults of issue 16 (item 7 and the stale temp files of item 5), each met for real:
write failures name the target, a dangling --out link is named as such, a SIGKILLed run's
temporary files are removed by the next run, a linear solver that does not load is bad input,
and a one-segment, degree-1 mesh is never reported optimal unrefined."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from core import output
from core.output import OutputError, check_output_dir, describe_write_failure, write_atomic
from .conftest import FLAT_CONFIG, ROOT

PUMPED = os.path.join(ROOT, "configs", "pumped_oscillator.yaml")


def _cli(module: str, *args, cwd=ROOT, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300, **kw)


def _one_line(err: str) -> str:
    err = err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    return err


def _failure(path, data=b"payload") -> OSError:
    with pytest.raises(OSError) as info:
        write_atomic(str(path), data)
    return info.value


def _temp_files(folder) -> list:
    return [f for f in os.listdir(folder) if f.startswith((".tmp-", ".write-test-"))]


# -- 1. write failures name the target, never the temporary file --------------------------

def test_a_folder_in_the_way_names_the_target_not_the_temporary_file(tmp_path):
    target = tmp_path / "solution.npz"
    (target / "inner").mkdir(parents=True)          # a non-empty folder where the file goes
    exc = _failure(target)
    assert exc.filename == str(target) and exc.errno is not None
    assert describe_write_failure(exc) == f"{target}: cannot write (Is a directory)"
    assert not _temp_files(tmp_path)


def test_a_file_in_the_folder_path_names_the_target_and_the_file(tmp_path):
    (tmp_path / "points").write_text("not a folder")
    target = tmp_path / "points" / "p1" / "status.json"
    exc = _failure(target)
    assert exc.filename == str(target)
    assert describe_write_failure(exc) == \
        f"{target}: cannot write ({tmp_path / 'points'} is not a directory)"


def test_a_long_but_valid_name_is_written(tmp_path):
    """A 250-character name is a valid file name; its temporary name must be too."""
    target = tmp_path / ("n" * 250)
    write_atomic(str(target), b"x")
    assert target.read_bytes() == b"x" and not _temp_files(tmp_path)
    exc = _failure(tmp_path / ("n" * 256))           # too long for the file system itself
    assert exc.filename == str(tmp_path / ("n" * 256))
    assert "File name too long" in describe_write_failure(exc)


def test_a_write_cut_short_names_the_target_and_leaves_no_temporary_file(tmp_path):
    """The file-size limit (EFBIG, root too) fails the write itself, the way a full disk does."""
    target = tmp_path / "big.bin"
    code = ("import resource, sys\n"
            "from core.output import write_atomic, describe_write_failure\n"
            "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))\n"
            "try:\n"
            f"    write_atomic({str(target)!r}, b'x' * 100000)\n"
            "except OSError as exc:\n"
            "    print(exc.errno, exc.filename, describe_write_failure(exc), sep='|')\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    errno_, filename, line = proc.stdout.strip().split("|")
    assert int(errno_) == 27 and filename == str(target)
    assert line == f"{target}: cannot write (File too large)"
    assert not os.listdir(tmp_path)


@pytest.mark.skipif(not os.access("/dev/full", os.W_OK), reason="no writable /dev/full")
def test_a_full_device_is_no_space_left_named(tmp_path):
    """ENOSPC for real: /dev/full, reached through a link (so that a writer that renames over
    its target, as write_atomic once did even for a device, replaces the link, never the
    device)."""
    full, null = tmp_path / "report.json", tmp_path / "discard.json"
    full.symlink_to("/dev/full")
    null.symlink_to("/dev/null")
    exc = _failure(full)
    assert exc.filename == str(full)
    assert describe_write_failure(exc) == f"{full}: cannot write (No space left on device)"
    write_atomic(str(null), b"x")                    # a device is written in place, not replaced
    assert null.is_symlink() and os.path.realpath(null) == "/dev/null"
    assert not _temp_files(tmp_path)


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores the permissions of a folder")
def test_a_read_only_folder_names_the_target(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        exc = _failure(folder / "summary.json")
    finally:
        folder.chmod(0o755)
    assert describe_write_failure(exc) == f"{folder / 'summary.json'}: cannot write (Permission denied)"


def test_optimize_names_the_file_it_cannot_write(tmp_path):
    """A real run whose output folder passes the check, but where solution.npz is a folder."""
    out = tmp_path / "out"
    (out / "solution.npz" / "x").mkdir(parents=True)
    proc = _cli("transcription.cli", PUMPED, "--out", str(out), "--no-plots", "--quiet")
    assert proc.returncode == 2, proc.stderr
    err = _one_line(proc.stderr)
    assert err == f"optimize: error: {out / 'solution.npz'}: cannot write (Is a directory)"
    assert ".tmp-" not in err and not _temp_files(out)


# -- 2. a dangling --out link -------------------------------------------------------------

def test_a_dangling_out_link_is_named_with_its_target(tmp_path):
    link = tmp_path / "out"
    link.symlink_to(tmp_path / "gone" / "runs")
    with pytest.raises(OutputError) as info:
        check_output_dir(str(link))
    assert str(info.value) == (f"{link}: cannot write the output here (it is a dangling symbolic "
                               f"link to {tmp_path / 'gone' / 'runs'}, which does not exist)")
    proc = _cli("transcription.cli", PUMPED, "--out", str(link), "--no-plots", "--quiet")
    assert proc.returncode == 2
    assert "dangling symbolic link to" in _one_line(proc.stderr)


# -- 3. the temporary files of a killed run --------------------------------------------------

KILLED_WRITER = """
import os, sys, time
from core import output
def stuck_fsync(fd):
    print("writing", flush=True)
    time.sleep(600)
os.fsync = stuck_fsync        # the write itself is real; it is killed before the rename
output.write_atomic(sys.argv[1], b"x" * 1000)
"""


def _killed_mid_write(target) -> tuple:
    """(pid, name of the temporary file) of a process SIGKILLed inside write_atomic."""
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(target)], cwd=ROOT,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    folder = os.path.dirname(str(target))
    left = [f for f in os.listdir(folder) if f.startswith(".tmp-") and f"-{proc.pid}-" in f]
    assert len(left) == 1, os.listdir(folder)
    return proc.pid, left[0]


def test_the_next_run_removes_a_killed_runs_temporary_files_only(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead, stale = _killed_mid_write(out / "solution.npz")
    kept = [f".tmp-solution.npz-{os.getpid()}-0123abcd",       # a live process (this one)
            ".tmp-summary.json-1-0123abcd",                    # pid 1: alive, maybe not ours
            f".tmp-solution.npz-{dead}-0123abc",               # not the exact pattern
            f".tmp-{dead}-states.png", f"tmp-x-{dead}-0123abcd", ".tmp-notes"]
    for name in kept:
        (out / name).write_text("")
    (out / f".tmp-folder-{dead}-0123abcd").mkdir()                 # not a regular file
    (out / f".tmp-link-{dead}-0123abcd").symlink_to(out / ".tmp-notes")
    (out / f".write-test-{dead}-89abcdef").write_text("")         # a killed output check
    proc = _cli("transcription.cli", PUMPED, "--out", str(out), "--no-plots", "--quiet")
    assert proc.returncode in (0, 3), proc.stderr
    left = set(os.listdir(out))
    assert stale not in left and f".write-test-{dead}-89abcdef" not in left
    assert set(kept) | {f".tmp-folder-{dead}-0123abcd", f".tmp-link-{dead}-0123abcd"} <= left
    assert {"solution.npz", "summary.json"} <= left


def test_a_subfolder_written_into_is_cleaned_too(tmp_path):
    """A sweep point's folder (points/<id>/) is written by write_atomic, not checked first."""
    point = tmp_path / "points" / "p0001"
    point.mkdir(parents=True)
    dead, stale = _killed_mid_write(point / "solution.npz")
    write_atomic(str(point / "status.json"), b"{}")
    assert os.listdir(point) == ["status.json"]
    assert output.remove_stale_temp(str(point)) == []


# -- 4. a linear solver that does not load --------------------------------------------------

def _variant(tmp_path, source, edit) -> str:
    data = yaml.safe_load(open(source))
    if "file" in data.get("problem", {}):
        data["problem"]["file"] = os.path.join(os.path.dirname(source), data["problem"]["file"])
    edit(data)
    path = tmp_path / os.path.basename(source)
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("name, why", [("ma57", "ma57 needs a library that is not installed here"),
                                       ("ma97", "ma97 needs a library that is not installed here"),
                                       ("nosuch", "Ipopt has no linear solver named 'nosuch'")])
def test_a_linear_solver_that_does_not_load_is_bad_input(tmp_path, name, why):
    try:
        from transcription.config import linear_solvers_that_load
    except ImportError:                              # the code before the check
        def linear_solvers_that_load(names):
            return []
    if name in linear_solvers_that_load([name]):
        pytest.skip(f"{name} loads here")
    cfg = _variant(tmp_path, PUMPED, lambda d: d.setdefault("solver", {}).update(linear_solver=name))
    proc = _cli("transcription.cli", cfg, "--out", str(tmp_path / "out"), "--no-plots")
    assert proc.returncode == 2, proc.stdout[-2000:] + proc.stderr
    err = _one_line(proc.stderr)
    assert err.startswith(f"optimize: error: {cfg}: key 'solver.linear_solver': expected a linear "
                          "solver this Ipopt can load: mumps")
    assert err.endswith(f"({why})")
    assert "Library loading failure" not in proc.stdout
    assert not (tmp_path / "out" / "summary.json").exists()


# -- 5. one segment of degree 1 ----------------------------------------------------------------

def _mesh_1_1(tmp_path, source, **mesh):
    def edit(d):
        d["mesh"] = {"segments": 1, "degree": 1, **mesh}
        if "guess" in d and "fix_period_first" in d["guess"]:
            d["guess"]["fix_period_first"] = False
    return _variant(tmp_path, source, edit)


def test_one_degree_one_segment_unrefined_is_mesh_too_coarse_not_optimal(tmp_path):
    """The issue's case: the flat cruise on one segment of degree 1 per arc has J = 0.9588, a
    47.6 % 'saving'; the estimate sees its error (0.67), so it is never called optimal."""
    cfg = _mesh_1_1(tmp_path, FLAT_CONFIG, refine=False)
    proc = _cli("transcription.cli", cfg, "--out", str(tmp_path / "out"), "--no-plots", "--quiet")
    s = json.load(open(tmp_path / "out" / "summary.json"))
    assert proc.returncode == 3 and s["status"] == "mesh_too_coarse"
    assert s["mesh_error"] > 0.1 and s["saving_percent"] > 40


def test_one_degree_one_segment_is_refined_to_the_true_orbit(tmp_path):
    cfg = _mesh_1_1(tmp_path, FLAT_CONFIG)
    proc = _cli("transcription.cli", cfg, "--out", str(tmp_path / "out"), "--no-plots", "--quiet")
    s = json.load(open(tmp_path / "out" / "summary.json"))
    assert proc.returncode == 0 and s["status"] == "optimal", s.get("qualifications")
    history = s["mesh_history"]
    assert history[0]["degrees"] == [[1], [1]] and history[0]["max_error"] > 0.1
    assert s["mesh_error"] <= s["mesh_tolerance"] and s["n_points"] > 2
    assert s["J"] == pytest.approx(1.757083, abs=2e-6)          # 3.98 %, the two-arc orbit


def test_a_segment_the_estimate_cannot_integrate_is_refined_not_a_crash(tmp_path):
    """One segment of degree 2 per arc, the period freed at once: CVODES cannot cross a segment
    of the first orbit (CV_TOO_MUCH_WORK), which ended the run (exit 1, a CasADi error).  That
    segment's error is unknown, so infinite: it is split, and the run goes on to the orbit."""
    cfg = _mesh_1_1(tmp_path, FLAT_CONFIG)
    data = yaml.safe_load(open(cfg))
    data["mesh"]["degree"] = 2
    open(cfg, "w").write(yaml.safe_dump(data))
    proc = _cli("transcription.cli", cfg, "--out", str(tmp_path / "out"), "--no-plots", "--quiet")
    assert proc.returncode == 0, proc.stderr[-2000:]
    s = json.load(open(tmp_path / "out" / "summary.json"))
    assert s["mesh_history"][0]["max_error"] == float("inf")
    assert s["status"] == "optimal" and s["J"] == pytest.approx(1.757083, abs=2e-6)


def test_an_unknown_segment_error_splits_the_segment():
    import numpy as np
    from core.mesh import OrbitGrid, PhaseMesh
    from transcription.refine import RefinementSettings, refine
    grid = OrbitGrid((PhaseMesh.uniform(2, 4),))
    phases, changed = refine(grid, [float("inf"), 1e-9], RefinementSettings())
    assert changed and list(phases[0].degrees) == [3] * 5 + [4]
    assert np.isclose(phases[0].fractions.sum(), 1.0)


def test_a_mesh_that_cannot_fit_in_memory_is_bad_input_before_any_work(tmp_path):
    """segments: 2000000 used to ask for a dense n x n matrix (a MemoryError traceback); now the
    run's memory is linear in the points and estimated from the config: one line, exit 2."""
    data = yaml.safe_load(open(os.path.join(ROOT, "configs", "pumped_oscillator.yaml")))
    data["mesh"] = {"segments": 2_000_000, "degree": 8}
    data["problem"]["file"] = os.path.join(ROOT, "configs", "problems", "pumped_oscillator.py")
    cfg = tmp_path / "huge.yaml"
    cfg.write_text(yaml.safe_dump(data))
    t0 = time.time()
    proc = subprocess.run([sys.executable, "-m", "transcription.cli", str(cfg), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert str(cfg) in err and "key 'mesh'" in err and "GiB" in err, err
    assert time.time() - t0 < 20
