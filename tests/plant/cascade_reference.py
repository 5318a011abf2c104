"""The plant's cascade controller in plain Python floats: the readable reference that
tests/plant/test_controller.py compares the compiled kernel (sitl_plant.controller) with.

It shares the controller's parameters, limits and mixer but keeps its own integrator and
filter states, so both can be stepped side by side on the same inputs. Its quaternion
algebra is hexcore.frames' (the kernel writes its own inline, compiled into one function).
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.frames import dcm_to_quat, quat_conjugate, quat_multiply, quat_rotate_inverse


class ReferenceCascade:
    """Step-by-step twin of ``AutopilotCascade.update`` for one controller ``ctrl``."""

    def __init__(self, ctrl):
        self.ctrl = ctrl
        self.I_flat = tuple(float(v) for v in ctrl.I.ravel())
        self._wrench = np.zeros(4)
        self.vel_int = [0.0, 0.0, 0.0]
        self.rate_int = [0.0, 0.0, 0.0]
        self.prev_omega = None
        self.omega_dot = [0.0, 0.0, 0.0]
        self.prev_vel_err = None
        self.vel_err_dot = [0.0, 0.0, 0.0]

    def update(self, dt, est, sp):
        c_ = self.ctrl
        p = c_.params.snapshot()
        sqrt = math.sqrt
        # ---------------- position → velocity
        kxy, kz = p["MPC_XY_P"], p["MPC_Z_P"]
        epos = est.pos
        vsp = [0.0, 0.0, 0.0]
        for i in range(3):
            vff = sp.vel[i]
            v = 0.0 if vff != vff else vff
            ps = sp.pos[i]
            if ps == ps:
                v += (kz if i == 2 else kxy) * (ps - epos[i])
            vsp[i] = v
        vmax = p["MPC_XY_VEL_MAX"]
        vh = math.hypot(vsp[0], vsp[1])
        if vh > vmax:
            vsp[0] *= vmax / vh
            vsp[1] *= vmax / vh
        vsp[2] = min(max(vsp[2], -p["MPC_Z_VEL_MAX_UP"]), p["MPC_Z_VEL_MAX_DN"])
        # ---------------- velocity → acceleration
        kvp = (p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_P_ACC"], p["MPC_Z_VEL_P_ACC"])
        kvi = (p["MPC_XY_VEL_I_ACC"], p["MPC_XY_VEL_I_ACC"], p["MPC_Z_VEL_I_ACC"])
        kvd = (p["MPC_XY_VEL_D_ACC"], p["MPC_XY_VEL_D_ACC"], p["MPC_Z_VEL_D_ACC"])
        ev = est.vel
        err = (vsp[0] - ev[0], vsp[1] - ev[1], vsp[2] - ev[2])
        prev = self.prev_vel_err if self.prev_vel_err is not None else err
        alpha_v = dt / (dt + 1.0 / (2.0 * math.pi * 5.0))
        acc = [0.0, 0.0, 0.0]
        ved = self.vel_err_dot
        vint = self.vel_int
        for i in range(3):
            ved[i] += alpha_v * ((err[i] - prev[i]) / dt - ved[i])
            a = sp.acc[i]
            a = 0.0 if a != a else a
            acc[i] = a + kvp[i] * err[i] + vint[i] + kvd[i] * ved[i]
        self.prev_vel_err = err
        # ---------------- acceleration → thrust vector (vertical first, then tilt)
        m = c_.mass
        fx, fy, fz = acc[0], acc[1], acc[2] - c_.g
        fz_max = -c_.T_min / m  # least upward specific force
        fz_min = -c_.T_max / m
        sat_z = 0
        if fz > fz_max:
            fz = fz_max
            sat_z = 1
        elif fz < fz_min:
            fz = fz_min
            sat_z = -1
        tilt_max = math.radians(p["MPC_TILTMAX_AIR"])
        fh = math.hypot(fx, fy)
        fh_lim = min(-fz * math.tan(tilt_max), sqrt(max((c_.T_max / m) ** 2 - fz * fz, 0.0)))
        sat_xy = fh > fh_lim
        if sat_xy:
            fx *= fh_lim / fh
            fy *= fh_lim / fh
        # integrate the velocity error unless the output saturated in that direction
        if not sat_xy:
            vint[0] = min(max(vint[0] + kvi[0] * err[0] * dt, -3.0), 3.0)
            vint[1] = min(max(vint[1] + kvi[1] * err[1] * dt, -3.0), 3.0)
        if sat_z == 0 or (sat_z > 0 and err[2] < 0) or (sat_z < 0 and err[2] > 0):
            vint[2] = min(max(vint[2] + kvi[2] * err[2] * dt, -6.0), 6.0)
        fn = sqrt(fx * fx + fy * fy + fz * fz)
        zd0, zd1, zd2 = -fx / fn, -fy / fn, -fz / fn  # desired body z (down) in NED
        # ---------------- desired attitude (yaw about the desired thrust axis)
        q = np.asarray(est.q, dtype=float)
        qw, qx, qy, qz = q
        yaw_sp = sp.yaw
        if yaw_sp != yaw_sp:
            yaw_sp = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        xc0, xc1 = math.cos(yaw_sp), math.sin(yaw_sp)
        # y_d = z_d × x_c (x_c horizontal)
        y0, y1, y2 = -zd2 * xc1, zd2 * xc0, zd0 * xc1 - zd1 * xc0
        yn = sqrt(y0 * y0 + y1 * y1 + y2 * y2)
        if yn < 1e-6:
            y0, y1, y2 = 0.0, 1.0, 0.0
        else:
            y0, y1, y2 = y0 / yn, y1 / yn, y2 / yn
        x0 = y1 * zd2 - y2 * zd1
        x1 = y2 * zd0 - y0 * zd2
        x2 = y0 * zd1 - y1 * zd0
        qd = dcm_to_quat(np.array([[x0, y0, zd0], [x1, y1, zd1], [x2, y2, zd2]]))
        self.ref_q_sp = qd
        # collective thrust: the desired specific force projected on the current thrust axis
        ez0 = 2.0 * (qx * qz + qw * qy)
        ez1 = 2.0 * (qy * qz - qw * qx)
        ez2 = 1.0 - 2.0 * (qx * qx + qy * qy)
        T = -m * (fx * ez0 + fy * ez1 + fz * ez2)
        T = min(max(T, c_.T_min), c_.T_max)
        # ---------------- attitude error (PX4 style: tilt first, weighted yaw)
        yaw_w = p["MC_YAW_WEIGHT"]
        c = ez0 * zd0 + ez1 * zd1 + ez2 * zd2
        if c > -0.999:
            qr = np.array([1.0 + c, ez1 * zd2 - ez2 * zd1, ez2 * zd0 - ez0 * zd2,
                           ez0 * zd1 - ez1 * zd0])
        else:  # opposite: rotate about the body x axis
            qr = np.array([0.0, 1.0, 0.0, 0.0])
        qr = qr / sqrt(qr[0] * qr[0] + qr[1] * qr[1] + qr[2] * qr[2] + qr[3] * qr[3])
        qd_red = quat_multiply(qr, q)
        qmix = quat_multiply(quat_conjugate(qd_red), qd)
        if qmix[0] < 0:
            ang = 2.0 * math.atan2(-qmix[3], -qmix[0])
        else:
            ang = 2.0 * math.atan2(qmix[3], qmix[0])
        ang *= yaw_w
        qd_final = quat_multiply(qd_red, np.array([math.cos(0.5 * ang), 0.0, 0.0, math.sin(0.5 * ang)]))
        qe = quat_multiply(quat_conjugate(q), qd_final)
        sg = 2.0 if qe[0] >= 0 else -2.0
        kyaw = p["MC_YAW_P"] / yaw_w if yaw_w > 1e-4 else 0.0
        r0 = sg * qe[1] * p["MC_ROLL_P"]
        r1 = sg * qe[2] * p["MC_PITCH_P"]
        r2 = sg * qe[3] * kyaw
        yr = sp.yaw_rate
        if yr == yr and yr != 0.0:
            ff = quat_rotate_inverse(q, np.array([0.0, 0.0, yr]))
            r0 += ff[0]
            r1 += ff[1]
            r2 += ff[2]
        lr = math.radians(p["MC_ROLLRATE_MAX"])
        lp = math.radians(p["MC_PITCHRATE_MAX"])
        ly = math.radians(p["MC_YAWRATE_MAX"])
        rate_sp = (min(max(r0, -lr), lr), min(max(r1, -lp), lp), min(max(r2, -ly), ly))
        self.ref_rate_sp = rate_sp
        # ---------------- rate loop
        om = est.omega
        po = self.prev_omega if self.prev_omega is not None else om
        fc = p["MC_DTERM_CUTOFF"]
        alpha = dt / (dt + 1.0 / (2.0 * math.pi * fc)) if fc > 0 else 1.0
        rp = (p["MC_ROLLRATE_P"], p["MC_PITCHRATE_P"], p["MC_YAWRATE_P"])
        ri = (p["MC_ROLLRATE_I"], p["MC_PITCHRATE_I"], p["MC_YAWRATE_I"])
        rd = (p["MC_ROLLRATE_D"], p["MC_PITCHRATE_D"], 0.0)
        od = self.omega_dot
        rint = self.rate_int
        aa = [0.0, 0.0, 0.0]
        er = [0.0, 0.0, 0.0]
        for i in range(3):
            od[i] += alpha * ((om[i] - po[i]) / dt - od[i])
            er[i] = rate_sp[i] - om[i]
            aa[i] = rp[i] * er[i] + rint[i] - rd[i] * od[i]
        self.prev_omega = om
        # torque = I α + ω × I ω
        I = self.I_flat
        w0, w1, w2 = om
        i0 = I[0] * w0 + I[1] * w1 + I[2] * w2
        i1 = I[3] * w0 + I[4] * w1 + I[5] * w2
        i2 = I[6] * w0 + I[7] * w1 + I[8] * w2
        wr = self._wrench
        wr[0] = I[0] * aa[0] + I[1] * aa[1] + I[2] * aa[2] + (w1 * i2 - w2 * i1)
        wr[1] = I[3] * aa[0] + I[4] * aa[1] + I[5] * aa[2] + (w2 * i0 - w0 * i2)
        wr[2] = I[6] * aa[0] + I[7] * aa[1] + I[8] * aa[2] + (w0 * i1 - w1 * i0)
        wr[3] = T
        u, sat = c_.mix(wr)
        c_.saturated = sat
        self.ref_wrench = wr.copy()
        c_.last_thrust_N = T
        # rate integrator with anti-windup: hold while the mixer is saturated
        if not sat:
            for i in range(3):
                rint[i] = min(max(rint[i] + ri[i] * er[i] * dt, -20.0), 20.0)
        omega_cmd = np.sqrt(np.maximum(u, 0.0))
        c = (omega_cmd - c_.w_min) / (c_.w_max - c_.w_min)  # an independent twin of the map
        np.clip(c, 0.0, 1.0, out=c)
        return c


