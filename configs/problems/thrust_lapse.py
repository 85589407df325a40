"""A variant of the paper's vehicle: thrust that lapses with Mach number.

The paper's engine gives a constant T_max.  An air-breathing engine's available thrust
falls with flight Mach number; here T_avail = T_max (M_ref / M)^k, with the throttle
delta in {0, 1} as the switched symbol (bang-bang: full throttle or coast), so that the
thrust is T = delta T_avail(M) and the fuel flow stays proportional to the thrust, as in
the paper's cost nu T / (a cos gamma).  k = 0 is the paper's vehicle exactly.

Everything else is Eqs. (17)-(27) over a flat Earth, range as the independent variable,
the paper's units (ft, lb, slug, s).  The Hamiltonian stays affine in delta and
quadratic in C_L, so the verifier's closed-form control law and the paper's switching
theory apply unchanged.
"""
import casadi as ca

from problems import PeriodicProblem
from problems.cruise import peak_altitude_mach

PARAMETERS = {"C_D0": 0.02, "K": 0.8, "F": 5.0e5, "S": 576.0, "g": 32.174, "W": 70000.0,
              "nu": 0.1, "a": 967.705, "rho0": 4.0009819e-3, "beta": 4.8100264e-5,
              "T_max": 50000.0, "M_ref": 6.4, "k": 0.02}


def build(p):
    h, M, gamma = ca.SX.sym("h_bar"), ca.SX.sym("M"), ca.SX.sym("gamma")
    C_L, delta = ca.SX.sym("C_L"), ca.SX.sym("delta")
    T = delta * p["T_max"] * (p["M_ref"] / M) ** p["k"]        # lapsing thrust, lb
    rho = p["rho0"] * ca.exp(-p["beta"] * p["F"] * h)
    q = 0.5 * rho * (M * p["a"]) ** 2
    lift = C_L * q * p["S"]
    drag = (p["C_D0"] + p["K"] * C_L**2) * q * p["S"]
    gF = p["g"] * p["F"]
    return PeriodicProblem(
        "thrust_lapse", independent="r_bar",
        states={"h_bar": h, "M": M, "gamma": gamma},
        dynamics={"h_bar": ca.tan(gamma),
                  "M": gF * (T - drag - p["W"] * ca.sin(gamma)) / (M * p["a"]**2 * p["W"] * ca.cos(gamma)),
                  "gamma": gF * (lift - p["W"] * ca.cos(gamma)) / (M**2 * p["a"]**2 * p["W"] * ca.cos(gamma))},
        controls={"C_L": C_L},
        switched={"symbol": delta, "levels": {"max": 1.0, "min": 0.0}},
        running_cost=p["nu"] * T / (p["a"] * ca.cos(gamma)),
        outputs={"load_factor": lift / p["W"], "thrust": T},
        bounds={"h_bar": [-1.0, 3.0], "M": [0.5, 40.0], "gamma": [-1.2, 1.2], "C_L": [-2.0, 2.0]},
        family_label=("peak_altitude_mach", peak_altitude_mach))
