"""Finding the switch structure of an orbit.

A single-phase NLP treats the thrust as a bounded control; since the
Hamiltonian is linear in T, the solution is bang-bang and shows its arcs.
The switches are read off the switching function H_T = dH/dT evaluated
with the costates estimated from the multipliers: each sign change of H_T
between two grid points is refined to a root of its collocation
interpolant.  The thresholded thrust only serves as a cross-check.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.mesh import OrbitGrid, interpolate_collocated
from .nlp import Guess, NLPResult


@dataclass
class Switch:
    """One thrust switch of the detected structure.

    Attributes
    ----------
    range : float
        Scaled range of the switch in the detection solution.
    from_level, to_level : str
    located_by : str
        How the range was found.
    """

    range: float
    from_level: str
    to_level: str
    located_by: str


@dataclass
class Structure:
    """The arcs of an orbit, starting at the switch into the first max arc.

    Attributes
    ----------
    levels : list of str
        Level of the switched symbol on each arc.
    durations : ndarray, shape (P,)
        Arc lengths (scaled range) in the detection solution.
    switches : list of Switch
        Switch k ends arc k-1 and starts arc k (switch 0 is the start).
    offset : float
        Range of switch 0 in the detection solution.
    period : float
    dropped_arcs : list of dict
        Arcs shorter than the resolvable minimum, merged into their neighbours.
    rapid_switching : list of dict
        Intervals with many switches close together (a possible singular arc).
    interior_switched_points : int
        Grid points where the switched symbol is strictly between its levels.
    switched_agrees : bool
        The thresholded level agrees with the sign of H_T on every arc.
    """

    levels: list
    durations: np.ndarray
    switches: list
    offset: float
    period: float
    dropped_arcs: list = field(default_factory=list)
    rapid_switching: list = field(default_factory=list)
    interior_switched_points: int = 0
    switched_agrees: bool = True

    def as_summary(self, final_durations=None) -> list:
        """One entry per arc: the level, where the detection put it, how, and the result."""
        out = []
        for k, level in enumerate(self.levels):
            sw = self.switches[k]
            entry = {"level": level, "detected_start": float(sw.range),
                     "detected_duration": float(self.durations[k]),
                     "switch_located_by": sw.located_by}
            if final_durations is not None:
                entry["duration"] = float(final_durations[k])
            out.append(entry)
        return out


def _switching_values(problem, res: NLPResult) -> np.ndarray:
    n = res.X.shape[1]
    P = np.repeat(np.asarray(res.p, float)[:, None], n, axis=1)
    return np.array(problem.switching_function.map(n)(res.X, res.U, res.lam, P,
                                                      res.T_nodes[None, :])).ravel()


def locate_switches(grid: OrbitGrid, durations, H_T: np.ndarray, low: str = "min",
                    high: str = "max") -> list:
    """Ranges and directions of the sign changes of H_T around the orbit.

    Returns a list of (range, level after the switch, how it was located,
    index of the grid point before it).
    """
    from core.roots import brent_root

    durations = np.asarray(durations, float)
    r = grid.ranges(durations)
    period = float(np.sum(durations))
    n = grid.n
    out = []
    for k in range(n):
        a, b = H_T[k], H_T[(k + 1) % n]
        if a == 0 or np.sign(a) == np.sign(b):
            continue
        ra, rb = r[k], r[(k + 1) % n] + (period if k == n - 1 else 0.0)
        fun = lambda rr: float(interpolate_collocated(grid, H_T[None, :], durations, [rr])[0, 0])
        located = "root of H_T (costates from multipliers) on its collocation interpolant"
        try:
            if fun(ra) * fun(rb) < 0:
                root = brent_root(fun, ra, rb)
            else:
                raise ValueError
        except ValueError:
            root = ra + (rb - ra) * a / (a - b)
            located = "linear interpolation of H_T between grid points"
        # H_T < 0 calls for the highest level (Eq. 35): a change from - to + ends its arc.
        to_level = low if b > 0 else high
        out.append((float(np.mod(root, period)), to_level, located, int(k)))
    return out


def structure_from_solution(problem, grid: OrbitGrid, res: NLPResult,
                            min_arc_fraction: float = 0.02,
                            rapid_window_fraction: float = 0.1) -> Structure:
    """Read the arc structure off a free-switched solution.

    An autonomous orbit is rotated to start at a switch.  Where a state fixes the start
    (a pinned position), s = 0 stays where the pin puts it: the arcs run from s = 0, and
    the last continues the first across the period's end (a wrapped list).
    """
    low, high = problem.extreme_levels
    keep_start = any(b.fixes_start for b in problem.boundary.values())
    return structure_from_switching(grid, res.durations, _switching_values(problem, res), res.T_nodes,
                                    problem.levels[low], problem.levels[high], min_arc_fraction,
                                    rapid_window_fraction, names=(low, high), keep_start=keep_start)


def rapid_switching(sw: list, period: float, window_fraction: float) -> list:
    """Windows with more than three switches (a possible singular arc)."""
    rapid = []
    ranges = np.array([s[0] for s in sw])
    window = window_fraction * period
    for i in range(len(sw)):
        inside = np.sum(np.mod(ranges - ranges[i], period) < window)
        if inside > 3:
            rapid.append({"from": float(ranges[i]), "to": float(ranges[i] + window),
                          "switches": int(inside)})
    return rapid


def merge_short_arcs(sw: list, period: float, min_arc_fraction: float) -> list:
    """Drop (in place) arcs too short to resolve; their neighbours merge.  Returns them."""
    dropped = []
    changed = True
    while changed and len(sw) > 2:
        changed = False
        for i in range(len(sw)):
            length = np.mod(sw[(i + 1) % len(sw)][0] - sw[i][0], period)
            if length < min_arc_fraction * period:
                dropped.append({"level": sw[i][1], "starts_at": sw[i][0], "duration": float(length)})
                # The arc and its two switches vanish.
                for j in sorted({i, (i + 1) % len(sw)}, reverse=True):
                    del sw[j]
                changed = True
                break
    return dropped


def structure_from_switching(grid: OrbitGrid, durations, H_T: np.ndarray, T_nodes: np.ndarray,
                             T_min: float, T_max: float, min_arc_fraction: float = 0.02,
                             rapid_window_fraction: float = 0.1, names=("min", "max"),
                             keep_start: bool = False) -> Structure:
    """The arcs from the switching function H_T at the grid points.

    Parameters
    ----------
    H_T : ndarray, shape (n,)
        Switching function at the grid points (costates from multipliers).
    T_nodes : ndarray, shape (n,)
        The NLP's switched symbol at the grid points (a cross-check only).
    T_min, T_max : float
        The lowest and highest level, named names = (low, high).
    keep_start : bool
        Arcs from s = 0 (the first and the last then share a level) instead of from the
        switch into the first arc of the highest level.
    """
    low, high = names
    durations = np.asarray(durations, float)
    period = float(np.sum(durations))
    sw = locate_switches(grid, durations, H_T, low, high)
    span = T_max - T_min
    interior = int(np.sum((T_nodes > T_min + 1e-3 * span) & (T_nodes < T_max - 1e-3 * span)))
    if not sw:
        level = high if np.mean(T_nodes) > 0.5 * (T_max + T_min) else low
        return Structure([level], np.array([period]),
                         [Switch(0.0, level, level, "no sign change of H_T")], 0.0, period,
                         interior_switched_points=interior)
    sw.sort(key=lambda s: s[0])
    rapid = rapid_switching(sw, period, rapid_window_fraction)
    dropped = merge_short_arcs(sw, period, min_arc_fraction)
    if keep_start:
        levels, ends, switches, offset = _arcs_from_start(sw, period)
    else:
        levels, ends, switches, offset = _arcs_from_first_high(sw, period, high)
    # Cross-check against the thresholded thrust in the middle of each arc.
    agrees = True
    r_nodes = np.mod(grid.ranges(durations) - offset, period)
    edges = np.concatenate([[0.0], np.cumsum(ends)])
    for k, level in enumerate(levels):
        inner = (r_nodes > edges[k] + 0.1 * ends[k]) & (r_nodes < edges[k + 1] - 0.1 * ends[k])
        if np.any(inner):
            mean = np.mean(T_nodes[inner])
            if (mean > 0.5 * (T_max + T_min)) != (level == high):
                agrees = False
    return Structure(levels, np.array(ends), switches, float(offset), period, dropped, rapid,
                     interior, agrees)


def _arcs_from_first_high(sw: list, period: float, high: str) -> tuple:
    """(levels, arc lengths, switches, offset), starting at the switch into the first arc of
    the highest level."""
    starts = [i for i, s in enumerate(sw) if s[1] == high] or [0]
    i0 = starts[0]
    sw = sw[i0:] + sw[:i0]
    levels = [s[1] for s in sw]
    ends = [np.mod(sw[(i + 1) % len(sw)][0] - sw[i][0], period) for i in range(len(sw))]
    ends = [e if e > 0 else period for e in ends]
    switches = [Switch(s[0], levels[i - 1], levels[i], s[2]) for i, s in enumerate(sw)]
    return levels, ends, switches, float(sw[0][0])


def _arcs_from_start(sw: list, period: float) -> tuple:
    """(levels, arc lengths, switches, offset 0), the arcs in order from s = 0.  The arc
    around s = 0 is split there: it opens and closes the list (same level)."""
    inside = sw[-1][1]                           # the level in force across s = 0
    edges = [0.0] + [s[0] for s in sw] + [period]
    levels = [inside] + [s[1] for s in sw]
    how = ["s = 0 (a state fixes the start)"] + [s[2] for s in sw]
    arcs = [(levels[k], edges[k + 1] - edges[k], edges[k], how[k]) for k in range(len(levels))
            if edges[k + 1] - edges[k] > 1e-9 * period]
    levels = [a[0] for a in arcs]
    switches = [Switch(a[2], levels[k - 1] if k else levels[-1], a[0], a[3]) for k, a in enumerate(arcs)]
    return levels, [a[1] for a in arcs], switches, 0.0


def rotated_guess(problem, grid_from: OrbitGrid, res: NLPResult, structure: Structure,
                  grid_to: OrbitGrid) -> Guess:
    """The detection solution on the multiple-phase grid, starting at switch 0.

    A shifted state gains its shift where the rotated range wraps past the period.
    """
    period = structure.period
    r_to = grid_to.ranges(structure.durations)
    wrapped = r_to + structure.offset >= period
    r_from = np.mod(r_to + structure.offset, period)
    X = grid_from.interpolate(res.X, res.durations, r_from)
    X = X + np.outer(problem.shift_vector(), wrapped)
    U = interpolate_collocated(grid_from, res.U, res.durations, r_from)
    lam = interpolate_collocated(grid_from, res.lam, res.durations, r_from)
    mu = -lam * grid_to.weights[None, :] / period
    return Guess(structure.durations.copy(), X, U, p=np.asarray(res.p, float),
                 lam_g=mu.ravel(order="F"))
