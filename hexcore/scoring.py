"""Flight metrics: pure maths on time series (numpy arrays in, numbers out), no I/O.

The one home of the figures every scorer reports, so that the MAVSDK mission's scores
(:mod:`mission.scoring`, from the truth log or the mission's telemetry), the in-process
harness (:func:`hexftc.harness.fly_failure`) and ``hexftc sim`` (:mod:`sitl_plant.simcli`)
compute a tilt, an RMS or a detection latency the same way. Callers choose the windows
(which samples count) and the output units; nothing here knows a file, a vehicle or a
process.

Conventions: positions are local NED (m), ``(N, 3)``; times in one unit per call (s, or
integer µs where a caller keeps them exact); angles in radians unless the name says deg.
An empty window gives NaN (or None where stated), never an exception.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.frames import tilt_angle_rad, tilt_from_euler_rad

__all__ = [
    "rms", "max_abs", "finite_max", "first_hold_time",
    "circle_cross_track_m", "circle_height_error_m", "circle_path_error_m", "distance_m",
    "tilt_deg", "tilt_from_euler_deg", "yaw_error_deg", "yaw_rate_deg_s",
    "altitude_loss_m", "impact_speed_m_s", "first_at_or_after", "detection_latency",
    "min_headroom_rpm",
    "seed003_first_unstable", "seed003_episode", "seed003_aggregate",
]


# --------------------------------------------------------------------------- reductions
def rms(x) -> float:
    """Root mean square; NaN for no samples."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


def max_abs(x) -> float:
    """Largest magnitude; NaN for no samples."""
    x = np.asarray(x, dtype=float)
    return float(np.max(np.abs(x))) if x.size else math.nan


def finite_max(x) -> float:
    """Largest finite value; NaN when there is none."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.max(x)) if x.size else math.nan


def first_hold_time(t_s, ok, hold_s: float) -> float | None:
    """First time from which ``ok`` stays true for at least ``hold_s`` (None if never).

    A run of true samples counts when its last sample is ``hold_s`` or more after its first;
    a run that reaches the end of the series counts only if it is that long too.
    """
    t_s = np.asarray(t_s, dtype=float)
    ok = np.asarray(ok, dtype=bool)
    start = None
    for i in range(t_s.size):
        if ok[i]:
            if start is None:
                start = i
            if t_s[i] - t_s[start] >= hold_s:
                return float(t_s[start])
        else:
            start = None
    return None


# --------------------------------------------------------------------------- path errors
def circle_cross_track_m(pos_N_m, center_N_m, radius_m: float) -> np.ndarray:
    """Signed horizontal distance from a horizontal circle (m): ρ − r, positive outside.
    One position (3,) or many (N, 3)."""
    p = np.asarray(pos_N_m, dtype=float)
    c = center_N_m
    return np.hypot(p[..., 0] - c[0], p[..., 1] - c[1]) - radius_m


def circle_height_error_m(pos_N_m, center_N_m) -> np.ndarray:
    """Height above the circle's plane (m), positive above."""
    p = np.asarray(pos_N_m, dtype=float)
    return center_N_m[2] - p[..., 2]


def circle_path_error_m(pos_N_m, center_N_m, radius_m: float) -> np.ndarray:
    """Distance from the circle (m): hypot(cross-track, height error)."""
    return np.hypot(circle_cross_track_m(pos_N_m, center_N_m, radius_m),
                    circle_height_error_m(pos_N_m, center_N_m))


def distance_m(pos_N_m, point_N_m) -> np.ndarray:
    """Distance of each position (N, 3) from a point (m)."""
    p = np.asarray(pos_N_m, dtype=float)
    return np.linalg.norm(p - np.asarray(point_N_m, dtype=float), axis=-1)


# --------------------------------------------------------------------------- attitude
def tilt_deg(q_NB) -> np.ndarray:
    """Tilt (deg) of each attitude quaternion (N, 4) (w, x, y, z): hexcore.frames.tilt_angle_rad.
    Each row is normalised first (a logged quaternion is rounded, so its norm is not 1)."""
    q = np.asarray(q_NB, dtype=float).reshape(-1, 4)
    n = np.linalg.norm(q, axis=1, keepdims=True)
    q = np.divide(q, n, out=np.full_like(q, np.nan), where=n > 0)
    return np.degrees(np.array([tilt_angle_rad(x) for x in q], dtype=float))


def tilt_from_euler_deg(roll_deg, pitch_deg) -> np.ndarray:
    """Tilt (deg) from roll and pitch in degrees: hexcore.frames.tilt_from_euler_rad."""
    return np.degrees(tilt_from_euler_rad(np.radians(roll_deg), np.radians(pitch_deg)))


def yaw_error_deg(yaw_rad, spec_rad) -> np.ndarray:
    """|yaw − specification| wrapped to [0°, 180°]."""
    d = np.asarray(yaw_rad, dtype=float) - np.asarray(spec_rad, dtype=float)
    return np.degrees(np.abs(np.arctan2(np.sin(d), np.cos(d))))


def yaw_rate_deg_s(t_s, yaw_rad) -> np.ndarray:
    """Yaw rate (deg/s) by differentiating the unwrapped yaw over its finite samples; NaN
    where the yaw is not finite, everywhere with fewer than three finite samples."""
    t = np.asarray(t_s, dtype=float)
    yaw = np.asarray(yaw_rad, dtype=float)
    ok = np.isfinite(yaw)
    rate = np.full_like(yaw, np.nan)
    if np.count_nonzero(ok) > 2:
        rate[ok] = np.degrees(np.gradient(np.unwrap(yaw[ok]), t[ok]))
    return rate


# --------------------------------------------------------------------------- events
def altitude_loss_m(pos_down_m, ref_down_m: float) -> float:
    """Largest drop below a reference (m): max(down − ref_down) over the samples given."""
    return float(np.max(np.asarray(pos_down_m, dtype=float) - ref_down_m))


def impact_speed_m_s(t_s, vel_N_m_s, t_touch_s: float, window_s: float = 0.3) -> float:
    """Largest speed in the ``window_s`` before a touchdown at ``t_touch_s`` (the impact
    speed); the sample nearest the touchdown when none falls in the window."""
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(vel_N_m_s, dtype=float).reshape(-1, 3)
    m = (t >= t_touch_s - window_s) & (t <= t_touch_s)
    if not np.any(m):
        m = np.zeros(t.size, dtype=bool)
        m[int(np.argmin(np.abs(t - t_touch_s)))] = True
    return float(np.max(np.linalg.norm(v[m], axis=1)))


def first_at_or_after(t0, times):
    """The earliest of ``times`` at or after ``t0`` (None if none)."""
    later = [t for t in times if t >= t0]
    return min(later) if later else None


def detection_latency(fault_t, detection_t):
    """Detection time minus fault time, in their unit (None when either is missing)."""
    if fault_t is None or detection_t is None:
        return None
    return detection_t - fault_t


# --------------------------------------------------------------------------- motors
def min_headroom_rpm(omega_rpm, omega_min_rpm: float, omega_max_rpm: float,
                     exclude=(), running_above_rpm: float = 500.0) -> float:
    """Smallest distance of a running motor from its speed limits over the samples (rpm).

    ``omega_rpm`` (N, n); motors in ``exclude`` (0-based, e.g. the failed ones) and any at or
    below ``running_above_rpm`` do not count. At each sample the headroom is
    min(ω_max − max ω, min ω − ω_min) over the running motors; NaN when no sample has one.
    """
    w = np.asarray(omega_rpm, dtype=float).reshape(len(omega_rpm), -1) if len(omega_rpm) \
        else np.zeros((0, 1))
    run = w > running_above_rpm
    for i in exclude:
        run[:, i] = False
    rows = np.any(run, axis=1)
    if not np.any(rows):
        return math.nan
    w, run = w[rows], run[rows]
    top = omega_max_rpm - np.where(run, w, -np.inf).max(axis=1)
    bottom = np.where(run, w, np.inf).min(axis=1) - omega_min_rpm
    return float(np.min(np.minimum(top, bottom)))


# --------------------------------------------------------------------------- seed 003
def seed003_first_unstable(pos_err_N_m, tilt_rad, threshold_m: float,
                           tilt_limit_rad: float = math.pi / 2) -> int | None:
    """Index of the first sample at which seed 003's episode is unstable (Section IV-A): the
    centre of mass ``threshold_m`` or more from its reference (15 m; 20 m for the Loose set),
    or roll or pitch beyond π/2 — the tilt ``arccos(cos φ cos θ)`` (eq. 72) beyond π/2, which
    is the same condition for ZYX angles. ``None`` when the window stays stable."""
    e = np.asarray(pos_err_N_m, dtype=float).reshape(-1, 3)
    t = np.asarray(tilt_rad, dtype=float).ravel()
    bad = (np.linalg.norm(e, axis=1) >= threshold_m) | (t > tilt_limit_rad) | ~np.isfinite(t)
    i = np.flatnonzero(bad)
    return int(i[0]) if i.size else None


def seed003_episode(t_s, pos_err_N_m, tilt_rad, yaw_err_rad, shaft_energy_J,
                    threshold_m: float) -> dict:
    """One episode's metrics, seed 003 eqs. 63-72, from samples over the episode.

    ``pos_err_N_m``: (N, 3) position minus the reference (NED, m); ``tilt_rad`` eq. 72's
    ``η_xy``; ``yaw_err_rad`` ``ψ − ψ_0`` wrapped; ``shaft_energy_J`` the cumulative
    ``∫ Σ n τ dt`` (J). Returns ``stable`` (bool), ``power_W`` (eq. 64: energy over the
    window's duration), ``r_xy_m`` (eq. 66, max horizontal distance), ``r_z_m`` (eq. 67),
    ``eta_xy_deg`` (eq. 70), ``eta_z_deg`` (eq. 71) over the window, cut at the first unstable
    sample when there is one."""
    t = np.asarray(t_s, dtype=float).ravel()
    e = np.asarray(pos_err_N_m, dtype=float).reshape(-1, 3)
    tilt = np.asarray(tilt_rad, dtype=float).ravel()
    yaw = np.asarray(yaw_err_rad, dtype=float).ravel()
    en = np.asarray(shaft_energy_J, dtype=float).ravel()
    k = seed003_first_unstable(e, tilt, threshold_m)
    end = t.size if k is None else k + 1
    nan = math.nan
    if end < 1:
        return {"stable": False, "power_W": nan, "r_xy_m": nan, "r_z_m": nan,
                "eta_xy_deg": nan, "eta_z_deg": nan}
    dur = t[end - 1] - t[0]
    return {
        "stable": k is None,
        "power_W": float((en[end - 1] - en[0]) / dur) if dur > 0 else nan,
        "r_xy_m": float(np.max(np.hypot(e[:end, 0], e[:end, 1]))),
        "r_z_m": float(np.max(np.abs(e[:end, 2]))),
        "eta_xy_deg": float(np.degrees(np.max(tilt[:end]))),
        "eta_z_deg": float(np.degrees(np.max(np.abs(yaw[:end])))),
    }


def seed003_aggregate(episodes) -> dict:
    """Seed 003 eqs. 63, 65, 69, 73 over a list of :func:`seed003_episode` dicts: the
    stability percentage ``100 N_s / N_e`` and each metric's mean over the stable episodes
    (NaN when none is stable), with ``n_episodes`` and ``n_stable``."""
    eps = list(episodes)
    stable = [e for e in eps if e["stable"]]
    out = {"n_episodes": len(eps), "n_stable": len(stable),
           "stability_pct": 100.0 * len(stable) / len(eps) if eps else math.nan}
    for key in ("power_W", "r_xy_m", "r_z_m", "eta_xy_deg", "eta_z_deg"):
        vals = [e[key] for e in stable]
        out[key] = float(np.mean(vals)) if vals else math.nan
    return out
