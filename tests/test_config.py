"""Bad input to `optimize`: one-line errors naming the file and the key, exit code 2."""
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from transcription.cli import main as optimize_main
from .conftest import FLAT_CONFIG, ROOT


def base_config():
    with open(FLAT_CONFIG) as fh:
        return yaml.safe_load(fh)


def run_bad(tmp_path, capsys, data=None, text=None, name="bad.yaml"):
    path = tmp_path / name
    if text is None:
        text = yaml.safe_dump(data)
    path.write_text(text)
    code = optimize_main([str(path), "--out", str(tmp_path / "out"), "--no-plots"])
    err = capsys.readouterr().err.strip()
    return code, err, str(path)


def mutate(**changes):
    d = base_config()
    for dotted, value in changes.items():
        node = d
        keys = dotted.split(".")
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        if value is KeyError:
            node.pop(keys[-1], None)
        else:
            node[keys[-1]] = value
    return d


CASES = [
    ("unknown top key", mutate(colour="blue"), "'colour'"),
    ("unknown nested key", mutate(**{"guess.speed": 3}), "guess.speed"),
    ("unknown parameter", mutate(**{"problem.parameters.Wingspan": 3.0}), "problem.parameters.Wingspan"),
    ("wrong type", mutate(**{"mesh.segments": "eight"}), "mesh.segments"),
    ("float segments", mutate(**{"mesh.degree": 2.5}), "mesh.degree"),
    ("negative parameter", mutate(**{"problem.parameters.W": -70000.0}), "problem.parameters.W"),
    ("missing parameter value", mutate(**{"problem.parameters.S": None}), "problem.parameters.S"),
    ("boolean parameter", mutate(**{"problem.parameters.nu": True}), "problem.parameters.nu"),
    ("T_min above T_max", mutate(**{"problem.parameters.T_min": 6e4}), "problem.parameters"),
    ("unknown thrust level", mutate(phases=["max", "half"]), "phases[1]"),
    ("empty phase list", mutate(phases=[]), "phases"),
    ("missing phases", mutate(phases=KeyError), "phases"),
    ("repeated arc", mutate(phases=["max", "max", "min"]), "phases[1]"),
    ("unknown earth", mutate(**{"problem.earth": "round"}), "problem.earth"),
    ("bad bound", mutate(bounds={"M": [10, 4]}), "bounds.M"),
    ("unknown bound", mutate(bounds={"altitude": [0, 1]}), "bounds.altitude"),
    ("bad guess", mutate(**{"guess.period": -2.0}), "guess.period"),
    ("bad fraction", mutate(**{"guess.thrust_fraction": 1.5}), "guess.thrust_fraction"),
    ("bad solver option", mutate(**{"solver.max_iter": "lots"}), "solver.max_iter"),
]


@pytest.mark.parametrize("label,data,key", CASES, ids=[c[0] for c in CASES])
def test_bad_config_gives_one_line_error(tmp_path, capsys, label, data, key):
    code, err, path = run_bad(tmp_path, capsys, data)
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert path in err and key in err, err
    assert not os.path.exists(tmp_path / "out" / "solution.npz")


def test_not_a_mapping_and_invalid_yaml(tmp_path, capsys):
    code, err, path = run_bad(tmp_path, capsys, text="- just\n- a list\n")
    assert code == 2 and path in err and len(err.splitlines()) == 1
    code, err, path = run_bad(tmp_path, capsys, text="phases: [max, min\n", name="broken.yaml")
    assert code == 2 and "valid YAML" in err and len(err.splitlines()) == 1
    code, err, path = run_bad(tmp_path, capsys, text="name: x\n\tmesh: 1\n", name="tab.yaml")
    assert "line 2, column 1" in err and "'\\t'" in err, err      # where, and what YAML says


def test_missing_and_unreadable_file(tmp_path, capsys):
    missing = tmp_path / "nope.yaml"
    assert optimize_main([str(missing)]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and len(err.strip().splitlines()) == 1
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00bad")
    assert optimize_main([str(binary)]) == 2
    err = capsys.readouterr().err
    assert str(binary) in err and len(err.strip().splitlines()) == 1


def test_guess_from_a_file_that_is_not_a_solution(tmp_path, capsys):
    fake = tmp_path / "fake.npz"
    np.savez(fake, something=np.arange(3))
    code, err, path = run_bad(tmp_path, capsys, mutate(guess={"from": str(fake)}))
    assert code == 2 and "guess.from" in err and len(err.splitlines()) == 1
    text = tmp_path / "text.npz"
    text.write_text("hello")
    code, err, path = run_bad(tmp_path, capsys, mutate(guess={"from": str(text)}))
    assert code == 2 and "guess.from" in err and len(err.splitlines()) == 1


def test_console_script_prints_no_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("phases: [max, sideways]\n")
    proc = subprocess.run([sys.executable, "-m", "transcription.cli", str(bad)], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "phases[1]" in proc.stderr


def test_exponent_floats_without_a_dot_are_numbers(tmp_path):
    from transcription.config import load_config
    path = tmp_path / "exp.yaml"
    path.write_text("phases: [max, min]\nproblem: {parameters: {T_max: 5e4, nu: 1e-1}}\n")
    cfg = load_config(str(path))
    assert cfg.problem.spec.parameters["T_max"] == 5e4 and cfg.problem.spec.parameters["nu"] == 0.1


@pytest.mark.parametrize("module,args", [("transcription.cli", []), ("transcription.cli", ["--bogus", "x"]),
                                         ("verify.cli", []), ("families.cli", [])])
def test_command_line_misuse_is_one_line(module, args):
    proc = subprocess.run([sys.executable, "-m", module] + args, cwd=ROOT, capture_output=True,
                          text=True)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "error" in proc.stderr


def test_a_builtin_takes_only_its_own_problem_options(monkeypatch):
    """earth is the cruise's option (its OPTIONS); a builtin without options refuses it."""
    import problems.loader as loader
    from core.checks import ConfigError
    from transcription import config
    monkeypatch.setitem(loader.BUILTINS, "bare", "tests.problems.resonant")
    with pytest.raises(ConfigError, match=r"problem\.earth"):
        config._problem_spec("x.yaml", {"builtin": "bare", "earth": "flat"}, ROOT)
    assert config._problem_spec("x.yaml", {"builtin": "cruise", "earth": "spherical"}, ROOT) \
        .options == {"earth": "spherical"}


def _family_yaml(tmp_path, limits, direction="both") -> str:
    path = tmp_path / "fam.yaml"
    path.write_text(yaml.safe_dump({
        "name": "fam", "start": {"config": os.path.join(ROOT, "configs", "pumped_oscillator.yaml")},
        "continuation": {"direction": direction, "members": 3}, "limits": limits}))
    return str(path)


@pytest.mark.parametrize("limits, direction, key", [
    ({"mahc": [2, 9]}, "both", "limits.mahc"),            # a word the problem does not have
    ({}, "increasing_mach", "continuation.direction"),    # the cruise's word, not this problem's
])
def test_a_familys_word_for_the_label_is_checked_before_the_start_is_solved(
        tmp_path, monkeypatch, limits, direction, key):
    import transcription.run
    from core.checks import ConfigError
    from families.config import load_family_config
    from families.run import run_family

    def no_solve(*a, **k):
        raise AssertionError("the start config was solved before its words were checked")
    monkeypatch.setattr(transcription.run, "solve", no_solve)
    cfg = load_family_config(_family_yaml(tmp_path, limits, direction))
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        run_family(cfg, log=lambda *a: None)


def test_a_limits_key_that_is_not_a_word_is_one_line(tmp_path, capsys):
    from families.cli import main as family_main
    assert family_main([_family_yaml(tmp_path, {1: [2, 9], "mach": [2, 9]})]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "limits.1" in err[0], err


def test_sources_trusted_under_the_tools_former_name_stay_trusted(tmp_path, monkeypatch):
    from problems import sources
    monkeypatch.delenv(sources.TRUST_ENV, raising=False)
    monkeypatch.delenv(sources.LEGACY_TRUST_ENV, raising=False)
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    old = tmp_path / sources.LEGACY_TRUST_DIR / "trusted-sources"
    old.parent.mkdir()
    old.write_text("ab" * 32 + " /somewhere/problem.py\n")
    assert sources._listed("ab" * 32) and not sources._listed("cd" * 32)
    monkeypatch.setenv(sources.TRUST_ENV, str(tmp_path / "named"))     # a named file is the only one
    assert not sources._listed("ab" * 32)
