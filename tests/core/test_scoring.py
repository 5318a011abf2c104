"""hexcore.scoring (the metric maths every scorer shares) and hexcore.scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore import scoring
from hexcore.frames import quat_from_euler, tilt_angle_rad
from hexcore.scenarios import (
    CIRCLE_SEED004,
    CIRCLE_SEED004_FACING_CENTRE,
    SIM_FAILURE,
    orbit_yaw_behaviour,
)


def test_seed004_circle_is_the_papers_case():
    c = CIRCLE_SEED004
    assert (c.radius_m, c.speed_m_s, c.altitude_m, c.yaw, c.clockwise) == (10.0, 3.0, 20.0, "0", True)
    assert c.center_N_m == (10.0, 0.0, -20.0)  # home on the southern point
    assert c.fail_motor == 1 and c.fail_at_s == pytest.approx(math.pi * 10.0 / 3.0)
    assert orbit_yaw_behaviour(c) == 1 and orbit_yaw_behaviour(CIRCLE_SEED004_FACING_CENTRE) == 0
    assert CIRCLE_SEED004_FACING_CENTRE.center_N_m == c.center_N_m
    assert (SIM_FAILURE.fail_motor, SIM_FAILURE.fail_at_s, SIM_FAILURE.hold_N_m) == (1, 15.0, (0.0, 0.0, -10.0))


def test_reductions_and_empty_windows():
    assert scoring.rms([3.0, -4.0]) == pytest.approx(math.sqrt(12.5))
    assert scoring.max_abs([1.0, -7.0, 2.0]) == 7.0
    assert scoring.finite_max([np.nan, 2.0, np.inf, 1.0]) == 2.0
    for f in (scoring.rms, scoring.max_abs, scoring.finite_max):
        assert math.isnan(f([]))
    assert math.isnan(scoring.finite_max([np.nan]))


def test_first_hold_time_needs_the_whole_hold():
    t = np.arange(0.0, 10.0, 0.5)
    ok = (t >= 2.0) & (t < 3.0) | (t >= 5.0)
    assert scoring.first_hold_time(t, ok, 2.0) == 5.0  # the 1-s run at 2 s is too short
    assert scoring.first_hold_time(t, ok, 10.0) is None


def test_circle_errors():
    c, r = (10.0, 0.0, -20.0), 10.0
    p = np.array([[0.0, 0.0, -20.0], [-1.0, 0.0, -23.0], [10.0, 0.0, -20.0]])
    assert np.allclose(scoring.circle_cross_track_m(p, c, r), [0.0, 1.0, -10.0])
    assert np.allclose(scoring.circle_height_error_m(p, c), [0.0, 3.0, 0.0])  # positive above
    assert np.allclose(scoring.circle_path_error_m(p, c, r), [0.0, math.hypot(1.0, 3.0), 10.0])
    assert np.allclose(scoring.distance_m(p, (0.0, 0.0, -20.0)), [0.0, math.sqrt(10.0), 10.0])


def test_tilt_from_quaternion_and_euler_agree():
    rng = np.random.default_rng(4)
    e = rng.uniform([-1.5, -1.5, -math.pi], [1.5, 1.5, math.pi], size=(50, 3))
    q = np.array([quat_from_euler(*x) for x in e])
    from_q = scoring.tilt_deg(q)
    assert np.allclose(from_q, [math.degrees(tilt_angle_rad(x)) for x in q])
    assert np.allclose(scoring.tilt_from_euler_deg(np.degrees(e[:, 0]), np.degrees(e[:, 1])), from_q,
                       atol=1e-9)
    assert math.isnan(float(scoring.tilt_from_euler_deg(np.nan, 0.0)))


def test_yaw_error_wraps_and_rate_skips_gaps():
    assert np.allclose(scoring.yaw_error_deg([math.radians(179.0)], [math.radians(-179.0)]), [2.0])
    t = np.arange(0.0, 2.0, 0.1)
    yaw = np.array([math.atan2(math.sin(x), math.cos(x)) for x in 2.0 * t])  # 2 rad/s, wrapping
    yaw[5] = np.nan
    rate = scoring.yaw_rate_deg_s(t, yaw)
    assert math.isnan(rate[5])
    assert np.allclose(rate[np.isfinite(rate)], math.degrees(2.0))
    assert np.all(np.isnan(scoring.yaw_rate_deg_s(t[:2], yaw[:2])))


def test_events_and_latency():
    t = np.arange(0.0, 1.0, 0.1)
    v = np.zeros((t.size, 3))
    v[6, 2] = 2.5  # the impact, inside the 0.3 s before a touchdown at 0.7 s
    v[9, 2] = 9.0  # after it: not counted
    assert scoring.impact_speed_m_s(t, v, 0.7) == 2.5
    assert scoring.impact_speed_m_s(t, v, 5.0) == 9.0  # none in the window: the nearest sample
    assert scoring.altitude_loss_m([-3.0, -2.5, -2.9], -3.0) == pytest.approx(0.5)
    assert scoring.first_at_or_after(100, [90, 130, 120]) == 120
    assert scoring.first_at_or_after(200, [90, 130]) is None
    assert scoring.detection_latency(100, 120) == 20
    assert scoring.detection_latency(100, None) is None


def test_headroom_counts_only_running_motors():
    w = np.array([[5000.0, 9000.0, 100.0, 6000.0],
                  [0.0, 0.0, 0.0, 0.0],
                  [5500.0, 8000.0, 7000.0, 2000.0]])
    # motor 2 (index 1) failed: excluded; index 2 at 100 rpm in row 0 is stopped
    got = scoring.min_headroom_rpm(w, 1000.0, 10000.0, exclude=[1])
    brute = []
    for row in w:
        run = [i for i in range(4) if i != 1 and row[i] > 500]
        if run:
            brute.append(min(10000.0 - row[run].max(), row[run].min() - 1000.0))
    assert got == min(brute) == 1000.0
    assert math.isnan(scoring.min_headroom_rpm(w[1:2], 1000.0, 10000.0))
    assert math.isnan(scoring.min_headroom_rpm(np.zeros((0, 4)), 1000.0, 10000.0))


# --------------------------------------------------------------------------- seed 003
def test_seed003_episode_hand_derived():
    from hexcore.scoring import seed003_aggregate, seed003_episode, seed003_first_unstable

    t = np.array([0.0, 1.0, 2.0])
    err = np.array([[0, 0, 0], [3.0, 4.0, -0.5], [0, 1.0, 0.2]])
    tilt = np.radians([0.0, 10.0, 5.0])
    yaw = np.radians([0.0, -20.0, 10.0])
    E = np.array([0.0, 100.0, 300.0])
    m = seed003_episode(t, err, tilt, yaw, E, 15.0)
    assert m["stable"] is True
    assert m["power_W"] == pytest.approx(150.0)  # 300 J over 2 s
    assert m["r_xy_m"] == pytest.approx(5.0)  # the 3-4-5 sample
    assert m["r_z_m"] == pytest.approx(0.5)
    assert m["eta_xy_deg"] == pytest.approx(10.0)
    assert m["eta_z_deg"] == pytest.approx(20.0)
    # 15 m reached at sample 1 (9, 12, 0): unstable there, maxima up to it only
    err2 = np.array([[0, 0, 0], [9.0, 12.0, 0.0], [0.0, 30.0, 0.0]])
    assert seed003_first_unstable(err2, tilt, 15.0) == 1
    assert seed003_first_unstable(err2, tilt, 20.0) == 2
    m2 = seed003_episode(t, err2, tilt, yaw, E, 15.0)
    assert m2["stable"] is False and m2["r_xy_m"] == pytest.approx(15.0)
    # roll or pitch beyond pi/2: tilt > 90 deg
    assert seed003_first_unstable(np.zeros((2, 3)), np.radians([89.0, 91.0]), 15.0) == 1
    agg = seed003_aggregate([m, m2, {**m, "r_xy_m": 3.0}])
    assert agg["n_episodes"] == 3 and agg["n_stable"] == 2
    assert agg["stability_pct"] == pytest.approx(200 / 3)
    assert agg["r_xy_m"] == pytest.approx(4.0)  # mean over the stable ones only
    assert math.isnan(seed003_aggregate([m2])["r_xy_m"])
