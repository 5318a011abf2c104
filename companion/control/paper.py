"""Seed 000's own feedback (eq. 4.6) flown on the real loop, with real motor limits.

``u = u_op + δu``, ``δu = −K x`` with x = (ψ, θ, φ, ψ̇, θ̇, φ̇) measured from the attitude held at
the moment the strategy starts, ``u_op`` Theorem 3's operating point and K the pole-placement
gain of :func:`hexcore.gains.place_seed000` (poles −300 ×3, −150 ×3). The paper's actuators
have no limits; here every motor is clipped to its real range (stopped, or idle … top speed),
so the gain saturates — this mode exists to show that difference, not to fly well.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.airframe import Airframe
from hexcore.frames import dcm_to_quat, euler_from_quat
from hexcore.gains import place_seed000
from hexcore.messages import MOTOR_STOP
from hexcore.wire.motor_command import command_to_rpm, rpm_to_command

from .controller import ControlInput, ControlOutput, Strategy


class PaperController:
    def __init__(self, af: Airframe, strategy: Strategy, tick_s: float = 0.004):
        from hexcore.trim import theorem3

        self.af = af
        self.s = strategy
        failed = strategy.failed
        K, _F, _G, remaining = place_seed000(af, failed)
        self.K = K
        self.remaining = remaining
        t3 = theorem3(af, failed)
        if not t3.exists:
            from hexcore.effectiveness import hover_u_rpm2

            u_op = np.full(af.n_rotors, hover_u_rpm2(af))
            u_op[[m - 1 for m in failed]] = 0.0
        else:
            u_op = np.asarray(t3.u_rpm2, float)
        self.u_op = u_op
        self.psi0: float | None = None

    def step(self, x: ControlInput) -> ControlOutput:
        q = dcm_to_quat(x.R_NB)
        roll, pitch, yaw = euler_from_quat(q)
        if self.psi0 is None:
            self.psi0 = yaw
        p, qr, r = x.omega_B_rad_s
        sp, cp = math.sin(roll), math.cos(roll)
        ct = max(math.cos(pitch), 1e-3)
        tt = math.tan(pitch)
        phi_d = p + sp * tt * qr + cp * tt * r
        th_d = cp * qr - sp * r
        psi_d = (sp * qr + cp * r) / ct
        dpsi = math.atan2(math.sin(yaw - self.psi0), math.cos(yaw - self.psi0))
        xs = np.array([dpsi, pitch, roll, psi_d, th_d, phi_d])
        du = -self.K @ xs
        n = self.af.n_rotors
        u = np.zeros(n)
        idx = [m - 1 for m in self.remaining]
        u[idx] = self.u_op[idx] + du
        lo, hi = self.af.motor.omega_min_rpm, self.af.motor.omega_max_rpm
        w = np.sqrt(np.clip(u, 0.0, hi * hi))
        cmd = rpm_to_command(w, lo, hi, stopped=w < 0.5 * lo)
        for m in self.s.failed:
            cmd[m - 1] = MOTOR_STOP
        u_real = command_to_rpm(cmd, lo, hi) ** 2
        sat = float(np.mean(np.abs(u_real[idx] - u[idx]) > 1e-6 * hi * hi))
        return ControlOutput(command=cmd, u_rpm2=u_real, wrench_req=np.zeros(4),
                             wrench_ach=np.zeros(4), saturation=sat,
                             tilt_err_rad=float(math.hypot(roll, pitch)), info={"du": du})
