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
from hexcore.messages import MOTOR_STOP
from hexcore.wire.motor_command import rpm_to_command

__all__ = ["Strategy", "ControlInput", "ControlOutput", "CascadeController", "attitude_gains",
           "position_gains"]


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


class CascadeController:
    """Position → thrust vector → reduced attitude → bounded allocation, for one Strategy."""

    def __init__(self, af: Airframe, strategy: Strategy, tick_s: float = 0.004):
        self.af = af
        self.s = strategy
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
        self._vref_prev: np.ndarray | None = None

    # ------------------------------------------------------------------ pieces
    def _desired_accel(self, x: ControlInput) -> np.ndarray:
        dt = self.tick_s
        # along the path the offset only shifts the carrot: let it fade slowly; across the
        # path (and in height) it is path error: fade it at offset_tau_s
        off = self.ref_offset_N
        vr = np.asarray(x.vel_ref_N_m_s, float)
        sp = float(np.linalg.norm(vr))
        if sp > 0.5 and np.all(np.isfinite(vr)):
            t_hat = vr / sp
            along = float(off @ t_hat) * t_hat
            off = (along * math.exp(-dt / self.offset_along_tau_s)
                   + (off - along) * math.exp(-dt / self.offset_tau_s))
        else:
            off = off * math.exp(-dt / self.offset_tau_s)
        self.ref_offset_N = off
        ep = x.pos_ref_N_m + self.ref_offset_N - x.pos_N_m
        ev = x.vel_ref_N_m_s - x.vel_N_m_s
        if self.s.descend:
            ep[2] = 0.0
            ev[2] = self.s.descent_speed_m_s - x.vel_N_m_s[2]
        # acceleration feed-forward: the path's velocity setpoint differentiated (low-passed)
        if self._vref_prev is not None:
            a_raw = (x.vel_ref_N_m_s - self._vref_prev) / dt
            if np.all(np.isfinite(a_raw)) and np.linalg.norm(a_raw) < 2 * self.max_acc_h:
                self.a_ff += (dt / (dt + self.ff_tau_s)) * (a_raw - self.a_ff)
        self._vref_prev = np.array(x.vel_ref_N_m_s, float)
        self.int_N += ep * dt
        self.int_N = np.clip(self.int_N, -2.0, 2.0)
        a = np.empty(3)
        kh, kz = self.k_pos, self.k_z
        a[0:2] = kh[0] * self.int_N[0:2] + kh[1] * ep[0:2] + kh[2] * ev[0:2]
        a[2] = kz[0] * self.int_N[2] + kz[1] * ep[2] + kz[2] * ev[2]
        a += self.a_ff
        if self.s.descend:
            a[2] = kz[2] * ev[2]
        h = math.hypot(a[0], a[1])
        if h > self.max_acc_h:
            a[0:2] *= self.max_acc_h / h
        a[2] = float(np.clip(a[2], -0.8 * self.g, 0.6 * self.g))
        return a

    def step(self, x: ControlInput) -> ControlOutput:
        a_N = self._desired_accel(x)
        f_N = self.m * (a_N - np.array([0.0, 0.0, self.g]))  # thrust force wanted, NED
        # limit the tilt of the requested thrust direction
        fz = -f_N[2]
        fh = math.hypot(f_N[0], f_N[1])
        max_h = fz * math.tan(self.max_tilt_rad)
        if fh > max_h > 0:
            f_N[0:2] *= max_h / fh
        z_des = -f_N / np.linalg.norm(f_N)
        R = x.R_NB
        z_B = R[:, 2]
        T = max(float(-f_N @ z_B), 0.3 * self.m * self.g)
        zd_B = R.T @ z_des
        e_B = np.array([-zd_B[1], zd_B[0], 0.0])  # e3 × zd_B
        s = math.sqrt(e_B[0] ** 2 + e_B[1] ** 2)
        if s > 1e-9:  # rotation angle, not its sine (large errors after a failure)
            ang = math.atan2(s, zd_B[2])
            e_B *= ang / s
        om = x.omega_B_rad_s
        # lagged angular acceleration the motors are producing now (from predicted speeds)
        if x.omega_pred_rpm is not None:
            u_now = np.asarray(x.omega_pred_rpm, float) ** 2
            M_now = self.B[0:3] @ np.where(self.alloc.running, u_now, 0.0)
            a_now = self.Jinv @ (M_now - _cross(om, self.J @ om))
        else:
            a_now = np.zeros(3)
        k = self.k_att
        alpha = np.zeros(3)
        alpha[0:2] = k[0] * e_B[0:2] - k[1] * om[0:2] - k[2] * a_now[0:2]
        # turn the x/y command ahead of the spin by the motor lag
        r = om[2]
        phi = -r * (self.tau + 0.5 * self.tick_s)
        c, sn = math.cos(phi), math.sin(phi)
        alpha[0], alpha[1] = c * alpha[0] - sn * alpha[1], sn * alpha[0] + c * alpha[1]
        M = self.J @ alpha + _cross(om, self.J @ om)
        ym = self.s.yaw_mode
        if ym == "held" and math.isfinite(x.yaw_ref_rad):
            yaw = math.atan2(R[1, 0], R[0, 0])
            ey = math.atan2(math.sin(x.yaw_ref_rad - yaw), math.cos(x.yaw_ref_rad - yaw))
            M[2] = self.J[2, 2] * (self.k_yaw[0] * ey - self.k_yaw[1] * r)
        elif ym == "relaxed":
            rmax = self.s.yaw_rate_max_rad_s
            excess = r - math.copysign(rmax, r) if abs(r) > rmax else 0.0
            M[2] = self.Mz_pref - self.J[2, 2] * 5.0 * excess
        else:
            M[2] = 0.0
        if self.s.descend and z_B[2] < math.cos(self.s.cutoff_tilt_rad):
            # past the cut-off the thrust pushes sideways or down: stop the motors (touch
            # down slower than with thrust that accelerates the fall)
            n = self.n
            cmd = np.full(n, MOTOR_STOP)
            return ControlOutput(command=cmd, u_rpm2=np.zeros(n), wrench_req=np.zeros(4),
                                 wrench_ach=np.zeros(4), saturation=1.0,
                                 tilt_err_rad=float(math.acos(max(-1.0, min(1.0, z_B[2])))),
                                 info={"a_N": a_N, "cutoff": True})
        req = np.array([M[0], M[1], M[2], T])
        res = self.alloc.allocate(req)
        u = res.u_rpm2
        w = np.sqrt(np.maximum(u, 0.0))
        lo, hi = self.af.motor.omega_min_rpm, self.af.motor.omega_max_rpm
        run = self.alloc.running
        cmd = rpm_to_command(w, lo, hi, stopped=~run)
        if self.s.allow_stop:
            cmd = np.where(w < 0.5 * lo, MOTOR_STOP, cmd)
        n_run = max(int(run.sum()), 1)
        sat = float(np.sum(res.saturated_low | res.saturated_high)) / n_run
        return ControlOutput(command=cmd, u_rpm2=u, wrench_req=req, wrench_ach=self.B @ u,
                             saturation=sat, tilt_err_rad=float(math.hypot(e_B[0], e_B[1])),
                             info={"a_N": a_N})


def _cross(a, b) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])
