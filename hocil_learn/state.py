"""A model's saved state: what each model class writes to and reads from a model file.

Every model class of :mod:`hocil_learn` that can be saved has

* ``to_state() -> ModelState``: its constructor arguments
  (``hyperparameters``), learned scalars (``attributes``), configuration
  scalars (``configuration``) and arrays, all plain JSON values and numpy
  arrays;
* ``from_state(reader, rng) -> model`` (a class method): the model rebuilt
  from a :class:`StateReader`, which validates every value it hands out and
  raises :class:`hocil.errors.ModelFileError` naming the file and the key.

:mod:`hocil_learn.io` writes the state into the versioned model file format
and registers the classes; nothing else in it knows a model class.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from hocil.errors import ModelFileError
from hocil.fields import plain

__all__ = ["ModelState", "StateReader", "floats"]

T = TypeVar("T")


@dataclass
class ModelState:
    """The saved state of one model (the header sections and the arrays of a model file).

    Attributes
    ----------
    hyperparameters : dict
        Constructor arguments (numbers, strings, lists, None).
    attributes : dict
        Learned scalars.
    configuration : dict
        Scalars of the current configuration.
    arrays : dict of str to ndarray
        Learned and configured arrays, in the order they are written.
    """

    hyperparameters: dict[str, Any]
    attributes: dict[str, Any]
    configuration: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)


#: Largest magnitude of a model array's entry (weights, centres, goals): far beyond any fit
#: (the bundled test models stay below 500), far below a float overflow in a roll-out.
MAX_ARRAY_VALUE = 1e12


def floats(value: Any) -> Any:
    """A gain (float or sequence) as JSON: float or list of float."""
    arr = np.asarray(value, dtype=float)
    return float(arr) if arr.ndim == 0 else [float(v) for v in arr.ravel()]


class StateReader:
    """Validated access to a model file's header and arrays; errors name the file and key.

    Parameters
    ----------
    file : Path
        The model file (for messages).
    header : dict
        The parsed header.
    arrays : dict of str to ndarray
        The file's arrays.
    """

    def __init__(self, file: Path, header: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        self.file = file
        self.header = header
        self.arrays = arrays

    def fail(self, reason: str) -> ModelFileError:
        """The error to raise for ``reason``."""
        return ModelFileError(self.file, reason)

    def section(self, name: str) -> dict[str, Any]:
        """A header section (``hyperparameters``, ...), ``{}`` if absent.

        A dotted name (``attributes.fit_info``) reaches a nested object.
        """
        value: Any = self.header
        for depth, part in enumerate(name.split(".")):
            value = value.get(part, {})
            if not isinstance(value, dict):
                where = ".".join(name.split(".")[: depth + 1])
                raise self.fail(f"header key '{where}' must be a JSON object, got {plain(value)}")
        return value

    def string(self, section: str, key: str, max_length: int = 1000) -> str:
        """A string of at most ``max_length`` characters from the header."""
        value = self.value(section, key)
        if not isinstance(value, str):
            raise self.fail(f"header key '{section}.{key}' must be a string, got {plain(value)}")
        if len(value) > max_length:
            raise self.fail(
                f"header key '{section}.{key}' is {len(value)} characters long "
                f"(at most {max_length})"
            )
        return value

    def boolean(self, section: str, key: str) -> bool:
        """A JSON ``true`` or ``false`` from the header."""
        value = self.value(section, key)
        if not isinstance(value, bool):
            raise self.fail(
                f"header key '{section}.{key}' must be true or false, got {plain(value)}"
            )
        return value

    def value(self, section: str, key: str) -> Any:
        """``header[section][key]``, which must be present."""
        values = self.section(section)
        if key not in values:
            raise self.fail(f"missing key '{section}.{key}' in the header")
        return values[key]

    def number(
        self,
        section: str,
        key: str,
        integer: bool = False,
        low: float | None = None,
        high: float | None = None,
    ) -> Any:
        """A finite number (an integer with ``integer``) from the header, within ``[low, high]``."""
        value = self.value(section, key)
        ok = isinstance(value, int) if integer else isinstance(value, (int, float))
        if isinstance(value, bool) or not ok:
            kind = "an integer" if integer else "a number"
            raise self.fail(f"header key '{section}.{key}' must be {kind}, got {plain(value)}")
        try:
            finite = math.isfinite(value)
        except OverflowError:  # an integer beyond the floats
            finite = False
        if not finite:
            raise self.fail(f"header key '{section}.{key}' is NaN, infinite or out of range")
        if (low is not None and value < low) or (high is not None and value > high):
            lo = "-inf" if low is None else f"{low:g}"
            hi = "inf" if high is None else f"{high:g}"
            raise self.fail(f"header key '{section}.{key}' must be in [{lo}, {hi}], got {value:g}")
        return value

    def array(self, name: str, shape: tuple[int, ...] | None = None, boolean: bool = False) -> Any:
        """A finite float64 array (or a boolean one) of the given shape."""
        if name not in self.arrays:
            raise self.fail(
                f"missing key '{name}' (an array that a {self.header.get('model')} file needs)"
            )
        arr = self.arrays[name]
        if boolean:
            if arr.dtype != bool:
                raise self.fail(f"array '{name}' must be boolean, got dtype {arr.dtype}")
        else:
            if arr.dtype.kind not in "fiu":
                raise self.fail(f"array '{name}' must be numeric, got dtype {arr.dtype}")
            arr = np.asarray(arr, dtype=np.float64)
            bad = ~np.isfinite(arr)
            if bad.any():
                raise self.fail(
                    f"array '{name}' has {int(bad.sum())} NaN or infinite values "
                    f"(first at flat index {int(np.argmax(bad.ravel()))})"
                )
            big = np.abs(arr) > MAX_ARRAY_VALUE
            if big.any():
                first = int(np.argmax(big.ravel()))
                raise self.fail(
                    f"array '{name}' has {int(big.sum())} values beyond {MAX_ARRAY_VALUE:g} "
                    f"(first {arr.ravel()[first]:g} at flat index {first}); "
                    "no fit writes such a model"
                )
        if shape is not None and arr.shape != shape:
            raise self.fail(f"array '{name}' has shape {arr.shape}, expected {shape}")
        # order="K" keeps a Fortran-ordered array (the DMP weights) Fortran-ordered:
        # products with it then round exactly as they did before saving.
        return arr.copy(order="K")

    def cholesky(self, name: str, matrices: np.ndarray) -> None:
        """Check that the array ``name`` holds positive definite matrices."""
        try:
            np.linalg.cholesky(matrices)
        except np.linalg.LinAlgError:
            raise self.fail(f"array '{name}' is not positive definite") from None

    def construct(self, factory: Callable[[], T]) -> T:
        """``factory()``, its ``TypeError`` or ``ValueError`` as bad hyperparameters."""
        try:
            return factory()
        except (TypeError, ValueError) as exc:
            raise self.fail(f"bad hyperparameters: {exc}") from None
