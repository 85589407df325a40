"""Writing results: atomic files that respect the umask, and output checks made before any work.

A result file is first written under a temporary name in its own directory,
flushed to disk, then renamed over the target, so a failed or interrupted run
never leaves a half-written file and never destroys an earlier one.  The
temporary file is created with mode 0666 and the process umask applies, as for
every other file the tools write (tempfile.mkstemp would make it 0600).

A write that fails raises an OSError naming the target (never the temporary file) with
the system's errno and reason.  A process killed outright (SIGKILL, a lost node) cannot
remove its temporary file: the next run writing into that folder removes the temporary
files (`.tmp-<name>-<pid>-<hex>`, and the `.write-test-<pid>-<hex>` probes of
check_output_dir) whose process is gone, and nothing else.
"""
from __future__ import annotations

import errno as _errno
import json
import os
import re
import secrets
import stat


class OutputError(OSError):
    """An output location that cannot be written; the message is one line."""


def _describe(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


# The temporary names this module makes, and the pid they carry.
_TEMP_NAME = re.compile(r"\.tmp-.+-([0-9]+)-[0-9a-f]{8}|\.write-test-([0-9]+)-[0-9a-f]{8}", re.S)
_NAME_MAX = 255
_CLEANED: set = set()


def _temp_name(path: str) -> str:
    """`.tmp-<name>-<pid>-<hex>` in the target's folder, the name cut so that the whole
    stays within the file-name limit (a target of 250 characters is writable: its
    temporary file must be too)."""
    tail = f"-{os.getpid()}-{secrets.token_hex(4)}"
    name = os.path.basename(path).encode("utf-8", "surrogateescape")
    name = name[:_NAME_MAX - len(".tmp-") - len(tail)].decode("utf-8", "ignore")
    return os.path.join(os.path.dirname(path), f".tmp-{name}{tail}")


def _process_gone(pid: int) -> bool:
    """True only when no process has this pid (a PermissionError means one does)."""
    if pid <= 0 or pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except (OSError, OverflowError):
        return False
    return False


def remove_stale_temp(directory: str) -> list:
    """Remove the temporary files of killed runs from `directory` (not recursive): regular
    files named exactly as write_atomic and check_output_dir name theirs, whose pid is no
    live process.  Best effort: a file that cannot be removed is left.  Returns the names
    removed."""
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        m = _TEMP_NAME.fullmatch(entry.name)
        if m is None:
            continue
        try:
            if not stat.S_ISREG(entry.stat(follow_symlinks=False).st_mode):
                continue
            if _process_gone(int(m.group(1) or m.group(2))):
                os.unlink(entry.path)
                removed.append(entry.name)
        except OSError:
            continue
    return removed


def _clean_once(directory: str) -> None:
    """remove_stale_temp, once per folder and process (write_atomic calls it per file)."""
    key = os.path.realpath(directory)
    if key not in _CLEANED:
        _CLEANED.add(key)
        remove_stale_temp(directory)


def _not_a_folder(directory: str) -> str | None:
    """The first component of `directory` that exists and is not a folder, if any."""
    head = directory
    while head and not os.path.lexists(head):
        parent = os.path.dirname(head)
        if parent == head:
            return None
        head = parent
    return head if head and not os.path.isdir(head) else None


def _target_error(exc: OSError, path: str, directory: str) -> OSError:
    """The OSError of a failed write, naming the target with the system's errno and reason."""
    reason = exc.strerror or type(exc).__name__
    if isinstance(exc, (FileExistsError, NotADirectoryError)):
        blocker = _not_a_folder(directory)
        if blocker is not None:
            reason = f"{blocker} is not a directory"
            return OSError(_errno.ENOTDIR, reason, path)
    return OSError(exc.errno, reason, path)


def _is_device(path: str) -> bool:
    """An existing target that is neither a regular file nor a folder (a device, a pipe)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def write_atomic(path: str, data: bytes) -> None:
    """Write bytes to `path` through a temporary file and a rename.

    Any failure (no space, no permission, a read-only file system, a name too long, a
    folder in the way) raises an OSError whose filename is `path` and whose errno and
    strerror are the system's; no temporary file is left behind.
    """
    directory = os.path.dirname(os.path.abspath(path))
    tmp = None
    try:
        if _is_device(path):
            # A device or a pipe (/dev/null, /dev/stdout) cannot be replaced atomically, and
            # renaming over it would destroy it: it is written in place.
            with open(path, "wb") as fh:
                fh.write(data)
                fh.flush()
            return
        os.makedirs(directory, exist_ok=True)
        _clean_once(directory)
        tmp = _temp_name(os.path.join(directory, os.path.basename(path)))
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        if os.path.isdir(path):
            # os.replace would say EISDIR, or ENOTEMPTY/EEXIST for a non-empty folder.
            raise IsADirectoryError(_errno.EISDIR, os.strerror(_errno.EISDIR), path)
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        raise _target_error(exc, path, directory) from exc
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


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
    work, so that a run never computes for minutes and then cannot save.  The
    temporary files of killed runs in it are removed (remove_stale_temp).
    """
    if os.path.islink(directory) and not os.path.exists(directory):
        try:
            target = os.readlink(directory)
        except OSError:
            target = "?"
        raise OutputError(f"{directory}: cannot write the output here (it is a dangling symbolic "
                          f"link to {target}, which does not exist)")
    try:
        os.makedirs(directory, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{directory}: cannot write the output here (it exists and is not a "
                          "directory)") from None
    except OSError as exc:
        raise OutputError(f"{directory}: cannot create the output directory ({_describe(exc)})") from None
    if not os.path.isdir(directory):
        raise OutputError(f"{directory}: cannot write the output here (not a directory)")
    _CLEANED.add(os.path.realpath(directory))
    remove_stale_temp(directory)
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
    if _is_device(path):
        try:
            os.close(os.open(path, os.O_WRONLY))
        except OSError as exc:
            raise OutputError(f"{path}: cannot write the output file ({_describe(exc)})") from None
        return path
    check_output_dir(os.path.dirname(os.path.abspath(path)))
    return path


def describe_write_failure(exc: OSError) -> str:
    """One line for an OSError raised while writing results."""
    where = exc.filename or ""
    return f"{where}: cannot write ({_describe(exc)})" if where else f"cannot write ({_describe(exc)})"


def default_output_dir(config_path: str) -> str:
    """runs/<config file stem>: two copies of a config never share an output folder."""
    return os.path.join("runs", os.path.splitext(os.path.basename(config_path))[0])
