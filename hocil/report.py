"""Typed reports: what ``metrics.json`` says, as dataclasses with one naming convention.

Every report is a dataclass deriving from :class:`Report`; :meth:`Report.to_dict`
turns it into the JSON object written to ``metrics.json`` (via
:func:`hocil.io.to_jsonable`: non-finite floats become ``null``).

Naming convention (checked by :func:`check_key` and ``tests/test_report.py``)
------------------------------------------------------------------------------
* SI units, with the unit as the key's suffix wherever the value has one:
  ``_m``, ``_s``, ``_m_s`` (m/s), ``_rad``, ``_rad_s``, ``_n`` (N), ``_nm``
  (N m), ``_hz``, ``_us`` (microseconds, for solver and step times only),
  ``_kg`` ...; never ``_mm`` or ``_ms``.
* Dimensionless values say what they are: ``_fraction``, ``_ratio``,
  ``_count`` or a plain count noun (``periods``, ``replans``).
* Words are spelled out: ``steady_state_...``, not ``ss_...``.

Fields that only some runs have (a differential drive's segments, the
certificate's failure time) are declared with :func:`optional` and left out
of the JSON when they are None, so the files of different runs differ only
by what happened in them.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

from hocil.io import to_jsonable

#: Key fragments the convention forbids, with the spelling to use instead.
FORBIDDEN_KEY_PARTS: dict[str, str] = {
    r"_mm$": "metres (_m)",
    r"_mm_": "metres (_m)",
    r"_ms$": "seconds (_s)",
    r"(^|_)ss_": "steady_state_",
    r"_deg$": "radians (_rad)",
}


def check_key(key: str) -> None:
    """Raise ``ValueError`` if a metrics key breaks the naming convention."""
    for pattern, instead in FORBIDDEN_KEY_PARTS.items():
        if re.search(pattern, key):
            raise ValueError(f"metrics key {key!r} breaks the naming convention: use {instead}")


def optional(default: Any = None) -> Any:
    """A report field left out of :meth:`Report.to_dict` while it is None."""
    return dataclasses.field(default=default, metadata={"optional": True})


def nested(factory: Any) -> Any:
    """A report field holding another report (or a mapping), written as a JSON object."""
    return dataclasses.field(default_factory=factory)


class Report:
    """Base of the typed reports: a dataclass that writes itself as JSON data."""

    def to_dict(self) -> dict[str, Any]:
        """The report as a JSON-ready ``dict`` (field order; optional None fields left out)."""
        if not dataclasses.is_dataclass(self):
            raise TypeError(f"{type(self).__name__} must be a dataclass to be a Report")
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None and f.metadata.get("optional"):
                continue
            out[f.name] = to_jsonable(value)
        return out


def walk_keys(data: Any, prefix: str = "") -> list[str]:
    """Every key of nested JSON data, as dotted paths (for convention checks)."""
    keys: list[str] = []
    if isinstance(data, dict):
        for k, v in data.items():
            path = f"{prefix}.{k}" if prefix else str(k)
            keys.append(path)
            keys += walk_keys(v, path)
    elif isinstance(data, list):
        for v in data:
            keys += walk_keys(v, prefix)
    return keys


def check_keys(data: Any) -> None:
    """Raise ``ValueError`` naming the first key of ``data`` that breaks the convention."""
    for path in walk_keys(data):
        check_key(path.rsplit(".", 1)[-1])


# --------------------------------------------------------------------------- planning
# (PlanReport: the planning part of metrics.json, filled by hocil_plan.pipeline)


# --------------------------------------------------------------------------- tracking
# (TrackingReport: the tracking part of metrics.json, filled by hocil_control.tracking)


# --------------------------------------------------------------------------- scenarios
# (the scenario reports: written by hocil.scenarios.save_result)
