r"""Stiffness learning with an auxiliary stiffness dynamics, Eqs. (4.50)-(4.60), (4.62).

The policy of :mod:`hocil_learn.policy` gets ``n_stiffness`` extra output rows
(Eqs. 4.52-4.55: for d = 3 and one stiffness, :math:`\Phi_k` has 4 rows and
:math:`\Theta_k` 16 entries). Row j gives the stiffness target

.. math::
    K^*_{p,j}(x^d) = (g_x^j)^T\Theta^{K_{p,j}}, \qquad
    g_x^j = \sum_k \omega_k(x^d)\,[x^d; 1]  \quad (4.58)\text{-}(4.59)

(Eq. 4.58 writes :math:`\omega_k^j [x^d, 1]` without the sum over k that
Eq. 4.53 implies; the sum is used), evaluated on the *desired* state
:math:`x^d` of the dynamical system. The stiffness follows it through the
first-order filter of Eq. (4.56),
:math:`\dot K_{p,j} = \alpha_{k_p}(K^*_{p,j} - K_{p,j})`, integrated exactly
over a step, and is clipped to ``[k_min, k_max]`` so that
:math:`K_D = 2\sqrt{K_p}` (Eq. 4.50) stays real and the controller passive
(the clipping is not in the thesis, whose linear map can go negative).

The desired motion and the stiffness depend on the desired state only, so
:func:`desired_reference` computes them for a whole population (one
:meth:`hocil_learn.policy.DSPolicy.rollout`) and a plant then tracks them.
Two plants share one interface, ``rollout(policy, thetas, start, dt,
duration) -> PlantRollout`` (a :class:`hocil_learn.rollout.Rollout` of the
plant's actual motion):

* :class:`PointMassPlant`: the closed loop of the variable impedance law of
  Eq. (4.49) for a Cartesian point of mass ``mass`` (the Panda's
  operational-space mass) under an external force field, discretised like
  the Panda simulation (reference held per sample, 1 ms semi-implicit
  Euler); about 40 ms for 10 roll-outs of 3 s.
* :class:`hocil.plants.PandaPlant`: the Panda in MuJoCo under the
  same law (Eqs. 4.49-4.51), 10 roll-outs in lock step; about 0.7 s.

:func:`stiffness_cost` is Eq. (4.62), with Eq. (4.60)'s :math:`R = I`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hocil_learn.policy import DSPolicy, PolicyRollout
from hocil_learn.rollout import Rollout, n_steps

__all__ = [
    "CostTerms",
    "PlantRollout",
    "PointMassPlant",
    "StiffnessFilter",
    "critical_damping",
    "desired_reference",
    "stiffness_cost",
]


def critical_damping(K_p: np.ndarray, mass: float = 1.0) -> np.ndarray:
    r"""Eq. (4.50): :math:`K_D = 2\sqrt{m K_p}` per axis (the thesis has m = 1).

    Parameters
    ----------
    K_p : ndarray, shape (..., n)
        Diagonal stiffness, N/m, >= 0.
    mass : float
        Effective mass, kg (1 reproduces Eq. 4.50 exactly).

    Returns
    -------
    ndarray, shape (..., n)
        Damping, N s/m.
    """
    out: np.ndarray = 2.0 * np.sqrt(mass * np.maximum(K_p, 0.0))
    return out


@dataclass(frozen=True)
class StiffnessFilter:
    r"""Eq. (4.56) with clipping.

    Attributes
    ----------
    alpha : float
        :math:`\alpha_{k_p}`, 1/s ("a large positive constant").
    k_min, k_max : float
        Stiffness bounds, N/m.
    """

    alpha: float = 50.0
    k_min: float = 20.0
    k_max: float = 3000.0

    def __post_init__(self) -> None:
        if not self.alpha > 0.0:
            raise ValueError(f"alpha must be > 0, got {self.alpha}")
        if not 0.0 < self.k_min < self.k_max:
            raise ValueError(f"need 0 < k_min < k_max, got {self.k_min}, {self.k_max}")

    def step(self, K: np.ndarray, target: np.ndarray, dt: float) -> np.ndarray:
        """Advance the stiffness by dt (exact solution for a constant target)."""
        tgt = np.clip(target, self.k_min, self.k_max)
        out: np.ndarray = tgt + (K - tgt) * np.exp(-self.alpha * dt)
        return out


@dataclass
class PlantRollout(Rollout):
    r"""Batched roll-out of the impedance-controlled plant, a :class:`~hocil_learn.rollout.Rollout`.

    ``x``, ``xd`` (T, P, d) are the actual position and velocity of the plant.

    Attributes
    ----------
    x_d, xd_d : ndarray, shape (T, P, d)
        Desired state of the dynamical system and its velocity.
    K_p : ndarray, shape (T, P, n_s)
        Stiffness, N/m.
    rho : ndarray, shape (T, P, r)
        Policy outputs :math:`\Phi(x^d)(\Theta+\varpi)`.
    """

    x_d: np.ndarray = field(kw_only=True)
    xd_d: np.ndarray = field(kw_only=True)
    K_p: np.ndarray = field(kw_only=True)
    rho: np.ndarray = field(kw_only=True)


def desired_reference(
    policy: DSPolicy,
    thetas: np.ndarray,
    start: np.ndarray,
    dt: float,
    duration: float,
    stiffness_filter: StiffnessFilter,
) -> tuple[PolicyRollout, np.ndarray]:
    r"""Desired motion and stiffness of a population, Eqs. (4.9) and (4.56)-(4.59).

    Both depend on the desired state only, so they are the same on every
    plant.

    Parameters
    ----------
    policy : DSPolicy
        With ``r - d`` stiffness rows.
    thetas : ndarray, shape (P, n_params)
    start : ndarray, shape (d,)
    dt : float
        s.
    duration : float
        s (``round(duration / dt)`` steps).
    stiffness_filter : StiffnessFilter

    Returns
    -------
    desired : PolicyRollout
        :math:`x^d`, :math:`\dot x^d` (explicit Euler) and the stiffness
        targets :math:`K^*_p` (``extra``), T = n_steps + 1 samples.
    K_p : ndarray, shape (T, P, r - d)
        The filtered, clipped stiffness, N/m: :math:`K_p(0)` is the clipped
        first target, then Eq. (4.56) over each step.
    """
    desired = policy.rollout(np.atleast_2d(thetas), start, dt, duration)
    T = desired.t.size
    K = np.empty((T, desired.x.shape[1], desired.extra.shape[2]))
    K[0] = np.clip(desired.extra[0], stiffness_filter.k_min, stiffness_filter.k_max)
    for i in range(T - 1):
        K[i + 1] = stiffness_filter.step(K[i], desired.extra[i], dt)  # Eq. (4.56)
    return desired, K


@dataclass
class PointMassPlant:
    r"""Cartesian point under the variable impedance law, Eq. (4.49).

    :math:`m\ddot x = -K_p(x - x^d) - K_D(\dot x - \dot x^d) + U_f + F_{ext}`
    with feedforward :math:`U_f = m\ddot x^d` and :math:`K_D = 2\sqrt{m K_p}`
    (Eq. 4.50 with the mass: critical damping). This is the closed loop of
    :class:`hocil_control.impedance.PandaImpedanceSim` (with its
    :math:`\dot J\dot q` feedforward) for an operational-space inertia
    :math:`\Lambda_x = m I`, and it is discretised the same way: the
    reference :math:`(x^d, \dot x^d, K_p)` is held over each sample
    period, :math:`\ddot x^d` is the central difference of :math:`\dot
    x^d` (``numpy.gradient``), and the plant is integrated by semi-implicit
    Euler at ``timestep`` (the Panda simulation's 1 ms, or one step per
    sample when None).

    The desired motion and the stiffness depend on the desired state only
    (Eqs. 4.56-4.59), so they are rolled out first by
    :meth:`hocil_learn.policy.DSPolicy.rollout` and the plant then tracks
    them.

    Attributes
    ----------
    mass : float
        kg.
    force : callable or ndarray, shape (d,)
        :math:`F_{ext}` in N; a callable ``force(x (P, d)) -> (P, d)`` gives a
        spatial force field.
    stiffness_filter : StiffnessFilter
    timestep : float, optional
        Integration step of the plant, s (a divisor of the sample period).
    """

    mass: float = 1.0
    force: np.ndarray | Callable[[np.ndarray], np.ndarray] = field(
        default_factory=lambda: np.array([0.0, 8.0])
    )
    stiffness_filter: StiffnessFilter = field(default_factory=StiffnessFilter)
    timestep: float | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass > 0.0):
            raise ValueError(f"mass must be > 0, got {self.mass}")
        if self.timestep is not None and not self.timestep > 0.0:
            raise ValueError(f"timestep must be > 0, got {self.timestep}")

    def external_force(self, x: np.ndarray) -> np.ndarray:
        """:math:`F_{ext}` at positions x (P, d), N."""
        if callable(self.force):
            return np.asarray(self.force(x), dtype=float)
        return np.broadcast_to(np.asarray(self.force, dtype=float), x.shape)

    def rollout(
        self,
        policy: DSPolicy,
        thetas: np.ndarray,
        start: np.ndarray,
        dt: float,
        duration: float,
    ) -> PlantRollout:
        """Simulate a population.

        Parameters
        ----------
        policy : DSPolicy
            With ``n_stiffness = r - d`` extra rows: 1 (isotropic) or d (per axis).
        thetas : ndarray, shape (P, n_params)
        start : ndarray, shape (d,)
            Start of both the desired and the actual state (at rest).
        dt : float
            s.
        duration : float
            s (``round(duration / dt)`` steps).

        Returns
        -------
        PlantRollout
        """
        th = np.atleast_2d(thetas)
        P, d = th.shape[0], policy.d
        ns = policy.r - d
        if ns not in (1, d):
            raise ValueError(f"policy needs 1 or {d} stiffness rows, has {ns}")
        n = n_steps(dt, duration)
        sub = 1 if self.timestep is None else round(dt / self.timestep)
        if sub < 1 or (self.timestep is not None and abs(sub * self.timestep - dt) > 1e-9):
            raise ValueError(f"dt={dt} must be a multiple of the timestep {self.timestep}")
        h = dt / sub
        desired, K = desired_reference(policy, th, start, dt, duration, self.stiffness_filter)
        x_d, v_d = desired.x, desired.xd  # (T, P, d)
        rho = np.concatenate([v_d, desired.extra], axis=2)
        Kd = np.broadcast_to(K, (n + 1, P, d)) if ns == 1 else K
        Dd = critical_damping(Kd, self.mass)  # Eq. (4.50)
        a_d = np.gradient(v_d, dt, axis=0) if n > 0 else np.zeros_like(v_d)
        # Constant part of the force over a sample: K x_d + D v_d + m a_d.
        F_ref = Kd * x_d + Dd * v_d + self.mass * a_d
        x = x_d[0].copy()
        v = np.zeros_like(x)
        xs = np.empty_like(x_d)
        vs = np.empty_like(x_d)
        hm = h / self.mass
        F_c = None
        if not callable(self.force):
            F_c = np.broadcast_to(np.asarray(self.force, dtype=float), x.shape)
        for i in range(n + 1):
            xs[i] = x
            vs[i] = v
            if i == n:
                break
            Ki, Di, Fi = Kd[i], Dd[i], F_ref[i]
            for _ in range(sub):
                F_ext = F_c if F_c is not None else self.external_force(x)
                v = v + hm * (Fi - Ki * x - Di * v + F_ext)
                x = x + h * v
        return PlantRollout(t=np.arange(n + 1) * dt, x=xs, xd=vs, x_d=x_d, xd_d=v_d, K_p=K, rho=rho)


@dataclass(frozen=True)
class CostTerms:
    r"""Per-roll-out terms of Eq. (4.62), each shape (P,).

    Attributes
    ----------
    goal, via, acceleration, stiffness, control, total : ndarray
    via_errors : ndarray, shape (P, N_via)
        :math:`\min_j \|x^{via}_n - x_{t_j}\|` per via-point, in cost units.
    """

    goal: np.ndarray
    via: np.ndarray
    acceleration: np.ndarray
    stiffness: np.ndarray
    control: np.ndarray
    total: np.ndarray
    via_errors: np.ndarray


def stiffness_cost(
    roll: PlantRollout,
    goal: np.ndarray,
    via_points: np.ndarray,
    alpha: tuple[float, float, float] = (0.001, 0.0002, 0.000001),
    length_unit: float = 1e-3,
) -> CostTerms:
    r"""Cost of Eq. (4.62) on the actual plant trajectory.

    .. math::
        \phi = \|x_g - x_{t_N}\|^2 + \sum_{n=1}^{N_{via}}\min_j\|x^{via}_n - x_{t_j}\|^2,
        \quad r_{t_j} = \alpha_1\|\dot x_{t_j} - \dot x_{t_{j-1}}\| + \alpha_2\|K_p\|
        + \alpha_3 \tfrac12\rho^T\rho,

    summed over the samples j. The thesis gives no units; its weights
    balance the terms when lengths are in millimetres, so positions and
    velocities are divided by ``length_unit`` (1e-3: mm) before the cost,
    and stiffness is in N/m.

    Parameters
    ----------
    roll : PlantRollout
    goal : ndarray, shape (d,)
        m.
    via_points : ndarray, shape (N_via, d)
        m.
    alpha : (float, float, float)
        :math:`\alpha_1, \alpha_2, \alpha_3` of Eq. (4.62).
    length_unit : float
        m per cost length unit.

    Returns
    -------
    CostTerms
    """
    s = 1.0 / length_unit
    x = roll.x * s  # (T, P, d)
    g = np.asarray(goal) * s
    via = np.atleast_2d(via_points) * s
    goal_term = np.sum((x[-1] - g) ** 2, axis=-1)
    dist = np.linalg.norm(x[:, :, None, :] - via[None, None], axis=-1)  # (T, P, N_via)
    via_err = dist.min(axis=0)  # (P, N_via)
    via_term = np.sum(via_err**2, axis=1)
    acc = np.linalg.norm(np.diff(roll.xd * s, axis=0), axis=-1).sum(axis=0)
    stiff = np.linalg.norm(roll.K_p, axis=-1).sum(axis=0)
    rho = roll.rho.copy()
    d = roll.x.shape[-1]
    rho[..., :d] *= s
    ctrl = DSPolicy.control_cost(rho, 1.0).sum(axis=0)
    a1, a2, a3 = alpha
    total = goal_term + via_term + a1 * acc + a2 * stiff + a3 * ctrl
    return CostTerms(goal_term, via_term, a1 * acc, a2 * stiff, a3 * ctrl, total, via_err)
