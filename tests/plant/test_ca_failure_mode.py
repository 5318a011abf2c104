"""CA_FAILURE_MODE (PX4's parameter): the autopilot's mixer drops the motor a failure
detector reports (here the companion's FTC_FAILED; tests/link has the wire). What it buys
when the autopilot flies a dead motor itself, e.g. after an override timeout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.frames import tilt_angle_rad
from hexcore.wire.motor_command import MOTOR_STOP
from sitl_plant.config import PlantConfig
from sitl_plant.vehicle import Vehicle


def _hover_after_failure(hexa, mode: int, report=(3,), seconds=3.0):
    v = Vehicle(hexa, PlantConfig(initial_altitude_m=20.0), seed=3)
    v.params.set("CA_FAILURE_MODE", mode)
    v.run(2.0)
    v.inject_motor_failure(3, "off")
    v.report_motor_failures(report)
    z0 = v.truth.pos_N_m[2]
    tilt, sink = 0.0, 0.0
    for _ in range(int(seconds / 0.004)):
        f = v.tick()
        tilt = max(tilt, math.degrees(tilt_angle_rad(np.asarray(v.truth.q_NB, float))))
        sink = max(sink, float(v.truth.pos_N_m[2] - z0))
    return v, f, tilt, sink


@pytest.mark.slow
def test_the_reported_motor_is_dropped_and_the_autopilot_holds_the_vehicle_level(hexa):
    v0, _, tilt0, sink0 = _hover_after_failure(hexa, 0)
    v1, f1, tilt1, sink1 = _hover_after_failure(hexa, 1)
    # mode 0: the mixer counts on the dead motor (the plant baseline, docs/plant.md)
    assert v0.autopilot.state.controller.failed == () and tilt0 > 10.0
    # mode 1: it allocates over the five others and commands motor 3 stopped
    assert v1.autopilot.state.controller.failed == (3,)
    assert f1.motors.command[2] == MOTOR_STOP and f1.motors.source == "autopilot"
    assert tilt1 < 3.0 and sink1 < 0.1 < sink0
    assert not v0.crashed and not v1.crashed


def test_reports_are_checked_and_an_empty_one_puts_the_motors_back(hexa):
    v = Vehicle(hexa, PlantConfig(initial_altitude_m=5.0), seed=1)
    v.params.set("CA_FAILURE_MODE", 1)
    ctrl = v.autopilot.state.controller
    v.report_motor_failures([0, 7, 99, -1])  # none of them is a motor of a hexarotor
    assert ctrl.failed == () and not [e for e in v.events if e.kind == "allocation"]
    v.report_motor_failures([5, 2])
    assert ctrl.failed == (2,)  # the first (lowest) reported, as PX4 removes one
    v.report_motor_failures([])
    assert ctrl.failed == ()
    v.tick()
    assert np.all(v._cmd != MOTOR_STOP)
    texts = [t for _, t in v.pop_statustexts()]
    assert any("Motor 2 failed: removed from the allocation" in t for t in texts)
    assert any("Every motor back in the allocation" in t for t in texts)
