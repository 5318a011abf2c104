"""A motor already dead when the companion starts (issue 18): found from the steady residual
of the detector's arm window within 1 s of the EKF converging, the right motor, and no false
alarm when nothing failed (calm and in wind, however often the detector re-arms). A motor that
dies inside the arm window, before the change test runs, is found by the second window."""

import numpy as np
import pytest

from companion.loop import CompanionConfig
from hexftc.harness import Harness
from sitl_plant.config import PlantConfig, WindConfig


def _late_start(motor, seed, dead_for_s=5.0):
    h = Harness(plant=PlantConfig(initial_altitude_m=10.0), companion=CompanionConfig(),
                seed=seed)
    v = h.vehicle
    loop, h.loop = h.loop, None  # no companion yet: the plant's own mixer flies
    h.run(2.0)
    assert v.inject_motor_failure(motor, "off").ok
    h.run(dead_for_s)
    h.loop = loop  # the companion starts: its first frame is now
    t_start = v.time_us
    h.run(6.0, until=lambda hh: hh.loop.detection_time_us > 0
          and hh.vehicle.time_us > hh.loop.detection_time_us + 2_000_000)
    return h, t_start


@pytest.mark.slow
@pytest.mark.parametrize("motor", [1, 2, 3, 4, 5, 6])
def test_companion_started_after_a_failure_finds_the_motor_within_a_second(motor):
    h, t_start = _late_start(motor, seed=motor)
    loop, v = h.loop, h.vehicle
    assert loop.converged_at_us > t_start
    assert loop.detection_time_us > 0, loop.detector.last_steady
    assert (loop.detection_time_us - loop.converged_at_us) * 1e-6 <= 1.0
    assert [d.motor for d in loop.detections if d.first] == [motor]
    assert loop.detections[0].source == "steady" and loop.failed == (motor,)
    # and it reconfigured and flies: override engaged, no crash, height kept
    assert loop.overriding and v.override_engaged and not v.crashed
    assert abs(-v.truth.pos_N_m[2] - 10.0) < 1.0


def _rearming_flight(wind, seed, n_rearm=8):
    h = Harness(plant=PlantConfig(initial_altitude_m=10.0, wind=wind), seed=seed)
    assert h.run_until_converged()
    stats = []
    for _ in range(n_rearm):
        h.run(1.5)
        stats.append(h.loop.detector.last_steady)
        h.loop.detector.reset_history()  # as after a data gap: the detector re-arms
    h.run(1.5)
    stats.append(h.loop.detector.last_steady)
    return h, stats


@pytest.mark.slow
@pytest.mark.parametrize("wind_m_s", [0.0, 10.0])
def test_no_false_alarm_from_the_steady_test_in_healthy_flight(wind_m_s):
    wind = WindConfig.seed003(wind_m_s, 30.0) if wind_m_s else WindConfig()
    h, stats = _rearming_flight(wind, seed=3)
    loop = h.loop
    assert loop.detections == [] and loop.counters["engagements"] == 0
    assert loop.detector.state.counters["steady_tests"] == 18  # two windows per arming
    ratio = max(s[1] for s in stats)
    assert ratio < 0.5, stats  # the largest steady statistic stays well below the threshold
    assert np.all([s[2] < 0.6 for s in stats])


@pytest.mark.slow
@pytest.mark.parametrize(("motor", "into_window_s"), [(1, 0.05), (4, 0.2), (2, 0.3), (6, 0.45)])
def test_a_motor_that_dies_inside_the_arm_window_is_found(motor, into_window_s):
    # an e2e flight on a loaded machine lost motor 1 0.19 s after its EKF converged: half a
    # window of loss was too little for the steady test and nothing changed after it, so the
    # companion never isolated the motor
    h = Harness(plant=PlantConfig(initial_altitude_m=10.0), companion=CompanionConfig(),
                seed=motor)
    loop, v = h.loop, h.vehicle
    assert h.run_until_converged()
    h.run(1.0, until=lambda hh: hh.loop.detector._armed_since_us >= 0)
    armed_us = loop.detector._armed_since_us
    assert armed_us >= 0
    h.run(into_window_s)
    t_fail = v.time_us
    assert t_fail - armed_us < loop.detector.cfg.arm_delay_s * 1e6  # inside the arm window
    assert v.inject_motor_failure(motor, "off").ok
    h.run(3.0)
    assert [d.motor for d in loop.detections if d.first] == [motor]
    assert loop.failed == (motor,)
    # found at the end of the second window at the latest
    assert (loop.detection_time_us - armed_us) * 1e-6 <= 2 * loop.detector.cfg.arm_delay_s + 0.02
    assert loop.overriding and not v.crashed
    assert abs(-v.truth.pos_N_m[2] - 10.0) < 1.0
