"""DOP853 compiled to C: the step functions by CasADi's code generator, the adaptive driver in C.

dop853.py makes each step one CasADi call from Python; at ~60-110 us a step the call,
its conversions and the loop are still most of an arc's cost.  Here the same step
functions (the twelve stages, the error estimates, the dense-output coefficients) are
generated as C, and a small C driver runs SciPy's step control around them, so an arc is
one call through ctypes.  The shared library is cached on disk under a key of its source
(which embeds every number of the problem), the compiler and its flags: a second run, or
another process of a sweep, pays nothing.

It needs a C compiler (cc or gcc on the PATH).  Without one, or when PERIODIC_OC_COMPILE
is 0, or for a right-hand side CasADi cannot generate code for (a Newton-eliminated
control), the integrator stays the Python-driven stepper of dop853.py.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile

import casadi as ca
import numpy as np

from .dop853 import MAX_STEPS, DenseSolution, step_function

CFLAGS = ["-O2", "-fPIC", "-shared"]
_WARNED = []

DRIVER = r"""
#include <math.h>
#include <stdlib.h>
#include <string.h>

static double PFX_rms_scaled(const double* v, const double* scale, int n) {
  double s = 0; for (int i = 0; i < n; ++i) { double q = v[i] / scale[i]; s += q * q; }
  return sqrt(s / n);
}

/* SciPy's DOP853 control (rk.py, common.py), around the generated step functions.
   Returns 0 done, 1 step size too small, 2 dense capacity exceeded, 3 too many steps. */
CASADI_SYMBOL_EXPORT int PFX_integrate(const double* y0, double T, double L, double rtol, double atol,
    int dense, double* y_end, int cap, double* t_old, double* h_old, double* y_old, double* F,
    int* n_steps, int* nfev) {
  const int n = NDIM;
  casadi_int na, nr, niw, nw, a2, r2, iw2, w2;
  PFX_rhs_work(&na, &nr, &niw, &nw);
  PFX_step_work(&a2, &r2, &iw2, &w2);
  if (a2 > na) na = a2; if (r2 > nr) nr = r2; if (iw2 > niw) niw = iw2; if (w2 > nw) nw = w2;
  PFX_step_dense_work(&a2, &r2, &iw2, &w2);
  if (a2 > na) na = a2; if (r2 > nr) nr = r2; if (iw2 > niw) niw = iw2; if (w2 > nw) nw = w2;
  const double** arg = malloc(sizeof(double*) * (na + 1));
  double** res = malloc(sizeof(double*) * (nr + 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (niw + 1));
  double* w = malloc(sizeof(double) * (nw + 1));
  double* buf = malloc(sizeof(double) * (14 * n));
  double *y = buf, *f = buf + n, *yn = buf + 2 * n, *fn = buf + 3 * n, *e5 = buf + 4 * n,
         *e3 = buf + 5 * n, *scale = buf + 6 * n, *Fs = buf + 7 * n;
  double h, t = 0, h_abs, err;
  int status = 0, steps = 0, evals = 0;
  memcpy(y, y0, sizeof(double) * n);
  arg[0] = y; arg[1] = &T; res[0] = f; PFX_rhs(arg, res, iw, w, 0); evals += 1;
  for (int i = 0; i < n; ++i) scale[i] = atol + fabs(y[i]) * rtol;
  double d0 = PFX_rms_scaled(y, scale, n), d1 = PFX_rms_scaled(f, scale, n);
  double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
  if (h0 > L) h0 = L;
  for (int i = 0; i < n; ++i) yn[i] = y[i] + h0 * f[i];
  arg[0] = yn; arg[1] = &T; res[0] = fn; PFX_rhs(arg, res, iw, w, 0); evals += 1;
  for (int i = 0; i < n; ++i) e5[i] = fn[i] - f[i];
  double d2 = PFX_rms_scaled(e5, scale, n) / h0;
  double h1 = (d1 <= 1e-15 && d2 <= 1e-15) ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / fmax(d1, d2), 1.0 / 8.0);
  h_abs = fmin(fmin(100 * h0, h1), L);
  while (t < L) {
    int rejected = 0;
    for (;;) {
      double min_step = 10 * fabs(nextafter(t, INFINITY) - t);
      if (!(h_abs >= min_step)) { status = 1; goto done; }   /* NaN too */
      if (steps >= MAX_STEPS) { status = 3; goto done; }
      double t_new = t + h_abs; if (t_new > L) t_new = L;
      h = t_new - t;
      arg[0] = y; arg[1] = f; arg[2] = &h; arg[3] = &T;
      res[0] = yn; res[1] = fn; res[2] = e5; res[3] = e3; res[4] = Fs;
      if (dense || DENSE_ALWAYS) PFX_step_dense(arg, res, iw, w, 0); else PFX_step(arg, res, iw, w, 0);
      evals += (dense || DENSE_ALWAYS) ? 15 : 12;
      int finite = 1;
      for (int i = 0; i < n; ++i) if (!isfinite(yn[i]) || !isfinite(fn[i])) finite = 0;
      if (!finite) { h_abs *= 0.2; rejected = 1; continue; }
      double s5 = 0, s3 = 0;
      for (int i = 0; i < n; ++i) {
        double sc = atol + fmax(fabs(y[i]), fabs(yn[i])) * rtol;
        double q5 = e5[i] / sc, q3 = e3[i] / sc; s5 += q5 * q5; s3 += q3 * q3;
      }
      err = (s5 == 0 && s3 == 0) ? 0.0 : fabs(h) * s5 / sqrt((s5 + 0.01 * s3) * n);
      if (err < 1) {
        double factor = err == 0 ? 10.0 : fmin(10.0, 0.9 * pow(err, -1.0 / 8.0));
        if (rejected && factor > 1) factor = 1;
        h_abs *= factor;
        if (dense) {
          if (steps >= cap) { status = 2; goto done; }
          t_old[steps] = t; h_old[steps] = h;
          memcpy(y_old + (size_t)steps * n, y, sizeof(double) * n);
          /* Fs is 7 x n column-major (CasADi); store it row-major, 7 rows of n */
          for (int r = 0; r < 7; ++r) for (int i = 0; i < n; ++i)
            F[((size_t)steps * 7 + r) * n + i] = Fs[r + 7 * i];
        }
        t = t_new; memcpy(y, yn, sizeof(double) * n); memcpy(f, fn, sizeof(double) * n);
        steps += 1;
        break;
      }
      h_abs *= fmax(0.2, 0.9 * pow(err, -1.0 / 8.0));
      rejected = 1;
    }
  }
done:
  memcpy(y_end, y, sizeof(double) * n);
  *n_steps = steps; *nfev = evals;
  free(arg); free(res); free(iw); free(w); free(buf);
  return status;
}
"""


def cache_dir() -> str:
    base = os.environ.get("PERIODIC_OC_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "periodic-optimal-control")
    os.makedirs(base, exist_ok=True)
    return base


def compiler() -> str | None:
    if os.environ.get("PERIODIC_OC_COMPILE", "1") == "0":
        return None
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def _source(rhs: ca.Function, n: int, prefix: str, dense_always: bool = False) -> str:
    # Outputs densified: generated code writes a sparse output's nonzeros only, and the
    # driver reads every entry (a structural zero of the variational system shifted them all).
    y, T = ca.MX.sym("y", n), ca.MX.sym("T")
    funs = [ca.Function(f"{prefix}_rhs", [y, T], [ca.densify(rhs(y, T))])]
    for dense in (False, True):
        s = step_function(rhs, n, dense, ca.MX)
        args = [ca.MX.sym(f"a{i}", s.sparsity_in(i)) for i in range(s.n_in())]
        outs = s(*args)
        outs = [ca.densify(o) for o in (list(outs) if isinstance(outs, (list, tuple)) else [outs])]
        if not dense:
            outs.append(ca.densify(ca.MX.zeros(7, n)))   # the dense slot, unused: one convention
        funs.append(ca.Function(f"{prefix}_step" + ("_dense" if dense else ""), args, outs))
    cg = ca.CodeGenerator(f"{prefix}.c", {"with_header": False, "casadi_real": "double"})
    for f in funs:
        cg.add(f)
    # dense_always: every step is the dense one, stored or not, so that a pass with dense
    # output and one without round alike (a residual and its check then agree exactly).
    return cg.dump() + DRIVER.replace("PFX", prefix).replace("NDIM", str(n)).replace(
        "DENSE_ALWAYS", "1" if dense_always else "0").replace("MAX_STEPS", str(MAX_STEPS))


def _library_path(key_text: str, cc: str) -> str:
    """Where the library for this key lives in the cache.

    The key is what determines the source (the serialized right-hand side, this module's
    driver, CasADi's version) and how it is compiled, so that a cache hit generates no code.
    """
    key = hashlib.sha256((key_text + DRIVER + " ".join(CFLAGS) + cc + ca.__version__).encode()).hexdigest()[:24]
    return os.path.join(cache_dir(), f"dop853_{key}.so")


def _compile_all(jobs: list, cc: str) -> None:
    """Compile (source, library) pairs at once, one compiler process each (the state and the
    variational library of a problem compile side by side on two cores)."""
    with tempfile.TemporaryDirectory() as tmp:
        running = []
        for k, (source, lib) in enumerate(jobs):
            src = os.path.join(tmp, f"dop853_{k}.c")
            with open(src, "w") as fh:
                fh.write(source)
            out = os.path.join(os.path.dirname(lib), f".tmp-{os.getpid()}-{os.path.basename(lib)}")
            proc = subprocess.Popen([cc] + CFLAGS + ["-o", out, src, "-lm"], stdout=subprocess.DEVNULL,
                                    stderr=subprocess.PIPE, text=True)
            running.append((proc, out, lib))
        failures = []
        for proc, out, lib in running:
            try:
                _, err = proc.communicate(timeout=300)
            except subprocess.TimeoutExpired:
                proc.kill()
                _, err = proc.communicate()
            if proc.returncode == 0:
                os.replace(out, lib)    # atomic: a concurrent process finds a whole library or none
            else:
                failures.append(err.strip()[:300])
        if failures:
            raise RuntimeError(f"C compiler failed: {failures[0]}")


class CompiledDop853:
    """An arc integration in one C call (same interface as dop853.Dop853)."""

    def __init__(self, lib_path: str, prefix: str, n: int):
        self.n = n
        self._lib = ctypes.CDLL(lib_path)
        fun = getattr(self._lib, f"{prefix}_integrate")
        dp = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        ip = ctypes.POINTER(ctypes.c_int)
        fun.argtypes = [dp, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                        ctypes.c_int, dp, ctypes.c_int, dp, dp, dp, dp, ip, ip]
        fun.restype = ctypes.c_int
        self._fun = fun
        self._cap = 64
        self._empty = np.zeros(1)

    def integrate(self, y0, T: float, L: float, rtol: float, atol: float, dense: bool = False):
        """(y(L), number of right-hand-side evaluations, DenseSolution or None)."""
        from core.interrupt import check
        check()
        y0 = np.ascontiguousarray(y0, dtype=np.float64)
        y_end = np.empty(self.n)
        steps, nfev = ctypes.c_int(0), ctypes.c_int(0)
        while True:
            cap = self._cap if dense else 0
            bufs = (np.empty(max(cap, 1)), np.empty(max(cap, 1)), np.empty(max(cap, 1) * self.n),
                    np.empty(max(cap, 1) * 7 * self.n)) if dense else (self._empty,) * 4
            status = self._fun(y0, float(T), float(L), float(rtol), float(atol), int(dense), y_end,
                               cap, *bufs, ctypes.byref(steps), ctypes.byref(nfev))
            if status != 2:
                break
            self._cap *= 2
        if status == 1:
            raise RuntimeError("DOP853: step size too small")
        if status == 3:
            raise RuntimeError(f"DOP853: more than {MAX_STEPS} steps on one arc (the flow runs away)")
        if not dense:
            return y_end, nfev.value, None
        k = steps.value
        t_old, h_old, y_old, F = bufs
        return y_end, nfev.value, DenseSolution(t_old[:k].copy(), h_old[:k].copy(),
                                                y_old[:k * self.n].reshape(k, self.n).copy(),
                                                F[:k * 7 * self.n].reshape(k, 7, self.n).copy())


def compiled_steppers(specs) -> list:
    """The compiled integrators of y' = rhs(y, T) for (rhs, n, dense_always) specs, those
    missing from the cache compiled concurrently; None for each where none can be had."""
    cc = compiler()
    if cc is None:
        return [None] * len(specs)
    try:
        plan, jobs = [], []
        for rhs, n, dense_always in specs:
            serial = rhs.serialize()
            prefix = "pc" + hashlib.sha256(serial.encode()).hexdigest()[:12] + ("d" if dense_always else "")
            lib = _library_path(f"{serial}|{n}|{dense_always}", cc)
            if not os.path.exists(lib) and lib not in (j[1] for j in jobs):
                jobs.append((_source(rhs, n, prefix, dense_always), lib))
            plan.append((lib, prefix, n))
        if jobs:
            _compile_all(jobs, cc)
        return [CompiledDop853(lib, prefix, n) for lib, prefix, n in plan]
    except Exception as exc:         # no code generation, no compiler, no cache: stay in Python
        if not _WARNED:
            _WARNED.append(exc)
            import warnings
            warnings.warn(f"DOP853 not compiled ({type(exc).__name__}: {str(exc)[:200]}); "
                          "the Python-driven stepper is used", RuntimeWarning, stacklevel=2)
        return [None] * len(specs)


def compiled_stepper(rhs: ca.Function, n: int, dense_always: bool = False) -> CompiledDop853 | None:
    """The compiled integrator of y' = rhs(y, T), or None where it cannot be had."""
    return compiled_steppers([(rhs, n, dense_always)])[0]
