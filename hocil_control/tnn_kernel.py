"""Compiled kernels of the TNN (:mod:`hocil_control.tnn`): the one implementation of its field.

The network's mathematics (module docstring of :mod:`hocil_control.tnn`) is
written here once, as numba ``@njit`` functions on float arrays:

* :func:`scale_problem`: the Jacobi and row scaling ("Conditioning") and the
  Gershgorin step rule ("Step rule");
* :func:`pack_state` / :func:`unpack_into`: the state maps between the QP's
  units and the scaled network;
* :func:`euler`: explicit Euler on Eqs. (2.126)–(2.129): the fast layer's
  field ``F_y`` (Eq. 2.130 with the proximal SQP matrix and the augmented
  multiplier estimate), the projected multiplier estimate
  ``[mu + rho (C z - d)]^+`` of Eqs. (2.131)–(2.132), and the scaled residual
  test (:func:`kkt_residual`) of :meth:`~hocil_control.tnn.TNNSolver.solve`;
* :func:`field_norm`: the largest component of one Euler increment;
* :func:`extrapolate`: the first-order prediction of the online stage solver;
* :func:`online_period`: one online control period (candidate choice, fixed
  blocks of steps, the KKT test between blocks) in a single call;
* :func:`qp_residuals`: the compiled twin of
  :meth:`QuadraticProgram.violation <hocil_control.qp.QuadraticProgram.violation>`
  and :meth:`~hocil_control.qp.QuadraticProgram.kkt_error` (``tests/test_tnn.py``
  holds them equal), so that a control period needs no numpy call.

Compilation and its cache
-------------------------
Each kernel is compiled on its first call and cached on disk
(``cache=True``), so a later process loads the machine code instead
(``python tools/bench_control.py`` measures both first calls). numba
chooses the cache directory in this order:

1. ``$NUMBA_CACHE_DIR`` if set;
2. ``__pycache__`` next to this file, if writable;
3. the user-wide cache dir (``$XDG_CACHE_HOME/numba`` or ``~/.cache/numba``).

If none of them is writable, numba refuses to decorate a ``cache=True``
function at all (``RuntimeError: cannot cache function``); :func:`_jit`
then compiles without a disk cache (every process pays the compile) and
warns once, instead of making the package unimportable. The module is
imported lazily by :mod:`hocil_control.tnn` (importing numba takes about
0.5 s), so a run that does not use the TNN never loads numba.

Layout
------
The scaled constraints ``C~ z <= d~`` are stacked in the order equalities
(``m_eq``, never projected), inequalities ``G``, finite upper bounds,
finite lower bounds; the dual state ``dual``, shape ``(m,)``, follows the
same order. Only the dense rows are stored: ``M = [P~; A~; G~]`` of shape
``(N + M_eq + M_in, N)``, with its transpose ``MT``. A bound row, scaled to
unit norm, is ``+e_i`` (upper) or ``-e_i`` (lower), so it is applied by index
(``upper_idx``, ``lower_idx``), which is exact and leaves the stage-1 QP (a
box only) without any dense row. ``M z`` is computed column by column from
``MT`` and ``C^T s`` row by row from ``M``, so that both inner loops run over
contiguous memory with independent accumulators (vectorisable without
reordering any sum).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

import numba
import numpy as np

_F = TypeVar("_F", bound=Callable[..., Any])
_UNCACHED: list[str] = []

#: Status codes of :func:`online_period`.
OK, NONFINITE_DATA, DIVERGED = 0, 1, 2


def _jit(function: _F) -> _F:
    """``numba.njit(cache=True)``, or uncached if no cache directory is writable.

    ``error_model="numpy"``: a division by zero gives ``inf``/``nan`` (as in
    numpy) instead of raising, which also drops the zero checks from the loops.
    """
    options: dict[str, Any] = {"error_model": "numpy"}
    try:
        return numba.njit(cache=True, **options)(function)  # type: ignore[no-any-return]
    except RuntimeError as exc:  # numba: "cannot cache function ...: no locator available"
        if not _UNCACHED:
            warnings.warn(
                f"hocil TNN kernels are compiled without a disk cache ({exc}); "
                "set NUMBA_CACHE_DIR to a writable directory",
                RuntimeWarning,
                stacklevel=2,
            )
        _UNCACHED.append(function.__name__)
        return numba.njit(cache=False, **options)(function)  # type: ignore[no-any-return]


# --------------------------------------------------------------------------- problem
@_jit
def _finite_matrix(array: np.ndarray) -> bool:
    for r in range(array.shape[0]):
        for j in range(array.shape[1]):
            if not math.isfinite(array[r, j]):
                return False
    return True


@_jit
def _finite_vector(vector: np.ndarray) -> bool:
    for value in vector:
        if not math.isfinite(value):
            return False
    return True


@_jit
def _no_nan(vector: np.ndarray) -> bool:
    for value in vector:
        if math.isnan(value):
            return False
    return True


@_jit
def finite_data(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
) -> bool:
    """Whether the QP's data are finite (bounds may be infinite, not NaN).

    The fast path of :meth:`~hocil_control.qp.QuadraticProgram.check_finite`,
    which names the offending block when this is False.
    """
    return (
        _finite_matrix(P) and _finite_matrix(A) and _finite_matrix(G)
        and _finite_vector(q) and _finite_vector(b) and _finite_vector(h)
        and _no_nan(lb) and _no_nan(ub)
    )  # fmt: skip


@_jit
def scale_problem(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    proximal: float,
    penalty: float,
    step_scale: float,
    time_ratio: float,
) -> tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
    np.ndarray, np.ndarray, float, float,
]:  # fmt: skip
    """The QP rescaled for integration ("Conditioning"), and the Euler gains ("Step rule").

    Parameters
    ----------
    P : ndarray, shape (N, N)
    q : ndarray, shape (N,)
    A : ndarray, shape (M_eq, N)
    b : ndarray, shape (M_eq,)
    G : ndarray, shape (M_in, N)
    h : ndarray, shape (M_in,)
    lb, ub : ndarray, shape (N,)
        The QP in the qpsolvers convention (bounds may be infinite).
    proximal : float
        ``lambda`` of ``H = P + lambda I`` relative to the mean diagonal of ``P``.
    penalty : float
        Augmented-Lagrangian penalty ``rho`` (scaled problem).
    step_scale : float
        Euler gain times the Lipschitz bound ``L``, in (0, 1].
    time_ratio : float
        ``eps_y / eps_x`` (Eqs. 2.126–2.129).

    Returns
    -------
    scale : ndarray, shape (N,)
        Jacobi scaling ``D = 1 / sqrt(P_ii + lambda)``, ``x = D x~``.
    M : ndarray, shape (N + m, N)
        ``[D P D; C~]`` with unit-norm rows ``C~`` (module docstring, "Layout").
    MT : ndarray, shape (N, N + m)
        Its transpose, contiguous.
    q_scaled : ndarray, shape (N,)
        ``D q``.
    lam_scaled : ndarray, shape (N,)
        ``lambda D^2``, the proximal term in scaled variables.
    d : ndarray, shape (m,)
        Right-hand sides of ``C~ z <= d~``.
    row_norm : ndarray, shape (m,)
        Norm of each row of ``C D`` before normalisation (1 for a zero row).
    upper_idx, lower_idx : ndarray of int64
        Variables with a finite upper / lower bound.
    gain_y, gain_x : float
        ``dt / eps_y = step_scale min(1 / L, rho)`` with
        ``L = ||H~||_inf + rho ||C~^T C~||_inf`` (Gershgorin bounds of the
        spectral norms), and ``dt / eps_x = gain_y eps_y / eps_x``.
    """
    n = q.shape[0]
    m_eq = A.shape[0]
    m_in = G.shape[0]
    mean_diag = 1.0
    if n > 0:
        total = 0.0
        for i in range(n):
            total += P[i, i]
        mean_diag = total / n
    lam = proximal * max(mean_diag, 1e-12)
    n_up = 0
    n_lo = 0
    for i in range(n):
        if math.isfinite(ub[i]):
            n_up += 1
        if math.isfinite(lb[i]):
            n_lo += 1
    dense = m_eq + m_in
    m = dense + n_up + n_lo
    rows = n + dense
    # One allocation for the floats and one for the indices (views of them
    # are returned); an allocation costs about as much as a slack-stage step.
    work = np.empty(5 * n + 2 * m + 2 * rows * n)
    scale = work[:n]
    lam_scaled = work[n : 2 * n]
    q_scaled = work[2 * n : 3 * n]
    boxes = work[3 * n : 4 * n]
    gram_rows = work[4 * n : 5 * n]
    d = work[5 * n : 5 * n + m]
    row_norm = work[5 * n + m : 5 * n + 2 * m]
    k = 5 * n + 2 * m
    M = work[k : k + rows * n].reshape((rows, n))
    MT = work[k + rows * n :].reshape((n, rows))
    index = np.empty(n_up + n_lo, dtype=np.int64)
    upper_idx = index[:n_up]
    lower_idx = index[n_up:]
    k_up = 0
    k_lo = 0
    for i in range(n):
        scale[i] = 1.0 / math.sqrt(max(P[i, i], 0.0) + lam)
        lam_scaled[i] = lam * scale[i] * scale[i]
        q_scaled[i] = q[i] * scale[i]
        if math.isfinite(ub[i]):
            upper_idx[k_up] = i
            k_up += 1
        if math.isfinite(lb[i]):
            lower_idx[k_lo] = i
            k_lo += 1
    for i in range(n):
        for j in range(n):
            M[i, j] = P[i, j] * scale[i] * scale[j]
    for r in range(dense):
        squares = 0.0
        for j in range(n):
            value = (A[r, j] if r < m_eq else G[r - m_eq, j]) * scale[j]
            M[n + r, j] = value
            squares += value * value
        norm = math.sqrt(squares)
        if norm == 0.0:
            norm = 1.0
        row_norm[r] = norm
        for j in range(n):
            M[n + r, j] /= norm
        d[r] = (b[r] if r < m_eq else h[r - m_eq]) / norm
    # A box row e_i D (upper) or -e_i D (lower) has norm D_i: unit row +-e_i.
    for k in range(n_up):
        i = upper_idx[k]
        row_norm[dense + k] = scale[i]
        d[dense + k] = ub[i] / scale[i]
    for k in range(n_lo):
        i = lower_idx[k]
        row_norm[dense + n_up + k] = scale[i]
        d[dense + n_up + k] = -lb[i] / scale[i]
    # Gershgorin: the largest absolute row sums of H~ = P~ + diag(lam~) and
    # C~^T C~ (symmetric: an entry above the diagonal counts for two rows; the
    # columns of the dense C~ are contiguous rows of MT; each box row adds 1
    # to its variable's diagonal entry).
    for i in range(rows):
        for j in range(n):
            MT[j, i] = M[i, j]
    boxes[:] = 0.0
    gram_rows[:] = 0.0
    for k in range(n_up):
        boxes[upper_idx[k]] += 1.0
    for k in range(n_lo):
        boxes[lower_idx[k]] += 1.0
    hessian_bound = 0.0
    for i in range(n):
        row = abs(M[i, i] + lam_scaled[i]) - abs(M[i, i])
        for j in range(n):
            row += abs(M[i, j])
        hessian_bound = max(hessian_bound, row)
        for j in range(i, n):
            entry = 0.0
            for r in range(n, n + dense):
                entry += MT[i, r] * MT[j, r]
            if j == i:
                gram_rows[i] += abs(entry + boxes[i])
            else:
                gram_rows[i] += abs(entry)
                gram_rows[j] += abs(entry)
    gram_bound = 0.0
    for i in range(n):
        gram_bound = max(gram_bound, gram_rows[i])
    lipschitz = hessian_bound + penalty * gram_bound
    # The dual layer decays an inactive multiplier by (1 - gain / rho) per
    # step, so the gain also stays below rho.
    gain_y = step_scale * min(1.0 / lipschitz, penalty)
    return (
        scale, M, MT, q_scaled, lam_scaled, d, row_norm, upper_idx, lower_idx,
        gain_y, gain_y * time_ratio,
    )  # fmt: skip


# --------------------------------------------------------------------------- state maps
@_jit
def pack_state(
    scale: np.ndarray,
    row_norm: np.ndarray,
    upper_idx: np.ndarray,
    lower_idx: np.ndarray,
    m_eq: int,
    state: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`pack_into` new arrays; returns ``(x_scaled, y_scaled, dual)``."""
    n = scale.shape[0]
    x_scaled = np.empty(n)
    y_scaled = np.empty(n)
    dual = np.empty(row_norm.shape[0])
    pack_into(scale, row_norm, upper_idx, lower_idx, m_eq, state, x_scaled, y_scaled, dual)
    return x_scaled, y_scaled, dual


@_jit
def pack_into(
    scale: np.ndarray,
    row_norm: np.ndarray,
    upper_idx: np.ndarray,
    lower_idx: np.ndarray,
    m_eq: int,
    state: np.ndarray,
    x_scaled: np.ndarray,
    y_scaled: np.ndarray,
    dual: np.ndarray,
) -> None:
    """Scaled network state ``(x~, y~, dual~)`` of a state in the QP's units.

    Parameters
    ----------
    scale, row_norm, upper_idx, lower_idx : ndarray
        From :func:`scale_problem`.
    m_eq : int
        Number of equality rows.
    state : ndarray, shape (4 N + M_eq + M_in,)
        ``[x, y, nu, mu, mu_upper, mu_lower]`` (the buffer of
        :class:`~hocil_control.tnn.TNNState`), the QP's units (rad/s and
        the QP's multiplier units).

    x_scaled, y_scaled : ndarray, shape (N,)
        Output: ``x / D``, ``y / D``.
    dual : ndarray, shape (m,)
        Output: the stacked multipliers (row order of :func:`scale_problem`)
        times the row norms (a row scaled by ``1 / norm`` has its multiplier
        scaled by ``norm``).
    """
    n = scale.shape[0]
    n_up = upper_idx.shape[0]
    m_in = row_norm.shape[0] - m_eq - n_up - lower_idx.shape[0]
    for i in range(n):
        x_scaled[i] = state[i] / scale[i]
        y_scaled[i] = state[n + i] / scale[i]
    k = 2 * n
    for r in range(m_eq + m_in):
        dual[r] = state[k + r] * row_norm[r]
    k += m_eq + m_in
    base = m_eq + m_in
    for j in range(n_up):
        dual[base + j] = state[k + upper_idx[j]] * row_norm[base + j]
    base += n_up
    for j in range(lower_idx.shape[0]):
        dual[base + j] = state[k + n + lower_idx[j]] * row_norm[base + j]


@_jit
def unpack_into(
    scale: np.ndarray,
    row_norm: np.ndarray,
    upper_idx: np.ndarray,
    lower_idx: np.ndarray,
    m_eq: int,
    x_scaled: np.ndarray,
    y_scaled: np.ndarray,
    dual: np.ndarray,
    out: np.ndarray,
) -> None:
    """Inverse of :func:`pack_state`, into one buffer.

    ``out``, shape (4 N + M_eq + M_in,), receives ``[x, y, nu, mu, mu_upper,
    mu_lower]`` in the QP's units; infinite bounds get a zero multiplier.
    Other shapes as in :func:`pack_state`.
    """
    n = x_scaled.shape[0]
    n_up = upper_idx.shape[0]
    n_lo = lower_idx.shape[0]
    m_in = row_norm.shape[0] - m_eq - n_up - n_lo
    for i in range(n):
        out[i] = x_scaled[i] * scale[i]
        out[n + i] = y_scaled[i] * scale[i]
    k = 2 * n
    for r in range(m_eq + m_in):
        out[k + r] = dual[r] / row_norm[r]
    k += m_eq + m_in
    out[k : k + 2 * n] = 0.0
    base = m_eq + m_in
    for j in range(n_up):
        out[k + upper_idx[j]] = dual[base + j] / row_norm[base + j]
    base += n_up
    for j in range(n_lo):
        out[k + n + lower_idx[j]] = dual[base + j] / row_norm[base + j]


@_jit
def predict(older: np.ndarray, current: np.ndarray, clamp_from: int) -> None:
    """``older <- 2 current - older`` in place, clamped at 0 from index ``clamp_from`` on.

    The first-order prediction of a state vector (multipliers of
    inequalities stay non-negative); shapes (K,).
    """
    for i in range(older.shape[0]):
        value = 2.0 * current[i] - older[i]
        if i >= clamp_from and value < 0.0:
            value = 0.0
        older[i] = value


@_jit
def extrapolate(older: np.ndarray, current: np.ndarray, n: int, m_eq: int) -> np.ndarray:
    """First-order prediction ``2 s_1 - s_0`` of a state (:func:`predict`).

    ``older`` and ``current``, shape (4 N + M_eq + M_in,), are state buffers
    ``[x, y, nu, mu, mu_upper, mu_lower]``; the inequality multipliers
    (``mu``, ``mu_upper``, ``mu_lower``, from index ``2 N + M_eq`` on) stay >= 0.
    """
    out = older.copy()
    predict(out, current, 2 * n + m_eq)
    return out


# --------------------------------------------------------------------------- the network
@_jit
def euler_into(
    M: np.ndarray,
    MT: np.ndarray,
    upper_idx: np.ndarray,
    lower_idx: np.ndarray,
    q: np.ndarray,
    lam: np.ndarray,
    d: np.ndarray,
    m_eq: int,
    rho: float,
    gain_y: float,
    gain_x: float,
    x: np.ndarray,
    y: np.ndarray,
    dual: np.ndarray,
    steps: int,
    tol: float,
    check_every: int,
    Mz: np.ndarray,
    shifted: np.ndarray,
    force: np.ndarray,
) -> tuple[int, bool, bool]:
    """Explicit Euler on Eqs. (2.126)–(2.129) of the scaled network, in place.

    One step: with ``z = x + y``, the projected multiplier estimate and the
    fast layer's field ``F_y = -force``::

        shifted = [dual + rho (C z - d)]^+      (no projection on equality rows)
        force   = P z + q + lambda y + C^T shifted

    (Eq. 2.130 with ``H = P + lambda I``: ``H y + grad f(x) = P z + q + lambda y``),
    then::

        y    <- y - gain_y force                          (2.127)
        dual <- dual + gain_y / rho (shifted - dual)      (2.128-2.129, Eqs. 2.131-2.132)
        x    <- x + gain_x y        (with the new y)      (2.126)

    This loop body is the only implementation of the network's field
    (:func:`field_norm` takes one step of it). It is written out here rather
    than called: a call of a jitted function with fifteen array arguments
    costs more in reference counting than a slack-stage step.

    Parameters
    ----------
    M, MT : ndarray, shapes (N + M_eq + M_in, N) and its transpose
        Scaled Hessian and dense constraint rows (:func:`scale_problem`).
    upper_idx, lower_idx : ndarray of int64
        Variables of the box rows ``+e_i`` and ``-e_i``.
    q, lam : ndarray, shape (N,)
        Scaled linear cost and proximal term ``lambda D^2``.
    d : ndarray, shape (m,)
        Scaled right-hand sides, all rows.
    m_eq : int
        Number of equality rows (first in ``C``).
    rho : float
        Penalty.
    gain_y, gain_x : float
        ``dt / eps_y`` and ``dt / eps_x``.
    x, y : ndarray, shape (N,)
    dual : ndarray, shape (m,)
        Scaled state, updated in place.
    steps : int
        Step limit.
    tol : float
        Negative: take exactly ``steps`` steps. Otherwise stop when, every
        ``check_every`` steps, :func:`kkt_residual` is at most ``0.1 tol``
        (scaled residuals are within a factor of the row norms and ``D`` of
        the unscaled ones; the caller does the exact test).
    check_every : int
        Steps between two residual tests.
    Mz, shifted, force : ndarray, shapes (N + M_eq + M_in,), (m,), (N,)
        Work buffers.

    Returns
    -------
    taken : int
        Steps taken.
    converged : bool
        Whether the scaled residual test passed (always False for ``tol < 0``).
        The loop also stops, unconverged, when the residual is not finite.
    finite : bool
        Whether the final ``x`` and ``dual`` are finite.
    """
    n = x.shape[0]
    m = d.shape[0]
    rows = M.shape[0]
    dense = rows - n
    n_up = upper_idx.shape[0]
    n_lo = lower_idx.shape[0]
    gain_dual = gain_y / rho
    taken = 0
    converged = False
    while taken < steps:
        block = steps - taken
        if tol >= 0.0:
            block = min(check_every, block)
        for _ in range(block):
            # M z, column by column (contiguous rows of MT).
            for r in range(rows):
                Mz[r] = 0.0
            for j in range(n):
                zj = x[j] + y[j]
                for r in range(rows):
                    Mz[r] += MT[j, r] * zj
            for i in range(n):
                force[i] = Mz[i] + q[i] + lam[i] * y[i]
            # Dense rows: equalities (no projection), then G.
            for r in range(dense):
                value = dual[r] + rho * (Mz[n + r] - d[r])
                if r >= m_eq and value < 0.0:
                    value = 0.0
                shifted[r] = value
                for j in range(n):
                    force[j] += M[n + r, j] * value
            # Box rows +e_i (upper) and -e_i (lower).
            for k in range(n_up):
                i = upper_idx[k]
                r = dense + k
                value = dual[r] + rho * (x[i] + y[i] - d[r])
                value = value if value > 0.0 else 0.0
                shifted[r] = value
                force[i] += value
            for k in range(n_lo):
                i = lower_idx[k]
                r = dense + n_up + k
                value = dual[r] - rho * (x[i] + y[i] + d[r])
                value = value if value > 0.0 else 0.0
                shifted[r] = value
                force[i] -= value
            for i in range(n):
                y[i] -= gain_y * force[i]
                x[i] += gain_x * y[i]
            for r in range(m):
                dual[r] += gain_dual * (shifted[r] - dual[r])
        taken += block
        if tol >= 0.0:
            worst = kkt_residual(M, MT, upper_idx, lower_idx, q, d, m_eq, rho, x, dual, Mz, force)
            if not math.isfinite(worst):
                break
            if worst <= 0.1 * tol:
                converged = True
                break
    total = 0.0
    for i in range(n):
        total += abs(x[i])
    for r in range(m):
        total += abs(dual[r])
    return taken, converged, math.isfinite(total)


@_jit
def euler(
    M: np.ndarray,
    MT: np.ndarray,
    upper_idx: np.ndarray,
    lower_idx: np.ndarray,
    q: np.ndarray,
    lam: np.ndarray,
    d: np.ndarray,
    m_eq: int,
    rho: float,
    gain_y: float,
    gain_x: float,
    x: np.ndarray,
    y: np.ndarray,
    dual: np.ndarray,
    steps: int,
    tol: float,
    check_every: int,
) -> tuple[int, bool, bool]:
    """:func:`euler_into` with its own work buffers (same arguments and returns)."""
    return euler_into(
        M, MT, upper_idx, lower_idx, q, lam, d, m_eq, rho, gain_y, gain_x, x, y, dual,
        steps, tol, check_every, np.empty(M.shape[0]), np.empty(d.shape[0]), np.empty(x.shape[0]),
    )  # fmt: skip


@_jit
def field_norm_into(
    M: np.ndarray,
    MT: np.ndarray,
    upper_idx: np.ndarray,
    lower_idx: np.ndarray,
    q: np.ndarray,
    lam: np.ndarray,
    d: np.ndarray,
    m_eq: int,
    rho: float,
    gain_y: float,
    gain_x: float,
    x: np.ndarray,
    y: np.ndarray,
    dual: np.ndarray,
    x1: np.ndarray,
    y1: np.ndarray,
    dual1: np.ndarray,
    Mz: np.ndarray,
    shifted: np.ndarray,
    force: np.ndarray,
) -> float:
    """Infinity norm of one Euler increment of the scaled network at ``(x, y, dual)``.

    ``max(|Delta y|, |Delta dual|, gain_x |y|)`` for one step of
    :func:`euler_into` from the state copied into ``(x1, y1, dual1)`` (equal
    to ``gain_y |force|`` and ``gain_y / rho |shifted - dual|`` up to
    rounding), dimensionless, scaled units; ``inf`` if any component is not
    finite. ``x1, y1, dual1, Mz, shifted, force`` are work buffers; the
    other arguments are those of :func:`euler_into`.
    """
    x1[:] = x
    y1[:] = y
    dual1[:] = dual
    euler_into(M, MT, upper_idx, lower_idx, q, lam, d, m_eq, rho, gain_y, gain_x, x1, y1, dual1,
               1, -1.0, 1, Mz, shifted, force)  # fmt: skip
    worst = 0.0
    total = 0.0
    for i in range(y.shape[0]):
        a = abs(y1[i] - y[i])
        b = gain_x * abs(y[i])
        worst = max(worst, a, b)
        total += a + b
    for r in range(dual.shape[0]):
        a = abs(dual1[r] - dual[r])
        worst = max(worst, a)
        total += a
    return worst if math.isfinite(total) else math.inf


@_jit
def field_norm(
    M: np.ndarray,
    MT: np.ndarray,
    upper_idx: np.ndarray,
    lower_idx: np.ndarray,
    q: np.ndarray,
    lam: np.ndarray,
    d: np.ndarray,
    m_eq: int,
    rho: float,
    gain_y: float,
    gain_x: float,
    x: np.ndarray,
    y: np.ndarray,
    dual: np.ndarray,
) -> float:
    """:func:`field_norm_into` with its own work buffers."""
    n = x.shape[0]
    m = d.shape[0]
    return field_norm_into(
        M, MT, upper_idx, lower_idx, q, lam, d, m_eq, rho, gain_y, gain_x, x, y, dual,
        np.empty(n), np.empty(n), np.empty(m), np.empty(M.shape[0]), np.empty(m), np.empty(n),
    )  # fmt: skip


@_jit
def _worst_row(
    violation: float, dual: float, rho: float, equality: bool, worst: float, check: float
) -> tuple[float, float]:
    """Fold one row's primal violation and complementarity into ``(worst, check)``."""
    estimate = dual + rho * violation
    if not equality and estimate < 0.0:
        estimate = 0.0
    primal = abs(violation) if equality else violation
    complementarity = abs(estimate - dual) / rho
    return max(worst, primal, complementarity), check + abs(primal) + complementarity


@_jit
def kkt_residual(
    M: np.ndarray,
    MT: np.ndarray,
    upper_idx: np.ndarray,
    lower_idx: np.ndarray,
    q: np.ndarray,
    d: np.ndarray,
    m_eq: int,
    rho: float,
    x: np.ndarray,
    dual: np.ndarray,
    Mz: np.ndarray,
    force: np.ndarray,
) -> float:
    """Infinity norm of the scaled KKT residual at ``x`` with multipliers ``dual``.

    The largest of stationarity ``|P x + q + C^T dual|``, primal violation
    (``|C x - d|`` on equality rows, ``C x - d`` on the others) and
    ``|[dual + rho (C x - d)]^+ - dual| / rho`` (the dual layers' field:
    complementarity); ``inf`` if any is not finite. ``Mz`` and ``force`` are
    buffers. Shapes as in :func:`field`.
    """
    n = x.shape[0]
    rows = M.shape[0]
    dense = rows - n
    n_up = upper_idx.shape[0]
    Mz[:] = 0.0
    for j in range(n):
        for r in range(rows):
            Mz[r] += MT[j, r] * x[j]
    for i in range(n):
        force[i] = Mz[i] + q[i]
    worst = 0.0
    check = 0.0
    for r in range(dense):
        worst, check = _worst_row(Mz[n + r] - d[r], dual[r], rho, r < m_eq, worst, check)
        for j in range(n):
            force[j] += M[n + r, j] * dual[r]
    for k in range(n_up):
        i = upper_idx[k]
        r = dense + k
        worst, check = _worst_row(x[i] - d[r], dual[r], rho, False, worst, check)
        force[i] += dual[r]
    for k in range(lower_idx.shape[0]):
        i = lower_idx[k]
        r = dense + n_up + k
        worst, check = _worst_row(-x[i] - d[r], dual[r], rho, False, worst, check)
        force[i] -= dual[r]
    for i in range(n):
        worst = max(worst, abs(force[i]))
        check += abs(force[i])
    return worst if math.isfinite(check) else math.inf


# --------------------------------------------------------------------------- the QP's residuals
@_jit
def qp_residuals(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    x: np.ndarray,
    y_eq: np.ndarray,
    z_in: np.ndarray,
    z_box: np.ndarray,
) -> tuple[float, float]:
    """Largest constraint violation and KKT residual of a QP at ``x``, in its own units.

    The compiled twin of :meth:`~hocil_control.qp.QuadraticProgram.violation`
    and :meth:`~hocil_control.qp.QuadraticProgram.kkt_error` (same
    definitions: ``y_eq``, shape (M_eq,), ``z_in``, shape (M_in,), and
    ``z_box``, shape (N,), positive on an active upper bound, in the
    qpsolvers convention). A NaN anywhere gives NaN.

    Returns
    -------
    violation : float
        ``max(|A x - b|, G x - h, lb - x, x - ub, 0)``.
    kkt : float
        Max of the violation, stationarity ``|P x + q + A^T y + G^T z + z_box|``,
        dual feasibility ``-z_in`` and complementarity ``|z_in (G x - h)|``,
        ``|z_box (ub - x)|`` (``z_box > 0``) or ``|z_box (x - lb)|`` (``z_box < 0``).
    """
    n = x.shape[0]
    grad = np.empty(n)
    for i in range(n):
        total = q[i] + z_box[i]
        for j in range(n):
            total += P[i, j] * x[j]
        grad[i] = total
    # numpy's max of the parts is NaN if any part is NaN.
    violation = 0.0
    other = 0.0
    nan = False
    for r in range(A.shape[0]):
        residual = -b[r]
        for j in range(n):
            residual += A[r, j] * x[j]
            grad[j] += A[r, j] * y_eq[r]
        residual = abs(residual)
        nan |= residual != residual
        violation = max(violation, residual)
    for r in range(G.shape[0]):
        slack = -h[r]
        for j in range(n):
            slack += G[r, j] * x[j]
            grad[j] += G[r, j] * z_in[r]
        product = abs(z_in[r] * slack)
        nan |= (slack != slack) or (product != product)
        violation = max(violation, slack)
        other = max(other, -z_in[r], product)
    for i in range(n):
        below = lb[i] - x[i]
        above = x[i] - ub[i]
        gap = 0.0
        if z_box[i] > 0.0:
            gap = ub[i] - x[i]
        elif z_box[i] < 0.0:
            gap = x[i] - lb[i]
        product = abs(z_box[i] * gap)
        stationarity = abs(grad[i])
        nan |= (below != below) or (above != above) or (product != product)
        nan |= stationarity != stationarity
        violation = max(violation, below, above)
        other = max(other, stationarity, product)
    if nan:
        return math.nan, math.nan
    return violation, max(violation, other)


# --------------------------------------------------------------------------- one period
#: ``mode`` of :func:`online_period`.
FROM_STATE, BETTER_OF_TWO, PREDICTED = 0, 1, 2


@_jit
def online_period(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    proximal: float,
    penalty: float,
    step_scale: float,
    time_ratio: float,
    state0: np.ndarray,
    state1: np.ndarray,
    mode: int,
    steps: int,
    online_tolerance: float,
    extra_blocks: int,
    out: np.ndarray,
) -> tuple[int, float, float, float, int]:
    """One online control period of :meth:`~hocil_control.tnn.TNNSolver.step_online`.

    The QP is scaled (:func:`scale_problem`); the network starts from

    * ``mode = FROM_STATE``: state 0;
    * ``mode = BETTER_OF_TWO``: state 0, or state 1 if its Euler increment
      (:func:`field_norm`) is strictly smaller;
    * ``mode = PREDICTED``: the prediction :func:`extrapolate` from state 1
      (the older) to state 0, or state 0 itself if its increment is strictly
      smaller (the safeguard of :mod:`hocil_control.tnn_stage`);

    it takes ``steps`` Euler steps (:func:`euler`), then, while the KKT
    residual in the QP's units (:func:`qp_residuals`) exceeds
    ``online_tolerance``, up to ``extra_blocks`` further blocks of ``steps``.

    Parameters
    ----------
    P, q, A, b, G, h, lb, ub : ndarray
        The QP (see :func:`scale_problem`).
    proximal, penalty, step_scale, time_ratio : float
        The network (see :func:`scale_problem`).
    state0, state1 : ndarray, shape (4 N + M_eq + M_in,)
        States 0 and 1 (buffers of :class:`~hocil_control.tnn.TNNState`),
        the QP's units; state 1 is unused for ``FROM_STATE``.
    mode : int
        See above.
    steps : int
        Steps per block (``TNNConfig.steps_per_period``).
    online_tolerance : float
    extra_blocks : int
    out : ndarray, shape (4 N + M_eq + M_in,)
        Output: the final state ``[x, y, nu, mu, mu_upper, mu_lower]`` in the
        QP's units (one buffer: returning six arrays to Python costs more
        than the network's steps on the slack stage).

    Returns
    -------
    taken : int
        Steps taken.
    violation, kkt : float
        :func:`qp_residuals` at the final ``x`` with the network's multipliers.
    gain_y : float
        Euler gain ``dt / eps_y``.
    status : int
        :data:`OK`, :data:`NONFINITE_DATA` (nothing integrated, ``out``
        untouched) or :data:`DIVERGED` (the state became non-finite).
    """
    if not finite_data(P, q, A, b, G, h, lb, ub):
        return 0, math.nan, math.nan, 0.0, NONFINITE_DATA
    scale, M, MT, qs, lam, d, row_norm, upper_idx, lower_idx, gain_y, gain_x = scale_problem(
        P, q, A, b, G, h, lb, ub, proximal, penalty, step_scale, time_ratio
    )
    n = q.shape[0]
    m = d.shape[0]
    m_eq = A.shape[0]
    m_in = G.shape[0]
    rows = M.shape[0]
    work = np.empty(rows + 8 * n + 4 * m)  # one allocation for every buffer
    Mz = work[:rows]
    force = work[rows : rows + n]
    shifted = work[rows + n : rows + n + m]
    k = rows + n + m
    x, y, dual = work[k : k + n], work[k + n : k + 2 * n], work[k + 2 * n : k + 2 * n + m]
    k += 2 * n + m
    xa, ya, duala = work[k : k + n], work[k + n : k + 2 * n], work[k + 2 * n : k + 2 * n + m]
    k += 2 * n + m
    probe_x, probe_y = work[k : k + n], work[k + n : k + 2 * n]
    probe_dual = work[k + 2 * n : k + 2 * n + m]
    pack_into(scale, row_norm, upper_idx, lower_idx, m_eq, state0, x, y, dual)
    if mode != FROM_STATE:
        pack_into(scale, row_norm, upper_idx, lower_idx, m_eq, state1, xa, ya, duala)
        if mode == PREDICTED:
            # The prediction of the scaled state is that of the state (the maps
            # are diagonal and positive, and the scaled dual keeps the row
            # order); it is the first candidate.
            predict(xa, x, n)
            predict(ya, y, n)
            predict(duala, dual, m_eq)
            x, y, dual, xa, ya, duala = xa, ya, duala, x, y, dual
        first = field_norm_into(M, MT, upper_idx, lower_idx, qs, lam, d, m_eq, penalty, gain_y,
                                gain_x, x, y, dual, probe_x, probe_y, probe_dual, Mz, shifted,
                                force)  # fmt: skip
        second = field_norm_into(M, MT, upper_idx, lower_idx, qs, lam, d, m_eq, penalty, gain_y,
                                 gain_x, xa, ya, duala, probe_x, probe_y, probe_dual, Mz, shifted,
                                 force)  # fmt: skip
        if second < first:
            x, y, dual = xa, ya, duala
    k = 2 * n + m_eq
    taken = 0
    blocks = 0
    while True:
        more, _, finite = euler_into(M, MT, upper_idx, lower_idx, qs, lam, d, m_eq, penalty,
                                     gain_y, gain_x, x, y, dual, steps, -1.0, steps, Mz, shifted,
                                     force)  # fmt: skip
        taken += more
        if not finite:
            return taken, math.nan, math.nan, gain_y, DIVERGED
        unpack_into(scale, row_norm, upper_idx, lower_idx, m_eq, x, y, dual, out)
        z_box = out[k + m_in : k + m_in + n] - out[k + m_in + n :]
        violation, kkt = qp_residuals(
            P, q, A, b, G, h, lb, ub, out[:n], out[2 * n : k], out[k : k + m_in], z_box
        )
        if blocks >= extra_blocks or kkt <= online_tolerance:
            break
        blocks += 1
    return taken, violation, kkt, gain_y, OK
