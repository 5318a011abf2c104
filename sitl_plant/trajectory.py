"""Setpoint generators of the autopilot: trajectories in time, not functions of the state.

Each trajectory is created once (from the estimate at the moment a command arrives, as a
real autopilot does) and then sampled with the simulation time only, so following it after
a failure leaks no truth to the companion. ``sample(t)`` returns
``(pos_N_m, vel_N_m_s, acc_N_m_s2, yaw_rad, yaw_rate_rad_s)`` as tuples of floats; NaN
position components mean "not controlled on this axis" (velocity mode).
"""

from __future__ import annotations

import math

__all__ = ["Hold", "Brake", "Segment", "Orbit", "Descent", "VelocityHold", "YawRamp",
           "trapezoid"]

NAN = float("nan")
_NAN3 = (NAN, NAN, NAN)
_ZERO3 = (0.0, 0.0, 0.0)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def trapezoid(distance: float, vmax: float, amax: float):
    """Rest-to-rest trapezoidal profile: returns (t_acc, t_cruise, v_peak)."""
    if distance <= 0.0:
        return 0.0, 0.0, 0.0
    if distance < vmax * vmax / amax:
        vp = math.sqrt(distance * amax)
        return vp / amax, 0.0, vp
    return vmax / amax, (distance - vmax * vmax / amax) / vmax, vmax


def _trap_eval(t: float, ta: float, tc: float, vp: float, a: float, d: float):
    """(s, v, a) of the trapezoid at time t since its start."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t < ta:
        return 0.5 * a * t * t, a * t, a
    s_a = 0.5 * a * ta * ta
    if t < ta + tc:
        return s_a + vp * (t - ta), vp, 0.0
    td = t - ta - tc
    if td < ta:
        return s_a + vp * tc + vp * td - 0.5 * a * td * td, vp - a * td, -a
    return d, 0.0, 0.0


class YawRamp:
    """Yaw from y0 to y1 the short way at a limited rate (NaN target: keep y0)."""

    def __init__(self, t0: float, y0: float, y1: float, rate: float):
        self.t0 = t0
        self.y0 = y0
        if y1 != y1 or y0 != y0:
            self.dy = 0.0
        else:
            self.dy = _wrap(y1 - y0)
        self.rate = max(rate, 1e-3)
        self.T = abs(self.dy) / self.rate

    def sample(self, t: float):
        if self.y0 != self.y0:
            return NAN, 0.0
        tau = t - self.t0
        if tau >= self.T:
            return _wrap(self.y0 + self.dy), 0.0
        sgn = 1.0 if self.dy >= 0 else -1.0
        return _wrap(self.y0 + sgn * self.rate * max(tau, 0.0)), sgn * self.rate


class Hold:
    """Hold a point (and a heading)."""

    kind = "hold"

    def __init__(self, pos, yaw: float = NAN):
        self.pos = tuple(float(v) for v in pos)
        self.yaw = float(yaw)

    def sample(self, t: float):
        return self.pos, _ZERO3, _ZERO3, self.yaw, 0.0

    def done(self, t: float) -> bool:
        return True

    @property
    def end(self):
        return self.pos


class Brake:
    """Stop from the current velocity with limited deceleration and jerk, then hold there.

    The deceleration ramps up at ``jerk`` to ``decel``, holds, and ramps back to zero (a
    triangle when the speed is too low to reach ``decel``), as PX4's jerk-limited auto
    trajectories do: a step in acceleration would make any controller that follows the
    setpoint's feed-forward (the nominal one, or the companion after a failure) overshoot.
    ``jerk=inf`` gives the constant-deceleration stop.
    """

    kind = "hold"

    def __init__(self, t0: float, pos, vel, decel: float, yaw: float = NAN,
                 jerk: float = math.inf):
        self.t0 = t0
        self.p0 = tuple(float(v) for v in pos)
        v = tuple(float(x) for x in vel)
        sp = math.sqrt(sum(x * x for x in v))
        self.u = tuple(x / sp for x in v) if sp > 1e-6 else _ZERO3
        self.v0 = sp if sp > 1e-6 else 0.0
        J = float(jerk)
        A = float(decel)
        if self.v0 == 0.0:
            ta = tc = 0.0
        elif math.isinf(J):
            ta, tc = 0.0, self.v0 / A
        elif self.v0 < A * A / J:  # triangle: the peak deceleration is never reached
            A = math.sqrt(self.v0 * J)
            ta, tc = A / J, 0.0
        else:
            ta = A / J
            tc = self.v0 / A - ta
        self.J, self.A, self.ta, self.tc = J, A, ta, tc
        self.T = 2.0 * ta + tc
        # state at the phase boundaries (distance along u, speed)
        self.s1 = self.v0 * ta - (J * ta**3 / 6.0 if ta > 0 else 0.0)
        self.v1 = self.v0 - (0.5 * J * ta * ta if ta > 0 else 0.0)
        self.s2 = self.s1 + self.v1 * tc - 0.5 * A * tc * tc
        self.v2 = self.v1 - A * tc
        d = self.s2 + self.v2 * ta - 0.5 * A * ta * ta + (J * ta**3 / 6.0 if ta > 0 else 0.0)
        self.end = tuple(self.p0[i] + self.u[i] * d for i in range(3))
        self.yaw = float(yaw)

    def _along(self, tau: float):
        """(distance, speed, deceleration) along the braking direction at tau."""
        J, A, ta, tc = self.J, self.A, self.ta, self.tc
        if tau < ta:
            return self.v0 * tau - J * tau**3 / 6.0, self.v0 - 0.5 * J * tau * tau, J * tau
        if tau < ta + tc:
            x = tau - ta
            return self.s1 + self.v1 * x - 0.5 * A * x * x, self.v1 - A * x, A
        x = tau - ta - tc
        jx = J * x if ta > 0 else 0.0
        return (self.s2 + self.v2 * x - 0.5 * A * x * x + jx * x * x / 6.0,
                self.v2 - A * x + 0.5 * jx * x, A - jx)

    def sample(self, t: float):
        tau = t - self.t0
        if tau >= self.T:
            return self.end, _ZERO3, _ZERO3, self.yaw, 0.0
        s, v, a = self._along(max(tau, 0.0))
        u = self.u
        return (tuple(self.p0[i] + u[i] * s for i in range(3)), tuple(u[i] * v for i in range(3)),
                tuple(-u[i] * a for i in range(3)), self.yaw, 0.0)

    def done(self, t: float) -> bool:
        return t - self.t0 >= self.T


class Segment:
    """Straight line from a to b, rest to rest, within horizontal and vertical limits."""

    kind = "position"

    def __init__(self, t0: float, a, b, v_xy: float, v_up: float, v_dn: float,
                 acc_xy: float, acc_z: float, yaw: YawRamp | None = None, kind: str = "position"):
        self.t0 = t0
        self.a = tuple(float(v) for v in a)
        self.b = tuple(float(v) for v in b)
        self.kind = kind
        d = tuple(self.b[i] - self.a[i] for i in range(3))
        self.dist = math.sqrt(sum(x * x for x in d))
        if self.dist > 1e-9:
            self.u = tuple(x / self.dist for x in d)
        else:
            self.u = _ZERO3
        uh = math.hypot(self.u[0], self.u[1])
        uz = abs(self.u[2])
        vz = v_up if self.u[2] < 0 else v_dn
        vmax = min(v_xy / uh if uh > 1e-9 else math.inf, vz / uz if uz > 1e-9 else math.inf)
        amax = min(acc_xy / uh if uh > 1e-9 else math.inf, acc_z / uz if uz > 1e-9 else math.inf)
        if not math.isfinite(vmax):
            vmax, amax = 1.0, 1.0
        self.amax = amax
        self.ta, self.tc, self.vp = trapezoid(self.dist, vmax, amax)
        self.T = 2 * self.ta + self.tc
        self.yaw = yaw

    @property
    def end(self):
        return self.b

    def sample(self, t: float):
        s, v, acc = _trap_eval(t - self.t0, self.ta, self.tc, self.vp, self.amax, self.dist)
        u = self.u
        if self.yaw is not None:
            y, yr = self.yaw.sample(t)
        else:
            y, yr = NAN, 0.0
        return (tuple(self.a[i] + u[i] * s for i in range(3)), tuple(u[i] * v for i in range(3)),
                tuple(u[i] * acc for i in range(3)), y, yr)

    def done(self, t: float) -> bool:
        return t - self.t0 >= self.T and (self.yaw is None or t - self.yaw.t0 >= self.yaw.T)


class Orbit:
    """Circle round a centre at a tangential speed, the carrot starting at angle theta0.

    ``radius_m > 0`` flies clockwise seen from above (MAVLink DO_ORBIT). The tangential
    speed ramps up from 0 at ``acc`` so the carrot starts with the vehicle at rest; velocity
    and centripetal acceleration are fed forward. Yaw behaviours are MAVLink's
    ORBIT_YAW_BEHAVIOUR: 0 front to centre, 1 hold initial heading, 2 uncontrolled,
    3 front tangent to the circle, 4 RC-controlled (no RC in SITL: as 2).
    """

    kind = "orbit"

    def __init__(self, t0: float, center, radius_m: float, speed_m_s: float, theta0: float,
                 acc: float, yaw_behaviour: int, initial_yaw: float):
        self.t0 = t0
        self.center = tuple(float(v) for v in center)
        self.radius = float(radius_m)
        self.r = abs(self.radius)
        self.speed = abs(float(speed_m_s))
        self.dir = 1.0 if self.radius > 0 else -1.0
        self.theta0 = theta0
        self.acc = max(acc, 1e-3)
        self.t_ramp = self.speed / self.acc
        self.yaw_behaviour = int(yaw_behaviour)
        self.initial_yaw = initial_yaw
        self.end = None

    def _s(self, tau: float):
        if tau <= 0.0:
            return 0.0, 0.0, 0.0
        if tau < self.t_ramp:
            return 0.5 * self.acc * tau * tau, self.acc * tau, self.acc
        return 0.5 * self.speed * self.t_ramp + self.speed * (tau - self.t_ramp), self.speed, 0.0

    def sample(self, t: float):
        s, v, at = self._s(t - self.t0)
        r = self.r
        th = self.theta0 + self.dir * s / r
        c, sn = math.cos(th), math.sin(th)
        cx, cy, cz = self.center
        pos = (cx + r * c, cy + r * sn, cz)
        # tangent in the direction of motion
        tx, ty = -sn * self.dir, c * self.dir
        vel = (v * tx, v * ty, 0.0)
        ac = v * v / r  # centripetal, towards the centre
        acc = (-ac * c + at * tx, -ac * sn + at * ty, 0.0)
        thdot = self.dir * v / r
        yb = self.yaw_behaviour
        if yb == 0:
            yaw, yr = _wrap(th + math.pi), thdot
        elif yb == 1:
            yaw, yr = self.initial_yaw, 0.0
        elif yb == 3:
            yaw, yr = math.atan2(ty, tx), thdot
        else:
            yaw, yr = NAN, 0.0
        return pos, vel, acc, yaw, yr

    def done(self, t: float) -> bool:
        return False

    def angle(self, t: float) -> float:
        s, _, _ = self._s(t - self.t0)
        return self.theta0 + self.dir * s / self.r


class Descent:
    """Landing: hold the horizontal position and descend in velocity mode.

    The vertical speed profile is planned once from the height at the start: fast
    (``v_fast``) down to ``alt2`` above the ground, then ``v_land`` until touchdown and
    beyond (the land detector ends it), with ``acc`` transitions.
    """

    kind = "land"

    def __init__(self, t0: float, pos_xy, height_m: float, v_fast: float, v_land: float,
                 alt2: float, acc: float, yaw: float = NAN, kind: str = "land"):
        self.t0 = t0
        self.xy = (float(pos_xy[0]), float(pos_xy[1]))
        self.kind = kind
        self.v_fast = max(v_fast, v_land)
        self.v_land = v_land
        self.acc = acc
        self.yaw = yaw
        h = max(height_m - alt2, 0.0)
        # fast phase (accelerate to v_fast, cruise, decelerate to v_land at alt2)
        self.t1 = self.v_fast / acc
        d_acc = 0.5 * self.v_fast * self.t1
        t_dec = (self.v_fast - v_land) / acc
        d_dec = (self.v_fast + v_land) * 0.5 * t_dec
        if h <= d_acc + d_dec:  # short: go straight for land speed
            self.fast = False
            self.t_la = v_land / acc
        else:
            self.fast = True
            self.t_cruise = (h - d_acc - d_dec) / self.v_fast
            self.t_dec = t_dec
        self.end = None

    def vz(self, tau: float) -> tuple[float, float]:
        """(down velocity, down acceleration) at time tau since start."""
        a = self.acc
        if tau <= 0:
            return 0.0, 0.0
        if not self.fast:
            if tau < self.t_la:
                return a * tau, a
            return self.v_land, 0.0
        if tau < self.t1:
            return a * tau, a
        tau -= self.t1
        if tau < self.t_cruise:
            return self.v_fast, 0.0
        tau -= self.t_cruise
        if tau < self.t_dec:
            return self.v_fast - a * tau, -a
        return self.v_land, 0.0

    def sample(self, t: float):
        v, a = self.vz(t - self.t0)
        return (self.xy[0], self.xy[1], NAN), (0.0, 0.0, v), (0.0, 0.0, a), self.yaw, 0.0

    def done(self, t: float) -> bool:
        return False


class VelocityHold:
    """Offboard-style direct setpoint: position and/or velocity components, yaw, yaw rate."""

    kind = "position"

    def __init__(self, pos, vel, yaw: float, yaw_rate: float, kind: str = "position"):
        self.pos = tuple(float(v) for v in pos)
        self.vel = tuple(float(v) for v in vel)
        self.yaw = float(yaw)
        self.yaw_rate = 0.0 if yaw_rate != yaw_rate else float(yaw_rate)
        self.kind = kind
        self.end = self.pos

    def sample(self, t: float):
        return self.pos, self.vel, _ZERO3, self.yaw, self.yaw_rate

    def done(self, t: float) -> bool:
        return True
