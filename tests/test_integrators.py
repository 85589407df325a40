"""The DOP853 paths against each other and against exact solutions.

The compiled stepper (verify/compiled.py), the one-call-per-step stepper (verify/dop853.py)
and SciPy's solve_ivp run the same method with the same step control, so they must take the
same steps and agree to round-off; against an exact solution the error is measured in units
of the requested tolerance.
"""
from __future__ import annotations

import os

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from verify.compiled import compiled_stepper, compiler
from verify.dop853 import Dop853

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler on the PATH")


def _oscillator(omega: float) -> ca.Function:
    """z = (x, v, c): x'' = -(T omega)^2 x, c' = x^2 (a cost-like quadrature), r in [0, L]."""
    z, T = ca.SX.sym("z", 3), ca.SX.sym("T")
    w = T * omega
    return ca.Function("osc", [z, T], [ca.vertcat(z[1], -w ** 2 * z[0], z[0] ** 2)])


def _exact(omega, T, L):
    w = T * omega
    return np.array([np.cos(w * L), -w * np.sin(w * L), L / 2 + np.sin(2 * w * L) / (4 * w)])


@needs_cc
def test_compiled_error_against_the_exact_oscillator_is_within_the_tolerance(tmp_path, monkeypatch):
    monkeypatch.setenv("PERIODIC_OC_CACHE", str(tmp_path))
    fun = _oscillator(3.0)
    stepper = compiled_stepper(fun, 3)
    assert stepper is not None and type(stepper).__name__ == "CompiledDop853"
    for tol in (1e-8, 1e-10, 1e-12):
        y, nfev, _ = stepper.integrate(np.array([1.0, 0.0, 0.0]), 1.0, 2 * np.pi, tol, tol)
        err = np.abs(y - _exact(3.0, 1.0, 2 * np.pi)) / (tol * (1 + np.abs(_exact(3.0, 1.0, 2 * np.pi))))
        # three periods: the local error per step is held below tol, and a global error of a
        # few tens of tolerances over ~100 steps is what an error-per-step control gives
        assert err.max() < 50, (tol, err)
        assert nfev > 0


@needs_cc
def test_the_three_dop853_paths_take_the_same_steps_on_the_flat_orbit(flat_system, flat_shot, tmp_path,
                                                                       monkeypatch):
    monkeypatch.setenv("PERIODIC_OC_CACHE", str(tmp_path))
    hs, orbit = flat_system, flat_shot.orbit
    n = hs.n_y
    T, L = orbit.level_values[0], orbit.durations[0]
    z0 = np.concatenate([orbit.y0, np.eye(n).ravel(order="F"), [0.0], np.zeros(n)])
    fun = hs.variational_with_cost
    tol = 3e-14
    ref = solve_ivp(lambda r, z: np.asarray(fun(z, T)).ravel(), (0, L), z0, method="DOP853",
                    rtol=tol, atol=tol, dense_output=True)
    per_step = Dop853(fun, z0.size, kind=ca.MX)
    compiled = compiled_stepper(fun, z0.size)
    r = np.linspace(0, L, 23)
    for stepper in (per_step, compiled):
        z, nfev, dense = stepper.integrate(z0, T, L, tol, tol, dense=True)
        assert nfev == ref.nfev                      # the same step control, step for step
        # the step sizes only to ~1e-6: the conservative first step's error estimate is at
        # round-off (1e-7 of the tolerance), and the next step size is its 8th root; the last
        # step is clipped to end at L, so it carries the sum of the others' differences and
        # is checked through that end instead
        ref_h = np.diff(ref.sol.ts)
        np.testing.assert_allclose(dense.h[:-1], ref_h[:-1], rtol=2e-5, atol=0)
        assert abs(dense.t_old[-1] + dense.h[-1] - L) <= 1e-14 * L
        scale = 1 + np.abs(ref.y[:, -1])
        # same steps, operations in another order: agreement to round-off of the entries
        # (|Phi| reaches 1e2; 46 steps; measured 2.1e-14; a 1 % change of the step-size
        # safety factor alone moves the dense output by 1.1e-13)
        assert np.max(np.abs(z - ref.y[:, -1]) / scale) < 6e-14
        assert np.max(np.abs(dense(r) - ref.sol(r)) / scale[:, None]) < 6e-14


@needs_cc
def test_the_library_is_compiled_once_per_right_hand_side(tmp_path, monkeypatch):
    monkeypatch.setenv("PERIODIC_OC_CACHE", str(tmp_path))
    compiled_stepper(_oscillator(3.0), 3)
    libs = sorted(p for p in os.listdir(tmp_path) if p.endswith(".so"))
    assert len(libs) == 1
    stamp = os.stat(tmp_path / libs[0]).st_mtime_ns
    again = compiled_stepper(_oscillator(3.0), 3)     # an equal function, rebuilt: a cache hit
    assert os.stat(tmp_path / libs[0]).st_mtime_ns == stamp
    assert sorted(p for p in os.listdir(tmp_path) if p.endswith(".so")) == libs
    y = again.integrate(np.array([1.0, 0.0, 0.0]), 1.0, 1.0, 1e-12, 1e-12)[0]
    np.testing.assert_allclose(y, _exact(3.0, 1.0, 1.0), rtol=0, atol=1e-10)
    compiled_stepper(_oscillator(4.0), 3)              # another number in the physics: another library
    assert len([p for p in os.listdir(tmp_path) if p.endswith(".so")]) == 2
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".tmp-")]


def test_without_compilation_the_python_stepper_gives_the_same_orbit(monkeypatch, flat_system, flat_shot):
    from verify.flow import integrate_arc
    from verify.hamiltonian import HamiltonianSystem

    monkeypatch.setenv("PERIODIC_OC_COMPILE", "0")
    assert compiled_stepper(_oscillator(3.0), 3) is None
    hs = HamiltonianSystem(flat_system.problem)        # a fresh system: its steppers are chosen anew
    orbit = flat_shot.orbit
    arc = integrate_arc(hs, orbit.y0, orbit.level_values[0], orbit.durations[0], variational=True)
    assert type(hs.integrators.get("dop853").stepper(True)).__name__ == "Dop853"
    ref = integrate_arc(hs, orbit.y0, orbit.level_values[0], orbit.durations[0], variational=True,
                        method="scipy")
    assert arc.nfev == ref.nfev
    assert np.max(np.abs(arc.y - ref.y) / (1 + np.abs(ref.y))) < 6e-14
    assert np.max(np.abs(arc.Phi - ref.Phi) / (1 + np.abs(ref.Phi))) < 6e-14


def test_optimize_and_verify_of_the_flat_case_load_neither_scipy_nor_matplotlib(flat_run, tmp_path):
    """The start-up budget: scipy.linalg alone costs 0.14 s of imports (it loads numpy.f2py
    through scipy's array-API layer), matplotlib more; a run without figures needs neither."""
    import subprocess
    import sys
    probe = ("import sys, runpy\n"
             "sys.argv = sys.argv[1:]\n"
             "try:\n    runpy.run_module(sys.argv[0], run_name='__main__')\n"
             "except SystemExit:\n    pass\n"
             "print(sorted({m.split('.')[0] for m in sys.modules} & {'scipy', 'matplotlib'}))")
    sol = str(tmp_path / "solution.npz")
    import shutil
    shutil.copy(flat_run[1], sol)
    from tests.conftest import FLAT_CONFIG
    for cmd in (["transcription.cli", FLAT_CONFIG, "--no-plots", "--quiet", "--out", str(tmp_path / "o")],
                ["verify.cli", sol]):
        out = subprocess.run([sys.executable, "-c", probe, *cmd], capture_output=True, text=True, check=True)
        assert out.stdout.strip().splitlines()[-1] == "[]", (cmd[0], out.stdout[-300:], out.stderr[-300:])


def test_every_integrator_is_chosen_by_name_and_gives_the_same_arc(monkeypatch, flat_system, flat_shot):
    """The registry (verify/integrators.py): each method by its name, the system's choice
    validated in one place, and CVODES handing samples and dense output to DOP853."""
    from verify.flow import integrate_arc
    from verify.hamiltonian import HamiltonianSystem
    from verify.integrators import METHODS

    hs = HamiltonianSystem(flat_system.problem)
    orbit = flat_shot.orbit
    args = (orbit.y0, orbit.level_values[0], orbit.durations[0])
    ref = integrate_arc(hs, *args, variational=True, method="scipy")
    for name in METHODS:
        arc = integrate_arc(hs, *args, variational=True, method=name)
        # DOP853 paths take the same steps (6e-14, above); CVODES at its tolerance 1e-14
        # (measured 1e-13 on y and 1e-12 on Phi over this arc)
        tol = 2e-12 if name == "cvodes" else 6e-14
        assert np.max(np.abs(arc.y - ref.y) / (1 + np.abs(ref.y))) < tol, name
        assert np.max(np.abs(arc.Phi - ref.Phi) / (1 + np.abs(ref.Phi))) < 10 * tol, name
    hs.integrator = "cvodes"
    assert hs.integrators.for_pass(variational=True, dense=False) == "cvodes"
    assert hs.integrators.for_pass(variational=True, dense=True) == "dop853"
    assert integrate_arc(hs, *args, dense=True).dense is not None
    with pytest.raises(ValueError, match="integrator must be one of"):
        hs.integrator = "rk4"
    monkeypatch.setenv("PERIODIC_OC_INTEGRATOR", "dop853-python")
    assert HamiltonianSystem(flat_system.problem).integrator == "dop853-python"
    monkeypatch.setenv("PERIODIC_OC_INTEGRATOR", "euler")
    with pytest.raises(ValueError, match="PERIODIC_OC_INTEGRATOR"):
        HamiltonianSystem(flat_system.problem)
