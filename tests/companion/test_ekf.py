"""Error-state EKF against synthetic kinematics (tests/companion/synth.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import ErrorStateEkf
from companion.estimation.ekf import dcm_from_triad
from companion.estimation.kernels import propagate_nominal
from hexcore.frames import (
    earth_field_N_gauss,
    quat_conjugate,
    quat_from_euler,
    quat_multiply,
    quat_to_dcm,
    quat_to_rotvec,
)
from hexcore.messages import ImuSample, SensorFrame

from .synth import SynthSensors


def att_err_deg(q_est, q_true) -> float:
    return math.degrees(np.linalg.norm(quat_to_rotvec(quat_multiply(quat_conjugate(q_est), q_true))))


def test_triad_recovers_attitude(hexa):
    q = quat_from_euler(0.2, -0.1, 2.5)
    R = quat_to_dcm(q)
    m_N = earth_field_N_gauss(0.5, 60.0, 0.0)
    f_B = R.T @ np.array([0.0, 0.0, -9.80665])
    np.testing.assert_allclose(dcm_from_triad(f_B, R.T @ m_N, m_N), R, atol=1e-12)


def test_strapdown_kernel_constant_rate_and_free_fall():
    # 1000 samples of 1 ms at 0.5 rad/s yaw, accelerometer reading −g (hover): yaw = 0.5 rad,
    # position and velocity unchanged; then free fall (f = 0) for 1 s: v_D = g, p_D = g/2.
    gyro = np.tile([0.0, 0.0, 0.5], (1000, 1))
    accel = np.tile([0.0, 0.0, -9.81], (1000, 1))
    dts = np.full(1000, 1e-3)
    z3 = np.zeros(3)
    p, v, q, om, f, _, T = propagate_nominal(z3, z3, np.array([1.0, 0, 0, 0]), z3, z3, gyro,
                                             accel, dts, 9.81)
    assert T == pytest.approx(1.0)
    np.testing.assert_allclose(quat_to_rotvec(q), [0, 0, 0.5], atol=1e-12)
    np.testing.assert_allclose(p, 0.0, atol=1e-12)
    np.testing.assert_allclose(om, [0, 0, 0.5])
    p, v, q, *_ = propagate_nominal(z3, z3, np.array([1.0, 0, 0, 0]), z3, z3, gyro,
                                    np.zeros((1000, 3)), dts, 9.81)
    np.testing.assert_allclose(v, [0, 0, 9.81], rtol=1e-12)
    np.testing.assert_allclose(p, [0, 0, 9.81 / 2], rtol=1e-9)


@pytest.fixture(scope="module")
def flight(hexa):
    """40 s of synthetic manoeuvring flight with a 5 s GPS dropout (25–30 s)."""
    ss = SynthSensors(hexa, np.random.default_rng(7))
    ekf = ErrorStateEkf(hexa)
    log = []
    converged_at = None
    for _ in range(250 * 40):
        fr = ss.frame()
        t = fr.time_us * 1e-6
        ss.gps_enabled = not (25.0 <= t < 30.0)
        ekf.process(fr)
        if ekf.status.converged and converged_at is None:
            converged_at = t
        if ekf.status.initialised:
            pos, vel, _, q = ss.truth(t)
            log.append((t, ekf.nees(pos, vel, q), np.linalg.norm(pos - ekf.pos_N_m),
                        att_err_deg(ekf.q_NB, q), math.sqrt(ekf.P[0, 0]),
                        np.linalg.norm(ekf.bg - ss.bg)))
    return ss, ekf, np.array(log), converged_at


def test_converges_and_tracks(flight):
    ss, ekf, log, conv = flight
    assert conv is not None and conv < 8.0
    steady = log[(log[:, 0] > 10) & (log[:, 0] < 25)]
    assert steady[:, 2].max() < 0.35  # m (GPS noise 0.05 m plus the modelled 0.15 m drift)
    assert steady[:, 3].max() < 1.0  # deg
    assert steady[:, 5].max() < 1.5e-3  # gyro bias error, rad/s (turn-on σ 5e-3)


def test_nees_consistent(flight):
    _, _, log, _ = flight
    steady = log[(log[:, 0] > 10) & (log[:, 0] < 25)]
    mean_nees = steady[:, 1].mean()
    # 9 degrees of freedom: a consistent filter averages ≈ 9; ours is tuned conservative
    # (inflated process noise for a real vehicle) but must not be overconfident.
    assert 9 / 4 < mean_nees < 2 * 9, mean_nees


def test_gps_dropout_dead_reckons_and_recovers(flight):
    _, ekf, log, _ = flight
    before = log[(log[:, 0] > 24) & (log[:, 0] < 25)]
    during = log[(log[:, 0] > 29) & (log[:, 0] < 30)]
    after = log[log[:, 0] > 36]
    assert during[:, 4].mean() > 2 * before[:, 4].mean()  # covariance widened
    assert during[:, 2].max() < 3.0  # dead-reckoned within a few metres over 5 s
    assert after[:, 2].max() < 0.35  # and back on GPS
    assert ekf.status.gps_ok


def test_gps_outlier_is_gated(hexa):
    ss = SynthSensors(hexa, np.random.default_rng(3))
    ekf = ErrorStateEkf(hexa)
    for _ in range(250 * 8):
        ekf.process(ss.frame())
    gated0 = ekf.status.counters["gps_gated"]
    fr = ss.frame()
    while fr.gps is None:
        ekf.process(fr)
        fr = ss.frame()
    fr.gps.lat_deg += 20.0 / 6371000.0 * 180 / math.pi  # 20 m north
    p_before = ekf.pos_N_m.copy()
    ekf.process(fr)
    assert ekf.status.counters["gps_gated"] == gated0 + 1
    assert np.linalg.norm(ekf.pos_N_m - p_before) < 0.1


def test_bad_imu_samples_are_rejected_and_counted(hexa):
    ss = SynthSensors(hexa, np.random.default_rng(4))
    ekf = ErrorStateEkf(hexa)
    for _ in range(500):
        ekf.process(ss.frame())
    fr = ss.frame()
    fr.imu[1].gyro_B_rad_s = np.array([np.nan, 0.0, 0.0])
    ekf.process(fr)
    assert ekf.status.counters["imu_rejected"] == 1
    assert np.all(np.isfinite(ekf.q_NB)) and np.all(np.isfinite(ekf.P))
    # the same frame again (duplicated datagram): every sample is old
    assert ekf.process(fr) is False
    assert ekf.status.counters["imu_rejected"] == 1 + 4
    # a frame with no samples at all
    assert ekf.process(SensorFrame(time_us=fr.time_us + 4000, imu=[])) is False
    assert ekf.status.counters["frames_without_imu"] == 2
    ekf.process(SensorFrame(time_us=fr.time_us + 8000,
                            imu=[ImuSample(fr.time_us + 8000, np.zeros(2), np.zeros(3))]))
    assert ekf.status.counters["imu_rejected"] == 1 + 4 + 1
