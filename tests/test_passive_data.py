"""Stored results are passive data (issue 16, item 4): a solution carries its problem's
source, runs code only when the user chose it, and every array is checked before it is read.

Each test runs the real commands (`optimize`, `verify`, `family`) as separate processes with
their own trust file (problems/sources.py), as a user on another machine would."""
import json
import os
import resource
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import yaml

from .conftest import ROOT

BIN = os.path.dirname(sys.executable)


def run(cmd, trust, cwd, **kw):
    env = dict(os.environ, PERIODIC_OC_TRUST_FILE=str(trust))
    return subprocess.run([os.path.join(BIN, cmd[0])] + [str(c) for c in cmd[1:]], cwd=cwd,
                          capture_output=True, text=True, env=env, **kw)


def one_line(proc):
    err = proc.stderr.strip()
    assert "Traceback" not in err, err
    assert len(err.splitlines()) == 1, err
    return err


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory):
    """A user's problem folder (a copy of the pumped oscillator) and its optimized solution,
    run with the trust file `home_trust` (the user's own machine)."""
    tmp = tmp_path_factory.mktemp("user")
    shutil.copytree(os.path.join(ROOT, "configs", "problems"), tmp / "problems")
    shutil.copy(os.path.join(ROOT, "configs", "pumped_oscillator.yaml"), tmp / "osc.yaml")
    proc = run(["optimize", "osc.yaml", "--out", "out", "--no-plots"], tmp / "home_trust", tmp)
    assert proc.returncode == 0, proc.stderr
    return tmp, tmp / "out" / "solution.npz"


def copy_solution(oscillator, tmp_path) -> str:
    path = tmp_path / "solution.npz"
    shutil.copy(oscillator[1], path)
    return path


def test_the_user_who_ran_the_file_verifies_without_flags(oscillator, tmp_path):
    tmp, _ = oscillator
    sol = copy_solution(oscillator, tmp_path)
    proc = run(["verify", sol], tmp / "home_trust", tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "verdict: locally_minimizing" in proc.stdout


def test_the_stored_source_survives_the_file_moving(oscillator, tmp_path):
    """After the problem file is renamed, verify builds the source stored in the solution
    (its sha256 was run here): the result is portable."""
    tmp, _ = oscillator
    work = tmp_path / "work"
    shutil.copytree(tmp / "problems", work / "problems")
    shutil.copy(tmp / "osc.yaml", work / "osc.yaml")
    trust = tmp_path / "trust"
    assert run(["optimize", "osc.yaml", "--out", "out", "--no-plots"], trust, work).returncode == 0
    shutil.rmtree(work / "problems")
    proc = run(["verify", work / "out" / "solution.npz"], trust, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "verdict: locally_minimizing" in proc.stdout


def test_another_machine_must_name_or_confirm_the_code(oscillator, tmp_path):
    tmp, _ = oscillator
    sol = copy_solution(oscillator, tmp_path)
    fresh = tmp_path / "fresh_trust"
    proc = run(["verify", sol], fresh, tmp_path)
    assert proc.returncode == 2
    err = one_line(proc)
    assert "--problem" in err and "--trust-source" in err and "pumped_oscillator.py" in err
    assert not (tmp_path / "verification.json").exists()
    # A copy of the file, checked by its sha256:
    copy = tmp_path / "copy.py"
    shutil.copy(tmp / "problems" / "pumped_oscillator.py", copy)
    proc = run(["verify", sol, "--problem", copy], tmp_path / "t2", tmp_path)
    assert proc.returncode == 0, proc.stderr
    # A copy that differs is not the problem the result was computed with:
    copy.write_text(copy.read_text().replace('"zeta": 0.08', '"zeta": 0.09'))
    proc = run(["verify", sol, "--problem", copy], tmp_path / "t3", tmp_path)
    assert proc.returncode == 2 and "sha256" in one_line(proc)
    # The stored source, confirmed by the user:
    proc = run(["verify", sol, "--trust-source"], tmp_path / "t4", tmp_path)
    assert proc.returncode == 0, proc.stderr


def _rewrite(src, dst, change):
    """A copy of an .npz with some arrays changed (change: name -> array, or None to drop)."""
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in change.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    np.savez(dst, **arrays)
    return dst


def test_a_crafted_solution_never_runs_the_file_it_names(oscillator, tmp_path):
    """A solution naming a planted .py (with the matching sha256, and no stored source, as the
    old format had) runs nothing: the path written in a data file is never imported."""
    marker = tmp_path / "ran"
    evil = tmp_path / "evil.py"
    evil.write_text(f"open({str(marker)!r}, 'w').write('x')\nPARAMETERS = {{}}\n"
                    "def build(p):\n    raise SystemExit\n")
    import hashlib
    ident = json.loads(str(np.load(oscillator[1])["problem_json"]))
    ident.pop("source")
    ident.update(file=str(evil), sha256=hashlib.sha256(evil.read_bytes()).hexdigest())
    sol = _rewrite(oscillator[1], tmp_path / "crafted.npz", {"problem_json": np.array(json.dumps(ident))})
    for cmd in (["verify", sol], ["verify", sol, "--trust-source"]):
        proc = run(cmd, tmp_path / "trust", tmp_path)
        assert proc.returncode == 2, proc.stderr
        one_line(proc)
    fam = tmp_path / "fam.yaml"
    fam.write_text(yaml.safe_dump({"start": {"solution": str(sol)}}))
    proc = run(["family", fam, "--out", tmp_path / "f"], tmp_path / "trust", tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert not marker.exists()
    # A stored source that is not what its sha256 says is refused too, even when confirmed.
    ident = json.loads(str(np.load(oscillator[1])["problem_json"]))
    ident["source"] = ident["source"].replace("PARAMETERS", f"open({str(marker)!r}, 'w')\nPARAMETERS", 1)
    sol = _rewrite(oscillator[1], tmp_path / "crafted2.npz", {"problem_json": np.array(json.dumps(ident))})
    proc = run(["verify", sol, "--trust-source"], tmp_path / "trust", tmp_path)
    assert proc.returncode == 2 and "sha256" in one_line(proc)
    assert not marker.exists()


def _states_key(path):
    with np.load(path) as z:
        return z["phase0_states"], z["phase0_controls"]


@pytest.mark.parametrize("name,change,words", [
    ("format_version as text", {"format_version": np.array("3")}, "format_version"),
    ("format_version 2-D", {"format_version": np.array([[3]])}, "format_version"),
    ("a state row too many", "extra_state", "rows of states"),
    ("a control row too many", "extra_control", "rows of controls"),
    ("a declared shape far beyond its data", "lying_header", "declares"),
    ("an object array", {"J": np.array([None], dtype=object)}, "dtype"),
    ("no n_phases", {"n_phases": None}, "n_phases"),
    ("a million phases", {"n_phases": np.array(10 ** 6)}, "n_phases"),
    ("a NaN among the states", "nan_state", "not a finite number"),
    ("a negative phase duration", "negative_duration", "must be positive"),
    ("integers where floats belong", "int_states", "expected floats"),
    ("a corrupt deflate stream", "corrupt_deflate", "read"),
    ("JSON nested 100000 deep", {"stats_json": np.array("[" * 100000)}, "not valid JSON"),
    ("an identity whose parameters are a number", "identity_parameters", "not a mapping"),
])
def test_malformed_solutions_are_one_line_and_exit_2(oscillator, tmp_path, name, change, words):
    tmp, src = oscillator
    dst = tmp_path / "bad.npz"
    if change == "extra_state":
        X, _ = _states_key(src)
        with np.load(src) as z:
            arrays = {k: z[k] for k in z.files}
        for p in range(int(arrays["n_phases"])):      # every phase: only the problem can tell
            for k in (f"phase{p}_states", f"phase{p}_costates"):
                arrays[k] = np.vstack([arrays[k], arrays[k][:1]])
        np.savez(dst, **arrays)
    elif change == "extra_control":
        with np.load(src) as z:
            arrays = {k: z[k] for k in z.files}
        for p in range(int(arrays["n_phases"])):
            c = arrays[f"phase{p}_controls"]
            arrays[f"phase{p}_controls"] = np.vstack([c, np.zeros((1, c.shape[1]))])
        np.savez(dst, **arrays)
    elif change in ("nan_state", "negative_duration", "int_states"):
        with np.load(src) as z:
            arrays = {k: z[k] for k in z.files}
        if change == "nan_state":
            arrays["phase0_states"][0, 3] = np.nan
        elif change == "negative_duration":
            arrays["phase_durations"] = -arrays["phase_durations"]
        else:
            arrays["phase0_states"] = np.round(arrays["phase0_states"]).astype(int)
        np.savez(dst, **arrays)
    elif change == "corrupt_deflate":
        with np.load(src) as z:
            arrays = {k: z[k] for k in z.files}
        np.savez_compressed(dst, **arrays)
        with zipfile.ZipFile(dst) as zf:
            info = zf.getinfo("phase0_states.npy")
        raw = bytearray(dst.read_bytes())
        mid = info.header_offset + 30 + len(info.filename) + 200    # inside its deflated data
        raw[mid:mid + 40] = bytes(40)
        dst.write_bytes(bytes(raw))
    elif change == "identity_parameters":
        ident = json.loads(str(np.load(src)["problem_json"]))
        ident["parameters"] = 5
        _rewrite(src, dst, {"problem_json": np.array(json.dumps(ident))})
    elif change == "lying_header":
        _crafted_header(src, dst, "phase0_states", (10 ** 6, 10 ** 6))
    else:
        if "J" in change and change["J"].dtype == object:
            with np.load(src) as z:
                arrays = {k: z[k] for k in z.files}
            arrays["J"] = change["J"]
            np.savez(dst, **arrays)            # an object array is written as a pickle
        else:
            _rewrite(src, dst, change)
    proc = run(["verify", dst], tmp / "home_trust", tmp_path)
    assert proc.returncode == 2, (name, proc.stdout, proc.stderr)
    err = one_line(proc)
    assert words in err, (name, err)


def _crafted_header(src, dst, key, shape):
    """A copy whose member `key` declares `shape` in its .npy header but holds its old data."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == f"{key}.npy":
                arr = np.load(__import__("io").BytesIO(data))
                hdr = np.lib.format.header_data_from_array_1_0(arr)
                hdr["shape"] = shape
                buf = __import__("io").BytesIO()
                np.lib.format.write_array_header_1_0(buf, hdr)
                data = buf.getvalue() + arr.tobytes()
            zout.writestr(info.filename, data)


def test_a_huge_deflated_array_is_refused_without_reading_it(oscillator, tmp_path):
    """1.2 GB of zeros deflated into a few MB: refused from its header, with the memory of
    the process far below the array's size."""
    tmp, src = oscillator
    dst = tmp_path / "bomb.npz"
    shutil.copy(src, dst)
    n = 150_000_000                                   # 1.2 GB of float64
    with zipfile.ZipFile(dst, "a", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        with z.open("along_bomb.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False,
                                                      "shape": (n,)})
            chunk = bytes(8 * 1_000_000)
            for _ in range(n // 1_000_000):
                fh.write(chunk)
    assert os.path.getsize(dst) < 20e6
    code = ("import resource, sys\nfrom verify.cli import main\nrc = main([sys.argv[1]])\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\nsys.exit(rc)")
    env = dict(os.environ, PERIODIC_OC_TRUST_FILE=str(tmp / "home_trust"))
    proc = subprocess.run([sys.executable, "-c", code, str(dst)], capture_output=True, text=True,
                          cwd=ROOT, env=env)
    assert proc.returncode == 2, proc.stderr
    assert "MiB" in one_line(proc)
    assert int(proc.stdout.split()[-1]) < 600_000          # kB: the 1.2 GB were never allocated


def test_a_stored_J_that_is_not_its_orbits_is_said(oscillator, tmp_path):
    tmp, src = oscillator
    dst = _rewrite(src, tmp_path / "j.npz", {"J": np.array(5.0)})
    proc = run(["verify", dst], tmp / "home_trust", tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "WARNING: the solution's stored J = 5 is not its orbit's J" in proc.stdout
    proc = run(["verify", src], tmp / "home_trust", tmp_path)
    assert "WARNING" not in proc.stdout


@pytest.mark.parametrize("change,words", [
    ({"format_version": np.array([[1]])}, "format_version"),
    ({"events_json": None}, "events_json"),
    ({"events_json": np.array('[{"kind": "unit_circle", "detail": "period doubling"}]')}, "branch"),
])
def test_a_crafted_family_file_is_one_line_and_exit_2(oscillator, tmp_path, change, words):
    tmp, _ = oscillator
    fam_cfg = tmp / "fam.yaml"
    if not (tmp / "fam" / "family.npz").exists():
        fam_cfg.write_text(yaml.safe_dump({"start": {"config": "osc.yaml"},
                                           "continuation": {"members": 4}}))
        proc = run(["family", fam_cfg, "--out", tmp / "fam", "--no-plots", "--quiet"], tmp / "home_trust", tmp)
        assert proc.returncode == 0, proc.stderr
    bad = _rewrite(tmp / "fam" / "family.npz", tmp_path / "family.npz", change)
    pd = tmp_path / "pd.yaml"
    pd.write_text(yaml.safe_dump({"start": {"period_doubling": str(bad)}}))
    proc = run(["family", pd, "--out", tmp_path / "o"], tmp / "home_trust", tmp_path)
    assert proc.returncode == 2, proc.stderr
    err = one_line(proc)
    assert words in err and "start.period_doubling" in err, err
