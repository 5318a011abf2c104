"""A motor already dead when the companion starts (issue 18): found from the steady residual
of the detector's arm window within 1 s of the EKF converging, the right motor, and no false
alarm when nothing failed (calm and in wind, however often the detector re-arms)."""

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
    assert loop.detector.state.counters["steady_tests"] == 9
    ratio = max(s[1] for s in stats)
    assert ratio < 0.5, stats  # the largest steady statistic stays well below the threshold
    assert np.all([s[2] < 0.6 for s in stats])
