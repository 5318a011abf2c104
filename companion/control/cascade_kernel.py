"""The cascade's tick as one compiled call (issue 11: one compiled path per tick).

:class:`companion.control.controller.CascadeController` keeps the readable description, the
gains and the state arrays (``int_N``, ``ref_offset_N``, ``a_ff``, ``vref_prev``); every tick it
hands them to :func:`cascade_tick`, which updates the state arrays in place and writes the
outputs into preallocated arrays: position loop → thrust vector → reduced attitude → yaw row →
bounded prioritised allocation (:func:`hexcore.allocation.prioritised_wls`, the allocator's
own kernel, warm-started from the allocator's last solution) → normalised motor commands
(:func:`hexcore.wire.motor_command.rpm_to_command_scalar`). The maths is the controller's
module doc's; this file only fuses it. Plain scalar Python that runs unchanged without numba
(``HEXFTC_NUMBA=0``).

Return codes: :data:`TICK_OK`, :data:`TICK_CUTOFF` (a descent past the cut-off tilt: every
motor stopped), :data:`TICK_BAD_WRENCH` (the requested wrench is not finite: nothing was
allocated, the caller raises as :meth:`hexcore.allocation.Allocator.allocate` does).
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.allocation import prioritised_wls
from hexcore.jit import njit
from hexcore.wire.motor_command import MOTOR_STOP, rpm_to_command_scalar

__all__ = ["cascade_tick", "YAW_HELD", "YAW_RELAXED", "YAW_NONE", "TICK_OK", "TICK_CUTOFF",
           "TICK_BAD_WRENCH", "YAW_CODES", "PAR_NAMES", "IPAR_NAMES"]

YAW_HELD, YAW_RELAXED, YAW_NONE = 0, 1, 2
YAW_CODES = {"held": YAW_HELD, "relaxed": YAW_RELAXED, "none": YAW_NONE}
TICK_OK, TICK_CUTOFF, TICK_BAD_WRENCH = 0, 1, 2

# the kernel's packed scalars: float ones in ``par``, integer ones in ``ipar``, in this order
PAR_NAMES = ("mass_kg", "g_m_s2", "Mz_pref", "tau_s", "tick_s", "max_tilt_rad", "max_acc_h",
             "offset_tau_s", "offset_along_tau_s", "ff_tau_s", "yaw_rate_max_rad_s",
             "descent_speed_m_s", "cos_cutoff_tilt", "omega_min_rpm", "omega_max_rpm")
IPAR_NAMES = ("yaw_mode", "descend", "allow_stop")
(P_MASS, P_G, P_MZ_PREF, P_TAU, P_TICK, P_MAX_TILT, P_MAX_ACC_H, P_OFFSET_TAU,
 P_OFFSET_ALONG_TAU, P_FF_TAU, P_YAW_RATE_MAX, P_DESCENT_SPEED, P_COS_CUTOFF, P_OMEGA_MIN,
 P_OMEGA_MAX) = range(len(PAR_NAMES))
I_YAW_MODE, I_DESCEND, I_ALLOW_STOP = range(len(IPAR_NAMES))


@njit
def _clip(v, lo, hi):
    # np.clip's rule: NaN stays NaN
    if v > hi:
        return hi
    if v < lo:
        return lo
    return v


@njit
def cascade_tick(
        # estimate and path (inputs)
        pos_N_m, vel_N_m_s, R_NB, omega_B_rad_s, pos_ref_N_m, vel_ref_N_m_s, yaw_ref_rad,
        omega_pred_rpm, has_pred,
        # state, updated in place
        int_N, ref_offset_N, a_ff, vref_prev,
        # vehicle, gains and strategy: the scalars packed (PAR_NAMES, IPAR_NAMES)
        par, ipar, J, Jinv, B, running, k_att, k_yaw, k_pos, k_z,
        # allocator (its arrays, warm start updated in place)
        Bn, As, Ws, level_of_row, n_levels, sqrt_eps, pref, lo, hi, rowscale, cols, u_scale,
        lo_rpm2, hi_rpm2, x_last,
        # outputs
        cmd, u_rpm2, req, ach, a_N, out):
    """One tick; ``out`` receives [saturation, tilt error (rad), allocator iterations,
    converged]. ``par`` holds the float scalars in the order of :data:`PAR_NAMES`, ``ipar``
    the integer ones in that of :data:`IPAR_NAMES` (one array each instead of eighteen
    arguments: numba's dispatch costs per argument). Returns a ``TICK_*`` code."""
    mass_kg, g_m_s2, Mz_pref, tau_s = par[P_MASS], par[P_G], par[P_MZ_PREF], par[P_TAU]
    tick_s, max_tilt_rad, max_acc_h = par[P_TICK], par[P_MAX_TILT], par[P_MAX_ACC_H]
    offset_tau_s, offset_along_tau_s = par[P_OFFSET_TAU], par[P_OFFSET_ALONG_TAU]
    ff_tau_s, yaw_rate_max_rad_s = par[P_FF_TAU], par[P_YAW_RATE_MAX]
    descent_speed_m_s, cos_cutoff_tilt = par[P_DESCENT_SPEED], par[P_COS_CUTOFF]
    omega_min_rpm, omega_max_rpm = par[P_OMEGA_MIN], par[P_OMEGA_MAX]
    yaw_mode = ipar[I_YAW_MODE]
    descend = ipar[I_DESCEND] != 0
    allow_stop = ipar[I_ALLOW_STOP] != 0
    dt = tick_s
    n = cmd.shape[0]
    # ---------------------------------------------------------------- position loop
    # along the path the offset only shifts the carrot: let it fade slowly; across the path
    # (and in height) it is path error: fade it at offset_tau_s
    vr0, vr1, vr2 = vel_ref_N_m_s[0], vel_ref_N_m_s[1], vel_ref_N_m_s[2]
    sp = math.sqrt(vr0 * vr0 + vr1 * vr1 + vr2 * vr2)
    vr_finite = math.isfinite(vr0) and math.isfinite(vr1) and math.isfinite(vr2)
    if sp > 0.5 and vr_finite:
        t0, t1, t2 = vr0 / sp, vr1 / sp, vr2 / sp
        d = ref_offset_N[0] * t0 + ref_offset_N[1] * t1 + ref_offset_N[2] * t2
        fa = math.exp(-dt / offset_along_tau_s)
        fo = math.exp(-dt / offset_tau_s)
        for i, ti in ((0, t0), (1, t1), (2, t2)):
            along = d * ti
            ref_offset_N[i] = along * fa + (ref_offset_N[i] - along) * fo
    else:
        fo = math.exp(-dt / offset_tau_s)
        for i in range(3):
            ref_offset_N[i] = ref_offset_N[i] * fo
    ep = np.empty(3)
    ev = np.empty(3)
    for i in range(3):
        ep[i] = pos_ref_N_m[i] + ref_offset_N[i] - pos_N_m[i]
        ev[i] = vel_ref_N_m_s[i] - vel_N_m_s[i]
    if descend:
        ep[2] = 0.0
        ev[2] = descent_speed_m_s - vel_N_m_s[2]
    # acceleration feed-forward: the path's velocity setpoint differentiated (low-passed);
    # vref_prev is NaN before the first tick
    ar0 = (vr0 - vref_prev[0]) / dt
    ar1 = (vr1 - vref_prev[1]) / dt
    ar2 = (vr2 - vref_prev[2]) / dt
    if (math.isfinite(ar0) and math.isfinite(ar1) and math.isfinite(ar2)
            and math.sqrt(ar0 * ar0 + ar1 * ar1 + ar2 * ar2) < 2 * max_acc_h):
        kf = dt / (dt + ff_tau_s)
        a_ff[0] += kf * (ar0 - a_ff[0])
        a_ff[1] += kf * (ar1 - a_ff[1])
        a_ff[2] += kf * (ar2 - a_ff[2])
    vref_prev[0], vref_prev[1], vref_prev[2] = vr0, vr1, vr2
    for i in range(3):
        int_N[i] = _clip(int_N[i] + ep[i] * dt, -2.0, 2.0)
    for i in range(2):
        a_N[i] = k_pos[0] * int_N[i] + k_pos[1] * ep[i] + k_pos[2] * ev[i]
    a_N[2] = k_z[0] * int_N[2] + k_z[1] * ep[2] + k_z[2] * ev[2]
    for i in range(3):
        a_N[i] += a_ff[i]
    if descend:
        a_N[2] = k_z[2] * ev[2]
    h = math.hypot(a_N[0], a_N[1])
    if h > max_acc_h:
        a_N[0] *= max_acc_h / h
        a_N[1] *= max_acc_h / h
    a_N[2] = _clip(a_N[2], -0.8 * g_m_s2, 0.6 * g_m_s2)
    # ---------------------------------------------------------------- thrust vector
    f0 = mass_kg * a_N[0]
    f1 = mass_kg * a_N[1]
    f2 = mass_kg * (a_N[2] - g_m_s2)
    fz = -f2
    fh = math.hypot(f0, f1)
    max_h = fz * math.tan(max_tilt_rad)
    if fh > max_h > 0:
        f0 *= max_h / fh
        f1 *= max_h / fh
    fn = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    zd0, zd1, zd2 = -f0 / fn, -f1 / fn, -f2 / fn
    T = max(-(f0 * R_NB[0, 2] + f1 * R_NB[1, 2] + f2 * R_NB[2, 2]), 0.3 * mass_kg * g_m_s2)
    # ---------------------------------------------------------------- reduced attitude
    zb0 = R_NB[0, 0] * zd0 + R_NB[1, 0] * zd1 + R_NB[2, 0] * zd2
    zb1 = R_NB[0, 1] * zd0 + R_NB[1, 1] * zd1 + R_NB[2, 1] * zd2
    zb2 = R_NB[0, 2] * zd0 + R_NB[1, 2] * zd1 + R_NB[2, 2] * zd2
    e0, e1 = -zb1, zb0  # e3 × zd_B
    s = math.sqrt(e0 * e0 + e1 * e1)
    if s > 1e-9:  # rotation angle, not its sine (large errors after a failure)
        ang = math.atan2(s, zb2)
        e0 *= ang / s
        e1 *= ang / s
    om0, om1, om2 = omega_B_rad_s[0], omega_B_rad_s[1], omega_B_rad_s[2]
    Jom = np.empty(3)
    for i in range(3):
        Jom[i] = J[i, 0] * om0 + J[i, 1] * om1 + J[i, 2] * om2
    gyro0 = om1 * Jom[2] - om2 * Jom[1]
    gyro1 = om2 * Jom[0] - om0 * Jom[2]
    gyro2 = om0 * Jom[1] - om1 * Jom[0]
    # lagged angular acceleration the motors are producing now (from predicted speeds)
    an0 = an1 = 0.0
    if has_pred:
        Mn = np.zeros(3)
        for j in range(n):
            if running[j]:
                w = omega_pred_rpm[j]
                uj = w * w
                for i in range(3):
                    Mn[i] += B[i, j] * uj
        Mn[0] -= gyro0
        Mn[1] -= gyro1
        Mn[2] -= gyro2
        an0 = Jinv[0, 0] * Mn[0] + Jinv[0, 1] * Mn[1] + Jinv[0, 2] * Mn[2]
        an1 = Jinv[1, 0] * Mn[0] + Jinv[1, 1] * Mn[1] + Jinv[1, 2] * Mn[2]
    al0 = k_att[0] * e0 - k_att[1] * om0 - k_att[2] * an0
    al1 = k_att[0] * e1 - k_att[1] * om1 - k_att[2] * an1
    # turn the x/y command ahead of the spin by the motor lag
    r = om2
    phi = -r * (tau_s + 0.5 * tick_s)
    c, sn = math.cos(phi), math.sin(phi)
    al0, al1 = c * al0 - sn * al1, sn * al0 + c * al1
    M0 = J[0, 0] * al0 + J[0, 1] * al1 + gyro0
    M1 = J[1, 0] * al0 + J[1, 1] * al1 + gyro1
    M2 = J[2, 0] * al0 + J[2, 1] * al1 + gyro2
    if yaw_mode == YAW_HELD and math.isfinite(yaw_ref_rad):
        yaw = math.atan2(R_NB[1, 0], R_NB[0, 0])
        ey = math.atan2(math.sin(yaw_ref_rad - yaw), math.cos(yaw_ref_rad - yaw))
        M2 = J[2, 2] * (k_yaw[0] * ey - k_yaw[1] * r)
    elif yaw_mode == YAW_RELAXED:
        excess = r - math.copysign(yaw_rate_max_rad_s, r) if abs(r) > yaw_rate_max_rad_s else 0.0
        M2 = Mz_pref - J[2, 2] * 5.0 * excess
    else:
        M2 = 0.0
    if descend and R_NB[2, 2] < cos_cutoff_tilt:
        # past the cut-off the thrust pushes sideways or down: stop the motors
        for j in range(n):
            cmd[j] = MOTOR_STOP
            u_rpm2[j] = 0.0
        for i in range(4):
            req[i] = 0.0
            ach[i] = 0.0
        out[0] = 1.0
        out[1] = math.acos(_clip(R_NB[2, 2], -1.0, 1.0))
        out[2] = 0.0
        out[3] = 1.0
        return TICK_CUTOFF
    req[0], req[1], req[2], req[3] = M0, M1, M2, T
    for i in range(4):
        if not math.isfinite(req[i]):
            return TICK_BAD_WRENCH
    # ---------------------------------------------------------------- allocation
    vn = np.empty(4)
    for i in range(4):
        vn[i] = req[i] / rowscale[i]
    x, iters, ok = prioritised_wls(Bn, As, Ws, level_of_row, n_levels, sqrt_eps, pref, lo, hi,
                                   vn, x_last, 60)
    for k in range(x.shape[0]):
        x_last[k] = x[k]
    for j in range(n):
        u_rpm2[j] = 0.0
    for k in range(cols.shape[0]):
        u_rpm2[cols[k]] = x[k] * u_scale
    tol = 1e-9 * u_scale
    n_sat = 0
    for k in range(cols.shape[0]):
        j = cols[k]
        if u_rpm2[j] <= lo_rpm2[j] + tol or u_rpm2[j] >= hi_rpm2[j] - tol:
            n_sat += 1
    n_run = 0
    for j in range(n):
        if running[j]:
            n_run += 1
    for i in range(4):
        a = 0.0
        for j in range(n):
            a += B[i, j] * u_rpm2[j]
        ach[i] = a
    for j in range(n):
        w = math.sqrt(max(u_rpm2[j], 0.0))
        if not running[j]:
            cmd[j] = MOTOR_STOP
        elif allow_stop and w < 0.5 * omega_min_rpm:
            cmd[j] = MOTOR_STOP
        else:
            cmd[j] = rpm_to_command_scalar(w, omega_min_rpm, omega_max_rpm)
    out[0] = n_sat / max(n_run, 1)
    out[1] = math.hypot(e0, e1)
    out[2] = iters
    out[3] = 1.0 if ok else 0.0
    return TICK_OK
