"""The compiled EKF backend (the default, ``--ekf compiled``): ekf.py's filter as numba kernels.

The same model, start-up and GPS logic as :class:`~companion.estimation.ekf.ErrorStateEkf`
(inherited), with the per-tick arithmetic — IMU sample checks, strapdown, F P Fᵀ + Q, the
baro and magnetometer updates with their χ² gates, the delayed-GPS history and the GPS updates
— in :mod:`companion.estimation.kernels` over arrays allocated once. The Python left per tick
copies the frame's IMU samples into a buffer and counts what the kernels report.

The public attributes are views into those arrays (``pos_N_m`` is ``x[0:3]`` and so on):
they change in place on every :meth:`process`, so keep a ``.copy()`` of what must outlive a
tick. Assigning to them writes into the state. The arithmetic is the filterpy reference's
(:class:`~companion.estimation.ekf.FilterpyEkf`) up to floating-point rounding;
tests/companion/test_ekf_backends.py holds the two together.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.messages import BaroSample, GpsFix, Home, ImuSample, MagSample, SensorFrame

from . import kernels as K
from .ekf import N_ERR, ErrorStateEkf

__all__ = ["CompiledEkf"]

_IMU_CAP = 16  # IMU samples per frame the buffers start with (4 at 250 Hz; grown on demand)
_warmed = False


def _view(sl: slice):
    def get(self):
        return self._x[sl]

    def put(self, value):
        self._x[sl] = value

    return property(get, put)


def _out_view(sl: slice):
    def get(self):
        return self._imu_out[sl]

    def put(self, value):
        self._imu_out[sl] = value

    return property(get, put)


class CompiledEkf(ErrorStateEkf):
    """ekf.py's error-state EKF with numba kernels (see the module docstring)."""

    backend = "compiled"

    pos_N_m = _view(slice(K.XP, K.XP + 3))
    vel_N_m_s = _view(slice(K.XV, K.XV + 3))
    q_NB = _view(slice(K.XQ, K.XQ + 4))
    bg = _view(slice(K.XBG, K.XBG + 3))
    ba = _view(slice(K.XBA, K.XBA + 3))
    gps_drift = _view(slice(K.XGD, K.XGD + 3))
    omega_B_rad_s = _out_view(slice(0, 3))
    accel_B_m_s2 = _out_view(slice(3, 6))
    omega_mean_B_rad_s = _out_view(slice(6, 9))
    accel_mean_B_m_s2 = _out_view(slice(9, 12))

    def _alloc(self) -> None:
        if not _warmed:
            _warm_up(self.af)
        self._x = np.zeros(K.N_NOM)
        self._x[K.XQ] = 1.0
        self._P = np.eye(N_ERR)  # as filterpy starts; set at initialisation
        self._F = np.zeros((N_ERR, N_ERR))
        self._Q = np.zeros((N_ERR, N_ERR))
        self._imu_out = np.zeros(12)
        self._noise = np.array([self._q_accel, self._q_gyro, self._q_bg, self._q_ba,
                                self._q_bb, self._drift_sigma ** 2, self._drift_tau])
        self._nominal_dt = 1.0 / self.af.sensors.imu.rate_hz
        self._grow_imu(_IMU_CAP)
        self._h_mag = np.zeros((3, N_ERR))
        self._y_mag = np.zeros(3)
        self._h_baro = np.zeros((1, N_ERR))
        self._y_baro = np.zeros(1)
        self._nis = np.zeros(1)
        self._hist_out = np.zeros(7)
        self._R_mag_c = np.ascontiguousarray(self._R_mag)
        self._R_baro_c = np.ascontiguousarray(self._R_baro)
        self._gate1 = float(self._gate[1])
        self._gate3 = float(self._gate[3])

    def _grow_imu(self, cap: int) -> None:
        self._t_buf = np.zeros(cap, dtype=np.int64)
        self._g_buf = np.zeros((cap, 3))
        self._a_buf = np.zeros((cap, 3))
        self._dt_buf = np.zeros(cap)

    # ------------------------------------------------------------------ state
    @property
    def P(self) -> np.ndarray:
        return self._P

    @property
    def b_baro(self) -> float:
        return float(self._x[K.XBB])

    @b_baro.setter
    def b_baro(self, value: float) -> None:
        self._x[K.XBB] = value

    def _start(self, P: np.ndarray) -> None:
        self._P[:] = P

    # ------------------------------------------------------------------ prediction
    def _imu_arrays(self, frame: SensorFrame):
        imu = frame.imu
        k = len(imu)
        if k == 0:
            return None, None, None
        if k > len(self._t_buf):
            self._grow_imu(k)
        t, g, a = self._t_buf, self._g_buf, self._a_buf
        try:
            for j, s in enumerate(imu):
                gy = s.gyro_B_rad_s
                ac = s.accel_B_m_s2
                if len(gy) != 3 or len(ac) != 3:  # ragged: the whole frame is suspect
                    raise ValueError
                t[j] = s.time_us
                g[j] = gy
                a[j] = ac
        except (TypeError, ValueError):  # ragged or non-numeric samples
            self.status.counters["imu_rejected"] += k
            return None, None, None
        n = K.select_imu(t, g, a, k, self._last_imu_us, self._nominal_dt, self._dt_buf)
        if n < k:
            self.status.counters["imu_rejected"] += k - n
            if n == 0:
                return None, None, None
        self._n_imu = n
        self._last_imu_us = int(t[n - 1])
        self.last_imu_time_us = t[:n].copy()
        self.status.counters["imu_samples"] += n
        return g[:n], a[:n], self._dt_buf[:n]

    def _propagate(self, gyro, accel, dts, t_us: int) -> None:
        K.predict(self._x, self._P, self._F, self._Q, self._g_buf, self._a_buf, self._dt_buf,
                  self._n_imu, self.g, self._noise, self._imu_out)
        self.time_us = t_us
        self._hist_i = K.push_history(self._hist_t, self._hist_p, self._hist_v, self._hist_i,
                                      t_us, self._x)

    def _history_at(self, t_us: int):
        o = self._hist_out
        if not K.history_at(self._hist_t, self._hist_p, self._hist_v, t_us, self.time_us,
                            self._x, o):
            return None
        return o[0:3].copy(), o[3:6].copy(), float(o[6])

    # ------------------------------------------------------------------ updates
    def _count(self, name: str, code: int) -> bool:
        c = self.status.counters
        if code == K.FUSED:
            self.nis_last[name] = float(self._nis[0])
            c[f"{name}_fused"] += 1
            return True
        if code == K.GATED:
            self.nis_last[name] = float(self._nis[0])
            c[f"{name}_gated"] += 1
        else:
            c[f"{name}_rejected"] += 1
        return False

    def _gated_update(self, name: str, y: np.ndarray, H: np.ndarray, R: np.ndarray,
                      force: bool = False) -> bool:
        code = K.gated_update(self._x, self._P, self._hist_p, self._hist_v,
                              np.ascontiguousarray(y, dtype=float),
                              np.ascontiguousarray(H, dtype=float),
                              np.ascontiguousarray(R, dtype=float),
                              float(self._gate[len(y)]), force, self._nis)
        return self._count(name, code)

    def _fuse_mag(self, mag: MagSample) -> None:
        m_B = np.asarray(mag.field_B_gauss, dtype=float)
        if m_B.shape != (3,):
            self.status.counters["mag_rejected"] += 1
            return
        code = K.fuse_mag(self._x, self._P, self._hist_p, self._hist_v, m_B, self.m_N,
                          self._R_mag_c, self._gate3, self._h_mag, self._y_mag, self._nis)
        self._count("mag", code)

    def _fuse_baro(self, baro: BaroSample) -> None:
        if not math.isfinite(baro.pressure_alt_m):
            self.status.counters["baro_rejected"] += 1
            return
        z = baro.pressure_alt_m - self._home_alt_m
        code = K.fuse_baro(self._x, self._P, self._hist_p, self._hist_v, float(z),
                           self._R_baro_c, self._gate1, self._h_baro, self._y_baro, self._nis)
        self._count("baro", code)


def _warm_up(af) -> None:
    """Run every kernel once, at rest, before the first real frame (once per process): on a
    fresh numba cache that compiles them — seconds — at start-up instead of mid-flight; with a
    cache it costs a millisecond. Uses the real call paths, so the compiled types are the ones
    flight uses."""
    global _warmed
    _warmed = True
    e = CompiledEkf(af)
    home = Home(47.0, 8.0, 500.0)
    f_rest = np.array([0.0, 0.0, -af.gravity_m_s2])
    for i in range(1, 4):
        t = 4000 * i
        e.process(SensorFrame(
            time_us=t, imu=[ImuSample(t - 3000 + 1000 * j, np.zeros(3), f_rest.copy())
                            for j in range(4)],
            mag=MagSample(t, e.m_N.copy()), baro=BaroSample(t, 500.0, 1013.25, 20.0),
            gps=GpsFix(t - 4000, 3, 47.0, 8.0, 500.0, np.zeros(3), 1.0, 1.5, 0.1, 12),
            home=home, armed=True))
    assert e.status.counters["gps_fused"] > 0 and e.status.counters["mag_fused"] > 0
