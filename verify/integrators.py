"""The integrators of the state-costate flow, by name (as SciPy's `METHODS`), chosen in one
place and cached on an object of their own.

METHODS
    "dop853"         Dormand-Prince 8(5,3) compiled to C from the CasADi right-hand side
                     where a C compiler is at hand (compiled.py), else driven from Python
                     with one CasADi call per step (dop853.py).  The default.
    "dop853-python"  the one-call-per-step stepper, never compiled.
    "scipy"          SciPy's solve_ivp DOP853 with the right-hand side called from Python:
                     the reference of the other two (same step control, 8x slower).
    "cvodes"         CasADi's CVODES (Adams) for a variational pass end to end; samples and
                     dense output still come from "dop853".  Opt-in: over whole families its
                     closure scatters up to 1e-10.

A system's choice is `hs.integrator` (a family config's `integrator:` sets it);
PERIODIC_OC_INTEGRATOR names the default for every system of a process (the benchmarks
compare the methods through it).  PERIODIC_OC_COMPILE=0 says that nothing may be compiled
(compiled.py): "dop853" then runs as "dop853-python".
"""
from __future__ import annotations

import os

import casadi as ca
import numpy as np

from core.interrupt import check as check_interrupt

DEFAULT = "dop853"
ENV = "PERIODIC_OC_INTEGRATOR"
CVODES_TOL = 1e-14


def default_method() -> str:
    name = os.environ.get(ENV) or DEFAULT
    if name not in METHODS:
        raise ValueError(f"{ENV}={name!r}: expected one of {sorted(METHODS)}")
    return name


def _dop853_steppers(hs, compiled: bool) -> dict:
    """Both DOP853 steppers of a system (variational or not): their libraries compile side by
    side, since every verification and family uses both (0.8 s instead of 1.5 s on first use
    of a problem)."""
    from .compiled import compiled_steppers
    from .dop853 import Dop853
    funs = {True: hs.variational_with_cost, False: hs.rhs_with_cost}
    specs = [(funs[v], funs[v].size1_in(0), not v) for v in (True, False)]
    built = compiled_steppers(specs) if compiled else [None, None]
    return {v: stepper or Dop853(spec[0], spec[1], kind=ca.MX, dense_always=spec[2])
            for v, spec, stepper in zip((True, False), specs, built)}


class _Dop853:
    compiled = True

    def __init__(self, hs):
        self._steppers = _dop853_steppers(hs, self.compiled)

    def stepper(self, variational: bool):
        return self._steppers[variational]

    def integrate(self, z0, T, length, variational, dense, rtol, atol):
        return self._steppers[variational].integrate(z0, float(T), float(length), rtol, atol,
                                                     dense=dense)


class _Dop853Python(_Dop853):
    compiled = False


class _Scipy:
    def __init__(self, hs):
        self.hs = hs

    def integrate(self, z0, T, length, variational, dense, rtol, atol):
        from scipy.integrate import solve_ivp
        hs = self.hs
        fun = hs.variational_with_cost if variational else hs.rhs_with_cost
        call, Tv = fun.call, float(T)

        def rhs(_r, z):
            check_interrupt()
            return np.asarray(call([z, Tv])[0]).ravel()
        sol = solve_ivp(rhs, (0.0, float(length)), z0, method="DOP853", rtol=rtol, atol=atol,
                        dense_output=dense)
        if not sol.success:
            raise RuntimeError(f"arc integration failed: {sol.message}")
        return sol.y[:, -1], sol.nfev, sol.sol


class _Cvodes:
    end_to_end_only = True

    def __init__(self, hs):
        N_Y = hs.n_y
        z = ca.SX.sym("z", 2 * N_Y + N_Y * N_Y + 1 + hs.n_aux)
        p = ca.SX.sym("p", 2)            # (T, arc length): integrate over [0, 1]
        ode = p[1] * hs.variational_with_cost(z, p[0])
        self._I = ca.integrator("variational", "cvodes", {"x": z, "p": p, "ode": ode}, 0.0, 1.0,
                                {"abstol": CVODES_TOL, "reltol": CVODES_TOL,
                                 "linear_multistep_method": "adams", "max_num_steps": 20000,
                                 "disable_internal_warnings": True})

    def integrate(self, z0, T, length, variational, dense, rtol, atol):
        if not variational or dense:
            raise ValueError("the CVODES path integrates the variational system end to end only")
        z = self._I(x0=z0, p=[float(T), float(length)])["xf"]
        return np.asarray(z).ravel(), 0, None


METHODS = {"dop853": _Dop853, "dop853-python": _Dop853Python, "scipy": _Scipy, "cvodes": _Cvodes}


class Integrators:
    """A system's integrators: its chosen method, and each method built once on first use."""

    def __init__(self, hs, method: str | None = None):
        self._hs, self._built = hs, {}
        self.method = method or default_method()

    @property
    def method(self) -> str:
        return self._method

    @method.setter
    def method(self, name: str) -> None:
        if name not in METHODS:
            raise ValueError(f"integrator must be one of {sorted(METHODS)}, got {name!r}")
        self._method = name

    def get(self, name: str):
        if name not in METHODS:
            raise ValueError(f"integrator must be one of {sorted(METHODS)}, got {name!r}")
        if name not in self._built:
            self._built[name] = METHODS[name](self._hs)
        return self._built[name]

    def for_pass(self, variational: bool, dense: bool, method: str | None = None) -> str:
        """The method of one arc: the one asked for, else the system's, except that a pass
        the method cannot do (samples or dense output from CVODES) runs on DOP853."""
        name = method or self.method
        if method is None and getattr(METHODS[name], "end_to_end_only", False) \
                and (dense or not variational):
            name = "dop853" if self.method == "cvodes" else self.method
        return name
