"""A small problem with a known answer, for every boundary kind the orbit does not close on,
a design parameter and a Mayer term.

    x' = y,  y' = -x + u,  q' = x - q,  w' = u              (period fixed at 2 pi)
    J = (c - 1)^2 + (1/T) integral [(u - c)^2 + x^2 + (q - x)^2] dt

x, y periodic; q free (no condition at either end); w(0) = 0 with w(T) free; c a design
parameter.  The optimum is steady in (x, y) with q = x (so the filter q costs nothing):
u = x = c/2 minimizes (u - c)^2 + u^2, so J(c) = (c - 1)^2 + c^2 / 2, minimized at c = 2/3
with J = 1/3.  The costates are lam_x = 0, lam_y = 2x = 2/3, lam_q = lam_w = 0, and lam_c
runs from -T dmayer/dc = 4 pi / 3 at t = 0 to 0 at t = T.
"""
import casadi as ca

from problems import PeriodicProblem

PARAMETERS = {"a": 1.0}


def build(p):
    x, y, q, w = (ca.SX.sym(n) for n in ("x", "y", "q", "w"))
    u, c = ca.SX.sym("u"), ca.SX.sym("c")
    return PeriodicProblem(
        "forced_oscillator", states={"x": x, "y": y, "q": q, "w": w},
        dynamics={"x": y, "y": -p["a"] * x + u, "q": x - q, "w": u},
        controls={"u": u}, running_cost=(u - c) ** 2 + x**2 + (q - x) ** 2, mayer=(c - 1) ** 2,
        design={"c": (c, [-5.0, 5.0])},
        boundary={"q": "free", "w": {"initial": 0.0}},
        bounds={"x": [-10, 10], "y": [-10, 10], "q": [-100, 100], "w": [-100, 100], "u": [-10, 10]})
