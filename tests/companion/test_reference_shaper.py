"""Reference shaping after a failure (companion/control/reference.py): hand-derived bounds, and
closed loops where mode switches after a failure stay under 15 degrees of tilt."""

import math

import numpy as np
import pytest

from companion.control.reference import ReferenceShaper, ShaperLimits

DT = 0.004


def test_starts_on_the_target_and_passes_a_steady_motion():
    s = ReferenceShaper()
    p, v = s.step([1.0, 2.0, -3.0], [0.5, 0.0, 0.0], DT)
    assert np.allclose(p, [1.0, 2.0, -3.0]) and np.allclose(v, [0.5, 0.0, 0.0])
    # a constant-velocity target is followed exactly: p advances by v dt each tick
    for k in range(1, 500):
        p, v = s.step([1.0 + 0.5 * k * DT, 2.0, -3.0], [0.5, 0.0, 0.0], DT)
    assert np.allclose(p, [1.0 + 0.5 * 499 * DT, 2.0, -3.0], atol=1e-9)
    assert np.allclose(v, [0.5, 0.0, 0.0], atol=1e-9)


def test_a_step_is_followed_at_the_jerk_then_the_acceleration_bound():
    # a hold point 10 m north: the acceleration ramps at 4 m/s^3 (0.016 m/s^2 per tick) to
    # the 1.0 m/s^2 bound, reached after 0.25 s, and stays there while far from the point
    lim = ShaperLimits()
    s = ReferenceShaper(lim)
    s.step([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], DT)
    acc = []
    for _ in range(200):
        s.step([10.0, 0.0, 0.0], [0.0, 0.0, 0.0], DT)
        acc.append(float(np.linalg.norm(s.acc_N_m_s2)))
    assert acc[0] == pytest.approx(lim.jerk_max_m_s3 * DT, rel=1e-9)
    assert acc[24] == pytest.approx(0.4, rel=1e-6)  # 25 ticks x 0.016 m/s^2
    assert max(acc) <= lim.acc_h_max_m_s2 + 1e-12
    assert acc[-1] == pytest.approx(lim.acc_h_max_m_s2, rel=1e-6)


def _climb(t, h=10.0, v=3.0, acc=3.0):
    """The autopilot's climb: trapezoid at 3 m/s^2 to 3 m/s, stopping at h (down negative)."""
    t1 = v / acc
    d1 = 0.5 * acc * t1 * t1
    t2 = t1 + (h - 2 * d1) / v
    if t < t1:
        return -0.5 * acc * t * t, -acc * t
    if t < t2:
        return -(d1 + v * (t - t1)), -v
    tau = min(t - t2, t1)
    return -(d1 + v * (t2 - t1) + v * tau - 0.5 * acc * tau * tau), -(v - acc * tau)


def test_vertical_bounds_are_asymmetric_and_a_climb_stops_close_to_its_end():
    lim = ShaperLimits()
    s = ReferenceShaper(lim)
    s.step([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], DT)
    zs, az = [], []
    for k in range(1, 4000):
        z, vz = _climb(k * DT)
        p, v = s.step([0.0, 0.0, z], [0.0, 0.0, vz], DT)
        zs.append(p[2])
        az.append(s.acc_N_m_s2[2])
    assert min(az) >= -lim.acc_up_max_m_s2 - 1e-12  # up (negative down) bound 3 m/s^2
    assert max(az) <= lim.acc_v_max_m_s2 + 1e-12  # down bound 1.5 m/s^2
    # stopping from 3 m/s at 1.5 m/s^2 takes 3 m, the target's own stop (3 m/s^2) 1.5 m:
    # the shaped climb passes the end by about 1.5 m, plus what jerk and catch-up add
    assert -10.0 - 2.5 < min(zs) < -10.0 - 1.0
    assert zs[-1] == pytest.approx(-10.0, abs=0.05)


def test_non_finite_targets_hold_the_last_point():
    s = ReferenceShaper()
    s.step([0.0, 0.0, -5.0], [0.0, 0.0, 0.0], DT)
    p, v = s.step([math.nan, 0.0, -5.0], [0.0, 0.0, 0.0], DT)
    assert np.all(np.isfinite(p)) and np.allclose(p, [0.0, 0.0, -5.0])


def _mode_switches(scenario, motor, seed):
    from companion.loop import CompanionConfig
    from hexftc.harness import Harness, orbit
    from sitl_plant.config import PlantConfig

    h = Harness(plant=PlantConfig(initial_altitude_m=20.0), companion=CompanionConfig(),
                seed=seed)
    assert h.run_until_converged()
    v = h.vehicle
    assert orbit(v).ok
    h.run(12.0)
    v.schedule_motor_failure(motor, v.time_s + 0.01, "off", 0.0)
    i0 = len(h.rec.t_s)
    h.run(6.0)
    transient = max(h.rec.tilt_deg[i0:])
    if scenario == "hold-land":
        assert v.hold().ok
        h.run(1.3)
    else:  # a reposition 25 m away, 5 m lower, at the cruise speed
        assert v.goto(np.array([-15.0, 10.0, -15.0])).ok
        h.run(12.0)
    assert v.land().ok
    h.run(40.0, until=lambda hh: not hh.vehicle.armed)
    after = max(h.rec.tilt_deg[i0:])
    return v, transient, after


@pytest.mark.slow
@pytest.mark.parametrize("scenario,motor,seed", [("hold-land", 1, 0), ("reposition", 3, 1)])
def test_mode_switches_after_a_failure_stay_under_15_degrees(scenario, motor, seed):
    # unshaped, these reached 20.6 (orbit -> hold -> land) and 19.5 degrees (reposition)
    v, transient, after = _mode_switches(scenario, motor, seed)
    assert transient <= 11.5  # the failure transient as without shaping (10.9-11.0 here)
    assert after <= 15.0
    assert not v.armed and not v.crashed
    assert sum(e.kind == "touchdown" for e in v.events) == 1
