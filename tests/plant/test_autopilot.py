"""Closed-loop flights of the nominal autopilot on the truthful plant (in process, seeded)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl_plant.autopilot import MAV_RESULT, MODE, MissionItem
from sitl_plant.config import WindConfig
from sitl_plant.vehicle import PlantConfig, Vehicle

pytestmark = pytest.mark.slow


def _airborne(alt=10.0, seed=0, **cfg):
    v = Vehicle(seed=seed, config=PlantConfig(**cfg))
    assert v.arm().ok and v.takeoff(alt).ok
    v.run(alt / 1.5 + 5.0)
    assert v.mode == MODE.AUTO_LOITER
    return v


def _radius_log(v, center, seconds):
    r, th = [], []
    for _ in range(int(round(seconds / v.tick_dt_s))):
        v.tick()
        p = v.truth.pos_N_m
        r.append(math.hypot(p[0] - center[0], p[1] - center[1]))
        th.append(math.atan2(p[1] - center[1], p[0] - center[0]))
    return np.array(r), np.unwrap(th)


def test_takeoff_reaches_10m_within_15s_and_holds():
    v = Vehicle(seed=11)
    v.arm()
    v.takeoff(10.0)
    alt = []
    for _ in range(int(15 / v.tick_dt_s)):
        v.tick()
        alt.append(v.truth.altitude_m)
    assert abs(alt[-1] - 10.0) < 0.3
    assert max(alt) < 10.5  # no big overshoot
    assert [e.kind for e in v.events].count("takeoff_complete") == 1


def test_orbit_10m_at_3ms_full_lap_radius_error_rms_below_0p3m():
    v = _airborne(10.0, seed=12)
    center = (10.0, 0.0, -10.0)  # vehicle at home sits on the circle
    assert v.orbit(center, 10.0, 3.0, 0).ok
    assert v.mode == MODE.ORBIT
    v.run(3.0)  # speed ramp-up
    lap = 2 * math.pi * 10.0 / 3.0
    r, th = _radius_log(v, center, lap)
    rms = float(np.sqrt(np.mean((r - 10.0) ** 2)))
    assert rms <= 0.3, rms
    assert th[-1] - th[0] == pytest.approx(2 * math.pi, rel=0.05)  # one lap, clockwise (r > 0)
    tgt = v.tick().target
    assert tgt.kind == "orbit" and tgt.orbit_radius_m == 10.0 and tgt.orbit_speed_m_s == 3.0
    # yaw behaviour 0: the nose points at the centre
    p = v.truth.pos_N_m
    bearing = math.atan2(center[1] - p[1], center[0] - p[0])
    yaw = v.truth.euler_rad[2]
    assert abs(math.remainder(yaw - bearing, 2 * math.pi)) < math.radians(5)


def test_negative_radius_orbits_counter_clockwise_and_the_carrot_ignores_truth():
    v = _airborne(10.0, seed=13)
    center = (0.0, 10.0, -10.0)
    assert v.orbit(center, -10.0, 3.0, 1).ok
    v.run(8.0)
    _, th = _radius_log(v, center, 5.0)
    assert th[-1] < th[0]
    # the setpoint is a trajectory: pushing the true vehicle does not move the carrot
    a = v.tick().target.pos_N_m.copy()
    v.physics.x[0] += 2.0
    b = v.tick().target.pos_N_m
    step = np.linalg.norm(b - a)
    assert step < 3.0 * v.tick_dt_s * 1.5


def test_seed004_circle_with_the_orbit_follower_cross_track_rms_below_0p3m():
    # seed 004: radius 10 m, 3 m/s, 20 m altitude, yaw 0
    v = _airborne(20.0, seed=14)
    assert v.goto((0.0, 0.0, -20.0), 0.0).ok
    v.run(4.0)
    center = (10.0, 0.0, -20.0)
    assert v.orbit(center, 10.0, 3.0, 1).ok  # 1 = hold the initial heading (0)
    v.run(3.0)
    r, _ = _radius_log(v, center, 2 * math.pi * 10.0 / 3.0)
    assert float(np.sqrt(np.mean((r - 10.0) ** 2))) <= 0.3
    assert abs(v.truth.euler_rad[2]) < math.radians(3)
    assert abs(v.truth.altitude_m - 20.0) < 0.3


def test_four_waypoint_mission_is_flown_and_reported_item_by_item():
    v = Vehicle(seed=15)
    proj = v.projection
    pts = [(0.0, 0.0, -10.0), (20.0, 0.0, -10.0), (20.0, 20.0, -12.0), (0.0, 20.0, -10.0)]
    items = []
    for n, e, d in pts:  # as MAVSDK uploads them: a waypoint plus a speed change each
        lat, lon, _ = proj.to_geodetic(n, e, d)
        items.append(MissionItem(seq=len(items), command=16, frame=6, x=lat, y=lon, z=-d))
        items.append(MissionItem(seq=len(items), command=178, frame=2, param1=1, param2=5.0, param3=-1))
    assert v.set_mission(items).ok
    assert v.arm().ok and v.start_mission().ok  # from the ground: PX4 takes off first
    reached = []
    for _ in range(int(90 / v.tick_dt_s)):
        v.tick()
        for seq in v.mission_reached:
            reached.append((seq, v.truth.pos_N_m.copy()))
        if v.mission_finished:
            break
    assert v.mission_finished
    assert [s for s, _ in reached] == list(range(8))
    for k, (n, e, d) in enumerate(pts):
        seq, pos = reached[2 * k]
        assert np.linalg.norm(pos - (n, e, d)) <= v.params.get("NAV_ACC_RAD")
    assert np.linalg.norm(v.truth.pos_N_m - pts[-1]) < 0.5  # holds at the last waypoint


def test_offboard_position_setpoint_is_reached_and_loss_falls_back_to_hold():
    v = _airborne(10.0, seed=16)
    assert v.set_mode(*MODE.OFFBOARD).result == MAV_RESULT.TEMPORARILY_REJECTED  # nothing streamed yet
    target = (5.0, -4.0, -12.0)
    assert v.set_offboard_setpoint(pos_N_m=target)
    assert v.set_mode(*MODE.OFFBOARD).ok
    for i in range(int(12 / v.tick_dt_s)):
        if i % 50 == 0:  # 5 Hz stream
            v.set_offboard_setpoint(pos_N_m=target)
        v.tick()
    assert np.linalg.norm(v.truth.pos_N_m - target) < 0.3
    assert v.mode == MODE.OFFBOARD
    assert not v.set_offboard_setpoint(pos_N_m=(np.nan, np.inf, 1.0))
    assert v.counters["offboard_rejected"] == 1
    v.run(1.0)  # stream stops: stale after COM_OF_LOSS_T (0.5 s) -> hold
    assert v.mode == MODE.AUTO_LOITER
    assert any("Offboard" in t for _, t in v.pop_statustexts())
    held = v.truth.pos_N_m.copy()
    v.run(3.0)
    assert np.linalg.norm(v.truth.pos_N_m - held) < 0.5


def test_offboard_velocity_setpoint():
    v = _airborne(10.0, seed=17)
    v.set_offboard_setpoint(vel_N_m_s=(2.0, 0.0, 0.0), yaw_rad=0.0)
    assert v.set_mode(*MODE.OFFBOARD).ok
    for i in range(int(5 / v.tick_dt_s)):
        if i % 25 == 0:
            v.set_offboard_setpoint(vel_N_m_s=(2.0, 0.0, 0.0), yaw_rad=0.0)
        v.tick()
    assert v.truth.vel_N_m_s[0] == pytest.approx(2.0, abs=0.15)
    assert v.tick().target.kind == "velocity"


def test_rtl_returns_home_lands_and_disarms():
    v = _airborne(10.0, seed=18)
    assert v.goto((25.0, -15.0, -12.0)).ok
    v.run(12.0)
    assert v.return_to_launch().ok and v.mode == MODE.AUTO_RTL
    peak = 0.0
    for _ in range(int(90 / v.tick_dt_s)):
        v.tick()
        peak = max(peak, v.truth.altitude_m)
        if not v.armed:
            break
    assert not v.armed and not v.crashed
    assert np.linalg.norm(v.truth.pos_N_m[:2]) < 0.5
    assert peak == pytest.approx(v.params.get("RTL_RETURN_ALT"), abs=0.5)
    assert v.last_touchdown["speed_m_s"] < 1.0


def test_land_detects_touchdown_and_auto_disarms():
    v = _airborne(5.0, seed=19)
    assert v.land().ok
    t_land = None
    for _ in range(int(30 / v.tick_dt_s)):
        v.tick()
        if t_land is None and v.landed_state == 1:
            t_land = v.time_s
        if not v.armed:
            break
    assert not v.armed
    assert v.time_s - t_land == pytest.approx(v.params.get("COM_DISARM_LAND"), abs=0.05)
    td = v.last_touchdown
    assert td["speed_m_s"] == pytest.approx(v.params.get("MPC_LAND_SPEED"), abs=0.15)


def test_mean_wind_10ms_with_seed003_turbulence_is_flyable():
    v = _airborne(10.0, seed=20, wind=WindConfig.seed003(10.0, 45.0, gust=False))
    err = []
    for _ in range(int(30 / v.tick_dt_s)):
        v.tick()
        err.append(np.linalg.norm(v.truth.pos_N_m - (0.0, 0.0, -10.0)))
    assert not v.crashed
    assert max(err) < 2.0
    # the wind really blows: the vehicle leans into it (towards the north-east it comes from)
    assert np.degrees(v.physics.tilt_rad) > 10


def test_failed_motor_baseline_without_companion():
    """What the nominal autopilot does after a complete motor failure (no failure handling).

    Default mixer (bounded allocation with roll/pitch-first desaturation, like PX4's): the
    integrators drive the opposite motor to idle, seed 000's operating point, and the vehicle
    keeps flying with uncontrolled yaw. Without desaturation (MC_MIXER_MODE = 1) it flips and
    crashes; two adjacent dead motors crash it with either mixer. Each crash is recorded with
    its time, touchdown speed and attitude.
    """
    # 1. default mixer, motor 1 dies in hover
    v = _airborne(10.0, seed=21)
    v.inject_motor_failure(1, "off")
    w1 = []
    for _ in range(int(15 / v.tick_dt_s)):
        v.tick()
        w1.append(v.truth.omega_rpm[0])
    assert w1[-1] < 1.0 and not v.crashed
    assert v.truth.omega_rpm[3] == pytest.approx(v.airframe.motor.omega_min_rpm, rel=0.02)  # motor 4 idles
    assert abs(v.truth.omega_B_rad_s[2]) > 0.1  # yaw is no longer held
    # 2. without desaturation: departs and crashes
    v = _airborne(10.0, seed=22)
    v.params.set("MC_MIXER_MODE", 1)
    v.inject_motor_failure(1, "off")
    t_fault_s = v.time_us * 1e-6
    for _ in range(int(10 / v.tick_dt_s)):
        v.tick()
        if v.crashed and v.physics.on_ground:
            break
    assert v.crashed and not v.armed
    info = v.crash_info
    # it departs at once and hits the ground from 10 m, upside down: within 3 s of the fault
    assert 0.0 < info["t_s"] - t_fault_s < 3.0 and info["tilt_deg"] > 90
    assert info["touchdown_speed_m_s"] > v.config.crash_speed_m_s
    kinds = [e.kind for e in v.events]
    assert kinds.index("fault") < kinds.index("crash")
    assert "touchdown" in kinds[kinds.index("crash"):]
    # 3. two adjacent motors: crash with the default mixer as well
    v = _airborne(10.0, seed=23)
    v.inject_motor_failure(1, "off")
    v.inject_motor_failure(2, "off")
    v.run(5.0)
    assert v.crashed
