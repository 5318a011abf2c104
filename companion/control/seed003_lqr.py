"""Seed 003's LQR (Iriarte et al. 2021, Section III) as a companion controller.

Full state feedback on the 12-state reduced model linearised at level hover, with the squared
rotor speeds as inputs (eq. 49): ``u = u_op − K (x − x_op)``, ``x`` = NED position and
velocity, roll/pitch/yaw and body rates (:data:`hexcore.linearize.FULL_STATE_ORDER`), K from
:func:`hexcore.gains.seed003_lqr` with Bryson's weights of Table 6 (``cost_set``). The paper's
controller has no integrator and no allocator: each motor gets ``sqrt(u)`` clipped to its
range, nothing else.

Two ways to meet a failure (seed 003 Section IV-B and its "switching to a different control
law" remark):

* ``reconfigure=False`` — the paper's experiment: the gain designed for all rotors, unchanged;
  the failed rotor's command is simply not obeyed.
* ``reconfigure=True`` (default) — what the companion does when it isolates a failure and
  builds a new controller through ``CompanionLoop(controller_factory=...)``: the LQR recomputed
  for the remaining rotors about their own level-hover operating point, the failed (and
  stopped) ones commanded to stop.

Usable in process (``step`` on a :class:`ControlInput`) and as a companion plug-in:
``CompanionLoop(af, cfg, controller_factory=Seed003LqrController.factory("nominal"))``.
Gains are computed once, in the constructor (a reconfiguration), never per tick.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.airframe import Airframe
from hexcore.gains import seed003_lqr
from hexcore.messages import MOTOR_STOP
from hexcore.wire.motor_command import command_to_rpm, rpm_to_command

from .controller import ControlInput, ControlOutput, Strategy

__all__ = ["Seed003LqrController", "nominal_strategy"]


def nominal_strategy() -> Strategy:
    """The strategy of a vehicle with every rotor working (the controller's nominal mode)."""
    return Strategy(name="seed003-lqr", failure_class="nominal")


class Seed003LqrController:
    def __init__(self, af: Airframe, strategy: Strategy | None = None, tick_s: float = 0.004,
                 cost_set: str = "nominal", reconfigure: bool = True):
        self.af = af
        self.s = strategy or nominal_strategy()
        self.tick_s = float(tick_s)
        self.cost_set = cost_set
        out = tuple(sorted(set(self.s.failed) | set(self.s.stopped)))
        self.out = out
        design = seed003_lqr(af, cost_set, out if reconfigure else ())
        self.design = design
        self.K = design.K
        self.idx = np.array([m - 1 for m in design.remaining])
        self.u_op = design.u_op_rpm2
        self.lo, self.hi = af.motor.omega_min_rpm, af.motor.omega_max_rpm
        self.yaw0: float | None = None
        self._x = np.zeros(12)

    @classmethod
    def factory(cls, cost_set: str = "nominal", reconfigure: bool = True):
        """``(airframe, strategy, tick_s) -> controller`` for ``CompanionLoop``."""
        def make(af, strategy, tick_s):
            return cls(af, strategy, tick_s, cost_set=cost_set, reconfigure=reconfigure)
        return make

    def state_error(self, x: ControlInput) -> np.ndarray:
        """``x − x_op`` in the model's order (yaw error wrapped to (−π, π])."""
        R = np.asarray(x.R_NB)
        roll = math.atan2(R[2, 1], R[2, 2])
        pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
        yaw = math.atan2(R[1, 0], R[0, 0])
        ref = x.yaw_ref_rad
        if not math.isfinite(ref):
            if self.yaw0 is None:
                self.yaw0 = yaw
            ref = self.yaw0
        e = self._x
        e[0:3] = np.asarray(x.pos_N_m) - np.asarray(x.pos_ref_N_m)
        e[3:6] = np.asarray(x.vel_N_m_s) - np.asarray(x.vel_ref_N_m_s)
        e[6] = roll
        e[7] = pitch
        e[8] = math.atan2(math.sin(yaw - ref), math.cos(yaw - ref))
        e[9:12] = x.omega_B_rad_s
        return e

    def step(self, x: ControlInput) -> ControlOutput:
        e = self.state_error(x)
        du = -(self.K @ e)
        n = self.af.n_rotors
        u = np.zeros(n)
        u[self.idx] = self.u_op + du
        w = np.sqrt(np.clip(u, self.lo * self.lo, self.hi * self.hi))
        cmd = rpm_to_command(w, self.lo, self.hi)
        for m in self.out:
            cmd[m - 1] = MOTOR_STOP
        u_real = command_to_rpm(cmd, self.lo, self.hi) ** 2
        sat = float(np.mean(np.abs(u_real[self.idx] - u[self.idx]) > 1e-6 * self.hi ** 2))
        return ControlOutput(command=cmd, u_rpm2=u_real, wrench_req=np.zeros(4),
                             wrench_ach=np.zeros(4), saturation=sat,
                             tilt_err_rad=float(math.acos(max(-1.0, min(1.0, x.R_NB[2][2])))),
                             info={"du": du})
