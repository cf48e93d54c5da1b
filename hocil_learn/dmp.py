"""Dynamic movement primitives: classic, enhanced (goal adaptation), GMM-based; obstacle coupling.

Thesis Secs. 3.1.3 and 3.2.2. All primitives share one API (scikit-learn /
movement_primitives style)::

    dmp = EnhancedDMP(n_basis=30).fit(demos)      # or .imitate(t, x)
    dmp.configure(start=x0, goal=g)               # optional: tau=..., coupling=...
    roll = dmp.rollout(1e-3, 2.0)                 # Rollout: t, x, xd, xdd

Learned attributes end in ``_`` (``weights_``, ``tau_``, ``start_``,
``goal_``); the shape weights are the flat parameter vector of
:class:`hocil_learn.params.Parametric`, so PI² (:mod:`hocil_learn.pi2`) and
xNES optimise any primitive through ``get_params`` / ``set_params``
(:func:`hocil_learn.optimize.optimize`). ``rollout`` has the signature and
result of :mod:`hocil_learn.rollout`; ``to_state`` / ``from_state`` are the
primitive's part of the model file (:mod:`hocil_learn.io`).

Temporal scaling
----------------
The thesis writes every transformation system in seconds with no time
constant. We add the usual one, ``tau`` (s, default: the demonstrations'
mean duration), in the standard way: ``x_ddot`` is multiplied by ``tau^2``,
``x_dot`` by ``tau`` and the phase runs on ``t / tau``. The thesis' equations
are the case ``tau = 1 s``; the gains are then per unit of normalised time
(``stiffness = 100`` is a natural frequency of ``10 / tau`` rad/s).

Models
------
:class:`DMP` — classic DMP, Eqs. (3.17)-(3.20) (= Eq. 3.1)::

    tau^2 x_ddot = K_p (g - x) - K_d tau x_dot + (g - x_0) f(s)
    f(s) = sum_j phi_j(s) rho_j / sum_j phi_j(s) * s,   tau s_dot = -lambda s,
    phi_j(s) = exp(-(s - c_j)^2 / (2 d_j)).

Typos corrected: Eq. (3.1) prints ``s_dot = alpha_s s``, a growing phase,
while the text says ``s`` decays from 1 to 0; we use ``s_dot = -alpha_s s``
as in Eq. (3.19). The denominator of ``h_t`` in Eq. (3.1) carries a stray
``_t``. The product ``(g - x_0) f`` is per coordinate (diagonal). Where a
coordinate of the demonstrations returns to its start (``|g - x_0| <
min_amplitude``), Eq. (3.17) would divide by 0 when it is inverted for
fitting; that coordinate's forcing term is learned and replayed unscaled.

:class:`EnhancedDMP` — goal adaptation, Eqs. (3.21)-(3.26)::

    tau^2 x_ddot = K_p (g - x) - K_d tau x_dot - K_p (g - x_0) s + K_p f(s)
    tau s_dot = -lambda_1  while s > 0, then 0   (s = max(0, 1 - lambda_1 t / tau)).

Eq. (3.21) prints the switch as ``s >= 0`` / ``s < 0``, which would let ``s``
run below 0 (it only stops once negative); the phase must stop at 0, so the
condition is ``s > 0``. Eq. (3.22), ``w = a + 1``, defines symbols used
nowhere and is ignored. The forcing term is not scaled by ``g - x_0``, so a
new goal translates the learned shape instead of stretching or mirroring it,
and the spring starts relaxed (``K_p (g - x) - K_p (g - x_0) s = 0`` at
``x = x_0, s = 1``), so a changed goal causes no initial jerk.

Fitting (Eqs. 3.24-3.26): the demonstration is inverted for the forcing
target (Eq. 3.24 for the enhanced DMP; the analogous inversion of Eq. 3.17
for the classic one) and each ``rho_j`` is fitted by locally weighted
regression (Eq. 3.25). Eq. (3.25) fits a local line ``rho_j s + b_j``, but
the forcing term of Eq. (3.18) that is rolled out has no ``b_j``; with one,
``f(0) = sum phi_j b_j / sum phi_j != 0`` would move the equilibrium off the
goal and break Proof 3. We therefore solve Eq. (3.26) with ``b_j = 0``,
i.e. ``rho_j = R_sy / R_s2`` (a small ridge keeps kernels that see no data at
0). Velocities and accelerations of the demonstrations come from a scipy
spline (quintic interpolation, or a smoothing spline for noisy data).

:class:`GMMDMP` — GMM-based DMP, Eq. (3.2)::

    x_ddot = sum_k h_k(s) (K_p (mu_k^X - x) - K_v x_dot + F)

A GMM (:mod:`hocil_learn.gmm`, Eqs. 3.3-3.6) encodes time and position of
all demonstrations, ``(u, x)`` with ``u = t / tau_i`` (normalised per
demonstration). With the gains shared by the components and the component
means replaced by their conditional means given ``u`` (Eq. 3.8) the
attractor term is ``K_p (x_hat(u) - x)``, where ``x_hat`` is the GMR of
Eq. (3.10); ``sum_k h_k = 1`` takes ``F`` out of the sum::

    tau^2 x_ddot = K_p (x_hat(u) + (g - g_hat) min(u, 1) - x) - K_d tau x_dot + f(s),

with ``u = t / tau``, the exponential phase of Eq. (3.19) and ``f`` the
basis-function forcing term of Eq. (3.18) (unscaled), fitted by LWR to what
the spring-damper alone misses; ``f`` holds the shape parameters PI² adapts
(Sec. 3.1.3, Eq. 3.12). A new goal shifts the attractor gradually
(``min(u, 1)``); the start is not blended in, so from any start the motion is
pulled onto the demonstrated path (it passes the demonstrated RCM point,
Fig. 3.4).

Obstacle coupling (Eqs. 3.27-3.35)
----------------------------------
:class:`ObstacleCoupling` adds ``P(x, x_dot)`` (m/s²) to the acceleration
of any primitive (Eq. 3.27 with the enhanced DMP)::

    P = mu sum_i R_i x_dot theta_i exp(-alpha theta_i),
    theta_i = arccos((M_i - x)^T x_dot / (|M_i - x| |x_dot|)),

``R_i`` the rotation by ``pi/2`` about ``(M_i - x) x x_dot``. Rotating a
vector perpendicular to the axis by ``pi/2`` is a cross product, which
expands (for any dimension, 2-D included) to
``R_i x_dot = (v (r.v) - r |v|^2) / |r x v|`` with ``r = M_i - x``: it
points away from the obstacle, perpendicular to the velocity, with
``|R_i x_dot| = |x_dot|``.

*exp(-alpha theta) vs exp(-alpha |theta|).* Eq. (3.28) writes
``exp(-alpha |theta|)`` and Eqs. (3.30)/(3.31)/(3.34) ``exp(-alpha theta)``.
The absolute value comes from the planar steering law with a *signed* angle
in ``(-pi, pi]``, whose sign picks the turning direction. Here the turning
direction is carried by the rotation axis and ``theta`` is an ``arccos``, so
``theta in [0, pi]`` and ``|theta| = theta``: the two forms are the same
function, and the code evaluates ``exp(-alpha |theta|)`` of Eq. (3.28).
``P`` is 0 when ``x_dot = 0`` and tends to 0 as ``theta -> 0`` (heading
straight at the obstacle, an unstable equilibrium of the steering law: an
obstacle exactly on a straight path is not avoided).

*The goal is still reached (Proof 3, corrected).* With
``V = 1/2 (g - x)^T K_p (g - x) + 1/2 tau^2 x_dot^T x_dot``,
``tau V_dot = -K_d tau^2 |x_dot|^2 + tau x_dot^T (-K_p (g - x_0) s + K_p f(s))
+ tau^3 x_dot^T P``. The last term is 0 because ``R_i x_dot`` is
perpendicular to ``x_dot``: the coupling does no work. (Eq. 3.33 writes the
second term with ``(X_g - X) s``; it is ``(X_g - X_0) s`` from Eq. 3.31.)
For the enhanced DMP the phase is exactly 0 for ``t >= tau / lambda_1``, and
``f(0) = 0``, so from then on the system is autonomous and
``tau V_dot = -K_d tau^2 |x_dot|^2 <= 0``; ``V`` is radially unbounded and
``P = 0`` whenever ``x_dot = 0``, so by LaSalle the motion converges to the
largest invariant set in ``{x_dot = 0}``, where
``x_ddot = K_p (g - x) / tau^2 = 0``: ``x = g``. (Sketch for the exponential
phase: the forcing decays exponentially, so ``V`` stays bounded and the
same conclusion follows asymptotically.) The argument excludes ``x = M_i``
(undefined angle), which a trajectory that avoids the obstacle never
reaches. The tests check the property on random obstacle sets.

Defaults ``mu = 1000`` 1/s and ``alpha = 20 / pi`` 1/rad (the thesis gives
none) are the steering-law constants of Hoffmann et al. (2009), whose term
Eq. (3.30) is. ``ObstacleCoupling(distance_scale=...)`` is an optional,
documented extension that makes the avoidance local.

Obstacle coupling with world obstacles
--------------------------------------
:class:`ClosestPointCoupling` is the coupling for obstacles with extent (a
world's boxes, cylinders, spheres, capsules and meshes), given as a
:class:`ClosestPoints` object ("closest obstacle points to x";
:class:`hocil.geometry.ObstacleDistances` implements it, the composition root
wires the world in, and this module imports neither)::

    P = sum_i [ w(d_i) mu R_i x_dot theta_i exp(-alpha theta_i)     (Eq. 3.34, M_i := c_i(x))
              + b_i(d_i) (x - c_i) / |x - c_i| ]                     (barrier, an extension)

with ``c_i(x)`` the point of obstacle i closest to ``x``, ``d_i`` its signed
distance, and ``theta_i``, ``R_i`` those of Eq. (3.35) with ``M_i = c_i(x)``:
the coupling acts on the vector from the closest obstacle point to the
current position instead of from a centre.

*Which point is coupled.* The primitive's state; for
:mod:`hocil_learn.source` the end-effector position (3-D, world frame). Only
that reference point keeps away from the obstacles: a robot's base and arm
links are not coupled and can still hit an obstacle the end-effector
reference clears (whole-body avoidance belongs to the tracker).

*Steering.* For a sphere the nearest point lies on the line to the centre, so
the term is the thesis' point-obstacle term, weighted. For a flat face the
direction to the nearest point is the face normal. Unlike the bearing of a
point obstacle, it does not turn as the motion passes, so at ``alpha = 20 /
pi`` the law turns the velocity only to about 1 rad off the normal, where
``theta exp(-alpha theta)`` has fallen to 3 % of its peak. The motion keeps
approaching at ``cos(theta)`` of its speed while the DMP's spring pulls it
back towards a goal behind the obstacle. A motion exactly along a face normal
(``theta = 0``) is not steered at all; that is the law's unstable
equilibrium, now met by every motion perpendicular to a face, not by one line.
Measured (``tests/test_learn_world_coupling.py``): straight 2 m motions aimed
through boxes, cylinders and spheres, steering alone, still enter 4 of 6
obstacles when the motion takes 4 s and 2 of 6 when it takes 12 s.

*Influence distance.* Obstacles farther than ``d_0`` (``influence_distance``,
0.45 m) exert nothing. Inside, the steering term is weighted by
``w = (exp(-4 u) - exp(-4)) / (1 - exp(-4))``, with ``u = (d - d_s) / (d_0 -
d_s)`` clipped to [0, 1]: 1 at the safety distance, falling with a decay
length of 0.1 m, and tapered to 0 at ``d_0``. As printed (no distance factor),
Eq. (3.34) steers from any distance, and in a world every obstacle in the room
would bend the learned path (compare ``ObstacleCoupling.distance_scale``).

*Barrier (an extension, not in the thesis).* ``b_i = -dU/dd`` of
``U = eta / 2 ((d_b - d) / (d - d_s))^2`` for ``d_s < d < d_b = d_s +
barrier_width`` (0 beyond, C1 at ``d_b``), pushing straight away from the
nearest point, capped at ``max_barrier_acceleration``. Defaults: ``d_s =
0.05`` m (the end-effector point; a tool's own extent is not included),
barrier width 0.05 m, ``eta = 0.1`` m²/s², cap 100 m/s². The steering gains
keep the defaults of :class:`ObstacleCoupling`, ``mu = 1000`` 1/s and
``alpha = 20 / pi`` 1/rad. The thesis gives no values; these are the
constants of Hoffmann et al. (2009).

*The goal and the safety distance (Proof 3, extended).* The steering term
does no work (it is perpendicular to ``x_dot``). The barrier is
conservative, ``-grad U``. With ``V' = V + tau^2 sum_i U_i``, once the phase
has ended ``tau V'_dot = -K_d tau^2 |x_dot|^2 <= 0``. During the phase the
forcing adds bounded power for a finite time. So ``V'`` stays finite, and
since ``U_i -> inf`` as ``d_i -> d_s``, the motion never reaches the safety
distance. That holds in continuous time, for a start outside ``d_s``, while
the cap does not bind. By LaSalle the motion comes to rest where
``K_p (g - x) / tau^2 = grad sum_i U_i``. That is the goal, where the barriers
vanish (``goal``: an obstacle closer to the goal than ``d_b`` has its band
shrunk to end at the goal). It can also be a point in a barrier band where
the spring's pull balances the barrier: a local minimum in front of an
obstacle that the steering did not take the motion around, such as a wall
across the path or a motion exactly along a face normal. The coupling is
reactive, not a planner. There the reference stops at a safe distance, short
of the goal, and :class:`hocil_learn.source.LearnedSource` reports it as not
settled. The roll-out steps the coupling explicitly (below); the source
measures the discrete reference's clearance and reports it. Measured on the
tests' blocked motions: clearance 66-73 mm (4 s) and 82-94 mm (12 s), with
the goal reached to 1e-12 m.

Integration
-----------
The linear part of every transformation system is integrated *exactly* for
inputs held constant over a step (zero-order hold): per coordinate
``z_{k+1} = A z_k + B u_k`` with ``z = (x, x_dot)``, ``A = expm(M dt)`` and
``B = M^{-1} (A - I) (0, 1 / tau^2)``, both in closed form
(:func:`zoh_second_order`). The phase, the attractor path
and the forcing term are sampled on the whole time grid at once
(vectorised basis functions), so without coupling the recursion is a linear
filter: by Cayley-Hamilton each output obeys
``y_{k+2} = tr(A) y_{k+1} - det(A) y_k + c^T B u_{k+1} + c^T (A - tr(A) I) B u_k``,
evaluated by :func:`scipy.signal.lfilter` (no Python loop). With a coupling
term the same discrete system is stepped in a loop, the coupling evaluated
at the start of each step. The returned acceleration is the right-hand side
at each sample.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, Protocol, runtime_checkable

import numpy as np
from scipy.interpolate import make_interp_spline, make_smoothing_spline
from scipy.signal import lfilter, lfiltic

from hocil_learn.demos import Demonstration, as_demonstrations
from hocil_learn.params import check_params
from hocil_learn.rollout import Rollout, n_steps, resample, until_goal
from hocil_learn.state import ModelState, StateReader, floats

__all__ = [
    "DMP",
    "GMMDMP",
    "ClosestPointCoupling",
    "ClosestPoints",
    "Coupling",
    "CouplingSum",
    "EnhancedDMP",
    "ObstacleCoupling",
    "min_clearance",
    "reproduction_rms",
    "zoh_second_order",
]

#: Longest time constant ``tau`` a model file may hold, s (a roll-out's step
#: count grows with it; the longest demonstration :mod:`hocil_learn.demos` reads).
MAX_TAU = 1.0e4

#: A coupling term: ``(x (d,), x_dot (d,)) -> acceleration (d,)``, m/s².
Coupling = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass
class ObstacleCoupling:
    """Steering-angle obstacle avoidance, Eqs. (3.28)-(3.30) and (3.34)-(3.35).

    See the module docstring for the formula, the ``|theta|`` question and
    why the goal is still reached.

    Parameters
    ----------
    centers : ndarray, shape (O, d)
        Obstacle positions ``M_i``, m; d is 2 or 3.
    gain : float
        ``mu`` of Eq. (3.28), 1/s (> 0).
    alpha : float
        ``alpha`` of Eq. (3.28), 1/rad (> 0); the push is strongest at
        ``theta = 1 / alpha``.
    radii : ndarray, shape (O,), optional
        Obstacle radii, m, for :func:`min_clearance` and plots only (the
        thesis' coupling treats obstacles as points).
    distance_scale : float, optional
        Extension, not in the thesis (None, the default, is Eq. 3.34 as
        printed): multiply obstacle i's term by ``exp(-|M_i - x| /
        distance_scale)`` (m). The printed term depends on the bearing
        angle only, so an obstacle steers the motion from any distance and
        the detours are large (measured in ``tools/experiments/
        exp3_dmp_obstacles.py``); the factor makes the avoidance local. It is
        a positive scalar per obstacle, so the term stays perpendicular to
        the velocity and the convergence argument is unchanged.
    """

    centers: np.ndarray
    gain: float = 1000.0
    alpha: float = 20.0 / math.pi
    radii: np.ndarray | None = None
    distance_scale: float | None = None
    _eps: float = field(default=1e-12, repr=False)

    def __post_init__(self) -> None:
        self.centers = np.atleast_2d(np.asarray(self.centers, dtype=float))
        if self.centers.ndim != 2 or self.centers.shape[1] not in (2, 3):
            raise ValueError(
                f"ObstacleCoupling.centers must have shape (O, 2) or (O, 3), "
                f"got {self.centers.shape}"
            )
        if not np.isfinite(self.centers).all():
            raise ValueError("ObstacleCoupling.centers must be finite")
        for name in ("gain", "alpha"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ObstacleCoupling.{name} must be positive, got {value}")
        if self.distance_scale is not None:
            scale = float(self.distance_scale)
            if not (math.isfinite(scale) and scale > 0):
                raise ValueError(
                    f"ObstacleCoupling.distance_scale must be positive or None, got {scale}"
                )
        if self.radii is None:
            self.radii = np.zeros(self.centers.shape[0])
        else:
            self.radii = np.broadcast_to(
                np.asarray(self.radii, dtype=float), (self.centers.shape[0],)
            ).copy()
            if (self.radii < 0).any() or not np.isfinite(self.radii).all():
                raise ValueError("ObstacleCoupling.radii must be finite and >= 0")

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``P(x, x_dot)``, shape (d,), m/s² (Eq. 3.34)."""
        rel = self.centers - x  # M_i - x, (O, d)
        speed2 = float(xd @ xd)
        if speed2 <= self._eps:
            return np.zeros_like(x)
        dot = rel @ xd  # (O,)
        dist2 = np.einsum("od,od->o", rel, rel)
        cross2 = np.maximum(dist2 * speed2 - dot**2, 0.0)  # |(M - x) x x_dot|^2
        cross = np.sqrt(cross2)
        theta = np.arctan2(cross, dot)  # = arccos(dot / (|rel| |xd|)), robust near 0 and pi
        # R_i x_dot = ((M - x) x x_dot) x x_dot / |(M - x) x x_dot|
        valid = cross > self._eps * np.sqrt(dist2 * speed2)
        scale = np.where(
            valid,
            self.gain * theta * np.exp(-self.alpha * np.abs(theta)) / np.where(valid, cross, 1.0),
            0.0,
        )
        if self.distance_scale is not None:
            scale = scale * np.exp(-np.sqrt(dist2) / self.distance_scale)
        perp = xd[None, :] * dot[:, None] - rel * speed2
        return np.asarray(scale @ perp)

    def to_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """Scalars (``configuration.coupling``) and arrays of a model file."""
        assert self.radii is not None  # set in __post_init__
        scalars = {
            "gain": float(self.gain),
            "alpha": float(self.alpha),
            "distance_scale": None if self.distance_scale is None else float(self.distance_scale),
            "eps": float(self._eps),
        }
        return scalars, {"coupling_centers": self.centers, "coupling_radii": self.radii}

    @classmethod
    def from_state(cls, reader: StateReader, scalars: Any) -> ObstacleCoupling:
        """The coupling saved by :meth:`to_state` (``scalars``: ``configuration.coupling``)."""
        if not isinstance(scalars, dict):
            raise reader.fail("header key 'configuration.coupling' must be an object or null")
        centers = reader.array("coupling_centers")
        radii = reader.array("coupling_radii", (centers.shape[0],) if centers.ndim == 2 else None)
        try:
            return cls(
                centers,
                gain=float(scalars["gain"]),
                alpha=float(scalars["alpha"]),
                radii=radii,
                distance_scale=scalars["distance_scale"],
                _eps=float(scalars["eps"]),
            )
        except KeyError as exc:
            raise reader.fail(f"missing key 'configuration.coupling.{exc.args[0]}'") from None
        except (TypeError, ValueError) as exc:
            raise reader.fail(f"bad obstacle coupling in the configuration: {exc}") from None

    def from_lists(self, x: list[float], xd: list[float]) -> list[float]:
        """:meth:`__call__` on Python lists (the same formula; used by the stepped roll-out)."""
        d = len(x)
        speed2 = sum(v * v for v in xd)
        out = [0.0] * d
        if speed2 <= self._eps:
            return out
        for centre in self.centers.tolist():
            rel = [centre[j] - x[j] for j in range(d)]
            dot = sum(rel[j] * xd[j] for j in range(d))
            dist2 = sum(r * r for r in rel)
            cross = math.sqrt(max(dist2 * speed2 - dot * dot, 0.0))
            if cross <= self._eps * math.sqrt(dist2 * speed2):
                continue
            theta = math.atan2(cross, dot)
            scale = self.gain * theta * math.exp(-self.alpha * abs(theta)) / cross
            if self.distance_scale is not None:
                scale *= math.exp(-math.sqrt(dist2) / self.distance_scale)
            for j in range(d):
                out[j] += scale * (xd[j] * dot - rel[j] * speed2)
        return out


def min_clearance(x: np.ndarray, coupling: ObstacleCoupling) -> float:
    """Smallest ``|x_k - M_i| - r_i`` over a path ``x`` (shape (K, d)), m."""
    assert coupling.radii is not None  # set in __post_init__
    dist = np.linalg.norm(x[:, None, :] - coupling.centers[None], axis=2) - coupling.radii
    return float(dist.min())


# ------------------------------------------------------ world obstacles (closest points)
@runtime_checkable
class ClosestPoints(Protocol):
    """A world's obstacles as :class:`ClosestPointCoupling` asks for them.

    :class:`hocil.geometry.ObstacleDistances` implements it with coal (the
    composition root, :mod:`hocil.pipeline`, wires it in); anything with the
    same members will do, e.g. a test double. Plain floats in and out: it
    is called at every integration step.
    """

    names: tuple[str, ...]

    def __len__(self) -> int:
        """Number of obstacles."""
        ...

    def nearest(self, x: Sequence[float], within: float) -> list[tuple[list[float], float, int]]:
        """``(point, distance, index)`` of each obstacle closer than ``within`` (m) to ``x``.

        ``point`` is the obstacle's nearest point (d floats, m); ``distance``
        is signed (negative inside) where the geometry allows it.
        """
        ...

    def clearance(self, path: np.ndarray) -> tuple[float, int, int]:
        """Smallest distance from a path (K, d) to any obstacle; its path and obstacle index."""
        ...


#: Shape of the steering weight over the influence band: ``w`` falls as
#: ``exp(-4 u)`` with ``u`` the depth fraction (``exp(-4) = 0.018`` at the edge,
#: where the taper takes it to 0).
_WEIGHT_DECAY = 4.0


@dataclass
class ClosestPointCoupling:
    """Obstacle coupling for a world's boxes, cylinders, spheres, capsules and meshes.

    The steering-angle term of Eqs. (3.28)-(3.30), (3.34)-(3.35), with each
    obstacle's position ``M_i`` the point of the obstacle **closest to the
    current position** (instead of a centre), plus an optional barrier that
    keeps a safety distance; see the module docstring, "Obstacle coupling
    with world obstacles". The coupled point is the DMP's state, for
    :mod:`hocil_learn.source` the end-effector position: the robot's base
    and links are not coupled (they can still hit obstacles the reference
    clears; whole-body avoidance is the tracker's job).

    Parameters
    ----------
    obstacles : ClosestPoints
        The obstacles (e.g. :class:`hocil.geometry.ObstacleDistances`).
    gain : float
        ``mu`` of Eq. (3.28), 1/s (default 1000, as :class:`ObstacleCoupling`).
    alpha : float
        ``alpha`` of Eq. (3.28), 1/rad (default ``20 / pi``).
    safety_distance : float
        ``d_s``, m: the barrier keeps the point farther than this from every
        obstacle (0.05 m: the end-effector point, not the tool's extent).
    influence_distance : float
        ``d_0``, m (> ``d_s``): obstacles farther than this exert nothing.
        Between ``d_s`` and ``d_0`` the steering term is weighted by
        ``w = (exp(-4 u) - exp(-4)) / (1 - exp(-4))``, ``u = (d - d_s) /
        (d_0 - d_s)`` (1 at ``d_s``, 0 at ``d_0``, continuous), so the
        avoidance is local: 0.45 m, a decay length of 0.1 m.
    barrier_width : float
        Width of the barrier band above ``d_s``, m (0 disables the barrier):
        the barrier acts for ``d < d_b = d_s + barrier_width``.
    barrier_gain : float
        ``eta`` of the barrier potential, m²/s² (0 disables the barrier).
    max_barrier_acceleration : float
        Cap of each obstacle's barrier acceleration, m/s² (keeps the
        explicit step finite if a start lies inside the band).
    goal : ndarray, shape (d,), optional
        The goal the motion is configured to. An obstacle closer to it than
        ``d_b`` gets its barrier band shrunk to end at the goal (none if the
        goal is within ``d_s``), so the goal remains the only rest point of
        the barrier-free region (:attr:`goal_conflicts` lists the latter).
    """

    obstacles: ClosestPoints
    gain: float = 1000.0
    alpha: float = 20.0 / math.pi
    safety_distance: float = 0.05
    influence_distance: float = 0.45
    barrier_width: float = 0.05
    barrier_gain: float = 0.1
    max_barrier_acceleration: float = 100.0
    goal: np.ndarray | None = None
    _eps: float = field(default=1e-12, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.obstacles, ClosestPoints):
            raise TypeError(
                "ClosestPointCoupling.obstacles must provide names, __len__, nearest(x, within) "
                f"and clearance(path), got {type(self.obstacles).__name__}"
            )
        for name in ("gain", "alpha", "max_barrier_acceleration"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ClosestPointCoupling.{name} must be positive, got {value}")
            setattr(self, name, value)
        for name in ("safety_distance", "barrier_width", "barrier_gain"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"ClosestPointCoupling.{name} must be >= 0, got {value}")
            setattr(self, name, value)
        self.influence_distance = float(self.influence_distance)
        if not (
            math.isfinite(self.influence_distance)
            and self.influence_distance > self.safety_distance
        ):
            raise ValueError(
                "ClosestPointCoupling.influence_distance must exceed safety_distance "
                f"({self.safety_distance}), got {self.influence_distance}"
            )
        self._decay_floor = math.exp(-_WEIGHT_DECAY)
        self._edges: dict[int, float] = {}
        self.goal_conflicts: tuple[int, ...] = ()
        if self.goal is not None:
            self.set_goal(self.goal)

    @property
    def barrier_edge(self) -> float:
        """``d_b = d_s + barrier_width``, m."""
        return self.safety_distance + self.barrier_width

    @property
    def _barrier_on(self) -> bool:
        return self.barrier_width > 0 and self.barrier_gain > 0

    @property
    def _reach(self) -> float:
        """Distance beyond which an obstacle exerts nothing, m."""
        return max(self.influence_distance, self.barrier_edge if self._barrier_on else 0.0)

    def set_goal(self, goal: np.ndarray) -> None:
        """Shrink the barrier bands of obstacles near ``goal`` (shape (d,), m); see ``goal``."""
        g = np.asarray(goal, dtype=float).reshape(-1)
        if not np.isfinite(g).all():
            raise ValueError(f"ClosestPointCoupling.goal must be finite, got {g.tolist()}")
        self.goal = g
        self._edges = {}
        conflicts = []
        if self._barrier_on and len(self.obstacles):
            for _, di, i in self.obstacles.nearest(g.tolist(), self.barrier_edge):
                self._edges[i] = max(di, self.safety_distance)
                if di <= self.safety_distance:
                    conflicts.append(i)
        self.goal_conflicts = tuple(conflicts)

    def weight(self, distance: float) -> float:
        """Steering weight ``w(d)`` in [0, 1] of an obstacle at ``distance`` m."""
        span = self.influence_distance - self.safety_distance
        u = min(max((distance - self.safety_distance) / span, 0.0), 1.0)
        return (math.exp(-_WEIGHT_DECAY * u) - self._decay_floor) / (1.0 - self._decay_floor)

    def barrier(self, distance: float, index: int = -1) -> float:
        """Barrier acceleration magnitude of obstacle ``index`` at ``distance``, m/s² (>= 0).

        ``-dU/dd`` of ``U = eta / 2 ((d_b - d) / (d - d_s))^2`` for
        ``d_s < d < d_b`` (0 beyond ``d_b``), capped at
        ``max_barrier_acceleration``.
        """
        if not self._barrier_on:
            return 0.0
        edge = self._edges.get(index, self.barrier_edge)
        band = edge - self.safety_distance
        if distance >= edge or band <= 0:
            return 0.0
        gap = distance - self.safety_distance
        cap = self.max_barrier_acceleration
        if gap <= 0:
            return cap
        return min(self.barrier_gain * band * (edge - distance) / gap**3, cap)

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``P(x, x_dot)``, shape (d,), m/s² (steering of Eq. 3.34 plus the barrier)."""
        x = np.asarray(x, dtype=float)
        return np.array(self.from_lists(x.tolist(), np.asarray(xd, dtype=float).tolist()))

    def from_lists(self, x: list[float], xd: list[float]) -> list[float]:
        """:meth:`__call__` on Python lists (used by the stepped roll-out)."""
        d = len(x)
        out = [0.0] * d
        near = self.obstacles.nearest(x, self._reach)
        if not near:
            return out
        speed2 = sum(v * v for v in xd)
        steer = speed2 > self._eps
        for c, di, i in near:
            # r points from x into the obstacle: to its nearest point, or away from
            # that surface point once inside (a signed, negative distance).
            sign = -1.0 if di < 0 else 1.0
            rel = [sign * (c[j] - x[j]) for j in range(d)]
            dist2 = sum(r * r for r in rel)
            if dist2 <= self._eps * self._eps:
                continue  # on the surface: no direction
            if steer and di < self.influence_distance:
                dot = sum(rel[j] * xd[j] for j in range(d))
                cross = math.sqrt(max(dist2 * speed2 - dot * dot, 0.0))
                if cross > self._eps * math.sqrt(dist2 * speed2):
                    theta = math.atan2(cross, dot)
                    scale = self.weight(di) * self.gain * theta * math.exp(-self.alpha * theta)
                    scale /= cross
                    for j in range(d):
                        out[j] += scale * (xd[j] * dot - rel[j] * speed2)
            push = self.barrier(di, i)
            if push > 0:
                inv = push / math.sqrt(dist2)
                for j in range(d):
                    out[j] -= inv * rel[j]
        return out

    def clearance(self, x: np.ndarray) -> float:
        """Smallest distance from a path ``x`` (shape (K, d)) to any obstacle, m."""
        return float(self.obstacles.clearance(np.asarray(x, dtype=float))[0])


class CouplingSum:
    """The sum of coupling terms (e.g. a model file's point obstacles and a world's)."""

    def __init__(self, *terms: Coupling) -> None:
        self.terms = terms

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """``sum_k P_k(x, x_dot)``, shape (d,), m/s²."""
        return np.sum([np.asarray(t(x, xd), dtype=float) for t in self.terms], axis=0)


# --------------------------------------------------------------------- helpers
def _positive(value: float, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be positive and finite, got {value}")
    return v


def _vector(value: Any, d: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (d,):
        raise ValueError(f"{name} must have shape ({d},), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr.copy()


def _derivatives(
    demo: Demonstration, smoothing: float | Literal["gcv"] | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration of a demonstration at its samples (scipy splines)."""
    t = demo.t - demo.t[0]
    if smoothing is None:
        k = min(5, demo.n_samples - 1)
        spline = make_interp_spline(t, demo.x, k=k, axis=0)
        return spline(t), spline(t, 1), spline(t, 2)
    lam = None if smoothing == "gcv" else float(smoothing)
    cols = [make_smoothing_spline(t, demo.x[:, j], lam=lam) for j in range(demo.n_dims)]
    x = np.column_stack([c(t) for c in cols])
    xd = np.column_stack([c.derivative(1)(t) for c in cols])
    xdd = np.column_stack([c.derivative(2)(t) for c in cols])
    return x, xd, xdd


def zoh_second_order(a: float, b: float, c: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x_ddot = -a x - b x_dot + c u``.

    With ``z = (x, x_dot)``, ``M = [[0, 1], [-a, -b]]``: ``A = expm(M dt)`` and
    ``B = M^{-1} (A - I) (0, c)``, so ``z_{k+1} = A z_k + B u_k`` is exact for
    ``u`` constant over the step. The exponential is evaluated in closed form
    (no :func:`scipy.linalg.expm`, whose BLAS calls are slow and erratic for
    3 x 3 matrices on a loaded machine): with ``mu = -b / 2`` and
    ``N = M - mu I``, ``N^2 = q I`` where ``q = b^2 / 4 - a``, so
    ``expm(M t) = exp(mu t) (C(t) I + S(t) N)`` with ``C = cosh(sqrt(q) t)``,
    ``S = sinh(sqrt(q) t) / sqrt(q)`` (``cos``/``sin`` for ``q < 0``; their
    Taylor series near ``q t^2 = 0``, which includes critical damping).

    Parameters
    ----------
    a : float
        Stiffness per unit mass, 1/s² (> 0).
    b : float
        Damping per unit mass, 1/s (>= 0).
    c : float
        Input gain.
    dt : float
        Step, s.

    Returns
    -------
    A : ndarray, shape (2, 2)
    B : ndarray, shape (2,)
    """
    mu = -0.5 * b
    q = 0.25 * b * b - a
    r = q * dt * dt
    if abs(r) < 1e-3:
        # C = sum r^k / (2k)!, S = dt sum r^k / (2k + 1)!; the next terms are < 1e-15.
        C = 1.0 + r / 2.0 + r * r / 24.0 + r**3 / 720.0 + r**4 / 40320.0
        S = dt * (1.0 + r / 6.0 + r * r / 120.0 + r**3 / 5040.0 + r**4 / 362880.0)
    elif q > 0:
        g = math.sqrt(q)
        C, S = math.cosh(g * dt), math.sinh(g * dt) / g
    else:
        w = math.sqrt(-q)
        C, S = math.cos(w * dt), math.sin(w * dt) / w
    e = math.exp(mu * dt)
    N = np.array([[-mu, 1.0], [-a, mu]])
    A = e * (C * np.eye(2) + S * N)
    M_inv = np.array([[-b / a, -1.0 / a], [1.0, 0.0]])
    B = M_inv @ ((A - np.eye(2)) @ np.array([0.0, c]))
    return A, B


def _simulate_linear(
    A: np.ndarray, B: np.ndarray, z0: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``z_{k+1} = A z_k + B u_k`` for k < n as two IIR filters (Cayley-Hamilton).

    Parameters
    ----------
    A : ndarray, shape (2, 2)
    B : ndarray, shape (2,)
    z0 : ndarray, shape (2,)
        ``(x_0, v_0)``.
    u : ndarray, shape (n,)
        Inputs of the n steps.

    Returns
    -------
    x, v : ndarray, shape (n + 1,)
    """
    n = u.shape[0]
    z1 = A @ z0 + B * u[0]
    trace = A[0, 0] + A[1, 1]
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    den = np.array([1.0, -trace, det])
    out = []
    residual = A @ B - trace * B  # (A - tr(A) I) B
    for c in (0, 1):
        y = np.empty(n + 1)
        y[0], y[1] = z0[c], z1[c]
        if n > 1:
            num = np.array([B[c], residual[c]])
            zi = lfiltic(num, den, y=[z1[c], z0[c]], x=[u[0]])
            y[2:], _ = lfilter(num, den, u[1:n], zi=zi)
        out.append(y)
    return out[0], out[1]


@dataclass(frozen=True)
class _Kinematics:
    """One demonstration's samples, for inverting a transformation system."""

    t: np.ndarray  # (K,) s, from 0
    x: np.ndarray  # (K, d) m
    xd: np.ndarray  # (K, d) m/s
    xdd: np.ndarray  # (K, d) m/s²
    tau: float  # its duration, s
    x0: np.ndarray  # (d,) its start, m
    g: np.ndarray  # (d,) its end, m


class _PrimitiveBase:
    """Shared machinery: basis functions, LWR fit, exact ZOH rollout, Parametric, state."""

    #: A primitive has a time constant: it is rolled out for a duration.
    time_invariant: ClassVar[bool] = False

    #: ``"exponential"`` (Eq. 3.19) or ``"linear"`` (Eq. 3.21).
    _phase_kind: str = "exponential"
    _default_decay: float = math.log(100.0)

    def __init__(
        self,
        n_basis: int = 50,
        stiffness: float | Sequence[float] = 100.0,
        damping: float | Sequence[float] | None = None,
        decay: float | None = None,
        width: float = 0.35,
        smoothing: float | Literal["gcv"] | None = None,
        regularization: float = 1e-8,
    ) -> None:
        if isinstance(n_basis, bool) or int(n_basis) != n_basis or n_basis < 2:
            raise ValueError(f"n_basis must be an integer >= 2, got {n_basis!r}")
        self.n_basis = int(n_basis)
        self.stiffness = stiffness
        self.damping = damping
        self.decay = _positive(self._default_decay if decay is None else decay, "decay")
        self.width = _positive(width, "width")
        if smoothing is not None and smoothing != "gcv":
            _positive(float(smoothing), "smoothing")
        self.smoothing = smoothing
        if not (math.isfinite(regularization) and regularization >= 0):
            raise ValueError(f"regularization must be finite and >= 0, got {regularization}")
        self.regularization = float(regularization)
        self.coupling: Coupling | None = None
        self.weights_: np.ndarray | None = None
        self._cache: dict[tuple[Any, ...], Any] = {}

    # ------------------------------------------------------------ basis / phase
    def _setup_basis(self) -> None:
        n = self.n_basis
        if self._phase_kind == "exponential":
            # Centres equally spaced in time over [0, tau].
            self.centers_ = np.exp(-self.decay * np.linspace(0.0, 1.0, n))
        else:
            self.centers_ = np.linspace(1.0, 0.0, n)
        spacing = np.abs(np.diff(self.centers_))
        spacing = np.append(spacing, spacing[-1])
        #: Kernel variances d_j of Eq. (3.20).
        self.variances_ = (self.width * spacing) ** 2

    def phase(self, t: np.ndarray, tau: float | None = None) -> np.ndarray:
        """Canonical system at times ``t`` (s), shape like ``t``: Eq. (3.19) or (3.21)."""
        tau = self._tau if tau is None else tau
        r = np.asarray(t, dtype=float) / tau
        if self._phase_kind == "exponential":
            return np.asarray(np.exp(-self.decay * r))
        return np.asarray(np.maximum(0.0, 1.0 - self.decay * r))

    def _features(self, s: np.ndarray) -> np.ndarray:
        """``phi_j(s) / sum_j phi_j(s)``, shape (K, N) (Eqs. 3.18, 3.20)."""
        phi = np.exp(-0.5 * (s[:, None] - self.centers_[None]) ** 2 / self.variances_[None])
        total = phi.sum(axis=1, keepdims=True)
        # Far outside every kernel phi underflows; fall back to the nearest kernel.
        tiny = total[:, 0] < 1e-300
        if tiny.any():
            phi[tiny] = 0.0
            nearest = np.argmin(np.abs(s[tiny, None] - self.centers_[None]), axis=1)
            phi[np.flatnonzero(tiny), nearest] = 1.0
            total[tiny] = 1.0
        return np.asarray(phi / total)

    def forcing(self, s: np.ndarray) -> np.ndarray:
        """``f(s, rho)`` of Eq. (3.18), shape (K, d)."""
        self._check_fitted()
        s = np.asarray(s, dtype=float)
        return self._shape(s, self._features(s))

    def _shape(self, s: np.ndarray, h: np.ndarray) -> np.ndarray:
        """``sum_j h_j rho_j s`` (Eq. 3.18) for the normalised features ``h`` (K, N) at ``s``."""
        assert self.weights_ is not None
        return np.asarray((h @ self.weights_.T) * s[:, None])

    # ----------------------------------------------------------------- fitting
    def fit(self, demos: Demonstration | Sequence[Demonstration]) -> Any:
        """Fit the shape parameters to demonstrations by LWR (Eqs. 3.24-3.26).

        Parameters
        ----------
        demos : Demonstration or sequence of Demonstration
            All of the same dimension d.

        Returns
        -------
        self
        """
        items = as_demonstrations(demos, owner=f"{type(self).__name__}.fit")
        d = items[0].n_dims
        self.n_dims_ = d
        self._kp = self._gain(self.stiffness, d, "stiffness")
        self._kd = (
            2.0 * np.sqrt(self._kp)
            if self.damping is None
            else self._gain(self.damping, d, "damping")
        )
        self._setup_basis()
        self.tau_ = float(np.mean([demo.duration for demo in items]))
        self.start_ = np.mean([demo.x[0] for demo in items], axis=0)
        self.goal_ = np.mean([demo.x[-1] for demo in items], axis=0)
        self._prepare_fit(items)
        phases, targets = [], []
        for demo in items:
            x, xd, xdd = _derivatives(demo, self.smoothing)
            t = demo.t - demo.t[0]
            s = self.phase(t, demo.duration)
            keep = s > 0.0
            target = self._forcing_target(
                _Kinematics(t, x, xd, xdd, demo.duration, demo.x[0], demo.x[-1])
            )
            phases.append(s[keep])
            targets.append(target[keep])
        s_all = np.concatenate(phases)
        f_all = np.concatenate(targets)
        self.weights_ = self._lwr(s_all, f_all)
        self._cache = {}
        self.coupling = None
        self.start_velocity = np.zeros(d)
        self.configure(start=self.start_, goal=self.goal_, tau=self.tau_)
        return self

    def imitate(self, t: np.ndarray, x: np.ndarray) -> Any:
        """Fit from arrays: ``t`` (K,) or (n, K) and ``x`` (K, d) or (n, K, d)."""
        t_arr, x_arr = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
        if t_arr.ndim == 1:
            return self.fit(Demonstration(t_arr, x_arr, name="imitate"))
        if x_arr.ndim != 3 or x_arr.shape[:2] != t_arr.shape:
            raise ValueError(
                f"imitate: t of shape (n, K) needs x of shape (n, K, d), "
                f"got t {t_arr.shape}, x {x_arr.shape}"
            )
        return self.fit(
            [
                Demonstration(ti, xi, name=f"imitate demo {i}")
                for i, (ti, xi) in enumerate(zip(t_arr, x_arr, strict=True))
            ]
        )

    def _lwr(self, s: np.ndarray, f: np.ndarray) -> np.ndarray:
        """Per-kernel weighted least squares of ``f ~ rho_j s`` (Eqs. 3.25-3.26, ``b_j = 0``).

        Returns ``rho``, shape (d, N).
        """
        phi = np.exp(-0.5 * (s[:, None] - self.centers_[None]) ** 2 / self.variances_[None])
        r_sy = (phi * s[:, None]).T @ f  # (N, d)
        r_s2 = phi.T @ (s**2)  # (N,)
        ridge = self.regularization * max(float(r_s2.max()), 1e-300)
        return np.asarray((r_sy / (r_s2 + ridge)[:, None]).T)

    def _prepare_fit(self, demos: list[Demonstration]) -> None:
        """Hook for subclasses that need more than the LWR (GMMDMP's GMM)."""

    def _forcing_target(self, k: _Kinematics) -> np.ndarray:
        """The forcing term that reproduces a demonstration, shape (K, d) (Eqs. 3.17, 3.24)."""
        raise NotImplementedError

    def _inputs(self, t: np.ndarray, s: np.ndarray, h: np.ndarray) -> np.ndarray:
        """``u`` such that ``tau^2 x_ddot = u - K_p x - K_d tau x_dot``, shape (K, d)."""
        raise NotImplementedError

    @staticmethod
    def _gain(value: float | Sequence[float], d: int, name: str) -> np.ndarray:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (d,)).copy()
        if not (np.isfinite(arr).all() and (arr > 0).all()):
            raise ValueError(f"{name} must be positive and finite, got {value}")
        return arr

    # ------------------------------------------------------------ configuration
    def configure(
        self,
        start: np.ndarray | None = None,
        goal: np.ndarray | None = None,
        tau: float | None = None,
        start_velocity: np.ndarray | None = None,
        coupling: Coupling | None = None,
    ) -> Any:
        """Set the start, goal, time constant, initial velocity or a coupling term.

        Arguments left as None keep their current value (after :meth:`fit`:
        the demonstrations' mean start and goal, their mean duration, rest
        and no coupling). Remove a coupling with ``model.coupling = None``.

        Parameters
        ----------
        start, goal : ndarray, shape (d,), optional
            m.
        tau : float, optional
            Time constant, s (> 0).
        start_velocity : ndarray, shape (d,), optional
            m/s.
        coupling : callable, optional
            ``(x, x_dot) -> acceleration`` added to the transformation
            system, e.g. :class:`ObstacleCoupling` (Eq. 3.27).

        Returns
        -------
        self
        """
        self._check_fitted()
        d = self.n_dims_
        if start is not None:
            self.start = _vector(start, d, "start")
        if goal is not None:
            self.goal = _vector(goal, d, "goal")
        if tau is not None:
            self._tau = _positive(tau, "tau")
        if start_velocity is not None:
            self.start_velocity = _vector(start_velocity, d, "start_velocity")
        if coupling is not None:
            if not callable(coupling):
                raise TypeError("coupling must be callable as coupling(x, x_dot)")
            self.coupling = coupling
        return self

    @property
    def tau(self) -> float:
        """Current time constant, s."""
        self._check_fitted()
        return self._tau

    # ------------------------------------------------------------------ rollout
    def _grid(self, dt: float, duration: float | None) -> int:
        return n_steps(dt, self._tau if duration is None else duration)

    def _discretisation(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact ZOH matrices per coordinate: A (d, 2, 2), B (d, 2); see zoh_second_order."""
        key = ("zoh", dt, self._tau)
        if key not in self._cache:
            tau = self._tau
            A = np.empty((self.n_dims_, 2, 2))
            B = np.empty((self.n_dims_, 2))
            for j in range(self.n_dims_):
                A[j], B[j] = zoh_second_order(
                    self._kp[j] / tau**2, self._kd[j] / tau, 1.0 / tau**2, dt
                )
            self._cache[key] = (A, B)
        value: tuple[np.ndarray, np.ndarray] = self._cache[key]
        return value

    def _grid_features(self, dt: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Times, phase and normalised features on the rollout grid (cached)."""
        key = ("grid", dt, n, self._tau)
        if key not in self._cache:
            t = np.arange(n + 1) * dt
            s = self.phase(t)
            self._cache[key] = (t, s, self._features(s))
            # Only the latest grid of each kind is worth keeping.
            for old in [k for k in self._cache if k[0] == "grid" and k != key]:
                del self._cache[old]
        value: tuple[np.ndarray, np.ndarray, np.ndarray] = self._cache[key]
        return value

    def rollout(
        self, dt: float, duration: float | None = None, *, tol: float | None = None
    ) -> Rollout:
        """Integrate the configured primitive from its start (:mod:`hocil_learn.rollout`).

        Parameters
        ----------
        dt : float
            Step, s.
        duration : float, optional
            Length, s (default ``tau``); the grid has ``round(duration / dt)``
            steps.
        tol : float, optional
            End at the first sample closer than ``tol`` (m) to the goal.

        Returns
        -------
        Rollout
            ``t`` (n + 1,) = ``k dt`` in s; ``x``, ``xd``, ``xdd`` (n + 1, d):
            position (m), velocity (m/s), acceleration (m/s²).
        """
        self._check_fitted()
        n = self._grid(dt, duration)
        dt = float(dt)
        t, s, h = self._grid_features(dt, n)
        u = self._inputs(t, s, h)
        A, B = self._discretisation(dt)
        tau2 = self._tau**2
        d = self.n_dims_
        x = np.empty((n + 1, d))
        xd = np.empty((n + 1, d))
        coupling_acc = None
        if self.coupling is None:
            for j in range(d):
                z0 = np.array([self.start[j], self.start_velocity[j]])
                x[:, j], xd[:, j] = _simulate_linear(A[j], B[j], z0, u[:n, j])
        else:
            coupling_acc = self._stepped(A, B, u, n, x, xd)
        xdd = (u - self._kp * x - self._kd * self._tau * xd) / tau2
        if coupling_acc is not None:
            xdd += coupling_acc
        keep, settled = until_goal(x, self.goal, tol)
        if keep <= n:
            t, x, xd, xdd = t[:keep], x[:keep], xd[:keep], xdd[:keep]
        return Rollout(t, x, xd, xdd, settled)

    def reproduce(self, demo: Demonstration, dt: float = 1e-3) -> Rollout:
        """Roll out configured to a demonstration's start, goal and duration (``tau``).

        The configuration is restored afterwards.
        """
        start, goal, tau = self.start, self.goal, self._tau
        self.configure(start=demo.x[0], goal=demo.x[-1], tau=demo.duration)
        try:
            return self.rollout(dt, demo.duration)
        finally:
            self.configure(start=start, goal=goal, tau=tau)

    def _stepped(
        self,
        A: np.ndarray,
        B: np.ndarray,
        u: np.ndarray,
        n: int,
        x: np.ndarray,
        xd: np.ndarray,
    ) -> np.ndarray:
        """Step the ZOH system with the coupling; fill ``x``, ``xd``; return ``P`` (n + 1, d).

        A coupling with a ``from_lists`` method (such as :class:`ObstacleCoupling`)
        is evaluated on Python floats: for d <= 3 and a few obstacles that is
        several times faster per step than numpy on arrays this small.
        """
        assert self.coupling is not None
        tau2 = self._tau**2
        d = self.n_dims_
        coupling_acc = np.zeros((n + 1, d))
        fast = getattr(self.coupling, "from_lists", None)
        if callable(fast):
            a11, a12, a21, a22 = (A[:, i, j].tolist() for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)))
            b1, b2 = B[:, 0].tolist(), B[:, 1].tolist()
            uu = u.tolist()
            xs, vs, ps = [self.start.tolist()], [self.start_velocity.tolist()], []
            xk, vk = xs[0], vs[0]
            dims = range(d)
            for k in range(n):
                p = fast(xk, vk)
                ps.append(p)
                uk = [uu[k][j] + tau2 * p[j] for j in dims]
                xk, vk = (
                    [a11[j] * xk[j] + a12[j] * vk[j] + b1[j] * uk[j] for j in dims],
                    [a21[j] * xk[j] + a22[j] * vk[j] + b2[j] * uk[j] for j in dims],
                )
                xs.append(xk)
                vs.append(vk)
            ps.append(fast(xk, vk))
            x[:] = xs
            xd[:] = vs
            coupling_acc[:] = ps
            return coupling_acc
        coupling = self.coupling
        a11, a12, a21, a22 = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
        b1, b2 = B[:, 0], B[:, 1]
        xa, va = self.start.copy(), self.start_velocity.copy()
        x[0], xd[0] = xa, va
        for k in range(n):
            pa = np.asarray(coupling(xa, va), dtype=float)
            coupling_acc[k] = pa
            ua = u[k] + tau2 * pa
            xa, va = a11 * xa + a12 * va + b1 * ua, a21 * xa + a22 * va + b2 * ua
            x[k + 1], xd[k + 1] = xa, va
        coupling_acc[n] = coupling(xa, va)
        return coupling_acc

    def parameter_activations(self, dt: float, duration: float | None = None) -> np.ndarray:
        """How active each parameter is at each rollout sample, shape (n + 1, n_params).

        The normalised kernel activations ``phi_j / sum phi`` of Eq. (3.18),
        repeated per coordinate in the order of :meth:`get_params`; PI² uses
        them as the time weights ``w_{j, t_i}`` of Eq. (3.15).
        """
        self._check_fitted()
        n = self._grid(dt, duration)
        _, _, h = self._grid_features(float(dt), n)
        return np.tile(h, (1, self.n_dims_))

    # --------------------------------------------------------------- Parametric
    @property
    def n_params(self) -> int:
        """``d * n_basis`` shape weights."""
        self._check_fitted()
        return self.n_dims_ * self.n_basis

    def get_params(self) -> np.ndarray:
        """Shape weights ``rho``, flattened coordinate by coordinate, shape (d * n_basis,)."""
        self._check_fitted()
        assert self.weights_ is not None
        return self.weights_.ravel().copy()

    def set_params(self, theta: np.ndarray) -> None:
        """Replace the shape weights (see :meth:`get_params` for the order)."""
        arr = check_params(theta, self.n_params, type(self).__name__)
        self.weights_ = arr.reshape(self.n_dims_, self.n_basis)

    def _check_fitted(self) -> None:
        if self.weights_ is None:
            raise RuntimeError(f"{type(self).__name__} is not fitted; call fit(demos) first")

    # ------------------------------------------------------------------ state
    def to_state(self) -> ModelState:
        """The learned and configured state, for a model file (:mod:`hocil_learn.state`).

        Raises
        ------
        RuntimeError
            If the primitive is not fitted.
        ValueError
            If it holds a coupling term other than :class:`ObstacleCoupling`.
        """
        self._check_fitted()
        assert self.weights_ is not None
        state = ModelState(
            hyperparameters={
                "n_basis": self.n_basis,
                "stiffness": floats(self.stiffness),
                "damping": None if self.damping is None else floats(self.damping),
                "decay": self.decay,
                "width": self.width,
                "smoothing": (
                    self.smoothing
                    if self.smoothing is None or self.smoothing == "gcv"
                    else float(self.smoothing)
                ),
                "regularization": self.regularization,
            },
            attributes={"n_dims_": int(self.n_dims_), "tau_": float(self.tau_)},
            arrays={
                "weights_": self.weights_,
                "centers_": self.centers_,
                "variances_": self.variances_,
                "start_": self.start_,
                "goal_": self.goal_,
                "stiffness_gain": self._kp,
                "damping_gain": self._kd,
                "start": self.start,
                "goal": self.goal,
                "start_velocity": self.start_velocity,
            },
        )
        self._add_state(state)
        coupling: dict[str, Any] | None = None
        if self.coupling is not None:
            if type(self.coupling) is not ObstacleCoupling:
                raise ValueError(
                    f"cannot save the coupling term {type(self.coupling).__name__}: only "
                    "ObstacleCoupling is stored; remove it first (model.coupling = None)"
                )
            coupling, arrays = self.coupling.to_state()
            state.arrays.update(arrays)
        state.configuration = {"tau": float(self.tau), "coupling": coupling}
        return state

    def _add_state(self, state: ModelState) -> None:
        """Hook: a subclass's own hyperparameters, attributes and arrays."""

    @classmethod
    def _state_options(cls, reader: StateReader, rng: np.random.Generator) -> dict[str, Any]:
        """Hook: a subclass's own constructor arguments, read from the file."""
        return {}

    def _restore_state(self, reader: StateReader, rng: np.random.Generator) -> None:
        """Hook: a subclass's own learned state, read from the file."""

    @classmethod
    def from_state(cls, reader: StateReader, rng: np.random.Generator) -> Any:
        """The primitive saved by :meth:`to_state` (its roll-outs are identical).

        Raises
        ------
        ModelFileError
            For a missing, misshapen or invalid entry (named in the message).
        """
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
        options = cls._state_options(reader, rng)
        model = reader.construct(lambda: cls(**common, **options))
        d = reader.number("attributes", "n_dims_", integer=True)
        if d < 1:
            raise reader.fail(f"header key 'attributes.n_dims_' must be >= 1, got {d}")
        n = model.n_basis
        vec = (d,)
        model.n_dims_ = d
        model.tau_ = float(reader.number("attributes", "tau_", low=0.0, high=MAX_TAU))
        model.weights_ = reader.array("weights_", (d, n))
        model.centers_ = reader.array("centers_", (n,))
        model.variances_ = reader.array("variances_", (n,))
        model.start_ = reader.array("start_", vec)
        model.goal_ = reader.array("goal_", vec)
        model._kp = reader.array("stiffness_gain", vec)
        model._kd = reader.array("damping_gain", vec)
        if (model._kp <= 0).any() or (model.variances_ <= 0).any() or model.tau_ <= 0:
            raise reader.fail("stiffness_gain, variances_ and tau_ must be positive")
        model._restore_state(reader, rng)
        model._cache = {}
        model.coupling = None
        model.start_velocity = reader.array("start_velocity", vec)
        model.start = reader.array("start", vec)
        model.goal = reader.array("goal", vec)
        model._tau = float(reader.number("configuration", "tau", low=0.0, high=MAX_TAU))
        if model._tau <= 0:
            raise reader.fail(f"header key 'configuration.tau' must be positive, got {model._tau}")
        coupling = reader.section("configuration").get("coupling")
        if coupling is not None:
            model.coupling = ObstacleCoupling.from_state(reader, coupling)
        return model


class DMP(_PrimitiveBase):
    """Classic DMP, Eqs. (3.17)-(3.20) (Eq. 3.1); see the module docstring.

    Parameters
    ----------
    n_basis : int
        Number of Gaussian kernels N (Eq. 3.18).
    stiffness : float or sequence of float
        ``K_p`` (diagonal), per unit of normalised time squared.
    damping : float or sequence of float, optional
        ``K_d``; default ``2 sqrt(K_p)`` (critical damping).
    decay : float, optional
        ``lambda`` of Eq. (3.19); default ``ln 100`` (``s(tau) = 0.01``).
    width : float
        Kernel standard deviation as a fraction of the spacing of the centres.
    smoothing : float or "gcv", optional
        None: interpolate the demonstrations with a quintic spline; a float
        or "gcv": :func:`scipy.interpolate.make_smoothing_spline` (its
        ``lam``, or chosen by generalised cross-validation).
    regularization : float
        Relative ridge of the LWR denominators.
    min_amplitude : float
        Coordinates whose demonstrated ``|g - x_0|`` is below this (m) have an
        unscaled forcing term.

    Attributes
    ----------
    weights_ : ndarray, shape (d, n_basis)
        Shape parameters ``rho`` (of the normalised forcing term).
    tau_ : float
        Mean demonstration duration, s.
    start_, goal_ : ndarray, shape (d,)
        Mean demonstrated start and goal, m.
    n_dims_ : int
        d.
    centers_, variances_ : ndarray, shape (n_basis,)
        ``c_j`` and ``d_j`` of Eq. (3.20).
    """

    _phase_kind = "exponential"
    _default_decay = math.log(100.0)

    def __init__(
        self,
        n_basis: int = 50,
        stiffness: float | Sequence[float] = 100.0,
        damping: float | Sequence[float] | None = None,
        decay: float | None = None,
        width: float = 0.35,
        smoothing: float | Literal["gcv"] | None = None,
        regularization: float = 1e-8,
        min_amplitude: float = 1e-3,
    ) -> None:
        super().__init__(n_basis, stiffness, damping, decay, width, smoothing, regularization)
        self.min_amplitude = _positive(min_amplitude, "min_amplitude")

    def _add_state(self, state: ModelState) -> None:
        state.hyperparameters["min_amplitude"] = self.min_amplitude
        state.arrays["unscaled_"] = np.asarray(self.unscaled_, dtype=bool)

    @classmethod
    def _state_options(cls, reader: StateReader, rng: np.random.Generator) -> dict[str, Any]:
        return {"min_amplitude": reader.number("hyperparameters", "min_amplitude")}

    def _restore_state(self, reader: StateReader, rng: np.random.Generator) -> None:
        self.unscaled_ = reader.array("unscaled_", (self.n_dims_,), boolean=True)

    def _prepare_fit(self, demos: list[Demonstration]) -> None:
        spans = np.array([np.abs(demo.x[-1] - demo.x[0]) for demo in demos])
        #: Coordinates fitted without the (g - x_0) scaling.
        self.unscaled_ = spans.min(axis=0) < self.min_amplitude

    def _amplitude(self, x0: np.ndarray, g: np.ndarray) -> np.ndarray:
        return np.where(self.unscaled_, 1.0, g - x0)

    def _forcing_target(self, k: _Kinematics) -> np.ndarray:
        # Eq. (3.17) solved for f.
        rhs = k.tau**2 * k.xdd - self._kp * (k.g - k.x) + self._kd * k.tau * k.xd
        return np.asarray(rhs / self._amplitude(k.x0, k.g))

    def _inputs(self, t: np.ndarray, s: np.ndarray, h: np.ndarray) -> np.ndarray:
        f = self._shape(s, h)
        return np.asarray(self._kp * self.goal + self._amplitude(self.start, self.goal) * f)


class EnhancedDMP(_PrimitiveBase):
    """Enhanced DMP for goal adaptation, Eqs. (3.21)-(3.26); see the module docstring.

    Parameters are those of :class:`DMP` except ``decay``, here
    ``lambda_1`` of Eq. (3.21) (default 1: the phase reaches 0 at
    ``t = tau``), and there is no ``min_amplitude``. The forcing term and
    ``weights_`` are in metres (Eq. 3.23 multiplies ``f`` by ``K_p``).
    """

    _phase_kind = "linear"
    _default_decay = 1.0

    def _forcing_target(self, k: _Kinematics) -> np.ndarray:
        # Eq. (3.24) with the time constant.
        s = self.phase(k.t, k.tau)[:, None]
        spring = self._kp * (k.g - k.x) - self._kd * k.tau * k.xd - self._kp * (k.g - k.x0) * s
        return np.asarray((k.tau**2 * k.xdd - spring) / self._kp)

    def _inputs(self, t: np.ndarray, s: np.ndarray, h: np.ndarray) -> np.ndarray:
        f = self._shape(s, h)
        g, x0 = self.goal, self.start
        return np.asarray(self._kp * g - self._kp * (g - x0) * s[:, None] + self._kp * f)


class GMMDMP(_PrimitiveBase):
    """GMM-based DMP, Eq. (3.2): spring-damper to the GMR path plus a forcing term.

    See the module docstring for the derivation from Eq. (3.2).

    Parameters
    ----------
    n_components : int
        Number of Gaussian components K (Sec. 3.1.4 uses 10).
    rng : numpy.random.Generator
        For the GMM's k-means++ initialisation (required).
    reg_covar : float
        Covariance ridge of the GMM, in squared data units.
    max_iter, tol
        EM settings (see :class:`hocil_learn.gmm.GaussianMixture`).
    n_basis, stiffness, damping, decay, width, smoothing, regularization
        As in :class:`DMP`.

    Attributes
    ----------
    gmm_ : GaussianMixture
        Fitted on ``(u, x)``, u = normalised time.
    weights_ : ndarray, shape (d, n_basis)
        Shape parameters of the additive forcing term, m (times ``K_p``
        per unit normalised time squared).
    tau_, start_, goal_, n_dims_
        As in :class:`DMP`.
    """

    _phase_kind = "exponential"
    _default_decay = math.log(100.0)

    def __init__(
        self,
        n_components: int = 10,
        rng: np.random.Generator | None = None,
        reg_covar: float = 1e-6,
        max_iter: int = 200,
        tol: float = 1e-5,
        n_basis: int = 50,
        stiffness: float | Sequence[float] = 100.0,
        damping: float | Sequence[float] | None = None,
        decay: float | None = None,
        width: float = 0.35,
        smoothing: float | Literal["gcv"] | None = None,
        regularization: float = 1e-8,
    ) -> None:
        super().__init__(n_basis, stiffness, damping, decay, width, smoothing, regularization)
        if not isinstance(rng, np.random.Generator):
            raise TypeError("GMMDMP: rng must be an explicit numpy.random.Generator")
        self.n_components = int(n_components)
        self.rng = rng
        self.reg_covar = float(reg_covar)
        self.max_iter = int(max_iter)
        self.tol = float(tol)

    def _prepare_fit(self, demos: list[Demonstration]) -> None:
        from hocil_learn.gmm import GaussianMixture

        data = np.concatenate(
            [np.column_stack([(demo.t - demo.t[0]) / demo.duration, demo.x]) for demo in demos]
        )
        self.gmm_ = GaussianMixture(
            self.n_components,
            reg_covar=self.reg_covar,
            max_iter=self.max_iter,
            tol=self.tol,
            rng=self.rng,
        ).fit(data)
        self.goal_path_ = self.attractor(np.array([1.0]))[0]

    def _add_state(self, state: ModelState) -> None:
        state.hyperparameters.update(
            n_components=self.n_components,
            reg_covar=self.reg_covar,
            max_iter=self.max_iter,
            tol=self.tol,
        )
        gmm = self.gmm_
        state.attributes.update(
            gmm_converged=bool(gmm.converged_),
            gmm_n_iter=int(gmm.n_iter_),
            gmm_log_likelihood=(
                float(gmm.log_likelihood_) if math.isfinite(gmm.log_likelihood_) else None
            ),
        )
        state.arrays.update(
            goal_path_=self.goal_path_,
            gmm_weights=gmm.weights_,
            gmm_means=gmm.means_,
            gmm_covariances=gmm.covariances_,
            gmm_log_likelihood_history=gmm.log_likelihood_history_,
        )

    @classmethod
    def _state_options(cls, reader: StateReader, rng: np.random.Generator) -> dict[str, Any]:
        return {
            "n_components": reader.number("hyperparameters", "n_components", integer=True),
            "reg_covar": reader.number("hyperparameters", "reg_covar"),
            "max_iter": reader.number("hyperparameters", "max_iter", integer=True),
            "tol": reader.number("hyperparameters", "tol"),
            "rng": rng,
        }

    def _restore_state(self, reader: StateReader, rng: np.random.Generator) -> None:
        from hocil_learn.gmm import GaussianMixture

        k, d = self.n_components, self.n_dims_
        gmm = GaussianMixture(
            k, reg_covar=self.reg_covar, max_iter=self.max_iter, tol=self.tol, rng=rng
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
        reader.cholesky("gmm_covariances", gmm.covariances_)
        self.gmm_ = gmm
        self.goal_path_ = reader.array("goal_path_", (d,))

    def attractor(self, u: np.ndarray) -> np.ndarray:
        """GMR path ``x_hat(u)``, shape (K, d), at normalised times ``u`` (Eq. 3.10)."""
        from hocil_learn.gmm import gmr

        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        d = self.gmm_.means_.shape[1] - 1
        mean, _ = gmr(self.gmm_, [0], list(range(1, d + 1)), u[:, None])
        return mean

    def _forcing_target(self, k: _Kinematics) -> np.ndarray:
        spring = self._kp * (self.attractor(k.t / k.tau) - k.x) - self._kd * k.tau * k.xd
        return np.asarray(k.tau**2 * k.xdd - spring)

    def _inputs(self, t: np.ndarray, s: np.ndarray, h: np.ndarray) -> np.ndarray:
        key = ("attractor", t.shape[0], float(t[-1]), self._tau)
        if key not in self._cache:
            for old in [k for k in self._cache if k[0] == "attractor"]:
                del self._cache[old]
            self._cache[key] = self.attractor(t / self._tau)
        u = np.minimum(t / self._tau, 1.0)[:, None]
        path = self._cache[key] + (self.goal - self.goal_path_) * u
        return np.asarray(self._kp * path + self._shape(s, h))


def reproduction_rms(model: _PrimitiveBase, demo: Demonstration, dt: float = 1e-3) -> float:
    """RMS distance between a demonstration and the model configured to its start, goal, duration.

    The roll-out (:meth:`_PrimitiveBase.reproduce`) is interpolated (linearly,
    at ``dt``) onto the demonstration's sample times.

    Returns
    -------
    float
        m.
    """
    rep = resample(model.reproduce(demo, dt), demo.t - demo.t[0])
    return float(np.sqrt(np.mean(np.sum((rep - demo.x) ** 2, axis=1))))
