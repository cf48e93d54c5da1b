"""JSON-safe values and atomic file writes, for every file hocil writes.

Every output (``metrics.json``, model files, benchmark journals and
databases, cached scene files) is written through a temporary file in the
same folder and :func:`os.replace`, so that an interrupted run never leaves a
truncated file where a complete one was, and a reader never sees a partial
one. Metrics are strict JSON: numpy scalars and arrays become Python values
and non-finite floats become ``null`` (:func:`to_jsonable`).
"""

from __future__ import annotations

import enum
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

from hocil.errors import OutputError


def to_jsonable(value: Any) -> Any:
    """``value`` as plain JSON data.

    Mappings (keys as strings), lists, tuples and arrays are converted
    recursively; numpy scalars become Python scalars, non-finite floats
    ``None``, paths strings and enums their value. Dataclass reports convert
    themselves first (:meth:`hocil.report.Report.to_dict`).

    Raises
    ------
    TypeError
        For a value JSON cannot hold (the message names its type).
    """
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, enum.Enum):
        return to_jsonable(value.value)
    to_dict = getattr(value, "to_dict", None)
    if callable(to_dict):
        return to_jsonable(to_dict())
    raise TypeError(f"{value!r} ({type(value).__name__}) is not JSON-serialisable")


def output_folder(path: str | Path) -> Path:
    """Create the folder ``path`` (with its parents) and check that files can be written in it.

    Raises
    ------
    OutputError
        ``path`` (or a parent) is a file, is not writable, or is not a valid path.
    """
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".hocil-write-test-")
        os.close(fd)
        os.unlink(probe)
    except FileExistsError:
        raise OutputError(folder, "exists and is not a folder") from None
    except OSError as exc:
        raise OutputError(folder, f"cannot write here: {exc.strerror or exc}") from None
    return folder


@contextmanager
def atomic_open(path: str | Path, mode: str = "w", fsync: bool = True) -> Iterator[IO[Any]]:
    """Open a temporary next to ``path`` for writing; on success it replaces ``path``.

    Missing parent folders are created. On an exception the temporary is
    removed and ``path`` is left as it was. The file gets the permissions a
    plain ``open`` would give it (the umask applies).

    Parameters
    ----------
    path : str or Path
        The file to (re)write.
    mode : str
        ``"w"`` (text) or ``"wb"`` (bytes).
    fsync : bool
        Flush the data to disk before the rename (crash safety).
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes with mode 'w' or 'wb', got {mode!r}")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0o600
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write(path: str | Path, data: str | bytes, fsync: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`); returns the path."""
    with atomic_open(path, "wb", fsync=fsync) as fh:
        fh.write(data.encode() if isinstance(data, str) else data)
    return Path(path)


def atomic_write_with(path: str | Path, write: Callable[[IO[bytes]], None]) -> Path:
    """Let ``write(fh)`` fill a binary temporary, then replace ``path`` with it atomically."""
    with atomic_open(path, "wb") as fh:
        write(fh)
    return Path(path)


def dumps_json(value: Any, indent: int | None = 2) -> str:
    """Strict JSON text of ``value`` (via :func:`to_jsonable`), with a final newline."""
    return json.dumps(to_jsonable(value), indent=indent, allow_nan=False) + "\n"


def write_json(path: str | Path, value: Any, indent: int | None = 2) -> Path:
    """Write ``value`` as strict JSON (:func:`dumps_json`) to ``path``, atomically."""
    return atomic_write(path, dumps_json(value, indent))
