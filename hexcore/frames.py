"""Frames, quaternions and geodetic conversion: the only place conventions are decided.

- World frame NED (north, east, down), body frame FRD (forward, right, down), as MAVLink and
  PX4 use. Vectors carry their frame in their name: ``vel_N_m_s``, ``gyro_B_rad_s``.
- Quaternions are Hamilton, scalar first ``(w, x, y, z)`` exactly as MAVLink's ATTITUDE_QUATERNION,
  and rotate body vectors into the world: ``v_N = R_NB(q) @ v_B``. scipy's Rotation uses
  ``(x, y, z, w)``: convert only with :func:`quat_to_scipy` / :func:`quat_from_scipy`.
- Euler angles are Tait-Bryan ZYX (yaw ψ, then pitch θ, then roll φ): ``R_NB = Rz(ψ)Ry(θ)Rx(φ)``,
  seed 000 eq. 2.1's B read in NED/FRD.
- Local NED positions relate to latitude/longitude through PX4's azimuthal equidistant map
  projection around a reference point (home); altitudes are metres above mean sea level and
  ``down = -(alt - alt_ref)``.

The small kernels are numba-compiled when numba is present (see :mod:`hexcore.jit`) so the
plant's integrator and the companion's estimator can call them from compiled code; they run
unchanged as plain Python otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.jit import njit

EARTH_RADIUS_M = 6371000.0  # PX4's CONSTANTS_RADIUS_OF_EARTH


# --------------------------------------------------------------------------- quaternions
@njit
def quat_normalize(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    out = np.empty(4)
    if q[0] < 0.0:  # keep w >= 0 so equal rotations compare equal
        n = -n
    for i in range(4):
        out[i] = q[i] / n
    return out


@njit
def quat_multiply(p, q):
    """Hamilton product p ⊗ q (apply q first, then p)."""
    out = np.empty(4)
    out[0] = p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3]
    out[1] = p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2]
    out[2] = p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1]
    out[3] = p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]
    return out


@njit
def quat_conjugate(q):
    out = np.empty(4)
    out[0] = q[0]
    out[1] = -q[1]
    out[2] = -q[2]
    out[3] = -q[3]
    return out


@njit
def quat_to_dcm(q):
    """R_NB from a unit quaternion (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R = np.empty((3, 3))
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - w * z)
    R[0, 2] = 2.0 * (x * z + w * y)
    R[1, 0] = 2.0 * (x * y + w * z)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - w * x)
    R[2, 0] = 2.0 * (x * z - w * y)
    R[2, 1] = 2.0 * (y * z + w * x)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return R


@njit
def dcm_to_quat(R):
    """Unit quaternion (w >= 0) from a rotation matrix R_NB (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    q = np.empty(4)
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q[0] = 0.25 * s
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2.0
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2.0
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2.0
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = 0.25 * s
    return quat_normalize(q)


@njit
def quat_rotate(q, v_B):
    """v_N = R_NB(q) v_B."""
    R = quat_to_dcm(q)
    out = np.empty(3)
    for i in range(3):
        out[i] = R[i, 0] * v_B[0] + R[i, 1] * v_B[1] + R[i, 2] * v_B[2]
    return out


@njit
def quat_rotate_inverse(q, v_N):
    """v_B = R_NB(q)^T v_N."""
    R = quat_to_dcm(q)
    out = np.empty(3)
    for i in range(3):
        out[i] = R[0, i] * v_N[0] + R[1, i] * v_N[1] + R[2, i] * v_N[2]
    return out


@njit
def quat_from_euler(roll_rad, pitch_rad, yaw_rad):
    """q for R_NB = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    q = np.empty(4)
    q[0] = cr * cp * cy + sr * sp * sy
    q[1] = sr * cp * cy - cr * sp * sy
    q[2] = cr * sp * cy + sr * cp * sy
    q[3] = cr * cp * sy - sr * sp * cy
    return quat_normalize(q)


@njit
def euler_from_quat(q):
    """(roll, pitch, yaw) in radians, ZYX; pitch clamped to ±π/2 at the singularity."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    s = max(-1.0, min(1.0, s))
    pitch = math.asin(s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    out = np.empty(3)
    out[0] = roll
    out[1] = pitch
    out[2] = yaw
    return out


@njit
def quat_from_rotvec(rv):
    """Exponential map: rotation vector (axis·angle, rad) to a unit quaternion."""
    th = math.sqrt(rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2])
    q = np.empty(4)
    if th < 1e-9:
        q[0] = 1.0
        q[1] = 0.5 * rv[0]
        q[2] = 0.5 * rv[1]
        q[3] = 0.5 * rv[2]
        return quat_normalize(q)
    s = math.sin(0.5 * th) / th
    q[0] = math.cos(0.5 * th)
    q[1] = rv[0] * s
    q[2] = rv[1] * s
    q[3] = rv[2] * s
    return q


@njit
def quat_to_rotvec(q):
    """Logarithmic map: unit quaternion to rotation vector (rad), angle in [0, π]."""
    w = q[0]
    sgn = 1.0 if w >= 0.0 else -1.0
    vx, vy, vz = sgn * q[1], sgn * q[2], sgn * q[3]
    w = abs(w)
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    out = np.empty(3)
    if s < 1e-12:
        out[0] = 2.0 * vx
        out[1] = 2.0 * vy
        out[2] = 2.0 * vz
        return out
    ang = 2.0 * math.atan2(s, w)
    out[0] = vx / s * ang
    out[1] = vy / s * ang
    out[2] = vz / s * ang
    return out


@njit
def tilt_angle_rad(q):
    """Angle between body z (down) and world down: 0 level, π/2 on its side, π inverted."""
    R22 = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])
    return math.acos(max(-1.0, min(1.0, R22)))


def tilt_from_dcm_rad(R_NB) -> float:
    """:func:`tilt_angle_rad` from the rotation matrix: acos(R_NB[2, 2])."""
    return math.acos(max(-1.0, min(1.0, float(R_NB[2][2]))))


def tilt_from_euler_rad(roll_rad, pitch_rad):
    """:func:`tilt_angle_rad` from ZYX Euler angles (scalars or arrays, NaN passes through):
    R22 = cos φ cos θ, so the tilt is acos(cos φ cos θ), whatever the yaw."""
    c = np.cos(roll_rad) * np.cos(pitch_rad)
    return np.arccos(np.clip(c, -1.0, 1.0))


def quat_to_scipy(q_wxyz) -> np.ndarray:
    """(w, x, y, z) → scipy's (x, y, z, w)."""
    q = np.asarray(q_wxyz, dtype=float)
    return np.array([q[1], q[2], q[3], q[0]])


def quat_from_scipy(q_xyzw) -> np.ndarray:
    """scipy's (x, y, z, w) → (w, x, y, z) with w >= 0."""
    q = np.asarray(q_xyzw, dtype=float)
    return quat_normalize(np.array([q[3], q[0], q[1], q[2]]))


def skew(v) -> np.ndarray:
    """Cross-product matrix: skew(a) @ b == np.cross(a, b)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def wrap_pi(a: float) -> float:
    """Wrap an angle to (-π, π]."""
    return math.atan2(math.sin(a), math.cos(a))


# --------------------------------------------------------------------------- geodetic
class LocalProjection:
    """PX4's azimuthal equidistant projection between (lat, lon, alt AMSL) and local NED.

    ``LocalProjection(47.397742, 8.545594, 488.0)`` is PX4 SITL's default home.
    """

    def __init__(self, lat0_deg: float, lon0_deg: float, alt0_m: float):
        if not (-90.0 <= lat0_deg <= 90.0 and -180.0 <= lon0_deg <= 180.0):
            raise ValueError(f"reference point out of range: lat {lat0_deg}, lon {lon0_deg}")
        self.lat0_deg = float(lat0_deg)
        self.lon0_deg = float(lon0_deg)
        self.alt0_m = float(alt0_m)
        self._lat0 = math.radians(lat0_deg)
        self._lon0 = math.radians(lon0_deg)
        self._sin_lat0 = math.sin(self._lat0)
        self._cos_lat0 = math.cos(self._lat0)

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        lat = math.radians(lat_deg)
        lon = math.radians(lon_deg)
        sin_lat, cos_lat = math.sin(lat), math.cos(lat)
        cos_d_lon = math.cos(lon - self._lon0)
        arg = self._sin_lat0 * sin_lat + self._cos_lat0 * cos_lat * cos_d_lon
        arg = max(-1.0, min(1.0, arg))
        c = math.acos(arg)
        k = 1.0 if abs(c) < 1e-12 else c / math.sin(c)
        north = k * (self._cos_lat0 * sin_lat - self._sin_lat0 * cos_lat * cos_d_lon)
        east = k * cos_lat * math.sin(lon - self._lon0)
        return np.array([north * EARTH_RADIUS_M, east * EARTH_RADIUS_M, -(alt_m - self.alt0_m)])

    def to_geodetic(self, north_m: float, east_m: float, down_m: float) -> tuple[float, float, float]:
        x = north_m / EARTH_RADIUS_M
        y = east_m / EARTH_RADIUS_M
        c = math.hypot(x, y)
        if c > 1e-15:
            sin_c, cos_c = math.sin(c), math.cos(c)
            lat = math.asin(cos_c * self._sin_lat0 + (x * sin_c * self._cos_lat0) / c)
            lon = self._lon0 + math.atan2(
                y * sin_c, c * self._cos_lat0 * cos_c - x * self._sin_lat0 * sin_c
            )
        else:
            lat, lon = self._lat0, self._lon0
        return math.degrees(lat), math.degrees(lon), self.alt0_m - down_m


def earth_field_N_gauss(intensity_gauss: float, inclination_deg: float,
                        declination_deg: float) -> np.ndarray:
    """Earth's magnetic field in NED from intensity, inclination (dip, + down) and declination."""
    inc = math.radians(inclination_deg)
    dec = math.radians(declination_deg)
    h = intensity_gauss * math.cos(inc)
    return np.array([h * math.cos(dec), h * math.sin(dec), intensity_gauss * math.sin(inc)])
