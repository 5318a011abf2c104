"""Flying on in a steady spin after a lost rotor (seed 001 §3.2's double loop).

Selected by :func:`companion.control.strategies.plan` when the core classifies the failure set
``spin`` (:mod:`hexcore.spin`: a spinning hover exists inside the motor range, none level).

* **Inner loop** (fast): :class:`hexcore.spin.SpinRegulator`, a full-state LQR about the core's
  spinning equilibrium in body axes — body rates, the reduced attitude (the body axis that should
  point down), the velocity along it and the height error, and the rotors' lagged speeds (the
  detector's motor model predicts them from the commands: no rpm telemetry needed). It regulates
  roll and pitch (the spin axis) and altitude and leaves yaw spinning, which is seed 001's inner
  loop on (φ, θ, z) with the failed rotor's constraint built into the equilibrium; we regulate
  the reduced attitude instead of Euler angles because at a yaw rate of 12 rad/s Euler roll and
  pitch of a tilted spinning body oscillate at the spin rate and are no set point.
* **Outer loop** (slow): position PID in the world frame (NED) → desired horizontal
  acceleration → the desired direction of the *mean* thrust, ``n_des ∝ g e_D − a``; the inner
  loop is fed the world's ``n_des`` seen in body axes in place of the true down axis, so it
  turns the spin axis (and with it the mean thrust) towards ``n_des`` — seed 001's "outer loop
  modifies the desired attitude". The velocity the inner loop sees is only its component along
  ``n_des`` (climb rate); the horizontal velocity is the outer loop's.

Pure maths: no I/O, no clock.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from hexcore.airframe import Airframe
from hexcore.spin import SpinRegulator, SpinSolution
from hexcore.wire.motor_command import rpm_to_command

from .controller import ControlInput, ControlOutput, Strategy

__all__ = ["SpinController", "SPIN_REGULATOR", "warm_spin"]

#: The inner loop's Bryson weights (:class:`hexcore.spin.SpinRegulator` arguments).
SPIN_REGULATOR = {"max_rate_rad_s": 0.5, "max_tilt_rad": 0.1, "max_rpm": 1600.0,
                  "max_dz_m": 1.0}


@lru_cache(maxsize=32)
def _regulator(af: Airframe, failed: tuple[int, ...], reg: tuple) -> SpinRegulator:
    """The regulator about the core's (cached) spin of ``failed``."""
    from .strategies import spin_solution

    return SpinRegulator(af, spin_solution(af, failed), **dict(reg))


def warm_spin(af: Airframe, failed: tuple[int, ...], tick_s: float = 0.004) -> None:
    """Build (cached) and step once the spin controller of ``failed`` now: its regulator's
    linearisation and Riccati solves took 13 ms in the confirming tick, in real time 6 ticks
    at 2x speed without an answer while the spin was being caught (companion.loop warms
    every single failure whose class is ``spin`` at start-up)."""
    from .strategies import plan

    c = SpinController(af, plan(af, tuple(failed)), tick_s)
    z = np.zeros(3)
    c.step(ControlInput(pos_N_m=z.copy(), vel_N_m_s=z.copy(), R_NB=np.eye(3),
                        omega_B_rad_s=np.asarray(c.reg.om0, float).copy(), pos_ref_N_m=z.copy(),
                        vel_ref_N_m_s=z.copy()))


class SpinController:
    """Spinning-hover controller for one failure set (a :class:`Strategy` named ``spin``)."""

    def __init__(self, af: Airframe, strategy: Strategy, tick_s: float = 0.004,
                 solution: SpinSolution | None = None, regulator: dict | None = None):
        self.af = af
        self.s = strategy
        self.tick_s = tick_s
        # Bryson's rule on the deviations (chosen by a grid over the capture of all four
        # single failures, docs/seed001.md): rates weighted hardest (0.5 rad/s), the spin axis
        # and height loosely (0.1 rad, 1 m), rotor speed steps of 1600 rpm
        reg = dict(SPIN_REGULATOR)
        reg.update(regulator or {})
        # a regulator is its gains, no state: one per (airframe, set, weights), from the
        # core's cached spin; a solution passed in gets its own
        self.reg = (_regulator(af, tuple(sorted(strategy.failed)), tuple(sorted(reg.items())))
                    if solution is None else SpinRegulator(af, solution, **reg))
        self.sol = self.reg.sol
        self.g = af.gravity_m_s2
        self.n = af.n_rotors
        self.running = np.ones(self.n, bool)
        for m in strategy.failed:
            self.running[m - 1] = False
        # outer loop (world frame): a = kp e + kd ė + ki ∫e, horizontal only (height is the
        # inner loop's), its bandwidth well below the inner loop's slowest pole (≈ 1 rad/s)
        self.kp, self.kd, self.ki = 0.8, 1.6, 0.3
        self.max_acc_h = 3.0  # m/s² (17° of mean-thrust tilt)
        self._started = False
        self.int_N = np.zeros(2)
        self.int_max = 20.0  # m s
        self.max_climb_m_s = 1.0
        self.kz = 1.0  # height error → climb-rate reference (1/s)
        self.ref_offset_N = np.zeros(3)  # the loop's bumpless-transfer hooks (unused here)
        self.B4 = None
        self.full_velocity = False
        self.max_r_err = math.inf

    def step(self, x: ControlInput) -> ControlOutput:
        R = np.asarray(x.R_NB, float)
        p = np.asarray(x.pos_N_m, float)
        v = np.asarray(x.vel_N_m_s, float)
        pr = np.asarray(x.pos_ref_N_m, float)
        vr = np.asarray(x.vel_ref_N_m_s, float)
        if not np.all(np.isfinite(pr)):
            pr = p.copy()
        if not np.all(np.isfinite(vr)):
            vr = np.zeros(3)
        e = pr - p
        ev = vr - v
        if not self._started:
            # bumpless: start the integral at the horizontal thrust the vehicle was flying
            # with (in wind, what held it against the drag), a_h = −g R[0:2, 2] / R[2, 2]
            self._started = True
            if R[2, 2] > 0.5 and self.ki > 0:
                self.int_N = np.clip(-self.g * R[0:2, 2] / R[2, 2] / self.ki,
                                     -self.int_max, self.int_max)
        self.int_N = np.clip(self.int_N + e[0:2] * self.tick_s, -self.int_max, self.int_max)
        a = self.kp * e[0:2] + self.kd * ev[0:2] + self.ki * self.int_N
        h = math.hypot(a[0], a[1])
        if h > self.max_acc_h:
            a *= self.max_acc_h / h
        n_des = np.array([-a[0], -a[1], self.g])
        n_des /= np.linalg.norm(n_des)
        d_B = R.T @ n_des  # where the body should see "down"
        # height: the inner loop's dz state, its error capped so the climb it asks for is
        # bounded (the descent after the hover follows the moving reference)
        dz = float(np.clip(p[2] - pr[2], -self.max_climb_m_s / self.kz,
                           self.max_climb_m_s / self.kz))
        if self.full_velocity:
            v_B = R.T @ (v - vr)
        else:
            v_along = float(n_des @ (v - np.array([0.0, 0.0, vr[2]])))
            v_B = np.asarray(self.sol.vel_B_m_s, float) + v_along * d_B
        w_pred = None if x.omega_pred_rpm is None else np.asarray(x.omega_pred_rpm, float)
        om = np.asarray(x.omega_B_rad_s, float).copy()
        # the spin-up: far below the spin rate the linear model (gyroscopic pitch, rotor-drag
        # yaw damping at r0) does not hold; a bounded yaw-rate error keeps the regulator from
        # trading roll/pitch for yaw while the spin builds up (the yaw torque is there anyway)
        r0 = float(self.reg.om0[2])
        om[2] = r0 + float(np.clip(om[2] - r0, -self.max_r_err, self.max_r_err))
        xs = self.reg.state(om, d_B, v_B, dz, w_pred)
        w = self.reg.command(xs)
        lo, hi = self.af.motor.omega_min_rpm, self.af.motor.omega_max_rpm
        # below idle an ESC can only stop a motor: the capture of the spin wants motor
        # opposite the failed one near 0 for a few tenths of a second
        stop = ~self.running | (w < 0.5 * lo)
        w = np.where(stop, 0.0, np.clip(w, lo, hi))
        cmd = rpm_to_command(w, lo, hi, stopped=stop)
        u = w * w
        kf = self.af.kf_N_per_rpm2
        thrust = float(np.sum(kf * u))
        sat = float(np.sum(self.running & ((w <= lo + 1e-6) | (w >= hi - 1e-6))))
        tilt_err = float(math.acos(max(-1.0, min(1.0, float(d_B @ self.reg.d0)))))
        req = np.array([0.0, 0.0, 0.0, thrust])
        return ControlOutput(command=cmd, u_rpm2=u, wrench_req=req, wrench_ach=req.copy(),
                             saturation=sat / max(int(self.running.sum()), 1),
                             tilt_err_rad=tilt_err, info={"a_N": np.array([a[0], a[1], 0.0])})
