"""Follow-target setpoints (sitl_plant.follow_target), against hand-derived geometry.

The trajectory is sampled at 250 Hz like the autopilot does; each test states the point the
vehicle must reach from the FLW_TGT_* parameters, with no plant in the loop (the smoother's
setpoint is what the position controller is asked to fly).
"""

from __future__ import annotations

import math

import pytest

from sitl_plant.follow_target import (
    ACC_MAX_M_S2,
    TARGET_TIMEOUT_S,
    FollowConfig,
    FollowTarget,
    TargetEstimate,
)

DT = 0.004


def fly(ft, est, t0, t1, target_fn=None, rs=0.1):
    """Sample the trajectory from t0 to t1; target_fn(t) -> (pos, vel) is sent at 5 Hz."""
    out = []
    t = t0
    next_msg = t0
    while t < t1 - 1e-9:
        if target_fn is not None and t >= next_msg - 1e-9:
            p, v = target_fn(t)
            est.update(t, p, v, rs)
            next_msg += 0.2
        t += DT
        out.append((t, ft.sample(t)))
    return out


def test_moving_target_is_followed_from_behind_at_distance_and_height():
    cfg = FollowConfig(height_m=10.0, distance_m=8.0, angle_deg=180.0)
    est = TargetEstimate()
    # target walks north at 2 m/s; the vehicle starts 8 m west of it, 10 m up
    tgt = lambda t: ((2.0 * t, 0.0, 0.0), (2.0, 0.0, 0.0))  # noqa: E731
    est.update(0.0, *tgt(0.0))
    ft = FollowTarget(0.0, (0.0, -8.0, -10.0), (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), est,
                      lambda: cfg)
    out = fly(ft, est, 0.0, 30.0, tgt)
    t, (pos, vel, acc, yaw, _) = out[-1]
    # behind a target moving north = 8 m south of it, at home - 10 m; facing north
    assert pos[0] == pytest.approx(2.0 * t - 8.0, abs=0.3)
    assert pos[1] == pytest.approx(0.0, abs=0.3)
    assert pos[2] == pytest.approx(-10.0, abs=0.05)
    assert vel[0] == pytest.approx(2.0, abs=0.1)
    assert yaw == pytest.approx(0.0, abs=0.05)
    # the setpoint never jumps: its acceleration is limited, the path continuous
    assert max(math.sqrt(sum(a * a for a in s[2])) for _, s in out) <= ACC_MAX_M_S2 + 1e-9
    steps = [math.dist(a[1][0], b[1][0]) for a, b in zip(out[:-1], out[1:], strict=True)]
    assert max(steps) < 12.0 * DT + 1e-6  # never faster than MPC_XY_VEL_MAX


@pytest.mark.parametrize("angle_deg,expect_ne", [(90.0, (-1.0, 0.0)), (-90.0, (1.0, 0.0)),
                                                 (0.0, (0.0, 1.0))])
def test_follow_angle_is_clockwise_from_the_course(angle_deg, expect_ne):
    """Target moving east (course 90°): FA 90 = on its right (south), -90 left, 0 ahead."""
    cfg = FollowConfig(height_m=8.0, distance_m=6.0, angle_deg=angle_deg, max_tangential_m_s=5.0)
    est = TargetEstimate()
    tgt = lambda t: ((0.0, 1.0 * t, 0.0), (0.0, 1.0, 0.0))  # noqa: E731
    est.update(0.0, *tgt(0.0))
    ft = FollowTarget(0.0, (0.0, -6.0, -8.0), (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), est,
                      lambda: cfg)
    t, (pos, *_rest) = fly(ft, est, 0.0, 40.0, tgt)[-1]
    # offset direction: course (east) rotated clockwise by FA
    c = math.radians(90.0 + angle_deg)
    want = (6.0 * math.cos(c), t + 6.0 * math.sin(c))
    assert pos[0] == pytest.approx(want[0], abs=0.35)
    assert pos[1] == pytest.approx(want[1], abs=0.35)
    assert (math.cos(c), math.sin(c)) == pytest.approx(expect_ne, abs=1e-9)


def test_altitude_first_then_horizontal_and_altitude_modes():
    est = TargetEstimate()
    est.update(0.0, (20.0, 0.0, -3.0), (0.0, 0.0, 0.0))
    cfg = FollowConfig(height_m=12.0, distance_m=8.0, altitude_mode=0)
    ft = FollowTarget(0.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), est,
                      lambda: cfg)
    out = fly(ft, est, 0.0, 2.0, lambda t: ((20.0, 0.0, -3.0), None))
    # 10 m below the follow altitude: it climbs, it does not move north yet
    assert all(abs(s[0][0]) < 1e-9 for _, s in out)
    out = fly(ft, est, 2.0, 40.0, lambda t: ((20.0, 0.0, -3.0), None))
    pos = out[-1][1][0]
    assert pos[2] == pytest.approx(-12.0, abs=0.05)  # mode 0: above home, not the target
    assert math.hypot(pos[0] - 20.0, pos[1]) == pytest.approx(8.0, abs=0.1)
    # mode 2: above the target (which stands 3 m up)
    cfg2 = FollowConfig(height_m=12.0, distance_m=8.0, altitude_mode=2)
    ft.config_fn = lambda: cfg2
    pos = fly(ft, est, 40.0, 60.0, lambda t: ((20.0, 0.0, -3.0), None))[-1][1][0]
    assert pos[2] == pytest.approx(-15.0, abs=0.05)


def test_standing_target_keeps_bearing_and_lost_target_freezes():
    est = TargetEstimate()
    est.update(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    cfg = FollowConfig(height_m=8.0, distance_m=5.0)
    # vehicle 10 m north-east of a standing target: no course, so it keeps that bearing
    ft = FollowTarget(0.0, (7.0710678, 7.0710678, -8.0), (0.0, 0.0, 0.0), 0.0, (0, 0, 0), est,
                      lambda: cfg)
    pos = fly(ft, est, 0.0, 20.0, lambda t: ((0.0, 0.0, 0.0), None))[-1][1][0]
    assert pos[0] == pytest.approx(5.0 / math.sqrt(2), abs=0.05)
    assert pos[1] == pytest.approx(5.0 / math.sqrt(2), abs=0.05)
    # the target stops talking: after TARGET_TIMEOUT_S it is lost and the point is frozen
    assert not est.lost(20.0)
    assert est.lost(20.0 + TARGET_TIMEOUT_S + 0.3)
    before = pos
    pos = fly(ft, est, 20.0, 30.0)[-1][1][0]
    assert pos == pytest.approx(before, abs=0.05)


def test_no_target_ever_holds_the_start_point():
    est = TargetEstimate()
    ft = FollowTarget(0.0, (1.0, 2.0, -9.0), (0.0, 0.0, 0.0), 0.3, (0, 0, 0), est,
                      lambda: FollowConfig())
    pos, vel, acc, yaw, yr = fly(ft, est, 0.0, 5.0)[-1][1]
    assert pos == pytest.approx((1.0, 2.0, -9.0))
    assert vel == pytest.approx((0.0, 0.0, 0.0))
    assert yaw == pytest.approx(0.3)


def test_target_filter_time_constant_follows_responsiveness():
    """A 10 m step in the reported position (no velocity): after one time constant
    (2 s × FLW_TGT_RS) the estimate has moved 1 - 1/e of the way, less the velocity term."""
    for rs in (0.25, 0.5):
        est = TargetEstimate()
        est.update(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), rs)
        tau = 2.0 * rs
        est.update(tau, (10.0, 0.0, 0.0), (0.0, 0.0, 0.0), rs)
        assert est.pos_N_m[0] == pytest.approx(10.0 * (1 - math.exp(-1.0)), rel=1e-9)
    est = TargetEstimate()
    est.update(0.0, (0.0, 0.0, 0.0), None, 0.0)
    est.update(0.5, (10.0, 0.0, 0.0), None, 0.0)  # RS 0: the measurement itself
    assert est.pos_N_m[0] == pytest.approx(10.0)
