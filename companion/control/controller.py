"""Reconfigured flight control on the remaining motors: position loop, reduced attitude, allocation.

One cascade serves every strategy; a :class:`Strategy` says which motors it may use, which it
stops on purpose, the preferred operating point and how yaw is treated:

* translational loop (NED, independent of heading): LQR on a per-axis double integrator with an
  integrator state (Bryson's rule), following the autopilot's path target (position plus its
  velocity feed-forward) → desired acceleration → desired thrust vector ``f_N = m (a − g e_3)``;
* reduced attitude: the thrust direction ``z_B,des = −f_N/|f_N|`` and the tilt error in body axes
  ``e_B = e_3 × R_NBᵀ z_B,des`` (heading plays no part, so a turning airframe is fine); per-axis
  LQR on (angle, rate, lagged angular acceleration) with the motor lag in the model; the
  lag state comes from the motor model's predicted rotor speeds; the body x/y moment is turned
  ahead by ``−r τ`` so it acts in the intended direction when it arrives on a spinning airframe;
  gyroscopic ``ω × Jω`` feed-forward;
* yaw: ``held`` — heading PD on the path's yaw; ``relaxed`` — keep the operating point's yaw
  moment (the core's max-margin point) and brake only when the yaw rate exceeds ``yaw_rate_max``;
  ``none`` — yaw is not asked for (it follows from the other rows);
* allocation: :class:`hexcore.allocation.Allocator` on the effectiveness with failed and
  stopped motors removed and partially failed motors' columns scaled — bounded by the real
  motor range [ω_min, ω_max], priorities roll/pitch → thrust → yaw.

Gains are computed once per reconfiguration (never per tick). Pure maths: no I/O, no clock.
The tick itself is one compiled call, ``cascade_kernel.cascade_tick``: this class holds the
gains, the allocator and the state arrays the kernel updates in place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from hexcore.airframe import Airframe
from hexcore.allocation import Allocator
from hexcore.effectiveness import hover_effectiveness, hover_u_rpm2
from hexcore.gains import bryson, lqr
from hexcore.wire.motor_command import rpm_to_command

from . import cascade_kernel as ck
from .cascade_kernel import TICK_BAD_WRENCH, TICK_CUTOFF, YAW_CODES, YAW_NONE, cascade_tick

__all__ = ["Strategy", "ControlInput", "ControlOutput", "CascadeController", "attitude_gains",
           "position_gains", "allocated_commands"]


@dataclass
class Strategy:
    """How to fly a failure set. Motor numbers are 1-based."""

    name: str  # e.g. "yaw-relaxed", "yaw-held-type1", "descent", "paper", "nominal"
    failure_class: str  # full | yaw-relaxed | boundary | uncontrollable | nominal
    failed: tuple[int, ...] = ()
    stopped: tuple[int, ...] = ()  # deliberately stopped (MOTOR_STOP), e.g. seed 000 Type I
    effectiveness: np.ndarray | None = None  # (n,) remaining effectiveness of every motor
    u_pref_rpm2: np.ndarray | None = None  # operating point (all motors; failed/stopped 0)
    yaw_mode: str = "relaxed"  # held | relaxed | none
    yaw_rate_max_rad_s: float = 4.0
    descend: bool = False  # boundary/uncontrollable: controlled descent, no position hold
    descent_speed_m_s: float = 1.0
    allow_stop: bool = False  # motors may be stopped (0 rpm) as well as run in [idle, max]
    cutoff_tilt_rad: float = math.radians(75.0)  # descent: stop the motors beyond this tilt
    note: str = ""


@dataclass
class ControlInput:
    pos_N_m: np.ndarray
    vel_N_m_s: np.ndarray
    R_NB: np.ndarray
    omega_B_rad_s: np.ndarray
    pos_ref_N_m: np.ndarray
    vel_ref_N_m_s: np.ndarray
    yaw_ref_rad: float = float("nan")
    omega_pred_rpm: np.ndarray | None = None  # motor model's predicted speeds now


@dataclass
class ControlOutput:
    command: np.ndarray  # normalised per motor, MOTOR_STOP for failed/stopped
    u_rpm2: np.ndarray
    wrench_req: np.ndarray
    wrench_ach: np.ndarray
    saturation: float  # fraction of usable motors on a limit
    tilt_err_rad: float
    info: dict = field(default_factory=dict)


def allocated_commands(af: Airframe, alloc: Allocator, res) -> tuple[np.ndarray, float]:
    """A plug-in controller's allocation (:class:`hexcore.allocation.AllocationResult`) as
    normalised motor commands (motors the allocator does not run: ``MOTOR_STOP``) and the
    fraction of running motors on a limit."""
    w = np.sqrt(np.maximum(res.u_rpm2, 0.0))
    run = alloc.running
    cmd = rpm_to_command(w, af.motor.omega_min_rpm, af.motor.omega_max_rpm, stopped=~run)
    n_run = max(int(run.sum()), 1)
    return cmd, float(np.sum(res.saturated_low | res.saturated_high)) / n_run


def attitude_gains(tau_s: float, max_angle_rad=0.08, max_rate_rad_s=0.8,
                   max_acc_rad_s2=25.0, max_cmd_rad_s2=40.0) -> np.ndarray:
    """LQR (Bryson's rule) gain [k_angle, k_rate, k_acc] for ë = a, ȧ = (a_cmd − a)/τ."""
    return _attitude_gains(float(tau_s), float(max_angle_rad), float(max_rate_rad_s),
                           float(max_acc_rad_s2), float(max_cmd_rad_s2)).copy()


@lru_cache(maxsize=64)
def _attitude_gains(tau_s, max_angle_rad, max_rate_rad_s, max_acc_rad_s2, max_cmd_rad_s2):
    # cached: a reconfiguration happens inside the tick that isolates a failure, where three
    # Riccati solves (~5 ms) would delay the first override command by a tick or more
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / tau_s]])
    B = np.array([[0.0], [0.0], [1.0 / tau_s]])
    Q, R = bryson([max_angle_rad, max_rate_rad_s, max_acc_rad_s2], [max_cmd_rad_s2])
    return lqr(A, B, Q, R).K[0]


def position_gains(max_int_m_s=0.5, max_pos_m=0.15, max_vel_m_s=0.6,
                   max_acc_m_s2=4.0) -> np.ndarray:
    """LQR (Bryson's rule) gain [k_int, k_pos, k_vel] for a double integrator with integral."""
    return _position_gains(float(max_int_m_s), float(max_pos_m), float(max_vel_m_s),
                           float(max_acc_m_s2)).copy()


@lru_cache(maxsize=64)
def _position_gains(max_int_m_s, max_pos_m, max_vel_m_s, max_acc_m_s2):
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    B = np.array([[0.0], [0.0], [1.0]])
    Q, R = bryson([max_int_m_s, max_pos_m, max_vel_m_s], [max_acc_m_s2])
    return lqr(A, B, Q, R).K[0]


def _param(i: int) -> property:
    def get(self) -> float:
        return float(self._par[i])

    def put(self, value: float) -> None:
        self._par[i] = value

    return property(get, put)


def _state(name: str) -> property:
    def get(self) -> np.ndarray:
        return getattr(self, name)

    def put(self, value) -> None:
        setattr(self, name, _c(value))

    return property(get, put)


class CascadeController:
    """Position → thrust vector → reduced attitude → bounded allocation, for one Strategy."""

    # the kernel's scalars live in one array (``_par``, cascade_kernel.PAR_NAMES); these
    # attributes read and write it, so a changed gain or limit reaches the next tick
    m = _param(ck.P_MASS)
    g = _param(ck.P_G)
    Mz_pref = _param(ck.P_MZ_PREF)
    tau = _param(ck.P_TAU)
    tick_s = _param(ck.P_TICK)
    max_tilt_rad = _param(ck.P_MAX_TILT)
    max_acc_h = _param(ck.P_MAX_ACC_H)
    offset_tau_s = _param(ck.P_OFFSET_TAU)
    offset_along_tau_s = _param(ck.P_OFFSET_ALONG_TAU)
    ff_tau_s = _param(ck.P_FF_TAU)
    # the state arrays the kernel updates in place: C-contiguous float64 whatever is assigned
    # (one layout means one compiled signature, the one the companion warms up at start; a
    # second would be loaded inside the first override tick: 0.1 s)
    int_N = _state("_int_N")
    ref_offset_N = _state("_ref_offset_N")
    a_ff = _state("_a_ff")
    vref_prev = _state("_vref_prev")

    def __init__(self, af: Airframe, strategy: Strategy, tick_s: float = 0.004):
        self.af = af
        self.s = strategy
        self._par = np.zeros(len(ck.PAR_NAMES))
        # the strategy's part is read here, once, as the allocator is built from it here
        self._ipar = np.array([YAW_CODES.get(strategy.yaw_mode, YAW_NONE), strategy.descend,
                               strategy.allow_stop], dtype=np.int64)
        p = self._par
        p[ck.P_YAW_RATE_MAX] = strategy.yaw_rate_max_rad_s
        p[ck.P_DESCENT_SPEED] = strategy.descent_speed_m_s
        p[ck.P_COS_CUTOFF] = math.cos(strategy.cutoff_tilt_rad)
        p[ck.P_OMEGA_MIN] = af.motor.omega_min_rpm
        p[ck.P_OMEGA_MAX] = af.motor.omega_max_rpm
        self.tick_s = tick_s
        n = af.n_rotors
        self.n = n
        self.J = af.body.inertia_B_kg_m2
        self.Jinv = np.linalg.inv(self.J)
        self.m = af.mass_kg
        self.g = af.gravity_m_s2
        e = np.ones(n) if strategy.effectiveness is None else np.asarray(strategy.effectiveness,
                                                                           float)
        self.eff = e.copy()
        unusable = set(strategy.failed) | set(strategy.stopped)
        unusable |= {i + 1 for i in range(n) if e[i] <= 0.0}
        self.unusable = tuple(sorted(unusable))
        B = hover_effectiveness(af) * e[None, :]
        self.B = B
        B_alloc = B
        if strategy.yaw_mode == "none":
            # yaw is not asked for: leave its row out of the allocation (zeros), so that the
            # yaw the other rows imply never makes the request "unattainable"
            B_alloc = B.copy()
            B_alloc[2] = 0.0
        u_pref = strategy.u_pref_rpm2
        if u_pref is None:
            u_pref = np.full(n, hover_u_rpm2(af))
        self.u_pref = np.asarray(u_pref, float).copy()
        # an ESC runs a motor in [idle, top] or stops it; with allow_stop the allocator may use
        # [0, top] and speeds below half the idle become a stop (the rest idle)
        self.alloc = Allocator(af, failed=self.unusable, B=B_alloc, u_pref_rpm2=self.u_pref,
                               omega_min_rpm=0.0 if strategy.allow_stop else None)
        self.Mz_pref = float(B[2] @ np.where(self.alloc.running, self.u_pref, 0.0))
        self.tau = af.motor.time_constant_s
        self.k_att = attitude_gains(self.tau)
        self.k_yaw = np.array([4.0, 3.0])  # heading PD (rad/s² per rad, per rad/s)
        self.k_pos = position_gains(max_int_m_s=1.5, max_pos_m=0.5, max_vel_m_s=1.2,
                                    max_acc_m_s2=3.0)
        self.k_z = position_gains(max_int_m_s=0.3, max_pos_m=0.08, max_vel_m_s=0.4,
                                  max_acc_m_s2=5.0)
        self.int_N = np.zeros(3)
        self.max_tilt_rad = math.radians(35.0)
        self.max_acc_h = 3.0
        # bumpless transfer: the estimate's offset from the path when the override starts
        # (the autopilot was flying the path on its own estimate) fades out over offset_tau_s
        self.ref_offset_N = np.zeros(3)
        self.offset_tau_s = 1.5
        self.offset_along_tau_s = 6.0
        self.a_ff = np.zeros(3)
        self.ff_tau_s = 0.1
        self.vref_prev = np.full(3, np.nan)  # the last tick's velocity reference (NaN: none)
        self._out = np.empty(4)
        self._no_pred = np.zeros(n)

    def step(self, x: ControlInput) -> ControlOutput:
        """One tick, in one compiled call (:func:`~companion.control.cascade_kernel.cascade_tick`)."""
        al, n = self.alloc, self.n
        cmd, u, req, ach = np.empty(n), np.empty(n), np.empty(4), np.empty(4)
        a_N, out = np.empty(3), self._out
        pred = x.omega_pred_rpm
        has_pred = pred is not None
        pred = self._no_pred if pred is None else _c(pred)
        # the inputs as C-contiguous float64 arrays (a caller may pass a list or a view)
        code = cascade_tick(
            _c(x.pos_N_m), _c(x.vel_N_m_s), _c(x.R_NB), _c(x.omega_B_rad_s), _c(x.pos_ref_N_m),
            _c(x.vel_ref_N_m_s), float(x.yaw_ref_rad), pred, has_pred,
            self._int_N, self._ref_offset_N, self._a_ff, self._vref_prev,
            self._par, self._ipar, self.J, self.Jinv, self.B, al.running, self.k_att,
            self.k_yaw, self.k_pos, self.k_z, *al.kernel_args(), cmd, u, req, ach, a_N, out)
        if code == TICK_BAD_WRENCH:
            raise ValueError(f"wrench must be 4 finite numbers [Mx, My, Mz, T], got {req!r}")
        info = {"a_N": a_N}
        if code == TICK_CUTOFF:
            info["cutoff"] = True
        return ControlOutput(command=cmd, u_rpm2=u, wrench_req=req, wrench_ach=ach,
                             saturation=float(out[0]), tilt_err_rad=float(out[1]), info=info)


def _c(v) -> np.ndarray:
    return np.ascontiguousarray(v, dtype=np.float64)
