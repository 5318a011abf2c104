"""Follow-target (PX4's AUTO_FOLLOW_TARGET, MAVSDK's follow_me plugin): pure setpoint maths.

A ground station streams FOLLOW_TARGET (the target's position, and its velocity when it
knows it); the vehicle flies to ``FLW_TGT_DST`` metres from the target at ``FLW_TGT_FA``
degrees from the target's course (0 = in front, clockwise, 180 = behind, as PX4), at
``FLW_TGT_HT`` metres, facing the target. What PX4 does and what this is:

- **Target estimate.** PX4 runs an alpha-beta-gamma filter whose responsiveness is
  ``FLW_TGT_RS`` (0 = follows every measurement, 1 = very smooth). Here: a first-order
  filter on position with time constant ``2 s × FLW_TGT_RS`` (0.2 s at the default 0.1),
  predicted forward with the target velocity; the velocity is the reported one when
  FOLLOW_TARGET says it has one (est_capabilities bit 1), else a filtered difference of the
  positions (time constant at least 1 s: MAVSDK sends no velocity, only positions, and
  their arrival times jitter). Documented as hexftc's reading, not PX4's filter.
- **Follow angle.** The offset points along the target's course rotated by FLW_TGT_FA; the
  course is updated only while the target moves faster than 0.5 m/s (a standing target
  keeps the last one). When the mode starts, the angle is the vehicle's current bearing
  from the target, so nothing jumps, and the angle then turns toward its setting with a
  tangential speed of at most ``FLW_TGT_MAX_VEL`` (PX4's orbit-angle trajectory).
- **Altitude** (``FLW_TGT_ALT_M``): 0 = FLW_TGT_HT above home; 1 (2D + terrain) is the same
  here, the terrain being flat at home's altitude; 2 = FLW_TGT_HT above the target. As in
  PX4, the vehicle first reaches the follow altitude (within 3 m) and only then moves
  horizontally.
- **Smoothing.** PX4 passes the desired point through a second-order filter (1 Hz, damping
  0.707) with acceleration and jerk limits. Here: the same second-order tracker with the
  acceleration limited to 2 m/s² and the speed to the target's speed + FLW_TGT_MAX_VEL (and
  MPC_XY_VEL_MAX), so position, velocity and acceleration setpoints are continuous — which
  also matters for the companion, which follows these setpoints after a motor failure.
- **Target lost** (no FOLLOW_TARGET for ``TARGET_TIMEOUT_S``): the last estimate is frozen
  with zero velocity and the vehicle holds its follow point; a STATUSTEXT says so (PX4 keeps
  tracking the frozen estimate and does not leave the mode).

No I/O here: :class:`FollowTarget` is sampled with the simulation time like every other
trajectory of :mod:`sitl_plant.trajectory`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["TargetEstimate", "FollowTarget", "FollowConfig", "TARGET_TIMEOUT_S",
           "MIN_SPEED_FOR_COURSE_M_S", "ALT_ACCEPT_M", "ACC_MAX_M_S2", "OMEGA_N_RAD_S"]

NAN = float("nan")
#: a target not heard from for this long is "lost" (its estimate frozen, velocity zero)
TARGET_TIMEOUT_S = 3.0
#: time constant floor of the velocity estimated from position differences
VEL_FILTER_MIN_S = 1.0
#: the target's course is taken from its velocity only above this speed
MIN_SPEED_FOR_COURSE_M_S = 0.5
#: horizontal following starts once the vehicle is this close to the follow altitude (PX4)
ALT_ACCEPT_M = 3.0
#: limits of the setpoint smoother (PX4's follow trajectory: 2 m/s², 1 Hz second order)
ACC_MAX_M_S2 = 2.0
OMEGA_N_RAD_S = 2.0 * math.pi * 1.0
ZETA = 0.707
#: the yaw setpoint points at the target only when it is farther than this (PX4)
MIN_DIST_FOR_YAW_M = 1.0


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@dataclass(frozen=True)
class FollowConfig:
    """The FLW_TGT_* parameters, read once per sample."""

    height_m: float = 8.0        # FLW_TGT_HT
    distance_m: float = 8.0      # FLW_TGT_DST
    angle_deg: float = 180.0     # FLW_TGT_FA (0 front, clockwise, 180 behind)
    responsiveness: float = 0.1  # FLW_TGT_RS
    altitude_mode: int = 0       # FLW_TGT_ALT_M
    max_tangential_m_s: float = 5.0  # FLW_TGT_MAX_VEL
    xy_vel_max_m_s: float = 12.0     # MPC_XY_VEL_MAX

    @classmethod
    def from_params(cls, p) -> FollowConfig:
        return cls(p("FLW_TGT_HT"), p("FLW_TGT_DST"), p("FLW_TGT_FA"), p("FLW_TGT_RS"),
                   int(p("FLW_TGT_ALT_M")), p("FLW_TGT_MAX_VEL"), p("MPC_XY_VEL_MAX"))


class TargetEstimate:
    """The followed target in the local NED frame, filtered; fed by FOLLOW_TARGET."""

    def __init__(self):
        self.t_s = -math.inf          # time of the last measurement
        self.pos_N_m = None           # filtered position (tuple) or None before the first
        self.vel_N_m_s = (0.0, 0.0, 0.0)
        self._t_filt = -math.inf
        self.updates = 0

    def update(self, t_s: float, pos_N_m, vel_N_m_s=None, responsiveness: float = 0.1) -> None:
        """One FOLLOW_TARGET: position (NED, m) and, if the sender knows it, velocity."""
        p = tuple(float(v) for v in pos_N_m)
        if self.pos_N_m is None or t_s - self.t_s > TARGET_TIMEOUT_S:
            self.pos_N_m = p
            self.vel_N_m_s = (tuple(float(v) for v in vel_N_m_s) if vel_N_m_s is not None
                              else (0.0, 0.0, 0.0))
        else:
            dt = max(t_s - self._t_filt, 0.0)
            tau = 2.0 * max(float(responsiveness), 0.0)
            a = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
            if vel_N_m_s is not None:
                v = tuple(float(x) for x in vel_N_m_s)
            elif dt > 0.0:
                # differences of jittery fixes are noisy: at least a 1 s filter on them
                raw = tuple((pi - qi) / dt for pi, qi in zip(p, self._last_raw, strict=True))
                av = 1.0 - math.exp(-dt / max(tau, VEL_FILTER_MIN_S))
                v = tuple(vi + av * (ri - vi) for vi, ri in zip(self.vel_N_m_s, raw, strict=True))
            else:
                v = self.vel_N_m_s
            pred = tuple(qi + vi * dt for qi, vi in zip(self.pos_N_m, v, strict=True))
            self.pos_N_m = tuple(qi + a * (pi - qi) for qi, pi in zip(pred, p, strict=True))
            self.vel_N_m_s = v
        self._last_raw = p
        self.t_s = self._t_filt = t_s
        self.updates += 1

    def lost(self, t_s: float) -> bool:
        return self.pos_N_m is None or t_s - self.t_s > TARGET_TIMEOUT_S

    def at(self, t_s: float):
        """(position, velocity) predicted to ``t_s``; frozen with zero velocity once lost."""
        if self.pos_N_m is None:
            return None, (0.0, 0.0, 0.0)
        if self.lost(t_s):
            return self.pos_N_m, (0.0, 0.0, 0.0)
        dt = t_s - self.t_s
        return (tuple(p + v * dt for p, v in zip(self.pos_N_m, self.vel_N_m_s, strict=True)),
                self.vel_N_m_s)


class FollowTarget:
    """Trajectory of the follow mode: sample(t) -> (pos, vel, acc, yaw, yaw_rate).

    Unlike the other trajectories it is stateful (it integrates its smoother), so it must be
    sampled once per control tick with increasing times, which the autopilot does.
    """

    kind = "follow"

    def __init__(self, t0: float, pos_N_m, vel_N_m_s, yaw_rad: float, home_N_m,
                 target: TargetEstimate, config_fn):
        self.t = float(t0)
        self.sp_pos = [float(v) for v in pos_N_m]
        self.sp_vel = [float(v) if v == v else 0.0 for v in vel_N_m_s]
        self.sp_acc = [0.0, 0.0, 0.0]
        self.yaw = float(yaw_rad)
        self.home = tuple(float(v) for v in home_N_m)
        self.target = target
        self.config_fn = config_fn
        self.angle = None       # current bearing of the vehicle from the target (rad, NED)
        self.course = None      # target course (rad)
        self.end = tuple(self.sp_pos)
        self.was_lost = target.lost(t0)

    # the desired (unsmoothed) point
    def desired(self, t: float, cfg: FollowConfig, dt: float):
        tpos, tvel = self.target.at(t)
        if tpos is None:
            return None, (0.0, 0.0, 0.0)
        speed = math.hypot(tvel[0], tvel[1])
        if speed > MIN_SPEED_FOR_COURSE_M_S:
            self.course = math.atan2(tvel[1], tvel[0])
        if self.angle is None:  # start from where the vehicle is: no jump
            dn, de = self.sp_pos[0] - tpos[0], self.sp_pos[1] - tpos[1]
            self.angle = (math.atan2(de, dn) if math.hypot(dn, de) > 0.1 else
                          (self.course + math.pi if self.course is not None else self.yaw + math.pi))
        if self.course is not None:
            goal = self.course + math.radians(cfg.angle_deg)
            d = _wrap(goal - self.angle)
            step = cfg.max_tangential_m_s / max(cfg.distance_m, 1e-3) * dt
            self.angle += max(-step, min(step, d))
        z = (tpos[2] - cfg.height_m if cfg.altitude_mode == 2 else self.home[2] - cfg.height_m)
        pos = (tpos[0] + cfg.distance_m * math.cos(self.angle),
               tpos[1] + cfg.distance_m * math.sin(self.angle), z)
        return pos, tvel

    def sample(self, t: float):
        cfg = self.config_fn()
        dt = max(t - self.t, 0.0)
        self.t = t
        lost = self.target.lost(t)
        self.was_lost = lost
        pos_d, vel_d = self.desired(t, cfg, dt)
        if pos_d is None:  # never heard of a target: hold where the setpoint is
            pos_d, vel_d = tuple(self.sp_pos), (0.0, 0.0, 0.0)
        elif abs(pos_d[2] - self.sp_pos[2]) > ALT_ACCEPT_M:
            # reach the follow altitude first, then follow horizontally (PX4)
            pos_d = (self.sp_pos[0], self.sp_pos[1], pos_d[2])
            vel_d = (0.0, 0.0, 0.0)
        vmax = min(cfg.xy_vel_max_m_s, math.hypot(vel_d[0], vel_d[1]) + cfg.max_tangential_m_s)
        w, z = OMEGA_N_RAD_S, ZETA
        acc = [w * w * (pos_d[i] - self.sp_pos[i]) + 2 * z * w * (vel_d[i] - self.sp_vel[i])
               for i in range(3)]
        na = math.sqrt(sum(a * a for a in acc))
        if na > ACC_MAX_M_S2:
            acc = [a * ACC_MAX_M_S2 / na for a in acc]
        for i in range(3):
            self.sp_vel[i] += acc[i] * dt
        vh = math.hypot(self.sp_vel[0], self.sp_vel[1])
        if vh > vmax:
            self.sp_vel[0] *= vmax / vh
            self.sp_vel[1] *= vmax / vh
        for i in range(3):
            self.sp_pos[i] += self.sp_vel[i] * dt
        self.sp_acc = acc
        tpos, _ = self.target.at(t)
        yaw_rate = 0.0
        if tpos is not None:
            dn, de = tpos[0] - self.sp_pos[0], tpos[1] - self.sp_pos[1]
            if math.hypot(dn, de) > MIN_DIST_FOR_YAW_M:
                new = math.atan2(de, dn)
                if dt > 0 and self.yaw == self.yaw:
                    yaw_rate = _wrap(new - self.yaw) / dt
                self.yaw = new
        self.end = tuple(self.sp_pos)
        return tuple(self.sp_pos), tuple(self.sp_vel), tuple(self.sp_acc), self.yaw, \
            max(-1.0, min(1.0, yaw_rate))

    def done(self, t: float) -> bool:
        return False
