"""The Lagrangian's Hessian assembled node by node (transcription/hessian.py) against CasADi's
own, on every example problem and problem shape: the same values to round-off, at random
points, scales and multipliers, on meshes of unequal segments and degrees (issue 17)."""
from __future__ import annotations

import os

import casadi as ca
import numpy as np
import pytest

from problems import ProblemSpec, build_problem
from transcription.hessian import lagrangian_hessian
from core.mesh import OrbitGrid, PhaseMesh
from transcription.nlp import PeriodicCollocationNLP
from .conftest import ROOT

FILES = [os.path.join(ROOT, "configs", "problems", f) for f in
         ("glider.py", "dynamic_soaring.py", "pumped_oscillator.py", "thrust_lapse.py")] + \
        [os.path.join(ROOT, "tests", "problems", "shapes", f) for f in
         ("mayer_only.py", "rotor_newton.py", "shifted.py", "van_der_pol_pinned.py", "vdp_periodic.py")]


def problems():
    out = [pytest.param(ProblemSpec(builtin="cruise", options={"earth": e}), id=f"cruise-{e}")
           for e in ("flat", "spherical")]
    return out + [pytest.param(ProblemSpec(file=f), id=os.path.basename(f)) for f in FILES]


def _mesh(rng, phases: int) -> OrbitGrid:
    meshes = []
    for _ in range(phases):
        S = int(rng.integers(1, 4))
        fr = rng.random(S) + 0.2
        meshes.append(PhaseMesh(fr / fr.sum(), rng.integers(1, 6, S)))
    return OrbitGrid(tuple(meshes))


def _scales(nlp, rng) -> np.ndarray:
    """Entry scales as vector_scales makes them: one per name, the same at every node."""
    L = nlp.layout
    return np.concatenate([rng.random(L.P) + 0.5, np.tile(rng.random(L.n_x) + 0.5, L.n),
                           np.tile(rng.random(L.n_u) + 0.5, L.n), rng.random(L.n_open) + 0.5,
                           rng.random(L.n_p) + 0.5])


@pytest.mark.parametrize("free_switched", [False, True], ids=["arcs", "free-switched"])
@pytest.mark.parametrize("spec", problems())
def test_the_assembled_hessian_is_casadis(spec, free_switched):
    problem = build_problem(spec)
    if free_switched and not problem.switched:
        pytest.skip("no switched symbol")
    rng = np.random.default_rng(7)
    levels = list(problem.levels) or [""]
    phases = 1 if free_switched else 2
    values = [problem.levels.get(levels[i % len(levels)], 0.0) if problem.switched else 0.0
              for i in range(phases)]
    nlp = PeriodicCollocationNLP(problem, _mesh(rng, phases), values, {}, free_switched=free_switched,
                                 build_solver=False)
    z_scale, g_scale, f_scale = _scales(nlp, rng), rng.random(nlp.lbg.size) + 0.5, 1.7
    zs, f, g, _, _ = nlp._symbolic_problem(z_scale)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
    lagrangian = lam_f * f / f_scale + ca.dot(lam_g, g / ca.DM(g_scale))
    reference = ca.Function("h", [zs, lam_f, lam_g], [ca.triu(ca.hessian(lagrangian, zs)[0])])
    mine = lagrangian_hessian(nlp, z_scale, g_scale, f_scale)
    for trial in range(3):
        z = 1.0 + 0.2 * rng.standard_normal(nlp.layout.size)
        lf, lg = rng.random() + 0.1, rng.standard_normal(g.shape[0])
        A = np.array(ca.densify(reference(z, lf, lg)))
        B = np.array(ca.densify(mine(z, [], lf, lg)))
        assert np.all(np.isfinite(A))
        # Round-off of the same sums, in another order.
        assert np.max(np.abs(A - B)) <= 1e-13 * max(1.0, np.max(np.abs(A))), trial
        # The assembled pattern holds every structural nonzero of CasADi's.
        assert set(zip(*np.nonzero(A))) <= set(zip(*np.nonzero(np.array(ca.densify(
            ca.DM(mine.sparsity_out(0), 1.0))))))
