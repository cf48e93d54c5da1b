"""Model files and model kinds: save, load and fit the learners of :mod:`hocil_learn`.

Model kinds
-----------
:data:`MODEL_KINDS` (a :class:`hocil.registry.Registry`) names every learner
that ``hocil learn`` fits and ``hocil run --source dmp|ds`` runs;
:func:`fit_model` fits one by name:

==============  ======================================  ==========================
kind            class                                   ``hocil run --source``
==============  ======================================  ==========================
dmp             :class:`~hocil_learn.dmp.DMP`           dmp
enhanced-dmp    :class:`~hocil_learn.dmp.EnhancedDMP`   dmp (its default)
gmm-dmp         :class:`~hocil_learn.dmp.GMMDMP`        dmp
gmr-ds          :class:`~hocil_learn.ds.GMMDynamicalSystem`, ``stable=False``  ds
stable-ds       :class:`~hocil_learn.ds.GMMDynamicalSystem`, ``stable=True``   ds (its default)
==============  ======================================  ==========================

Model classes
-------------
:data:`MODEL_CLASSES` registers every class a model file can hold, by the
name in its header, with the module that defines it (imported when a file
needs it). Each class writes and reads its own part of the file
(``to_state()`` / ``from_state()``, :mod:`hocil_learn.state`); this module
only knows the file format, so a new model class needs its two methods and
one line here.

Model file format (version 1)
-----------------------------
A model file is a NumPy ``.npz`` archive (:func:`numpy.savez_compressed`)
of plain numeric arrays plus one string array, readable with
``numpy.load(path, allow_pickle=False)``; nothing is pickled.

* ``header``: a 0-d string array holding a JSON object with

  - ``format``: ``"hocil-model"``;
  - ``version``: ``1`` (an integer; files of a newer version are refused);
  - ``model``: the class name, ``DMP``, ``EnhancedDMP``, ``GMMDMP`` or
    ``GMMDynamicalSystem``; ``kind``: the model kind above (checked against the arrays);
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

Loading reads the archive through :func:`hocil_learn.npz.read_npz` (at
most 256 MiB of arrays, plain dtypes only, nothing unpickled, every
``.npy`` header checked before NumPy allocates, a corrupted or truncated
archive refused) and checks the header (strict JSON: no ``NaN`` or
``Infinity``), its keys, the format, the version, the model name, every
listed array's presence, shape and finiteness (``NaN`` is refused), the
time constants (in (0, 1e4] s), and for a stable dynamical system
Eq. (4.40); each problem raises :class:`ModelFileError` naming the file
and the key. A loaded model is the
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

import importlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np

from hocil.errors import ModelFileError
from hocil.fields import plain
from hocil.io import atomic_open, to_jsonable
from hocil.registry import Registry
from hocil_learn.npz import read_npz
from hocil_learn.state import StateReader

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
    "MODEL_CLASSES",
    "MODEL_KINDS",
    "VERSION",
    "LoadedModel",
    "ModelKind",
    "fit_model",
    "fit_summary",
    "kind_of",
    "load_model",
    "model_class",
    "read_model_file",
    "reproduction_errors",
    "save_model",
]

#: ``header.format`` of every model file.
FORMAT = "hocil-model"
#: The model file version written (and the newest one read).
VERSION = 1

_HEADER_KEYS = ("format", "version", "model", "hyperparameters", "attributes", "arrays")


# ---------------------------------------------------------------- model classes
#: ``header.model`` -> ``"module:Class"`` of the class (``to_state`` / ``from_state``).
MODEL_CLASSES: Registry[str] = Registry("model class")
MODEL_CLASSES.add("DMP", "hocil_learn.dmp:DMP")
MODEL_CLASSES.add("EnhancedDMP", "hocil_learn.dmp:EnhancedDMP")
MODEL_CLASSES.add("GMMDMP", "hocil_learn.dmp:GMMDMP")
MODEL_CLASSES.add("GMMDynamicalSystem", "hocil_learn.ds:GMMDynamicalSystem")


def model_class(name: str) -> Any:
    """The class registered as ``name`` in :data:`MODEL_CLASSES` (its module is imported)."""
    module, _, attr = MODEL_CLASSES.get(name).partition(":")
    return getattr(importlib.import_module(module), attr)


def _class_names() -> str:
    names = MODEL_CLASSES.names()
    return ", ".join(names[:-1]) + " and " + names[-1]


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
        Default number of GMM components (None: the learner has none). A
        GMM-based learner also gets the random generator (EM's initialisation).
    default_kernels : int or None
        Default number of DMP kernels per coordinate (None: none).
    model : str
        Its class in :data:`MODEL_CLASSES`.
    options : mapping
        Constructor arguments that make the kind (``stable`` of the
        dynamical system); a model is of this kind if its attributes of these
        names have these values.
    """

    name: str
    family: str
    description: str
    default_components: int | None = None
    default_kernels: int | None = None
    model: str = ""
    options: Mapping[str, Any] = field(default_factory=dict)

    def build(self, components: int, kernels: int, rng: np.random.Generator) -> Any:
        """An unfitted model of this kind."""
        kwargs: dict[str, Any] = dict(self.options)
        if self.default_components is not None:
            kwargs.update(n_components=components, rng=rng)
        if self.default_kernels is not None:
            kwargs["n_basis"] = kernels
        return model_class(self.model)(**kwargs)

    def matches(self, model: Any) -> bool:
        """Whether ``model`` (of this kind's class) is of this kind."""
        return all(getattr(model, key) == value for key, value in self.options.items())


#: The kinds, by name (see the module docstring).
MODEL_KINDS: Registry[ModelKind] = Registry("model kind")
for _kind in (
    ModelKind("dmp", "dmp", "classic DMP, Eqs. (3.17)-(3.20)", None, 50, "DMP"),
    ModelKind(
        "enhanced-dmp",
        "dmp",
        "DMP with goal adaptation, Eqs. (3.21)-(3.26)",
        None,
        50,
        "EnhancedDMP",
    ),
    ModelKind("gmm-dmp", "dmp", "GMM-based DMP, Eq. (3.2)", 10, 50, "GMMDMP"),
    ModelKind(
        "gmr-ds",
        "ds",
        "unconstrained GMR dynamical system, Eqs. (4.5)-(4.8)",
        6,
        None,
        "GMMDynamicalSystem",
        {"stable": False},
    ),
    ModelKind(
        "stable-ds",
        "ds",
        "stable GMM dynamical system, Eqs. (4.40), (4.43)",
        6,
        None,
        "GMMDynamicalSystem",
        {"stable": True},
    ),
):
    MODEL_KINDS.add(_kind.name, _kind)


def kind_of(model: Any) -> str:
    """The model kind of a model instance (see :data:`MODEL_KINDS`).

    Raises
    ------
    TypeError
        For a class this module cannot save (subclasses included: their
        behaviour may differ from what a file can restore).
    """
    name = type(model).__name__
    if name in MODEL_CLASSES and type(model) is model_class(name):
        for kind, spec in MODEL_KINDS.items():
            if spec.model == name and spec.matches(model):
                return kind
    raise TypeError(f"cannot save a {name}; supported: {', '.join(MODEL_CLASSES.names())}")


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
        A name in :data:`MODEL_KINDS`.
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
    UnknownNameError
        On an unknown kind (the message lists the known ones).
    ValueError
        On a bad count, or (from the learner) data it cannot fit, e.g. fewer
        samples than components.
    DemonstrationError
        If the demonstrations are unusable.
    UnstableModelError
        If a stable dynamical system fails its Eq. (4.40) check.
    """
    from hocil_learn.demos import as_demonstrations

    spec = MODEL_KINDS.get(kind)
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    for value, attr, label, what in (
        (n_components, "default_components", "n_components", "GMM components"),
        (n_kernels, "default_kernels", "n_kernels", "DMP kernels"),
    ):
        if value is not None and getattr(spec, attr) is None:
            users = [k.name for _, k in MODEL_KINDS.items() if getattr(k, attr) is not None]
            raise ValueError(f"{kind} has no {what}; {label} applies to {', '.join(users)}")
    components = _count(n_components, "n_components") or spec.default_components or 1
    kernels = _count(n_kernels, "n_kernels") or spec.default_kernels or 2
    items = as_demonstrations(demos, owner=f"fit {kind}")
    model: LearnedModel = spec.build(components, kernels, rng)
    model.fit(items)
    return model


def reproduction_errors(
    model: LearnedModel, demos: Sequence[Demonstration]
) -> tuple[np.ndarray, np.ndarray]:
    """How well the model reproduces each demonstration, in time and as a path.

    Each demonstration is reproduced from its own start by the model's
    ``reproduce`` (a DMP configured to its start, goal and duration and
    rolled out at 1 ms; the dynamical system started there with its own
    attractor and integrated for the demonstration's duration at its mean
    sample period). The model's configuration is restored afterwards.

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
    from hocil_learn.rollout import resample

    items = as_demonstrations(list(demos), owner="reproduction_errors")
    timed = np.empty(len(items))
    path = np.empty(len(items))
    for i, demo in enumerate(items):
        roll = model.reproduce(demo)
        rep = resample(roll, demo.t - demo.t[0])
        timed[i] = math.sqrt(float(np.mean(np.sum((rep - demo.x) ** 2, axis=1))))
        nearest, _ = cKDTree(roll.x).query(demo.x)
        path[i] = math.sqrt(float(np.mean(nearest**2)))
    return timed, path


# -------------------------------------------------------------------- saving
def _encode(model: LearnedModel, path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Header fields (without format/version/metadata) and arrays of a fitted model."""
    kind = kind_of(model)
    try:
        state = model.to_state()
    except (RuntimeError, ValueError) as exc:  # not fitted, or an unsaveable coupling
        raise ModelFileError(path, str(exc)) from None
    fields = {
        "model": type(model).__name__,
        "kind": kind,
        "hyperparameters": state.hyperparameters,
        "attributes": state.attributes,
        "configuration": state.configuration,
        "arrays": sorted(state.arrays),
    }
    out = {}
    for name, value in state.arrays.items():
        arr = np.asarray(value)
        out[name] = arr if arr.dtype == bool else np.asarray(arr, dtype=np.float64)
        if out[name].dtype != bool and not np.isfinite(out[name]).all():
            raise ModelFileError(
                path, f"refusing to save: array '{name}' has NaN or infinite values"
            )
    return fields, out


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
        "metadata": to_jsonable(dict(metadata or {})),
    }
    text = json.dumps(header, allow_nan=False, sort_keys=False)
    if "header" in arrays:
        raise ModelFileError(file, "internal error: an array is named 'header'")
    try:
        with atomic_open(file, "wb") as fh:
            payload: dict[str, Any] = {"header": np.array(text), **arrays}
            np.savez_compressed(fh, **payload)
    except OSError as exc:
        raise ModelFileError(file, f"cannot write the model file ({exc.strerror or exc})") from None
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


def _read_archive(file: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    def fail(reason: str) -> ModelFileError:
        if reason.startswith("not an .npz"):
            reason = f"not a model file: {reason}"
        return ModelFileError(file, reason)

    arrays = read_npz(file, fail)  # bounded, pickle-free (hocil_learn.npz)
    if "header" not in arrays:
        raise ModelFileError(
            file, "missing key 'header' (not a hocil model file; see hocil_learn.io)"
        )
    raw = arrays.pop("header")
    if raw.dtype.kind != "U" or raw.shape != ():
        raise ModelFileError(file, "key 'header' must be a JSON string")
    try:
        header = json.loads(
            str(raw[()]),
            parse_constant=_no_constant,
            parse_int=_bounded_int,
            parse_float=_finite_float,
        )
    except ValueError as exc:  # invalid JSON, NaN or Infinity, an integer too long
        raise ModelFileError(file, f"key 'header' is not valid JSON ({exc})") from None
    except RecursionError:
        raise ModelFileError(file, "key 'header' is not valid JSON (nested too deeply)") from None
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


def _no_constant(name: str) -> Any:
    # save_model writes allow_nan=False: a NaN or Infinity was not written by hocil.
    raise ValueError(f"{name} is not a finite number")


_MAX_HEADER_INT_DIGITS = 40  # as for YAML (hocil.fields): no setting needs more


def _bounded_int(text: str) -> int:
    # A 320-digit integer parses, and then overflows float() deep in a model.
    if len(text.lstrip("-")) > _MAX_HEADER_INT_DIGITS:
        raise ValueError(
            f"an integer of {len(text.lstrip('-'))} digits (at most {_MAX_HEADER_INT_DIGITS})"
        )
    return int(text)


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):  # 1e400 parses as inf
        raise ValueError(f"{text[:40]} is beyond the floating-point range")
    return value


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
    cls_name = header["model"]
    if not isinstance(cls_name, str) or cls_name not in MODEL_CLASSES:
        raise ModelFileError(
            file, f"unknown model type {cls_name!r}; this hocil reads {_class_names()}"
        )
    model: LearnedModel = model_class(cls_name).from_state(StateReader(file, header, arrays), gen)
    kind = kind_of(model)
    stated = header.get("kind")
    if stated is not None and stated != kind:  # written by save_model from the model itself
        raise ModelFileError(
            file, f"header kind {plain(stated)} does not match its {cls_name} arrays ({kind})"
        )
    metadata = header.get("metadata")
    if metadata is None:
        metadata = {}
    if not isinstance(metadata, dict):
        raise ModelFileError(file, "header key 'metadata' must be a JSON object")
    return LoadedModel(model, kind, int(header["version"]), metadata, file)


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
