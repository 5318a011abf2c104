"""The IMU and wind models the physics kernel calls, and Physics's contact records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.effectiveness import hover_rpm
from sitl_plant.config import GustConfig, WindConfig
from sitl_plant.imu_model import imu_accumulate, imu_emit, imu_sigmas_per_sample
from sitl_plant.physics import Physics
from sitl_plant.wind_model import gauss_markov_step, gust_shape, seed002_disturbance, total_wind_N


def test_imu_sample_is_the_mean_plus_bias_plus_noise_and_the_bias_walks():
    acc = np.zeros(7)
    assert not imu_accumulate(acc, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 2)
    assert imu_accumulate(acc, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 2)  # second step: a sample is due
    bias = np.array([0.1, 0.2, 0.3, -0.1, -0.2, -0.3])
    sigma = np.array([0.5, 0.01, 2.0, 0.02])
    z = np.arange(1.0, 13.0)
    sample = np.empty(6)
    imu_emit(acc, bias, sigma, z, sample)
    mean = np.array([2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    b0 = np.array([0.1, 0.2, 0.3, -0.1, -0.2, -0.3])
    noise = np.concatenate([0.5 * z[0:3], 2.0 * z[6:9]])
    assert np.allclose(sample, mean + b0 + noise, rtol=0, atol=1e-12)  # the bias before its step
    assert np.allclose(bias, b0 + np.concatenate([0.01 * z[3:6], 0.02 * z[9:12]]), rtol=0, atol=1e-15)
    assert np.all(acc == 0.0)


def test_imu_sigmas_are_density_over_root_dt_and_walk_times_root_dt(hexa):
    imu = hexa.sensors.imu
    s = imu_sigmas_per_sample(imu, 0.004)
    assert s[0] == pytest.approx(imu.gyro_noise_density_rad_s_rthz / math.sqrt(0.004))
    assert s[1] == pytest.approx(imu.gyro_bias_random_walk_rad_s2_rthz * math.sqrt(0.004))
    assert s[2] == pytest.approx(imu.accel_noise_density_m_s2_rthz / math.sqrt(0.004))
    assert s[3] == pytest.approx(imu.accel_bias_random_walk_m_s3_rthz * math.sqrt(0.004))


def test_gust_defaults_are_eqs_39_and_40_and_given_values_win():
    assert gust_shape(WindConfig(mean_speed_m_s=8.0, gust=GustConfig())) == pytest.approx((2.0, 0.71 * 2.0 + 3.51))
    assert gust_shape(WindConfig(mean_speed_m_s=8.0, gust=GustConfig(amplitude_m_s=1.0, duration_s=2.0))) == (1.0, 2.0)


def test_total_wind_adds_the_gust_along_its_horizontal_direction_only():
    w = np.empty(3)
    total_wind_N(np.array([1.0, 2.0, 0.5]), np.array([0.1, -0.1, 0.2]), 3.0, np.array([0.6, 0.8]), w)
    assert np.allclose(w, (1.0 + 0.1 + 1.8, 2.0 - 0.1 + 2.4, 0.7), rtol=0, atol=1e-12)


def test_gauss_markov_step_is_phi_state_plus_gain_normal():
    s = np.array([1.0, -2.0, 0.5])
    gauss_markov_step(s, 0.9, 0.1, np.array([1.0, 2.0, -3.0]))
    assert np.allclose(s, (1.0, -1.6, 0.15), rtol=0, atol=1e-12)


def test_seed002_disturbance_scales_and_has_no_yaw_moment():
    f = np.empty(3)
    m = np.empty(3)
    seed002_disturbance(0.0, 2.0, f, m)
    assert np.allclose(f, (2.0, 0.4, -0.8)) and np.allclose(m, (0.04, 0.01, 0.0))


def test_touchdown_record_keeps_the_first_until_acknowledged(hexa):
    ph = Physics(hexa, imu_noise=False, aero=False)
    ph.reset(pos_N_m=(0.0, 0.0, -1.0), omega_rpm=np.zeros(6), on_ground=False)
    assert ph.touchdown() is None and not ph.touchdown_pending and ph.touchdown_count == 0
    ph.advance(1000)  # a 1 m drop: ~4.4 m/s, a crash at the 2 m/s default
    first = ph.touchdown()
    assert ph.touchdown_pending and ph.touchdown_count == 1 and first.crash
    assert first.v_down_m_s == pytest.approx(math.sqrt(2 * 9.80665 * 1.0), rel=2e-3)
    assert first.speed_m_s == pytest.approx(first.v_down_m_s) and first.time_s < 1.0
    # a second drop before the record is read only counts
    ph.reset(pos_N_m=(0.0, 0.0, -0.1), omega_rpm=np.zeros(6), on_ground=False)
    ph.advance(1000)
    assert ph.touchdown_count == 2 and ph.touchdown() == first
    ph.acknowledge_touchdown()
    assert ph.touchdown() is None and not ph.touchdown_pending


def test_liftoff_is_counted_and_timed(hexa):
    ph = Physics(hexa, imu_noise=False)
    ph.reset(on_ground=True)
    w = 1.2 * hover_rpm(hexa)
    ph.command_rpm(np.full(6, w))
    ph.advance(1000)
    assert ph.liftoff_count == 1 and 0.0 < ph.liftoff_time_s < 1.0 and not ph.on_ground
    assert ph.upset_count == 0
