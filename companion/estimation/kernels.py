"""Compiled kernels of the estimator (numba through :func:`hexcore.jit.njit` when available).

Plain scalar code that runs unchanged without numba (``HEXFTC_NUMBA=0``). Both backends use
:func:`propagate_nominal` (strapdown over a tick's IMU samples) and :func:`error_transition`;
the rest — IMU sample checks, covariance propagation, the delayed-fusion history and the gated
measurement updates — is the compiled backend's (:mod:`companion.estimation.compiled`), the
arithmetic of the filterpy reference (:class:`companion.estimation.ekf.FilterpyEkf`) over
preallocated arrays. The covariance is propagated once per tick with the tick's mean rates.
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


# ---------------------------------------------------------------------------------------------
# The compiled backend (companion.estimation.compiled): the filterpy reference's arithmetic
# over preallocated arrays. Nominal state x (20): p_N (0:3), v_N (3:6), q_NB (6:10),
# b_g (10:13), b_a (13:16), b_baro (16), d_gps (17:20); the error state's layout is ekf.py's
# (N_ERR = 19, its indices written out below as in error_transition).

XP, XV, XQ, XBG, XBA, XBB, XGD = 0, 3, 6, 10, 13, 16, 17
N_NOM = 20
#: codes of the update kernels (what the shell counts)
FUSED, GATED, REJECTED = 0, 1, 2


@njit
def select_imu(t, gyro, accel, k, last_us, nominal_dt, dts):
    """Keep the finite samples strictly newer than everything seen (``last_us`` and earlier
    kept ones), moved to the front of ``t``/``gyro``/``accel``; their intervals into ``dts``
    (the first one nominal when nothing was seen, every one clipped to 5 nominal intervals).
    Returns how many were kept."""
    n = 0
    last = last_us
    for j in range(k):
        ok = True
        for i in range(3):
            if not (math.isfinite(gyro[j, i]) and math.isfinite(accel[j, i])):
                ok = False
        if not ok or t[j] <= last:
            continue
        last = t[j]
        if n != j:
            t[n] = t[j]
            for i in range(3):
                gyro[n, i] = gyro[j, i]
                accel[n, i] = accel[j, i]
        n += 1
    prev = last_us
    for j in range(n):
        dt = (t[j] - prev) * 1e-6
        if j == 0 and last_us < 0:
            dt = nominal_dt
        dts[j] = min(max(dt, 0.0), 5 * nominal_dt)
        prev = t[j]
    return n


@njit
def predict(x, P, F, Q, gyro, accel, dts, n, g, noise, out):
    """Strapdown over the ``n`` kept samples, then P ← F P Fᵀ + Q (error state, once per tick).

    ``noise``: densities² (accel, gyro, gyro bias, accel bias, baro bias), the GPS drift's
    variance and time constant. ``out`` (12) receives ω_B and f_B of the last sample and the
    tick means (all bias-corrected). ``F``, ``Q`` are scratch (19×19)."""
    g_k = gyro[:n]
    a_k = accel[:n]
    q0 = x[XQ:XQ + 4].copy()
    bg = x[XBG:XBG + 3]
    ba = x[XBA:XBA + 3]
    p, v, q, om, fB, _fN, T = propagate_nominal(x[XP:XP + 3], x[XV:XV + 3], q0, bg, ba, g_k,
                                                a_k, dts[:n], g)
    rv = np.empty(3)
    for i in range(3):
        rv[i] = 0.5 * om[i] * T
    R_mid = quat_to_dcm(quat_multiply(q0, quat_from_rotvec(rv)))
    for i in range(3):
        x[XP + i] = p[i]
        x[XV + i] = v[i]
        out[i] = gyro[n - 1, i] - bg[i]
        out[3 + i] = accel[n - 1, i] - ba[i]
        out[6 + i] = om[i]
        out[9 + i] = fB[i]
    for i in range(4):
        x[XQ + i] = q[i]
    F[:, :] = 0.0
    for i in range(F.shape[0]):
        F[i, i] = 1.0
    error_transition(R_mid, om, fB, T, F)
    Q[:, :] = 0.0
    ga = noise[0] * T
    gg = noise[1] * T
    for i in range(3):
        Q[3 + i, 3 + i] = ga
        Q[6 + i, 6 + i] = gg
        Q[9 + i, 9 + i] = noise[2] * T
        Q[12 + i, 12 + i] = noise[3] * T
    Q[15, 15] = noise[4] * T
    phi = math.exp(-T / noise[6])
    for i in range(3):
        F[16 + i, 16 + i] = phi
        Q[16 + i, 16 + i] = noise[5] * (1.0 - phi * phi)
        x[XGD + i] *= phi
    _propagate_covariance(P, F, Q)


@njit
def _propagate_covariance(P, F, Q):
    """P ← F P Fᵀ + Q, skipping F's zeros (F is the identity but for a few blocks)."""
    n = P.shape[0]
    FP = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            f = F[i, k]
            if f != 0.0:
                for j in range(n):
                    FP[i, j] += f * P[k, j]
    for i in range(n):
        for j in range(n):
            P[i, j] = Q[i, j]
    for j in range(n):
        for k in range(n):
            f = F[j, k]
            if f != 0.0:
                for i in range(n):
                    P[i, j] += FP[i, k] * f


@njit
def push_history(hist_t, hist_p, hist_v, i, t_us, x):
    """Store the nominal (p, v) at ``t_us`` in ring slot ``i``; returns the next slot."""
    hist_t[i] = t_us
    for k in range(3):
        hist_p[i, k] = x[XP + k]
        hist_v[i, k] = x[XV + k]
    return (i + 1) % hist_t.shape[0]


@njit
def history_at(hist_t, hist_p, hist_v, t_us, now_us, x, out):
    """Nominal (p, v) at ``t_us`` (linear interpolation between the stored ticks) into
    ``out[0:6]`` and the lag ``now − t`` in s into ``out[6]``; False if outside the buffer."""
    lo = -1  # newest stored time ≤ t_us
    hi = -1  # oldest stored time ≥ t_us
    tmin = -1
    tmax = -1
    for k in range(hist_t.shape[0]):
        tk = hist_t[k]
        if tk < 0:
            continue
        if tmin < 0 or tk < hist_t[tmin]:
            tmin = k
        if tmax < 0 or tk > hist_t[tmax]:
            tmax = k
        if tk <= t_us and (lo < 0 or tk > hist_t[lo]):
            lo = k
        if tk >= t_us and (hi < 0 or tk < hist_t[hi]):
            hi = k
    if tmax < 0:
        return False
    if t_us > hist_t[tmax]:
        for k in range(3):
            out[k] = x[XP + k]
            out[3 + k] = x[XV + k]
        out[6] = 0.0
        return True
    if t_us < hist_t[tmin]:
        return False
    if hist_t[hi] == t_us:
        for k in range(3):
            out[k] = hist_p[hi, k]
            out[3 + k] = hist_v[hi, k]
        out[6] = (now_us - hist_t[hi]) * 1e-6
        return True
    a = (t_us - hist_t[lo]) / (hist_t[hi] - hist_t[lo])
    for k in range(3):
        out[k] = (1 - a) * hist_p[lo, k] + a * hist_p[hi, k]
        out[3 + k] = (1 - a) * hist_v[lo, k] + a * hist_v[hi, k]
    out[6] = (now_us - t_us) * 1e-6
    return True


@njit
def _invert(S, m, Si):
    """Si ← S⁻¹ for m = 1 or 3 (cofactors); False when S is singular."""
    if m == 1:
        if S[0, 0] == 0.0:
            return False
        Si[0, 0] = 1.0 / S[0, 0]
        return True
    c00 = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
    c01 = S[1, 2] * S[2, 0] - S[1, 0] * S[2, 2]
    c02 = S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]
    det = S[0, 0] * c00 + S[0, 1] * c01 + S[0, 2] * c02
    if det == 0.0:
        return False
    Si[0, 0] = c00 / det
    Si[1, 0] = c01 / det
    Si[2, 0] = c02 / det
    Si[0, 1] = (S[0, 2] * S[2, 1] - S[0, 1] * S[2, 2]) / det
    Si[1, 1] = (S[0, 0] * S[2, 2] - S[0, 2] * S[2, 0]) / det
    Si[2, 1] = (S[0, 1] * S[2, 0] - S[0, 0] * S[2, 1]) / det
    Si[0, 2] = (S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]) / det
    Si[1, 2] = (S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]) / det
    Si[2, 2] = (S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]) / det
    return True


@njit
def gated_update(x, P, hist_p, hist_v, y, H, R, gate, force, nis_out):
    """One gated EKF update with innovation ``y`` (m = 1 or 3), Jacobian ``H`` (m×19) and
    noise ``R``: the NIS yᵀS⁻¹y into ``nis_out[0]``; beyond ``gate`` (unless ``force``) the
    state is left alone (GATED). Otherwise δx = K y is injected into the nominal state and the
    delayed-fusion history, and P takes the Joseph form (I−KH) P (I−KH)ᵀ + K R Kᵀ, expanded
    as P − K(HP) − (PHᵀ)Kᵀ + K S Kᵀ over the m rows of H. REJECTED when S is singular."""
    m = y.shape[0]
    n = P.shape[0]
    PHt = np.zeros((n, m))
    HP = np.zeros((m, n))
    for i in range(n):
        for k in range(n):
            pik = P[i, k]
            pki = P[k, i]
            for r in range(m):
                h = H[r, k]
                if h != 0.0:
                    PHt[i, r] += pik * h
                    HP[r, i] += h * pki
    S = np.empty((m, m))
    for r in range(m):
        for c in range(m):
            acc = 0.0
            for k in range(n):
                acc += H[r, k] * PHt[k, c]
            S[r, c] = acc + R[r, c]
    Si = np.empty((m, m))
    if not _invert(S, m, Si):
        return REJECTED
    nis = 0.0
    for r in range(m):
        acc = 0.0
        for c in range(m):
            acc += Si[r, c] * y[c]
        nis += y[r] * acc
    nis_out[0] = nis
    if not force and nis > gate:
        return GATED
    K = np.zeros((n, m))
    for i in range(n):
        for c in range(m):
            acc = 0.0
            for r in range(m):
                acc += PHt[i, r] * Si[r, c]
            K[i, c] = acc
    dx = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for r in range(m):
            acc += K[i, r] * y[r]
        dx[i] = acc
    KS = np.zeros((n, m))
    for i in range(n):
        for c in range(m):
            acc = 0.0
            for r in range(m):
                acc += K[i, r] * S[r, c]
            KS[i, c] = acc
    for i in range(n):
        for j in range(n):
            acc = P[i, j]
            for r in range(m):
                acc += KS[i, r] * K[j, r] - K[i, r] * HP[r, j] - PHt[i, r] * K[j, r]
            P[i, j] = acc
    inject(x, hist_p, hist_v, dx)
    return FUSED


@njit
def inject(x, hist_p, hist_v, dx):
    """Nominal state ⊕ error δx (multiplicative attitude), history shifted with it."""
    for i in range(3):
        x[XP + i] += dx[i]
        x[XV + i] += dx[3 + i]
        x[XBG + i] += dx[9 + i]
        x[XBA + i] += dx[12 + i]
        x[XGD + i] += dx[16 + i]
    x[XBB] += dx[15]
    q = quat_multiply(x[XQ:XQ + 4], quat_from_rotvec(dx[6:9]))
    for i in range(4):
        x[XQ + i] = q[i]
    for k in range(hist_p.shape[0]):
        for i in range(3):
            hist_p[k, i] += dx[i]
            hist_v[k, i] += dx[3 + i]


@njit
def fuse_mag(x, P, hist_p, hist_v, m_B, m_N, R, gate, H, y, nis_out):
    """Magnetometer update: body field ``m_B`` against the earth field ``m_N`` rotated into
    body axes, Jacobian [h]× on δθ. REJECTED when not finite or its norm is off by > ×3/÷10.
    ``H`` (3×19), ``y`` (3) are scratch."""
    nb = 0.0
    nn = 0.0
    for i in range(3):
        if not math.isfinite(m_B[i]):
            return REJECTED
        nb += m_B[i] * m_B[i]
        nn += m_N[i] * m_N[i]
    ratio = math.sqrt(nb) / math.sqrt(nn)
    if not (0.1 < ratio < 3):
        return REJECTED
    Rb = quat_to_dcm(x[XQ:XQ + 4])
    h = np.empty(3)
    for i in range(3):
        h[i] = Rb[0, i] * m_N[0] + Rb[1, i] * m_N[1] + Rb[2, i] * m_N[2]
        y[i] = m_B[i] - h[i]
    H[:, :] = 0.0
    H[0, 7] = -h[2]
    H[0, 8] = h[1]
    H[1, 6] = h[2]
    H[1, 8] = -h[0]
    H[2, 6] = -h[1]
    H[2, 7] = h[0]
    return gated_update(x, P, hist_p, hist_v, y, H, R, gate, False, nis_out)


@njit
def fuse_baro(x, P, hist_p, hist_v, z, R, gate, H, y, nis_out):
    """Barometric height over home ``z`` (m) against −p_D + b_baro. ``H`` (1×19), ``y`` (1)
    are scratch."""
    y[0] = z - (-x[XP + 2] + x[XBB])
    H[:, :] = 0.0
    H[0, 2] = -1.0
    H[0, 15] = 1.0
    return gated_update(x, P, hist_p, hist_v, y, H, R, gate, False, nis_out)
