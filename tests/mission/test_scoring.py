"""Scores against a synthetic flight whose errors are known by construction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.scoring import first_hold_time
from mission.pathfollow import Circle
from mission.scoring import Event, Timeline, Track, score_flight, verdict

CIRCLE = Circle(center_N_m=(10.0, 0.0, -20.0), radius_m=10.0, speed_m_s=3.0)
FAULT_S = 20.5


def synthetic_flight(dt=0.01):
    """On the circle with designed cross-track, altitude, speed and tilt profiles."""
    t = np.arange(0.0, 52.0, dt)
    xt = np.full_like(t, 0.2)
    xt[(t >= 10.0) & (t < 12.0)] = 2.0  # arriving at the circle
    after = (t >= FAULT_S) & (t < FAULT_S + 10.0)
    xt[after] = 0.2 + 0.6 * np.sin(2 * np.pi * (t[after] - FAULT_S) / 2.0)
    alt = np.full_like(t, 0.1)
    dip = (t >= FAULT_S) & (t < FAULT_S + 5.0)
    alt[dip] = -1.0 * (1.0 - (t[dip] - FAULT_S) / 5.0)
    ang = 0.3 * (t - 10.0)
    rho = CIRCLE.radius_m + xt
    pos = np.stack([10.0 + rho * np.cos(ang), rho * np.sin(ang), -20.0 - alt], axis=1)
    tau = np.stack([-np.sin(ang), np.cos(ang), np.zeros_like(t)], axis=1)  # clockwise
    speed = np.where(t >= FAULT_S, 3.3, 3.0)
    vel = tau * speed[:, None]
    land = t > 49.5
    vel[land] = [0.0, 0.0, 0.8]
    euler = np.zeros((t.size, 3))
    euler[:, 0] = 10.0
    euler[t >= FAULT_S, 0] = 30.0
    euler[t >= FAULT_S, 1] = 20.0
    return Track(t, pos, vel, euler)


TIMELINE = Timeline(circle_start_s=10.0, circle_end_s=40.0)
EVENTS = [Event(FAULT_S, "fault", {"motor": 1, "type": "off"}), Event(50.0, "touchdown", {})]


def test_scores_of_a_known_flight():
    s = score_flight(synthetic_flight(), CIRCLE, TIMELINE, EVENTS, detection_s=20.56,
                     isolated_motors=[1])
    assert s.converged_s == pytest.approx(12.0, abs=0.011)
    assert s.time_to_converge_s == pytest.approx(2.0, abs=0.011)
    assert s.xtrack_rms_before_m == pytest.approx(0.2, abs=1e-9)
    assert s.xtrack_max_before_m == pytest.approx(0.2, abs=1e-9)
    # After: 10 s of 0.2 + 0.6 sin (mean square 0.04 + 0.18) then 9.5 s of 0.2.
    assert s.xtrack_rms_after_m == pytest.approx(math.sqrt((0.22 * 10 + 0.04 * 9.5) / 19.5), abs=2e-3)
    assert s.xtrack_max_after_m == pytest.approx(0.8, abs=1e-4)
    assert s.speed_rms_error_before_m_s == pytest.approx(0.0, abs=1e-9)
    assert s.speed_rms_error_after_m_s == pytest.approx(0.3, abs=1e-9)
    assert s.alt_excursion_before_m == pytest.approx(0.1, abs=1e-9)
    assert s.alt_excursion_after_m == pytest.approx(1.0, abs=1e-9)
    # Altitude back within 0.5 m at 2.5 s after the fault and held there.
    assert s.time_to_recover_s == pytest.approx(2.5, abs=0.011)
    assert s.max_tilt_deg == pytest.approx(math.degrees(math.acos(math.cos(math.radians(30)) * math.cos(math.radians(20)))), abs=1e-9)
    assert s.max_tilt_after_fault_deg == pytest.approx(s.max_tilt_deg)
    assert s.detection_latency_s == pytest.approx(0.06)
    assert s.yaw_error_max_before_deg == pytest.approx(0.0) and s.yaw_error_max_after_deg == pytest.approx(0.0)
    assert s.failed_motor == 1 and s.isolated_motors == [1]
    assert s.touchdown_speed_m_s == pytest.approx(0.8)
    assert s.survived and not s.crashed and s.crash_s is None
    d = s.to_dict()
    assert d["survived"] is True and d["time_fault_to_crash_s"] is None


def test_a_crash_is_not_survived():
    events = [Event(FAULT_S, "fault", {"motor": 1}), Event(22.0, "crash", {"speed_m_s": 9.0})]
    s = score_flight(synthetic_flight(), CIRCLE, TIMELINE, events)
    assert s.crashed and not s.survived
    assert s.time_fault_to_crash_s == pytest.approx(1.5)
    assert s.time_to_recover_s is None and s.detection_latency_s is None
    # The after window stops at the crash: only 1.5 s of the sinusoid.
    tt = np.arange(FAULT_S, 22.0 + 1e-9, 0.01)
    e = 0.2 + 0.6 * np.sin(2 * np.pi * (tt - FAULT_S) / 2.0)
    assert s.xtrack_rms_after_m == pytest.approx(np.sqrt(np.mean(e**2)), abs=1e-3)
    text = verdict(score_flight(synthetic_flight(), CIRCLE, TIMELINE, EVENTS, detection_s=20.56), s)
    assert "survived the failure of motor 1" in text and "60 ms" in text
    assert "crashed 1.5 s after the failure" in text


def test_hard_touchdown_and_tipping_are_crashes():
    tr = synthetic_flight()
    tr.vel_N_m_s[tr.t_s > 49.5] = [0.0, 0.0, 3.0]
    assert score_flight(tr, CIRCLE, TIMELINE, EVENTS).crashed  # no judgement logged: speed
    # The plant's own judgement of a touchdown wins over the speed threshold.
    judged = [EVENTS[0], Event(50.0, "touchdown", {"speed_m_s": 1.6, "crash": False})]
    s = score_flight(synthetic_flight(), CIRCLE, TIMELINE, judged)
    assert s.survived and s.hard_landing and s.touchdown_speed_m_s == 1.6
    judged = [EVENTS[0], Event(50.0, "touchdown", {"speed_m_s": 1.0, "crash": True})]
    assert score_flight(synthetic_flight(), CIRCLE, TIMELINE, judged).crashed
    tr = synthetic_flight()
    tr.euler_deg[tr.t_s > 45.0, 0] = 120.0
    s = score_flight(tr, CIRCLE, TIMELINE, EVENTS)
    assert s.crashed and not s.survived
    # No touchdown at all (the flight never came down): not survived, not crashed.
    s = score_flight(synthetic_flight(), CIRCLE, TIMELINE, EVENTS[:1])
    assert not s.survived and not s.crashed


def test_no_failure_injected():
    s = score_flight(synthetic_flight(), CIRCLE, TIMELINE, [Event(50.0, "touchdown", {})])
    assert s.fault_s is None and math.isnan(s.xtrack_rms_after_m)
    # The before window runs to the end of the circle phase.
    assert s.xtrack_max_before_m == pytest.approx(0.8, abs=1e-4)
    assert s.survived


def test_yaw_scores_see_a_spinning_vehicle():
    tr = synthetic_flight()
    spin = tr.t_s >= FAULT_S
    # Spinning at 90°/s after the fault, wrapped into (−180, 180] as ATTITUDE reports it.
    yaw = 90.0 * (tr.t_s[spin] - FAULT_S)
    tr.euler_deg[spin, 2] = (yaw + 180.0) % 360.0 - 180.0
    s = score_flight(tr, CIRCLE, TIMELINE, EVENTS)
    assert s.yaw_rate_max_after_deg_s == pytest.approx(90.0, rel=1e-3)
    assert s.yaw_error_max_after_deg == pytest.approx(180.0, abs=1.0)
    assert s.yaw_error_max_before_deg == pytest.approx(0.0)


def test_convergence_needs_the_speed_too():
    tr = synthetic_flight()
    slow = (tr.t_s >= 10.0) & (tr.t_s < 14.0)  # on the path but still accelerating
    tr.vel_N_m_s[slow] *= 0.5
    s = score_flight(tr, CIRCLE, TIMELINE, EVENTS)
    assert s.time_to_converge_s == pytest.approx(4.0, abs=0.011)
    assert s.speed_rms_error_before_m_s == pytest.approx(0.0, abs=1e-9)


def test_first_hold_time():
    t = np.arange(0.0, 10.0, 0.5)
    ok = (t >= 2.0) & (t != 3.0) | (t >= 6.0)
    assert first_hold_time(t, ok, 2.0) == 3.5
    assert first_hold_time(t, np.zeros_like(ok), 1.0) is None
    assert first_hold_time(t, t >= 8.5, 2.0) is None  # the run is too short at the end


def test_track_validation():
    with pytest.raises(ValueError):
        Track([0.0, 0.0], np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError):
        Track([0.0, 1.0], np.zeros((3, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
