"""`optimize CONFIG [--out DIR] [--no-plots]`: solve the periodic optimal control problem of a config.

Exit codes: 0 optimal, 1 the solver failed (or the period collapsed), 2 bad
input (including an output location that cannot be written), 130 interrupted.
Files in DIR are replaced atomically; on failure only summary.json is
written, and an earlier good solution.npz is kept.
"""
from __future__ import annotations

import os
import sys

from . import interrupt
from .cliutil import config_parser, run_config_command, run_interruptible
from .config import ConfigError, load_config
from .output import write_json
from .solution import save_solution


def _fmt_range(v) -> str:
    return f"[{v[0]:.5g}, {v[1]:.5g}]"


def format_summary(s: dict) -> str:
    lines = [
        f"status              {s['status']}" + (f"  ({s.get('message')})" if s["status"] != "optimal" else ""),
        f"problem             {s['problem']}",
        f"J                   {s['J']:.12g}" + (f"   (steady cruise {s['J_steady']:.12g})"
                                                 if "J_steady" in s else ""),
    ]
    if "saving_percent" in s:
        lines.append(f"saving              {s['saving_percent']:.4f} %")
    lines.append(f"period              {s['period']:.10g}" + (f"   arcs {s['arcs']}" if s["arcs"] else ""))
    if len(s["phase_durations"]) > 1:
        lines.append(f"phase durations     {', '.join(f'{v:.10g}' for v in s['phase_durations'])}")
    for name, value in s["design"].items():
        lines.append(f"{name:<19} {value:.10g}   (design)")
    if "peak_altitude_mach" in s:
        lines.append(f"peak-altitude Mach  {s['peak_altitude_mach']:.6g}")
    if "lambda_M_range" in s:
        lines.append(f"lambda_M range      {_fmt_range(s['lambda_M_range'])}")
    for name, rng in s["outputs"].items():
        lines.append(f"{name:<19} {_fmt_range(rng)}   (min, max along the orbit)")
    lines += [
        f"H - J               {s['H_minus_J']:.3e}   H variation {s['H_variation']:.3e}",
        f"active bounds       {', '.join(s['active_bounds']) or 'none'}",
        f"iterations          {s['iterations']}   solve {s['solve_seconds']:.3f} s, build {s['build_seconds']:.3f} s",
    ]
    if s.get("structure_detection"):
        arcs = " -> ".join(f"{a['level']} "
                           f"{a.get('duration', a['detected_duration']):.6g}" for a in s["structure"])
        lines.append(f"structure (auto)    {arcs}  (switches from roots of H_T)")
    for w in s.get("warnings", []):
        lines.append(f"WARNING: {w}")
    if s.get("mesh_history"):
        h = s["mesh_history"]
        errors = " -> ".join(f"{p['max_error']:.1e}" for p in h)
        state = "converged" if h[-1].get("converged") else "NOT converged"
        lines.append(f"mesh refinement     {len(h)} passes: error {errors}, "
                     f"{h[-1]['n_points']} points ({state})")
    if s.get("degenerate_period"):
        lines.append("WARNING: the period collapsed: this is chattering steady cruise, not an "
                     f"orbit ({'; '.join(s.get('degenerate_reasons', []))})")
    return "\n".join(lines)


def main(argv=None) -> int:
    return run_interruptible("optimize", _main, argv)


def _main(argv) -> int:
    parser = config_parser("optimize", __doc__, "run")
    parser.add_argument("--quiet", action="store_true", help="no Ipopt log")
    args = parser.parse_args(argv)
    return run_config_command("optimize", load_config, args, _run_args)


def _run_args(cfg, out: str, args) -> int:
    if args.quiet:
        cfg.solver["print_level"] = 0
    try:
        return _run(cfg, out, plots=cfg.plots and not args.no_plots)
    except KeyboardInterrupt:
        print(f"optimize: interrupted; nothing new written to {out}", file=sys.stderr)
        return 130


def _run(cfg, out: str, plots: bool) -> int:
    from .run import solve  # CasADi is imported only once the input is known good
    try:
        result = solve(cfg)
    except ConfigError as exc:
        print(f"optimize: error: {exc}", file=sys.stderr)
        return 2
    except (RuntimeError, ValueError, ArithmeticError) as exc:
        interrupt.check()
        # A numerical failure outside Ipopt's own status (e.g. in the guess): say so,
        # leave a failure summary and keep any earlier solution.
        write_json(os.path.join(out, "summary.json"), {"status": "error", "message": str(exc)})
        print(f"optimize: failed: {exc}", file=sys.stderr)
        return 1
    summary = result.summary
    ok = summary["status"] == "optimal"
    written = []
    if ok:
        save_solution(result.solution, os.path.join(out, "solution.npz"))
        written.append("solution.npz")
    write_json(os.path.join(out, "summary.json"), summary)
    written.append("summary.json")
    print()
    print(format_summary(summary))
    if ok and plots:
        from .figures import orbit_figures
        paths = orbit_figures(result.solution, os.path.join(out, "figures"), cfg.name)
        written.append(f"figures/ ({len(paths)} files)")
    print(f"written to          {out}: {', '.join(written)}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
