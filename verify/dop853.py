"""DOP853 (Dormand-Prince 8(5,3), Hairer's code as in SciPy) with each step one CasADi call.

SciPy's solve_ivp calls the right-hand side twelve times per step from Python;
with a CasADi right-hand side each call costs ~40 us of wrapper and conversion,
which was 60-80 % of a verification and of a family member.  Here the twelve
stages, the solution, both error estimates and (for dense output) the three
extra stages and the interpolant's coefficients are one CasADi Function of
(y, f(y), h, T): one call per step.  The step-size control, the error norm, the
initial step and the dense-output polynomial are SciPy's DOP853, so the results
agree with solve_ivp to the integration tolerance (tested).

The Butcher tableau is SciPy's table of Hairer's coefficients, read from its
module file so that scipy.integrate (0.15 s of imports) is not loaded.
"""
from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass

import casadi as ca
import numpy as np

from core.interrupt import check as check_interrupt

SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
ERROR_EXPONENT = -1.0 / 8.0          # error estimator of order 7
N_STAGES = 12
# An arc of a well-posed orbit takes tens to thousands of steps; a trial point of shooting
# from which the flow runs away could take millions (minutes) before the step size fails.
MAX_STEPS = 100_000


def _coefficients():
    spec = importlib.util.find_spec("scipy")
    path = os.path.join(os.path.dirname(spec.origin), "integrate", "_ivp", "dop853_coefficients.py")
    mod_spec = importlib.util.spec_from_file_location("_dop853_coefficients", path)
    module = importlib.util.module_from_spec(mod_spec)
    mod_spec.loader.exec_module(module)
    return module


_C = _coefficients()
A, B, C_NODES, E3, E5, D = _C.A, _C.B, _C.C, _C.E3, _C.E5, _C.D


def _stages(rhs, y, f0, h, T, n_stages):
    K = [f0]
    for s in range(1, n_stages):
        dy = h * sum(A[s, j] * K[j] for j in range(s) if A[s, j] != 0.0)
        K.append(rhs(y + dy, T))
    return K


def step_function(rhs: ca.Function, n: int, dense: bool, kind=ca.SX) -> ca.Function:
    """(y, f(y), h, T) -> (y_new, f_new, err5, err3[, F]) for one DOP853 step of y' = rhs(y, T).

    F (7 x n, column-major) holds the coefficients of the step's dense output.
    """
    y, f0 = kind.sym("y", n), kind.sym("f0", n)
    h, T = kind.sym("h"), kind.sym("T")
    K = _stages(rhs, y, f0, h, T, N_STAGES)
    y_new = y + h * sum(B[j] * K[j] for j in range(N_STAGES))
    f_new = rhs(y_new, T)
    K.append(f_new)
    err5 = sum(E5[j] * K[j] for j in range(N_STAGES + 1) if E5[j] != 0.0)
    err3 = sum(E3[j] * K[j] for j in range(N_STAGES + 1) if E3[j] != 0.0)
    outs = [y_new, f_new, err5, err3]
    if dense:
        for s in range(N_STAGES + 1, A.shape[0]):
            dy = h * sum(A[s, j] * K[j] for j in range(s) if A[s, j] != 0.0)
            K.append(rhs(y + dy, T))
        delta = y_new - y
        F = [delta, h * f0 - delta, 2 * delta - h * (f_new + f0)]
        F += [h * sum(D[i, j] * K[j] for j in range(len(K)) if D[i, j] != 0.0) for i in range(D.shape[0])]
        outs.append(ca.horzcat(*F).T)
    return ca.Function("dop853_step" + ("_dense" if dense else ""), [y, f0, h, T], outs)


@dataclass
class DenseSolution:
    """The dense output of an integration over [0, L]: one 7th-order polynomial per step."""

    t_old: np.ndarray            # (m,) start of each step
    h: np.ndarray                # (m,)
    y_old: np.ndarray            # (m, n)
    F: np.ndarray                # (m, 7, n)

    def __call__(self, t) -> np.ndarray:
        """y at the times t, shape (n, len(t)) (or (n,) for a scalar)."""
        scalar = np.ndim(t) == 0
        t = np.atleast_1d(np.asarray(t, float))
        k = np.clip(np.searchsorted(self.t_old, t, side="right") - 1, 0, self.t_old.size - 1)
        x = ((t - self.t_old[k]) / self.h[k])[:, None]
        y = np.zeros((t.size, self.F.shape[2]))
        for i, row in enumerate(reversed(range(self.F.shape[1]))):
            y += self.F[k, row]
            y *= x if i % 2 == 0 else (1 - x)
        y += self.y_old[k]
        return y[0] if scalar else y.T


class Dop853:
    """Integrate y' = rhs(y, T) over [0, L] with SciPy's DOP853 control, a step per call."""

    def __init__(self, rhs: ca.Function, n: int, kind=ca.SX, dense_always: bool = False):
        self.rhs, self.n, self.kind = rhs, n, kind
        self.dense_always = dense_always
        self._plain = self._dense = None

    def step(self, dense: bool) -> ca.Function:
        if dense or self.dense_always:
            if self._dense is None:
                self._dense = step_function(self.rhs, self.n, True, self.kind)
            return self._dense
        if self._plain is None:
            self._plain = step_function(self.rhs, self.n, False, self.kind)
        return self._plain

    def f(self, y, T) -> np.ndarray:
        return np.asarray(self.rhs(y, T)).ravel()

    def initial_step(self, y0, f0, T, L, rtol, atol) -> float:
        """SciPy's select_initial_step (Hairer, Sec. II.4)."""
        rms = lambda v: np.linalg.norm(v) / np.sqrt(v.size)
        scale = atol + np.abs(y0) * rtol
        d0, d1 = rms(y0 / scale), rms(f0 / scale)
        h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
        h0 = min(h0, L)
        f1 = self.f(y0 + h0 * f0, T)
        d2 = rms((f1 - f0) / scale) / h0
        h1 = max(1e-6, h0 * 1e-3) if d1 <= 1e-15 and d2 <= 1e-15 else (0.01 / max(d1, d2)) ** (1 / 8)
        return min(100 * h0, h1, L)

    def integrate(self, y0, T: float, L: float, rtol: float, atol: float, dense: bool = False):
        """(y(L), number of right-hand-side evaluations, DenseSolution or None)."""
        fun = self.step(dense)
        dense_step = dense or self.dense_always
        y = np.asarray(y0, float).copy()
        f = self.f(y, T)
        h_abs = self.initial_step(y, f, T, L, rtol, atol)
        t, nfev = 0.0, 2
        pieces = []
        steps = 0
        while t < L:
            check_interrupt()
            if steps >= MAX_STEPS:
                raise RuntimeError(f"DOP853: more than {MAX_STEPS} steps on one arc (the flow runs away)")
            steps += 1
            t, y, f, h_abs, piece, k = self._advance(fun, t, y, f, h_abs, T, L, rtol, atol, dense,
                                                     dense_step)
            nfev += k
            if piece is not None:
                pieces.append(piece)
        if not dense:
            return y, nfev, None
        return y, nfev, DenseSolution(np.array([p[0] for p in pieces]), np.array([p[1] for p in pieces]),
                                      np.array([p[2] for p in pieces]), np.array([p[3] for p in pieces]))

    def _advance(self, fun, t, y, f, h_abs, T, L, rtol, atol, dense, dense_step):
        """One accepted step (retrying rejected ones), SciPy's controller."""
        rejected, nfev = False, 0
        while True:
            min_step = 10 * abs(np.nextafter(t, np.inf) - t)
            if h_abs < min_step:
                raise RuntimeError(f"DOP853: step size below {min_step:.1e} at t = {t:.6g}")
            t_new = min(t + h_abs, L)
            h = t_new - t
            out = fun(y, f, h, T)
            y_new, f_new = np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()
            nfev += N_STAGES + (3 if dense_step else 0)
            if not (np.all(np.isfinite(y_new)) and np.all(np.isfinite(f_new))):
                h_abs *= MIN_FACTOR
                rejected = True
                continue
            scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
            err = _error_norm(np.asarray(out[2]).ravel() / scale, np.asarray(out[3]).ravel() / scale, h)
            if err < 1:
                factor = MAX_FACTOR if err == 0 else min(MAX_FACTOR, SAFETY * err ** ERROR_EXPONENT)
                h_abs *= min(1.0, factor) if rejected else factor
                piece = (t, h, y, np.asarray(out[4])) if dense else None
                return t_new, y_new, f_new, h_abs, piece, nfev
            h_abs *= max(MIN_FACTOR, SAFETY * err ** ERROR_EXPONENT)
            rejected = True


def _error_norm(err5, err3, h) -> float:
    e5, e3 = float(err5 @ err5), float(err3 @ err3)
    if e5 == 0 and e3 == 0:
        return 0.0
    return abs(h) * e5 / np.sqrt((e5 + 0.01 * e3) * err5.size)
