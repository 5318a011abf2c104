"""The nominal onboard controller: PX4-like cascade position → velocity → attitude → rate,
and a mixer built from the airframe with desaturation (hexcore's bounded allocator).

It has **no motor-failure handling**: it allocates over all motors as if they all worked.
Without the companion a dead motor ends in a crash; that is the baseline.

Loops (gains are :mod:`sitl_plant.params` values read live each tick):

- position P → velocity setpoint, plus the trajectory's velocity feed-forward, limited to
  ``MPC_XY_VEL_MAX`` horizontally and ``MPC_Z_VEL_MAX_UP/DN`` vertically;
- velocity PID → acceleration, plus the trajectory's acceleration feed-forward;
- acceleration → desired specific force ``f = a − g e_D``; vertical first, then tilt limited
  to ``MPC_TILTMAX_AIR`` within the thrust left; collective thrust ``T = m f·(−z_B)``;
- attitude: PX4's tilt-prioritised quaternion error (yaw weighted by ``MC_YAW_WEIGHT``) →
  body rate setpoint, plus yaw-rate feed-forward;
- rate PID (angular-acceleration gains, D on the filtered measured rate) → body torque
  ``I α + ω × I ω``;
- mixer: ``[Mx, My, Mz, T]`` → squared speeds by :class:`hexcore.allocation.Allocator`
  (roll/pitch before thrust before yaw, within [ω_min², ω_max²]) → normalised commands.

Pure maths: time step as an argument, no I/O, no clock.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.airframe import Airframe
from hexcore.allocation import Allocator
from hexcore.frames import dcm_to_quat

__all__ = ["Setpoint", "Estimate", "CascadeController"]

NAN = float("nan")


class Setpoint:
    """One tick's trajectory setpoint. NaN components are not controlled at that level."""

    __slots__ = ("pos", "vel", "acc", "yaw", "yaw_rate")

    def __init__(self, pos=(NAN, NAN, NAN), vel=(NAN, NAN, NAN), acc=(0.0, 0.0, 0.0),
                 yaw=NAN, yaw_rate=0.0):
        self.pos = tuple(float(v) for v in pos)
        self.vel = tuple(float(v) for v in vel)
        self.acc = tuple(float(v) for v in acc)
        self.yaw = float(yaw)
        self.yaw_rate = float(yaw_rate)


class Estimate:
    """The state the autopilot flies on (truth plus sensor-grade errors, see vehicle.py)."""

    __slots__ = ("pos", "vel", "q", "omega")

    def __init__(self, pos, vel, q, omega):
        self.pos = pos
        self.vel = vel
        self.q = q
        self.omega = omega

    @property
    def yaw(self) -> float:
        w, x, y, z = self.q
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _qmul(p, q):
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw)


def _qconj(q):
    return (q[0], -q[1], -q[2], -q[3])


def _qrot_inv(q, v):
    """R_NB(q)^T v."""
    w, x, y, z = q
    r00 = 1 - 2 * (y * y + z * z)
    r01 = 2 * (x * y - w * z)
    r02 = 2 * (x * z + w * y)
    r10 = 2 * (x * y + w * z)
    r11 = 1 - 2 * (x * x + z * z)
    r12 = 2 * (y * z - w * x)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    return (r00 * v[0] + r10 * v[1] + r20 * v[2],
            r01 * v[0] + r11 * v[1] + r21 * v[2],
            r02 * v[0] + r12 * v[1] + r22 * v[2])


class CascadeController:
    """Cascaded multirotor controller plus mixer for one airframe (all motors assumed OK)."""

    def __init__(self, af: Airframe, params):
        self.af = af
        self.params = params
        self.mass = af.body.mass_kg
        self.g = af.gravity_m_s2
        self.I = af.body.inertia_B_kg_m2.copy()
        self.allocator = Allocator(af)
        mo = af.motor
        self.w_min = mo.omega_min_rpm
        self.w_span = mo.omega_max_rpm - mo.omega_min_rpm
        self.T_max = 0.92 * af.max_thrust_N  # keep some headroom for attitude control
        self.T_min = 0.12 * af.weight_N
        self.n = af.n_rotors
        self.reset()

    def reset(self) -> None:
        """Zero the integrators and filters (on arming, mode switches, override release)."""
        self.vel_int = [0.0, 0.0, 0.0]
        self.rate_int = [0.0, 0.0, 0.0]
        self.prev_omega = None
        self.omega_dot = [0.0, 0.0, 0.0]
        self.prev_vel_err = None
        self.vel_err_dot = [0.0, 0.0, 0.0]
        self.last_wrench = np.zeros(4)
        self.last_thrust_N = 0.0
        self.saturated = False
        self.last_rate_sp = (0.0, 0.0, 0.0)
        self.last_q_sp = (1.0, 0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ loops
    def update(self, dt: float, est: Estimate, sp: Setpoint) -> np.ndarray:
        """One control step; returns the normalised motor commands (n,) in [0, 1]."""
        p = self.params
        # ---------------- position → velocity
        vsp = [0.0, 0.0, 0.0]
        kp = (p.get("MPC_XY_P"), p.get("MPC_XY_P"), p.get("MPC_Z_P"))
        for i in range(3):
            vff = sp.vel[i]
            v = 0.0 if vff != vff else vff
            ps = sp.pos[i]
            if ps == ps:
                v += kp[i] * (ps - est.pos[i])
            vsp[i] = v
        vmax = p.get("MPC_XY_VEL_MAX")
        vh = math.hypot(vsp[0], vsp[1])
        if vh > vmax:
            vsp[0] *= vmax / vh
            vsp[1] *= vmax / vh
        vsp[2] = min(max(vsp[2], -p.get("MPC_Z_VEL_MAX_UP")), p.get("MPC_Z_VEL_MAX_DN"))
        # ---------------- velocity → acceleration
        kvp = (p.get("MPC_XY_VEL_P_ACC"), p.get("MPC_XY_VEL_P_ACC"), p.get("MPC_Z_VEL_P_ACC"))
        kvi = (p.get("MPC_XY_VEL_I_ACC"), p.get("MPC_XY_VEL_I_ACC"), p.get("MPC_Z_VEL_I_ACC"))
        kvd = (p.get("MPC_XY_VEL_D_ACC"), p.get("MPC_XY_VEL_D_ACC"), p.get("MPC_Z_VEL_D_ACC"))
        err = [vsp[i] - est.vel[i] for i in range(3)]
        if self.prev_vel_err is None:
            self.prev_vel_err = err
        alpha_v = dt / (dt + 1.0 / (2.0 * math.pi * 5.0))
        acc = [0.0, 0.0, 0.0]
        for i in range(3):
            d = (err[i] - self.prev_vel_err[i]) / dt
            self.vel_err_dot[i] += alpha_v * (d - self.vel_err_dot[i])
            a = sp.acc[i]
            a = 0.0 if a != a else a
            acc[i] = a + kvp[i] * err[i] + self.vel_int[i] + kvd[i] * self.vel_err_dot[i]
        self.prev_vel_err = err
        # ---------------- acceleration → thrust vector (vertical first, then tilt)
        m = self.mass
        fx, fy, fz = acc[0], acc[1], acc[2] - self.g
        fz_max = -self.T_min / m  # least upward specific force
        fz_min = -self.T_max / m
        sat_z = False
        if fz > fz_max:
            fz = fz_max
            sat_z = True
        elif fz < fz_min:
            fz = fz_min
            sat_z = True
        tilt_max = math.radians(p.get("MPC_TILTMAX_AIR"))
        fh = math.hypot(fx, fy)
        fh_lim = min(-fz * math.tan(tilt_max), math.sqrt(max((self.T_max / m) ** 2 - fz * fz, 0.0)))
        sat_xy = False
        if fh > fh_lim:
            fx *= fh_lim / fh
            fy *= fh_lim / fh
            sat_xy = True
        # integrate velocity error unless the output saturated in that direction
        ih = 3.0
        for i in range(2):
            if not sat_xy:
                self.vel_int[i] = min(max(self.vel_int[i] + kvi[i] * err[i] * dt, -ih), ih)
        if not sat_z or (fz == fz_max and err[2] < 0) or (fz == fz_min and err[2] > 0):
            self.vel_int[2] = min(max(self.vel_int[2] + kvi[2] * err[2] * dt, -6.0), 6.0)
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        zd = (-fx / fn, -fy / fn, -fz / fn)  # desired body z (down) in NED
        # ---------------- desired attitude
        q = est.q
        yaw_sp = sp.yaw
        if yaw_sp != yaw_sp:
            yaw_sp = est.yaw
        xc = (math.cos(yaw_sp), math.sin(yaw_sp), 0.0)
        yd = (zd[1] * xc[2] - zd[2] * xc[1], zd[2] * xc[0] - zd[0] * xc[2], zd[0] * xc[1] - zd[1] * xc[0])
        yn = math.sqrt(yd[0] ** 2 + yd[1] ** 2 + yd[2] ** 2)
        if yn < 1e-6:  # thrust horizontal along the heading: pick any y
            yd = (0.0, 1.0, 0.0)
        else:
            yd = (yd[0] / yn, yd[1] / yn, yd[2] / yn)
        xd = (yd[1] * zd[2] - yd[2] * zd[1], yd[2] * zd[0] - yd[0] * zd[2], yd[0] * zd[1] - yd[1] * zd[0])
        Rd = np.array([[xd[0], yd[0], zd[0]], [xd[1], yd[1], zd[1]], [xd[2], yd[2], zd[2]]])
        qd = tuple(float(v) for v in dcm_to_quat(Rd))
        self.last_q_sp = qd
        # collective thrust: projection of the desired specific force on the current thrust axis
        w, x, y, z = q
        ez = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))  # body z in NED
        T = m * -(fx * ez[0] + fy * ez[1] + fz * ez[2])
        T = min(max(T, self.T_min), self.T_max)
        # ---------------- attitude error (PX4 style: tilt first, weighted yaw)
        yaw_w = p.get("MC_YAW_WEIGHT")
        c = ez[0] * zd[0] + ez[1] * zd[1] + ez[2] * zd[2]
        ax = (ez[1] * zd[2] - ez[2] * zd[1], ez[2] * zd[0] - ez[0] * zd[2], ez[0] * zd[1] - ez[1] * zd[0])
        if c > -0.999:
            qr = (1.0 + c, ax[0], ax[1], ax[2])
        else:  # opposite: rotate about the body x axis
            qr = (0.0, 1.0, 0.0, 0.0)
        nr = math.sqrt(sum(v * v for v in qr))
        qr = tuple(v / nr for v in qr)
        qd_red = _qmul(qr, q)
        qmix = _qmul(_qconj(qd_red), qd)
        if qmix[0] < 0:
            qmix = tuple(-v for v in qmix)
        ang = 2.0 * math.atan2(qmix[3], qmix[0])
        ang *= yaw_w
        qd_final = _qmul(qd_red, (math.cos(0.5 * ang), 0.0, 0.0, math.sin(0.5 * ang)))
        qe = _qmul(_qconj(q), qd_final)
        s = 2.0 if qe[0] >= 0 else -2.0
        kyaw = p.get("MC_YAW_P") / yaw_w if yaw_w > 1e-4 else 0.0
        rate_sp = [s * qe[1] * p.get("MC_ROLL_P"), s * qe[2] * p.get("MC_PITCH_P"), s * qe[3] * kyaw]
        yr = sp.yaw_rate
        if yr == yr and yr != 0.0:
            ff = _qrot_inv(q, (0.0, 0.0, yr))
            rate_sp[0] += ff[0]
            rate_sp[1] += ff[1]
            rate_sp[2] += ff[2]
        lim = (math.radians(p.get("MC_ROLLRATE_MAX")), math.radians(p.get("MC_PITCHRATE_MAX")),
               math.radians(p.get("MC_YAWRATE_MAX")))
        for i in range(3):
            rate_sp[i] = min(max(rate_sp[i], -lim[i]), lim[i])
        self.last_rate_sp = tuple(rate_sp)
        # ---------------- rate loop
        om = est.omega
        if self.prev_omega is None:
            self.prev_omega = tuple(om)
        fc = p.get("MC_DTERM_CUTOFF")
        alpha = dt / (dt + 1.0 / (2.0 * math.pi * fc)) if fc > 0 else 1.0
        rp = (p.get("MC_ROLLRATE_P"), p.get("MC_PITCHRATE_P"), p.get("MC_YAWRATE_P"))
        ri = (p.get("MC_ROLLRATE_I"), p.get("MC_PITCHRATE_I"), p.get("MC_YAWRATE_I"))
        rd = (p.get("MC_ROLLRATE_D"), p.get("MC_PITCHRATE_D"), 0.0)
        ang_acc = [0.0, 0.0, 0.0]
        er = [0.0, 0.0, 0.0]
        for i in range(3):
            d = (om[i] - self.prev_omega[i]) / dt
            self.omega_dot[i] += alpha * (d - self.omega_dot[i])
            er[i] = rate_sp[i] - om[i]
            ang_acc[i] = rp[i] * er[i] + self.rate_int[i] - rd[i] * self.omega_dot[i]
        self.prev_omega = tuple(om)
        I = self.I
        Iw = I @ np.asarray(om, dtype=float)
        tau = I @ np.asarray(ang_acc) + np.cross(np.asarray(om, dtype=float), Iw)
        wrench = np.array([tau[0], tau[1], tau[2], T])
        res = self.allocator.allocate(wrench)
        self.saturated = res.saturated
        self.last_wrench = wrench
        self.last_thrust_N = T
        # rate integrator with anti-windup: hold while the mixer is saturated
        if not res.saturated:
            for i in range(3):
                self.rate_int[i] = min(max(self.rate_int[i] + ri[i] * er[i] * dt, -20.0), 20.0)
        omega_cmd = np.sqrt(np.maximum(res.u_rpm2, 0.0))
        return np.clip((omega_cmd - self.w_min) / self.w_span, 0.0, 1.0)
