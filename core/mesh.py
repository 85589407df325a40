"""The collocation grid of a multiple-phase periodic orbit (problem-free, numpy only).

A phase is one bang-bang thrust arc.  Each phase is split into segments;
each segment of degree N carries N LGR collocation points.  The state
point at the end of a segment is the first point of the next segment, and
the end of the last phase is the start of the first phase (periodicity), so
the orbit has exactly as many state points as collocation points.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .lgr import lgr_differentiation_matrix, lgr_nodes, interpolation_matrix, state_points


@dataclass(frozen=True)
class PhaseMesh:
    """Segments of one phase.

    Attributes
    ----------
    fractions : ndarray, shape (S,)
        Segment lengths as fractions of the phase duration; they sum to 1.
    degrees : ndarray of int, shape (S,)
        Number of LGR collocation points in each segment.
    """

    fractions: np.ndarray
    degrees: np.ndarray

    @classmethod
    def uniform(cls, segments: int, degree: int) -> "PhaseMesh":
        if int(segments) != segments or segments < 1:
            raise ValueError(f"segments must be a positive integer, got {segments!r}")
        if int(degree) != degree or degree < 1:
            raise ValueError(f"degree must be a positive integer, got {degree!r}")
        return cls(np.full(int(segments), 1.0 / segments), np.full(int(segments), int(degree)))

    @classmethod
    def with_breaks(cls, segments: int, degree: int, breaks) -> "PhaseMesh":
        """About `segments` segments whose boundaries include the fractions `breaks`: each
        piece between two breaks gets a share of the segments by its length (one at least)."""
        edges = np.concatenate([[0.0], np.asarray(breaks, float), [1.0]])
        pieces = np.diff(edges)
        counts = np.maximum(1, np.round(pieces * segments)).astype(int)
        fractions = np.concatenate([np.full(k, w / k) for k, w in zip(counts, pieces)])
        fractions /= fractions.sum()
        return cls(fractions, np.full(fractions.size, int(degree)))

    def __post_init__(self):
        fr = np.asarray(self.fractions, dtype=float)
        dg = np.asarray(self.degrees, dtype=int)
        if fr.ndim != 1 or fr.size == 0 or fr.shape != dg.shape:
            raise ValueError("fractions and degrees must be equal-length, non-empty 1-D arrays")
        if np.any(fr <= 0) or abs(fr.sum() - 1.0) > 1e-12:
            raise ValueError("segment fractions must be positive and sum to 1")
        if np.any(dg < 1):
            raise ValueError("segment degrees must be >= 1")
        object.__setattr__(self, "fractions", fr / fr.sum())
        object.__setattr__(self, "degrees", dg)

    @property
    def n_points(self) -> int:
        return int(self.degrees.sum())

    @property
    def boundaries(self) -> np.ndarray:
        """Segment boundaries as fractions of the phase, shape (S + 1,)."""
        return np.concatenate([[0.0], np.cumsum(self.fractions)])


def _summed_triplets(rows, cols, vals, n: int) -> tuple:
    """Triplets sorted by (row, col) with duplicates summed (n == 1 aliases a segment's end
    onto its start) and exact zeros dropped."""
    key = rows.astype(np.int64) * n + cols
    order = np.argsort(key, kind="stable")
    key, vals = key[order], vals[order]
    first = np.r_[True, key[1:] != key[:-1]]
    summed = np.add.reduceat(vals, np.flatnonzero(first))
    key = key[first]
    keep = summed != 0.0
    return key[keep] // n, key[keep] % n, summed[keep]


@dataclass(frozen=True)
class OrbitGrid:
    """Nodes, weights and the cyclic differentiation matrix of a whole orbit.

    Attributes
    ----------
    phases : tuple of PhaseMesh
    n : int
        Number of collocation (= state) points.
    phase_index : ndarray of int, shape (n,)
        Phase of each point.
    segment_fraction : ndarray, shape (n,)
        Length of the point's segment as a fraction of its phase.
    weights : ndarray, shape (n,)
        LGR weight of each point on its segment's reference interval [-1, 1].
    phase_position : ndarray, shape (n,)
        Position of each point within its phase, in [0, 1).
    D_triplets : (rows, cols, values)
        The nonzeros of the cyclic differentiation matrix D (the property D gives it
        dense): (D @ X)[k] is dX/dtau at point k of its segment, using the state points
        of that segment and the first point of the next one (cyclic).  Their number is
        linear in n; the NLP builds a CasADi sparse matrix from them (scipy.sparse would
        cost 0.1 s to import).
    wrap : ndarray, shape (n,)
        The part of column 0 of D that multiplies the orbit's end point (the last
        segment's +1 point, identified with point 0 for a periodic state); a state
        whose end is not its start uses D - wrap e_0' plus wrap times its end value.
    """

    phases: tuple
    n: int = field(init=False)
    phase_index: np.ndarray = field(init=False)
    segment_fraction: np.ndarray = field(init=False)
    weights: np.ndarray = field(init=False)
    phase_position: np.ndarray = field(init=False)
    segment_index: np.ndarray = field(init=False)
    D_triplets: tuple = field(init=False)
    wrap: np.ndarray = field(init=False)

    def __post_init__(self):
        if len(self.phases) == 0:
            raise ValueError("an orbit needs at least one phase")
        degrees = np.concatenate([np.asarray(ph.degrees, int) for ph in self.phases])
        fractions = np.concatenate([np.asarray(ph.fractions, float) for ph in self.phases])
        starts = np.concatenate([ph.boundaries[:-1] for ph in self.phases])
        seg_phase = np.concatenate([np.full(len(ph.degrees), p) for p, ph in enumerate(self.phases)])
        k0 = np.concatenate([[0], np.cumsum(degrees)[:-1]])
        n = int(degrees.sum())
        seg_of_point = np.repeat(np.arange(degrees.size), degrees)
        local = np.arange(n) - k0[seg_of_point]             # the point's index in its segment
        tau, w = np.empty(n), np.empty(n)
        rows, cols, vals = [], [], []
        for N in np.unique(degrees):                       # one vectorized pass per degree
            at = degrees == N
            pts = at[seg_of_point]
            t_N, w_N = lgr_nodes(int(N))
            tau[pts], w[pts] = np.asarray(t_N)[local[pts]], np.asarray(w_N)[local[pts]]
            i, j = np.meshgrid(np.arange(N), np.arange(N + 1), indexing="ij")
            base = k0[at][:, None]
            rows.append((base + i.ravel()).ravel())
            cols.append((base + j.ravel()).ravel())
            vals.append(np.tile(lgr_differentiation_matrix(int(N)).ravel(), int(at.sum())))
        rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        wrap = np.zeros(n)
        wrap[rows[cols == n]] = vals[cols == n]    # the last segment's +1 point: the orbit's end
        frac = fractions[seg_of_point]
        for name, value in (("n", n), ("phase_index", seg_phase[seg_of_point]), ("segment_fraction", frac),
                            ("weights", w), ("phase_position", starts[seg_of_point] + frac * (tau + 1.0) / 2.0),
                            ("segment_index", seg_of_point), ("wrap", wrap),
                            ("D_triplets", _summed_triplets(rows, cols % n, vals, n))):
            object.__setattr__(self, name, value)

    @property
    def D(self) -> np.ndarray:
        """The differentiation matrix, dense, shape (n, n): for tests and small grids only (the
        NLP uses D_triplets, whose size is linear in n)."""
        rows, cols, vals = self.D_triplets
        D = np.zeros((self.n, self.n))
        D[rows, cols] = vals
        return D

    @property
    def n_phases(self) -> int:
        return len(self.phases)

    def ranges(self, durations: np.ndarray) -> np.ndarray:
        """Scaled range r_bar of every point for given phase durations, shape (n,)."""
        durations = np.asarray(durations, dtype=float)
        starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
        return starts[self.phase_index] + self.phase_position * durations[self.phase_index]

    def dtau_scale(self, durations):
        """d r_bar / d tau at every point: half the segment length, shape (n,)."""
        return 0.5 * self.segment_fraction * np.asarray(durations)[self.phase_index]

    def segments(self):
        """Yield (phase, first point index, degree, fraction, start fraction) per segment."""
        k0 = 0
        for p, ph in enumerate(self.phases):
            for s, (frac, N) in enumerate(zip(ph.fractions, ph.degrees)):
                yield p, k0, int(N), float(frac), float(ph.boundaries[s])
                k0 += int(N)

    def interpolate(self, values: np.ndarray, durations, r_query, end=None) -> np.ndarray:
        """Evaluate the piecewise collocation polynomials at ranges `r_query`.

        Parameters
        ----------
        values : ndarray, shape (m, n)
            Values at the state points (cyclic: the end of the orbit is point 0).
        durations : array_like, shape (P,)
        r_query : array_like, shape (q,)
            Ranges, taken modulo the period.
        end : array_like, shape (m,), optional
            The value at the end of the orbit when it is not values[:, 0] (a shifted
            or open state).

        Returns
        -------
        ndarray, shape (m, q)
        """
        return _piecewise_interpolate(self, values, durations, r_query, collocated=False, end=end)


def interpolate_collocated(grid: OrbitGrid, values: np.ndarray, durations, r_query) -> np.ndarray:
    """Evaluate quantities known only at collocation points (controls, costates).

    Within each segment the N collocation values are interpolated by the
    polynomial of degree N - 1 through them (extrapolated up to the segment
    end).

    Parameters
    ----------
    values : ndarray, shape (m, n)
    durations : array_like, shape (P,)
    r_query : array_like, shape (q,)

    Returns
    -------
    ndarray, shape (m, q)
    """
    return _piecewise_interpolate(grid, values, durations, r_query, collocated=True)


def _piecewise_interpolate(grid: OrbitGrid, values, durations, r_query, collocated: bool, end=None):
    """Walk the segments and evaluate each one's Lagrange polynomial at the queries in it.

    collocated=False: the polynomial of degree N through the N + 1 state points;
    collocated=True: the one of degree N - 1 through the N collocation points.
    """
    values = np.atleast_2d(values)
    durations = np.asarray(durations, dtype=float)
    period = durations.sum()
    r_query = np.atleast_1d(np.asarray(r_query, dtype=float))
    # Ranges past the period wrap around, except the end itself (r = s_p), which is the
    # end of the last segment (not always the start: shifted and open states).
    r_query = np.where(np.abs(r_query - period) <= 1e-14 * period, period, np.mod(r_query, period))
    starts = np.concatenate([[0.0], np.cumsum(durations)])
    out = np.full((values.shape[0], r_query.size), np.nan)
    done = np.zeros(r_query.size, dtype=bool)
    segs = list(grid.segments())
    a = np.array([starts[p] + start * durations[p] for p, _, _, _, start in segs])
    b = a + np.array([frac * durations[p] for p, _, _, frac, _ in segs])
    b[-1] = period              # the last segment ends at the period exactly (no round-off gap)
    # Each query in the first segment that holds it: the first whose end is not before it
    # (one search, not a pass over every query per segment).
    which = np.minimum(np.searchsorted(b, r_query, side="left"), len(segs) - 1)
    held = (a[which] <= r_query) & (r_query <= b[which])
    order = np.argsort(which, kind="stable")
    cuts = np.flatnonzero(np.diff(which[order])) + 1
    for group in np.split(order, cuts):
        if group.size == 0:
            continue
        k = int(which[group[0]])
        group = group[held[group]]
        if group.size == 0:
            continue
        _, k0, N, _, _ = segs[k]
        tau = 2.0 * (r_query[group] - a[k]) / (b[k] - a[k]) - 1.0
        if collocated:
            out[:, group] = values[:, k0:k0 + N] @ interpolation_matrix(lgr_nodes(N)[0], tau).T
        else:
            pts = values[:, [(k0 + j) % grid.n for j in range(N + 1)]]
            if end is not None and k0 + N == grid.n:
                pts = pts.copy()
                pts[:, -1] = end
            out[:, group] = pts @ interpolation_matrix(state_points(N), tau).T
        done[group] = True
    if not np.all(done):
        raise ValueError(f"interpolation outside the orbit at ranges {r_query[~done][:3]}")
    return out
