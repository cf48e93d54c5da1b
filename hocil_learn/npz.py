"""Bounded, pickle-free reading of a user-supplied ``.npz`` archive.

:func:`read_npz` is the one way :mod:`hocil_learn` opens an ``.npz`` that a
user hands it (demonstrations, model files). Before NumPy allocates
anything it checks the archive's table of contents and every member's
``.npy`` header:

* the path is a readable file of at most :data:`MAX_NPZ_BYTES` bytes and a
  ZIP archive;
* at most :data:`MAX_MEMBERS` members, each named ``*.npy``, their declared
  uncompressed sizes summing to at most :data:`MAX_NPZ_BYTES` (a "zip bomb"
  is refused before it is inflated; Python's ``zipfile`` never inflates a
  member past its declared size);
* every member's header is a valid ``.npy`` header of a plain dtype (no
  objects: nothing is unpickled, ``allow_pickle=False``), and its shape
  times its item size fits in the member (a header that claims a huge
  array cannot make NumPy allocate it).

Every failure, including a corrupted or truncated archive, is reported
through the caller's ``fail(reason)``, so demonstrations raise
:class:`~hocil.errors.DemonstrationError` and model files
:class:`~hocil.errors.ModelFileError`, each naming the file.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import IO

import numpy as np

__all__ = ["MAX_MEMBERS", "MAX_NPZ_BYTES", "read_npz"]

#: Largest archive, and largest total of its arrays, bytes.
MAX_NPZ_BYTES = 256 * 1024 * 1024
#: Most arrays in one archive.
MAX_MEMBERS = 10_000


class _Refused(Exception):
    """A check of this module failed (the reason is the message)."""


# What a corrupted archive or member raises while being read.
_READ_ERRORS = (
    OSError,
    ValueError,
    EOFError,
    KeyError,
    zipfile.BadZipFile,
    zlib.error,
    NotImplementedError,  # an unsupported compression method
    RuntimeError,  # an encrypted member
)


def read_npz(file: Path, fail: Callable[[str], Exception]) -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` archive ``file``, by name (without ``.npy``).

    Parameters
    ----------
    file : Path
        The archive.
    fail : callable
        ``fail(reason)`` returns the exception to raise (naming the file).

    Returns
    -------
    dict of str to ndarray
        In archive order.

    Raises
    ------
    Exception
        ``fail(reason)``: a missing, unreadable or oversized file, not a ZIP
        archive, a member that is not a plain ``.npy`` array, or a corrupted
        archive (see the module docstring).
    """
    try:
        if file.is_dir():
            raise fail("is a directory, not a file")
        if not file.is_file():
            raise fail("no such file")
        size = file.stat().st_size
    except OSError as exc:
        raise fail(f"cannot read the file: {exc.strerror or exc}") from None
    if size > MAX_NPZ_BYTES:
        raise fail(f"is {size} bytes; .npz archives are read up to {MAX_NPZ_BYTES}")
    try:
        if not zipfile.is_zipfile(file):
            raise _Refused("not an .npz (zip) archive")
        with zipfile.ZipFile(file) as archive:
            members = archive.infolist()
            _check_contents(members)
            arrays: dict[str, np.ndarray] = {}
            for info in members:
                with archive.open(info) as fh:
                    arrays[info.filename[: -len(".npy")]] = _read_member(fh, info)
    except _Refused as exc:
        raise fail(str(exc)) from None
    except _READ_ERRORS as exc:
        raise fail(f"corrupted archive ({type(exc).__name__}: {exc})") from None
    return arrays


def _check_contents(members: list[zipfile.ZipInfo]) -> None:
    if len(members) > MAX_MEMBERS:
        raise _Refused(f"holds {len(members)} arrays (at most {MAX_MEMBERS})")
    total = 0
    for info in members:
        if not info.filename.endswith(".npy") or info.is_dir():
            raise _Refused(f"member {info.filename!r} is not a .npy array")
        total += info.file_size
    if total > MAX_NPZ_BYTES:
        raise _Refused(
            f"its arrays are {total} bytes uncompressed (at most {MAX_NPZ_BYTES}; a zip bomb?)"
        )


def _read_member(fh: IO[bytes], info: zipfile.ZipInfo) -> np.ndarray:
    name = info.filename[: -len(".npy")]
    fmt = np.lib.format
    version = fmt.read_magic(fh)
    if version == (1, 0):
        shape, _fortran, dtype = fmt.read_array_header_1_0(fh)
    elif version == (2, 0):
        shape, _fortran, dtype = fmt.read_array_header_2_0(fh)
    else:
        raise _Refused(f"array {name!r} has the unsupported .npy format version {version}")
    if dtype.hasobject or dtype.kind not in "biufcSU" or dtype.fields is not None:
        raise _Refused(f"array {name!r} has dtype {dtype}, not plain numbers or text")
    nbytes = math.prod(shape) * dtype.itemsize
    header = fh.tell()
    if nbytes != info.file_size - header:
        raise _Refused(
            f"array {name!r}: its header claims {nbytes} bytes of data, "
            f"the member holds {info.file_size - header} (corrupted archive)"
        )
    fh.seek(0)
    return np.asarray(fmt.read_array(fh, allow_pickle=False))
