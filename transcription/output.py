"""Writing results: atomic files that respect the umask, and output checks made before any work.

A result file is first written under a temporary name in its own directory,
flushed to disk, then renamed over the target, so a failed or interrupted run
never leaves a half-written file and never destroys an earlier one.  The
temporary file is created with mode 0666 and the process umask applies, as for
every other file the tools write (tempfile.mkstemp would make it 0600).
"""
from __future__ import annotations

import json
import os
import secrets


class OutputError(OSError):
    """An output location that cannot be written; the message is one line."""


def _describe(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def write_atomic(path: str, data: bytes) -> None:
    """Write bytes to `path` through a temporary file and a rename."""
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    tmp = os.path.join(directory, f".tmp-{os.path.basename(path)}-{os.getpid()}-{secrets.token_hex(4)}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _json_default(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return str(v)


def json_bytes(data) -> bytes:
    return (json.dumps(data, indent=2, default=_json_default) + "\n").encode()


def write_json(path: str, data) -> None:
    write_atomic(path, json_bytes(data))


def npz_bytes(arrays: dict) -> bytes:
    """The bytes of an .npz of plain arrays (no pickles), to write atomically or to send."""
    import io

    import numpy as np
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def check_output_dir(directory: str) -> str:
    """Make sure `directory` exists (creating it) and a file can be created in it.

    Raises OutputError naming the directory and what failed.  Run before any
    work, so that a run never computes for minutes and then cannot save.
    """
    try:
        os.makedirs(directory, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{directory}: cannot write the output here (it exists and is not a "
                          "directory)") from None
    except OSError as exc:
        raise OutputError(f"{directory}: cannot create the output directory ({_describe(exc)})") from None
    if not os.path.isdir(directory):
        raise OutputError(f"{directory}: cannot write the output here (not a directory)")
    probe = os.path.join(directory, f".write-test-{os.getpid()}-{secrets.token_hex(4)}")
    try:
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{directory}: cannot write files in the output directory "
                          f"({_describe(exc)})") from None
    return directory


def check_output_file(path: str) -> str:
    """Like check_output_dir, for one output file: its directory must take a new file."""
    if os.path.isdir(path):
        raise OutputError(f"{path}: cannot write the output file (it is a directory)")
    check_output_dir(os.path.dirname(os.path.abspath(path)))
    return path


def describe_write_failure(exc: OSError) -> str:
    """One line for an OSError raised while writing results."""
    where = exc.filename or ""
    return f"{where}: cannot write ({_describe(exc)})" if where else f"cannot write ({_describe(exc)})"


def default_output_dir(config_path: str) -> str:
    """runs/<config file stem>: two copies of a config never share an output folder."""
    return os.path.join("runs", os.path.splitext(os.path.basename(config_path))[0])
