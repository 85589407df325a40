"""The paper's cruise vehicle written as a user would, through the public PeriodicProblem class.

Speyer, Dannemiller and Walker, Eqs. (17)-(27), flat Earth, range as the independent
variable (r_bar = r/F), the paper's units (ft, lb, slug, s).  It is the builtin `cruise`
problem written out again from the equations, so that configs/cruise_as_file.yaml can
check the whole problem-file path against the builtin: same J, period and verdict.
"""
import casadi as ca

from problems import PeriodicProblem
from problems.cruise import peak_altitude_mach

PARAMETERS = {"C_D0": 0.02, "K": 0.8, "F": 5.0e5, "S": 576.0, "g": 32.174, "W": 70000.0,
              "nu": 0.1, "a": 967.705, "rho0": 4.0009819e-3, "beta": 4.8100264e-5,
              "T_max": 50000.0, "T_min": 0.0}


def build(p):
    h, M, gamma = ca.SX.sym("h_bar"), ca.SX.sym("M"), ca.SX.sym("gamma")
    C_L, T = ca.SX.sym("C_L"), ca.SX.sym("T")
    rho = p["rho0"] * ca.exp(-p["beta"] * p["F"] * h)          # exponential atmosphere
    q = 0.5 * rho * (M * p["a"]) ** 2                          # dynamic pressure, lb/ft^2
    lift = C_L * q * p["S"]
    drag = (p["C_D0"] + p["K"] * C_L**2) * q * p["S"]
    scale = p["g"] * p["F"] / (p["a"] ** 2 * p["W"] * ca.cos(gamma))
    return PeriodicProblem(
        "cruise_vehicle", independent="r_bar",
        states={"h_bar": h, "M": M, "gamma": gamma},
        dynamics={"h_bar": ca.tan(gamma),
                  "M": scale * (T - drag - p["W"] * ca.sin(gamma)) / M,
                  "gamma": scale * (lift - p["W"] * ca.cos(gamma)) / M**2},
        controls={"C_L": C_L},
        switched={"symbol": T, "levels": {"max": p["T_max"], "min": p["T_min"]}},
        running_cost=p["nu"] * T / (p["a"] * ca.cos(gamma)),     # fuel per range, lb/ft
        outputs={"load_factor": lift / p["W"]},
        bounds={"h_bar": [-1.0, 3.0], "M": [0.5, 40.0], "gamma": [-1.2, 1.2], "C_L": [-2.0, 2.0]},
        family_label=("peak_altitude_mach", peak_altitude_mach))
