"""Stored orbit solutions: one versioned .npz format, written atomically.

The file holds only numeric and string arrays (no pickles).  Per phase it
keeps the mesh, the ranges and states of the state points (including the
phase's end point), the controls at the collocation points and the costates.
It also holds the problem's identity (builtin or file with its sha256, the
parameters and the fingerprint of the symbolic problem), the design
parameters and the end values of the states whose end is not their start.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from .mesh import OrbitGrid, PhaseMesh
from .npzfile import CheckedNpz, NpzError
from .output import npz_bytes, write_atomic  # noqa: F401  (write_atomic re-exported: the one atomic writer)
from .records import RunRecord

FORMAT_NAME = "periodic-solution"
# The name files written before the tool was generic carry; they are read the same way.
LEGACY_FORMAT_NAMES = ("periodic-cruise-solution",)
FORMAT_VERSION = 3     # 2: the model's identity; 3: any PeriodicProblem (levels, design, X_end)


class SolutionFileError(ValueError):
    """A file that is missing, unreadable, truncated, foreign or of another version."""


@dataclass
class OrbitSolution:
    """A periodic orbit on a collocation grid.

    Attributes
    ----------
    problem : dict
        The problem's identity (problems.identity), checked when it is rebuilt.
    levels : list of str
        The switched symbol's level on each phase ("" without one).
    level_values : ndarray, shape (P,)
    durations : ndarray, shape (P,)
        Phase durations in the independent variable; the period is their sum.
    meshes : list of PhaseMesh
    X : ndarray, shape (n_x, n)
        States at the state points (cyclic: the orbit's end is point 0, shifted
        for shifted states, X_end for open ones).
    U : ndarray, shape (n_u, n)
        Controls at the collocation points.
    lam : ndarray, shape (n_x, n)
        Costates (H = ell + lam' f) at the collocation points.
    J : float
        The objective.
    X_end : ndarray, shape (n_open,)
        End values of the states with an open end (free or initial-only).
    design : dict
        Design parameter values.
    status : str
    record : RunRecord
        How it was computed (core/records.py).
    config_text : str
        The YAML that produced the run.
    along : dict of ndarray, shape (n,) each
        Optional along-orbit values at the grid points (H, H_T, ...).
    """

    problem: dict
    levels: list
    level_values: np.ndarray
    durations: np.ndarray
    meshes: list
    X: np.ndarray
    U: np.ndarray
    lam: np.ndarray
    J: float
    X_end: np.ndarray = field(default_factory=lambda: np.zeros(0))
    design: dict = field(default_factory=dict)
    status: str = "optimal"
    record: RunRecord = field(default_factory=RunRecord)
    config_text: str = ""
    along: dict = field(default_factory=dict)

    @property
    def grid(self) -> OrbitGrid:
        """The collocation grid of the meshes (built once per set of meshes: a summary asks
        for it a dozen times)."""
        key = tuple(id(m) for m in self.meshes)
        cached = self.__dict__.get("_grid")
        if cached is None or cached[0] != key:
            cached = self.__dict__["_grid"] = (key, OrbitGrid(tuple(self.meshes)))
        return cached[1]

    @property
    def period(self) -> float:
        return float(np.sum(self.durations))

    def ranges(self) -> np.ndarray:
        return self.grid.ranges(self.durations)


def orbit_end(problem, sol) -> np.ndarray:
    """The state at s = s_p: the start, shifted where a state is shifted, X_end where open."""
    open_states = [i for i, n in enumerate(problem.state_names) if not problem.boundary[n].closes]
    end = sol.X[:, 0] + problem.shift_vector()
    end[open_states] = sol.X_end
    return end


def _phase_slices(grid: OrbitGrid):
    k0 = 0
    for ph in grid.phases:
        yield slice(k0, k0 + ph.n_points)
        k0 += ph.n_points


def solution_arrays(sol: OrbitSolution) -> dict:
    """The arrays of the stored format."""
    if not sol.problem.get("fingerprint"):
        raise ValueError("a solution is stored only with its problem's identity (sol.problem)")
    grid = sol.grid
    r = grid.ranges(sol.durations)
    n = grid.n
    arrays = {
        "format": np.array(FORMAT_NAME),
        "format_version": np.array(FORMAT_VERSION),
        "problem_json": np.array(json.dumps(sol.problem, sort_keys=True)),
        "design_json": np.array(json.dumps(sol.design, sort_keys=True)),
        "stats_json": np.array(json.dumps(sol.record.to_dict(), sort_keys=True, default=float)),
        "config_yaml": np.array(sol.config_text),
        "status": np.array(sol.status),
        "levels": np.array(sol.levels),
        "level_values": np.asarray(sol.level_values, float),
        "phase_durations": np.asarray(sol.durations, float),
        "X_end": np.asarray(sol.X_end, float),
        "J": np.array(float(sol.J)),
        "n_phases": np.array(len(sol.meshes)),
        "along_range": r,
    }
    for name, values in sol.along.items():
        arrays[f"along_{name}"] = np.asarray(values, float)
    starts = np.concatenate([[0.0], np.cumsum(sol.durations)])
    for p, sl in enumerate(_phase_slices(grid)):
        end = sl.stop % n
        arrays[f"phase{p}_mesh_fractions"] = grid.phases[p].fractions
        arrays[f"phase{p}_mesh_degrees"] = grid.phases[p].degrees
        arrays[f"phase{p}_range"] = np.append(r[sl], starts[p + 1])
        arrays[f"phase{p}_states"] = np.hstack([sol.X[:, sl], sol.X[:, [end]]])
        arrays[f"phase{p}_controls"] = sol.U[:, sl]
        arrays[f"phase{p}_costates"] = np.hstack([sol.lam[:, sl], sol.lam[:, [end]]])
    return arrays


def solution_bytes(sol: OrbitSolution) -> bytes:
    """The solution.npz of a solution, as bytes."""
    return npz_bytes(solution_arrays(sol))


def save_solution(sol: OrbitSolution, path: str) -> None:
    """Store a solution atomically (a failed write leaves any old file intact)."""
    write_atomic(path, solution_bytes(sol))


MAX_PHASES = 10_000
MAX_DEGREE = 200          # LGR points in a segment (refinement stops at 12 by default)


def _open_checked(path: str) -> CheckedNpz:
    if not os.path.exists(path):
        raise SolutionFileError(f"{path}: no such file")
    try:
        z = CheckedNpz(path)
    except NpzError as exc:
        raise SolutionFileError(f"{path}: {exc}") from None
    except (OSError, ValueError, EOFError) as exc:
        raise SolutionFileError(f"{path}: not a readable solution file ({type(exc).__name__})") from None
    return z


def _check_format(z: CheckedNpz, path: str) -> None:
    try:
        foreign = z.text("format") not in (FORMAT_NAME,) + LEGACY_FORMAT_NAMES
    except (KeyError, NpzError):
        foreign = True
    if foreign:
        raise SolutionFileError(f"{path}: not a stored periodic orbit (key 'format' missing or foreign)")
    try:
        version = int(z.scalar("format_version", "iu"))
    except (KeyError, NpzError):
        raise SolutionFileError(f"{path}: key 'format_version' must be an integer scalar") from None
    if version != FORMAT_VERSION:
        raise SolutionFileError(
            f"{path}: key 'format_version' is {version}, this program reads version {FORMAT_VERSION}"
            + (" (written by an older version: run optimize again)" if 0 < version < FORMAT_VERSION else ""))


def _json_text(z: CheckedNpz, name: str, path: str, kind=dict):
    try:
        value = json.loads(z.text(name))
    except (ValueError, RecursionError):
        raise SolutionFileError(f"{path}: key {name!r} is not valid JSON") from None
    if not isinstance(value, kind):
        raise SolutionFileError(f"{path}: key {name!r} must hold a JSON {kind.__name__}")
    return value


def _read_meshes(z: CheckedNpz, path: str) -> list:
    P = int(z.scalar("n_phases", "iu"))
    if not 1 <= P <= MAX_PHASES:
        raise SolutionFileError(f"{path}: key 'n_phases' is {P}, expected 1 to {MAX_PHASES}")
    meshes = []
    for p in range(P):
        S = z.shape(f"phase{p}_mesh_fractions")
        if len(S) != 1:
            raise SolutionFileError(f"{path}: key 'phase{p}_mesh_fractions' must be 1-D")
        fr = z.get(f"phase{p}_mesh_fractions", S, "f")
        dg = z.get(f"phase{p}_mesh_degrees", S, "iu")
        if np.any(dg < 1) or np.any(dg > MAX_DEGREE):
            raise SolutionFileError(f"{path}: key 'phase{p}_mesh_degrees' must be 1 to {MAX_DEGREE}")
        try:
            meshes.append(PhaseMesh(fr, dg))
        except ValueError as exc:
            raise SolutionFileError(f"{path}: phase {p}'s mesh: {exc}") from None
    return meshes


def _read_phases(z: CheckedNpz, meshes: list, path: str) -> tuple:
    """States, controls and costates, their shapes checked against the meshes first."""
    n_x = z.shape("phase0_states")[0] if len(z.shape("phase0_states")) == 2 else -1
    n_u = z.shape("phase0_controls")[0] if len(z.shape("phase0_controls")) == 2 else -1
    if n_x < 1 or n_u < 0:
        raise SolutionFileError(f"{path}: keys 'phase0_states' and 'phase0_controls' must be 2-D")
    X, U, lam = [], [], []
    for p, mesh in enumerate(meshes):
        m = mesh.n_points
        z.get(f"phase{p}_range", (m + 1,), "f")
        X.append(z.get(f"phase{p}_states", (n_x, m + 1), "f")[:, :-1])
        U.append(z.get(f"phase{p}_controls", (n_u, m), "f"))
        lam.append(z.get(f"phase{p}_costates", (n_x, m + 1), "f")[:, :-1])
    return np.hstack(X), np.hstack(U), np.hstack(lam)


def load_solution(path: str) -> OrbitSolution:
    """Read a stored solution; raise SolutionFileError with a one-line reason.  Every
    array's declared shape is checked before it is read (core/npzfile.py), and
    nothing in the file is executed."""
    with _open_checked(path) as z:
        try:
            return _solution_from(z, path)
        except KeyError as exc:
            raise SolutionFileError(f"{path}: key {exc.args[0]!r} missing") from None
        except NpzError as exc:
            raise SolutionFileError(f"{path}: {exc}") from None


def _solution_from(z: CheckedNpz, path: str) -> OrbitSolution:
    _check_format(z, path)
    meshes = _read_meshes(z, path)
    P = len(meshes)
    X, U, lam = _read_phases(z, meshes, path)
    n = X.shape[1]
    along = {k[len("along_"):]: z.get(k, (n,), "f") for k in z.names()
             if k.startswith("along_") and k != "along_range"}
    z.get("along_range", (n,), "f")
    n_open = z.shape("X_end")
    if len(n_open) != 1 or n_open[0] > X.shape[0]:
        raise SolutionFileError(f"{path}: key 'X_end' must be 1-D with at most one value per state")
    design = _json_text(z, "design_json", path)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
               for v in design.values()):
        raise SolutionFileError(f"{path}: key 'design_json' must map names to finite numbers")
    sol = OrbitSolution(
        problem=_json_text(z, "problem_json", path),
        levels=[str(s) for s in z.get("levels", (P,), "U")],
        level_values=np.asarray(z.get("level_values", (P,), "fiu"), float),
        durations=np.asarray(z.get("phase_durations", (P,), "f"), float),
        meshes=meshes, X=X, U=U, lam=lam,
        J=float(z.scalar("J", "f")), X_end=np.asarray(z.get("X_end", n_open, "f"), float),
        design=design, status=z.text("status"),
        record=_record(z, path), config_text=z.text("config_yaml"),
        along=along,
    )
    _check_values(sol, path)
    return sol


def _record(z: CheckedNpz, path: str) -> RunRecord:
    data = _json_text(z, "stats_json", path)
    try:
        return RunRecord.from_dict(data)
    except (TypeError, ValueError, AttributeError):
        raise SolutionFileError(f"{path}: key 'stats_json' must hold a JSON object of the run's "
                                "record (core/records.py)") from None


def _check_values(sol: OrbitSolution, path: str) -> None:
    """Finite numbers where the orbit is, and positive phase durations."""
    for name, a in (("states", sol.X), ("controls", sol.U), ("costates", sol.lam),
                    ("phase_durations", sol.durations), ("level_values", sol.level_values),
                    ("X_end", sol.X_end), ("J", np.asarray(sol.J))):
        if not np.all(np.isfinite(a)):
            raise SolutionFileError(f"{path}: its {name} hold a value that is not a finite number")
    if np.any(sol.durations <= 0):
        raise SolutionFileError(f"{path}: key 'phase_durations' must be positive, got "
                                f"{[float(v) for v in sol.durations]}")
