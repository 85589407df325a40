"""Automatic switch structure and hp mesh refinement (issue 4)."""
import numpy as np
import pytest
import yaml

from transcription.config import load_config, parse_config
from core.mesh import OrbitGrid, PhaseMesh
from transcription.refine import RefinementSettings, refine
from transcription.run import solve
from transcription.structure import structure_from_switching
from .conftest import ROOT

AUTO_CONFIG = f"{ROOT}/configs/flat_earth_auto.yaml"


@pytest.fixture(scope="module")
def auto_run():
    cfg = load_config(AUTO_CONFIG)
    cfg.solver["print_level"] = 0
    return solve(cfg)


def test_auto_finds_the_two_arc_structure_and_the_same_orbit(auto_run, flat_run):
    s = auto_run.summary
    assert s["status"] == "optimal"
    assert [a["level"] for a in s["structure"]] == ["max", "min"]
    assert all("H_T" in a["switch_located_by"] for a in s["structure"])
    assert s["structure_detection"]["switched_agrees_with_switching_function"]
    assert s["structure_detection"]["rapid_switching"] == []
    assert abs(auto_run.solution.J - flat_run[0].solution.J) / flat_run[0].solution.J < 1e-8
    np.testing.assert_allclose(auto_run.solution.durations, flat_run[0].solution.durations,
                               rtol=1e-6)


def test_refinement_meets_its_tolerance_and_matches_a_fine_uniform_mesh(auto_run):
    s = auto_run.summary
    hist = s["mesh_history"]
    assert hist[-1]["converged"] and hist[-1]["max_error"] <= 1e-9
    assert [h["max_error"] for h in hist] == sorted([h["max_error"] for h in hist], reverse=True)
    cfg = load_config(f"{ROOT}/configs/flat_earth.yaml")
    cfg.solver["print_level"] = 0
    for ph in cfg.phases:
        ph.segments, ph.degree = 24, 12
    fine = solve(cfg)
    assert abs(auto_run.solution.J - fine.solution.J) / fine.solution.J < 1e-9
    assert hist[-1]["n_points"] < fine.solution.grid.n


def test_a_guess_leading_elsewhere_is_reported_as_found():
    """From M = 2 without the Mach box the run lands on another local minimum (a
    subsonic-dipping orbit with J = 1.7393); it is reported, not replaced by the paper's.

    Where a solve from so far away ends is chaotic in the round-off: from period 1.0 (the
    guess this test had) the code before issue 17 ended at the steady cruise (acceptable,
    J = 1.82998) once the guessed period moved by 1e-10, and the Hessian assembled node by
    node, equal to CasADi's to 5e-13 of its largest entry, did the same.  From period 1.5
    both codes reach J = 1.7393 for guesses 1e-10 apart; 1e-6 apart they do not."""
    data = yaml.safe_load(open(f"{ROOT}/configs/flat_earth.yaml"))
    data["bounds"] = {}
    data["guess"].update(mach=2.0, period=1.5)
    data["solver"]["print_level"] = 0
    res = solve(parse_config(data, "elsewhere.yaml"))
    s = res.summary
    assert s["status"] == "optimal" and s["active_bounds"] == []
    assert s["peak_altitude_mach"] < 3.0
    assert s["J"] == pytest.approx(1.7393075, abs=1e-6)
    assert s["arcs"] == ["max", "min"]


def _grid_and_ranges(period=2.0):
    g = OrbitGrid((PhaseMesh.uniform(40, 5),))
    d = np.array([period])
    return g, d, g.ranges(d)


def test_switches_are_roots_of_the_switching_function():
    g, d, r = _grid_and_ranges()
    H_T = np.cos(2 * np.pi * r / 2.0) - 0.3        # roots at known ranges
    T = np.where(H_T < 0, 5e4, 0.0)
    st = structure_from_switching(g, d, H_T, T, 0.0, 5e4)
    roots = np.sort([np.arccos(0.3) / np.pi, 2 - np.arccos(0.3) / np.pi])
    assert st.levels == ["max", "min"]
    np.testing.assert_allclose(sorted(s.range for s in st.switches), roots, atol=1e-10)
    assert st.durations.sum() == pytest.approx(2.0)
    assert st.switched_agrees


def test_short_arcs_are_merged_and_rapid_switching_is_reported():
    g, d, r = _grid_and_ranges()
    # A max arc of ~1 % of the period inside the coast (H_T > 0 for r > 1.6).
    H_T = np.cos(2 * np.pi * r / 2.0) - 0.3
    bump = np.abs(r - 1.8) < 0.01
    H_T[bump] = -0.1
    st = structure_from_switching(g, d, H_T, np.where(H_T < 0, 5e4, 0.0), 0.0, 5e4,
                                  min_arc_fraction=0.02)
    assert st.levels == ["max", "min"] and len(st.dropped_arcs) == 1
    # Many switches inside a tenth of the period: a possible singular arc.
    H_T = np.cos(2 * np.pi * r / 2.0) - 0.3
    window = (r > 1.7) & (r < 1.85)
    H_T[window] = 0.2 * np.sin(2 * np.pi * r[window] / 0.03)
    st = structure_from_switching(g, d, H_T, np.where(H_T < 0, 5e4, 0.0), 0.0, 5e4,
                                  min_arc_fraction=0.0)
    assert st.rapid_switching


def test_ph_update_raises_degree_then_splits():
    g = OrbitGrid((PhaseMesh.uniform(2, 5),))
    s = RefinementSettings(tolerance=1e-9, min_degree=3, max_degree=10)
    phases, changed = refine(g, [1e-12, 1e-7], s)
    assert changed
    # e/tol = 100 with N = 5: P = ceil(log 100 / log 5) = 3, so N -> 8; the good one stays.
    assert list(phases[0].degrees) == [5, 8]
    phases, _ = refine(g, [1e-2, 1e-12], s)
    # P = ceil(log 1e7 / log 5) = 11 -> 16 > 10: split into ceil(16/3) = 6 pieces of degree 3.
    assert list(phases[0].degrees) == [3] * 6 + [5]
    assert phases[0].fractions.sum() == pytest.approx(1.0)
    assert refine(g, [1e-12, 1e-12], s)[1] is False
