"""The indirect verifier on the flat-Earth optimum, and checks of its machinery."""
import json
import os

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from verify.cli import main as verify_main
from verify.compare import direct_vs_indirect
N_Y = 6     # y = (h_bar, M, gamma, lam_h, lam_M, lam_gamma) of the cruise
from verify.monodromy import jump_matrix, monodromy, symplectic_defect
from verify.riccati import candidates, riccati_rhs
from verify.shooting import shoot
from verify.sufficiency import period_sensitivity, verify_orbit
from .conftest import ROOT


def test_flat_optimum_closes_to_machine_precision(flat_verification):
    r = flat_verification.report
    assert r["converged"]
    assert r["closure"] <= 1e-12
    assert r["switch_residual"] <= 1e-12
    assert abs(r["H_minus_J"]) <= 1e-12
    assert r["conditions"]["first_order"]["H_variation"] <= 1e-11


# The verified flat optimum, pinned to what this code gives (closure 4e-13).  Two shooting
# routes (from the direct solution, and from the family's H = J crossing) agree on J to
# 4e-15 and on the period and switch to 9e-12 (dr_p/dH = 1432 amplifies the 1e-14 in H),
# so J is pinned to 1e-10 and the rest to 1e-9.
FLAT_J = 1.7570834181366455
FLAT_PERIOD = 2.1624112431202946
FLAT_SWITCH = 0.7246842935925027
FLAT_PEAK_MACH = 6.383079754553892


def test_flat_optimum_headline_numbers_are_pinned(flat_verification, flat_system):
    from families.continuation import member_look
    r = flat_verification.report
    assert r["J"] == pytest.approx(FLAT_J, rel=1e-10)
    assert r["H"] == pytest.approx(FLAT_J, rel=1e-10)
    assert r["period"] == pytest.approx(FLAT_PERIOD, rel=1e-9)
    assert r["switch_ranges"] == pytest.approx([FLAT_SWITCH], rel=1e-9)
    orbit = flat_verification.orbit
    M_peak = member_look(flat_system, orbit.y0, orbit.durations, orbit.level_values)[0]
    assert M_peak == pytest.approx(FLAT_PEAK_MACH, rel=1e-9)


def test_flat_direct_optimum_is_pinned_to_the_verified_one(flat_run):
    """The 8x8 direct solution against the verified orbit: J to 1e-10 (measured 9e-15), the
    period, switch and peak-altitude Mach to 1e-7 (measured 9e-9, 3e-9 and 7e-9)."""
    s = flat_run[0].summary
    assert s["J"] == pytest.approx(FLAT_J, rel=1e-10)
    assert s["period"] == pytest.approx(FLAT_PERIOD, rel=1e-7)
    assert s["phase_durations"][0] == pytest.approx(FLAT_SWITCH, rel=1e-7)
    assert s["peak_altitude_mach"] == pytest.approx(FLAT_PEAK_MACH, rel=1e-7)


def test_monodromy_invariants(flat_verification):
    r = flat_verification.report
    assert r["symplectic_defect"] <= 1e-10
    assert r["flow_eigenvector_defect"] <= 1e-9
    assert all(abs(complex(*z) - 1) < 1e-4 for z in r["unity_pair"])
    assert r["reciprocal_defect"] < 1e-8
    assert abs(r["d_period_d_H"]) > 1.0


def test_flat_optimum_is_locally_minimizing(flat_verification):
    r = flat_verification.report
    assert r["verdict"] == "locally_minimizing", r["reason"]
    assert all(c["pass"] for c in r["conditions"].values())
    # Eq. (47) and Eq. (51) are independent code paths for J_riri.
    for c in r["switch_curvature"]:
        assert c["J_riri"] == pytest.approx(c["J_riri_eq51"], rel=1e-10)
        assert c["J_riri"] > 0


def test_direct_and_indirect_agree(flat_run, flat_system, flat_shot, flat_verification):
    d = direct_vs_indirect(flat_system, flat_run[0].solution, flat_shot.orbit,
                           flat_verification.report["J"])
    # Measured on the 8x8 mesh: J 2e-14, period 1e-8, switches 4e-9, states 1e-8,
    # costates 1.3e-7 (see the closing note of issue 3); the bounds leave margin
    # for other BLAS builds but fail on a real regression.
    assert d["J"] < 1e-8
    assert d["period"] < 1e-5 and d["switch_ranges"] < 1e-5
    assert d["states"] < 1e-5
    assert d["costates"] < 1e-3


def _switched_flow(hs, orbit, y0, rp):
    """y(r_p) of the trajectory from y0 with switches found by H_T = 0 (events)."""
    T_hi = max(orbit.level_values)
    y, r, k = np.asarray(y0, float), 0.0, 0
    while r < rp - 1e-15:
        T = orbit.level_values[k % len(orbit.level_values)]
        fun = lambda t, z, T=T: hs.dy(z, T)
        ev = lambda t, z: hs.switching(z, T)
        ev.terminal = True
        ev.direction = 1.0 if T == T_hi else -1.0
        sol = solve_ivp(fun, (0.0, rp - r), y, method="DOP853", rtol=3e-14, atol=3e-14, events=ev)
        t_end = sol.t[-1]
        # Skip an event at the very start (we start on the switching surface).
        if sol.status == 1 and t_end < 1e-9:
            sol = solve_ivp(fun, (1e-9, rp - r), hs.dy(y, T) * 1e-9 + y, method="DOP853",
                            rtol=3e-14, atol=3e-14, events=ev)
            t_end = sol.t[-1]
        y = sol.y[:, -1]
        r += t_end
        k += 1
    return y


def test_monodromy_agrees_with_finite_differences_of_the_flow_map(flat_system, flat_shot):
    hs, orbit = flat_system, flat_shot.orbit
    mono = monodromy(hs, orbit)
    # Start half way along the first arc, so the perturbed switches are found by events.
    r_start = 0.5 * orbit.durations[0]
    from verify.flow import integrate_arc
    first = integrate_arc(hs, orbit.y0, orbit.level_values[0], r_start, variational=True)
    y_mid = first.y
    # Monodromy based at r_start: conjugate by the first half arc.
    Phi_mid = first.Phi @ mono.Phi @ np.linalg.inv(first.Phi)
    eps = 1e-6
    FD = np.zeros((N_Y, N_Y))
    shifted = type(orbit)(y_mid, np.array([orbit.durations[0] - r_start, orbit.durations[1],
                                           r_start]), np.array([orbit.level_values[0], orbit.level_values[1],
                                                                orbit.level_values[0]]), [])
    for i in range(N_Y):
        e = np.zeros(N_Y)
        e[i] = eps * max(1.0, abs(y_mid[i]))
        yp = _switched_flow(hs, shifted, y_mid + e, orbit.period)
        ym = _switched_flow(hs, shifted, y_mid - e, orbit.period)
        FD[:, i] = (yp - ym) / (2 * e[i])
    rel = np.max(np.abs(FD - Phi_mid)) / np.max(np.abs(Phi_mid))
    assert rel < 1e-6, rel


def test_jump_matrix_maps_flow_vectors_and_is_symplectic(flat_system, flat_shot):
    hs, orbit = flat_system, flat_shot.orbit
    mono = monodromy(hs, orbit)
    y_sw = mono.y_starts[1]
    S = jump_matrix(hs, y_sw, orbit.level_values[0], orbit.level_values[1])
    np.testing.assert_allclose(S @ hs.dy(y_sw, orbit.level_values[0]), hs.dy(y_sw, orbit.level_values[1]),
                               rtol=0, atol=1e-12)
    assert symplectic_defect(S, hs.K) < 1e-11


def test_period_sensitivity_matches_neighbouring_orbits(flat_system, flat_shot):
    hs, orbit = flat_system, flat_shot.orbit
    dH = 2e-6
    up = shoot(hs, orbit.y0, orbit.durations, orbit.level_values, H_target=orbit.H + dH)
    down = shoot(hs, orbit.y0, orbit.durations, orbit.level_values, H_target=orbit.H - dH)
    assert up.success and down.success
    fd = (up.orbit.period - down.orbit.period) / (2 * dH)
    assert period_sensitivity(flat_shot) == pytest.approx(fd, rel=1e-4)


def test_riccati_P_solves_the_riccati_equation_along_the_orbit(flat_system, flat_shot,
                                                                 flat_verification):
    hs, orbit = flat_system, flat_shot.orbit
    r, Phis, arcs, _ = flat_verification.transition
    cand = [c for c in flat_verification.riccati if c.real and c.symmetric and c.bounded][0]
    n = 3
    P = np.array([(F[n:, :n] + F[n:, n:] @ cand.P0) @ np.linalg.inv(F[:n, :n] + F[:n, n:] @ cand.P0)
                  for F in Phis])
    # Symmetric all along, and P' = -PA - A^T P - PBP + C by central differences inside arc 0.
    assert max(np.max(np.abs(p - p.T)) / np.max(np.abs(p)) for p in P) < 1e-8
    idx = np.nonzero(arcs == 0)[0][5:-5:20]
    from verify.flow import integrate_arc
    for i in idx:
        h = r[i + 1] - r[i]
        dP = (P[i + 1] - P[i - 1]) / (2 * h)
        y_i = integrate_arc(hs, orbit.y0, orbit.level_values[0], r[i]).y if r[i] > 0 else orbit.y0
        rhs = riccati_rhs(P[i], np.asarray(hs.jac(y_i, orbit.level_values[0])))
        assert np.max(np.abs(dP - rhs)) / np.max(np.abs(rhs)) < 1e-3


def test_periodic_riccati_matches_scipy_care_for_constant_coefficients():
    rng = np.random.default_rng(3)
    n = 3
    A = rng.normal(size=(n, n))
    G = rng.normal(size=(n, 2))
    B = G @ G.T
    Cq = np.diag([1.0, 2.0, 0.5])
    Hm = np.block([[A, B], [Cq, -A.T]])
    Phi = sla.expm(Hm * 0.7)
    ev = np.linalg.eigvals(Phi)
    cands = candidates(Phi, ev)
    stable = [c for c in cands if c.P0 is not None and all(abs(z) < 1 for z in c.chosen)]
    assert len(stable) == 1
    X = sla.solve_continuous_are(A, G, Cq, np.eye(2))
    # delta lam = P delta x with P' = -PA - A^T P - PBP + C: the stable subspace gives P = -X.
    np.testing.assert_allclose(stable[0].P0, -X, rtol=1e-9, atol=1e-10)
    assert np.max(np.abs(riccati_rhs(stable[0].P0, Hm))) < 1e-9


@pytest.mark.slow
def test_non_optimal_orbit_of_the_family_is_not_called_minimizing(flat_system, flat_shot):
    """An orbit of the same family with H != J fails transversality."""
    hs, orbit = flat_system, flat_shot.orbit
    other = shoot(hs, orbit.y0, orbit.durations, orbit.level_values, orbit.levels,
                  H_target=orbit.H + 5e-4)
    assert other.success
    ver = verify_orbit(hs, other)
    assert ver.report["verdict"] == "not_minimizing"
    assert "transversality" in ver.report["reason"]


def test_verify_command_on_the_flat_solution(flat_run, tmp_path, capsys):
    out = tmp_path / "v.json"
    assert verify_main([flat_run[1], "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "verdict: locally_minimizing" in text
    rep = json.loads(out.read_text())
    for key in ("converged", "closure", "switch_residual", "H_minus_J", "symplectic_defect",
                "flow_eigenvector_defect", "eigenvalues", "conditions", "switch_curvature",
                "verdict", "J", "period", "switch_ranges", "direct_vs_indirect"):
        assert key in rep
    assert set(rep["conditions"]) == {"first_order", "legendre_clebsch", "riccati",
                                      "eigenvalues_off_unit_circle", "eigenvalues_distinct",
                                      "switch_curvature"}
    assert all("pass" in v for v in rep["conditions"].values())
    assert len(rep["eigenvalues"]) == 6 and all(len(z) == 2 for z in rep["eigenvalues"])


def _bad_verify(path, capsys):
    code = verify_main([str(path)])
    err = capsys.readouterr().err.strip()
    return code, err


def test_verify_rejects_bad_files(flat_run, tmp_path, capsys):
    good = open(flat_run[1], "rb").read()
    missing = tmp_path / "missing.npz"
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good[: len(good) // 2])
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.arange(4))
    text = tmp_path / "text.npz"
    text.write_text("not a solution")
    with np.load(flat_run[1], allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    data["format_version"] = np.array(99)
    other_version = tmp_path / "v99.npz"
    np.savez(other_version, **data)
    for path, word in [(missing, "no such file"), (truncated, "not a readable"),
                       (foreign, "format"), (text, "not a readable"),
                       (other_version, "format_version")]:
        code, err = _bad_verify(path, capsys)
        assert code == 2, path
        assert len(err.splitlines()) == 1 and str(path) in err and word in err, err


@pytest.mark.slow
def test_perturbed_input_is_reported_not_rubber_stamped(flat_run, tmp_path, capsys):
    """Costates flipped in sign.  Shooting either fails cleanly (exit 1), or converges to an
    extremal and verifies that orbit: here it finds the true optimum again, and the report
    says the verified orbit is not the stored one (the costates differ by 2 relative)."""
    from core.solution import load_solution, save_solution
    sol = load_solution(flat_run[1])
    sol.lam = -sol.lam
    path = tmp_path / "flipped.npz"
    save_solution(sol, str(path))
    code = verify_main([str(path), "--json", str(tmp_path / "v.json")])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    rep = json.loads((tmp_path / "v.json").read_text())
    assert code in (0, 1)
    if code == 1:
        assert rep["converged"] is False and rep["verdict"] == "inconclusive"
        assert "did not converge" in captured.err and "did not converge" in rep["reason"]
    else:
        assert rep["converged"] is True
        assert rep["direct_vs_indirect"]["costates"] > 1.0
        assert any("not the stored one" in w for w in rep["warnings"])
        assert "WARNING" in captured.out
        # Whatever extremal it converged to, the verdict is about that orbit, and an
        # orbit called minimizing must be the optimum itself.
        assert rep["verdict"] in ("locally_minimizing", "not_minimizing", "inconclusive")
        if rep["verdict"] == "locally_minimizing":
            assert abs(rep["J"] - flat_run[0].solution.J) / rep["J"] < 1e-10
        else:
            assert rep["reason"]


def test_fixed_period_solution_is_verified_at_its_period(tmp_path, capsys):
    from transcription.config import load_config
    from transcription.run import solve
    from core.solution import save_solution
    from .conftest import ROOT
    cfg = load_config(f"{ROOT}/configs/spherical_direct.yaml")
    cfg.solver["print_level"] = 0
    res = solve(cfg)
    assert res.summary["status"] == "optimal" and res.summary["period_fixed"]
    assert res.summary["active_bounds"] == [] and not res.summary["degenerate_period"]
    path = tmp_path / "solution.npz"
    save_solution(res.solution, str(path))
    assert verify_main([str(path)]) == 0
    capsys.readouterr()
    rep = json.loads((tmp_path / "verification.json").read_text())
    assert rep["period_mode"] == "fixed"
    assert abs(rep["period"] - 1.2) < 1e-13
    assert rep["closure"] < 1e-11
    # H != J is allowed here, and the fixed-period reduced Hessian is positive definite.
    assert abs(rep["H_minus_J"]) > 1e-3
    assert rep["direct_second_variation"]["positive"]


def test_multiple_shooting_reproduces_the_flat_optimum(flat_run, tmp_path, capsys):
    assert verify_main([flat_run[1], "--nodes", "4", "--json", str(tmp_path / "v.json")]) == 0
    capsys.readouterr()
    rep = json.loads((tmp_path / "v.json").read_text())
    assert "multiple shooting" in rep["message"]
    assert rep["verdict"] == "locally_minimizing"
    assert rep["closure"] <= 1e-12 and abs(rep["H_minus_J"]) <= 1e-12
    assert abs(rep["J"] - flat_run[0].solution.J) / rep["J"] < 1e-8


@pytest.mark.slow
def test_unstable_subsonic_orbit_is_closed_by_multiple_shooting(tmp_path, capsys):
    """The cheaper M ~ 2 orbit of the 2-arc NLP (no Mach box) has monodromy eigenvalues
    ~1e8: one pass per arc cannot close it, nodes inside the arcs can.  Closed, it
    violates the switching law near r = 0, so it is not an extremal of the problem."""
    import yaml
    from transcription.config import load_config, parse_config
    from transcription.run import solve
    from core.solution import save_solution
    from .conftest import FLAT_CONFIG
    data = yaml.safe_load(open(FLAT_CONFIG))
    data["bounds"] = {}
    data["solver"]["print_level"] = 0
    # Where a solve from a plain guess this far away ends is chaotic in the round-off (see
    # test_a_guess_leading_elsewhere_is_reported_as_found): the orbit is reached from
    # period 1.5 on the default mesh, then refined to 1e-10 from it (32 iterations).
    data["guess"].update(mach=2.0, period=1.5)
    first = solve(parse_config(data, str(tmp_path / "first.yaml")))
    assert first.summary["J"] == pytest.approx(1.7393075, abs=1e-6)
    save_solution(first.solution, str(tmp_path / "first.npz"))
    data["guess"] = {"from": "first.npz"}
    data["mesh"] = {"segments": 8, "degree": 8, "tolerance": 1e-10, "max_degree": 14}
    cfg_path = tmp_path / "sub.yaml"
    cfg_path.write_text(yaml.safe_dump(data))
    res = solve(load_config(str(cfg_path)))
    assert res.summary["status"] == "optimal" and res.summary["J"] == pytest.approx(1.7393075, abs=1e-6)
    path = tmp_path / "solution.npz"
    save_solution(res.solution, str(path))
    assert verify_main([str(path)]) == 0
    capsys.readouterr()
    rep = json.loads((tmp_path / "verification.json").read_text())
    assert "multiple shooting" in rep["message"]
    assert rep["closure"] < 1e-11
    assert max(abs(complex(*z)) for z in rep["eigenvalues"]) > 1e7
    assert rep["symplectic_defect_relative"] < 1e-10
    assert rep["conditions"]["first_order"]["switching_law_holds"] is False
    assert rep["verdict"] == "not_minimizing"


@pytest.mark.parametrize("gap", [0.5, 1e-9])
def test_invariant_subspace_is_invariant_with_separated_and_clustered_eigenvalues(gap):
    """Eigenvectors where they determine the span; the ordered Schur form where two chosen
    eigenvalues nearly coincide (gap 1e-9: single eigenvectors are then ill-determined)."""
    from verify.riccati import invariant_subspace
    rng = np.random.default_rng(3)
    J = np.diag([2.0, 2.0 + gap, 0.5, -3.0, 0.1, 0.7])
    J[0, 1] = 1.0                                      # nearly a Jordan block when gap -> 0
    S = rng.standard_normal((6, 6))
    Phi = S @ J @ np.linalg.inv(S)
    chosen = np.linalg.eigvals(Phi)
    chosen = chosen[np.argsort(np.abs(chosen - 2.0))][:2]
    Q = invariant_subspace(Phi, chosen)
    assert Q.shape == (6, 2)
    np.testing.assert_allclose(Q.T @ Q, np.eye(2), atol=1e-14)
    # invariance: Phi Q stays in span(Q), to round-off of |Phi| ~ cond(S)
    residual = np.linalg.norm(Phi @ Q - Q @ (Q.T @ Phi @ Q)) / np.linalg.norm(Phi)
    assert residual < 1e-12


def test_ctrl_c_after_the_orbit_is_closed_keeps_it(flat_run, tmp_path, capsys, monkeypatch):
    """Ctrl-C during the tests (raised where the handler raises it, at a safe point inside
    them): the closed orbit is written without a verdict beyond inconclusive, exit 130."""
    import verify.api as api

    def interrupted(*args, **kw):
        raise KeyboardInterrupt
    monkeypatch.setattr(api, "verify_orbit", interrupted)
    out = tmp_path / "v.json"
    assert verify_main([flat_run[1], "--json", str(out)]) == 130
    rep = json.loads(out.read_text())
    assert rep["interrupted"] and rep["converged"] and rep["verdict"] == "inconclusive"
    assert rep["J"] == pytest.approx(flat_run[0].summary["J"], rel=1e-12)
    assert "interrupted after the orbit was closed" in capsys.readouterr().err


@pytest.fixture(scope="module")
def mach_capped():
    """The flat optimum pressed against M <= 6 (its free peak is M = 6.38): verify's direct
    route, with re-solves of the stored orbit."""
    import yaml
    from transcription import optimize
    from transcription.config import parse_config
    data = yaml.safe_load(open(os.path.join(ROOT, "configs", "flat_earth.yaml")))
    data["bounds"]["M"] = [4.0, 6.0]
    data["solver"]["print_level"] = 0
    res = optimize(parse_config(data, "mach_capped", os.path.join(ROOT, "configs")))
    assert res.summary["status"] == "optimal" and "M upper" in res.summary["active_bounds"]
    return res.solution


def test_a_re_solve_that_fails_from_a_cold_barrier_starts_again_from_the_stored_orbit(mach_capped):
    """With 15 iterations allowed, the cold re-solve (23 needed) fails and the one from the
    stored point with a small barrier (11 needed) comes back to it: the reduced Hessian is
    that of the stored orbit (a sweep point against M = 10 ended in an IndexError when its
    cold re-solve went to steady cruise)."""
    import dataclasses
    from verify import verify_solution
    sol = dataclasses.replace(mach_capped, record=dataclasses.replace(
        mach_capped.record, solver=dict(mach_capped.record.solver, max_iter=15)))
    rep = verify_solution(sol).report
    starts = [r["starts"] for r in rep["first_order"]["resolves"]]
    assert all(s.startswith("cold: max_iterations") and "; warm: optimal" in s for s in starts), starts
    assert all(r["status"] == "optimal" for r in rep["first_order"]["resolves"])
    assert abs(rep["first_order"]["resolves"][0]["J"] - sol.J) <= 1e-12 * sol.J
    assert rep["direct_second_variation"]["positive"] and rep.verdict == "inconclusive"


def test_a_re_solve_that_does_not_come_back_to_the_stored_orbit_gives_no_curvature(mach_capped):
    """A stored J that is not its orbit's (an edited file): no re-solve returns to it, so the
    direct second variation says nothing and the verdict names the failed re-solves."""
    import dataclasses
    from verify import verify_solution
    rep = verify_solution(dataclasses.replace(mach_capped, J=mach_capped.J * 1.01)).report
    assert [r["status"] for r in rep["first_order"]["resolves"]] == ["another_orbit"] * 2
    sv = rep["direct_second_variation"]
    assert not sv["positive"] and not sv["negative"]
    assert rep.verdict == "inconclusive"
    assert rep.reason.startswith("the direct re-solve did not converge: another_orbit on")
