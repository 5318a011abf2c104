"""Sensors: IMU noise densities, magnetometer, barometer (ISA), GPS rate/latency/loss, rpm."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl_plant.sensors import isa_pressure_hpa, isa_temperature_degc
from sitl_plant.vehicle import PlantConfig, Vehicle

G = 9.80665


def _frames(v, seconds):
    return [v.tick() for _ in range(int(round(seconds / v.tick_dt_s)))]


def test_imu_delivers_every_1khz_sample_with_the_datasheet_noise_density(hexa):
    v = Vehicle(hexa, seed=4)
    frames = _frames(v, 10.0)
    t = [s.time_us for f in frames for s in f.imu]
    assert all(len(f.imu) == 4 and f.imu[-1].time_us == f.time_us for f in frames)
    assert np.all(np.diff(t) == 1000)
    gyro = np.array([s.gyro_B_rad_s for f in frames for s in f.imu])
    acc = np.array([s.accel_B_m_s2 for f in frames for s in f.imu])
    imu = hexa.sensors.imu
    # white noise of density N sampled at 1 kHz: sigma = N / sqrt(dt)
    assert np.std(gyro, axis=0) == pytest.approx(np.full(3, imu.gyro_noise_density_rad_s_rthz / math.sqrt(1e-3)), rel=0.05)
    assert np.std(acc, axis=0) == pytest.approx(np.full(3, imu.accel_noise_density_m_s2_rthz / math.sqrt(1e-3)), rel=0.05)
    # at rest the accelerometer reads the ground's reaction plus its turn-on bias
    assert np.mean(acc, axis=0) == pytest.approx([0.0, 0.0, -G], abs=4 * imu.accel_bias_initial_m_s2)


def test_noise_off_gives_exact_readings_at_rest(hexa):
    v = Vehicle(hexa, config=PlantConfig(sensor_noise=False, initial_yaw_deg=90.0))
    frames = _frames(v, 0.2)
    s = frames[-1].imu[-1]
    assert np.allclose(s.gyro_B_rad_s, 0.0) and np.allclose(s.accel_B_m_s2, (0, 0, -G))
    # magnetometer: nose east, so magnetic north (declination 0) lies to the left (-y)
    mag = [f.mag for f in frames if f.mag is not None]
    m = hexa.sensors.mag
    h = m.field_intensity_gauss * math.cos(math.radians(m.inclination_deg))
    z = m.field_intensity_gauss * math.sin(math.radians(m.inclination_deg))
    assert np.allclose(mag[-1].field_B_gauss, (0.0, -h, z), atol=1e-12)
    assert len(mag) == 20  # 100 Hz over 0.2 s
    baro = [f.baro for f in frames if f.baro is not None]
    assert len(baro) == 10  # 50 Hz
    assert baro[-1].pressure_alt_m == pytest.approx(488.0)


def test_isa_barometer_formula():
    # ISA: 1013.25 hPa and 15 °C at sea level; 954.6 hPa at 500 m; 898.7 hPa at 1000 m
    assert isa_pressure_hpa(0.0) == pytest.approx(1013.25)
    assert isa_pressure_hpa(500.0) == pytest.approx(954.6, abs=0.1)
    assert isa_pressure_hpa(1000.0) == pytest.approx(898.7, abs=0.1)
    assert isa_temperature_degc(1000.0) == pytest.approx(8.5)


def test_gps_arrives_at_10hz_after_its_latency_with_validity_time(hexa):
    v = Vehicle(hexa, seed=1)
    frames = _frames(v, 2.0)
    got = [(f.time_us, f.gps) for f in frames if f.gps is not None]
    lat_us = int(hexa.sensors.gps.latency_s * 1e6)
    first_arrival, first = got[0]
    # delivered with the first tick that ends at or after validity + latency
    assert first.time_us == 100_000 and first_arrival == 212_000
    assert all(lat_us <= arr - g.time_us < lat_us + v.tick_dt_us for arr, g in got)
    assert np.all(np.diff([g.time_us for _, g in got]) == 100_000)
    assert all(g.fix_type == 3 for _, g in got)
    ned = np.array([v.projection.to_ned(g.lat_deg, g.lon_deg, g.alt_m) for _, g in got])
    s = hexa.sensors.gps
    assert np.all(np.abs(ned[:, :2]) < 5 * math.hypot(s.horizontal_noise_m, s.drift_sigma_m))


def test_gps_fix_loss_is_scheduled(hexa):
    v = Vehicle(hexa, seed=1, config=PlantConfig(gps_outages_s=((0.5, 1.0),)))
    fixes = [f.gps for f in _frames(v, 1.6) if f.gps is not None]
    types = {g.time_us: g.fix_type for g in fixes}
    assert types[400_000] == 3 and types[500_000] == 1 and types[900_000] == 1 and types[1_000_000] == 3


def test_rpm_telemetry_is_off_by_default_and_honest_when_on(hexa):
    assert all(f.rpm is None for f in _frames(Vehicle(hexa, seed=0), 0.1))
    v = Vehicle(hexa, seed=0, config=PlantConfig(rpm_telemetry=True, initial_altitude_m=10.0))
    frames = _frames(v, 1.0)
    rpm = [f.rpm for f in frames if f.rpm is not None]
    assert len(rpm) >= 240
    w = np.array([r.omega_rpm for r in rpm[50:]])
    assert np.mean(w) == pytest.approx(4273.4, rel=0.02)
    assert np.std(w / np.mean(w, axis=0) - 1) < 3 * hexa.sensors.rpm.noise_fraction + 0.01
