"""The drawing processes (issue 17): figures drawn beside the numerics, the same files as
drawn in the command's own process, a process that dies, and a real signal while they draw."""
import json
import os
import signal
import subprocess

import pytest

from core.figure_workers import FigureWorkers
from transcription.figures import orbit_figures, share_orbit_figures
from core.solution import load_solution, save_solution
from .conftest import ROOT
from .test_signals import PY, _message, signal_at


@pytest.fixture(scope="module")
def oscillator_solution(tmp_path_factory):
    from transcription import optimize
    d = tmp_path_factory.mktemp("osc")
    run = optimize(os.path.join(ROOT, "configs", "pumped_oscillator.yaml"))
    path = str(d / "solution.npz")
    save_solution(run.solution, path)
    return path


def _sizes(folder) -> dict:
    return {f: os.path.getsize(os.path.join(folder, f)) for f in sorted(os.listdir(folder))}


def test_the_processes_draw_the_files_the_command_would(oscillator_solution, tmp_path):
    sol = load_solution(oscillator_solution)
    here = orbit_figures(sol, str(tmp_path / "here"))
    from transcription.analysis import problem_of
    with FigureWorkers(2) as workers:
        share_orbit_figures(workers, oscillator_solution, str(tmp_path / "there"), "", problem_of(sol))
        report = workers.wait()
    assert report.errors == [] and report.missing == []
    assert sorted(map(os.path.basename, report.paths)) == sorted(map(os.path.basename, here))
    # Same drawing code, same data: the same pixels, hence (almost surely) the same bytes.
    assert _sizes(tmp_path / "there") == _sizes(tmp_path / "here")


def test_a_process_that_died_leaves_its_figures_to_the_command(oscillator_solution, tmp_path):
    from transcription.analysis import problem_of
    problem = problem_of(load_solution(oscillator_solution))
    with FigureWorkers(2) as workers:
        for proc in workers._procs:
            os.kill(proc.pid, signal.SIGKILL)
            proc.join()
        share_orbit_figures(workers, oscillator_solution, str(tmp_path / "figs"), "", problem)
        report = workers.wait()
    assert sorted(map(os.path.basename, report.paths)) == ["outputs.png", "phase_portrait.png",
                                                          "states.png"]


def test_a_figure_that_cannot_be_drawn_is_reported_not_raised(oscillator_solution, tmp_path):
    from transcription.analysis import problem_of
    problem = problem_of(load_solution(oscillator_solution))
    with FigureWorkers(1) as workers:
        share_orbit_figures(workers, str(tmp_path / "gone.npz"), str(tmp_path / "figs"), "", problem)
        report = workers.wait()
    assert report.paths == [] and len(report.errors) == 1
    assert "gone.npz" in report.errors[0]


@pytest.mark.slow
def test_family_stops_while_drawing_and_says_which_figures_are_missing(tmp_path):
    out = tmp_path / "fam"
    first = out / "crossings" / "0" / "figures" / "states.png"
    cmd = [PY, "-m", "families.cli", os.path.join("configs", "flat_family.yaml"), "--out",
           str(out), "--quiet"]
    code, stdout, err, latency = signal_at(cmd, r"^drawing the figures", signal.SIGTERM,
                                           then=first.exists)
    line = _message(err, signal.SIGTERM, code, latency)
    assert "figures not written" in line
    missing = line.split("figures not written: ")[1].split(", ")
    assert missing and missing != ["none"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True and len(summary["crossings"]) == 2
    for c in range(2):
        folder = out / "crossings" / str(c) / "figures"
        drawn = set(os.listdir(folder)) if folder.exists() else set()
        assert not [f for f in drawn if f.startswith(".tmp")]
    # No drawing process outlives the command.
    left = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True).stdout
    assert left.strip() == ""
