"""Reading stored .npz files as passive, bounded data.

An .npz is a zip of .npy arrays.  Before any array is read, the header of every member
is read (a few hundred bytes, whatever the compression) and checked: a plain numeric or
text dtype (no objects, no pickles), a declared size that matches the member's size in
the zip directory, and a total within MAX_TOTAL_BYTES.  The caller then checks each
array's shape against what the file says of itself (its mesh, its phases) before asking
for it, so a crafted file (a huge deflated array, a huge declared shape) is refused in
a line instead of costing gigabytes or a MemoryError.
"""
from __future__ import annotations

import lzma
import math
import zipfile
import zlib

import numpy as np

ALLOWED_KINDS = "biufU"                 # bool, integers, floats, unicode text
MAX_TOTAL_BYTES = 1 << 30               # 1 GiB: a stored orbit of 10^4 segments is ~50 MB
MAX_TEXT_CHARS = 1 << 24                # a config or a problem source, not a dataset


class NpzError(ValueError):
    """A member that cannot be read as declared; the message is one line."""


def _header(fh):
    version = np.lib.format.read_magic(fh)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
    elif version == (2, 0):
        shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
    else:
        raise NpzError(f"npy format version {version} is not read here")
    return shape, dtype, fh.tell()


# What a damaged or crafted member can raise while it is inflated.
DECODE_ERRORS = (zipfile.BadZipFile, zlib.error, lzma.LZMAError, EOFError, OSError)


def members(source) -> dict:
    """name -> (shape, dtype) of every array, from the headers alone; NpzError if any
    member is not a plain array of the size the zip declares.  source: a path or an
    open binary file."""
    out, total = {}, 0
    try:
        with zipfile.ZipFile(source) as zf:
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    continue
                name = info.filename[:-4]
                with zf.open(info) as fh:
                    shape, dtype, header = _header(fh)
                if dtype.hasobject or dtype.kind not in ALLOWED_KINDS or dtype.fields is not None:
                    raise NpzError(f"array {name!r} has dtype {dtype}, not plain numbers or text")
                nbytes = math.prod(shape) * dtype.itemsize
                if header + nbytes != info.file_size:
                    raise NpzError(f"array {name!r} declares {nbytes} bytes, its zip member holds "
                                   f"{info.file_size - header}")
                if dtype.kind == "U" and dtype.itemsize // 4 > MAX_TEXT_CHARS:
                    raise NpzError(f"text {name!r} is longer than {MAX_TEXT_CHARS} characters")
                total += nbytes
                if total > MAX_TOTAL_BYTES:
                    raise NpzError(f"its arrays declare more than {MAX_TOTAL_BYTES >> 20} MiB")
                out[name] = (tuple(shape), dtype)
    except zipfile.BadZipFile as exc:
        raise NpzError(f"not a readable .npz ({exc})") from None
    except DECODE_ERRORS + (zipfile.LargeZipFile, NotImplementedError, RuntimeError) as exc:
        raise NpzError(f"not a readable .npz ({type(exc).__name__})") from None
    except ValueError as exc:            # numpy's own header errors
        if isinstance(exc, NpzError):
            raise
        raise NpzError(f"a member is not a .npy array ({' '.join(str(exc).split())})") from None
    return out


class CheckedNpz:
    """The arrays of an .npz, each read only after its header was checked."""

    def __init__(self, path: str):
        self.path = path
        # One open file for the headers and the arrays: a file replaced in between (an
        # atomic rewrite) cannot slip unchecked arrays in.
        self._fh = open(path, "rb")
        try:
            self.headers = members(self._fh)
            self._fh.seek(0)
            self._z = np.load(self._fh, allow_pickle=False)
        except BaseException:
            self._fh.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._z.close()
        self._fh.close()

    def __contains__(self, name: str) -> bool:
        return name in self.headers

    def names(self) -> list:
        return list(self.headers)

    def shape(self, name: str) -> tuple:
        if name not in self.headers:
            raise KeyError(name)
        return self.headers[name][0]

    def get(self, name: str, shape=None, kinds: str = ALLOWED_KINDS) -> np.ndarray:
        """The array `name`, once its declared shape is `shape` (a tuple; None for any
        within the bounds already checked) and its kind one of `kinds`."""
        got, dtype = self.headers.get(name, (None, None))
        if got is None:
            raise KeyError(name)
        if shape is not None and got != tuple(shape):
            raise NpzError(f"key {name!r} has shape {got}, expected {tuple(shape)}")
        if dtype.kind not in kinds:
            wanted = list(dict.fromkeys(_kind_name(k) for k in kinds))
            raise NpzError(f"key {name!r} holds {_kind_name(dtype.kind)}, expected "
                           f"{' or '.join(wanted)}")
        try:
            return self._z[name]
        except DECODE_ERRORS + (ValueError,) as exc:
            raise NpzError(f"key {name!r} cannot be read ({type(exc).__name__})") from None

    def scalar(self, name: str, kinds: str) -> np.ndarray:
        return self.get(name, (), kinds)

    def text(self, name: str) -> str:
        return str(self.scalar(name, "U"))


def _kind_name(kind: str) -> str:
    return {"b": "booleans", "i": "integers", "u": "integers", "f": "floats",
            "U": "text"}.get(kind, kind)
