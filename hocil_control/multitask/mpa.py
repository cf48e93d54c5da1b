"""The micro-pneumatic actuator (MPA) of the OP-swab robot and its force sensing.

Thesis Sec. 2.1.2 (Eqs. 2.1–2.6, Fig. 2.3) and Sec. 2.1.3 (Eq. 2.7, Fig. 2.5).

Bending model (Eqs. 2.1–2.4)
----------------------------
The MPA is a soft bending actuator with ``n`` effective air chambers on a
non-tensile cover layer. Inflated, every chamber turns its neighbour by the
same angle ``theta``, so the bending angle of the tip tangent is (Eq. 2.1)::

    beta = n theta = 2 gamma

where ``gamma`` is the angle of the chord from the base to the end of the
chambered section (the angle measured in Fig. 2.4). Each chamber is a segment
of length ``c`` on the non-tensile layer; on the centre line, a distance
``m`` from that layer, the segment is (Eq. 2.2)::

    c' = c + 2 m sin(theta / 2)

The ``n`` segments form a polygon with exterior angle ``theta``, whose chord
has length (Eq. 2.3)::

    d = c' sin(n theta / 2) / sin(theta / 2)

and points at ``n theta / 2 = gamma`` from the base axis. A straight distal
part of length ``h`` (the tip cap and the swab head) follows at the tip
angle ``beta``, so in the bending plane (Eq. 2.4)::

    x = d sin(n theta / 2) + h sin(beta)      lateral offset, towards the bend
    y = d cos(n theta / 2) + h cos(beta)      along the base axis

Parameters the thesis does not give, chosen here and exported in
:class:`MPAParameters`:

* ``m = D/2 - b/2 = 3.0 mm``: the centre line of the 7.5 mm diameter ``D``
  cross-section (Sec. 2.1.1) lies ``D/2`` from the outer face of the cover,
  and the non-tensile layer is the mid-plane of the cover, whose thickness we
  take equal to the chamber wall thickness ``b = 1.5 mm``. This is the only
  place ``b`` enters the model.
* ``h = l_f - n c = 80 - 11 x 4.5 = 30.5 mm``: the length of the MPA not
  taken by the effective chambers, so that the unbent MPA (``theta = 0``,
  ``d = n c``) has ``y = l_f``, its total length.

Pressure fit (Eqs. 2.5–2.6), units
----------------------------------
Eq. (2.5) is ``gamma [deg] = 0.160325 P [kPa] - 0.731885``. Eq. (2.6),
``theta = 0.02915 P - 0.13307``, is ``2 gamma / n`` with ``n = 11``
(``2 x 0.160325 / 11 = 0.029150``, ``2 x 0.731885 / 11 = 0.133070``), so its
``theta`` is the **per-chamber** angle in **degrees** for ``P`` in kPa;
this module converts it to radians. The fit gives ``gamma = 0`` at
``P0 = 0.731885 / 0.160325 = 4.565 kPa``; below that it would predict a
bend the other way, which a chamber under positive pressure cannot make.
The pressure range is therefore ``[5, 120] kPa`` (``gamma`` from 0.07 to
18.5 deg, a lateral tip offset of up to 34 mm); the thesis does not state
the range of Fig. 2.4(b), so 120 kPa is our choice, well inside the
0.9 MPa of the ITV1050 valve.

Force sensing (Eq. 2.7)
-----------------------
The strain gauge's voltage is ``U_now = U_{F=0}(P) + Delta U``: the no-load
voltage depends on the pressure, ``U_{F=0} = -10.693 P + 2770.571`` (mV, P in
kPa), and the force-induced part gives the force by Eq. (2.7),
``F = 0.04378 Delta U + 0.88828``. The thesis states no unit for ``F``;
it reports every force in mN (Table 2.1: sampling force about 150 mN) and the
voltages in mV, so ``F`` is taken in **mN** and ``Delta U`` in **mV**. (The
calibration used an electronic balance, which reads grams; if Fig. 2.5's
axis were in grams-force, multiply ``F`` by 9.80665 to get mN. Nothing else
in this module depends on that reading.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hocil.errors import ModelParameterError

#: Eq. (2.5): gamma [deg] = GAMMA_SLOPE * P [kPa] + GAMMA_OFFSET.
GAMMA_SLOPE_DEG_PER_KPA = 0.160325
GAMMA_OFFSET_DEG = -0.731885
#: Eq. (2.6): theta [deg, per chamber] = THETA_SLOPE * P [kPa] + THETA_OFFSET.
THETA_SLOPE_DEG_PER_KPA = 0.02915
THETA_OFFSET_DEG = -0.13307
#: No-load voltage fit of Sec. 2.1.3: U_{F=0} [mV] = slope * P [kPa] + offset.
NO_LOAD_SLOPE_MV_PER_KPA = -10.693
NO_LOAD_OFFSET_MV = 2770.571
#: Eq. (2.7): F [mN] = slope * Delta U [mV] + offset.
FORCE_SLOPE_MN_PER_MV = 0.04378
FORCE_OFFSET_MN = 0.88828

# Below this half-angle (rad) the Dirichlet ratio sin(n u)/sin(u) and its
# derivative use their Taylor series: the closed form loses digits to
# cancellation as u -> 0 (relative error ~ eps / u^2 in the derivative).
_SERIES_BELOW = 1e-3


@dataclass(frozen=True)
class MPAParameters:
    """Geometry and limits of the MPA (thesis Sec. 2.1.2), SI units except pressure.

    Attributes
    ----------
    n_chambers : int
        Effective air chambers ``n`` (thesis: 11 of the 12 built, because only
        half of the head and tail chambers bend).
    wall_thickness : float
        ``b``, m (thesis: 1.5 mm); used only for ``neutral_offset``.
    chamber_length : float
        ``c``, the length of one chamber on the non-tensile layer, m (thesis:
        4.5 mm).
    length : float
        ``l_f``, the total length of the MPA, m (thesis: 80 mm).
    diameter : float
        Cross-section diameter ``D``, m (thesis Sec. 2.1.1: 7.5 mm).
    neutral_offset : float or None
        ``m`` of Eq. (2.2), m; None derives ``D/2 - b/2`` (3.0 mm, see the
        module docstring).
    tip_length : float or None
        ``h`` of Eq. (2.4), m; None derives ``l_f - n c`` (30.5 mm).
    pressure_min, pressure_max : float
        Pressure range, kPa (our choice: 5 and 120 kPa, see the module
        docstring).
    pressure_rate_limit : float
        Largest ``|dP/dt|``, kPa/s (our choice for the ITV1050 proportional
        valve, whose response time is about 0.1 s: 100 kPa/s).
    """

    n_chambers: int = 11
    wall_thickness: float = 1.5e-3
    chamber_length: float = 4.5e-3
    length: float = 80e-3
    diameter: float = 7.5e-3
    neutral_offset: float | None = None
    tip_length: float | None = None
    pressure_min: float = 5.0
    pressure_max: float = 120.0
    pressure_rate_limit: float = 100.0

    def __post_init__(self) -> None:
        if isinstance(self.n_chambers, bool) or not isinstance(self.n_chambers, int):
            raise ModelParameterError(
                f"MPAParameters.n_chambers must be an integer, got {self.n_chambers!r}"
            )
        if self.n_chambers < 1:
            raise ModelParameterError(
                f"MPAParameters.n_chambers must be >= 1, got {self.n_chambers}"
            )
        for name in ("wall_thickness", "chamber_length", "length", "diameter"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ModelParameterError(
                    f"MPAParameters.{name} must be finite and > 0, got {value!r}"
                )
        if self.m < 0.0 or not math.isfinite(self.m):
            raise ModelParameterError(f"MPAParameters.neutral_offset must be >= 0, got {self.m!r}")
        if self.h < 0.0 or not math.isfinite(self.h):
            raise ModelParameterError(
                f"MPAParameters.tip_length must be >= 0, got {self.h!r} "
                f"(length {self.length} m < n_chambers * chamber_length?)"
            )
        if not (math.isfinite(self.pressure_min) and math.isfinite(self.pressure_max)):
            raise ModelParameterError(
                f"MPAParameters: pressure range must be finite, got "
                f"[{self.pressure_min!r}, {self.pressure_max!r}]"
            )
        if not self.pressure_min < self.pressure_max:
            raise ModelParameterError(
                f"MPAParameters.pressure_min ({self.pressure_min}) must be below "
                f"pressure_max ({self.pressure_max})"
            )
        if not (math.isfinite(self.pressure_rate_limit) and self.pressure_rate_limit > 0):
            raise ModelParameterError(
                f"MPAParameters.pressure_rate_limit must be > 0, got {self.pressure_rate_limit!r}"
            )

    @property
    def m(self) -> float:
        """``m`` of Eq. (2.2): centre line to non-tensile layer, m."""
        if self.neutral_offset is not None:
            return float(self.neutral_offset)
        return 0.5 * self.diameter - 0.5 * self.wall_thickness

    @property
    def h(self) -> float:
        """``h`` of Eq. (2.4): straight distal length after the chambers, m."""
        if self.tip_length is not None:
            return float(self.tip_length)
        return self.length - self.n_chambers * self.chamber_length


@dataclass
class MPATip:
    """Tip of the MPA at one pressure, in the MPA base frame.

    The base frame has ``z`` along the unbent MPA and ``x`` towards the bend
    (the bending plane is ``x``–``z``): ``x`` of Eq. (2.4) is the frame's
    ``x``, ``y`` of Eq. (2.4) is the frame's ``z``.

    Attributes
    ----------
    position : ndarray, shape (3,)
        Tip position, m.
    dposition_dpressure : ndarray, shape (3,)
        Its derivative with respect to the pressure, m/kPa.
    theta : float
        Per-chamber angle of Eq. (2.6), rad.
    beta : float
        Tip tangent angle ``n theta`` of Eq. (2.1), rad.
    """

    position: np.ndarray
    dposition_dpressure: np.ndarray
    theta: float
    beta: float


def gamma_deg(pressure: float) -> float:
    """Chord bending angle ``gamma`` of Eq. (2.5), deg, for ``pressure`` in kPa."""
    return GAMMA_SLOPE_DEG_PER_KPA * pressure + GAMMA_OFFSET_DEG


def theta_deg(pressure: float) -> float:
    """Per-chamber angle ``theta`` of Eq. (2.6), deg, for ``pressure`` in kPa."""
    return THETA_SLOPE_DEG_PER_KPA * pressure + THETA_OFFSET_DEG


def theta_rad(pressure: float) -> float:
    """Per-chamber angle ``theta`` of Eq. (2.6) converted to rad."""
    return math.radians(theta_deg(pressure))


def _dirichlet(n: int, u: float) -> tuple[float, float]:
    """``D(u) = sin(n u) / sin(u)`` and ``dD/du``."""
    if abs(u) < _SERIES_BELOW:
        # Taylor series of sin(nu)/sin(u) to u^4; the next term is below 1e-14 n here.
        a2 = (n - n**3) / 6.0
        a4 = 7.0 * n / 360.0 - n**3 / 36.0 + n**5 / 120.0
        return n + a2 * u**2 + a4 * u**4, 2.0 * a2 * u + 4.0 * a4 * u**3
    s, c = math.sin(u), math.cos(u)
    sn, cn = math.sin(n * u), math.cos(n * u)
    return sn / s, (n * cn * s - sn * c) / (s * s)


class MPAModel:
    """Forward kinematics of the MPA with the pressure as its joint variable.

    Parameters
    ----------
    params : MPAParameters, optional
        Geometry and limits (thesis values by default).
    """

    def __init__(self, params: MPAParameters | None = None) -> None:
        self.params = params or MPAParameters()

    def check_pressure(self, pressure: float) -> float:
        """Return ``pressure`` as a float; raise :class:`ModelParameterError` if not finite."""
        value = float(pressure)
        if not math.isfinite(value):
            raise ModelParameterError(f"MPA pressure must be finite, got {pressure!r}")
        return value

    def tip(self, pressure: float) -> MPATip:
        """Tip position (Eqs. 2.2–2.4, 2.6) and its pressure derivative.

        Parameters
        ----------
        pressure : float
            ``P``, kPa. Values outside the parameter range are evaluated on
            the same fit (the controller keeps ``P`` inside it).

        Returns
        -------
        MPATip
            Position (m) and derivative (m/kPa) in the MPA base frame.
        """
        P = self.check_pressure(pressure)
        p = self.params
        n, c, m, h = p.n_chambers, p.chamber_length, p.m, p.h
        theta = theta_rad(P)
        dtheta = math.radians(THETA_SLOPE_DEG_PER_KPA)
        half = 0.5 * theta
        c_prime = c + 2.0 * m * math.sin(half)  # Eq. (2.2)
        dc_prime = m * math.cos(half)  # d c' / d theta
        ratio, dratio_du = _dirichlet(n, half)
        d = c_prime * ratio  # Eq. (2.3)
        dd = dc_prime * ratio + 0.5 * c_prime * dratio_du
        gamma = n * half
        beta = n * theta  # Eq. (2.1)
        sg, cg = math.sin(gamma), math.cos(gamma)
        sb, cb = math.sin(beta), math.cos(beta)
        x = d * sg + h * sb  # Eq. (2.4)
        y = d * cg + h * cb
        dx = dd * sg + d * 0.5 * n * cg + h * n * cb
        dy = dd * cg - d * 0.5 * n * sg - h * n * sb
        return MPATip(
            position=np.array([x, 0.0, y]),
            dposition_dpressure=np.array([dx, 0.0, dy]) * dtheta,
            theta=theta,
            beta=beta,
        )

    def centerline(self, pressure: float) -> np.ndarray:
        """Points of the MPA's centre line in its base frame, shape (n + 2, 3), m.

        The base, the ``n`` polygon vertices of Eq. (2.3) (segments of length
        ``c'`` at angles ``(k + 1/2) theta``) and the tip of Eq. (2.4); for
        plots and clearance checks.
        """
        P = self.check_pressure(pressure)
        p = self.params
        theta = theta_rad(P)
        c_prime = p.chamber_length + 2.0 * p.m * math.sin(0.5 * theta)
        angles = (np.arange(p.n_chambers) + 0.5) * theta
        steps = c_prime * np.column_stack([np.sin(angles), np.zeros_like(angles), np.cos(angles)])
        points = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])
        return np.vstack([points, self.tip(P).position])


# ------------------------------------------------------------------ force sensing
def no_load_voltage(pressure: float | np.ndarray) -> float | np.ndarray:
    """``U_{F=0}(P) = -10.693 P + 2770.571`` (Sec. 2.1.3), mV, for ``P`` in kPa."""
    return NO_LOAD_SLOPE_MV_PER_KPA * np.asarray(pressure, dtype=float) + NO_LOAD_OFFSET_MV


def force_from_voltage_change(delta_u: float | np.ndarray) -> float | np.ndarray:
    """Contact force of Eq. (2.7), ``F = 0.04378 Delta U + 0.88828``, mN for ``Delta U`` in mV."""
    return FORCE_SLOPE_MN_PER_MV * np.asarray(delta_u, dtype=float) + FORCE_OFFSET_MN


def voltage_change_from_force(force: float | np.ndarray) -> float | np.ndarray:
    """Inverse of Eq. (2.7): ``Delta U`` (mV) that the sensor reads for a force in mN."""
    return (np.asarray(force, dtype=float) - FORCE_OFFSET_MN) / FORCE_SLOPE_MN_PER_MV


def estimate_contact_force(
    voltage: float | np.ndarray, pressure: float | np.ndarray
) -> float | np.ndarray:
    """Force sensing of Sec. 2.1.3: ``F(U_now - U_{F=0}(P))``, mN.

    Parameters
    ----------
    voltage : float or ndarray
        ``U_now``, the sensor voltage, mV.
    pressure : float or ndarray
        MPA pressure ``P`` at the same instant, kPa (broadcast with ``voltage``).
    """
    return force_from_voltage_change(np.asarray(voltage, dtype=float) - no_load_voltage(pressure))
