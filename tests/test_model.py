"""The physics: equations of motion, steady cruise, parameters."""
import numpy as np
import pytest

from problems.cruise import CruiseModel, VehicleParameters, flat_steady_cost, steady_cruise
from problems.cruise_steady import q_star_altitude, steady_cruise_at_energy, steady_point


def test_dynamics_match_equations_17_to_19_at_a_point():
    # An independent numpy evaluation of Eqs. (17)-(19) and (23)-(27) as a test oracle.
    p = VehicleParameters()
    h, M, g_, C_L, T = 0.2, 6.5, 0.07, 0.16, 3.0e4
    rho = p.rho0 * np.exp(-p.beta * p.F * h)
    q = 0.5 * rho * (M * p.a) ** 2
    lift, drag = C_L * q * p.S, (p.C_D0 + p.K * C_L**2) * q * p.S
    cg = np.cos(g_)
    expected = np.array([
        np.tan(g_),
        p.g * p.F * (T - drag - p.W * np.sin(g_)) / (M * p.a**2 * p.W * cg),
        p.g * p.F * (lift - p.W * cg) / (M**2 * p.a**2 * p.W * cg),
    ])
    flat = CruiseModel(p, "flat")
    sph = CruiseModel(p, "spherical")
    x = [h, M, g_]
    np.testing.assert_allclose(np.array(flat.dynamics(x, C_L, T)).ravel(), expected, rtol=1e-14)
    expected[2] += 1.0 / (p.R0 / p.F + h)
    np.testing.assert_allclose(np.array(sph.dynamics(x, C_L, T)).ravel(), expected, rtol=1e-14)
    assert float(flat.running_cost(x, C_L, T)) == pytest.approx(p.nu * T / (p.a * cg), rel=1e-15)


def test_flat_steady_cruise_is_the_q_star_line():
    m = CruiseModel()
    p = m.params
    # The paper: J_ss = 1.83 lb/ft and C_L = 0.158.
    assert flat_steady_cost(m) == pytest.approx(1.83, abs=5e-3)
    for M in (3.0, 6.36, 9.0):
        ss = steady_cruise(m, M)
        assert ss.h_bar == pytest.approx(q_star_altitude(m, M), abs=1e-12)
        assert ss.J == pytest.approx(flat_steady_cost(m), rel=1e-13)
        assert ss.C_L == pytest.approx(np.sqrt(p.C_D0 / p.K), rel=1e-12)
        f = np.array(m.dynamics([ss.h_bar, M, 0.0], ss.C_L, ss.T)).ravel()
        assert np.max(np.abs(f)) < 1e-12


def test_spherical_steady_cruise_minimizes_over_altitude():
    m = CruiseModel(earth="spherical")
    for M in (2.58, 3.77, 8.0):
        ss = steady_cruise(m, M)
        f = np.array(m.dynamics([ss.h_bar, M, 0.0], ss.C_L, ss.T)).ravel()
        assert np.max(np.abs(f)) < 1e-12
        for dh in (-1e-3, 1e-3):
            assert steady_point(m, ss.h_bar + dh, M).J > ss.J
        # Centrifugal relief lowers the cost below the flat value.
        assert ss.J < flat_steady_cost(CruiseModel())


def test_steady_cruise_at_energy_is_on_the_energy_level_and_optimal():
    m = CruiseModel(earth="spherical")
    E = steady_cruise(m, 3.0).energy_bar
    ss = steady_cruise_at_energy(m, E)
    assert ss.energy_bar == pytest.approx(E, rel=1e-12)
    c = m.params.a**2 / (2 * m.params.g * m.params.F)
    for dM in (-0.05, 0.05):
        M = ss.M + dM
        assert steady_point(m, E - c * M**2, M).J > ss.J


@pytest.mark.parametrize("name,value", [("W", -1.0), ("S", 0.0), ("T_min", -5.0), ("a", float("nan")),
                                        ("K", "big")])
def test_parameters_reject_bad_values(name, value):
    with pytest.raises(ValueError, match=name):
        VehicleParameters(**{name: value})


def test_unknown_earth_rejected():
    with pytest.raises(ValueError, match="earth"):
        CruiseModel(earth="oblate")


def test_switching_function_and_legendre_clebsch_come_from_H():
    m = CruiseModel()
    p = m.params
    x, lam = [0.15, 6.0, 0.05], [-6.0, -2.5, -4.0]
    H_T = float(m.switching_function(x, 0.16, lam))
    expected = p.nu / (p.a * np.cos(0.05)) + lam[1] * p.g * p.F / (6.0 * p.a**2 * p.W * np.cos(0.05))
    assert H_T == pytest.approx(expected, rel=1e-13)
    # H_CLCL > 0 exactly when lam_M < 0 (cos gamma > 0).
    assert float(m.legendre_clebsch(x, 0.16, lam, 0.0)) > 0
    assert float(m.legendre_clebsch(x, 0.16, [-6.0, 2.5, -4.0], 0.0)) < 0
