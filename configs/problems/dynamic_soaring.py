"""Dynamic soaring: the least wind gradient that sustains a closed glider loop.

Zhao (2004), "Optimal patterns of glider dynamic soaring", Optimal Control Appl.
Methods 25, the loiter pattern as in the GPOPS-II and YAPSS examples.  A point-mass
glider (no thrust) flies in a horizontal wind W_x = beta h that grows with altitude;
the wind gradient beta is a free design parameter and the cost: the smallest beta
for which a closed loop exists.  Time is the independent variable (s); US units.

Equations of motion with the air-relative speed v, flight-path angle gamma and
heading psi (measured from the y axis towards x), in the wind frame that moves with
W_x(h); the wind's rate of change seen by the glider is dW_x/dt = beta h' = beta v
sin gamma, which enters as an apparent force:

    x'     = v cos(gamma) sin(psi) + W_x
    y'     = v cos(gamma) cos(psi)
    h'     = v sin(gamma)
    v'     = -D/m - g sin(gamma) - W_x' cos(gamma) sin(psi)
    gamma' = (L cos(phi) - m g cos(gamma) + m W_x' sin(gamma) sin(psi)) / (m v)
    psi'   = (L sin(phi) - m W_x' cos(psi)) / (m v cos(gamma))

with L = rho v^2 S C_L / 2, D = rho v^2 S (C_D0 + K C_L^2) / 2, the load factor
n = L / (m g) in [-2, 5].  The loop starts and ends at the origin (x, y, h = 0 at
both ends), v and gamma are periodic and the heading turns once: psi(T) = psi(0) + 2 pi.
"""
import casadi as ca

from problems import PeriodicProblem

PARAMETERS = {"g": 32.2, "rho": 0.002378, "m": 5.6, "S": 45.09703, "C_D0": 0.00873, "K": 0.045,
              "W0": 0.0, "n_max": 5.0, "n_min": -2.0}


def build(p):
    x, y, h = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("h")
    v, gamma, psi = ca.SX.sym("v"), ca.SX.sym("gamma"), ca.SX.sym("psi")
    C_L, phi = ca.SX.sym("C_L"), ca.SX.sym("phi")
    beta = ca.SX.sym("beta")
    m, g = p["m"], p["g"]
    pressure = 0.5 * p["rho"] * v**2
    lift = pressure * p["S"] * C_L
    drag = pressure * p["S"] * (p["C_D0"] + p["K"] * C_L**2)
    h_dot = v * ca.sin(gamma)
    wind_dot = beta * h_dot
    n = lift / (m * g)
    deg = ca.pi / 180
    return PeriodicProblem(
        "dynamic_soaring", independent="t",
        states={"x": x, "y": y, "h": h, "v": v, "gamma": gamma, "psi": psi},
        dynamics={
            "x": v * ca.cos(gamma) * ca.sin(psi) + beta * h + p["W0"],
            "y": v * ca.cos(gamma) * ca.cos(psi),
            "h": h_dot,
            "v": -drag / m - g * ca.sin(gamma) - wind_dot * ca.cos(gamma) * ca.sin(psi),
            "gamma": (lift * ca.cos(phi) - m * g * ca.cos(gamma)
                      + m * wind_dot * ca.sin(gamma) * ca.sin(psi)) / (m * v),
            "psi": (lift * ca.sin(phi) - m * wind_dot * ca.cos(psi)) / (m * v * ca.cos(gamma)),
        },
        controls={"C_L": C_L, "phi": phi},
        mayer=beta,
        design={"beta": (beta, [0.0, 0.15])},
        boundary={"x": {"initial": 0.0, "periodic": True}, "y": {"initial": 0.0, "periodic": True},
                  "h": {"initial": 0.0, "periodic": True}, "psi": {"shift": 2 * ca.pi}},
        path={"load_factor": (n, [p["n_min"], p["n_max"]])},
        outputs={"lift_over_drag": C_L / (p["C_D0"] + p["K"] * C_L**2), "wind": beta * h + p["W0"]},
        bounds={"x": [-1500, 1500], "y": [-1000, 1000], "h": [0, 1000], "v": [10, 350],
                "gamma": [-75 * deg, 75 * deg], "psi": [-225 * deg, 225 * deg],
                "C_L": [0.0, 1.5], "phi": [-75 * deg, 75 * deg]})
