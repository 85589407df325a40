"""The Hessian of the NLP's Lagrangian, assembled node by node (linear in the mesh).

Letting CasADi differentiate the whole NLP twice costs time that grows with the square of
the points: the phase durations (and design parameters) enter every node, and the
sparsity of a Hessian with such dense rows is found by propagation sweeps over the whole
graph.  But the Lagrangian is a sum of node terms plus a small global one:

    L = sigma (mayer(p, T) + sum_k dr_k w_k ell_k / T) - sum_k lam_k' F_k dr_k + sum_k mu_k' G_k

with dr_k = c_k' d (a node's share of its phase duration) and T = 1' d; everything else in
the NLP (D X, the boundary terms, the period row) is linear.  Each node term depends only on
its own states and controls, the durations and the design parameters.  So the Hessian of
one node term is differentiated once, on a dozen symbols, mapped over the nodes, and its
entries are summed into the global pattern, whose nonzeros are known from the layout.
Ipopt gets it as nlpsol's hess_lag; its values equal CasADi's own (tested).
"""
from __future__ import annotations

import casadi as ca
import numpy as np


def _nonzeros(H):
    return ca.vertcat(*H.nonzeros()) if H.nnz() else ca.SX(0, 1)


def _node_hessian(nlp, z_scale: np.ndarray, f_scale: float):
    """(Function of one node's scaled variables and multipliers -> its Lagrangian's triu
    Hessian nonzeros, the local rows and columns of those nonzeros)."""
    pr, L, sl = nlp.problem, nlp.layout, nlp.layout.slices
    n_x, n_u, P, n_p = pr.n_x, L.n_u, L.P, L.n_p
    s_x = z_scale[sl["X"]][:n_x]
    s_u = z_scale[sl["U"]][:n_u]
    s_d, s_p = z_scale[sl["durations"]], z_scale[sl["p"]]
    xs, us, ds, ps = (ca.SX.sym(k, m) for k, m in (("x", n_x), ("u", n_u), ("d", P), ("p", n_p)))
    lam, mu = ca.SX.sym("lam", n_x), ca.SX.sym("mu", pr.g_path.numel())
    sigma, c, w, T_level = ca.SX.sym("sigma"), ca.SX.sym("c", P), ca.SX.sym("w"), ca.SX.sym("T")
    x, u, d, p = xs * s_x, us * s_u, ds * s_d, ps * s_p
    if nlp.free_switched:
        lo, hi = (pr.levels[k] for k in pr.extreme_levels)
        T = lo + (hi - lo) * u[pr.n_u]
    else:
        T = T_level
    u_smooth = u[:pr.n_u]
    dr, period = ca.dot(c, d), ca.sum1(d)
    Lk = (sigma / f_scale) * dr * w * pr.running_cost(x, u_smooth, p, T) / period \
        - ca.dot(lam, pr.dynamics(x, u_smooth, p, T)) * dr
    if mu.numel():
        Lk += ca.dot(mu, pr.path_function(x, u_smooth, p, T))
    v = ca.vertcat(xs, us, ds, ps)
    H = ca.triu(ca.hessian(Lk, v)[0])
    rows, cols = H.sparsity().get_triplet()
    fun = ca.Function("node_hessian", [v, lam, mu, sigma, c, w, T_level], [_nonzeros(H)])
    return fun, np.asarray(rows, int), np.asarray(cols, int)


def _mayer_hessian(nlp, z_scale: np.ndarray, f_scale: float):
    pr, sl = nlp.problem, nlp.layout.slices
    ds, ps, sigma = ca.SX.sym("d", nlp.layout.P), ca.SX.sym("p", nlp.layout.n_p), ca.SX.sym("sigma")
    d, p = ds * z_scale[sl["durations"]], ps * z_scale[sl["p"]]
    v = ca.vertcat(ds, ps)
    H = ca.triu(ca.hessian((sigma / f_scale) * pr.mayer_function(p, ca.sum1(d)), v)[0])
    rows, cols = H.sparsity().get_triplet()
    fun = ca.Function("mayer_hessian", [v, sigma], [_nonzeros(H)])
    return fun, np.asarray(rows, int), np.asarray(cols, int)


def _node_indices(nlp) -> np.ndarray:
    """Global index of every local variable of every node, shape (n, n_local)."""
    L, sl = nlp.layout, nlp.layout.slices
    k = np.arange(L.n)[:, None]
    x = sl["X"].start + k * L.n_x + np.arange(L.n_x)[None, :]
    u = sl["U"].start + k * L.n_u + np.arange(L.n_u)[None, :]
    d = np.broadcast_to(sl["durations"].start + np.arange(L.P), (L.n, L.P))
    p = np.broadcast_to(sl["p"].start + np.arange(L.n_p), (L.n, L.n_p))
    return np.hstack([x, u, d, p])


def lagrangian_hessian(nlp, z_scale: np.ndarray, g_scale: np.ndarray, f_scale: float) -> ca.Function:
    """nlpsol's hess_lag for the scaled NLP of `nlp`: (x, p, lam_f, lam_g) -> triu(H)."""
    pr, L, sl, grid = nlp.problem, nlp.layout, nlp.layout.slices, nlp.grid
    N, n, n_g = L.size, L.n, pr.g_path.numel()
    node_fun, r_loc, c_loc = _node_hessian(nlp, z_scale, f_scale)
    mayer_fun, r_may, c_may = _mayer_hessian(nlp, z_scale, f_scale)
    idx = _node_indices(nlp)
    gr, gc = idx[:, r_loc].ravel(), idx[:, c_loc].ravel()               # node-major order
    dp = np.concatenate([np.arange(sl["durations"].start, sl["durations"].stop),
                         np.arange(sl["p"].start, sl["p"].stop)])
    gr, gc = np.concatenate([gr, dp[r_may]]), np.concatenate([gc, dp[c_may]])
    gr, gc = np.minimum(gr, gc), np.maximum(gr, gc)                      # the upper triangle
    # The pattern in CasADi's column-major nonzero order, each contribution's place in it
    # (the durations' and design parameters' entries get one from every node: summed).
    keys = gc.astype(np.int64) * N + gr
    unique = np.unique(keys)
    where = np.searchsorted(unique, keys)
    sp = ca.Sparsity.triplet(N, N, (unique % N).tolist(), (unique // N).tolist())
    assemble = ca.DM(ca.Sparsity.triplet(sp.nnz(), where.size, where.tolist(),
                                         list(range(where.size))), 1.0)
    x, lam_f, lam_g = ca.MX.sym("x", N), ca.MX.sym("lam_f"), ca.MX.sym("lam_g", nlp.lbg.size)
    lam_s = lam_g / ca.DM(g_scale)
    V = ca.horzcat(ca.reshape(x[sl["X"]], L.n_x, n).T, ca.reshape(x[sl["U"]], L.n_u, n).T,
                   ca.repmat(x[sl["durations"]].T, n, 1), ca.repmat(x[sl["p"]].T, n, 1)).T
    lam_def = ca.reshape(lam_s[:pr.n_x * n], pr.n_x, n)
    mu = ca.reshape(lam_s[pr.n_x * n:pr.n_x * n + n_g * n], n_g, n)
    c = np.zeros((L.P, n))
    c[grid.phase_index, np.arange(n)] = 0.5 * grid.segment_fraction
    T = ca.DM(np.zeros(n) if nlp.free_switched else nlp.level_values[grid.phase_index]).T
    H_nodes = node_fun.map(n)(V, lam_def, mu, ca.repmat(lam_f, 1, n), ca.DM(c),
                              ca.DM(grid.weights).T, T)
    H_mayer = mayer_fun(ca.vertcat(x[sl["durations"]], x[sl["p"]]), lam_f)
    values = ca.mtimes(assemble, ca.vertcat(ca.vec(H_nodes), H_mayer))
    H = ca.MX(sp, values)
    return ca.Function("nlp_hess_l", [x, ca.MX.sym("p", 0), lam_f, lam_g], [H],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
