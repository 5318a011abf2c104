"""Sensor models above the IMU: magnetometer, barometer, GPS (latency, fix loss), rpm, and
the sensor faults injected into them.

The IMU (gyro and accelerometer at up to the physics rate, white noise plus bias random
walk) is part of the physics kernel because it needs every step's averages; this module turns
its samples into :class:`hexcore.messages.ImuSample` and produces the slower sensors from the
per-step truth records the kernel writes. Parameters are the airframe's ``[sensors.*]``
sections (datasheet classes cited in the airframe file). Randomness comes from the caller's
``numpy.random.Generator``; nothing here reads a clock.

Sensor faults (:meth:`SensorSuite.set_fault`; units and kinds in :mod:`hexcore.sensorfaults`)
act on what the sensors deliver, never on the truth, the way PX4 SITL's simulator module
blocks or freezes a sensor's data: ``off`` delivers nothing (GPS: no HIL_GPS at all),
``nofix`` GPS messages without a fix, ``stuck`` repeats the last good value with new time
stamps, a GPS ``glitch`` offsets every fix measured after it by N metres along a bearing
(growing at ``drift_m_s``), IMU ``noise`` adds white noise of the given 1-sigma to every
sample. Fault noise comes from its own generator, so injecting a fault never shifts the
other sensors' noise sequences.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from hexcore.airframe import Airframe
from hexcore.frames import LocalProjection, earth_field_N_gauss
from hexcore.messages import BaroSample, GpsFix, ImuSample, MagSample, RpmSample
from hexcore.sensorfaults import SENSOR_FAULT_KINDS, SENSOR_UNITS

__all__ = ["NoiseBlock", "SensorSuite", "ActiveFault", "isa_pressure_hpa",
           "isa_temperature_degc"]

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


@dataclass(frozen=True)
class ActiveFault:
    """A sensor fault in effect since ``since_us`` (see the module docstring)."""

    kind: str
    since_us: int
    magnitude: float = 0.0  # glitch jump (m) or noise 1-sigma (m/s², rad/s)
    drift_m_s: float = 0.0
    bearing_deg: float = 0.0


class SensorSuite:
    """Magnetometer, barometer, GPS and rpm telemetry of one vehicle.

    Call :meth:`sample` once per control tick with the kernel's per-step records; it returns
    the samples whose time falls inside the tick (GPS when its latency has elapsed).
    """

    def __init__(self, af: Airframe, rng: np.random.Generator, projection: LocalProjection,
                 physics_dt_us: int, noise: bool = True, gps_outages_s=(),
                 rpm_enabled: bool | None = None, fault_rng: np.random.Generator | None = None):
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
        # sensor faults (set_fault) and the last good values a stuck sensor repeats
        self.faults: dict[str, ActiveFault] = {}
        self._fault_rng = fault_rng if fault_rng is not None else np.random.default_rng(0)
        self._last_fix: GpsFix | None = None
        self._last_mag: MagSample | None = None
        self._last_baro: BaroSample | None = None
        self._last_gyro: np.ndarray | None = None
        self._last_accel: np.ndarray | None = None

    def _period(self, rate_hz: float) -> int:
        """Sensor period rounded to whole physics steps (at least one)."""
        steps = max(1, int(round(1e6 / rate_hz / self.dt_us)))
        return steps * self.dt_us

    # ----------------------------------------------------------------- per tick
    def imu_samples(self, imu_arr: np.ndarray) -> list[ImuSample]:
        """ImuSample objects for the kernel's sample rows (one copy, then views into it)."""
        a = imu_arr.copy()
        if self.faults:
            self._imu_faults(a)
        elif a.shape[0]:
            last = a[-1].copy()  # one private copy of the last row, the two held as views
            self._last_gyro, self._last_accel = last[1:4], last[4:7]
        dt_us = self.dt_us
        # rows of the two column blocks: the same views as a[i, 1:4] and a[i, 4:7], cheaper
        return [ImuSample(int(step) * dt_us, g, f)
                for step, g, f in zip(a[:, 0].tolist(), a[:, 1:4], a[:, 4:7], strict=True)]

    # ----------------------------------------------------------------- faults
    def set_fault(self, unit: str, kind: str, t_us: int, magnitude: float = 0.0,
                  drift_m_s: float = 0.0, bearing_deg: float = 0.0) -> None:
        """Put ``unit`` into fault ``kind`` from ``t_us`` on (``"ok"`` repairs it).

        Arguments are checked by the caller (``SensorFaultSpec``, the MAVLink layer); a
        unit/kind pair this suite does not model is a ValueError (a bug, not input)."""
        if unit not in SENSOR_UNITS or kind not in (*SENSOR_FAULT_KINDS[unit], "ok"):
            raise ValueError(f"sensor fault {unit}:{kind} not modelled")
        if kind == "ok":
            self.faults.pop(unit, None)
        else:
            self.faults[unit] = ActiveFault(kind, int(t_us), float(magnitude), float(drift_m_s),
                                            float(bearing_deg))

    def fault_kind(self, unit: str) -> str:
        f = self.faults.get(unit)
        return f.kind if f is not None else "ok"

    def gps_offset_N_m(self, t_us: int) -> tuple[float, float]:
        """The GPS glitch's horizontal offset (north, east, m) for a fix measured at ``t_us``."""
        f = self.faults.get("gps")
        if f is None or f.kind != "glitch" or t_us < f.since_us:
            return 0.0, 0.0
        d = f.magnitude + f.drift_m_s * (t_us - f.since_us) * 1e-6
        b = math.radians(f.bearing_deg)
        return d * math.cos(b), d * math.sin(b)

    def _imu_faults(self, a: np.ndarray) -> None:
        """Apply accel/gyro faults to the kernel's sample rows in place."""
        n = a.shape[0]
        if n == 0:
            return
        for unit, cols in (("gyro", slice(1, 4)), ("accel", slice(4, 7))):
            f = self.faults.get(unit)
            last = self._last_gyro if unit == "gyro" else self._last_accel
            if f is None:
                pass
            elif f.kind == "stuck":
                if last is not None:
                    a[:, cols] = last
            else:  # noise
                a[:, cols] += f.magnitude * self._fault_rng.standard_normal((n, 3))
            if f is None or f.kind != "stuck":
                if unit == "gyro":
                    self._last_gyro = a[-1, cols].copy()
                else:
                    self._last_accel = a[-1, cols].copy()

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
            mag = self._held("mag", tm, self._mag(tm, x))
        tb = (t0_us // self.baro_period_us + 1) * self.baro_period_us
        if tb <= t_end:
            x = records[(tb - t0_us) // dt - 1]
            baro = self._held("baro", tb, self._baro(tb, x))
        tg = (t0_us // self.gps_period_us + 1) * self.gps_period_us
        if tg <= t_end:
            x = records[(tg - t0_us) // dt - 1]
            fix = self._gps(tg, x)  # always computed so faults do not shift the noise
            f = self.faults.get("gps")
            if f is None or f.kind == "glitch":
                if fix.fix_type >= 3:
                    self._last_fix = fix
                self._gps_queue.append(fix)
            elif f.kind == "nofix":
                self.gps_fix_lost = True
                self._gps_queue.append(_no_fix(tg))
            elif f.kind == "stuck":
                if self._last_fix is not None:
                    g = self._last_fix
                    self._gps_queue.append(GpsFix(tg, g.fix_type, g.lat_deg, g.lon_deg, g.alt_m,
                                                  g.vel_N_m_s.copy(), g.eph_m, g.epv_m,
                                                  g.sacc_m_s, g.satellites))
            else:  # off: the receiver sends nothing
                self.gps_fix_lost = True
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

    def _held(self, unit: str, t_us: int, sample):
        """A mag/baro sample as its fault lets it through: None (off), the last good one
        re-stamped (stuck), or itself (remembered as the last good one)."""
        f = self.faults.get(unit)
        if f is None:
            if unit == "mag":
                self._last_mag = sample
            else:
                self._last_baro = sample
            return sample
        if f.kind == "off":
            return None
        last = self._last_mag if unit == "mag" else self._last_baro
        if last is None:
            return None
        if unit == "mag":
            return MagSample(t_us, last.field_B_gauss.copy())
        return BaroSample(t_us, last.pressure_alt_m, last.pressure_hpa, last.temperature_degc)

    def _mag(self, t_us: int, x) -> MagSample:
        w, qx, qy, qz = x[6:10].tolist()
        fn, fe, fd = self.field_N
        # R_NB^T field_N
        bx = (1 - 2 * (qy * qy + qz * qz)) * fn + 2 * (qx * qy + w * qz) * fe + 2 * (qx * qz - w * qy) * fd
        by = 2 * (qx * qy - w * qz) * fn + (1 - 2 * (qx * qx + qz * qz)) * fe + 2 * (qy * qz + w * qx) * fd
        bz = 2 * (qx * qz + w * qy) * fn + 2 * (qy * qz - w * qx) * fe + (1 - 2 * (qx * qx + qy * qy)) * fd
        n0, n1, n2 = self._n_mag.row().tolist()  # plain floats: the same sums, cheaper
        s = self.mag_sigma
        return MagSample(t_us, np.array([bx + s * n0, by + s * n1, bz + s * n2]))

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
            return _no_fix(t_us)
        self.gps_fix_lost = False
        pos = x[0:3] + self.gps_drift
        if "gps" in self.faults:
            on, oe = self.gps_offset_N_m(t_us)
            pos = pos + np.array([on, oe, 0.0])
        pos = pos + np.array([self.gps_sigma_h * wn[0], self.gps_sigma_h * wn[1],
                              self.gps_sigma_v * wn[2]])
        vel = x[3:6] + self.gps_sigma_vel * wn[3:6]
        lat, lon, alt = self.proj.to_geodetic(float(pos[0]), float(pos[1]), float(pos[2]))
        s = self.af.sensors.gps
        eph = math.hypot(s.horizontal_noise_m, s.drift_sigma_m)
        epv = math.hypot(s.vertical_noise_m, s.drift_sigma_m)
        return GpsFix(t_us, 3, lat, lon, alt, vel, eph, epv, s.velocity_noise_m_s, 14)


def _no_fix(t_us: int) -> GpsFix:
    """What a receiver without a fix sends: fix type 1, no position, accuracies 99.99 m."""
    return GpsFix(t_us, 1, 0.0, 0.0, 0.0, np.zeros(3), 99.99, 99.99, 99.99, 3)
