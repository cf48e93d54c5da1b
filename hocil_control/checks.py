"""Validation of the numbers of control parameters, with one message format.

Every configuration dataclass of :mod:`hocil_control` checks its numeric
fields in ``__post_init__`` (mink's habit: validate in constructors); these
helpers raise the domain's error naming the owner, the field and the value.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from hocil.errors import ControlConfigError


def check_number(
    label: str,
    value: Any,
    *,
    positive: bool = True,
    error: type[ControlConfigError] = ControlConfigError,
) -> None:
    """Raise ``error`` unless ``value`` is a finite real number, > 0 (or >= 0).

    Parameters
    ----------
    label : str
        ``Owner.field`` for the message.
    value : object
        The value (booleans are rejected).
    positive : bool
        Require ``value > 0``; otherwise ``value >= 0``.
    error : type
        The :class:`~hocil.errors.ControlConfigError` subclass to raise.
    """
    ok = not isinstance(value, bool) and isinstance(value, (int, float))
    ok = ok and math.isfinite(value) and (value > 0 if positive else value >= 0)
    if not ok:
        need = "positive and finite" if positive else "finite and >= 0"
        raise error(f"{label} must be {need}, got {value!r}")


def check_fields(
    owner: object,
    names: Iterable[str],
    *,
    positive: bool = True,
    error: type[ControlConfigError] = ControlConfigError,
) -> None:
    """:func:`check_number` on the attributes ``names`` of ``owner`` (a dataclass)."""
    cls = type(owner).__name__
    for name in names:
        check_number(f"{cls}.{name}", getattr(owner, name), positive=positive, error=error)


__all__ = ["check_fields", "check_number"]
