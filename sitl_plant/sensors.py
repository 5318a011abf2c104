"""Sensor models above the IMU: magnetometer, barometer, GPS (latency, fix loss), rpm.

The IMU (gyro and accelerometer at up to the physics rate, white noise plus bias random
walk) is part of the physics kernel because it needs every step's averages; this module turns
its samples into :class:`hexcore.messages.ImuSample` and produces the slower sensors from the
per-step truth records the kernel writes. Parameters are the airframe's ``[sensors.*]``
sections (datasheet classes cited in the airframe file). Randomness comes from the caller's
``numpy.random.Generator``; nothing here reads a clock.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from hexcore.airframe import Airframe
from hexcore.frames import LocalProjection, earth_field_N_gauss
from hexcore.messages import BaroSample, GpsFix, ImuSample, MagSample, RpmSample

__all__ = ["NoiseBlock", "SensorSuite", "isa_pressure_hpa", "isa_temperature_degc"]

# International Standard Atmosphere (troposphere)
_P0_HPA = 1013.25
_T0_K = 288.15
_LAPSE_K_M = 0.0065
_EXP = 5.255877  # g M / (R L)


def isa_pressure_hpa(alt_amsl_m: float) -> float:
    """Static pressure (hPa) at a geopotential altitude above mean sea level (ISA)."""
    return _P0_HPA * (1.0 - _LAPSE_K_M * alt_amsl_m / _T0_K) ** _EXP


def isa_temperature_degc(alt_amsl_m: float) -> float:
    return _T0_K - _LAPSE_K_M * alt_amsl_m - 273.15


class NoiseBlock:
    """Unit normals drawn in blocks and handed out row by row.

    ``sources`` is a list of ``(generator or None, width)``: each generator fills its own
    columns (None gives zeros), so independent streams stay independent and a stream that is
    switched off does not shift the others. Drawing thousands of normals at once costs much
    less per tick than drawing per tick; the sequence is still a deterministic function of
    the generators' seeds.
    """

    def __init__(self, sources, rows: int = 1024):
        if isinstance(sources, np.random.Generator):  # NoiseBlock(rng, width) shorthand
            raise TypeError("pass [(rng, width), ...]")
        self.sources = [(g, int(w)) for g, w in sources]
        self.width = sum(w for _, w in self.sources)
        self.rows = rows
        self._buf = np.zeros((rows, self.width))
        self._i = rows  # refill on first use
        self.active = any(g is not None for g, _ in self.sources)

    def _refill(self) -> None:
        c = 0
        for g, w in self.sources:
            if g is not None:
                self._buf[:, c:c + w] = g.standard_normal((self.rows, w))
            c += w
        self._i = 0

    def take(self, n: int) -> np.ndarray:
        if self._i + n > self.rows:
            if n > self.rows:
                raise ValueError(f"NoiseBlock: {n} rows asked, block holds {self.rows}")
            self._refill()
        v = self._buf[self._i:self._i + n]
        self._i += n
        return v

    def row(self) -> np.ndarray:
        return self.take(1)[0]


class SensorSuite:
    """Magnetometer, barometer, GPS and rpm telemetry of one vehicle.

    Call :meth:`sample` once per control tick with the kernel's per-step records; it returns
    the samples whose time falls inside the tick (GPS when its latency has elapsed).
    """

    def __init__(self, af: Airframe, rng: np.random.Generator, projection: LocalProjection,
                 physics_dt_us: int, noise: bool = True, gps_outages_s=(),
                 rpm_enabled: bool | None = None):
        s = af.sensors
        self.af = af
        self.rng = rng
        self.proj = projection
        self.dt_us = int(physics_dt_us)
        self.noise = bool(noise)
        k = 1.0 if noise else 0.0
        self.mag_period_us = self._period(s.mag.rate_hz)
        self.baro_period_us = self._period(s.baro.rate_hz)
        self.gps_period_us = self._period(s.gps.rate_hz)
        self.rpm_enabled = s.rpm.enabled if rpm_enabled is None else bool(rpm_enabled)
        self.rpm_period_us = self._period(s.rpm.rate_hz)
        self.gps_latency_us = int(round(s.gps.latency_s * 1e6 / self.dt_us)) * self.dt_us
        self.rpm_latency_us = int(round(s.rpm.latency_s * 1e6 / self.dt_us)) * self.dt_us
        self.field_N = tuple(float(v) for v in earth_field_N_gauss(s.mag.field_intensity_gauss, s.mag.inclination_deg,
                                           s.mag.declination_deg))
        self.mag_sigma = k * s.mag.noise_gauss
        self.baro_sigma = k * s.baro.noise_m
        self.baro_rw = k * s.baro.bias_random_walk_m_rthz * math.sqrt(self.baro_period_us * 1e-6)
        self.baro_bias = 0.0
        self.gps_sigma_h = k * s.gps.horizontal_noise_m
        self.gps_sigma_v = k * s.gps.vertical_noise_m
        self.gps_sigma_vel = k * s.gps.velocity_noise_m_s
        dtg = self.gps_period_us * 1e-6
        self.gps_drift_phi = math.exp(-dtg / s.gps.drift_time_constant_s)
        self.gps_drift_gain = k * s.gps.drift_sigma_m * math.sqrt(1.0 - self.gps_drift_phi ** 2)
        # start the slowly wandering GPS error in its stationary distribution
        self.gps_drift = k * s.gps.drift_sigma_m * rng.standard_normal(3)
        self.rpm_sigma = k * s.rpm.noise_fraction
        self.outages_us = tuple((int(a * 1e6), int(b * 1e6)) for a, b in gps_outages_s)
        # one block of normals per sensor, drawn ahead
        self._n_mag = NoiseBlock([(rng, 3)], rows=512)
        self._n_baro = NoiseBlock([(rng, 2)], rows=256)
        self._n_gps = NoiseBlock([(rng, 9)], rows=64)
        self._n_rpm = NoiseBlock([(rng, af.n_rotors)], rows=512)
        self._gps_queue: deque[GpsFix] = deque()
        self._rpm_queue: deque[RpmSample] = deque()
        self.gps_fix_lost = False

    def _period(self, rate_hz: float) -> int:
        """Sensor period rounded to whole physics steps (at least one)."""
        steps = max(1, int(round(1e6 / rate_hz / self.dt_us)))
        return steps * self.dt_us

    # ----------------------------------------------------------------- per tick
    def imu_samples(self, imu_arr: np.ndarray) -> list[ImuSample]:
        """ImuSample objects for the kernel's sample rows (one copy, then views into it)."""
        a = imu_arr.copy()
        dt_us = self.dt_us
        steps = a[:, 0].tolist()
        return [ImuSample(int(steps[i]) * dt_us, a[i, 1:4], a[i, 4:7]) for i in range(a.shape[0])]

    def sample(self, t0_us: int, records: np.ndarray):
        """Sensors due in the tick (t0_us, t0_us + n·dt]. ``records[k]`` = state after step k.

        Returns (mag, baro, gps, rpm), each None when nothing new arrived.
        """
        dt = self.dt_us
        n = records.shape[0]
        t_end = t0_us + n * dt
        mag = baro = rpm = None
        # first sample time strictly after t0 that is a multiple of the period
        tm = (t0_us // self.mag_period_us + 1) * self.mag_period_us
        if tm <= t_end:
            x = records[(tm - t0_us) // dt - 1]
            mag = self._mag(tm, x)
        tb = (t0_us // self.baro_period_us + 1) * self.baro_period_us
        if tb <= t_end:
            x = records[(tb - t0_us) // dt - 1]
            baro = self._baro(tb, x)
        tg = (t0_us // self.gps_period_us + 1) * self.gps_period_us
        if tg <= t_end:
            x = records[(tg - t0_us) // dt - 1]
            self._gps_queue.append(self._gps(tg, x))
        gps = None
        while self._gps_queue and self._gps_queue[0].time_us + self.gps_latency_us <= t_end:
            gps = self._gps_queue.popleft()  # newest arrived fix wins (at most one per tick)
        if self.rpm_enabled:
            tr = (t0_us // self.rpm_period_us + 1) * self.rpm_period_us
            if tr <= t_end:
                x = records[(tr - t0_us) // dt - 1]
                w = x[13:13 + self.af.n_rotors]
                meas = w * (1.0 + self.rpm_sigma * self._n_rpm.row())
                self._rpm_queue.append(RpmSample(tr, np.maximum(meas, 0.0)))
            while self._rpm_queue and self._rpm_queue[0].time_us + self.rpm_latency_us <= t_end:
                rpm = self._rpm_queue.popleft()
        return mag, baro, gps, rpm

    def _mag(self, t_us: int, x) -> MagSample:
        w, qx, qy, qz = x[6:10].tolist()
        fn, fe, fd = self.field_N
        # R_NB^T field_N
        bx = (1 - 2 * (qy * qy + qz * qz)) * fn + 2 * (qx * qy + w * qz) * fe + 2 * (qx * qz - w * qy) * fd
        by = 2 * (qx * qy - w * qz) * fn + (1 - 2 * (qx * qx + qz * qz)) * fe + 2 * (qy * qz + w * qx) * fd
        bz = 2 * (qx * qz + w * qy) * fn + 2 * (qy * qz - w * qx) * fe + (1 - 2 * (qx * qx + qy * qy)) * fd
        n = self._n_mag.row()
        s = self.mag_sigma
        return MagSample(t_us, np.array([bx + s * n[0], by + s * n[1], bz + s * n[2]]))

    def _baro(self, t_us: int, x) -> BaroSample:
        n = self._n_baro.row()
        self.baro_bias += self.baro_rw * float(n[0])
        alt_true = self.proj.alt0_m - float(x[2])
        alt = alt_true + self.baro_bias + self.baro_sigma * float(n[1])
        return BaroSample(t_us, alt, isa_pressure_hpa(alt), isa_temperature_degc(alt_true))

    def _in_outage(self, t_us: int) -> bool:
        return any(a <= t_us < b for a, b in self.outages_us)

    def _gps(self, t_us: int, x) -> GpsFix:
        n = self._n_gps.row()  # always drawn so outages do not shift the stream
        self.gps_drift = self.gps_drift_phi * self.gps_drift + self.gps_drift_gain * n[0:3]
        wn = n[3:9]
        if self._in_outage(t_us):
            self.gps_fix_lost = True
            return GpsFix(t_us, 1, 0.0, 0.0, 0.0, np.zeros(3), 99.99, 99.99, 99.99, 3)
        self.gps_fix_lost = False
        pos = x[0:3] + self.gps_drift
        pos = pos + np.array([self.gps_sigma_h * wn[0], self.gps_sigma_h * wn[1],
                              self.gps_sigma_v * wn[2]])
        vel = x[3:6] + self.gps_sigma_vel * wn[3:6]
        lat, lon, alt = self.proj.to_geodetic(float(pos[0]), float(pos[1]), float(pos[2]))
        s = self.af.sensors.gps
        eph = math.hypot(s.horizontal_noise_m, s.drift_sigma_m)
        epv = math.hypot(s.vertical_noise_m, s.drift_sigma_m)
        return GpsFix(t_us, 3, lat, lon, alt, vel, eph, epv, s.velocity_noise_m_s, 14)
