"""Seed 004's circle path-following law, reduced to the setpoints an autopilot accepts.

Pure maths: no socket, no clock, no MAVSDK. Time is an argument (simulation seconds).

The seed (Akhtar, Waslander, Nielsen-style path following by feedback linearisation) picks
four outputs whose zero set is the path-following manifold of a circle of radius r at
height z0, travelled at tangential speed α with yaw β:

    h1 = x² + y² − r²          (horizontal distance from the circle's centre, squared)
    h2 = z − z0                (height)
    h3 = τ(X)·V − α            (tangential velocity; τ = ∂h1 × ∂h2 / |∂h1 × ∂h2|)
    h4 = ψ − β(X)              (yaw)

and makes each output's error dynamics linear and Hurwitz. The seed does it at thrust and
torque level with a dynamic extension (two integrators on the thrust), which gives vector
relative degree {4, 4, 3, 2}. An autopilot's offboard interface takes velocity (and yaw)
setpoints, not thrust and torques, so here the same outputs are linearised one level up,
with the vehicle's acceleration as the input (relative degree {2, 2, 1, ·}):

    ḧ1 = 2|V_h|² + 2 ρ (n̂·a)    →  n̂·a = (−2|V_h|² − k1 ḣ1 − k0 h1) / (2ρ)
    ḧ2 = a_z                     →  a_z = −c1 ḣ2 − c0 h2
    ḣ3 = τ·a − (n̂·V)(τ·V)/ρ      →  τ·a = (n̂·V)(τ·V)/ρ − k3 h3

with n̂ the outward horizontal unit vector from the centre, ρ the horizontal distance and
τ = ±(down × n̂) the tangent (+ for clockwise seen from above). The commanded acceleration
is realised by integrating it into a velocity reference that the autopilot's velocity loop
tracks (:class:`PathFollower`); yaw is handed to the autopilot's yaw loop as the setpoint
β(X). The physical limits the seed leaves out are kept: the horizontal acceleration is
bounded by a tilt limit (path before speed), the vertical one by a bound of its own.

On the manifold the commanded acceleration is the centripetal α²/r; the seed's condition
for a well-defined relative degree (Remark 4.3, §V) is max‖V̇‖ = α²/r < g, which is the same
as asking for a tilt below 45° in steady turning. :func:`check_speed_bound` enforces it.

Frames: local NED (north, east, down) in metres relative to home, as
``LOCAL_POSITION_NED``; yaw in radians from north, positive clockwise seen from above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hexcore.errors import ConfigError
from hexcore.frames import wrap_pi
from hexcore.scoring import circle_cross_track_m, circle_height_error_m

STANDARD_GRAVITY_M_S2 = 9.80665

YAW_MODES = ("fixed", "center", "tangent")


class SpeedBoundError(ConfigError):
    """The circle violates seed 004's bound α²/r < g."""


# --------------------------------------------------------------------------- the path
@dataclass(frozen=True)
class Circle:
    """A horizontal circle with a speed and a yaw specification (seed 004 §V).

    ``center_N_m`` is local NED relative to home: its down component is −altitude.
    ``speed_m_s`` is the magnitude α of the tangential velocity; ``clockwise`` (seen from
    above, as MAVLink's DO_ORBIT with a positive radius) gives its direction.
    ``yaw_mode``: "fixed" holds ``yaw_rad``; "center" points the nose at the centre;
    "tangent" points it along the direction of travel (β then depends on the position).
    """

    center_N_m: tuple[float, float, float]
    radius_m: float
    speed_m_s: float
    clockwise: bool = True
    yaw_mode: str = "fixed"
    yaw_rad: float = 0.0

    def __post_init__(self):
        c = tuple(float(v) for v in self.center_N_m)
        if len(c) != 3 or not all(math.isfinite(v) for v in c):
            raise ConfigError(f"circle centre must be 3 finite numbers (got {self.center_N_m!r})")
        object.__setattr__(self, "center_N_m", c)
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise ConfigError(f"circle radius must be > 0 m (got {self.radius_m})")
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s > 0):
            raise ConfigError(f"circle speed must be > 0 m/s (got {self.speed_m_s})")
        if self.yaw_mode not in YAW_MODES:
            raise ConfigError(f"yaw mode must be one of {', '.join(YAW_MODES)} (got {self.yaw_mode!r})")
        if not math.isfinite(self.yaw_rad):
            raise ConfigError(f"yaw must be finite (got {self.yaw_rad})")

    @property
    def altitude_m(self) -> float:
        """Height above home (m)."""
        return -self.center_N_m[2]

    @property
    def direction(self) -> float:
        """+1 clockwise seen from above, −1 counter-clockwise."""
        return 1.0 if self.clockwise else -1.0

    @property
    def lap_time_s(self) -> float:
        return 2.0 * math.pi * self.radius_m / self.speed_m_s

    @property
    def centripetal_m_s2(self) -> float:
        """α²/r: the acceleration on the path-following manifold."""
        return self.speed_m_s**2 / self.radius_m

    def point_N_m(self, angle_rad: float) -> np.ndarray:
        """The point of the circle at azimuth ``angle_rad`` from the centre (0 = north)."""
        c = self.center_N_m
        return np.array([c[0] + self.radius_m * math.cos(angle_rad),
                         c[1] + self.radius_m * math.sin(angle_rad), c[2]])


def check_speed_bound(circle: Circle, gravity_m_s2: float = STANDARD_GRAVITY_M_S2,
                      force: bool = False) -> str | None:
    """Seed 004's condition α²/r < g. Raises :class:`SpeedBoundError` when violated.

    With ``force`` the violation is returned as a warning text instead of raised; ``None``
    when the bound holds.
    """
    a = circle.centripetal_m_s2
    if a < gravity_m_s2:
        return None
    vmax = math.sqrt(gravity_m_s2 * circle.radius_m)
    text = (f"seed 004's bound α²/r < g is violated: {circle.speed_m_s:g} m/s on a "
            f"{circle.radius_m:g} m circle needs {a:.2f} m/s² of centripetal acceleration "
            f"(g = {gravity_m_s2:.2f}; the tilt would exceed 45°); the largest speed on this "
            f"circle is {vmax:.2f} m/s")
    if force:
        return text
    raise SpeedBoundError(text + " (use --force to fly it anyway)")


def steady_tilt_deg(circle: Circle, gravity_m_s2: float = STANDARD_GRAVITY_M_S2) -> float:
    """Tilt needed to fly the circle at constant speed (point-mass model)."""
    return math.degrees(math.atan2(circle.centripetal_m_s2, gravity_m_s2))


# --------------------------------------------------------------------------- geometry
def _horizontal(circle: Circle, pos_N_m):
    p = np.asarray(pos_N_m, dtype=float)
    c = circle.center_N_m
    dx = p[..., 0] - c[0]
    dy = p[..., 1] - c[1]
    return dx, dy


def cross_track_m(circle: Circle, pos_N_m) -> np.ndarray:
    """Signed horizontal distance from the circle (m): ρ − r, positive outside.

    Works on one position (3,) or many (N, 3).
    """
    return circle_cross_track_m(pos_N_m, circle.center_N_m, circle.radius_m)


def altitude_error_m(circle: Circle, pos_N_m) -> np.ndarray:
    """Height above the circle's plane (m), positive above (h2 with the sign of altitude)."""
    return circle_height_error_m(pos_N_m, circle.center_N_m)


def azimuth_rad(circle: Circle, pos_N_m) -> np.ndarray:
    """Azimuth of the position seen from the centre, from north, clockwise (rad)."""
    dx, dy = _horizontal(circle, pos_N_m)
    return np.arctan2(dy, dx)


def unit_vectors(circle: Circle, pos_N_m) -> tuple[float, np.ndarray, np.ndarray]:
    """(ρ, n̂, τ) at one position: distance from the centre, outward normal, tangent.

    At the centre itself (ρ < 1 mm) the normal is undefined; north is used, so the law
    stays defined (it pushes the vehicle out along north).
    """
    dx, dy = _horizontal(circle, pos_N_m)
    rho = math.hypot(float(dx), float(dy))
    if rho < 1e-3:
        n = np.array([1.0, 0.0, 0.0])
    else:
        n = np.array([dx / rho, dy / rho, 0.0])
    # down × n̂ = (−n_y, n_x, 0): clockwise seen from above.
    tau = circle.direction * np.array([-n[1], n[0], 0.0])
    return rho, n, tau


def tangential_speed_m_s(circle: Circle, pos_N_m, vel_N_m_s) -> np.ndarray:
    """τ·V: the velocity along the direction of travel (one sample or many)."""
    dx, dy = _horizontal(circle, pos_N_m)
    v = np.asarray(vel_N_m_s, dtype=float)
    rho = np.maximum(np.hypot(dx, dy), 1e-3)
    return circle.direction * (-dy * v[..., 0] + dx * v[..., 1]) / rho


def yaw_spec_rad(circle: Circle, pos_N_m) -> float:
    """β(X), the yaw specification at a position."""
    if circle.yaw_mode == "fixed":
        return wrap_pi(circle.yaw_rad)
    rho, n, tau = unit_vectors(circle, pos_N_m)
    if circle.yaw_mode == "center":
        return math.atan2(-n[1], -n[0])
    return math.atan2(tau[1], tau[0])


def outputs(circle: Circle, pos_N_m, vel_N_m_s, yaw_rad: float) -> np.ndarray:
    """Seed 004's outputs (h1, h2, h3, h4) at one state; all zero on the manifold."""
    p = np.asarray(pos_N_m, dtype=float)
    v = np.asarray(vel_N_m_s, dtype=float)
    dx, dy = _horizontal(circle, p)
    h1 = float(dx * dx + dy * dy - circle.radius_m**2)
    h2 = float(p[2] - circle.center_N_m[2])
    _, _, tau = unit_vectors(circle, p)
    h3 = float(tau @ v - circle.speed_m_s)
    h4 = wrap_pi(yaw_rad - yaw_spec_rad(circle, p))
    return np.array([h1, h2, h3, h4])


# --------------------------------------------------------------------------- the law
def _second_order(poles) -> tuple[float, float]:
    """(k1, k0) of s² + k1 s + k0 with the given two roots (real, or a conjugate pair)."""
    p = np.asarray(poles, dtype=complex)
    if p.shape != (2,) or not np.all(p.real < 0):
        raise ConfigError(f"need two poles in the open left half-plane (got {poles!r})")
    c = np.poly(p)
    if np.max(np.abs(c.imag)) > 1e-9:
        raise ConfigError(f"complex poles must come as a conjugate pair (got {poles!r})")
    return float(c.real[1]), float(c.real[2])


@dataclass(frozen=True)
class PathGains:
    """Closed-loop poles of the output error dynamics and the physical limits.

    ``transverse_poles`` place h1 (ḧ1 + k1 ḣ1 + k0 h1 = 0), ``vertical_poles`` h2,
    ``tangential_pole`` h3 (ḣ3 = p h3). They must be slower than the autopilot's velocity
    loop, which realises the commanded acceleration. ``max_tilt_deg`` bounds the horizontal
    acceleration (g·tan), ``max_vertical_m_s2`` the vertical one. ``max_lead_m_s`` bounds how
    far the velocity reference may run ahead of the measured velocity (anti-windup when the
    vehicle cannot follow, e.g. just after a motor failure). ``velocity_lag_s`` is the time
    constant of the autopilot's velocity loop (1/its P gain, PX4's ``MPC_XY_VEL_P_ACC``):
    the setpoint leads the reference by ``velocity_lag_s · a`` so a first-order velocity loop
    produces the commanded acceleration without a steady lag (0 when the autopilot takes the
    acceleration as a feed-forward itself); ``velocity_lag_z_s`` is the same for the
    vertical loop (PX4's ``MPC_Z_VEL_P_ACC``).
    """

    transverse_poles: tuple[complex, complex] = (-0.8, -1.0)
    vertical_poles: tuple[complex, complex] = (-1.0, -1.2)
    tangential_pole: float = -0.8
    max_tilt_deg: float = 30.0
    max_vertical_m_s2: float = 3.0
    max_lead_m_s: float = 2.0
    velocity_lag_s: float = 0.3
    velocity_lag_z_s: float = 0.25
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    k1: float = field(init=False)
    k0: float = field(init=False)
    c1: float = field(init=False)
    c0: float = field(init=False)

    def __post_init__(self):
        k1, k0 = _second_order(self.transverse_poles)
        c1, c0 = _second_order(self.vertical_poles)
        object.__setattr__(self, "k1", k1)
        object.__setattr__(self, "k0", k0)
        object.__setattr__(self, "c1", c1)
        object.__setattr__(self, "c0", c0)
        if not (math.isfinite(self.tangential_pole) and self.tangential_pole < 0):
            raise ConfigError(f"tangential pole must be < 0 (got {self.tangential_pole})")
        if not 0 < self.max_tilt_deg < 80:
            raise ConfigError(f"max tilt must be in (0, 80) deg (got {self.max_tilt_deg})")
        if not self.max_vertical_m_s2 > 0 or not self.max_lead_m_s > 0:
            raise ConfigError("acceleration and lead limits must be > 0")
        for lag in (self.velocity_lag_s, self.velocity_lag_z_s):
            if not (math.isfinite(lag) and 0 <= lag < 5):
                raise ConfigError(f"velocity lag must be in [0, 5) s (got {lag})")

    @property
    def k3(self) -> float:
        return -float(self.tangential_pole)

    @property
    def max_horizontal_m_s2(self) -> float:
        return self.gravity_m_s2 * math.tan(math.radians(self.max_tilt_deg))


def path_acceleration(circle: Circle, gains: PathGains, pos_N_m, vel_N_m_s,
                      limit: bool = True) -> np.ndarray:
    """The acceleration (NED, m/s²) that makes h1, h2, h3 follow their linear dynamics.

    With ``limit`` the result is bounded: the horizontal part by the tilt limit, giving the
    path (normal component) priority over the speed (tangential component), the vertical
    part by ``max_vertical_m_s2``. Without it the exact feedback-linearising value is
    returned (the unit tests check it against the linear error dynamics).
    """
    p = np.asarray(pos_N_m, dtype=float)
    v = np.asarray(vel_N_m_s, dtype=float)
    rho, n, tau = unit_vectors(circle, p)
    rho_eff = max(rho, 0.05 * circle.radius_m)  # h1's gradient vanishes at the centre
    v_h2 = v[0] * v[0] + v[1] * v[1]
    vn = float(n @ v)
    vt = float(tau @ v)
    h1 = rho * rho - circle.radius_m**2
    h1_dot = 2.0 * rho * vn
    a_n = (-2.0 * v_h2 - gains.k1 * h1_dot - gains.k0 * h1) / (2.0 * rho_eff)
    h3 = vt - circle.speed_m_s
    a_t = vn * vt / rho_eff - gains.k3 * h3
    h2 = p[2] - circle.center_N_m[2]
    a_z = -gains.c1 * v[2] - gains.c0 * h2
    if limit:
        amax = gains.max_horizontal_m_s2
        a_n = min(max(a_n, -amax), amax)
        rest = math.sqrt(max(amax * amax - a_n * a_n, 0.0))
        a_t = min(max(a_t, -rest), rest)
        a_z = min(max(a_z, -gains.max_vertical_m_s2), gains.max_vertical_m_s2)
    return a_n * n + a_t * tau + np.array([0.0, 0.0, a_z])


# --------------------------------------------------------------------------- realisation
@dataclass(slots=True)
class Setpoint:
    """What the mission streams to the autopilot for one update."""

    time_s: float
    vel_N_m_s: np.ndarray  # velocity setpoint: reference + lag compensation
    acc_N_m_s2: np.ndarray  # the commanded acceleration (feed-forward, for logs)
    yaw_rad: float  # β(X)
    outputs: np.ndarray  # (h1, h2, h3, h4) at the measured state


class PathFollower:
    """Turns timestamped state estimates into velocity + yaw setpoints.

    ``update(t_s, pos, vel, yaw)`` integrates the commanded acceleration ``a`` over the
    elapsed simulation time into a velocity reference ``v_ref``, bounded to
    ``max_lead_m_s`` from the measured velocity, and returns the velocity setpoint
    ``v_ref + velocity_lag_s · a``. For a velocity loop ``v̇ = (v_sp − v)/T`` with
    ``T = velocity_lag_s`` the tracking error ``v_ref − v`` then decays at 1/T and the
    vehicle's acceleration converges to ``a`` (without the lead it would lag by ``a·T``,
    which on a circle turns into a steady speed error). The reference restarts at the measured
    velocity on the first sample and after a gap longer than ``max_gap_s``.

    Non-finite or out-of-order samples are rejected and counted (``rejected``) and
    ``None`` is returned; the caller keeps streaming its previous setpoint.
    """

    def __init__(self, circle: Circle, gains: PathGains | None = None, max_gap_s: float = 0.5):
        self.circle = circle
        self.gains = gains or PathGains()
        self.max_gap_s = float(max_gap_s)
        self._t: float | None = None
        self._v_ref = np.zeros(3)
        self._a_prev = np.zeros(3)
        self.rejected = 0
        self.restarts = 0
        self.updates = 0

    def reset(self) -> None:
        self._t = None

    def update(self, t_s: float, pos_N_m, vel_N_m_s, yaw_rad: float) -> Setpoint | None:
        p = np.asarray(pos_N_m, dtype=float)
        v = np.asarray(vel_N_m_s, dtype=float)
        if (p.shape != (3,) or v.shape != (3,) or not np.all(np.isfinite(p))
                or not np.all(np.isfinite(v)) or not math.isfinite(yaw_rad)
                or not math.isfinite(t_s)):
            self.rejected += 1
            return None
        if self._t is not None and t_s <= self._t:
            if t_s < self._t:
                self.rejected += 1
            return None
        a = path_acceleration(self.circle, self.gains, p, v)
        if self._t is None or t_s - self._t > self.max_gap_s:
            if self._t is not None:
                self.restarts += 1
            self._v_ref = v.copy()
        else:
            dt = t_s - self._t
            # Trapezoidal integration of the commanded acceleration.
            self._v_ref = self._v_ref + 0.5 * (a + self._a_prev) * dt
            lead = self._v_ref - v
            n = float(np.linalg.norm(lead))
            if n > self.gains.max_lead_m_s:
                self._v_ref = v + lead * (self.gains.max_lead_m_s / n)
        self._t = float(t_s)
        self._a_prev = a
        self.updates += 1
        g = self.gains
        vel_sp = self._v_ref + np.array([g.velocity_lag_s, g.velocity_lag_s, g.velocity_lag_z_s]) * a
        return Setpoint(time_s=float(t_s), vel_N_m_s=vel_sp, acc_N_m_s2=a,
                        yaw_rad=yaw_spec_rad(self.circle, p),
                        outputs=outputs(self.circle, p, v, yaw_rad))
