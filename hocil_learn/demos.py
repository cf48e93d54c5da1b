"""Demonstrations: files, validation, and synthetic kinesthetic demonstrations.

A demonstration is a time series of task-space positions, ``t`` (K,) in
seconds and ``x`` (K, d) in metres (d = 3 for the end effector, 2 for planar
examples). Every learner of :mod:`hocil_learn` is fitted from a list of
:class:`Demonstration`.

File formats
------------
One file holds one demonstration or several; :func:`load_demonstrations`
also takes a list of files and concatenates their demonstrations.

**CSV** (``.csv``): one header row, then one row per sample, comma-separated.
Lines starting with ``#`` are comments.

* ``t`` (required): time, s, strictly increasing within each demonstration.
* ``demo`` (optional): a label (integer or text) naming the demonstration the
  row belongs to. Rows with the same label form one demonstration, in file
  order; demonstrations are ordered by the first appearance of their label.
  Without a ``demo`` column the file is one demonstration.
* every other column is a position coordinate, in header order (e.g.
  ``x,y,z``); at least one is required.

Example, two 3-D demonstrations::

    demo,t,x,y,z
    0,0.00,-0.40,0.40,0.35
    0,0.01,-0.40,0.41,0.34
    ...
    1,0.00,-0.45,0.42,0.36
    ...

**NPZ** (``.npz``, :func:`numpy.savez`):

* one demonstration: arrays ``t`` (K,) and ``x`` (K, d);
* several: ``t_0, x_0, t_1, x_1, ...`` with consecutive indices from 0
  (each pair may have its own length K_i);
* optional ``columns`` (d,) of strings, the coordinate names.

Checks (each raises :class:`DemonstrationError` naming the file, the
demonstration and the problem): a missing, unreadable, binary or non-UTF-8
file (a CSV is read through :func:`hocil.fields.read_text`, an NPZ through
:func:`hocil_learn.npz.read_npz`: bounded, nothing unpickled, a corrupted
archive refused), a missing ``t`` or position column or array, an empty or
repeated column name, a CSV row with the wrong number of fields or a value
that is not a plain decimal number, NaN or infinite values (with the line
and column), ``t`` and ``x`` of different lengths (ragged), a single sample,
non-increasing time, and demonstrations of different dimension. Sizes and
values are bounded: at most :data:`MAX_SAMPLES` samples and
:data:`MAX_DEMOS` demonstrations per file, :data:`MAX_COLUMNS` coordinates,
positions within :data:`MAX_VALUE` m, times within :data:`MAX_TIME` s and
a demonstration at most :data:`MAX_DURATION` s long.

Synthetic kinesthetic demonstrations
------------------------------------
:func:`demos_from_trajectory` turns one task-space trajectory (e.g. the
planned end-effector path) into ``n`` demonstrations the way a person
guiding the robot would produce them: each copy is time-warped (a smooth,
strictly monotone re-timing plus a different duration), its shape is
perturbed by a smooth deviation that vanishes at both ends (a person repeats
the same start and target but not the same path), optionally its start is
moved, and optional white sensor noise is added.
:func:`hocil.pipeline.demos_from_world` plans a world file and applies it to
the end effector of the planned trajectory.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import make_interp_spline

from hocil.errors import DemonstrationError, WorldFileError
from hocil.fields import plain, read_text
from hocil_learn.npz import read_npz

__all__ = [
    "MAX_COLUMNS",
    "MAX_DEMOS",
    "MAX_DURATION",
    "MAX_SAMPLES",
    "MAX_TIME",
    "MAX_VALUE",
    "Demonstration",
    "as_demonstrations",
    "demos_from_trajectory",
    "load_demonstrations",
    "save_demonstrations",
]


#: Most samples (CSV rows) in one file.
MAX_SAMPLES = 1_000_000
#: Most demonstrations in one file.
MAX_DEMOS = 10_000
#: Most position coordinates.
MAX_COLUMNS = 100
#: Largest magnitude of a position, m.
MAX_VALUE = 1.0e4
#: Largest magnitude of a time, s.
MAX_TIME = 1.0e6
#: Longest demonstration, s (a learner rolls out at 1 ms over it).
MAX_DURATION = 1.0e4

_NUMBER = re.compile(r"\s*[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\s*\Z")


@dataclass
class Demonstration:
    """One demonstrated trajectory.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sample times, s, strictly increasing, K >= 2.
    x : ndarray, shape (K, d)
        Positions, m.
    name : str
        Where it came from (file and label), used in error messages.
    columns : tuple of str
        Coordinate names, length d (default ``x0, x1, ...``).

    Raises
    ------
    DemonstrationError
        On a shape mismatch, NaN or infinite values, fewer than 2 samples or
        non-increasing time.
    """

    t: np.ndarray
    x: np.ndarray
    name: str = "demonstration"
    columns: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        self.x = np.asarray(self.x, dtype=float)
        if self.t.ndim != 1:
            raise DemonstrationError(f"{self.name}: t must be 1-D, got shape {self.t.shape}")
        if self.x.ndim == 1:
            self.x = self.x[:, None]
        if self.x.ndim != 2 or self.x.shape[1] == 0:
            raise DemonstrationError(
                f"{self.name}: x must have shape (K, d) with d >= 1, got {self.x.shape}"
            )
        k = self.t.shape[0]
        if self.x.shape[0] != k:
            raise DemonstrationError(
                f"{self.name}: ragged lengths, t has {k} samples but x has {self.x.shape[0]}"
            )
        if k < 2:
            raise DemonstrationError(f"{self.name}: needs at least 2 samples, got {k}")
        for label, arr in (("t", self.t), ("x", self.x)):
            bad = ~np.isfinite(arr.reshape(k, -1)).all(axis=1)
            if bad.any():
                i = int(np.argmax(bad))
                raise DemonstrationError(
                    f"{self.name}: {label} is NaN or infinite at sample {i} "
                    f"({int(bad.sum())} bad samples)"
                )
        steps = np.diff(self.t)
        if (steps <= 0).any():
            i = int(np.argmax(steps <= 0))
            raise DemonstrationError(
                f"{self.name}: time must be strictly increasing, but t[{i + 1}] = "
                f"{self.t[i + 1]:.6g} s <= t[{i}] = {self.t[i]:.6g} s"
            )
        if not self.columns:
            self.columns = tuple(f"x{j}" for j in range(self.x.shape[1]))
        elif len(self.columns) != self.x.shape[1]:
            raise DemonstrationError(
                f"{self.name}: {len(self.columns)} column names for {self.x.shape[1]} coordinates"
            )

    @property
    def n_samples(self) -> int:
        """Number of samples, K."""
        return int(self.t.shape[0])

    @property
    def n_dims(self) -> int:
        """Number of coordinates, d."""
        return int(self.x.shape[1])

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]``, s."""
        return float(self.t[-1] - self.t[0])


def as_demonstrations(
    demos: Demonstration | Sequence[Demonstration], owner: str = "fit"
) -> list[Demonstration]:
    """Normalise one or several demonstrations to a non-empty list of equal dimension.

    Raises
    ------
    DemonstrationError
        If the list is empty, holds something else, or dimensions differ.
    """
    items = [demos] if isinstance(demos, Demonstration) else list(demos)
    if not items:
        raise DemonstrationError(f"{owner}: no demonstrations given")
    for i, d in enumerate(items):
        if not isinstance(d, Demonstration):
            raise DemonstrationError(
                f"{owner}: item {i} is a {type(d).__name__}, not a Demonstration"
            )
    dims = {d.n_dims for d in items}
    if len(dims) > 1:
        detail = ", ".join(f"{d.name}: {d.n_dims}" for d in items)
        raise DemonstrationError(f"{owner}: demonstrations have different dimensions ({detail})")
    return items


# ----------------------------------------------------------------------- files
def load_demonstrations(paths: str | Path | Sequence[str | Path]) -> list[Demonstration]:
    """Load demonstrations from one file or several (CSV or NPZ, see the module docstring).

    Parameters
    ----------
    paths : path or sequence of paths
        ``.csv`` or ``.npz`` files.

    Returns
    -------
    list of Demonstration
        In file order, then in the order inside each file.

    Raises
    ------
    DemonstrationError
        If a file is missing, has an unknown suffix or bad content, or the
        demonstrations have different dimensions.
    """
    files = [Path(paths)] if isinstance(paths, (str, Path)) else [Path(p) for p in paths]
    if not files:
        raise DemonstrationError("load_demonstrations: no files given")
    demos: list[Demonstration] = []
    for file in files:
        suffix = file.suffix.lower()
        if suffix == ".csv":
            demos.extend(_load_csv(file))
        elif suffix == ".npz":
            demos.extend(_load_npz(file))
        else:
            try:
                missing = not file.exists()
            except OSError:
                missing = True
            if missing:
                raise DemonstrationError(f"{file}: no such file")
            raise DemonstrationError(f"{file}: unknown format {suffix!r}; use .csv or .npz")
    return as_demonstrations(demos, owner=", ".join(str(f) for f in files))


def _load_csv(file: Path) -> list[Demonstration]:
    try:
        text = read_text(file)
    except WorldFileError as exc:  # read_text's errors, as a demonstration file's
        reason = "no such file" if exc.reason == "file not found" else exc.reason
        raise DemonstrationError(f"{file}: {reason}") from None
    rows: list[tuple[int, list[str]]] = []
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    try:
        for row in reader:
            n = reader.line_num
            if not row or row[0].lstrip().startswith("#"):
                continue
            if len(rows) > MAX_SAMPLES:
                raise DemonstrationError(
                    f"{file}: more than {MAX_SAMPLES} samples (line {n}); split the file"
                )
            rows.append((n, row))
    except csv.Error as exc:  # a field beyond csv's size limit, a stray quote
        line = reader.line_num
        raise DemonstrationError(f"{file}: line {line}: not valid CSV ({exc})") from None
    if not rows:
        raise DemonstrationError(f"{file}: empty file (a header row with a 't' column is needed)")
    header_line, header = rows[0]
    header = [h.strip() for h in header]
    if "t" not in header:
        raise DemonstrationError(
            f"{file}: missing column 't' (header on line {header_line}: {plain(','.join(header))})"
        )
    if any(not h for h in header):
        j = header.index("")
        raise DemonstrationError(
            f"{file}: line {header_line}: column {j + 1} of the header has no name"
        )
    if len(set(header)) != len(header):
        raise DemonstrationError(f"{file}: repeated column names in header {','.join(header)}")
    t_col = header.index("t")
    demo_col = header.index("demo") if "demo" in header else None
    pos_cols = [j for j, h in enumerate(header) if j not in (t_col, demo_col)]
    if not pos_cols:
        raise DemonstrationError(
            f"{file}: no position columns; the header needs e.g. t,x,y,z (got {','.join(header)})"
        )
    if len(pos_cols) > MAX_COLUMNS:
        raise DemonstrationError(
            f"{file}: {len(pos_cols)} position columns (at most {MAX_COLUMNS})"
        )
    groups: dict[str, list[tuple[int, list[float]]]] = {}
    for line, row in rows[1:]:
        if len(row) != len(header):
            raise DemonstrationError(
                f"{file}: line {line} has {len(row)} fields, the header has {len(header)} "
                "(ragged rows)"
            )
        values = [_csv_number(file, line, header[j], row[j]) for j in [t_col, *pos_cols]]
        label = row[demo_col].strip() if demo_col is not None else ""
        if label not in groups and len(groups) >= MAX_DEMOS:
            raise DemonstrationError(
                f"{file}: line {line}: more than {MAX_DEMOS} demonstrations in one file"
            )
        groups.setdefault(label, []).append((line, values))
    if not groups:
        raise DemonstrationError(f"{file}: header only, no samples")
    columns = tuple(header[j] for j in pos_cols)
    demos = []
    for label, samples in groups.items():
        data = np.array([v for _, v in samples], dtype=float)
        shown = label if len(label) <= 40 else label[:35] + " ..."
        name = f"{file} (demo {shown})" if demo_col is not None else str(file)
        _check_duration(name, data[:, 0])
        demos.append(Demonstration(data[:, 0], data[:, 1:], name=name, columns=columns))
    return demos


def _csv_number(file: Path, line: int, column: str, text: str) -> float:
    """A CSV field as a plain decimal number within the bounds, or an error naming it."""
    where = f"{file}: line {line}, column {plain(column)}"
    if not _NUMBER.match(text):
        try:
            value = float(text)
        except ValueError:
            raise DemonstrationError(f"{where}: {plain(text)} is not a number") from None
        if not math.isfinite(value):
            raise DemonstrationError(f"{where}: {plain(text)} is NaN or infinite")
        raise DemonstrationError(f"{where}: {plain(text)} is not a plain decimal number")
    value = float(text)
    bound = MAX_TIME if column == "t" else MAX_VALUE
    if not abs(value) <= bound:
        raise DemonstrationError(f"{where}: {text.strip()} is outside [-{bound:g}, {bound:g}]")
    return value


def _check_duration(name: str, t: np.ndarray) -> None:
    span = float(t.max() - t.min()) if t.size else 0.0
    if span > MAX_DURATION:
        raise DemonstrationError(
            f"{name}: lasts {span:g} s (at most {MAX_DURATION:g} s: learners roll out at 1 ms)"
        )


def _npz_array(file: Path, name: str, arr: np.ndarray, where: str) -> np.ndarray:
    """A demonstration array: real numbers within the bounds, finite (naming the index)."""
    if arr.dtype.kind not in "biuf":
        raise DemonstrationError(f"{where}: array {name!r} has dtype {arr.dtype}, not numbers")
    values = np.asarray(arr, dtype=float)
    if values.ndim not in (1, 2):
        raise DemonstrationError(f"{where}: array {name!r} has shape {values.shape}")
    if values.shape[0] > MAX_SAMPLES or (values.ndim == 2 and values.shape[1] > MAX_COLUMNS):
        raise DemonstrationError(
            f"{where}: array {name!r} has shape {values.shape} "
            f"(at most {MAX_SAMPLES} samples of {MAX_COLUMNS} coordinates)"
        )
    bound = MAX_TIME if name.startswith("t") else MAX_VALUE
    bad = ~(np.abs(values) <= bound)  # NaN compares False
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        value = values[index]
        what = "not finite" if not math.isfinite(value) else f"outside [-{bound:g}, {bound:g}]"
        row = f"sample {index[0]}" + (f", column {index[1]}" if len(index) > 1 else "")
        raise DemonstrationError(
            f"{where}: array {name!r}, {row}: {plain(float(value))} is {what} "
            f"({int(bad.sum())} bad values)"
        )
    return values


def _load_npz(file: Path) -> list[Demonstration]:
    arrays = read_npz(file, lambda reason: DemonstrationError(f"{file}: {reason}"))
    keys = set(arrays)
    columns: tuple[str, ...] = ()
    if "columns" in keys:
        raw = np.atleast_1d(arrays["columns"])
        if raw.dtype.kind not in "U" or raw.ndim != 1:
            raise DemonstrationError(f"{file}: array 'columns' must be a list of names")
        columns = tuple(str(c) for c in raw)
    if "t" in keys or "x" in keys:
        for key in ("t", "x"):
            if key not in keys:
                raise DemonstrationError(f"{file}: array '{key}' is missing")
        t = _npz_array(file, "t", arrays["t"], str(file))
        _check_duration(str(file), t)
        x = _npz_array(file, "x", arrays["x"], str(file))
        return [Demonstration(t, x, name=str(file), columns=columns)]
    indices = sorted(
        int(k[2:]) for k in keys if k[:2] in ("t_", "x_") and k[2:].isdigit() and len(k) <= 12
    )
    if not indices:
        raise DemonstrationError(
            f"{file}: no demonstrations; expected arrays 't' and 'x', or 't_0', 'x_0', ... "
            f"(found {plain(', '.join(sorted(keys)) or 'nothing')})"
        )
    n = max(indices) + 1
    if n > MAX_DEMOS:
        raise DemonstrationError(f"{file}: {n} demonstrations (at most {MAX_DEMOS})")
    demos = []
    total = 0
    for i in range(n):
        for key in (f"t_{i}", f"x_{i}"):
            if key not in keys:
                raise DemonstrationError(
                    f"{file}: array '{key}' is missing (indices must run from 0 to {n - 1})"
                )
        name = f"{file} (demo {i})"
        t = _npz_array(file, f"t_{i}", arrays[f"t_{i}"], name)
        _check_duration(name, t)
        x = _npz_array(file, f"x_{i}", arrays[f"x_{i}"], name)
        total += t.shape[0]
        if total > MAX_SAMPLES:
            raise DemonstrationError(f"{file}: more than {MAX_SAMPLES} samples")
        demos.append(Demonstration(t, x, name=name, columns=columns))
    return demos


def save_demonstrations(path: str | Path, demos: Demonstration | Sequence[Demonstration]) -> Path:
    """Write demonstrations in the documented CSV or NPZ format (chosen by suffix).

    Returns
    -------
    Path
        The written file.
    """
    items = as_demonstrations(demos, owner=str(path))
    file = Path(path)
    suffix = file.suffix.lower()
    columns = items[0].columns
    if suffix == ".csv":
        with file.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["demo", "t", *columns])
            for i, d in enumerate(items):
                for k in range(d.n_samples):
                    writer.writerow([i, repr(float(d.t[k])), *(repr(float(v)) for v in d.x[k])])
    elif suffix == ".npz":
        arrays: dict[str, Any] = {"columns": np.array(columns)}
        for i, d in enumerate(items):
            arrays[f"t_{i}"] = d.t
            arrays[f"x_{i}"] = d.x
        np.savez(file, **arrays)
    else:
        raise DemonstrationError(f"{file}: unknown format {suffix!r}; use .csv or .npz")
    return file


# ------------------------------------------------------------------- synthetic
def demos_from_trajectory(
    t: np.ndarray,
    positions: np.ndarray,
    n: int,
    noise_std: float,
    rng: np.random.Generator,
    *,
    time_warp: float = 0.08,
    duration_jitter: float = 0.1,
    start_std: float = 0.0,
    sensor_std: float = 0.0,
    n_samples: int | None = None,
) -> list[Demonstration]:
    """Noisy, time-warped copies of a task-space trajectory (synthetic kinesthetic demos).

    Copy ``i`` with normalised time ``u in [0, 1]`` is

    ``x_i(u) = p(t_0 + T w_i(u)) + delta_i(u) + (1 - u)^2 s_i + e_i``

    where ``p`` is a cubic spline through ``positions``, ``T`` the duration,
    ``w_i(u) = u + sum_{m=1..3} a_m sin(m pi u) / (m pi)`` with
    ``a_m ~ U(-time_warp, time_warp)`` a re-timing (``w(0) = 0``, ``w(1) = 1``
    and ``w' >= 1 - 3 time_warp > 0``, so it is strictly monotone),
    ``delta_i(u) = sum_{m=1..4} b_m sin(m pi u)`` with ``b_m ~ N(0, noise_std^2 / 2)``
    per coordinate a smooth shape deviation of RMS ``noise_std`` that
    vanishes at both ends, ``s_i ~ N(0, start_std^2)`` a start offset that
    fades out (with zero slope) before the goal, and ``e_i ~ N(0, sensor_std^2)``
    white noise. The copy's duration is ``T (1 + U(-1, 1) duration_jitter)``.

    Parameters
    ----------
    t : ndarray, shape (K,)
        Times, s, strictly increasing.
    positions : ndarray, shape (K, d)
        Task-space positions, m.
    n : int
        Number of demonstrations (>= 1).
    noise_std : float
        RMS of the smooth shape deviation, m (>= 0).
    rng : numpy.random.Generator
        Source of all randomness.
    time_warp : float
        Amplitude of the re-timing, in [0, 1/3).
    duration_jitter : float
        Relative spread of the durations, in [0, 1).
    start_std : float
        Standard deviation of the start offset, m (>= 0).
    sensor_std : float
        Standard deviation of white measurement noise, m (>= 0).
    n_samples : int, optional
        Samples per demonstration (default K).

    Returns
    -------
    list of Demonstration
        Each starts at ``t = 0``.

    Raises
    ------
    ValueError
        On a bad argument (the message names it).
    DemonstrationError
        If ``t`` / ``positions`` are not a valid trajectory.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    source = Demonstration(t, positions, name="demos_from_trajectory input")
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    for label, value in (
        ("noise_std", noise_std),
        ("start_std", start_std),
        ("sensor_std", sensor_std),
    ):
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{label} must be finite and >= 0, got {value}")
    if not (0.0 <= time_warp < 1.0 / 3.0):
        raise ValueError(f"time_warp must be in [0, 1/3) to keep time monotone, got {time_warp}")
    if not (0.0 <= duration_jitter < 1.0):
        raise ValueError(f"duration_jitter must be in [0, 1), got {duration_jitter}")
    m_out = source.n_samples if n_samples is None else int(n_samples)
    if m_out < 2:
        raise ValueError(f"n_samples must be >= 2, got {n_samples}")
    k_spline = min(3, source.n_samples - 1)
    spline = make_interp_spline(source.t, source.x, k=k_spline, axis=0)
    u = np.linspace(0.0, 1.0, m_out)
    t0, T, d = float(source.t[0]), source.duration, source.n_dims
    harmonics_w = np.arange(1, 4)
    harmonics_s = np.arange(1, 5)
    sin_w = np.sin(np.pi * np.outer(u, harmonics_w)) / (np.pi * harmonics_w)  # (M, 3)
    sin_s = np.sin(np.pi * np.outer(u, harmonics_s))  # (M, 4)
    fade = (1.0 - u) ** 2
    demos = []
    for i in range(n):
        a = rng.uniform(-time_warp, time_warp, size=harmonics_w.size)
        warped = np.clip(u + sin_w @ a, 0.0, 1.0)
        b = rng.normal(0.0, noise_std / math.sqrt(2.0), size=(harmonics_s.size, d))
        offset = rng.normal(0.0, start_std, size=d)
        x = spline(t0 + T * warped) + sin_s @ b + np.outer(fade, offset)
        if sensor_std > 0.0:
            x = x + rng.normal(0.0, sensor_std, size=x.shape)
        duration = T * (1.0 + duration_jitter * rng.uniform(-1.0, 1.0))
        demos.append(Demonstration(u * duration, x, name=f"synthetic demo {i}"))
    return demos
