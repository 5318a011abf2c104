"""The nominal onboard controller: PX4-like cascade position → velocity → attitude → rate,
and a mixer built from the airframe with desaturation (hexcore's bounded allocator).

It has **no motor-failure handling**: it allocates over all motors as if they all worked.
Note what truthful physics says about that baseline (docs/plant.md, "Failure baseline"):
with the default mixer (bounded allocation, roll/pitch before thrust before yaw, like PX4's
desaturation) the seed 000 hexarotor usually *survives* one dead motor — the integrators
push the opposite motor to idle, the operating point seed 000 computes on purpose, and yaw
drifts uncontrolled; with ``MC_MIXER_MODE = 1`` (pseudo-inverse + per-motor clipping, no
desaturation) it flips within about a second and a half; two adjacent dead motors flip it
with either mixer.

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
from hexcore.effectiveness import hover_effectiveness
from hexcore.frames import (
    dcm_to_quat,
    euler_from_quat,
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_to_dcm,
)
from hexcore.jit import njit
from hexcore.wire.motor_command import MOTOR_STOP, rpm_to_command, rpm_to_command_scalar
from sitl_plant.physics import _KernelCall

__all__ = ["Setpoint", "Estimate", "AutopilotCascade", "CASCADE", "ATTITUDE", "RATES"]

NAN = float("nan")


#: Setpoint.mode: what the setpoint drives. CASCADE is the trajectory through every loop;
#: ATTITUDE (PX4 offboard attitude) and RATES (offboard body rates) enter the inner loops
#: directly with a normalised collective thrust.
CASCADE, ATTITUDE, RATES = 0, 1, 2


class Setpoint:
    """One tick's setpoint. NaN components are not controlled at that level.

    ``mode`` CASCADE: ``pos``/``vel``/``acc``/``yaw``/``yaw_rate`` feed the position and
    velocity loops; an axis in ``acc_only`` (bit i for axis i) has no position or velocity
    setpoint and flies its acceleration alone (PX4 offboard acceleration setpoints: the
    velocity loop is off on that axis). ``mode`` ATTITUDE: ``q`` (w, x, y, z, NED→body) with
    ``yaw_rate`` as a body-z rate feed-forward, ``thrust`` in [0, 1] of the maximum thrust;
    ``mode`` RATES: ``rates`` (rad/s, body FRD) and ``thrust``.
    """

    __slots__ = ("pos", "vel", "acc", "yaw", "yaw_rate", "mode", "acc_only", "q", "rates",
                 "thrust")

    def __init__(self, pos=(NAN, NAN, NAN), vel=(NAN, NAN, NAN), acc=(0.0, 0.0, 0.0),
                 yaw=NAN, yaw_rate=0.0, mode=CASCADE, acc_only=0, q=(1.0, 0.0, 0.0, 0.0),
                 rates=(0.0, 0.0, 0.0), thrust=0.0):
        self.pos = pos  # 3-tuples of floats (the trajectories produce them)
        self.vel = vel
        self.acc = acc
        self.yaw = yaw
        self.yaw_rate = yaw_rate
        self.mode = mode
        self.acc_only = acc_only
        self.q = q
        self.rates = rates
        self.thrust = thrust


class Estimate:
    """The state the autopilot flies on (truth plus sensor-grade errors, see estimate.py).

    ``pos``, ``vel``, ``q``, ``omega`` are tuples of floats; ``vec`` optionally the same 13
    numbers as one array (what the compiled controller takes).
    """

    __slots__ = ("pos", "vel", "q", "omega", "vec")

    def __init__(self, pos, vel, q, omega, vec=None):
        self.pos = pos
        self.vel = vel
        self.q = q
        self.omega = omega
        self.vec = vec

    @property
    def yaw(self) -> float:
        w, x, y, z = self.q
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class AutopilotCascade:
    """Cascaded multirotor controller plus mixer for one airframe (all motors assumed OK).

    The plant autopilot's controller; the companion's fault-tolerant one is
    :class:`companion.control.controller.CascadeController`, a different thing."""

    def __init__(self, af: Airframe, params):
        self.af = af
        self.params = params
        self.mass = af.body.mass_kg
        self.g = af.gravity_m_s2
        self.I = af.body.inertia_B_kg_m2.copy()
        self._sp = np.zeros(_SP_SIZE)
        self._k = np.zeros(_K_SIZE)
        self._k_version = -1
        self.failed: tuple[int, ...] = ()  # motors removed from the allocation (set_failed)
        self.allocator = Allocator(af)
        mo = af.motor
        self.w_min = mo.omega_min_rpm
        self.w_max = mo.omega_max_rpm
        self.T_max = 0.92 * af.max_thrust_N  # keep some headroom for attitude control
        self.T_min = 0.12 * af.weight_N
        self.n = af.n_rotors
        self._identify_mixer()
        self.reset()
        self._gains()
        k = self._k
        k[_K_MASS] = self.mass
        k[_K_G] = self.g
        k[_K_TMIN] = self.T_min
        k[_K_TMAX] = self.T_max
        k[_K_TFULL] = af.max_thrust_N
        k[_K_I:_K_I + 9] = self.I.ravel()

    def _identify_mixer(self) -> None:
        """Affine map of the allocator away from its bounds, found through its public API.

        While no motor bound is active, the allocator's weighted least-squares solution is an
        affine function of the wrench, ``u = u0 + J (v − v0)``. We measure it at the hover
        wrench and four perturbations; :meth:`mix` uses it when its answer lies strictly
        inside the bounds (then it *is* the allocator's answer) and calls the allocator
        otherwise. tests/plant checks the two against each other.
        """
        a = self.allocator
        v0 = np.array([0.0, 0.0, 0.0, self.af.weight_N])
        u0 = a.allocate(v0, warm_start=False).u_rpm2
        steps = (0.05, 0.05, 0.02, 0.5)
        J = np.empty((self.n, 4))
        for k in range(4):
            v = v0.copy()
            v[k] += steps[k]
            J[:, k] = (a.allocate(v, warm_start=False).u_rpm2 - u0) / steps[k]
        B = hover_effectiveness(self.af).copy()
        out = np.array([m - 1 for m in self.failed], dtype=int)
        B[:, out] = 0.0
        self._pinv = np.linalg.pinv(B)
        self._mix_v0 = v0
        self._mix_u0 = u0
        self._mix_J = J
        span = a.hi_rpm2 - a.lo_rpm2
        self._mix_lo = a.lo_rpm2 + 1e-6 * span
        self._mix_hi = a.hi_rpm2 - 1e-6 * span
        # a removed motor sits at 0 = both of its bounds: not a reason to leave the fast path
        self._mix_lo[out] = -1.0
        self._mix_hi[out] = 1.0
        self._stopped = np.zeros(self.n, bool)
        self._stopped[out] = True
        self.mixer_fast = 0
        self.mixer_full = 0
        n = self.n
        # packed for the compiled fast path: u0 (n), J (n×4), v0 (4), lo (n), hi (n),
        # ω_min, ω_max (the command map: hexcore.wire.motor_command)
        self._M = np.concatenate([u0, J.ravel(), v0, self._mix_lo, self._mix_hi,
                                  [self.w_min, self.w_max]])
        assert self._M.shape == (7 * n + 6,)

    def set_failed(self, failed) -> None:
        """Remove ``failed`` motors (1-based) from the allocation, or put them all back with
        ``()`` (PX4's CA_FAILURE_MODE: the control allocator drops the motor its failure
        detector reports; the removed motors are commanded stopped)."""
        failed = tuple(sorted(int(m) for m in failed))
        if failed == self.failed:
            return
        self.failed = failed
        self.allocator = Allocator(self.af, failed=failed)
        self._identify_mixer()

    def mix(self, wrench) -> tuple[np.ndarray, bool]:
        """Squared speeds (rpm²) for [Mx, My, Mz, T] and whether a motor sits on a limit."""
        if self.params.get("MC_MIXER_MODE") == 1:
            # pseudo-inverse and clip each motor: what a mixer without desaturation does
            u = self._pinv @ wrench
            lo, hi = self.allocator.lo_rpm2, self.allocator.hi_rpm2
            sat = bool((u < lo).any() or (u > hi).any())
            return np.clip(u, lo, hi), sat
        u = self._mix_u0 + self._mix_J @ (wrench - self._mix_v0)
        if (u > self._mix_lo).all() and (u < self._mix_hi).all():
            self.mixer_fast += 1
            return u, False
        self.mixer_full += 1
        res = self.allocator.allocate(wrench)
        return res.u_rpm2, bool(res.saturated_low.any() or res.saturated_high.any())

    def reset(self) -> None:
        """Zero the integrators and filters (on arming, mode switches, override release)."""
        self.last_thrust_N = 0.0
        self.saturated = False
        self._st = np.zeros(_ST_SIZE)
        self._out = np.zeros(_OUT_CMD + self.n)
        self._out[10] = 1.0

    # ------------------------------------------------------------------ loops
    def _gains(self) -> np.ndarray:
        """Parameter vector of the compiled cascade, rebuilt only after a param change."""
        ps = self.params
        if self._k_version != ps.version:
            snap = ps.snapshot()
            k = self._k
            for i, name in enumerate(_K_PARAMS):
                k[i] = snap[name]
            self._k_version = ps.version
        return self._k


    def update(self, dt: float, est: Estimate, sp: Setpoint) -> np.ndarray:
        """One control step; returns the normalised motor commands (n,) in [0, 1].

        The cascade runs as one compiled kernel (:func:`_cascade_core`); the mixer and the
        rate integrator's anti-windup follow in Python. tests/plant/cascade_reference.py has
        the same cascade in plain Python floats, the readable reference the tests compare
        the kernel with.
        """
        e = est.vec
        if e is None or e.dtype != np.float64 or e.shape != (13,) or not e.flags.c_contiguous:
            # the compiled kernel is called with exactly float64 (13,): never anything else
            e = np.array([*est.pos, *est.vel, *est.q, *est.omega], dtype=np.float64)
        s = self._sp
        s[0:3] = sp.pos
        s[3:6] = sp.vel
        s[6:9] = sp.acc
        s[9] = sp.yaw
        s[10] = sp.yaw_rate
        s[11] = sp.acc_only
        s[12] = sp.mode
        if sp.mode == ATTITUDE:
            s[13:17] = sp.q
        elif sp.mode == RATES:
            s[13:16] = sp.rates
        s[17] = sp.thrust
        st = self._st
        out = self._out
        k = self._gains()
        if _core(e, s, k, st, float(dt), out, self._M) == 1:
            # compiled fast path: mixed inside the bounds, integrators updated, commands out
            self.mixer_fast += 1
            self.saturated = False
            self.last_thrust_N = float(out[3])
            cmd = out[_OUT_CMD:_OUT_CMD + self.n].copy()
            if self.failed:
                cmd[self._stopped] = MOTOR_STOP
            return cmd
        wr = out[0:4].copy()
        u, sat = self.mix(wr)
        self.saturated = sat
        self.last_thrust_N = float(out[3])
        if not sat:  # rate integrator with anti-windup: hold while the mixer is saturated
            st[3:6] += k[_K_RI:_K_RI + 3] * out[4:7] * dt
            np.clip(st[3:6], -20.0, 20.0, out=st[3:6])
        omega_cmd = np.sqrt(np.maximum(u, 0.0))
        if self.failed:
            return rpm_to_command(omega_cmd, self.w_min, self.w_max, stopped=self._stopped)
        return rpm_to_command(omega_cmd, self.w_min, self.w_max)

    @property
    def last_wrench(self) -> np.ndarray:
        """[Mx, My, Mz, T] the cascade asked the mixer for on the last update."""
        return self._out[0:4].copy()

    @property
    def last_rate_sp(self):
        return tuple(self._out[7:10].tolist())

    @property
    def last_q_sp(self):
        return tuple(self._out[10:14].tolist())

# ----------------------------------------------------------------------------- compiled core
_K_PARAMS = (
    "MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN",
    "MPC_XY_VEL_P_ACC", "MPC_XY_VEL_I_ACC", "MPC_XY_VEL_D_ACC",
    "MPC_Z_VEL_P_ACC", "MPC_Z_VEL_I_ACC", "MPC_Z_VEL_D_ACC", "MPC_TILTMAX_AIR",
    "MC_YAW_WEIGHT", "MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P",
    "MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX", "MC_DTERM_CUTOFF",
    "MC_ROLLRATE_P", "MC_PITCHRATE_P", "MC_YAWRATE_P",
    "MC_ROLLRATE_I", "MC_PITCHRATE_I", "MC_YAWRATE_I",
    "MC_ROLLRATE_D", "MC_PITCHRATE_D", "MC_MIXER_MODE",
)
_K_MIXMODE = 28  # index of MC_MIXER_MODE in _K_PARAMS (asserted below)
_K_RP = _K_PARAMS.index("MC_ROLLRATE_P")
_K_RI = _K_PARAMS.index("MC_ROLLRATE_I")
_K_RD = _K_PARAMS.index("MC_ROLLRATE_D")
_K_MASS = len(_K_PARAMS)
_K_G = _K_MASS + 1
_K_TMIN = _K_MASS + 2
_K_TMAX = _K_MASS + 3
_K_I = _K_MASS + 4  # 9: inertia row-major
_K_TFULL = _K_I + 9  # the airframe's maximum thrust (offboard thrust is a fraction of it)
_K_SIZE = _K_TFULL + 1
# setpoint vector: pos 0-2, vel 3-5, acc 6-8, yaw 9, yaw rate 10, acc_only axes bitmask 11,
# mode 12 (CASCADE/ATTITUDE/RATES), q_sp 13-16 (ATTITUDE) or rates 13-15 (RATES), thrust 17
_SP_SIZE = 18
assert _K_PARAMS[_K_MIXMODE] == "MC_MIXER_MODE"
_OUT_CMD = 16  # out[16:16+n]: normalised motor commands of the fast path
# controller state: vel_int 0-2, rate_int 3-5, prev_omega 6-8, omega_dot 9-11,
# prev_vel_err 12-14, vel_err_dot 15-17, has_prev_omega 18, has_prev_vel_err 19
_ST_SIZE = 20


@njit
def _cascade_core(e, s, k, st, dt, out, M):
    """Position → velocity → attitude → rate cascade; writes [Mx, My, Mz, T] to out[0:4],
    the rate error to out[4:7], the rate setpoint to out[7:10], the attitude setpoint to
    out[10:14]. Same algorithm as tests/plant/cascade_reference.py.

    Then the mixer's fast path: ``u = u0 + J (w − v0)`` (the allocator's exact answer while
    no motor is at a limit, see AutopilotCascade._identify_mixer). If every ``u`` lies
    strictly inside its bounds, it also updates the rate integrator, writes the normalised
    commands to out[16:16+n] and returns 1; otherwise (or with MC_MIXER_MODE = 1) it
    returns 0 and the caller runs the full allocator.
    """
    qw, qx, qy, qz = e[6], e[7], e[8], e[9]
    q = e[6:10]
    R_NB = quat_to_dcm(q)
    ez0, ez1, ez2 = R_NB[0, 2], R_NB[1, 2], R_NB[2, 2]  # body z in NED
    mode = s[12]
    zd0 = ez0
    zd1 = ez1
    zd2 = ez2
    dw, dx, dy, dz = qw, qx, qy, qz
    T = 0.0
    if mode < 0.5:
        # position -> velocity
        vsp0 = 0.0
        vsp1 = 0.0
        vsp2 = 0.0
        for i in range(3):
            vff = s[3 + i]
            v = 0.0 if vff != vff else vff
            ps = s[i]
            if ps == ps:
                v += (k[1] if i == 2 else k[0]) * (ps - e[i])
            if i == 0:
                vsp0 = v
            elif i == 1:
                vsp1 = v
            else:
                vsp2 = v
        vmax = k[2]
        vh = math.hypot(vsp0, vsp1)
        if vh > vmax:
            vsp0 *= vmax / vh
            vsp1 *= vmax / vh
        vsp2 = min(max(vsp2, -k[3]), k[4])
        # velocity -> acceleration
        err0 = vsp0 - e[3]
        err1 = vsp1 - e[4]
        err2 = vsp2 - e[5]
        ao = int(s[11])  # axes flown on their acceleration alone: no velocity loop there
        if ao & 1:
            err0 = 0.0
        if ao & 2:
            err1 = 0.0
        if ao & 4:
            err2 = 0.0
        if st[19] < 0.5:
            st[12] = err0
            st[13] = err1
            st[14] = err2
            st[19] = 1.0
        alpha_v = dt / (dt + 1.0 / (2.0 * math.pi * 5.0))
        errs = (err0, err1, err2)
        acc = np.empty(3)
        for i in range(3):
            st[15 + i] += alpha_v * ((errs[i] - st[12 + i]) / dt - st[15 + i])
            a = s[6 + i]
            a = 0.0 if a != a else a
            kp = k[8] if i == 2 else k[5]
            kd = k[10] if i == 2 else k[7]
            acc[i] = a + kp * errs[i] + st[i] + kd * st[15 + i]
        st[12] = err0
        st[13] = err1
        st[14] = err2
        # acceleration -> thrust vector
        m = k[_K_MASS]
        fx = acc[0]
        fy = acc[1]
        fz = acc[2] - k[_K_G]
        fz_max = -k[_K_TMIN] / m
        fz_min = -k[_K_TMAX] / m
        sat_z = 0
        if fz > fz_max:
            fz = fz_max
            sat_z = 1
        elif fz < fz_min:
            fz = fz_min
            sat_z = -1
        tilt_max = math.radians(k[11])
        fh = math.hypot(fx, fy)
        fh_lim = min(-fz * math.tan(tilt_max), math.sqrt(max((k[_K_TMAX] / m) ** 2 - fz * fz, 0.0)))
        sat_xy = fh > fh_lim
        if sat_xy:
            fx *= fh_lim / fh
            fy *= fh_lim / fh
        if not sat_xy:
            st[0] = min(max(st[0] + k[6] * err0 * dt, -3.0), 3.0)
            st[1] = min(max(st[1] + k[6] * err1 * dt, -3.0), 3.0)
        if sat_z == 0 or (sat_z > 0 and err2 < 0) or (sat_z < 0 and err2 > 0):
            st[2] = min(max(st[2] + k[9] * err2 * dt, -6.0), 6.0)
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        zd0 = -fx / fn
        zd1 = -fy / fn
        zd2 = -fz / fn
        # desired attitude
        yaw_sp = s[9]
        if yaw_sp != yaw_sp:
            yaw_sp = euler_from_quat(q)[2]
        xc0 = math.cos(yaw_sp)
        xc1 = math.sin(yaw_sp)
        y0 = -zd2 * xc1
        y1 = zd2 * xc0
        y2 = zd0 * xc1 - zd1 * xc0
        yn = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
        if yn < 1e-6:
            y0, y1, y2 = 0.0, 1.0, 0.0
        else:
            y0, y1, y2 = y0 / yn, y1 / yn, y2 / yn
        x0 = y1 * zd2 - y2 * zd1
        x1 = y2 * zd0 - y0 * zd2
        x2 = y0 * zd1 - y1 * zd0
        # the rotation matrix with columns [x y z] -> unit quaternion, w >= 0
        Rd = np.empty((3, 3))
        Rd[0, 0], Rd[1, 0], Rd[2, 0] = x0, x1, x2
        Rd[0, 1], Rd[1, 1], Rd[2, 1] = y0, y1, y2
        Rd[0, 2], Rd[1, 2], Rd[2, 2] = zd0, zd1, zd2
        qd = dcm_to_quat(Rd)
        dw, dx, dy, dz = qd[0], qd[1], qd[2], qd[3]
        out[10] = dw
        out[11] = dx
        out[12] = dy
        out[13] = dz
        # collective thrust
        T = -m * (fx * ez0 + fy * ez1 + fz * ez2)
        T = min(max(T, k[_K_TMIN]), k[_K_TMAX])
    elif mode < 1.5:
        # offboard attitude: the desired attitude and a normalised collective thrust
        qd = quat_normalize(s[13:17])
        dw, dx, dy, dz = qd[0], qd[1], qd[2], qd[3]
        R_d = quat_to_dcm(qd)
        zd0, zd1, zd2 = R_d[0, 2], R_d[1, 2], R_d[2, 2]
        out[10] = dw
        out[11] = dx
        out[12] = dy
        out[13] = dz
        T = min(max(s[17], 0.0), 1.0) * k[_K_TFULL]
    else:
        out[10] = qw
        out[11] = qx
        out[12] = qy
        out[13] = qz
        T = min(max(s[17], 0.0), 1.0) * k[_K_TFULL]
    lr = math.radians(k[16])
    lp = math.radians(k[17])
    ly = math.radians(k[18])
    if mode < 1.5:
        # attitude error: tilt first, weighted yaw
        yaw_w = k[12]
        c = ez0 * zd0 + ez1 * zd1 + ez2 * zd2
        if c > -0.999:
            rw, rx, ry, rz = 1.0 + c, ez1 * zd2 - ez2 * zd1, ez2 * zd0 - ez0 * zd2, ez0 * zd1 - ez1 * zd0
        else:
            rw, rx, ry, rz = 0.0, 1.0, 0.0, 0.0
        nr = math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
        rw, rx, ry, rz = rw / nr, rx / nr, ry / nr, rz / nr
        qr = np.empty(4)
        qr[0], qr[1], qr[2], qr[3] = rw, rx, ry, rz
        qdq = np.empty(4)
        qdq[0], qdq[1], qdq[2], qdq[3] = dw, dx, dy, dz
        qa = quat_multiply(qr, q)  # qd_red
        qmix = quat_multiply(quat_conjugate(qa), qdq)
        mw, mz = qmix[0], qmix[3]
        if mw < 0:
            ang = 2.0 * math.atan2(-mz, -mw)
        else:
            ang = 2.0 * math.atan2(mz, mw)
        ang *= yaw_w
        qyaw = np.empty(4)
        qyaw[0], qyaw[1], qyaw[2], qyaw[3] = math.cos(0.5 * ang), 0.0, 0.0, math.sin(0.5 * ang)
        qerr = quat_multiply(quat_conjugate(q), quat_multiply(qa, qyaw))
        ew, ex, ey, ez = qerr[0], qerr[1], qerr[2], qerr[3]
        sg = 2.0 if ew >= 0 else -2.0
        kyaw = k[15] / yaw_w if yaw_w > 1e-4 else 0.0
        r0 = sg * ex * k[13]
        r1 = sg * ey * k[14]
        r2 = sg * ez * kyaw
        yr = s[10]
        if yr == yr and yr != 0.0:
            # R_NB^T (0, 0, yr)
            r0 += R_NB[2, 0] * yr
            r1 += R_NB[2, 1] * yr
            r2 += R_NB[2, 2] * yr
        rs0 = min(max(r0, -lr), lr)
        rs1 = min(max(r1, -lp), lp)
        rs2 = min(max(r2, -ly), ly)
    else:
        rs0 = min(max(s[13], -lr), lr)
        rs1 = min(max(s[14], -lp), lp)
        rs2 = min(max(s[15], -ly), ly)
    out[7] = rs0
    out[8] = rs1
    out[9] = rs2
    # rate loop
    if st[18] < 0.5:
        st[6] = e[10]
        st[7] = e[11]
        st[8] = e[12]
        st[18] = 1.0
    fc = k[19]
    alpha = dt / (dt + 1.0 / (2.0 * math.pi * fc)) if fc > 0 else 1.0
    rsp = (rs0, rs1, rs2)
    aa = np.empty(3)
    for i in range(3):
        om = e[10 + i]
        st[9 + i] += alpha * ((om - st[6 + i]) / dt - st[9 + i])
        er = rsp[i] - om
        out[4 + i] = er
        rd = k[_K_RD + i] if i < 2 else 0.0
        aa[i] = k[_K_RP + i] * er + st[3 + i] - rd * st[9 + i]
        st[6 + i] = om
    I = k[_K_I:_K_I + 9]
    w0, w1, w2 = e[10], e[11], e[12]
    i0 = I[0] * w0 + I[1] * w1 + I[2] * w2
    i1 = I[3] * w0 + I[4] * w1 + I[5] * w2
    i2 = I[6] * w0 + I[7] * w1 + I[8] * w2
    out[0] = I[0] * aa[0] + I[1] * aa[1] + I[2] * aa[2] + (w1 * i2 - w2 * i1)
    out[1] = I[3] * aa[0] + I[4] * aa[1] + I[5] * aa[2] + (w2 * i0 - w0 * i2)
    out[2] = I[6] * aa[0] + I[7] * aa[1] + I[8] * aa[2] + (w0 * i1 - w1 * i0)
    out[3] = T
    # ---- mixer fast path
    if k[_K_MIXMODE] > 0.5:
        return 0
    n = (M.shape[0] - 6) // 7
    oJ = n
    ov0 = n + 4 * n
    olo = ov0 + 4
    ohi = olo + n
    d0 = out[0] - M[ov0]
    d1 = out[1] - M[ov0 + 1]
    d2 = out[2] - M[ov0 + 2]
    d3 = out[3] - M[ov0 + 3]
    for i in range(n):
        j = oJ + 4 * i
        u = M[i] + M[j] * d0 + M[j + 1] * d1 + M[j + 2] * d2 + M[j + 3] * d3
        if not (M[olo + i] < u < M[ohi + i]):
            return 0
        out[_OUT_CMD + i] = u
    wmin = M[ohi + n]
    wmax = M[ohi + n + 1]
    for i in range(n):
        out[_OUT_CMD + i] = rpm_to_command_scalar(math.sqrt(out[_OUT_CMD + i]), wmin, wmax)
    for i in range(3):
        st[3 + i] = min(max(st[3 + i] + k[_K_RI + i] * out[4 + i] * dt, -20.0), 20.0)
    return 1


_core = _KernelCall(_cascade_core)
