"""The flat parameter-vector interface shared by every learned model.

PI² (thesis Algorithm 2) and xNES (Algorithm 3) are black-box optimisers:
they only need to read a model's parameters as one vector, perturb it and
write it back. Every primitive and dynamical system in :mod:`hocil_learn`
therefore implements :class:`Parametric`, and the optimisation loop
(:func:`hocil_learn.optimize.optimize`) takes any object that does;
:class:`ParameterVector` is a bare vector, for minimising a plain function.

:func:`check_params` is the shared validation for ``set_params``, so every
model rejects a wrong size or a non-finite entry with the same message.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Parametric(Protocol):
    """A model whose free parameters can be read and written as a flat vector.

    ``set_params(get_params())`` must leave the model unchanged, and
    ``get_params()`` must return a copy (writing to it does not change the
    model).
    """

    @property
    def n_params(self) -> int:
        """Number of free parameters."""
        ...

    def get_params(self) -> np.ndarray:
        """The parameters, array, shape (n_params,)."""
        ...

    def set_params(self, theta: np.ndarray) -> None:
        """Replace the parameters.

        Raises
        ------
        ValueError
            If ``theta`` does not have shape (n_params,) or is not finite.
        """
        ...


def check_params(theta: np.ndarray, n_params: int, owner: str = "model") -> np.ndarray:
    """Validate a parameter vector for ``set_params``.

    Parameters
    ----------
    theta : array_like, shape (n_params,)
        Candidate parameters.
    n_params : int
        Expected size.
    owner : str
        Name of the model, for the message.

    Returns
    -------
    ndarray, shape (n_params,)
        ``theta`` as a float64 copy.

    Raises
    ------
    ValueError
        If the shape is not ``(n_params,)`` or an entry is NaN or infinite.
    """
    arr = np.array(theta, dtype=float)
    if arr.shape != (n_params,):
        raise ValueError(
            f"{owner}: parameter vector must have shape ({n_params},), got {arr.shape}"
        )
    bad = ~np.isfinite(arr)
    if bad.any():
        raise ValueError(
            f"{owner}: parameter vector has {int(bad.sum())} non-finite entries "
            f"(first at index {int(np.argmax(bad))})"
        )
    return arr


class ParameterVector:
    """A bare parameter vector as a :class:`Parametric` model (to minimise a plain function).

    Parameters
    ----------
    theta : array_like, shape (n,)
        Initial parameters.
    """

    def __init__(self, theta: np.ndarray) -> None:
        self.theta = np.array(theta, dtype=float).reshape(-1)

    @property
    def n_params(self) -> int:
        """Length of the vector."""
        return int(self.theta.size)

    def get_params(self) -> np.ndarray:
        """The vector, a copy, shape (n,)."""
        return self.theta.copy()

    def set_params(self, theta: np.ndarray) -> None:
        """Replace the vector (shape (n,), finite)."""
        self.theta = check_params(theta, self.n_params, "ParameterVector")
