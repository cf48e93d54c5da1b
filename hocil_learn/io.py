"""Model files and model kinds: save, load and fit the learners of :mod:`hocil_learn`.

Model kinds
-----------
:data:`MODEL_KINDS` names every learner that ``hocil learn`` fits and
``hocil run --source dmp|ds`` runs; :func:`fit_model` fits one by name:

==============  ======================================  ==========================
kind            class                                   ``hocil run --source``
==============  ======================================  ==========================
dmp             :class:`~hocil_learn.dmp.DMP`           dmp
enhanced-dmp    :class:`~hocil_learn.dmp.EnhancedDMP`   dmp (its default)
gmm-dmp         :class:`~hocil_learn.dmp.GMMDMP`        dmp
gmr-ds          :class:`~hocil_learn.ds.GMMDynamicalSystem`, ``stable=False``  ds
stable-ds       :class:`~hocil_learn.ds.GMMDynamicalSystem`, ``stable=True``   ds (its default)
==============  ======================================  ==========================

Model file format (version 1)
-----------------------------
A model file is a NumPy ``.npz`` archive (:func:`numpy.savez_compressed`)
of plain numeric arrays plus one string array, readable with
``numpy.load(path, allow_pickle=False)``; nothing is pickled.

* ``header``: a 0-d string array holding a JSON object with

  - ``format``: ``"hocil-model"``;
  - ``version``: ``1`` (an integer; files of a newer version are refused);
  - ``model``: the class name, ``DMP``, ``EnhancedDMP``, ``GMMDMP`` or
    ``GMMDynamicalSystem``; ``kind``: the model kind above (informative);
  - ``hyperparameters``: the constructor arguments (numbers, strings,
    lists, ``null``), e.g. ``n_basis``, ``stiffness``, ``damping``,
    ``decay``, ``width``, ``smoothing``, ``regularization`` for the DMPs
    (plus ``min_amplitude`` for :class:`~hocil_learn.dmp.DMP`;
    ``n_components``, ``reg_covar``, ``max_iter``, ``tol`` for
    :class:`~hocil_learn.dmp.GMMDMP`), and ``n_components``, ``stable``,
    ``stability_margin``, ``reg_covar``, ``max_iter``, ``max_samples``,
    ``attractor``, ``optimizer``, ``ridge`` for the dynamical system;
  - ``attributes``: the learned scalars (``n_dims_``, ``tau_`` for the DMPs;
    ``n_features_in_``, ``scale_``, ``fit_info`` for the dynamical system;
    ``gmm_converged``, ``gmm_n_iter``, ``gmm_log_likelihood`` for the GMMDMP);
  - ``configuration``: the current configuration's scalars (``tau``, s, and
    ``coupling``: ``null`` or an obstacle coupling's ``gain``, ``alpha``,
    ``distance_scale``, ``eps``);
  - ``arrays``: the names of the arrays that follow (all float64 unless noted);
  - ``metadata``: free JSON given to :func:`save_model` (``hocil learn``
    records the demonstrations, the fit time and the reproduction error).

* the arrays, by model (d dimensions, N kernels, K components):

  - every DMP: ``weights_`` (d, N), ``centers_`` (N,), ``variances_`` (N,),
    ``start_``, ``goal_`` (d,) (demonstrated means), ``stiffness_gain``,
    ``damping_gain`` (d,) (``K_p``, ``K_d`` per coordinate), ``start``,
    ``goal``, ``start_velocity`` (d,) (the configuration), and with an
    obstacle coupling ``coupling_centers`` (O, d), ``coupling_radii`` (O,);
  - :class:`~hocil_learn.dmp.DMP` also ``unscaled_`` (d,) of bool;
  - :class:`~hocil_learn.dmp.GMMDMP` also ``goal_path_`` (d,),
    ``gmm_weights`` (K,), ``gmm_means`` (K, d + 1), ``gmm_covariances``
    (K, d + 1, d + 1), ``gmm_log_likelihood_history`` (n,);
  - the dynamical system: ``attractor_`` (d,), ``priors_`` (K,), ``means_``
    (K, d), ``covariances_`` (K, d, d), ``A_`` (K, d, d), ``b_`` (K, d),
    ``start``, ``goal`` (d,) (the configuration).

Loading checks the header keys, the format, the version, the model name,
every listed array's presence, shape and finiteness (``NaN`` is refused),
and for a stable dynamical system Eq. (4.40); each problem raises
:class:`ModelFileError` naming the file and the key. A loaded model is the
same class with the same learned and configured state, so its roll-outs are
identical to the saved model's. The random generator of a learner
(``GMMDMP``, ``GMMDynamicalSystem``) is only used by ``fit`` and is not
saved; the loaded model gets ``numpy.random.default_rng(0)`` unless one is
passed to :func:`load_model`.

Files are written atomically: to a temporary file in the same folder, which
is flushed to disk and renamed over the target, so an interrupted save never
leaves a truncated model file (nor destroys the previous one).
"""

from __future__ import annotations

import json
import math
import os
import uuid
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np

from hocil.errors import ModelFileError

if TYPE_CHECKING:
    from hocil_learn.demos import Demonstration
    from hocil_learn.dmp import DMP, GMMDMP, EnhancedDMP
    from hocil_learn.ds import GMMDynamicalSystem

    #: Any model :func:`save_model` stores.
    LearnedModel: TypeAlias = DMP | EnhancedDMP | GMMDMP | GMMDynamicalSystem

# The learners (and scipy) are imported where they are used, so that the CLI,
# which needs MODEL_KINDS for its --help, starts without them.

__all__ = [
    "FORMAT",
    "MODEL_KINDS",
    "VERSION",
    "LoadedModel",
    "ModelKind",
    "fit_model",
    "fit_summary",
    "kind_of",
    "load_model",
    "read_model_file",
    "reproduction_errors",
    "save_model",
]

#: ``header.format`` of every model file.
FORMAT = "hocil-model"
#: The model file version written (and the newest one read).
VERSION = 1

_HEADER_KEYS = ("format", "version", "model", "hyperparameters", "attributes", "arrays")


# ------------------------------------------------------------------ model kinds
@dataclass(frozen=True)
class ModelKind:
    """A learner that ``hocil learn`` can fit.

    Attributes
    ----------
    name : str
        The kind's name (``hocil learn KIND``).
    family : str
        ``"dmp"`` or ``"ds"``: the ``hocil run --source`` that runs it.
    description : str
        One line for ``--help``.
    default_components : int or None
        Default number of GMM components (None: the learner has none).
    default_kernels : int or None
        Default number of DMP kernels per coordinate (None: none).
    """

    name: str
    family: str
    description: str
    default_components: int | None = None
    default_kernels: int | None = None


#: The kinds, by name (see the module docstring).
MODEL_KINDS: dict[str, ModelKind] = {
    k.name: k
    for k in (
        ModelKind("dmp", "dmp", "classic DMP, Eqs. (3.17)-(3.20)", None, 50),
        ModelKind("enhanced-dmp", "dmp", "DMP with goal adaptation, Eqs. (3.21)-(3.26)", None, 50),
        ModelKind("gmm-dmp", "dmp", "GMM-based DMP, Eq. (3.2)", 10, 50),
        ModelKind("gmr-ds", "ds", "unconstrained GMR dynamical system, Eqs. (4.5)-(4.8)", 6),
        ModelKind("stable-ds", "ds", "stable GMM dynamical system, Eqs. (4.40), (4.43)", 6),
    )
}


def kind_of(model: Any) -> str:
    """The model kind of a model instance (see :data:`MODEL_KINDS`).

    Raises
    ------
    TypeError
        For a class this module cannot save (subclasses included: their
        behaviour may differ from what a file can restore).
    """
    from hocil_learn.dmp import DMP, GMMDMP, EnhancedDMP
    from hocil_learn.ds import GMMDynamicalSystem

    cls = type(model)
    if cls is DMP:
        return "dmp"
    if cls is EnhancedDMP:
        return "enhanced-dmp"
    if cls is GMMDMP:
        return "gmm-dmp"
    if cls is GMMDynamicalSystem:
        return "stable-ds" if model.stable else "gmr-ds"
    raise TypeError(
        f"cannot save a {cls.__name__}; supported: DMP, EnhancedDMP, GMMDMP, GMMDynamicalSystem"
    )


def _count(value: int | None, name: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def fit_model(
    kind: str,
    demos: Demonstration | Sequence[Demonstration],
    rng: np.random.Generator,
    *,
    n_components: int | None = None,
    n_kernels: int | None = None,
) -> LearnedModel:
    """Fit a learner of the given kind to demonstrations.

    Parameters
    ----------
    kind : str
        A key of :data:`MODEL_KINDS`.
    demos : Demonstration or sequence of Demonstration
        Positions in m (world coordinates for ``hocil run``).
    rng : numpy.random.Generator
        EM initialisation of the GMM-based kinds (unused by the others).
    n_components : int, optional
        GMM components K (GMM-based kinds; default per kind, see
        :data:`MODEL_KINDS`).
    n_kernels : int, optional
        Kernels per coordinate N (DMP kinds; default 50).

    Returns
    -------
    DMP, EnhancedDMP, GMMDMP or GMMDynamicalSystem
        Fitted, configured at the demonstrations' mean start and goal (the
        dynamical system: the first demonstration's start, the attractor).

    Raises
    ------
    ValueError
        On an unknown kind, a bad count, or (from the learner) data it
        cannot fit, e.g. fewer samples than components.
    DemonstrationError
        If the demonstrations are unusable.
    UnstableModelError
        If a stable dynamical system fails its Eq. (4.40) check.
    """
    from hocil_learn.demos import as_demonstrations
    from hocil_learn.dmp import DMP, GMMDMP, EnhancedDMP
    from hocil_learn.ds import GMMDynamicalSystem

    if kind not in MODEL_KINDS:
        raise ValueError(f"unknown model kind {kind!r}; choose one of {', '.join(MODEL_KINDS)}")
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    spec = MODEL_KINDS[kind]
    for value, attr, label, what in (
        (n_components, "default_components", "n_components", "GMM components"),
        (n_kernels, "default_kernels", "n_kernels", "DMP kernels"),
    ):
        if value is not None and getattr(spec, attr) is None:
            users = [k.name for k in MODEL_KINDS.values() if getattr(k, attr) is not None]
            raise ValueError(f"{kind} has no {what}; {label} applies to {', '.join(users)}")
    components = _count(n_components, "n_components") or spec.default_components or 1
    kernels = _count(n_kernels, "n_kernels") or spec.default_kernels or 2
    items = as_demonstrations(demos, owner=f"fit {kind}")
    model: LearnedModel
    if kind == "dmp":
        model = DMP(n_basis=kernels)
    elif kind == "enhanced-dmp":
        model = EnhancedDMP(n_basis=kernels)
    elif kind == "gmm-dmp":
        model = GMMDMP(n_components=components, rng=rng, n_basis=kernels)
    else:
        model = GMMDynamicalSystem(components, stable=kind == "stable-ds", rng=rng)
    model.fit(items)
    return model


def reproduction_errors(
    model: LearnedModel, demos: Sequence[Demonstration]
) -> tuple[np.ndarray, np.ndarray]:
    """How well the model reproduces each demonstration, in time and as a path.

    Each demonstration is reproduced from its own start: a DMP configured to
    its start, goal and duration and rolled out at 1 ms; the dynamical
    system started there with its own attractor and integrated for the
    demonstration's duration at its mean sample period. The model's
    configuration is restored afterwards.

    Returns
    -------
    timed : ndarray, shape (n_demos,)
        RMS distance at the demonstration's sample times (the reproduction
        interpolated linearly), m; includes the timing differences between
        the demonstrations (a DMP reproduces their mean timing).
    path : ndarray, shape (n_demos,)
        RMS distance from each demonstrated sample to the nearest
        reproduced sample, m: the shape error, independent of timing.
    """
    from scipy.spatial import cKDTree

    from hocil_learn.demos import as_demonstrations
    from hocil_learn.ds import GMMDynamicalSystem

    items = as_demonstrations(list(demos), owner="reproduction_errors")
    timed = np.empty(len(items))
    path = np.empty(len(items))

    def reproduce(demo: Demonstration) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(model, GMMDynamicalSystem):
            dt = float(np.mean(np.diff(demo.t)))
            model.configure(start=demo.x[0], goal=model.attractor_)
            t, xs, _, _ = model.rollout_batch(
                demo.x[:1], dt=dt, max_duration=demo.duration + 0.5 * dt, tol=1e-12
            )
            return t, xs[:, 0]
        model.configure(start=demo.x[0], goal=demo.x[-1], tau=demo.duration)
        t, x, _, _ = model.rollout(1e-3, duration=demo.duration)
        return t, x

    if isinstance(model, GMMDynamicalSystem):
        saved: dict[str, Any] = {"start": model.start, "goal": model.goal}
    else:
        saved = {"start": model.start.copy(), "goal": model.goal.copy(), "tau": model.tau}
    try:
        for i, demo in enumerate(items):
            t, x = reproduce(demo)
            times = demo.t - demo.t[0]
            rep = np.column_stack([np.interp(times, t, x[:, j]) for j in range(demo.n_dims)])
            timed[i] = math.sqrt(float(np.mean(np.sum((rep - demo.x) ** 2, axis=1))))
            nearest, _ = cKDTree(x).query(demo.x)
            path[i] = math.sqrt(float(np.mean(nearest**2)))
    finally:
        model.configure(**saved)
    return timed, path


# ------------------------------------------------------------------- encoding
def _floats(value: Any) -> Any:
    """A gain (float or sequence) as JSON: float or list of float."""
    arr = np.asarray(value, dtype=float)
    return float(arr) if arr.ndim == 0 else [float(v) for v in arr.ravel()]


def _encode_coupling(model: Any, path: Path) -> tuple[dict[str, Any] | None, dict[str, np.ndarray]]:
    from hocil_learn.dmp import ObstacleCoupling

    coupling = model.coupling
    if coupling is None:
        return None, {}
    if type(coupling) is not ObstacleCoupling:
        raise ModelFileError(
            path,
            f"cannot save the coupling term {type(coupling).__name__}: only ObstacleCoupling "
            "is stored; remove it first (model.coupling = None)",
        )
    assert coupling.radii is not None
    scalars = {
        "gain": float(coupling.gain),
        "alpha": float(coupling.alpha),
        "distance_scale": (
            None if coupling.distance_scale is None else float(coupling.distance_scale)
        ),
        "eps": float(coupling._eps),
    }
    return scalars, {"coupling_centers": coupling.centers, "coupling_radii": coupling.radii}


def _encode(model: LearnedModel, path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Header fields (without format/version/metadata) and arrays of a fitted model."""
    from hocil_learn.dmp import DMP, GMMDMP
    from hocil_learn.ds import GMMDynamicalSystem

    kind = kind_of(model)
    arrays: dict[str, np.ndarray] = {}
    if isinstance(model, GMMDynamicalSystem):
        if not hasattr(model, "A_"):
            raise ModelFileError(path, "GMMDynamicalSystem is not fitted; call fit(demos) first")
        hyper: dict[str, Any] = {
            "n_components": model.n_components,
            "stable": model.stable,
            "stability_margin": model.stability_margin,
            "reg_covar": model.reg_covar,
            "max_iter": model.max_iter,
            "max_samples": model.max_samples,
            "attractor": None if model.attractor is None else _floats(model.attractor),
            "optimizer": model.optimizer,
            "ridge": model.ridge,
            "mixture_reg": model.mixture_reg,
            "gtol": model.gtol,
        }
        info = model.fit_info_
        attributes: dict[str, Any] = {
            "n_features_in_": int(model.n_features_in_),
            "scale_": float(model.scale_),
            "fit_info": {
                "mse_initial": float(info.mse_initial),
                "mse_final": float(info.mse_final),
                "n_iter": int(info.n_iter),
                "success": bool(info.success),
                "message": str(info.message),
                "n_samples": int(info.n_samples),
            },
        }
        for name in ("attractor_", "priors_", "means_", "covariances_", "A_", "b_"):
            arrays[name] = getattr(model, name)
        arrays["start"], arrays["goal"] = model.start, model.goal
        configuration: dict[str, Any] = {}
    else:
        if model.weights_ is None:
            raise ModelFileError(path, f"{type(model).__name__} is not fitted; call fit first")
        hyper = {
            "n_basis": model.n_basis,
            "stiffness": _floats(model.stiffness),
            "damping": None if model.damping is None else _floats(model.damping),
            "decay": model.decay,
            "width": model.width,
            "smoothing": (
                model.smoothing
                if model.smoothing is None or model.smoothing == "gcv"
                else float(model.smoothing)
            ),
            "regularization": model.regularization,
        }
        attributes = {"n_dims_": int(model.n_dims_), "tau_": float(model.tau_)}
        arrays.update(
            weights_=model.weights_,
            centers_=model.centers_,
            variances_=model.variances_,
            start_=model.start_,
            goal_=model.goal_,
            stiffness_gain=model._kp,
            damping_gain=model._kd,
            start=model.start,
            goal=model.goal,
            start_velocity=model.start_velocity,
        )
        if isinstance(model, DMP):
            hyper["min_amplitude"] = model.min_amplitude
            arrays["unscaled_"] = np.asarray(model.unscaled_, dtype=bool)
        if isinstance(model, GMMDMP):
            hyper.update(
                n_components=model.n_components,
                reg_covar=model.reg_covar,
                max_iter=model.max_iter,
                tol=model.tol,
            )
            gmm = model.gmm_
            attributes.update(
                gmm_converged=bool(gmm.converged_),
                gmm_n_iter=int(gmm.n_iter_),
                gmm_log_likelihood=(
                    float(gmm.log_likelihood_) if math.isfinite(gmm.log_likelihood_) else None
                ),
            )
            arrays.update(
                goal_path_=model.goal_path_,
                gmm_weights=gmm.weights_,
                gmm_means=gmm.means_,
                gmm_covariances=gmm.covariances_,
                gmm_log_likelihood_history=gmm.log_likelihood_history_,
            )
        coupling, coupling_arrays = _encode_coupling(model, path)
        arrays.update(coupling_arrays)
        configuration = {"tau": float(model.tau), "coupling": coupling}
    fields = {
        "model": type(model).__name__,
        "kind": kind,
        "hyperparameters": hyper,
        "attributes": attributes,
        "configuration": configuration,
        "arrays": sorted(arrays),
    }
    out = {}
    for name, value in arrays.items():
        arr = np.asarray(value)
        out[name] = arr if arr.dtype == bool else np.asarray(arr, dtype=np.float64)
        if out[name].dtype != bool and not np.isfinite(out[name]).all():
            raise ModelFileError(
                path, f"refusing to save: array '{name}' has NaN or infinite values"
            )
    return fields, out


# -------------------------------------------------------------------- saving
def _jsonable(value: Any) -> Any:
    """Metadata as plain JSON (numpy scalars and arrays converted, paths as strings)."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"metadata value {value!r} ({type(value).__name__}) is not JSON-serialisable")


def save_model(
    model: LearnedModel, path: str | Path, metadata: Mapping[str, Any] | None = None
) -> Path:
    """Write a fitted model to a model file (format in the module docstring), atomically.

    Parameters
    ----------
    model : DMP, EnhancedDMP, GMMDMP or GMMDynamicalSystem
        Fitted; its current configuration (start, goal, time constant,
        obstacle coupling) is saved with it.
    path : path
        The file to write (``.npz`` by convention; the name is used as given).
        Missing parent folders are created.
    metadata : mapping, optional
        JSON-serialisable information stored in ``header.metadata``.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    TypeError
        If the model's class cannot be saved or the metadata is not JSON.
    ModelFileError
        If the model is not fitted, holds a coupling that cannot be saved or
        non-finite values, or the file cannot be written.
    """
    file = Path(path)
    fields, arrays = _encode(model, file)
    header = {
        "format": FORMAT,
        "version": VERSION,
        **fields,
        "metadata": _jsonable(dict(metadata or {})),
    }
    text = json.dumps(header, allow_nan=False, sort_keys=False)
    if "header" in arrays:
        raise ModelFileError(file, "internal error: an array is named 'header'")
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ModelFileError(file, f"cannot create the folder ({exc.strerror})") from None
    tmp = file.parent / f".{file.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        # os.open with mode 0o666 honours the umask (mkstemp would make it 0o600).
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "wb") as fh:
            payload: dict[str, Any] = {"header": np.array(text), **arrays}
            np.savez_compressed(fh, **payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, file)
    except OSError as exc:
        raise ModelFileError(file, f"cannot write the model file ({exc.strerror or exc})") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return file


# ------------------------------------------------------------------- loading
@dataclass
class LoadedModel:
    """A model read from a file, with its header.

    Attributes
    ----------
    model : DMP, EnhancedDMP, GMMDMP or GMMDynamicalSystem
        The restored model.
    kind : str
        Its model kind (:data:`MODEL_KINDS`).
    version : int
        The file's format version.
    metadata : dict
        ``header.metadata``.
    path : Path
        The file.
    """

    model: LearnedModel
    kind: str
    version: int
    metadata: dict[str, Any] = field(default_factory=dict)
    path: Path = Path()


class _Reader:
    """Validated access to a model file's header and arrays; errors name the file and key."""

    def __init__(self, file: Path, header: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        self.file = file
        self.header = header
        self.arrays = arrays

    def fail(self, reason: str) -> ModelFileError:
        return ModelFileError(self.file, reason)

    def section(self, name: str) -> dict[str, Any]:
        value = self.header.get(name, {})
        if not isinstance(value, dict):
            raise self.fail(f"header key '{name}' must be a JSON object, got {value!r}")
        return value

    def value(self, section: str, key: str) -> Any:
        values = self.section(section)
        if key not in values:
            raise self.fail(f"missing key '{section}.{key}' in the header")
        return values[key]

    def number(self, section: str, key: str, integer: bool = False) -> Any:
        value = self.value(section, key)
        ok = isinstance(value, int) if integer else isinstance(value, (int, float))
        if isinstance(value, bool) or not ok:
            kind = "an integer" if integer else "a number"
            raise self.fail(f"header key '{section}.{key}' must be {kind}, got {value!r}")
        if not math.isfinite(value):
            raise self.fail(f"header key '{section}.{key}' is NaN or infinite")
        return value

    def array(self, name: str, shape: tuple[int, ...] | None = None, boolean: bool = False) -> Any:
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
        if shape is not None and arr.shape != shape:
            raise self.fail(f"array '{name}' has shape {arr.shape}, expected {shape}")
        # order="K" keeps a Fortran-ordered array (the DMP weights) Fortran-ordered:
        # products with it then round exactly as they did before saving.
        return arr.copy(order="K")


def _read_archive(file: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    if not file.is_file():
        raise ModelFileError(file, "no such file")
    if not zipfile.is_zipfile(file):
        raise ModelFileError(file, "not a model file: not an .npz (zip) archive")
    try:
        archive = np.load(file, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ModelFileError(
            file, f"not a model file: not a readable .npz archive ({exc})"
        ) from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        archive_type = type(archive).__name__
        raise ModelFileError(file, f"not a model file: a single array ({archive_type}), not .npz")
    try:
        with archive:
            if "header" not in archive.files:
                raise ModelFileError(
                    file, "missing key 'header' (not a hocil model file; see hocil_learn.io)"
                )
            arrays = {name: archive[name] for name in archive.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ModelFileError(file, f"corrupted archive ({exc})") from None
    raw = arrays.pop("header")
    if raw.dtype.kind != "U" or raw.shape != ():
        raise ModelFileError(file, "key 'header' must be a JSON string")
    try:
        header = json.loads(str(raw[()]))
    except json.JSONDecodeError as exc:
        raise ModelFileError(file, f"key 'header' is not valid JSON ({exc})") from None
    if not isinstance(header, dict):
        raise ModelFileError(file, "key 'header' must hold a JSON object")
    for key in _HEADER_KEYS:
        if key not in header:
            raise ModelFileError(file, f"missing key '{key}' in the header")
    if header["format"] != FORMAT:
        raise ModelFileError(file, f"header format is {header['format']!r}, expected {FORMAT!r}")
    version = header["version"]
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise ModelFileError(file, f"header version must be an integer >= 1, got {version!r}")
    if version > VERSION:
        raise ModelFileError(
            file,
            f"wrong version: format version {version} is newer than this hocil reads "
            f"(up to {VERSION}); upgrade hocil",
        )
    listed = header["arrays"]
    if not isinstance(listed, list) or not all(isinstance(n, str) for n in listed):
        raise ModelFileError(file, "header key 'arrays' must be a list of array names")
    for name in listed:
        if name not in arrays:
            raise ModelFileError(file, f"missing key '{name}' (listed in the header's arrays)")
    return header, arrays


def _construct(reader: _Reader, factory: Callable[[], Any]) -> Any:
    try:
        return factory()
    except (TypeError, ValueError) as exc:
        raise reader.fail(f"bad hyperparameters: {exc}") from None


def _decode_primitive(reader: _Reader, cls_name: str, rng: np.random.Generator) -> Any:
    from hocil_learn.dmp import DMP, GMMDMP, EnhancedDMP, ObstacleCoupling
    from hocil_learn.gmm import GaussianMixture

    hp = reader.section("hyperparameters")
    for key in ("n_basis", "stiffness", "damping", "decay", "width", "smoothing"):
        reader.value("hyperparameters", key)
    common = {
        "n_basis": reader.number("hyperparameters", "n_basis", integer=True),
        "stiffness": hp["stiffness"],
        "damping": hp["damping"],
        "decay": reader.number("hyperparameters", "decay"),
        "width": reader.number("hyperparameters", "width"),
        "smoothing": hp["smoothing"],
        "regularization": reader.number("hyperparameters", "regularization"),
    }
    model: Any
    if cls_name == "DMP":
        amplitude = reader.number("hyperparameters", "min_amplitude")
        model = _construct(reader, lambda: DMP(min_amplitude=amplitude, **common))
    elif cls_name == "EnhancedDMP":
        model = _construct(reader, lambda: EnhancedDMP(**common))
    else:
        extra = {
            "n_components": reader.number("hyperparameters", "n_components", integer=True),
            "reg_covar": reader.number("hyperparameters", "reg_covar"),
            "max_iter": reader.number("hyperparameters", "max_iter", integer=True),
            "tol": reader.number("hyperparameters", "tol"),
        }
        model = _construct(reader, lambda: GMMDMP(rng=rng, **extra, **common))
    d = reader.number("attributes", "n_dims_", integer=True)
    if d < 1:
        raise reader.fail(f"header key 'attributes.n_dims_' must be >= 1, got {d}")
    n = model.n_basis
    vec = (d,)
    model.n_dims_ = d
    model.tau_ = float(reader.number("attributes", "tau_"))
    model.weights_ = reader.array("weights_", (d, n))
    model.centers_ = reader.array("centers_", (n,))
    model.variances_ = reader.array("variances_", (n,))
    model.start_ = reader.array("start_", vec)
    model.goal_ = reader.array("goal_", vec)
    model._kp = reader.array("stiffness_gain", vec)
    model._kd = reader.array("damping_gain", vec)
    if (model._kp <= 0).any() or (model.variances_ <= 0).any() or model.tau_ <= 0:
        raise reader.fail("stiffness_gain, variances_ and tau_ must be positive")
    if cls_name == "DMP":
        model.unscaled_ = reader.array("unscaled_", vec, boolean=True)
    if cls_name == "GMMDMP":
        k = model.n_components
        gmm = GaussianMixture(
            k, reg_covar=model.reg_covar, max_iter=model.max_iter, tol=model.tol, rng=rng
        )
        gmm.weights_ = reader.array("gmm_weights", (k,))
        gmm.means_ = reader.array("gmm_means", (k, d + 1))
        gmm.covariances_ = reader.array("gmm_covariances", (k, d + 1, d + 1))
        history = reader.array("gmm_log_likelihood_history")
        if history.ndim != 1:
            raise reader.fail("array 'gmm_log_likelihood_history' must be 1-D")
        gmm.log_likelihood_history_ = history
        gmm.converged_ = bool(reader.value("attributes", "gmm_converged"))
        gmm.n_iter_ = int(reader.number("attributes", "gmm_n_iter", integer=True))
        ll = reader.value("attributes", "gmm_log_likelihood")
        gmm.log_likelihood_ = float("nan") if ll is None else float(ll)
        try:
            np.linalg.cholesky(gmm.covariances_)
        except np.linalg.LinAlgError:
            raise reader.fail("array 'gmm_covariances' is not positive definite") from None
        model.gmm_ = gmm
        model.goal_path_ = reader.array("goal_path_", vec)
    model._cache = {}
    model.coupling = None
    model.start_velocity = reader.array("start_velocity", vec)
    model.start = reader.array("start", vec)
    model.goal = reader.array("goal", vec)
    model._tau = float(reader.number("configuration", "tau"))
    if model._tau <= 0:
        raise reader.fail(f"header key 'configuration.tau' must be positive, got {model._tau}")
    coupling = reader.section("configuration").get("coupling")
    if coupling is not None:
        if not isinstance(coupling, dict):
            raise reader.fail("header key 'configuration.coupling' must be an object or null")
        centers = reader.array("coupling_centers")
        radii = reader.array("coupling_radii", (centers.shape[0],) if centers.ndim == 2 else None)
        try:
            model.coupling = ObstacleCoupling(
                centers,
                gain=float(coupling["gain"]),
                alpha=float(coupling["alpha"]),
                radii=radii,
                distance_scale=coupling["distance_scale"],
                _eps=float(coupling["eps"]),
            )
        except KeyError as exc:
            raise reader.fail(f"missing key 'configuration.coupling.{exc.args[0]}'") from None
        except (TypeError, ValueError) as exc:
            raise reader.fail(f"bad obstacle coupling in the configuration: {exc}") from None
    return model


def _decode_ds(reader: _Reader, rng: np.random.Generator) -> GMMDynamicalSystem:
    from hocil_learn.ds import DSFitInfo, GMMDynamicalSystem

    hp = reader.section("hyperparameters")
    for key in ("stable", "attractor", "optimizer"):
        reader.value("hyperparameters", key)
    attractor = hp["attractor"]
    kwargs = {
        "stable": bool(hp["stable"]),
        "stability_margin": reader.number("hyperparameters", "stability_margin"),
        "reg_covar": reader.number("hyperparameters", "reg_covar"),
        "max_iter": reader.number("hyperparameters", "max_iter", integer=True),
        "max_samples": reader.number("hyperparameters", "max_samples", integer=True),
        "attractor": None if attractor is None else np.asarray(attractor, dtype=float),
        "optimizer": str(hp["optimizer"]),
        "ridge": reader.number("hyperparameters", "ridge"),
    }
    # Files written before these fit settings were stored lack them; the
    # model then refits with the defaults (they do not affect predictions).
    for key in ("mixture_reg", "gtol"):
        if key in hp:
            kwargs[key] = reader.number("hyperparameters", key)
    k = reader.number("hyperparameters", "n_components", integer=True)
    model = _construct(reader, lambda: GMMDynamicalSystem(k, rng=rng, **kwargs))
    d = reader.number("attributes", "n_features_in_", integer=True)
    if d < 1:
        raise reader.fail(f"header key 'attributes.n_features_in_' must be >= 1, got {d}")
    model.n_features_in_ = d
    model.scale_ = float(reader.number("attributes", "scale_"))
    model.attractor_ = reader.array("attractor_", (d,))
    model.priors_ = reader.array("priors_", (k,))
    model.means_ = reader.array("means_", (k, d))
    model.covariances_ = reader.array("covariances_", (k, d, d))
    model.A_ = reader.array("A_", (k, d, d))
    model.b_ = reader.array("b_", (k, d))
    if (model.priors_ < 0).any() or not model.priors_.sum() > 0:
        raise reader.fail("array 'priors_' must be non-negative and not all zero")
    try:
        np.linalg.cholesky(model.covariances_)
    except np.linalg.LinAlgError:
        raise reader.fail("array 'covariances_' is not positive definite") from None
    info = reader.value("attributes", "fit_info")
    try:
        model.fit_info_ = DSFitInfo(
            float(info["mse_initial"]),
            float(info["mse_final"]),
            int(info["n_iter"]),
            bool(info["success"]),
            str(info["message"]),
            int(info["n_samples"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise reader.fail(f"bad header key 'attributes.fit_info' ({exc!r})") from None
    model._start = reader.array("start", (d,))
    model._goal = reader.array("goal", (d,))
    if model.stable:
        report = model.check_stability()
        if not report.ok:
            raise reader.fail(
                f"the stable dynamical system violates Eq. (4.40): {report.summary()}"
            )
    return model


def read_model_file(path: str | Path, rng: np.random.Generator | None = None) -> LoadedModel:
    """Read a model file (format in the module docstring) with its header.

    Parameters
    ----------
    path : path
        The model file.
    rng : numpy.random.Generator, optional
        Generator for a re-fit of a GMM-based model (default
        ``numpy.random.default_rng(0)``; roll-outs do not use it).

    Returns
    -------
    LoadedModel

    Raises
    ------
    ModelFileError
        If the file is missing, not a model file, of an unknown model type or
        a newer version, or has a missing, misshapen or non-finite entry.
    """
    file = Path(path)
    gen = np.random.default_rng(0) if rng is None else rng
    if not isinstance(gen, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(gen).__name__}")
    header, arrays = _read_archive(file)
    reader = _Reader(file, header, arrays)
    cls_name = header["model"]
    model: LearnedModel
    if cls_name in ("DMP", "EnhancedDMP", "GMMDMP"):
        model = _decode_primitive(reader, cls_name, gen)
    elif cls_name == "GMMDynamicalSystem":
        model = _decode_ds(reader, gen)
    else:
        raise ModelFileError(
            file,
            f"unknown model type {cls_name!r}; this hocil reads DMP, EnhancedDMP, GMMDMP "
            "and GMMDynamicalSystem",
        )
    metadata = header.get("metadata") or {}
    if not isinstance(metadata, dict):
        raise ModelFileError(file, "header key 'metadata' must be a JSON object")
    return LoadedModel(model, kind_of(model), int(header["version"]), metadata, file)


def load_model(path: str | Path, rng: np.random.Generator | None = None) -> LearnedModel:
    """Load a model saved by :func:`save_model`: the same class, configuration and roll-outs.

    See :func:`read_model_file` (which also returns the header's metadata).
    """
    return read_model_file(path, rng).model


def fit_summary(
    model: LearnedModel, demos: Sequence[Demonstration], fit_time: float
) -> dict[str, Any]:
    """What ``hocil learn`` prints and stores: fit time, reproduction error, stability.

    Returns
    -------
    dict
        ``kind``, ``n_demonstrations``, ``n_dims``, ``n_samples``, ``fit_time_s``,
        ``reproduction_rms_m`` (at the demonstrations' times, over all of
        them) and ``reproduction_rms_per_demo_m``, ``path_rms_m`` and
        ``path_rms_per_demo_m`` (nearest-point, timing-free; see
        :func:`reproduction_errors`), all in m; for a dynamical system also
        ``eq_4_40_holds``, ``stability`` (the one-line check) and
        ``fit_info`` (training velocity MSE before and after, iterations).
    """
    from hocil_learn.ds import GMMDynamicalSystem

    timed, path = reproduction_errors(model, demos)
    summary: dict[str, Any] = {
        "kind": kind_of(model),
        "n_demonstrations": len(demos),
        "n_dims": demos[0].n_dims,
        "n_samples": int(sum(d.n_samples for d in demos)),
        "fit_time_s": float(fit_time),
        "reproduction_rms_m": float(np.sqrt(np.mean(timed**2))),
        "reproduction_rms_per_demo_m": [float(e) for e in timed],
        "path_rms_m": float(np.sqrt(np.mean(path**2))),
        "path_rms_per_demo_m": [float(e) for e in path],
    }
    if isinstance(model, GMMDynamicalSystem):
        report = model.check_stability()
        summary["eq_4_40_holds"] = report.ok
        summary["stability"] = report.summary()
        summary["fit_info"] = {
            "mse_initial": model.fit_info_.mse_initial,
            "mse_final": model.fit_info_.mse_final,
            "n_iter": model.fit_info_.n_iter,
        }
    return summary
