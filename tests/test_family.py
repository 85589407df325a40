"""Families of periodic extremals, H = J crossings, the spherical Earth (issue 5)."""
import csv
import json
import os

import numpy as np
import pytest
import yaml

from families.cli import main as family_main
from families.config import load_family_config
from families.run import run_family
from families.store import write_family
from verify.cli import main as verify_main
from .conftest import ROOT


def family_config(tmp_path, name, **data):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(dict(name=name, **data)))
    return load_family_config(str(path))


@pytest.fixture(scope="module")
def flat_family(flat_run, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("flat_family")
    cfg = family_config(tmp, "flat_small", start={"solution": flat_run[1]},
                        continuation={"direction": "decreasing_mach", "step": 0.05, "max_step": 0.2,
                                      "members": 45},
                        limits={"mach": [2.0, 9.0]}, integrator="dop853")
    run = run_family(cfg, log=lambda *a: None)
    return cfg, run, write_family(run, cfg, str(tmp / "out")), tmp / "out"


@pytest.fixture(scope="module")
def spherical_family(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sph_family")
    cfg = family_config(tmp, "sph_small", start={"config": f"{ROOT}/configs/spherical_direct.yaml",
                                                 "fix": "period"},
                        continuation={"direction": "decreasing_mach", "step": 0.05, "max_step": 0.2,
                                      "members": 45},
                        limits={"mach": [1.5, 12.0]}, integrator="dop853")
    run = run_family(cfg, log=lambda *a: None)
    return cfg, run, write_family(run, cfg, str(tmp / "out")), tmp / "out"


@pytest.mark.slow
def test_flat_family_passes_the_fold_near_mach_2_5(flat_family):
    _, run, summary, _ = flat_family
    assert any(2.4 < m < 2.6 for m in summary["folds"]), summary["folds"]
    M = [m.label for m in run.members]
    assert min(M) < 2.55 and M[0] > 3.0   # came back up in Mach after the fold


@pytest.mark.slow
def test_flat_crossings_include_the_direct_optimum(flat_family, flat_run):
    _, run, summary, _ = flat_family
    J_direct = flat_run[0].solution.J
    best = min(summary["crossings"], key=lambda c: abs(c["peak_altitude_mach"] - 6.38))
    assert summary["label"] == "peak_altitude_mach"
    assert abs(best["J"] - J_direct) / J_direct < 1e-8
    assert best["verdict"] == "locally_minimizing"
    others = [c for c in summary["crossings"] if c is not best]
    assert others, "the crossing near the cusp is reported too"
    near_cusp = others[0]
    # Measured: M = 2.5259, not_minimizing (descent direction of the direct second variation;
    # its non-unity eigenvalues include a pair on the unit circle).  Pinned like the optimum
    # (test_verify.py): J to 1e-10, the rest to 1e-9.
    assert best["peak_altitude_mach"] == pytest.approx(6.383079754553892, rel=1e-9)
    assert best["period"] == pytest.approx(2.1624112431398625, rel=1e-9)
    assert near_cusp["peak_altitude_mach"] == pytest.approx(2.5258985289309006, rel=1e-9)
    assert near_cusp["J"] == pytest.approx(1.7579612612114897, rel=1e-10)
    assert near_cusp["period"] == pytest.approx(0.8743679577284602, rel=1e-9)
    assert near_cusp["switch_ranges"] == pytest.approx([0.29284700895679333], rel=1e-9)
    assert near_cusp["verdict"] == "not_minimizing"
    assert any(abs(abs(complex(*z)) - 1) < 1e-6 and abs(complex(*z) - 1) > 1e-3
               for z in near_cusp["eigenvalues"])


@pytest.mark.slow
def test_every_member_closes_and_conserves_H(flat_family, spherical_family):
    for _, run, summary, _ in (flat_family, spherical_family):
        assert summary["max_closure"] <= 1e-11
        assert summary["max_H_variation"] <= 1e-10
        assert summary["min_H_uu"] > 0          # Legendre-Clebsch along the family
        for b in summary["branches"]:
            assert b["cos_angle_tangent_vs_y_H"] > 1 - 1e-8    # first step along y_H


@pytest.mark.slow
def test_spherical_family_crossings_and_verdicts(spherical_family):
    _, run, summary, _ = spherical_family
    cross = sorted(summary["crossings"], key=lambda c: c["peak_altitude_mach"])
    # The paper: H = J at M = 2.58 and 3.77.  Measured here: 2.5768 and 3.7991.
    low = [c for c in cross if 2.5 < c["peak_altitude_mach"] < 2.65]
    high = [c for c in cross if 3.7 < c["peak_altitude_mach"] < 3.85]
    assert len(low) == 1 and len(high) == 1, [c["peak_altitude_mach"] for c in cross]
    low, high = low[0], high[0]
    # Pinned to this code's verified values (the paper's are 2.58 and 3.77): J to 1e-10,
    # the peak-altitude Mach, period and switch to 1e-9.
    assert low["peak_altitude_mach"] == pytest.approx(2.5767475441802943, rel=1e-9)
    assert high["peak_altitude_mach"] == pytest.approx(3.7991315645915726, rel=1e-9)
    assert low["J"] == pytest.approx(1.7460494909155226, rel=1e-10)
    assert high["J"] == pytest.approx(1.7487434073025054, rel=1e-10)
    assert low["period"] == pytest.approx(1.0138456284393436, rel=1e-9)
    assert high["period"] == pytest.approx(1.6703595339150867, rel=1e-9)
    assert low["switch_ranges"] == pytest.approx([0.3379783239926785], rel=1e-9)
    assert high["switch_ranges"] == pytest.approx([0.562011905726527], rel=1e-9)
    # M ~ 3.8: two non-unity eigenvalues on the unit circle.
    on_circle = [z for z in high["eigenvalues"]
                 if abs(abs(complex(*z)) - 1) < 1e-6 and abs(complex(*z) - 1) > 1e-3]
    assert len(on_circle) == 2
    # M ~ 2.58: all off the circle, but P(r) unbounded for every candidate; not minimizing.
    assert all(abs(abs(complex(*z)) - 1) > 1e-3 for z in low["eigenvalues"]
               if abs(complex(*z) - 1) > 1e-3)
    assert low["riccati_bounded"] is False
    assert low["verdict"] == "not_minimizing" and high["verdict"] == "not_minimizing"
    # Saving against steady cruise at the same minimum specific energy: paper 4.5 %,
    # measured 4.16 %.
    assert low["saving_percent"] == pytest.approx(4.1615, abs=1e-3)


@pytest.mark.slow
def test_family_files_and_crossing_solutions_verify(flat_family, capsys):
    cfg, run, summary, out = flat_family
    for f in ("family.npz", "family.csv", "summary.json"):
        assert (out / f).exists()
    s = json.loads((out / "summary.json").read_text())
    for key in ("members", "crossings", "folds", "unit_circle_events"):
        assert key in s
    assert run.to_dict()["members"] == s["members"]      # the API's FamilyResult says the same
    for c in s["crossings"]:
        for key in ("peak_altitude_mach", "J", "H", "period", "saving_percent", "verdict"):
            assert key in c
    rows = list(csv.DictReader(open(out / "family.csv")))
    assert len(rows) == s["members"] == len(run.members)
    with np.load(out / "family.npz", allow_pickle=False) as z:
        assert z["J"].shape == (s["members"],) and int(z["format_version"]) == 2
    sol = out / "crossings" / "0" / "solution.npz"
    assert verify_main([str(sol), "--json", str(out / "v.json")]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("data,key", [
    ({"start": {"solution": "x.npz"}, "colour": 1}, "colour"),
    ({"start": {}}, "start"),
    ({"start": {"solution": "x.npz"}, "continuation": {"direction": "up"}}, "continuation.direction"),
    ({"start": {"solution": "x.npz"}, "continuation": {"step": -1}}, "continuation.step"),
    ({"start": {"solution": "x.npz", "fix": "H"}}, "start.H"),
    ({"start": {"solution": "x.npz"}, "integrator": "euler"}, "integrator"),
    ({"start": {"solution": "missing.npz"}}, "start.solution"),
])
def test_family_bad_input(tmp_path, capsys, data, key):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert family_main([str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and key in err, err


@pytest.mark.slow
def test_family_figures_are_drawn_from_the_stored_files(flat_family, spherical_family, tmp_path):
    from families.figures import family_figures
    for (_, _, _, out), expected in ((flat_family, {"family.png", "fig1_family.png",
                                                    "fig2_crossing.png", "h_minus_j.png"}),
                                     (spherical_family, {"family.png", "fig7_family.png", "h_minus_j.png",
                                                         "fig8_periodic_vs_steady.png"})):
        d = tmp_path / out.name / "figs"
        paths = family_figures(str(out / "family.npz"), str(out / "summary.json"), str(d))
        assert {os.path.basename(p) for p in paths} == expected
        assert all(os.path.getsize(p) > 10000 for p in paths)


@pytest.mark.slow
def test_two_period_family_branches_off_at_period_doubling(flat_family, tmp_path):
    """Where a pair of eigenvalues passes through -1 the doubled orbit's Jacobian has a
    two-dimensional null space; the new branch is asymmetric and costs more than the
    single-period orbits (the paper: 'inferior to the present single-period family')."""
    _, run, summary, out = flat_family
    assert any("period doubling" in e["detail"] for e in summary["unit_circle_events"])
    logs = []
    cfg = family_config(tmp_path, "p2", start={"period_doubling": str(out / "family.npz"),
                                               "epsilon": 0.01},
                        continuation={"step": 0.05, "members": 6}, integrator="dop853")
    p2 = run_family(cfg, log=logs.append)
    line = [l for l in logs if l.startswith("period doubling")][0]
    # The bisection ends where the pair meets at -1 (on one side it is a real pair, on the
    # other a conjugate pair on the unit circle): |mu + 1| ~ sqrt of the bisection width.
    mu = complex(line.split("eigenvalue ")[1].replace(" ", ""))
    assert abs(mu + 1) < 1e-5, line
    ms = p2.members
    assert all(len(m.durations) == 4 for m in ms)
    from families.bifurcation import asymmetry
    assert all(asymmetry(m.durations) > 1e-3 for m in ms)
    assert max(m.closure for m in ms) <= 1e-11
    # More expensive than the lower (optimal) single-period branch at the same Mach.
    lower = [m for m in run.members if m.H < m.J]
    J_lower = max(m.J for m in lower)
    assert all(m.J > J_lower for m in ms)
