"""Truth physics of a multirotor: 6-DOF rigid body, rotors, motors, wind, ground, IMU.

Frames: world NED, body FRD, unit quaternion ``q_NB`` (w, x, y, z), ``v_N = R_NB v_B``.
State ``x`` (length 13 + n)::

    x[0:3]   pos_N_m        x[3:6]  vel_N_m_s      x[6:10] q_NB
    x[10:13] omega_B_rad_s  x[13:]  omega_rpm (one per rotor)

Equations (see docs/plant.md for their sources)::

    ṗ = v
    v̇ = g e_D + R_NB F_B / m + F_ext,N / m
    q̇ = ½ q ⊗ (0, ω)
    ω̇ = I⁻¹ (M_B + M_ext,B − ω × I ω)
    J_r ω̇_i = τ_m,i − τ_a,i                         (motor ODE; ω̇_i = 0 when stuck)
    τ_a,i = e_i kM_i ω_i|ω_i|                         (rotor drag torque)
    τ_m,i = sat_[−τ_brake, τ_max](J_r (ω_cmd,i − ω_i)/τ + τ_a,i)   (ESC speed loop)

with, per rotor i at r_i, thrust T_i = e_i kF_i ω_i|ω_i| along −z_B, reaction torque
``yaw_sign_i e_i kM_i ω_i|ω_i|`` about z_B (the drag torque τ_a,i the motor holds against),
rotor drag ``−k_rd |ω_i| (v_hub,x, v_hub,y, 0)`` with the hub's air-relative velocity
``v_hub = R_NBᵀ(v − w) + ω × r_i``, moments ``r_i × f_i``,
gyroscopic moment ``−ω × h_i`` with ``h_i = J_r ω_i (−yaw_sign_i) e_z`` (rad/s) and the
spin-up reaction ``yaw_sign_i J_r ω̇_i``; body drag ``−½ ρ C_D,j A_j v_rel,j |v_rel,j|`` per body
axis (seed 003 eq. 35) applied at the wandering application point; yaw damping ``−c ω_z``.

The motor rows: unsaturated, ``ω̇_i = (ω_cmd,i − ω_i)/τ`` exactly (the first-order lag of
before); without braking (τ_brake = 0, the default: seed 003 Fig. 3, no regenerative braking)
the motor torque never goes negative and a rotor slows by its drag alone; it never exceeds
the airframe's ``motor_torque_max_Nm``. The shaft energy ``∫ Σ τ_m,i ω_i dt`` is integrated
with the state (an extra RK4 quadrature).

The per-tick work is one numba kernel call (:func:`tick_kernel`) running ``n`` fixed RK4
steps, ground contact and the IMU model; it takes parameter arrays and pre-drawn unit
normals, owns no RNG and does no I/O. The wind and disturbance laws are
:mod:`sitl_plant.wind_model`, the IMU's :mod:`sitl_plant.imu_model` (njit functions the
kernel calls). The packed arrays' layout (``_P_*``, ``_R_*``, ``_A_*``) is private to this
module: everything outside reads and sets it through :class:`Physics`'s accessors. With
``HEXFTC_NUMBA=0`` the same code runs as plain Python (slowly).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hexcore.airframe import PHYSICS_RATE_HZ, STEPS_PER_TIME_SCALE, Airframe, check_airframe
from hexcore.errors import ConfigError, SimulationError
from hexcore.esc import speed_loop
from hexcore.frames import tilt_angle_rad
from hexcore.jit import njit
from hexcore.wire.motor_command import command_to_rpm_scalar

from .config import FAULT_KINDS, WindConfig
from .imu_model import imu_accumulate, imu_emit, imu_sigmas_per_sample
from .wind_model import (
    gauss_markov_step,
    gust_shape,
    gust_speed_m_s,
    seed002_disturbance,
    seed002_paper_disturbance,
    total_wind_N,
)

RPM_TO_RAD_S = 2.0 * math.pi / 60.0

# ----------------------------------------------------------------------------- layouts
# The parameter (_P_*), rotor-table (_R_*) and auxiliary-state (_A_*) offsets are this module's
# private business: other modules read and set them through :class:`Physics`'s accessors.
# The truth state x (IX_*) and the advance() record/noise columns below are public.
IX_POS, IX_VEL, IX_Q, IX_W, IX_MOT = 0, 3, 6, 10, 13

# scalar parameters P[...]
_P_MASS = 0
_P_G = 1
_P_I = 2  # 9 entries, row-major
_P_IINV = 11  # 9 entries
_P_DRAG = 20  # 3 entries: ½ ρ C_D A per body axis (N per (m/s)²)
_P_YAWDAMP = 23
_P_KROT = 24  # rotor drag N/(m/s)/rpm
_P_JROT = 25  # rotor inertia kg m² (0 disables gyroscopic terms)
_P_IDEAL = 26  # 1: ideal actuators (seed 000 reproduction only)
_P_DT = 27
_P_WMEAN = 28  # 3: mean wind NED
_P_TPHI = 31  # turbulence exp(-dt/τ)
_P_TGAIN = 32  # σ sqrt(1 - φ²)
_P_APPHI = 33
_P_APGAIN = 34
_P_GUST_ON = 35
_P_GUST_T0 = 36
_P_GUST_TG = 37
_P_GUST_DV = 38
_P_GUST_DIR = 39  # 2: unit horizontal direction the gust blows towards (N, E)
_P_DIST = 41  # 0 none, 1 seed 002
_P_DIST_SCALE = 42
_P_GYRO_N = 43  # gyro white noise 1-sigma per IMU sample (rad/s)
_P_GYRO_RW = 44  # gyro bias random-walk step per sample (rad/s)
_P_ACC_N = 45
_P_ACC_RW = 46
_P_IMU_DEC = 47  # physics steps per IMU sample
_P_CRASH_V = 48  # crash touchdown speed (m/s)
_P_CRASH_TILT = 49  # rad
_P_TD_TILT = 50  # rad: touchdown tilted more than this tips over
_P_GROUND_D = 51  # ground level, NED down (m)
_P_WMAX = 52  # motor top speed (rpm): commands are saturated to [0, ω_max]
_P_JMOT = 53  # rotor inertia J_r of the motor ODE (kg m², always the airframe's)
_P_TAUMAX = 54  # motor torque limit τ_max (N m)
_P_BRAKE = 55  # largest braking torque (N m, ≥ 0): τ_m ≥ −_P_BRAKE; 0 = no braking
_P_DIST_M = 56  # seed 002 as written: the mass and principal inertia its accelerations act on
_P_DIST_I = 57  # 3 entries
_P_SIZE = 60

# rotor table R[i, ...]
_R_POS = 0  # 3
_R_KF = 3
_R_KM = 4
_R_YAWSIGN = 5
_R_EFF = 6  # effectiveness factor (partial failure)
_R_LAGINV = 7  # 1/τ, or 0 for a stuck motor
_R_TARGET = 8  # commanded speed (rpm), already saturated by the caller
_R_SIZE = 9

# auxiliary state A[...]
_A_TURB = 0  # 3: turbulence NED
_A_AP = 3  # 3: application point body
_A_ONGROUND = 6
_A_LOCK = 7  # 1: wrecked, stays on the ground
_A_BG = 8  # 3 gyro bias
_A_BA = 11  # 3 accel bias
_A_IMU_N = 14  # steps accumulated into the current IMU sample
_A_IMU_SUM = 15  # 6: Σ gyro, Σ specific force
_A_TD_COUNT = 21  # touchdown counter and the last touchdown's data
_A_TD_T = 22
_A_TD_VD = 23
_A_TD_SPEED = 24
_A_TD_TILT = 25
_A_TD_CRASH = 26
_A_LO_COUNT = 27  # lift-off counter, time
_A_LO_T = 28
_A_UPSET_COUNT = 29  # tilt past crash_tilt in the air
_A_UPSET_T = 30
_A_WIND = 31  # 3: wind NED during the last step
_A_SF = 34  # 3: true specific force (body) averaged over the last step
_A_TD_PENDING = 37  # 1 while a touchdown record waits to be read (later ones only count)
_A_DIVERGED = 38  # after each call: 0, or why the state is one no physics reaches (below)
#: The plant stops when the state after a tick is one that only a diverged integration gives:
#: not finite (1); a rotor outside [0, ω_max] by more than 1 % of ω_max (2), which the motor
#: ODE's exact solution never leaves; a body rate above 1/(STEPS_PER_TIME_SCALE·dt) (3), which RK4
#: no longer resolves (250 rad/s at 1 kHz; no multirotor's torque gets near it).
DIVERGED_WHY = {1: "{what} not finite", 2: "rotor speeds {what} rpm outside [0, {wmax:g}] rpm",
                3: "body rate {what} rad/s is more than RK4 at this step resolves "
                   "({lim:.0f} rad/s)"}
_K2 = float(STEPS_PER_TIME_SCALE * STEPS_PER_TIME_SCALE)  # |ω| dt <= 1/k  <=>  |ω|² dt² k² <= 1
_A_ENERGY = 40  # Σ ∫ τ_m ω dt since the start (J): motor shaft energy
_A_PSHAFT = 41  # Σ τ_m ω at the end of the last call (W)
_A_TAUM = 42  # MAX_ROTORS: τ_m per rotor at the end of the last call (N m)
MAX_ROTORS = 16  # the airframe loader's limit (hexcore.airframe.MAX_ROTORS)
_A_SIZE = _A_TAUM + MAX_ROTORS
# the slices handed to imu_model / wind_model are contiguous in these layouts
assert _A_IMU_SUM == _A_IMU_N + 1 and _A_BA == _A_BG + 3
assert (_P_GYRO_RW, _P_ACC_N, _P_ACC_RW) == (_P_GYRO_N + 1, _P_GYRO_N + 2, _P_GYRO_N + 3)
#: Net upward acceleration needed to leave the ground (m/s²): a stand-in for the landing
#: gear's preload that stops a vehicle at hover thrust from hopping by micrometres.
LIFTOFF_ACCEL_M_S2 = 0.2

# per-step record columns (after the state): wind NED, then the IMU sample block
OUT_EXTRA = 3  # wind NED
IMU_COLS = 7  # [step index, gyro(3), accel(3)] of the j-th IMU sample, in row j
NOISE_IMU = 12  # unit normals per step: gyro noise, gyro bias step, accel noise, accel bias step
NOISE_COLS = 18  # ... then 6 for the wind: turbulence, application point


# ----------------------------------------------------------------------------- kernels
@njit
def _motor(w, ww, eff, km, laginv, target, ideal, jc, taumax, brake):
    """(τ_m in N m, ω̇ in rpm/s) of one rotor at speed ``w`` rpm (``ww = w|w|``): the ESC's
    torque-limited speed loop (:func:`hexcore.esc.speed_loop`, the law the companion's
    detector predicts with too); ideal actuators hold their speed at the drag torque."""
    if ideal:
        return eff * km * ww, 0.0
    return speed_loop(w, ww, eff, km, laginv, target, jc, taumax, brake)


@njit
def motor_torques(x, P, R, tau_out):
    """τ_m per rotor (N m) at state ``x`` with the current targets into ``tau_out``;
    returns the shaft power Σ τ_m ω (W)."""
    ideal = P[_P_IDEAL] > 0.5
    jc = P[_P_JMOT] * RPM_TO_RAD_S
    p = 0.0
    for i in range(R.shape[0]):
        w = x[13 + i]
        tm, _ = _motor(w, w * abs(w), R[i, _R_EFF], R[i, _R_KM], R[i, _R_LAGINV], R[i, _R_TARGET],
                       ideal, jc, P[_P_TAUMAX], P[_P_BRAKE])
        tau_out[i] = tm
        p += tm * w
    return p * RPM_TO_RAD_S


@njit
def _rhs(x, P, R, wind_N, ap_B, fext_N, mext_B, dx, sf_B):
    """Time derivative of x; also writes the specific force (body) into sf_B[0:3] and the
    motors' shaft power Σ τ_m ω (W) into sf_B[3]."""
    n = R.shape[0]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    # R_NB
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    wx, wy, wz = x[10], x[11], x[12]
    # air-relative velocity in body: R^T (v - wind)
    vrn = x[3] - wind_N[0]
    vre = x[4] - wind_N[1]
    vrd = x[5] - wind_N[2]
    vbx = r00 * vrn + r10 * vre + r20 * vrd
    vby = r01 * vrn + r11 * vre + r21 * vrd
    vbz = r02 * vrn + r12 * vre + r22 * vrd
    krot = P[_P_KROT]
    jrot = P[_P_JROT]
    ideal = P[_P_IDEAL] > 0.5
    jc = P[_P_JMOT] * RPM_TO_RAD_S  # J_r in N m per (rpm/s)
    taumax = P[_P_TAUMAX]
    brake = P[_P_BRAKE]
    pshaft = 0.0  # Σ τ_m ω (N m rpm; × RPM_TO_RAD_S = W)
    Fx = 0.0
    Fy = 0.0
    Fz = 0.0
    Mx = 0.0
    My = 0.0
    Mz = 0.0
    hz = 0.0  # Σ rotor angular momentum along z_B
    for i in range(n):
        w = x[13 + i]
        ww = w * abs(w)
        eff = R[i, _R_EFF]
        px, py, pz = R[i, 0], R[i, 1], R[i, 2]
        fz = -eff * R[i, _R_KF] * ww
        fx = 0.0
        fy = 0.0
        if krot > 0.0:
            # hub air-relative velocity: v_B + ω × r
            hx = vbx + (wy * pz - wz * py)
            hy = vby + (wz * px - wx * pz)
            aw = abs(w)
            fx = -krot * aw * hx
            fy = -krot * aw * hy
        Fx += fx
        Fy += fy
        Fz += fz
        Mx += py * fz - pz * fy
        My += pz * fx - px * fz
        Mz += px * fy - py * fx
        ys = R[i, _R_YAWSIGN]
        Mz += ys * eff * R[i, _R_KM] * ww
        tm, wdot = _motor(w, ww, eff, R[i, _R_KM], R[i, _R_LAGINV], R[i, _R_TARGET], ideal, jc,
                          taumax, brake)
        pshaft += tm * w
        dx[13 + i] = wdot
        if jrot > 0.0:
            hz += -ys * jrot * w * RPM_TO_RAD_S
            Mz += ys * jrot * wdot * RPM_TO_RAD_S
    # gyroscopic: -ω × (0, 0, hz)
    Mx += -wy * hz
    My += wx * hz
    # body drag at the application point
    dfx = -P[_P_DRAG] * vbx * abs(vbx)
    dfy = -P[_P_DRAG + 1] * vby * abs(vby)
    dfz = -P[_P_DRAG + 2] * vbz * abs(vbz)
    Fx += dfx
    Fy += dfy
    Fz += dfz
    ax_, ay_, az_ = ap_B[0], ap_B[1], ap_B[2]
    Mx += ay_ * dfz - az_ * dfy
    My += az_ * dfx - ax_ * dfz
    Mz += ax_ * dfy - ay_ * dfx
    Mz -= P[_P_YAWDAMP] * wz
    # external disturbance (world force, body moment)
    Mx += mext_B[0]
    My += mext_B[1]
    Mz += mext_B[2]
    m = P[_P_MASS]
    # external force to body for the specific force
    febx = r00 * fext_N[0] + r10 * fext_N[1] + r20 * fext_N[2]
    feby = r01 * fext_N[0] + r11 * fext_N[1] + r21 * fext_N[2]
    febz = r02 * fext_N[0] + r12 * fext_N[1] + r22 * fext_N[2]
    sf_B[0] = (Fx + febx) / m
    sf_B[1] = (Fy + feby) / m
    sf_B[2] = (Fz + febz) / m
    sf_B[3] = pshaft * RPM_TO_RAD_S
    dx[0] = x[3]
    dx[1] = x[4]
    dx[2] = x[5]
    dx[3] = (r00 * Fx + r01 * Fy + r02 * Fz + fext_N[0]) / m
    dx[4] = (r10 * Fx + r11 * Fy + r12 * Fz + fext_N[1]) / m
    dx[5] = (r20 * Fx + r21 * Fy + r22 * Fz + fext_N[2]) / m + P[_P_G]
    dx[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    dx[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    dx[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    dx[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    # Euler's equation with the full inertia matrix
    I = P[_P_I:_P_I + 9]
    Iw0 = I[0] * wx + I[1] * wy + I[2] * wz
    Iw1 = I[3] * wx + I[4] * wy + I[5] * wz
    Iw2 = I[6] * wx + I[7] * wy + I[8] * wz
    t0 = Mx - (wy * Iw2 - wz * Iw1)
    t1 = My - (wz * Iw0 - wx * Iw2)
    t2 = Mz - (wx * Iw1 - wy * Iw0)
    Ii = P[_P_IINV:_P_IINV + 9]
    dx[10] = Ii[0] * t0 + Ii[1] * t1 + Ii[2] * t2
    dx[11] = Ii[3] * t0 + Ii[4] * t1 + Ii[5] * t2
    dx[12] = Ii[6] * t0 + Ii[7] * t1 + Ii[8] * t2


@njit
def disturbance_force_moment(P, t, fext_N, mext_B):
    """The configured external disturbance at time t (world force, body moment): seed 002's
    (:func:`sitl_plant.wind_model.seed002_disturbance`) or none."""
    if P[_P_DIST] < 0.5:
        for k in range(3):
            fext_N[k] = 0.0
            mext_B[k] = 0.0
        return
    if P[_P_DIST] > 1.5:
        seed002_paper_disturbance(t, P[_P_DIST_SCALE], P[_P_DIST_M], P[_P_DIST_I],
                                  P[_P_DIST_I + 1], P[_P_DIST_I + 2], fext_N, mext_B)
        return
    seed002_disturbance(t, P[_P_DIST_SCALE], fext_N, mext_B)


@njit
def gust_speed(P, t):
    """The configured gust's speed (m/s) at time t (:func:`sitl_plant.wind_model.
    gust_speed_m_s`), 0 without a gust."""
    if P[_P_GUST_ON] < 0.5:
        return 0.0
    return gust_speed_m_s(t, P[_P_GUST_T0], P[_P_GUST_TG], P[_P_GUST_DV])


@njit
def wind_at(P, A, t, wind_N):
    """Total wind (eq. 41) at time t, NED, from the packed parameters and turbulence state."""
    total_wind_N(P[_P_WMEAN:_P_WMEAN + 3], A[_A_TURB:_A_TURB + 3], gust_speed(P, t),
                 P[_P_GUST_DIR:_P_GUST_DIR + 2], wind_N)


@njit
def gauss_markov_update(A, P, noise_w):
    """One step of the turbulence and application-point Gauss-Markov processes (6 normals)."""
    gauss_markov_step(A[_A_TURB:_A_TURB + 3], P[_P_TPHI], P[_P_TGAIN], noise_w[0:3])
    gauss_markov_step(A[_A_AP:_A_AP + 3], P[_P_APPHI], P[_P_APGAIN], noise_w[3:6])


@njit
def tick_kernel(S, P, R, noise, out, step0, n_steps):
    """Advance ``n_steps`` RK4 steps from step index ``step0``; returns the IMU sample count.

    ``S`` is the truth state x (13 + n) followed by the auxiliary state A. ``out[k, :nx]``
    receives the state after step k, ``out[k, nx:nx+3]`` the wind during it, and
    ``out[j, nx+3:nx+10]`` the j-th IMU sample ``[step index, gyro(3), accel(3)]``
    (measured: bias and noise included). ``noise[k]`` holds 18 unit normals: gyro noise,
    gyro bias step, accel noise, accel bias step (3 each), turbulence (3), application
    point (3). Few array arguments on purpose: numba's dispatch costs per argument.
    """
    nx = 13 + R.shape[0]
    x = S[:nx]
    A = S[nx:]
    io = nx + OUT_EXTRA
    dt = P[_P_DT]
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    xs = np.empty(nx)
    s1 = np.empty(4)
    s2 = np.empty(4)
    s3 = np.empty(4)
    s4 = np.empty(4)
    wind = np.empty(3)
    fext = np.empty(3)
    mext = np.empty(3)
    ap = np.empty(3)
    n_imu = 0
    dec = int(P[_P_IMU_DEC] + 0.5)
    imu_acc = A[_A_IMU_N:_A_IMU_SUM + 6]  # [n, Σ gyro, Σ specific force]: imu_model's layout
    imu_bias = A[_A_BG:_A_BA + 3]
    imu_sigma = P[_P_GYRO_N:_P_ACC_RW + 1]
    ideal = P[_P_IDEAL] > 0.5
    nrot = R.shape[0]
    g = P[_P_G]
    for k in range(n_steps):
        step = step0 + k
        t = step * dt
        wind_at(P, A, t, wind)
        disturbance_force_moment(P, t, fext, mext)
        for j in range(3):
            ap[j] = A[_A_AP + j]
        if ideal:
            for i in range(nrot):
                x[13 + i] = R[i, _R_TARGET]
        else:
            wmax = P[_P_WMAX]
            for i in range(nrot):
                tg = R[i, _R_TARGET]
                if tg < 0.0:
                    R[i, _R_TARGET] = 0.0
                elif tg > wmax:
                    R[i, _R_TARGET] = wmax
        on_ground = A[_A_ONGROUND] > 0.5
        if on_ground and A[_A_LOCK] < 0.5:
            # lift off when the net force points up
            _rhs(x, P, R, wind, ap, fext, mext, k1, s1)
            if k1[5] < -LIFTOFF_ACCEL_M_S2:
                on_ground = False
                A[_A_ONGROUND] = 0.0
                A[_A_LO_COUNT] += 1.0
                A[_A_LO_T] = t
        # --- RK4
        _rhs(x, P, R, wind, ap, fext, mext, k1, s1)
        for j in range(nx):
            xs[j] = x[j] + 0.5 * dt * k1[j]
        _rhs(xs, P, R, wind, ap, fext, mext, k2, s2)
        for j in range(nx):
            xs[j] = x[j] + 0.5 * dt * k2[j]
        _rhs(xs, P, R, wind, ap, fext, mext, k3, s3)
        for j in range(nx):
            xs[j] = x[j] + dt * k3[j]
        _rhs(xs, P, R, wind, ap, fext, mext, k4, s4)
        # step-averaged gyro (RK4 quadrature of ω) and specific force
        # mean of ω over the step: RK4 quadrature of the stage values
        g0 = (x[10] + 2.0 * (x[10] + 0.5 * dt * k1[10]) + 2.0 * (x[10] + 0.5 * dt * k2[10])
              + (x[10] + dt * k3[10])) / 6.0
        g1 = (x[11] + 2.0 * (x[11] + 0.5 * dt * k1[11]) + 2.0 * (x[11] + 0.5 * dt * k2[11])
              + (x[11] + dt * k3[11])) / 6.0
        g2 = (x[12] + 2.0 * (x[12] + 0.5 * dt * k1[12]) + 2.0 * (x[12] + 0.5 * dt * k2[12])
              + (x[12] + dt * k3[12])) / 6.0
        gx = g0
        # shaft energy: the same RK4 quadrature as the state (Ė = Σ τ_m ω)
        A[_A_ENERGY] += dt / 6.0 * (s1[3] + 2.0 * s2[3] + 2.0 * s3[3] + s4[3])
        f0 = (s1[0] + 2.0 * s2[0] + 2.0 * s3[0] + s4[0]) / 6.0
        f1 = (s1[1] + 2.0 * s2[1] + 2.0 * s3[1] + s4[1]) / 6.0
        f2 = (s1[2] + 2.0 * s2[2] + 2.0 * s3[2] + s4[2]) / 6.0
        if on_ground:
            # held by the ground: only the motors move
            for j in range(13, nx):
                x[j] = x[j] + dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            for j in range(3, 6):
                x[j] = 0.0
            for j in range(10, 13):
                x[j] = 0.0
            gx = 0.0
            g1 = 0.0
            g2 = 0.0
            q = x[6:10]
            # specific force of a body at rest: R^T (0, 0, -g)
            f0 = -g * 2.0 * (q[1] * q[3] - q[0] * q[2])
            f1 = -g * 2.0 * (q[2] * q[3] + q[0] * q[1])
            f2 = -g * (1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]))
        else:
            for j in range(nx):
                x[j] = x[j] + dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            qn = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
            for j in range(6, 10):
                x[j] /= qn
            if not ideal:
                for i in range(nrot):
                    if x[13 + i] < 0.0:
                        x[13 + i] = 0.0
            tilt = tilt_angle_rad(x[6:10])
            if tilt > P[_P_CRASH_TILT] and A[_A_UPSET_COUNT] < 0.5:
                A[_A_UPSET_COUNT] += 1.0
                A[_A_UPSET_T] = t + dt
            if x[2] > P[_P_GROUND_D]:
                # touchdown
                vd = x[5]
                sp = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
                crash = vd > P[_P_CRASH_V] or tilt > P[_P_TD_TILT] or A[_A_UPSET_COUNT] > 0.5
                A[_A_TD_COUNT] += 1.0
                if A[_A_TD_PENDING] < 0.5:
                    A[_A_TD_PENDING] = 1.0
                    A[_A_TD_T] = t + dt
                    A[_A_TD_VD] = vd
                    A[_A_TD_SPEED] = sp
                    A[_A_TD_TILT] = tilt
                    A[_A_TD_CRASH] = 1.0 if crash else 0.0
                x[2] = P[_P_GROUND_D]
                # the IMU feels the impact: the velocity the ground takes away in this step
                # is an acceleration of -v/dt (body axes), the levelling a rotation of the
                # step (without this the accelerometer never saw the touchdown and an
                # estimator kept descending on the ground)
                q = x[6:10]
                w0, w1, w2, w3 = q[0], q[1], q[2], q[3]
                d0 = -x[3] / dt
                d1 = -x[4] / dt
                d2 = -x[5] / dt
                f0 += ((1 - 2 * (w2 * w2 + w3 * w3)) * d0 + 2 * (w1 * w2 + w0 * w3) * d1
                       + 2 * (w1 * w3 - w0 * w2) * d2)
                f1 += (2 * (w1 * w2 - w0 * w3) * d0 + (1 - 2 * (w1 * w1 + w3 * w3)) * d1
                       + 2 * (w2 * w3 + w0 * w1) * d2)
                f2 += (2 * (w1 * w3 + w0 * w2) * d0 + 2 * (w2 * w3 - w0 * w1) * d1
                       + (1 - 2 * (w1 * w1 + w2 * w2)) * d2)
                for j in range(3, 6):
                    x[j] = 0.0
                for j in range(10, 13):
                    x[j] = 0.0
                if crash:
                    A[_A_LOCK] = 1.0
                else:
                    # settle level on the landing gear, keeping the heading
                    yaw = math.atan2(2.0 * (w0 * w3 + w1 * w2),
                                     1.0 - 2.0 * (w2 * w2 + w3 * w3))
                    n0 = math.cos(0.5 * yaw)
                    n3 = math.sin(0.5 * yaw)
                    # rotation old -> new in the old body axes: conj(q_old) * q_new
                    r0 = w0 * n0 + w3 * n3
                    r1 = -w1 * n0 - w2 * n3
                    r2 = -w2 * n0 + w1 * n3
                    r3 = w0 * n3 - w3 * n0
                    if r0 < 0.0:
                        r0, r1, r2, r3 = -r0, -r1, -r2, -r3
                    sv = math.sqrt(r1 * r1 + r2 * r2 + r3 * r3)
                    if sv > 1e-12:
                        ang = 2.0 * math.atan2(sv, r0) / (sv * dt)
                        gx += r1 * ang
                        g1 += r2 * ang
                        g2 += r3 * ang
                    x[6] = n0
                    x[7] = 0.0
                    x[8] = 0.0
                    x[9] = n3
                A[_A_ONGROUND] = 1.0
        A[_A_SF] = f0
        A[_A_SF + 1] = f1
        A[_A_SF + 2] = f2
        for j in range(3):
            A[_A_WIND + j] = wind[j]
        # --- IMU: accumulate step averages, emit every `dec` steps (sitl_plant.imu_model)
        if imu_accumulate(imu_acc, gx, g1, g2, f0, f1, f2, dec):
            out[n_imu, io] = step + 1
            imu_emit(imu_acc, imu_bias, imu_sigma, noise[k], out[n_imu, io + 1:io + 7])
            n_imu += 1
        # --- wind processes
        gauss_markov_update(A, P, noise[k, NOISE_IMU:])
        for j in range(nx):
            out[k, j] = x[j]
        for j in range(3):
            out[k, nx + j] = wind[j]
    # motor torques and shaft power at the end state (ground truth)
    A[_A_PSHAFT] = motor_torques(x, P, R, A[_A_TAUM:_A_TAUM + nrot])
    # a state no physics reaches: the integration diverged (codes: DIVERGED_WHY)
    why = 0.0
    xsum = 0.0  # a NaN or ±inf anywhere in the state makes the sum non-finite
    for j in range(nx):
        xsum += x[j]
    if not math.isfinite(xsum):
        why = 1.0
    elif not ideal and nrot > 0:
        wmax = P[_P_WMAX]
        for i in range(nrot):
            if x[13 + i] < -0.01 * wmax or x[13 + i] > 1.01 * wmax:
                why = 2.0
    if why == 0.0 and (x[10] * x[10] + x[11] * x[11] + x[12] * x[12]) * dt * dt * _K2 > 1.0:
        why = 3.0
    A[_A_DIVERGED] = why
    return n_imu


@njit
def body_wrench(x, P, R, wind_N, ap_B):
    """[Mx, My, Mz, Fx, Fy, Fz] in FRD (N·m, N) at state x, without gravity."""
    nx = x.shape[0]
    dx = np.empty(nx)
    sf = np.empty(4)
    zero = np.zeros(3)
    _rhs(x, P, R, wind_N, ap_B, zero, zero, dx, sf)
    out = np.empty(6)
    # recover F from the specific force and M from Euler's equation
    m = P[_P_MASS]
    out[3] = sf[0] * m
    out[4] = sf[1] * m
    out[5] = sf[2] * m
    wx, wy, wz = x[10], x[11], x[12]
    I = P[_P_I:_P_I + 9]
    Iw0 = I[0] * wx + I[1] * wy + I[2] * wz
    Iw1 = I[3] * wx + I[4] * wy + I[5] * wz
    Iw2 = I[6] * wx + I[7] * wy + I[8] * wz
    a0, a1, a2 = dx[10], dx[11], dx[12]
    out[0] = I[0] * a0 + I[1] * a1 + I[2] * a2 + (wy * Iw2 - wz * Iw1)
    out[1] = I[3] * a0 + I[4] * a1 + I[5] * a2 + (wz * Iw0 - wx * Iw2)
    out[2] = I[6] * a0 + I[7] * a1 + I[8] * a2 + (wx * Iw1 - wy * Iw0)
    return out


@njit
def rhs_python(x, P, R, wind_N, ap_B, fext_N, mext_B):
    """Allocating wrapper of the right-hand side (for tests against scipy)."""
    dx = np.empty(x.shape[0])
    sf = np.empty(4)
    _rhs(x, P, R, wind_N, ap_B, fext_N, mext_B, dx, sf)
    return dx


class _KernelCall:
    """Call :func:`tick_kernel` through its compiled entry point once it is compiled.

    numba's dispatcher resolves argument types on every call (~1 µs per array argument on
    this class of machine, as much as the four RK4 steps cost). Physics.advance always passes
    the same types (C-contiguous float64 arrays and Python ints, checked there), so after the
    first, dispatched call we keep the compiled function for exactly those types. Without
    numba (HEXFTC_NUMBA=0) or if numba's internals differ, it simply calls the function.
    """

    def __init__(self, fn):
        self.fn = fn
        self.entry = None

    def __call__(self, *args):
        if self.entry is not None:
            return self.entry(*args)
        out = self.fn(*args)
        try:
            import numba

            sig = tuple(numba.typeof(a) for a in args)
            self.entry = self.fn.overloads[sig].entry_point
        except Exception:  # noqa: BLE001 - plain-Python kernel or another numba layout
            self.entry = self.fn
        return out


_kernel = _KernelCall(tick_kernel)


# ----------------------------------------------------------------------------- wrapper
class Touchdown(NamedTuple):
    """The kernel's record of a touchdown (the first since the last acknowledgement)."""

    time_s: float  # end of the physics step that reached the ground
    v_down_m_s: float  # vertical speed (NED, + down) just before contact
    speed_m_s: float  # total speed just before contact
    tilt_rad: float  # tilt at contact
    crash: bool  # too fast, too tilted, or already upset in the air


@njit
def _command_targets(c, lo, hi, R):
    """Normalised commands ``c`` → the rotor table's commanded speeds (rpm), unless one of
    them maps to a non-finite speed (a NaN command): then nothing is written and False
    returned, as :meth:`Physics.command_rpm` rejects a frame whose sum is not finite."""
    n = c.shape[0]
    for i in range(n):
        if not math.isfinite(command_to_rpm_scalar(c[i], lo, hi)):
            return False
    for i in range(n):
        R[i, _R_TARGET] = command_to_rpm_scalar(c[i], lo, hi)
    return True


class Physics:
    """Truth state and parameters of one vehicle, advanced by :func:`tick_kernel`.

    Motor commands are speeds in rpm (:meth:`command_rpm`); the normalised-command mapping
    and the autopilot live above this class. Noise arrays are supplied per call by the
    caller (the :class:`~sitl_plant.vehicle.Vehicle` draws them from seeded generators).
    """

    def __init__(self, af: Airframe, *, physics_rate_hz: float = PHYSICS_RATE_HZ,
                 wind: WindConfig | None = None, gust_direction_rad: float = 0.0,
                 disturbance: str = "none", disturbance_scale: float = 1.0,
                 aero: bool = True, gyroscopic: bool = True, ideal_actuators: bool = False,
                 imu_noise: bool = True, crash_speed_m_s: float = 2.0,
                 crash_tilt_deg: float = 90.0, touchdown_tilt_max_deg: float = 35.0,
                 imu_rate_hz: float | None = None):
        # the airframe's bounds at this plant's step (the loader checked them at the default)
        check_airframe(af, physics_rate_hz, None, imu=imu_rate_hz is None)
        self.airframe = af
        n = af.n_rotors
        self.n = n
        self.nx = 13 + n
        dt = 1.0 / float(physics_rate_hz)
        self.dt_s = dt
        imu = af.sensors.imu
        imu_rate = imu.rate_hz if imu_rate_hz is None else float(imu_rate_hz)
        self.imu_rate_hz = imu_rate
        dec = physics_rate_hz / imu_rate
        if abs(dec - round(dec)) > 1e-9 or round(dec) < 1:
            raise ConfigError(f"IMU rate ({imu_rate} Hz) must divide the physics rate "
                              f"({physics_rate_hz} Hz)")
        self.imu_decimation = int(round(dec))
        P = np.zeros(_P_SIZE)
        P[_P_MASS] = af.body.mass_kg
        P[_P_G] = af.gravity_m_s2
        I_B = af.body.inertia_B_kg_m2
        P[_P_I:_P_I + 9] = I_B.ravel()
        P[_P_IINV:_P_IINV + 9] = np.linalg.inv(I_B).ravel()
        if aero:
            a = af.aero
            P[_P_DRAG:_P_DRAG + 3] = [0.5 * a.air_density_kg_m3 * a.drag_coefficient[j] * a.drag_area_m2[j]
                                    for j in range(3)]
            P[_P_YAWDAMP] = a.yaw_damping_Nm_s_per_rad
            P[_P_KROT] = a.rotor_drag_N_s_per_m_per_rpm
        P[_P_JROT] = af.motor.rotor_inertia_kg_m2 if gyroscopic else 0.0
        P[_P_IDEAL] = 1.0 if ideal_actuators else 0.0
        P[_P_DT] = dt
        w = wind or WindConfig()
        self.wind_config = w
        P[_P_WMEAN:_P_WMEAN + 3] = w.mean_N_m_s
        P[_P_TPHI] = math.exp(-dt / w.turbulence_tau_s)
        P[_P_TGAIN] = w.turbulence_sigma_m_s * math.sqrt(1.0 - P[_P_TPHI] ** 2)
        P[_P_APPHI] = math.exp(-dt / w.application_point_tau_s)
        P[_P_APGAIN] = w.application_point_sigma_m * math.sqrt(1.0 - P[_P_APPHI] ** 2)
        if w.gust is not None:
            gc = w.gust
            dv, tg = gust_shape(w)
            if gc.direction_deg is not None:
                gust_direction_rad = math.radians(gc.direction_deg)
            P[_P_GUST_ON] = 1.0 if dv > 0 else 0.0
            P[_P_GUST_T0] = gc.start_s
            P[_P_GUST_TG] = tg
            P[_P_GUST_DV] = dv
            # "from" direction -> the gust blows towards the opposite way
            P[_P_GUST_DIR] = -math.cos(gust_direction_rad)
            P[_P_GUST_DIR + 1] = -math.sin(gust_direction_rad)
        self.gust_direction_rad = gust_direction_rad
        P[_P_DIST] = {"seed002": 1.0, "seed002-paper": 2.0}.get(disturbance, 0.0)
        P[_P_DIST_SCALE] = disturbance_scale
        P[_P_DIST_M] = af.body.mass_kg  # the vehicle the paper's accelerations describe
        P[_P_DIST_I:_P_DIST_I + 3] = np.diag(I_B)
        dt_imu = dt * self.imu_decimation
        if imu_noise:
            P[_P_GYRO_N:_P_ACC_RW + 1] = imu_sigmas_per_sample(imu, dt_imu)
        P[_P_IMU_DEC] = self.imu_decimation
        P[_P_CRASH_V] = crash_speed_m_s
        P[_P_CRASH_TILT] = math.radians(crash_tilt_deg)
        P[_P_TD_TILT] = math.radians(touchdown_tilt_max_deg)
        P[_P_GROUND_D] = 0.0
        P[_P_WMAX] = af.motor.omega_max_rpm
        P[_P_JMOT] = af.motor.rotor_inertia_kg_m2
        P[_P_TAUMAX] = af.motor_torque_max_Nm
        P[_P_BRAKE] = af.motor.brake_torque_max_Nm
        self._P = P
        R = np.zeros((n, _R_SIZE))
        for i, r in enumerate(af.rotors):
            R[i, 0:3] = r.position_B_m
            R[i, _R_KF] = r.kf_N_per_rpm2
            R[i, _R_KM] = r.km_Nm_per_rpm2
            R[i, _R_YAWSIGN] = r.yaw_sign
            R[i, _R_EFF] = 1.0
            R[i, _R_LAGINV] = 1.0 / af.motor.time_constant_s
        self._R = R
        self.ideal = bool(ideal_actuators)
        # one array for truth and auxiliary state; x and _A are views into it (never rebind)
        self._S = np.zeros(self.nx + _A_SIZE)
        self.x = self._S[:self.nx]
        self._A = self._S[self.nx:]
        self.x[6] = 1.0
        self._A[_A_ONGROUND] = 1.0
        self.step_index = 0
        self.rejected_commands = 0
        self.fault_kind = ["ok"] * n
        self._any_fault = False
        self._omega_max = float(af.motor.omega_max_rpm)
        self._zeros = None
        self.diverged: str | None = None  # the reason, once the integration has diverged

    # ------------------------------------------------------------------ state
    def reset(self, pos_N_m=(0.0, 0.0, 0.0), vel_N_m_s=(0.0, 0.0, 0.0),
              q_NB=(1.0, 0.0, 0.0, 0.0), omega_B_rad_s=(0.0, 0.0, 0.0),
              omega_rpm=None, on_ground: bool | None = None) -> None:
        x = self.x
        self.diverged = None
        x[0:3] = pos_N_m
        x[3:6] = vel_N_m_s
        q = np.asarray(q_NB, dtype=float)
        x[6:10] = q / np.linalg.norm(q)
        x[10:13] = omega_B_rad_s
        x[13:] = 0.0 if omega_rpm is None else omega_rpm
        if omega_rpm is not None:
            self._R[:, _R_TARGET] = x[13:]
        if on_ground is None:
            on_ground = x[2] >= self._P[_P_GROUND_D] - 1e-9 and np.allclose(x[3:6], 0)
        self._A[_A_ONGROUND] = 1.0 if on_ground else 0.0
        self._A[_A_ENERGY] = 0.0
        self._A[_A_PSHAFT] = motor_torques(self.x, self._P, self._R, self._A[_A_TAUM:_A_TAUM + self.n])

    def set_mass_properties(self, mass_kg: float, inertia_B_kg_m2) -> None:
        """Change the rigid body's mass and inertia from now on (a payload picked up or
        dropped: seed 002's +1 kg). Ground truth; the caller logs it. Rotor, drag and
        disturbance parameters are unchanged."""
        I = np.asarray(inertia_B_kg_m2, dtype=float)
        if not (math.isfinite(mass_kg) and mass_kg > 0):
            raise ConfigError(f"mass must be > 0 kg (got {mass_kg})")
        if I.shape != (3, 3) or not np.all(np.isfinite(I)) or np.linalg.eigvalsh(
                0.5 * (I + I.T)).min() <= 0:
            raise ConfigError("inertia must be a finite, positive definite 3x3 matrix")
        self._P[_P_MASS] = float(mass_kg)
        self._P[_P_I:_P_I + 9] = I.ravel()
        self._P[_P_IINV:_P_IINV + 9] = np.linalg.inv(I).ravel()

    @property
    def mass_kg(self) -> float:
        """The rigid body's mass now (kg)."""
        return float(self._P[_P_MASS])

    @property
    def inertia_B_kg_m2(self) -> np.ndarray:
        """The rigid body's inertia now (kg m², FRD; a copy)."""
        return self._P[_P_I:_P_I + 9].reshape(3, 3).copy()

    def set_imu_bias(self, gyro_B_rad_s, accel_B_m_s2) -> None:
        self._A[_A_BG:_A_BG + 3] = gyro_B_rad_s
        self._A[_A_BA:_A_BA + 3] = accel_B_m_s2

    @property
    def time_s(self) -> float:
        return self.step_index * self.dt_s

    @property
    def on_ground(self) -> bool:
        return self._A[_A_ONGROUND] > 0.5

    @property
    def wrecked(self) -> bool:
        return self._A[_A_LOCK] > 0.5

    @property
    def omega_rpm(self) -> np.ndarray:
        return self.x[13:]

    @property
    def motor_torque_Nm(self) -> np.ndarray:
        """τ_m per rotor (N m) at the end of the last advance (view)."""
        return self._A[_A_TAUM:_A_TAUM + self.n]

    @property
    def shaft_power_W(self) -> float:
        """Σ τ_m ω (W) at the end of the last advance."""
        return float(self._A[_A_PSHAFT])

    @property
    def shaft_energy_J(self) -> float:
        """∫ Σ τ_m ω dt since the start (J), integrated with the state."""
        return float(self._A[_A_ENERGY])

    @property
    def wind_N_m_s(self) -> np.ndarray:
        return self._A[_A_WIND:_A_WIND + 3]

    @property
    def gyro_bias(self) -> np.ndarray:
        return self._A[_A_BG:_A_BG + 3]

    @property
    def tilt_rad(self) -> float:
        return float(tilt_angle_rad(self.x[6:10]))

    @property
    def application_point_B_m(self) -> np.ndarray:
        """Where the body drag acts (body axes, m from the centre of mass): a view; tests may
        set it."""
        return self._A[_A_AP:_A_AP + 3]

    @property
    def body_drag_N_per_m2_s2(self) -> np.ndarray:
        """½ ρ C_D A per body axis (N per (m/s)²), 0 without aero (view)."""
        return self._P[_P_DRAG:_P_DRAG + 3]

    @property
    def target_rpm(self) -> np.ndarray:
        """Commanded rotor speeds (rpm) as the kernel holds them: after a tick saturated to
        [0, ω_max] (view)."""
        return self._R[:, _R_TARGET]

    @property
    def rotor_effectiveness(self) -> np.ndarray:
        """Thrust/torque factor per rotor, 1 unless a partial failure (view)."""
        return self._R[:, _R_EFF]

    @property
    def rotor_kf_N_per_rpm2(self) -> np.ndarray:
        """Thrust coefficient per rotor (view; tests zero it to isolate the body's drag)."""
        return self._R[:, _R_KF]

    @property
    def rotor_km_Nm_per_rpm2(self) -> np.ndarray:
        """Drag-torque coefficient per rotor (view; tests zero it to isolate the body's drag)."""
        return self._R[:, _R_KM]

    def gust_speed_m_s(self, t_s: float) -> float:
        """The configured gust's speed (m/s) at time t, 0 outside it or without a gust."""
        return float(gust_speed(self._P, float(t_s)))

    # ------------------------------------------------------------------ contact records
    @property
    def liftoff_count(self) -> int:
        """Lift-offs since the start (the kernel counts them)."""
        return int(self._A[_A_LO_COUNT])

    @property
    def liftoff_time_s(self) -> float:
        """Time of the last lift-off (s)."""
        return float(self._A[_A_LO_T])

    @property
    def upset_count(self) -> int:
        """Tilts past the crash tilt in the air (the kernel records the first only)."""
        return int(self._A[_A_UPSET_COUNT])

    @property
    def upset_time_s(self) -> float:
        """Time of the (first) upset (s)."""
        return float(self._A[_A_UPSET_T])

    @property
    def touchdown_count(self) -> int:
        """Touchdowns since the start, recorded or not."""
        return int(self._A[_A_TD_COUNT])

    @property
    def touchdown_pending(self) -> bool:
        """A touchdown record waits to be read (later touchdowns only count until it is)."""
        return self._A[_A_TD_PENDING] > 0.5

    def touchdown(self) -> Touchdown | None:
        """The touchdown record waiting to be read, or None; see :meth:`acknowledge_touchdown`."""
        A = self._A
        if not A[_A_TD_PENDING] > 0.5:
            return None
        return Touchdown(float(A[_A_TD_T]), float(A[_A_TD_VD]), float(A[_A_TD_SPEED]),
                         float(A[_A_TD_TILT]), bool(A[_A_TD_CRASH] > 0.5))

    def acknowledge_touchdown(self) -> None:
        """The record is read: the kernel records the next touchdown."""
        self._A[_A_TD_PENDING] = 0.0

    # ------------------------------------------------------------------ motors
    def command_rpm(self, omega_cmd_rpm) -> bool:
        """Set the commanded speeds (rpm). NaN/inf frames are rejected and counted.

        Commands are saturated to [0, ω_max] (a real ESC's range: idle is the caller's
        business, 0 means stopped) unless the ideal-actuator mode is on. Failed motors ignore
        their command (target 0), stuck motors keep their speed.
        """
        c = np.asarray(omega_cmd_rpm, dtype=float)
        if c.shape != (self.n,) or not math.isfinite(c.sum()):  # a NaN or ±inf poisons the sum
            self.rejected_commands += 1
            return False
        self._R[:, _R_TARGET] = c  # the kernel saturates to [0, ω_max] (not in the ideal mode)
        self._faulted_targets()
        return True

    def command_normalised(self, command, omega_min_rpm: float, omega_max_rpm: float) -> bool:
        """:meth:`command_rpm` of normalised motor commands (the wire contract's map,
        :func:`hexcore.wire.motor_command.command_to_rpm_scalar`) in one compiled call: the
        plant's per-tick path. Same speeds, same rejections, same counting."""
        c = np.ascontiguousarray(command, dtype=np.float64)
        if c.shape != (self.n,) or not _command_targets(c, float(omega_min_rpm),
                                                        float(omega_max_rpm), self._R):
            self.rejected_commands += 1
            return False
        self._faulted_targets()
        return True

    def _faulted_targets(self) -> None:
        """Failed motors' targets to 0, stuck motors' to their speed (after a command)."""
        if self._any_fault:
            R = self._R
            for i in range(self.n):
                kind = self.fault_kind[i]
                if kind == "off":
                    R[i, _R_TARGET] = 0.0
                elif kind == "stuck":
                    R[i, _R_TARGET] = self.x[13 + i]

    def set_fault(self, motor: int, kind: str, effectiveness: float = 1.0) -> None:
        """Apply a fault to a 1-based motor: "off", "partial", "stuck", or "ok" to repair."""
        if kind not in (*FAULT_KINDS, "ok"):
            raise ConfigError(f"fault kind {kind!r} unknown (known: {', '.join(FAULT_KINDS)}, ok)")
        self.airframe.check_motor_numbers([motor])
        i = motor - 1
        R = self._R
        tau_inv = 1.0 / self.airframe.motor.time_constant_s
        self.fault_kind[i] = kind
        self._any_fault = any(k != "ok" for k in self.fault_kind)
        R[i, _R_EFF] = 1.0
        R[i, _R_LAGINV] = tau_inv
        if kind == "off":
            R[i, _R_TARGET] = 0.0
        elif kind == "partial":
            if not 0.0 <= effectiveness <= 1.0 or not math.isfinite(effectiveness):
                raise ConfigError(f"effectiveness must be in [0, 1] (got {effectiveness})")
            R[i, _R_EFF] = effectiveness
        elif kind == "stuck":
            R[i, _R_LAGINV] = 0.0
            R[i, _R_TARGET] = self.x[13 + i]

    # ------------------------------------------------------------------ stepping
    def advance(self, n_steps: int, noise=None, out=None):
        """Run ``n_steps`` physics steps with ``noise`` (n_steps × 18 unit normals, or None
        for none). Returns (per-step records ``[x, wind]``, IMU samples ``[step, gyro, accel]``),
        both views into ``out``."""
        nx = self.nx
        n_steps = int(n_steps)
        if out is None:
            out = np.empty((n_steps, nx + OUT_EXTRA + IMU_COLS))
        elif (out.dtype != np.float64 or not out.flags.c_contiguous or out.ndim != 2
              or out.shape[0] < n_steps or out.shape[1] != nx + OUT_EXTRA + IMU_COLS):
            raise ValueError(f"out must be a C-contiguous float64 array ({n_steps}, {nx + OUT_EXTRA + IMU_COLS})")
        if noise is None:
            if self._zeros is None or self._zeros.shape[0] < n_steps:
                self._zeros = np.zeros((n_steps, NOISE_COLS))
            noise = self._zeros
        elif noise.dtype != np.float64 or not noise.flags.c_contiguous or noise.ndim != 2:
            noise = np.ascontiguousarray(noise, dtype=np.float64)
        if noise.shape[0] < n_steps or noise.shape[1] != NOISE_COLS:
            raise ValueError(f"noise must be ({n_steps}, {NOISE_COLS}) unit normals")
        if self.diverged is not None:
            raise SimulationError(self.diverged)
        m = _kernel(self._S, self._P, self._R, noise, out, self.step_index, n_steps)
        self.step_index += n_steps
        if self._A[_A_DIVERGED] != 0.0:
            self._diverged(int(self._A[_A_DIVERGED]))
        return out[:n_steps, :nx + OUT_EXTRA], out[:m, nx + OUT_EXTRA:]

    def _diverged(self, code: int):
        """The integration diverged (:data:`DIVERGED_WHY`): say how and when, refuse to go on."""
        x = self.x
        if code == 1:
            parts = [("position", x[0:3]), ("velocity", x[3:6]), ("attitude", x[6:10]),
                     ("body rate", x[10:13])]
            parts += [(f"rotor {i + 1} speed", x[13 + i:14 + i]) for i in range(self.n)]
            what = ", ".join(name for name, v in parts if not np.all(np.isfinite(v)))
        elif code == 2:
            what = "[" + ", ".join(f"{w:.3g}" for w in x[13:]) + "]"
        else:
            what = f"{np.linalg.norm(x[10:13]):.3g}"
        why = DIVERGED_WHY[code].format(what=what, wmax=self._omega_max,
                                        lim=1.0 / (STEPS_PER_TIME_SCALE * self.dt_s))
        self.diverged = (f"simulation diverged by t = {self.time_s:.3f} s: {why} (RK4 at "
                         f"{1 / self.dt_s:g} Hz, airframe "
                         f"{self.airframe.source or self.airframe.name}); the run is stopped")
        raise SimulationError(self.diverged)

    def wrench_B(self) -> np.ndarray:
        """Body wrench [Mx, My, Mz, Fx, Fy, Fz] (FRD) of the current state, gravity excluded."""
        wind = np.zeros(3)
        ap = self._A[_A_AP:_A_AP + 3].copy()
        return body_wrench(self.x, self._P, self._R, wind, ap)

    def derivative(self, x=None, t: float = 0.0) -> np.ndarray:
        """ẋ at state x (default the current one) with the wind held at its current state."""
        x = self.x if x is None else np.asarray(x, dtype=float)
        wind = np.empty(3)
        wind_at(self._P, self._A, t, wind)
        fext = np.empty(3)
        mext = np.empty(3)
        disturbance_force_moment(self._P, t, fext, mext)
        return rhs_python(x, self._P, self._R, wind, self._A[_A_AP:_A_AP + 3].copy(), fext, mext)
