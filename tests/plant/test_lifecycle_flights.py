"""Whole flights the way PX4's own SITL tests fly them: every motor removed and restored in turn,
missions that end in a return to launch or a landing, and where the vehicle ends up.

In process and seeded (the plant's ``Vehicle`` with its nominal autopilot, no companion); the
MAVSDK flight that ends its mission in RTL is ``tests/link/test_e2e_mission_end.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from sitl_plant.autopilot import MODE, MissionItem
from sitl_plant.vehicle import Vehicle

pytestmark = pytest.mark.slow


def _fly_until_disarmed(v: Vehicle, limit_s: float) -> dict:
    peak_m, reached = 0.0, []
    for _ in range(int(limit_s / v.tick_dt_s)):
        v.tick()
        peak_m = max(peak_m, v.truth.altitude_m)
        reached += list(v.mission_reached)
        if not v.armed and v.time_s > 1.0:
            break
    return {"peak_m": peak_m, "reached": reached}


def test_remove_and_restore_every_motor_in_turn_with_the_desaturating_mixer():
    """PX4's failure-injection test, motor by motor: OFF, fly, OK, fly.

    With the default mixer (roll/pitch first, like PX4's) a dead motor costs yaw only: the
    integrators idle the opposite motor, the vehicle holds its altitude and spins. Restored,
    the motor spins up again, yaw is held again and the vehicle is back at its hold point:
    nothing of the failure stays behind (no latched state, no lost position).
    """
    v = Vehicle(seed=31)
    assert v.arm().ok and v.takeoff(10.0).ok
    v.run(12.0)
    assert v.mode == MODE.AUTO_LOITER
    hold = v.truth.pos_N_m.copy()
    w_min = v.airframe.motor.omega_min_rpm
    for m in range(1, v.n + 1):
        opposite = (m + 2) % v.n + 1  # the motor across the hub (1-4, 2-5, 3-6)
        assert v.inject_motor_failure(m, "off").ok
        alt = []
        for _ in range(int(6.0 / v.tick_dt_s)):
            v.tick()
            alt.append(v.truth.altitude_m)
        w = v.truth.omega_rpm
        assert not v.crashed, m
        assert w[m - 1] < 1.0, (m, w)
        assert w[opposite - 1] == pytest.approx(w_min, rel=0.02), (m, w)  # idled, not off
        assert min(alt) > 8.5 and max(alt) < 10.5, (m, min(alt), max(alt))
        assert abs(v.truth.omega_B_rad_s[2]) > 0.1, m  # yaw is given up
        assert v.inject_motor_failure(m, "ok").ok
        alt = []
        for _ in range(int(10.0 / v.tick_dt_s)):
            v.tick()
            alt.append(v.truth.altitude_m)
        w = v.truth.omega_rpm
        assert np.all(np.abs(w / w.mean() - 1.0) < 0.05), (m, w)  # all six share the hover again
        assert abs(v.truth.omega_B_rad_s[2]) < 0.05, m  # yaw held again
        assert np.linalg.norm(v.truth.pos_N_m - hold) < 0.5, (m, v.truth.pos_N_m)
        assert min(alt) > 9.5 and max(alt) < 11.0, (m, min(alt), max(alt))
        assert v.mode == MODE.AUTO_LOITER and v.armed
    faults = [(e.data["motor"], e.data["kind"]) for e in v.events if e.kind == "fault"]
    assert faults == [(m, k) for m in range(1, v.n + 1) for k in ("off", "ok")]
    assert not any(e.kind == "crash" for e in v.events)


def _mission(v: Vehicle, end: str) -> list[MissionItem]:
    """Two waypoints 10 m up (as MAVSDK uploads them), then the end item MAVSDK would add."""
    items = []
    for n, e in ((15.0, 0.0), (15.0, 15.0)):
        lat, lon, _ = v.projection.to_geodetic(n, e, -10.0)
        items.append(MissionItem(seq=len(items), command=16, frame=6, x=lat, y=lon, z=10.0))
    if end == "rtl":  # MAVSDK's set_return_to_launch_after_mission: NAV_RTL in MAV_FRAME_MISSION
        items.append(MissionItem(seq=len(items), command=20, frame=2))
    else:  # NAV_LAND at home's latitude/longitude
        lat, lon, _ = v.projection.to_geodetic(0.0, 0.0, 0.0)
        items.append(MissionItem(seq=len(items), command=21, frame=6, x=lat, y=lon, z=0.0))
    return items


@pytest.mark.parametrize("end", ["rtl", "land"])
def test_a_mission_that_ends_in_rtl_or_land_lands_near_home_and_disarms(end):
    v = Vehicle(seed=33)
    assert v.set_mission(_mission(v, end)).ok
    assert v.arm().ok and v.start_mission().ok  # from the ground: PX4 takes off first
    out = _fly_until_disarmed(v, 150.0)
    assert not v.armed and not v.crashed
    assert v.mission_finished and out["reached"] == [0, 1, 2]
    home = np.asarray(v.home_N_m)
    assert np.linalg.norm(v.truth.pos_N_m[:2] - home[:2]) < 0.5  # near home
    td = v.last_touchdown
    assert not td["crash"] and td["speed_m_s"] < 1.0 and td["tilt_deg"] < 5.0
    assert v.landed_state == 1
    if end == "rtl":  # PX4's RTL: up to RTL_RETURN_ALT first, then home
        assert out["peak_m"] == pytest.approx(v.params.get("RTL_RETURN_ALT"), abs=0.5)
    else:  # the landing item flies there at the mission's height and descends
        assert out["peak_m"] == pytest.approx(10.0, abs=0.5)
    texts = [t for _, t in v.pop_statustexts()]
    assert "Mission finished" in texts and "Landing detected" in texts
