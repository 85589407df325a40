"""A trace in a parameter on disk: family.csv, family.npz, summary.json and
members/<k>/solution.npz (every member: a later run can start from any of them), each
written atomically."""
from __future__ import annotations

import csv
import io
import json
import os

import numpy as np

from problems import identity
from core.output import json_bytes, npz_bytes, write_atomic
from core.solution import save_solution

PARAMETER_FAMILY_FORMAT = "periodic-parameter-family"
PARAMETER_FAMILY_VERSION = 1


def parameter_summary(run) -> dict:
    s, ms = run.settings, run.members
    return {
        "kind": "parameter", "complete": bool(run.complete), "parameter": s.parameter,
        "to": s.to, "scale": s.scale, "reached": bool(run.reached), "stop_reason": run.stop_reason,
        "members": len(ms),
        "range": [float(min(m.value for m in ms)), float(max(m.value for m in ms))] if ms else [],
        "first": ms[0].as_row(s.parameter) if ms else None,
        "last": ms[-1].as_row(s.parameter) if ms else None,
        "design_names": sorted({k for m in ms for k in m.design}),
        "events": run.events, "folds": run.folds,
        "verdicts": sorted({m.verdict for m in ms}),
        "seconds": run.seconds, "seconds_per_member": run.seconds / max(len(ms), 1),
    }


def _columns(run) -> list:
    name = run.settings.parameter
    design = []
    for m in run.members:
        design += [k for k in m.design if k not in design]
    return (["index", name, "J", "period"] + design
            + ["status", "verdict", "structure", "active_bounds", "mesh_points", "mesh_error",
               "step", "kind", "negative_curvature", "verdict_reason", "note"])


def parameter_csv(run) -> str:
    buf = io.StringIO()
    cols = _columns(run)
    w = csv.writer(buf)
    w.writerow(cols)
    for m in run.members:
        row = m.as_row(run.settings.parameter)
        w.writerow([f"{row[c]:.15g}" if isinstance(row.get(c), float) else row.get(c, "")
                    for c in cols])
    return buf.getvalue()


def parameter_arrays(run) -> dict:
    ms, name = run.members, run.settings.parameter
    design = {k for m in ms for k in m.design}
    arrays = {
        "format": np.array(PARAMETER_FAMILY_FORMAT), "format_version": np.array(PARAMETER_FAMILY_VERSION),
        "kind": np.array("parameter"), "label_name": np.array(name), "scale": np.array(run.settings.scale),
        "problem_json": np.array(json.dumps(identity(run.problem), sort_keys=True)),
        "label": np.array([m.value for m in ms]), "J": np.array([m.J for m in ms]),
        "period": np.array([m.period for m in ms]),
        "verdict": np.array([m.verdict for m in ms]), "status": np.array([m.status for m in ms]),
        "member_kind": np.array([m.kind for m in ms]),
        "events_json": np.array(json.dumps(run.events)), "folds": np.array(run.folds, float),
    }
    for k in sorted(design):
        arrays[f"design_{k}"] = np.array([m.design.get(k, np.nan) for m in ms])
    return arrays


def _drop_members_beyond(folder: str, n: int) -> None:
    """An earlier, longer trace's members/<k> for k >= n are not this trace's."""
    import shutil
    if os.path.isdir(folder):
        for entry in os.listdir(folder):
            if entry.isdigit() and int(entry) >= n:
                shutil.rmtree(os.path.join(folder, entry), ignore_errors=True)


def write_parameter_family(run, cfg, out: str) -> dict:
    """Write members/<k>/solution.npz (those not yet written), family.npz, family.csv and
    summary.json (last: it says what the others hold)."""
    os.makedirs(out, exist_ok=True)
    _drop_members_beyond(os.path.join(out, "members"), len(run.members))
    for m in run.members:
        if not getattr(m, "_stored", False):       # once per run (checkpoints come often)
            save_solution(m.solution, os.path.join(out, "members", str(m.index), "solution.npz"))
            m._stored = True
    write_atomic(os.path.join(out, "family.npz"), npz_bytes(parameter_arrays(run)))
    write_atomic(os.path.join(out, "family.csv"), parameter_csv(run).encode())
    summary = parameter_summary(run)
    summary["members_folder"] = os.path.join(out, "members")
    write_atomic(os.path.join(out, "summary.json"), json_bytes(summary))
    return summary
