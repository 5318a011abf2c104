"""Vehicle API: override arbitration, parameters, command verdicts, faults, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from hexcore.errors import ConfigError, HexftcError
from hexcore.messages import MOTOR_STOP
from sitl_plant.autopilot import MAV_RESULT, MODE
from sitl_plant.config import FaultSpec, WindConfig
from sitl_plant.params import ParamError, ParamStore
from sitl_plant.vehicle import PlantConfig, Vehicle


def _hovering(seed=0, **cfg):
    """A vehicle starting in the air at 10 m, armed and holding (skips the take-off)."""
    v = Vehicle(seed=seed, config=PlantConfig(initial_altitude_m=10.0, **cfg))
    v.run(0.5)
    return v


# ----------------------------------------------------------------------------- override
def test_override_needs_arming_and_drives_the_motors_once_engaged():
    v = Vehicle(seed=0)
    assert v.engage_override(True).result == MAV_RESULT.DENIED  # disarmed
    v = _hovering()
    cmd = np.full(6, 0.55)
    assert v.submit_override(cmd)  # a lockstep answer: counted, moves nothing yet
    f = v.tick()
    assert f.motors.source == "autopilot" and not f.override_engaged
    assert v.engage_override(True).ok
    v.submit_override(cmd)
    f = v.tick()
    assert f.override_engaged and f.motors.source == "override"
    assert np.array_equal(f.motors.command, cmd)
    assert v.truth.override
    assert [e.kind for e in v.events].count("override_engaged") == 1


@pytest.mark.parametrize("bad", [
    [0.5, 0.5, np.nan, 0.5, 0.5, 0.5],
    [0.5, 0.5, np.inf, 0.5, 0.5, 0.5],
    [0.5, 0.5, 1.01, 0.5, 0.5, 0.5],
    [0.5, 0.5, -0.5, 0.5, 0.5, 0.5],
    [0.5] * 5,
    "not numbers",
])
def test_invalid_override_frames_are_rejected_whole_and_counted(bad):
    v = _hovering()
    v.engage_override(True)
    good = np.full(6, 0.5)
    v.submit_override(good)
    v.tick()
    assert not v.submit_override(bad)
    assert v.counters["override_rejected"] == 1
    f = v.tick()
    assert np.array_equal(f.motors.command, good)  # the last valid frame, never the bad one


def test_motor_stop_is_a_valid_override_value():
    v = _hovering()
    v.engage_override(True)
    cmd = np.array([MOTOR_STOP, 0.6, 0.6, 0.1, 0.6, 0.6])
    assert v.submit_override(cmd)
    v.run(0.2, callback=lambda f: v.submit_override(cmd))  # the companion answers every tick
    assert v.override_engaged
    assert v.truth.omega_rpm[0] < 0.01 * v.airframe.motor.omega_max_rpm


def test_override_times_out_after_com_ovr_loss_t_and_the_autopilot_takes_back():
    v = _hovering()
    v.engage_override(True)
    v.submit_override(np.full(6, 0.55))
    v.tick()
    t0 = v.time_s
    while v.override_engaged and v.time_s < t0 + 1.0:
        v.tick()
    assert not v.override_engaged
    assert v.time_s - t0 == pytest.approx(v.params.get("COM_OVR_LOSS_T"), abs=2 * v.tick_dt_s)
    ev = [e for e in v.events if e.kind == "override_timeout"]
    assert len(ev) == 1 and v.counters["override_timeouts"] == 1
    assert any(sev <= 2 and "timed out" in text for sev, text in v.pop_statustexts())
    assert v.tick().motors.source == "autopilot"
    v.run(3.0)
    assert not v.crashed and abs(v.truth.altitude_m - 10.0) < 1.0


def test_disarm_stops_every_motor_whatever_the_override_says():
    v = _hovering()
    v.engage_override(True)
    v.submit_override(np.full(6, 0.8))
    v.tick()
    assert v.disarm(force=True).ok
    f = v.tick()
    assert np.all(f.motors.command == MOTOR_STOP) and not v.override_engaged
    v.run(0.3)
    assert np.all(v.truth.omega_rpm < 0.01 * v.airframe.motor.omega_max_rpm)


# ----------------------------------------------------------------------------- commands
def test_command_verdicts_are_honest():
    v = Vehicle(seed=0)
    assert v.takeoff(10).result == MAV_RESULT.DENIED  # not armed
    assert v.land().result == MAV_RESULT.DENIED
    assert v.arm().ok
    assert v.takeoff(float("inf")).result == MAV_RESULT.DENIED
    assert v.takeoff(-3).result == MAV_RESULT.DENIED
    assert v.goto((1, 2, -3)).result == MAV_RESULT.DENIED  # still on the ground
    assert v.return_to_launch().result == MAV_RESULT.DENIED
    assert v.set_mode(9, 0).result == MAV_RESULT.UNSUPPORTED
    assert v.start_mission().result == MAV_RESULT.DENIED  # no mission
    v = _hovering()
    assert v.disarm().result == MAV_RESULT.DENIED  # in the air without force
    assert v.orbit((0, 0, -10), 0.5, 2.0, 0).result == MAV_RESULT.DENIED  # radius < 1 m
    assert v.orbit((0, 0, -10), 5.0, 2.0, 7).result == MAV_RESULT.DENIED  # yaw behaviour
    assert v.goto((np.inf, 0, -10)).result == MAV_RESULT.DENIED
    assert v.set_mode(*MODE.MANUAL).result == MAV_RESULT.DENIED  # no sticks in SITL
    assert v.set_mode(*MODE.ORBIT).result == MAV_RESULT.DENIED  # needs DO_ORBIT
    assert all(isinstance(r.reason, str) and r.reason for r in (v.disarm(), v.set_mode(*MODE.ORBIT)))
    assert v.counters["commands_denied"] >= 5


def test_takeoff_altitude_defaults_to_param_read_live():
    v = Vehicle(seed=0)
    v.params.set("MIS_TAKEOFF_ALT", 4.0)
    v.arm()
    assert v.takeoff(None).ok
    v.run(8.0)
    assert v.truth.altitude_m == pytest.approx(4.0, abs=0.3)


def test_preflight_auto_disarm():
    v = Vehicle(seed=0)
    v.params.set("COM_DISARM_PRFLT", 1.0)
    v.arm()
    v.run(0.9)
    assert v.armed
    v.run(0.2)
    assert not v.armed and any(e.kind == "disarm" for e in v.events)


# ----------------------------------------------------------------------------- params
def test_param_store_is_typed_and_range_checked():
    p = ParamStore()
    assert p.type_of("SYS_FAILURE_EN") == "INT32" and p.type_of("MIS_TAKEOFF_ALT") == "REAL32"
    assert p.set("MIS_TAKEOFF_ALT", 12) == 12.0
    with pytest.raises(ParamError, match="out of range"):
        p.set("MIS_TAKEOFF_ALT", -1)
    with pytest.raises(ParamError, match="integer"):
        p.set("SYS_FAILURE_EN", 0.5)
    with pytest.raises(ParamError, match="unknown"):
        p.set("NOT_A_PARAM", 1)
    with pytest.raises(ParamError, match="finite"):
        p.set("NAV_ACC_RAD", float("nan"))
    assert p.get("MIS_TAKEOFF_ALT") == 12.0  # a failed set changes nothing
    assert isinstance(ParamError("x"), HexftcError)
    assert p.index("MIS_TAKEOFF_ALT") == 0 and len(p.names()) == len(p)


# ----------------------------------------------------------------------------- faults
def test_scheduled_fault_is_ground_truth_logged_at_its_time():
    v = Vehicle(seed=0, config=PlantConfig(initial_altitude_m=10.0,
                                           faults=(FaultSpec(3, 0.5, "partial", 0.6),)))
    v.run(1.0)
    ev = [e for e in v.events if e.kind == "fault"]
    assert len(ev) == 1
    assert ev[0].time_us == 500_000 and ev[0].data["motor"] == 3 and ev[0].data["effectiveness"] == 0.6
    assert v.failed_motors == (3,)
    # nothing about it reaches the companion's frame or the status texts
    assert not any("fail" in t.lower() for _, t in v.pop_statustexts())


def test_failure_injection_obeys_sys_failure_en_when_asked():
    v = _hovering()
    assert v.inject_motor_failure(1, check_enabled=True).result == MAV_RESULT.DENIED
    v.params.set("SYS_FAILURE_EN", 1)
    assert v.inject_motor_failure(1, "partial", check_enabled=True).ok
    assert v.physics.rotor_effectiveness[0] == v.params.get("SIM_FAIL_EFF")
    assert v.inject_motor_failure(7).result == MAV_RESULT.DENIED
    assert v.inject_motor_failure(2, "melted").result == MAV_RESULT.UNSUPPORTED
    assert v.inject_motor_failure(1, "ok").ok and v.failed_motors == ()
    with pytest.raises(ConfigError):
        v.schedule_motor_failure(1, -2.0)
    with pytest.raises(HexftcError):
        v.schedule_motor_failure(9, 2.0)


# ----------------------------------------------------------------------------- config
def test_bad_plant_config_is_a_clear_error():
    with pytest.raises(ConfigError, match="integer multiple"):
        PlantConfig(physics_rate_hz=1000, control_rate_hz=300)
    with pytest.raises(ConfigError, match="disturbance"):
        PlantConfig(disturbance="hurricane")
    with pytest.raises(ConfigError, match="fault kind"):
        FaultSpec(1, 2.0, "exploded")
    with pytest.raises(ConfigError, match="seed"):
        Vehicle(seed=-1)
    with pytest.raises(HexftcError):
        Vehicle(config=PlantConfig(faults=(FaultSpec(7, 1.0),)))


# ----------------------------------------------------------------------------- determinism
def _trace(seed, cfg):
    v = Vehicle(seed=seed, config=cfg)
    v.arm()
    v.takeoff(3.0)
    imu = []
    for _ in range(300):
        f = v.tick()
        imu.append(np.concatenate([s.accel_B_m_s2 for s in f.imu]))
    return np.array(imu), v.truth.pos_N_m


def test_same_seed_same_flight_different_seed_different_noise():
    cfg = PlantConfig(wind=WindConfig.seed003(5.0, 30.0))
    a_imu, a_pos = _trace(5, cfg)
    b_imu, b_pos = _trace(5, cfg)
    c_imu, _ = _trace(6, cfg)
    assert np.array_equal(a_imu, b_imu) and np.array_equal(a_pos, b_pos)
    assert not np.array_equal(a_imu, c_imu)


def test_wind_does_not_change_the_sensor_noise_stream():
    # independent generators per stream: common random numbers across campaign variants
    v1 = Vehicle(seed=3)
    v2 = Vehicle(seed=3, config=PlantConfig(wind=WindConfig(turbulence_sigma_m_s=1.0)))
    f1, f2 = v1.tick(), v2.tick()  # on the ground: the wind cannot move the vehicle
    assert np.array_equal(f1.imu[0].gyro_B_rad_s, f2.imu[0].gyro_B_rad_s)
