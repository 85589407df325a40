"""A bracketing root finder (Brent's method), so that locating one crest or one switch does
not import scipy.optimize (0.2 s at start-up, a third of a whole `optimize` run)."""
from __future__ import annotations


def brent_root(f, a: float, b: float, xtol: float = 1e-14, rtol: float = 1e-14,
               max_iter: int = 100) -> float:
    """A root of f in [a, b], where f(a) and f(b) differ in sign (Brent 1973, ch. 4).

    Inverse quadratic interpolation or a secant step when it stays inside the bracket and
    shrinks it fast enough, bisection otherwise.  Raises ValueError without a sign change.
    """
    fa, fb = f(a), f(b)
    if fa == 0:
        return a
    if fb == 0:
        return b
    if (fa > 0) == (fb > 0):
        raise ValueError("f(a) and f(b) must have different signs")
    c, fc, d = a, fa, b - a
    e = d
    for _ in range(max_iter):
        if (fb > 0) == (fc > 0):
            c, fc, d = a, fa, b - a
            e = d
        if abs(fc) < abs(fb):
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 2 * rtol * abs(b) + 0.5 * xtol
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0:
            return b
        if abs(e) >= tol and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:                       # secant
                p, q = 2 * m * s, 1 - s
            else:                            # inverse quadratic interpolation
                q, r = fa / fc, fb / fc
                p = s * (2 * m * q * (q - r) - (b - a) * (r - 1))
                q = (q - 1) * (r - 1) * (s - 1)
            if p > 0:
                q = -q
            p = abs(p)
            if 2 * p < min(3 * m * q - abs(tol * q), abs(e * q)):
                e, d = d, p / q
            else:
                d = e = m
        else:
            d = e = m
        a, fa = b, fb
        b += d if abs(d) > tol else (tol if m > 0 else -tol)
        fb = f(b)
    return b
