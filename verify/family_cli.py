"""`family CONFIG [--out DIR]`: trace a family of periodic extremals and verify its H = J orbits.

Exit codes: 0 the family was traced, 1 the start orbit could not be closed,
2 bad input.
"""
from __future__ import annotations


from transcription.cliutil import OneLineParser
import os
import sys


def main(argv=None) -> int:
    parser = OneLineParser(prog="family", description=__doc__.splitlines()[0])
    parser.add_argument("config", help="YAML family configuration")
    parser.add_argument("--out", help="output directory (default runs/<config name>)")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument("--quiet", action="store_true", help="no line per member")
    args = parser.parse_args(argv)
    from transcription.config import ConfigError
    from .family import load_family_config, run_family, write_family
    try:
        cfg = load_family_config(args.config)
        out = args.out or os.path.join("runs", cfg.name)
        log = (lambda *a, **k: None) if args.quiet else (lambda msg: print(msg, flush=True))
        run = run_family(cfg, log)
    except ConfigError as exc:
        print(f"family: error: {exc}", file=sys.stderr)
        return 2
    except (RuntimeError, ValueError, ArithmeticError) as exc:
        # Numerical failure of the start orbit or the branch switch: a message, not a traceback.
        print(f"family: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("family: interrupted; nothing written", file=sys.stderr)
        return 130
    summary = write_family(run, cfg, out)
    print(f"\n{summary['members']} members, peak-altitude Mach {summary['mach_range'][0]:.4f} .. "
          f"{summary['mach_range'][1]:.4f}, {summary['seconds']:.2f} s "
          f"({summary['seconds_per_member'] * 1e3:.0f} ms per member); max closure "
          f"{summary['max_closure']:.1e}")
    for b in summary["branches"]:
        print(f"branch {'+' if b['branch'] > 0 else '-'}: {b['reason']}")
    print(f"folds at M = {', '.join(f'{m:.4f}' for m in summary['folds']) or 'none'}")
    for e in summary["unit_circle_events"]:
        print(f"unit circle: member {e['index']} (M {e['peak_altitude_mach']:.4f}): {e['detail']}")
    for c in summary["crossings"]:
        print(f"H = J at M = {c['peak_altitude_mach']:.5f}: J = {c['J']:.12f}, saving "
              f"{c['saving_percent']:.3f} %, verdict {c['verdict']} ({c['reason']})")
    if cfg.plots and not args.no_plots:
        from transcription.figures import figures_from_file
        from .figures import family_figures
        paths = family_figures(os.path.join(out, "family.npz"), os.path.join(out, "summary.json"),
                               os.path.join(out, "figures"))
        for c in summary["crossings"]:
            d = os.path.dirname(c["solution"])
            paths += figures_from_file(c["solution"], os.path.join(d, "figures"),
                                       f"H = J at M = {c['peak_altitude_mach']:.2f}")
        print(f"figures: {len(paths)} files under {out}")
    print(f"written {out}/family.npz, family.csv, summary.json, crossings/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
