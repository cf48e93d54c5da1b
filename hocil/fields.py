"""The one strict reader of YAML input files: world files, scenario files and MoveIt scenes.

:func:`read_yaml` turns a file into plain Python data (or raises the file
format's error naming the file), and :class:`FieldReader` reads that data
field by field with dotted paths (``obstacles[2].size``), so that every
error names the file, the field and what was wrong. The readers of world
files (:mod:`hocil.world`), scenario files (:mod:`hocil.scenarios`) and
MoveIt scenes (:mod:`hocil_plan.bench.moveit`) are all built on it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hocil.errors import WorldFileError

# libyaml's loader is ten times faster than the pure-Python one; importing 100
# MotionBenchMaker problems is dominated by YAML parsing otherwise.
_YamlLoader: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_yaml(path: str | Path, error: type[WorldFileError] = WorldFileError) -> Any:
    """Parse a YAML file into plain data (safe loader: no Python objects).

    Parameters
    ----------
    path : str or Path
        The file.
    error : type
        The file format's exception (:class:`WorldFileError` or a subclass).

    Returns
    -------
    object
        The parsed document (None for an empty file).

    Raises
    ------
    WorldFileError
        Of type ``error``: the file is missing, unreadable or not valid YAML.
    """
    path = Path(path)
    if not path.is_file():
        raise error(str(path), "", "file not found")
    try:
        text = path.read_text()
    except OSError as exc:
        raise error(str(path), "", f"cannot read the file: {exc.strerror}") from exc
    try:
        return yaml.load(text, Loader=_YamlLoader)  # CSafeLoader or SafeLoader
    except yaml.YAMLError as exc:
        raise error(str(path), "", f"not valid YAML: {exc}") from exc


def join(path: str, key: str) -> str:
    """The dotted path of ``key`` below ``path`` (``"" + "a"`` is ``"a"``)."""
    return f"{path}.{key}" if path else key


class FieldReader:
    """Field access with dotted paths, so that every error names the file and the field.

    Parameters
    ----------
    file : str or Path
        The file being read (for messages).
    error : type
        The file format's exception, :class:`WorldFileError` or a subclass
        (``SceneFileError`` for MoveIt scenes).
    """

    def __init__(self, file: str | Path, error: type[WorldFileError] = WorldFileError) -> None:
        self.file = str(file)
        self.error = error

    def fail(self, path: str, reason: str) -> WorldFileError:
        """The format's exception for field ``path`` (to be raised by the caller)."""
        return self.error(self.file, path, reason)

    def mapping(self, value: Any, path: str, allowed: Sequence[str]) -> Mapping[str, Any]:
        """``value`` as a mapping whose keys are all in ``allowed``."""
        if not isinstance(value, Mapping):
            raise self.fail(path, f"expected a mapping, got {type(value).__name__}")
        unknown = [k for k in value if k not in allowed]
        if unknown:
            raise self.fail(
                f"{path}.{unknown[0]}" if path else str(unknown[0]),
                f"unknown key; allowed keys: {', '.join(allowed)}",
            )
        return value

    def require(self, m: Mapping[str, Any], key: str, path: str) -> Any:
        """``m[key]``, or an error naming the missing key."""
        if key not in m:
            raise self.fail(join(path, key), "missing required key")
        return m[key]

    def number(self, value: Any, path: str, positive: bool = False, nonneg: bool = False) -> float:
        """A finite number (optionally > 0 or >= 0); booleans are refused."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f"expected a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(path, f"must be finite, got {value!r}")
        if positive and v <= 0:
            raise self.fail(path, f"must be positive, got {value!r}")
        if nonneg and v < 0:
            raise self.fail(path, f"must be non-negative, got {value!r}")
        return v

    def integer(self, value: Any, path: str, minimum: int | None = None) -> int:
        """An integer (optionally >= ``minimum``); booleans and floats are refused."""
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(path, f"expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.fail(path, f"must be >= {minimum}, got {value}")
        return int(value)

    def vector(self, value: Any, path: str, length: int, positive: bool = False) -> np.ndarray:
        """A list of ``length`` finite numbers as an array, shape (length,)."""
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.fail(path, f"expected a list of {length} numbers, got {value!r}")
        return np.array(
            [self.number(v, f"{path}[{i}]", positive=positive) for i, v in enumerate(value)]
        )

    def string(self, value: Any, path: str) -> str:
        """A non-empty string."""
        if not isinstance(value, str) or not value:
            raise self.fail(path, f"expected a non-empty string, got {value!r}")
        return value

    def boolean(self, value: Any, path: str) -> bool:
        """``true`` or ``false`` (not 0/1 or strings)."""
        if not isinstance(value, bool):
            raise self.fail(path, f"expected true or false, got {value!r}")
        return value

    def choice(self, value: Any, path: str, choices: Sequence[str], what: str = "value") -> str:
        """A string that is one of ``choices``."""
        text = self.string(value, path)
        if text not in choices:
            raise self.fail(path, f"unknown {what} {text!r}; known: {', '.join(choices)}")
        return text
