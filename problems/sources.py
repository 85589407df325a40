"""Which problem code may run, and where it comes from.

A problem file is Python: building its problem runs its code.  The tool runs only code
the user chose:

- a problem file named in a config the user runs (`optimize`, `family`, `sweep`), or
  named with `--problem FILE` (checked against the stored sha256);
- the source stored in a result (every result carries its problem file's text), when its
  sha256 is that of a file the user has run before on this machine (the trust file below
  lists them), or when the user confirms it with `--trust-source`;
- on a sweep's workers, the source the sweep's own process read from the user's config:
  a worker never imports a file of its own file system.

Reading a data file (solution.npz, family.npz, a sweep folder) therefore never runs code
by itself: the path written inside it is never imported.

The trust file is $PERIODIC_OC_TRUST_FILE, else
$XDG_STATE_HOME/periodic-optimal-control/trusted-sources (~/.local/state/... by default): one line
"sha256 path" per source run.  Sources run in this process are trusted too, so a library
user who optimizes and then verifies never needs the file.
"""
from __future__ import annotations

import hashlib
import os
from contextlib import contextmanager

TRUST_ENV = "PERIODIC_OC_TRUST_FILE"
# Where the tool kept its trust file before it was renamed: still read (never written), so
# that sources a user trusted then stay trusted.
LEGACY_TRUST_ENV = "PERIODIC_CRUISE_TRUST_FILE"
LEGACY_TRUST_DIR = "periodic-cruise"
MAX_SOURCE_BYTES = 4 * 1024 * 1024      # a problem file is a page of Python, not a dataset

_trusted_here: set = set()
_provided: dict = {}                     # absolute path -> source text (a worker's task)


def source_sha256(source: str) -> str:
    return hashlib.sha256(source.encode()).hexdigest()


def read_source(path: str) -> str:
    """The text of a problem file, read once (what is hashed is what runs)."""
    with open(path, "rb") as fh:
        raw = fh.read(MAX_SOURCE_BYTES + 1)
    if len(raw) > MAX_SOURCE_BYTES:
        raise ValueError(f"larger than {MAX_SOURCE_BYTES // (1024 * 1024)} MiB")
    return raw.decode("utf-8")


def _state_dir() -> str:
    return os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")


def trust_file() -> str:
    path = os.environ.get(TRUST_ENV)
    if path:
        return path
    return os.path.join(_state_dir(), "periodic-optimal-control", "trusted-sources")


def _trust_files() -> list:
    """The trust file, and where no trust file is named, the one of the tool's former name."""
    if os.environ.get(TRUST_ENV):
        return [trust_file()]
    legacy = os.environ.get(LEGACY_TRUST_ENV) or os.path.join(_state_dir(), LEGACY_TRUST_DIR,
                                                               "trusted-sources")
    return [trust_file(), legacy]


def remember(sha256: str, path: str) -> None:
    """Record a source the user chose to run (best effort: a read-only home only means that
    a later `verify` in another process asks for --problem)."""
    if sha256 in _trusted_here:
        return
    _trusted_here.add(sha256)
    if _listed(sha256):
        return
    target = trust_file()
    try:
        os.makedirs(os.path.dirname(target), exist_ok=True)
        # One short line per append: O_APPEND keeps concurrent runs from interleaving.
        fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
        with os.fdopen(fd, "a") as fh:
            fh.write(f"{sha256} {' '.join(path.split())}\n")
    except OSError:
        pass


def _listed(sha256: str) -> bool:
    for path in _trust_files():
        try:
            with open(path) as fh:
                if any(line.split(" ", 1)[0] == sha256 for line in fh):
                    return True
        except (OSError, UnicodeDecodeError):
            continue
    return False


def trusted(sha256: str) -> bool:
    """Has the user run this source before (in this process or listed in the trust file)?"""
    if sha256 in _trusted_here:
        return True
    if _listed(sha256):
        _trusted_here.add(sha256)
        return True
    return False


@contextmanager
def provided(sources: dict):
    """While inside, a problem file at one of these absolute paths is built from the given
    text, never from the file system (a sweep worker builds what the sweep read)."""
    saved = dict(_provided)
    _provided.update(sources)
    try:
        yield
    finally:
        _provided.clear()
        _provided.update(saved)


def provided_source(path: str) -> str | None:
    return _provided.get(os.path.abspath(path)) if path else None
