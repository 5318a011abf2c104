"""First closed-loop checks of the Vehicle API: arm, take off, hold, land, disarm."""

from __future__ import annotations

import numpy as np
import pytest

from sitl_plant.autopilot import MAV_LANDED_STATE, MODE
from sitl_plant.vehicle import Vehicle


def test_vehicle_rests_on_ground_disarmed():
    v = Vehicle(seed=0)
    f = v.tick()
    assert not v.armed and v.landed_state == MAV_LANDED_STATE.ON_GROUND
    assert len(f.imu) == 4
    # at rest the accelerometer reads the ground's reaction: (0, 0, -g) in FRD
    acc = np.mean([s.accel_B_m_s2 for s in f.imu], axis=0)
    assert acc[2] == pytest.approx(-9.80665, abs=0.3)
    assert np.all(f.motors.command == -1.0)
    assert v.truth.pos_N_m[2] == 0.0


@pytest.mark.slow
def test_takeoff_hold_land_disarm():
    v = Vehicle(seed=3)
    assert v.arm().ok
    assert v.takeoff(10.0).ok
    v.run(15.0)
    assert abs(v.truth.altitude_m - 10.0) < 0.3
    assert v.mode == MODE.AUTO_LOITER
    assert v.land().ok
    for _ in range(int(30 / v.tick_dt_s)):
        v.tick()
        if not v.armed:
            break
    assert not v.armed
    td = [e for e in v.events if e.kind == "touchdown"]
    assert td and td[-1].data["speed_m_s"] < 1.0 and not v.crashed
