"""Reference shaping after a failure: the autopilot's path target made flyable on fewer motors.

The autopilot plans its setpoints for a healthy vehicle: PX4's hold brakes at ``MPC_ACC_HOR``
(3 m/s², 17° of tilt), a landing starts its descent at ``MPC_ACC_DOWN_MAX`` while the brake is
still running, a new mission item or a reposition accelerates at 3 m/s². On five motors each
of those is a step the feedback must absorb, and the thrust vector tilts past 20° (``make run``
reached 19.7–22.6° at orbit → hold → land). :class:`ReferenceShaper` runs the path target
through a second-order tracking filter whose acceleration is bounded (``acc_h_max_m_s2``
horizontally, ``acc_v_max_m_s2`` down and ``acc_up_max_m_s2`` up) and whose acceleration changes at most at
``jerk_max_m_s3`` — the jerk-limited trajectory PX4 itself puts between a mode switch and its
controllers. A target that is already gentle (an orbit's 0.9 m/s² centripetal acceleration)
passes unchanged apart from the tracking lag the feed-forward removes; a steep one is followed
at the bound and caught up afterwards.

Only the *reference* is limited: the feedback on the shaped reference keeps the full
acceleration and tilt authority of the controller (35° cap), so wind and gusts are fought as
before — a hard tilt cap on the whole command cost wind rejection in a campaign.

Pure maths: the tick as an argument, no I/O, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ReferenceShaper", "ShaperLimits", "CATCH_UP_H_M_S", "CATCH_UP_V_M_S"]

#: Largest speed (m/s) at which the shaped reference closes a position gap to the target,
#: horizontally and vertically, on top of the target's own velocity.
CATCH_UP_H_M_S = 1.0
CATCH_UP_V_M_S = 0.5


@dataclass(frozen=True)
class ShaperLimits:
    acc_h_max_m_s2: float = 1.0  # horizontal acceleration of the shaped reference
    acc_v_max_m_s2: float = 1.5  # downward acceleration of the shaped reference
    acc_up_max_m_s2: float = 3.0  # upward acceleration (more thrust, less tilt)
    jerk_max_m_s3: float = 4.0  # change of the shaped acceleration (vector norm)
    omega_rad_s: float = 1.6  # tracking bandwidth (critically damped)
    ff_tau_s: float = 0.1  # low-pass of the target's differentiated velocity


class ReferenceShaper:
    """State: shaped position, velocity and acceleration (NED). ``step`` once per tick."""

    def __init__(self, limits: ShaperLimits | None = None):
        self.lim = limits or ShaperLimits()
        self.pos_N_m: np.ndarray | None = None
        self.vel_N_m_s = np.zeros(3)
        self.acc_N_m_s2 = np.zeros(3)
        self._a_tgt = np.zeros(3)
        self._v_tgt_prev: np.ndarray | None = None

    @property
    def started(self) -> bool:
        return self.pos_N_m is not None

    def reset(self, pos_N_m, vel_N_m_s) -> None:
        """Start on the target (bumpless): no acceleration yet."""
        self.pos_N_m = np.array(pos_N_m, float)
        self.vel_N_m_s = np.array(vel_N_m_s, float)
        self.acc_N_m_s2 = np.zeros(3)
        self._a_tgt = np.zeros(3)
        self._v_tgt_prev = np.array(vel_N_m_s, float)

    def step(self, pos_N_m, vel_N_m_s, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance one tick towards the target (position, velocity); returns the shaped
        (position, velocity). Non-finite targets restart nothing: the last target stands."""
        p_t = np.asarray(pos_N_m, float)
        v_t = np.asarray(vel_N_m_s, float)
        if not (np.all(np.isfinite(p_t)) and np.all(np.isfinite(v_t))):
            if not self.started:
                raise ValueError("reference shaper needs a finite first target")
            p_t, v_t = self.pos_N_m.copy(), np.zeros(3)
        if not self.started:
            self.reset(p_t, v_t)
            return self.pos_N_m.copy(), self.vel_N_m_s.copy()
        lim = self.lim
        dt = float(dt_s)
        # advance the shaped state to this tick with the acceleration chosen last tick, then
        # choose the next one from this tick's errors
        self.pos_N_m = self.pos_N_m + self.vel_N_m_s * dt + 0.5 * self.acc_N_m_s2 * dt * dt
        self.vel_N_m_s = self.vel_N_m_s + self.acc_N_m_s2 * dt
        # the target's own acceleration (feed-forward), differentiated and low-passed
        a_raw = (v_t - self._v_tgt_prev) / dt
        self._v_tgt_prev = v_t.copy()
        if np.all(np.isfinite(a_raw)):
            self._a_tgt += (dt / (dt + lim.ff_tau_s)) * (a_raw - self._a_tgt)
        # velocity first: the shaped velocity follows the target's (feed-forward plus a
        # critically damped velocity loop); the position gap closes at a bounded speed
        # (CATCH_UP_*), so a reference that fell behind a steep target never races past it
        # when the target stops (a braking-curve catch-up overshot a climb's stop by 6 m)
        w = lim.omega_rad_s
        e = p_t - self.pos_N_m
        a = np.empty(3)
        d = float(np.hypot(e[0], e[1]))
        vc = np.zeros(2)
        if d > 1e-12:
            vc = e[0:2] / d * min(0.5 * w * d, CATCH_UP_H_M_S)
        a[0:2] = self._a_tgt[0:2] + 2.0 * w * (v_t[0:2] + vc - self.vel_N_m_s[0:2])
        vz = float(np.clip(0.5 * w * e[2], -CATCH_UP_V_M_S, CATCH_UP_V_M_S))
        a[2] = self._a_tgt[2] + 2.0 * w * (v_t[2] + vz - self.vel_N_m_s[2])
        # bound: horizontal norm; vertical down (less thrust: more tilt for the same
        # horizontal acceleration) tighter than up
        h = math.hypot(a[0], a[1])
        if h > lim.acc_h_max_m_s2:
            a[0:2] *= lim.acc_h_max_m_s2 / h
        a[2] = min(max(a[2], -lim.acc_up_max_m_s2), lim.acc_v_max_m_s2)
        # jerk: the acceleration moves at most jerk_max * dt per tick
        da = a - self.acc_N_m_s2
        n = float(np.linalg.norm(da))
        step_max = lim.jerk_max_m_s3 * dt
        if n > step_max:
            a = self.acc_N_m_s2 + da * (step_max / n)
        self.acc_N_m_s2 = a
        return self.pos_N_m.copy(), self.vel_N_m_s.copy()
