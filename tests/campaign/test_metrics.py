"""Seed 003's per-episode metrics on hand-made flights (hand-derived values)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.frames import quat_from_euler
from hexftc.campaign.adapter import Flight
from hexftc.campaign.metrics import RPM_TO_RAD_S, episode_metrics, mean_power_W, position_unstable

#: the synthetic flights' motors: two at 3000 rpm holding 0.05 and 0.10 N m
TAU = np.array([0.05, 0.10])
P_STEADY = (0.05 + 0.10) * 3000.0 * RPM_TO_RAD_S  # Σ τ ω = 47.12 W


def _energy(t, tau, w_rpm):
    """The plant's cumulative shaft energy of a sampled flight: ∫ Σ τ ω dt (trapezoid)."""
    p = (tau * w_rpm * RPM_TO_RAD_S).sum(axis=1)
    return np.concatenate([[12.5], 12.5 + np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(t))])


def _flight(n=501, dt=0.01, t_start=-1.0, **kw):
    t = t_start + dt * np.arange(n)
    q = np.tile(quat_from_euler(0.0, 0.0, 0.0), (n, 1))
    w = np.full((n, 2), 3000.0)
    tau = np.tile(TAU, (n, 1))
    f = Flight(t_s=t, err_horizontal_m=np.zeros(n), err_vertical_m=np.zeros(n), q_NB=q,
               omega_rpm=w, motor_torque_Nm=tau, shaft_energy_J=_energy(t, tau, w),
               faults=[], companion=True)
    for k, v in kw.items():
        setattr(f, k, v)
    return f


def test_steady_flight_survives_and_power_is_sum_tau_omega():
    f = _flight()
    m = episode_metrics(f, ())
    assert m["survived"] and not m["unstable"] and not m["ground_impact"]
    # eq. 64 over the episode (t >= 0), not the pre-roll: the energy the plant had
    # accumulated before (12.5 J at t = -1 s, plus the pre-roll's) does not count
    assert m["power_W"] == pytest.approx(P_STEADY, rel=1e-12)
    assert m["max_err_horizontal_m"] == 0 and m["max_tilt_deg"] == 0
    assert m["episode_s"] == pytest.approx(4.0)
    assert math.isnan(m["isolation_ms"]) and m["false_alarms"] == 0 and not m["isolated"]


def test_position_rule_is_3d_and_ends_the_scoring_window():
    assert position_unstable(9.0, 12.0, 15.0) and not position_unstable(9.0, 11.99, 15.0)
    f = _flight()
    k = 300  # t = 2.0 s
    f.err_horizontal_m[k:] = 9.0
    f.err_vertical_m[k:] = 12.0  # 15 m in 3-D
    f.err_horizontal_m[k + 50:] = 40.0  # after the violation: not scored
    f.omega_rpm[k + 1:] = 6000.0
    f.motor_torque_Nm[k + 1:] = 4 * TAU
    f.shaft_energy_J = _energy(f.t_s, f.motor_torque_Nm, f.omega_rpm)
    m = episode_metrics(f, ())
    assert m["unstable"] and m["unstable_reason"] == "position" and not m["survived"]
    assert m["unstable_t_s"] == pytest.approx(2.0)
    assert m["max_err_horizontal_m"] == 9.0 and m["max_err_vertical_m"] == 12.0
    assert m["episode_s"] == pytest.approx(2.0)
    assert m["power_W"] == pytest.approx(P_STEADY, rel=1e-12)  # the faster motors come later


def test_power_is_the_time_mean_of_a_varying_power():
    """Power ramping linearly from 0 to 100 W over the 4 s episode: eq. 64 gives 50 W; a
    pre-roll at 1 kW and a window of no duration (NaN) do not disturb it."""
    t = -1.0 + 0.01 * np.arange(501)
    p = np.where(t < 0, 1000.0, 25.0 * t)
    e = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(t))])
    f = _flight(shaft_energy_J=e)
    assert episode_metrics(f, ())["power_W"] == pytest.approx(50.0, rel=1e-9)
    assert math.isnan(mean_power_W([1.0], [5.0]))
    assert mean_power_W([0.0, 2.0], [10.0, 110.0]) == pytest.approx(50.0)


def test_attitude_rule_is_tilt_past_90_deg():
    f = _flight()
    # roll 80° and pitch 80°: each under 90°, but cos φ cos θ > 0: tilt 88.3°, stable
    f.q_NB[200:] = quat_from_euler(math.radians(80), math.radians(80), 0.0)
    m = episode_metrics(f, ())
    assert not m["unstable"]
    assert m["max_tilt_deg"] == pytest.approx(math.degrees(math.acos(math.cos(math.radians(80)) ** 2)))
    assert m["max_roll_deg"] == pytest.approx(80) and m["max_pitch_deg"] == pytest.approx(80)
    # roll 100°: unstable at once
    f.q_NB[250:] = quat_from_euler(math.radians(100), 0.0, 0.0)
    m = episode_metrics(f, ())
    assert m["unstable"] and m["unstable_reason"] == "attitude"
    assert m["unstable_t_s"] == pytest.approx(1.5)
    assert m["max_roll_deg"] == pytest.approx(100)


def test_preroll_counts_for_the_rule_not_for_the_maxima():
    f = _flight()
    f.err_horizontal_m[:50] = 5.0  # the wind's step in the pre-roll (t < 0)
    m = episode_metrics(f, ())
    assert m["survived"] and m["max_err_horizontal_m"] == 0.0
    f.err_horizontal_m[10] = 20.0  # unstable before the episode started
    m = episode_metrics(f, ())
    assert m["unstable"] and m["unstable_t_s"] == pytest.approx(-0.9)


def test_heading_error_wraps():
    f = _flight()
    f.q_NB[:] = quat_from_euler(0.0, 0.0, math.radians(170))
    f.q_NB[300:] = quat_from_euler(0.0, 0.0, math.radians(-170))  # 20° across ±180°
    assert episode_metrics(f, ())["max_heading_err_deg"] == pytest.approx(20.0)


def test_ground_impact_and_crash():
    f = _flight(touchdown={"t_s": 3.1, "speed_m_s": 7.5, "v_down_m_s": 7.0, "crash": True},
                crashed=True)
    m = episode_metrics(f, ())
    assert m["ground_impact"] and m["crashed"] and not m["survived"]
    assert m["touchdown_speed_m_s"] == 7.5 and m["touchdown_t_s"] == 3.1
    # a soft touchdown is still a ground impact (nothing lands on purpose in an episode)
    f = _flight(touchdown={"t_s": 3.1, "speed_m_s": 0.4, "v_down_m_s": 0.4, "crash": False})
    assert not episode_metrics(f, ())["survived"]


def test_isolation_latency_and_false_alarms():
    f = _flight(faults=[(2.0, 1), (2.5, 4)],
                detections=[(0.5, 3, True), (2.012, 1, True), (2.3, 1, False), (2.52, 4, True)])
    m = episode_metrics(f, (1, 4))
    assert m["isolated"] and m["isolation_ms"] == pytest.approx(20.0)  # the slower motor
    assert m["false_alarms"] == 1  # motor 3 before anything failed
    f = _flight(faults=[(2.0, 1)], detections=[(2.012, 2, True)])
    m = episode_metrics(f, (1,))
    assert not m["isolated"] and math.isnan(m["isolation_ms"]) and m["false_alarms"] == 1
    f = _flight(faults=[(2.0, 1)], detections=[(2.012, 1, True)], companion=False)
    m = episode_metrics(f, (1,))
    assert not m["isolated"] and m["false_alarms"] == 0
