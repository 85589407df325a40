"""A family on disk: family.npz, family.csv, summary.json and crossings/<k>/, written atomically."""
from __future__ import annotations

import csv
import io
import json
import os

import numpy as np

from problems import identity
from core.output import json_bytes, npz_bytes, write_atomic
from core.solution import save_solution
from verify.store import orbit_to_solution
from .continuation import Member, member_look, numeric_extras
from .result import FAMILY_FORMAT, FAMILY_VERSION, FamilyResult


def member_extras(run: FamilyResult, m: Member) -> dict:
    """The problem's summary values of a member, computed when it was traced."""
    if m.extras is None:
        _, _, view = member_look(run.hs, m.y0, m.durations, run.level_values)
        m.extras = numeric_extras(run.hs.problem, view)
    return m.extras


def _numeric_extras(run: FamilyResult) -> list:
    names = []
    for m in run.members:
        for k in member_extras(run, m):
            if k not in names and k != run.label:
                names.append(k)
    return names


def family_arrays(run: FamilyResult) -> dict:
    ms = run.members
    ev = np.array([m.eigenvalues for m in ms])
    arrays = {
        "format": np.array(FAMILY_FORMAT), "format_version": np.array(FAMILY_VERSION),
        "problem_json": np.array(json.dumps(identity(run.hs.problem), sort_keys=True)),
        "label_name": np.array(run.label), "label": np.array([m.label for m in ms]),
        "index": np.array([m.index for m in ms]), "s": np.array([m.s for m in ms]),
        "branch": np.array([m.branch for m in ms]),
        "levels": np.array(run.levels),
        "level_values": np.asarray(run.level_values, float),
        "H": np.array([m.H for m in ms]), "J": np.array([m.J for m in ms]),
        "period": np.array([m.period for m in ms]),
        "arc_lengths": np.array([m.durations for m in ms]),
        "switch_ranges": np.array([m.switch_ranges for m in ms]),
        "y0": np.array([m.y0 for m in ms]),
        "min_H_uu": np.array([m.min_H_uu for m in ms]),
        "eigenvalues_real": ev.real, "eigenvalues_imag": ev.imag,
        "closure": np.array([m.closure for m in ms]),
        "H_variation": np.array([m.H_variation for m in ms]),
        "newton_iterations": np.array([m.newton_iterations for m in ms]),
        "member_tests": np.array([m.verdict or "" for m in ms]),
        "events_json": np.array(json.dumps(run.events)),
        "crossing_label": np.array([c.label for c in run.crossings]),
        "crossing_J": np.array([c.orbit.J for c in run.crossings]),
        "crossing_H": np.array([c.orbit.H for c in run.crossings]),
    }
    for k in _numeric_extras(run):
        arrays[f"extra_{k}"] = np.array([member_extras(run, m).get(k, np.nan) for m in ms])
    return arrays


def family_csv(run: FamilyResult) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    ms = run.members
    P, n_ev = len(ms[0].durations), len(ms[0].eigenvalues)
    extras = _numeric_extras(run)
    label = [run.label] if run.label != "period" else []      # the default label is the period
    w.writerow(["index", "s", "H", "J", "H_minus_J", "period"] + [f"arc{k}" for k in range(P)]
               + [f"switch{k}" for k in range(P - 1)] + label + extras
               + ["min_H_uu", "closure", "H_variation", "newton_iterations"]
               + [f"eig{k}_{p}" for k in range(n_ev) for p in ("re", "im")] + ["member_tests"])
    for m in ms:
        ex = member_extras(run, m)
        w.writerow([m.index, f"{m.s:.10g}", f"{m.H:.15g}", f"{m.J:.15g}", f"{m.H - m.J:.6e}",
                    f"{m.period:.15g}"] + [f"{d:.15g}" for d in m.durations]
                   + [f"{v:.15g}" for v in m.switch_ranges] + [f"{m.label:.10g}" for _ in label]
                   + [f"{ex.get(k, float('nan')):.10g}" for k in extras]
                   + [f"{m.min_H_uu:.6g}", f"{m.closure:.3e}", f"{m.H_variation:.3e}",
                      m.newton_iterations]
                   + [f"{v:.12g}" for z in m.eigenvalues for v in (z.real, z.imag)]
                   + [m.verdict or ""])
    return buf.getvalue()


def write_family(run: FamilyResult, cfg, out: str) -> dict:
    """Write family.npz, family.csv, crossings/<k>/ and summary.json atomically."""
    os.makedirs(out, exist_ok=True)
    write_atomic(os.path.join(out, "family.npz"), npz_bytes(family_arrays(run)))
    write_atomic(os.path.join(out, "family.csv"), family_csv(run).encode())
    summary = run.to_dict()
    for c, entry in zip(run.crossings, summary["crossings"]):
        d = os.path.join(out, "crossings", str(c.index))
        sol = orbit_to_solution(run.hs, c.orbit, extra={"family": cfg.name,
                                                        "between_members": list(c.between)},
                                config_text=cfg.text)
        save_solution(sol, os.path.join(d, "solution.npz"))
        write_atomic(os.path.join(d, "verification.json"), json_bytes(c.report.to_dict()))
        entry["solution"] = os.path.join(d, "solution.npz")
    write_atomic(os.path.join(out, "summary.json"), json_bytes(summary))
    return summary
