"""Shared command-line plumbing."""
from __future__ import annotations

import argparse
import os
import sys


class OneLineParser(argparse.ArgumentParser):
    """argparse with a one-line error (and exit code 2) instead of the usage block."""

    def error(self, message):
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def run_interruptible(prog: str, main, argv, what: str = "run") -> int:
    """main(argv) with Ctrl-C and SIGTERM recorded (interrupt.py); one that arrives before
    main has installed its own handling is exit 130 (143 for SIGTERM) and a line, not a
    traceback."""
    from . import interrupt
    try:
        with interrupt.recording():
            code = main(argv)
    except KeyboardInterrupt:
        print(f"{prog}: {interrupt.name()} before the {what} started; nothing written",
              file=sys.stderr)
        code = interrupt.exit_code()
    if interrupt.abandoned():
        # A factorization a signal left running in a thread (interrupt.call): what the
        # run keeps is written and said; a normal exit would wait on OpenBLAS's threads.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def config_parser(prog: str, doc: str, what: str) -> OneLineParser:
    """The parser every config-driven command starts from: CONFIG, --out, --no-plots."""
    parser = OneLineParser(prog=prog, description=doc.splitlines()[0])
    parser.add_argument("config", help=f"YAML {what} configuration")
    parser.add_argument("--out", help="output directory (default runs/<config file name>)")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    return parser


def run_config_command(prog: str, load, args, run) -> int:
    """Read the config and check the output location before any work (a one-line message and
    exit 2 on bad input), then run(cfg, out, args); a write that fails later is one line and
    exit 2 too."""
    from .checks import ConfigError
    from .output import OutputError, check_output_dir, default_output_dir, describe_write_failure
    try:
        cfg = load(args.config)
        out = args.out or default_output_dir(args.config)
        check_output_dir(out)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except OutputError as exc:
        print(f"{prog}: error: --out {exc}", file=sys.stderr)
        return 2
    try:
        return run(cfg, out, args)
    except OSError as exc:
        print(f"{prog}: error: {describe_write_failure(exc)}", file=sys.stderr)
        return 2
