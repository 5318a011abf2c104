"""Small compiled kernels of the estimator: nominal strapdown propagation at the IMU rate.

Plain scalar code (numba-compiled through :func:`hexcore.jit.njit` when available). The
estimator calls :func:`propagate_nominal` once per control tick with all the tick's IMU
samples; the covariance is propagated once per tick with the tick's mean rates.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.frames import quat_from_rotvec, quat_multiply, quat_to_dcm
from hexcore.jit import njit


@njit
def _quat_exp(rx, ry, rz):
    rv = np.empty(3)
    rv[0] = rx
    rv[1] = ry
    rv[2] = rz
    return quat_from_rotvec(rv)


@njit
def propagate_nominal(p, v, q, bg, ba, gyro, accel, dts, g):
    """Strapdown integration of the nominal state over a tick's IMU samples.

    ``gyro``/``accel`` are (k, 3) body-frame samples (rad/s, m/s², each the mean over its
    interval ``dts[j]`` in s), ``bg``/``ba`` the current bias estimates. Returns the new
    ``(p, v, q)`` and the tick means ``(omega_B, f_B, f_N, dt_total)`` of the bias-corrected
    rate, specific force in body and world axes, which the covariance propagation uses.
    """
    p = p.copy()
    v = v.copy()
    q = q.copy()
    om_sum = np.zeros(3)
    f_sum = np.zeros(3)
    fN_sum = np.zeros(3)
    T = 0.0
    for j in range(gyro.shape[0]):
        dt = dts[j]
        wx = gyro[j, 0] - bg[0]
        wy = gyro[j, 1] - bg[1]
        wz = gyro[j, 2] - bg[2]
        fx = accel[j, 0] - ba[0]
        fy = accel[j, 1] - ba[1]
        fz = accel[j, 2] - ba[2]
        # specific force rotated with the attitude at the middle of the interval
        qm = quat_multiply(q, _quat_exp(0.5 * wx * dt, 0.5 * wy * dt, 0.5 * wz * dt))
        R = quat_to_dcm(qm)
        aN0 = R[0, 0] * fx + R[0, 1] * fy + R[0, 2] * fz
        aN1 = R[1, 0] * fx + R[1, 1] * fy + R[1, 2] * fz
        aN2 = R[2, 0] * fx + R[2, 1] * fy + R[2, 2] * fz
        fN_sum[0] += aN0 * dt
        fN_sum[1] += aN1 * dt
        fN_sum[2] += aN2 * dt
        aN2 += g
        p[0] += v[0] * dt + 0.5 * aN0 * dt * dt
        p[1] += v[1] * dt + 0.5 * aN1 * dt * dt
        p[2] += v[2] * dt + 0.5 * aN2 * dt * dt
        v[0] += aN0 * dt
        v[1] += aN1 * dt
        v[2] += aN2 * dt
        q = quat_multiply(q, _quat_exp(wx * dt, wy * dt, wz * dt))
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        for i in range(4):
            q[i] /= n
        om_sum[0] += wx * dt
        om_sum[1] += wy * dt
        om_sum[2] += wz * dt
        f_sum[0] += fx * dt
        f_sum[1] += fy * dt
        f_sum[2] += fz * dt
        T += dt
    if T > 0.0:
        for i in range(3):
            om_sum[i] /= T
            f_sum[i] /= T
            fN_sum[i] /= T
    return p, v, q, om_sum, f_sum, fN_sum, T


@njit
def error_transition(R, omega_B, f_B, dt, F):
    """Fill the 16×16 error-state transition F = I + A·dt (first order, body attitude error).

    Error state: δp, δv (NED), δθ (body), δb_g, δb_a (body), δb_baro. ``F`` must arrive as the
    identity; only the blocks that change are written.
    """
    # δp' = δv
    for i in range(3):
        F[i, 3 + i] = dt
    # δv' = -R [f]x δθ - R δb_a
    sx = np.zeros((3, 3))
    sx[0, 1] = -f_B[2]
    sx[0, 2] = f_B[1]
    sx[1, 0] = f_B[2]
    sx[1, 2] = -f_B[0]
    sx[2, 0] = -f_B[1]
    sx[2, 1] = f_B[0]
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += R[i, k] * sx[k, j]
            F[3 + i, 6 + j] = -acc * dt
            F[3 + i, 12 + j] = -R[i, j] * dt
    # δθ' = -[ω]x δθ - δb_g  (exact rotation over the tick for the first term)
    Rw = quat_to_dcm(_quat_exp(-omega_B[0] * dt, -omega_B[1] * dt, -omega_B[2] * dt))
    for i in range(3):
        for j in range(3):
            F[6 + i, 6 + j] = Rw[i, j]
        F[6 + i, 9 + i] = -dt
    return F
