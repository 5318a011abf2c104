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

from hexcore.jit import njit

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
        # C-contiguous float64: one compiled signature, the one warmed up at start
        p_t = np.ascontiguousarray(pos_N_m, dtype=np.float64)
        v_t = np.ascontiguousarray(vel_N_m_s, dtype=np.float64)
        if not all(map(math.isfinite, p_t.tolist() + v_t.tolist())):
            if not self.started:
                raise ValueError("reference shaper needs a finite first target")
            p_t, v_t = self.pos_N_m.copy(), np.zeros(3)
        if not self.started:
            self.reset(p_t, v_t)
            return self.pos_N_m.copy(), self.vel_N_m_s.copy()
        lim = self.lim
        _shaper_tick(self.pos_N_m, self.vel_N_m_s, self.acc_N_m_s2, self._a_tgt,
                     self._v_tgt_prev, p_t, v_t, float(dt_s), lim.acc_h_max_m_s2,
                     lim.acc_v_max_m_s2, lim.acc_up_max_m_s2, lim.jerk_max_m_s3,
                     lim.omega_rad_s, lim.ff_tau_s)
        return self.pos_N_m.copy(), self.vel_N_m_s.copy()


@njit
def _shaper_tick(pos, vel, acc, a_tgt, v_prev, p_t, v_t, dt, acc_h_max, acc_v_max, acc_up_max,
                 jerk_max, w, ff_tau_s):
    """One tick of :meth:`ReferenceShaper.step`, compiled; the state arrays (position,
    velocity, acceleration, the target's low-passed acceleration and last velocity) are
    updated in place."""
    # advance the shaped state to this tick with the acceleration chosen last tick, then
    # choose the next one from this tick's errors
    for i in range(3):
        pos[i] = pos[i] + vel[i] * dt + 0.5 * acc[i] * dt * dt
        vel[i] = vel[i] + acc[i] * dt
    # the target's own acceleration (feed-forward), differentiated and low-passed
    ar0 = (v_t[0] - v_prev[0]) / dt
    ar1 = (v_t[1] - v_prev[1]) / dt
    ar2 = (v_t[2] - v_prev[2]) / dt
    for i in range(3):
        v_prev[i] = v_t[i]
    if math.isfinite(ar0) and math.isfinite(ar1) and math.isfinite(ar2):
        kf = dt / (dt + ff_tau_s)
        a_tgt[0] += kf * (ar0 - a_tgt[0])
        a_tgt[1] += kf * (ar1 - a_tgt[1])
        a_tgt[2] += kf * (ar2 - a_tgt[2])
    # velocity first: the shaped velocity follows the target's (feed-forward plus a
    # critically damped velocity loop); the position gap closes at a bounded speed
    # (CATCH_UP_*), so a reference that fell behind a steep target never races past it
    # when the target stops (a braking-curve catch-up overshot a climb's stop by 6 m)
    e0, e1, e2 = p_t[0] - pos[0], p_t[1] - pos[1], p_t[2] - pos[2]
    d = math.hypot(e0, e1)
    vc0 = vc1 = 0.0
    if d > 1e-12:
        sc = min(0.5 * w * d, CATCH_UP_H_M_S) / d
        vc0, vc1 = e0 * sc, e1 * sc
    a0 = a_tgt[0] + 2.0 * w * (v_t[0] + vc0 - vel[0])
    a1 = a_tgt[1] + 2.0 * w * (v_t[1] + vc1 - vel[1])
    vz = 0.5 * w * e2
    if vz > CATCH_UP_V_M_S:
        vz = CATCH_UP_V_M_S
    elif vz < -CATCH_UP_V_M_S:
        vz = -CATCH_UP_V_M_S
    a2 = a_tgt[2] + 2.0 * w * (v_t[2] + vz - vel[2])
    # bound: horizontal norm; vertical down (less thrust: more tilt for the same horizontal
    # acceleration) tighter than up
    h = math.hypot(a0, a1)
    if h > acc_h_max:
        a0 *= acc_h_max / h
        a1 *= acc_h_max / h
    a2 = min(max(a2, -acc_up_max), acc_v_max)
    # jerk: the acceleration moves at most jerk_max * dt per tick
    d0, d1, d2 = a0 - acc[0], a1 - acc[1], a2 - acc[2]
    nd = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    step_max = jerk_max * dt
    if nd > step_max:
        f = step_max / nd
        a0, a1, a2 = acc[0] + d0 * f, acc[1] + d1 * f, acc[2] + d2 * f
    acc[0], acc[1], acc[2] = a0, a1, a2
