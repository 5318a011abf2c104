"""The PX4-style land detector: its three stages against hand-derived times and thresholds,
and closed loops where the plant's own AUTO_LAND with a failed motor reaches the ground."""

import math

import numpy as np
import pytest

from hexcore.airframe import load_airframe
from hexcore.px4 import MODE
from sitl_plant.autopilot import MAV_LANDED_STATE
from sitl_plant.land_detector import LandDetector, LandDetectorInput
from sitl_plant.params import ParamStore
from sitl_plant.vehicle import PlantConfig, Vehicle

DT = 0.004
W = 10.0  # hover thrust (N)
TMIN = 1.0  # minimum thrust (N)
# thresholds by hand: low = 1 + 0.6 * (10 - 1) = 6.4 N; minimal = 1 + 0.1 * 9 = 1.9 N


def _inp(t, thrust, vz=0.0, vxy=0.0, wxy=0.0, wz=0.0, vz_sp=0.7, armed=True):
    return LandDetectorInput(t_s=t, armed=armed, vel_N_m_s=(vxy, 0.0, vz),
                             omega_B_rad_s=(wxy, 0.0, wz), thrust_N=thrust, thrust_min_N=TMIN,
                             thrust_hover_N=W, vz_sp_m_s=vz_sp)


def _airborne_detector():
    ld = LandDetector(ParamStore(), landed=False)
    ld.update(_inp(0.0, W, vz=0.0, vz_sp=0.0))  # hover estimate starts at the weight
    return ld


def _run(ld, t0, t1, **kw):
    """Update every tick from t0 to t1 (inclusive); returns the first times each stage rose."""
    first = {}
    n = int(round((t1 - t0) / DT))
    for i in range(n + 1):
        t = t0 + i * DT
        ld.update(_inp(t, **kw))
        for name in ("ground_contact", "maybe_landed", "landed"):
            if getattr(ld, name) and name not in first:
                first[name] = t
    return first


def test_stages_rise_a_third_of_the_trigger_time_apart():
    # LNDMC_TRIG_TIME 1 s: each stage must hold 1/3 s. Thrust 1.5 N (below 1.9 N), no motion,
    # descent asked for from t = 1 s, ticks of 4 ms. Contact: conditions from 1.000, held
    # 1/3 s at the first tick >= 1.3333 -> 1.336. Maybe landed reads the previous tick's
    # contact, so its conditions start at 1.340 and it rises at the first tick >= 1.6733 ->
    # 1.676; landed likewise from 1.680: 2.0133 -> 2.016.
    ld = _airborne_detector()
    first = _run(ld, 1.0, 3.0, thrust=1.5)
    assert first["ground_contact"] == pytest.approx(1.336, abs=1e-6)
    assert first["maybe_landed"] == pytest.approx(1.676, abs=1e-6)
    assert first["landed"] == pytest.approx(2.016, abs=1e-6)


def test_low_but_not_minimal_thrust_is_contact_only():
    ld = _airborne_detector()
    first = _run(ld, 1.0, 4.0, thrust=5.0)  # 5 N: below 6.4 (contact), above 1.9 (maybe)
    assert "ground_contact" in first
    assert "maybe_landed" not in first and not ld.landed


def test_thrust_above_the_low_bound_never_contacts():
    ld = _airborne_detector()
    first = _run(ld, 1.0, 4.0, thrust=6.6)
    assert first == {}


@pytest.mark.parametrize("kw", [dict(vz=0.3), dict(vxy=1.6), dict(vz_sp=0.2), dict(vz_sp=math.nan)])
def test_motion_or_no_descent_asked_means_no_contact(kw):
    # |vz| 0.3 > 0.25; |vxy| 1.6 > 1.5; descent setpoint 0.2 < 0.3 m/s; no setpoint at all
    ld = _airborne_detector()
    assert _run(ld, 1.0, 4.0, thrust=1.5, **kw) == {}


def test_roll_pitch_rotation_blocks_maybe_landed_but_yaw_does_not():
    ld = _airborne_detector()
    first = _run(ld, 1.0, 4.0, thrust=1.5, wxy=math.radians(25.0))  # 25 > 20 deg/s
    assert "ground_contact" in first and "maybe_landed" not in first
    ld = _airborne_detector()
    first = _run(ld, 1.0, 4.0, thrust=1.5, wz=math.radians(200.0))  # spinning at 200 deg/s
    assert first["landed"] == pytest.approx(2.016, abs=1e-6)


def test_a_failed_condition_drops_the_stage_at_once_and_restarts_the_timer():
    ld = _airborne_detector()
    _run(ld, 1.0, 1.2, thrust=1.5)  # 0.2 s of contact conditions: not yet
    ld.update(_inp(1.204, 8.0))  # a thrust spike: conditions fail
    assert not ld.ground_contact
    first = _run(ld, 1.208, 3.0, thrust=1.5)
    assert first["ground_contact"] == pytest.approx(1.544, abs=1e-6)  # first tick >= 1.5413


def test_landed_widens_the_vertical_speed_bound_and_leaves_on_thrust():
    ld = _airborne_detector()
    _run(ld, 1.0, 3.0, thrust=1.5)
    assert ld.landed
    # maybe landed: the vertical bound is 2.5 x 0.25 = 0.625 m/s; 0.5 m/s stays landed
    _run(ld, 3.004, 3.5, thrust=1.5, vz=0.5)
    assert ld.landed
    ld.update(_inp(3.504, 1.5, vz=0.7))  # beyond 0.625: no contact at once,
    assert not ld.ground_contact and ld.maybe_landed
    ld.update(_inp(3.508, 1.5, vz=0.7))  # maybe landed the next tick (it reads contact),
    assert not ld.maybe_landed and ld.landed
    ld.update(_inp(3.512, 1.5, vz=0.7))  # landed the tick after
    assert not ld.landed
    ld2 = _airborne_detector()
    _run(ld2, 1.0, 3.0, thrust=1.5)
    ld2.update(_inp(3.004, 3.0))  # 3 N > 1.9 N: taking off; maybe landed drops at once,
    assert not ld2.maybe_landed and ld2.landed
    ld2.update(_inp(3.008, 3.0))  # landed one tick later
    assert not ld2.landed


def test_hover_estimate_follows_the_thrust_in_flight_and_scales_the_bounds():
    # a failed motor: hovering needs 14 N commanded. The estimate follows (tau 1 s), and
    # 10 N — the weight, "low" against a hover thrust of 10 N — is not low against 14 N:
    # low = 1 + 0.6 * (14 - 1) = 8.8 N
    ld = LandDetector(ParamStore(), landed=False)
    _run(ld, 0.0, 10.0, thrust=14.0, vz_sp=0.0)
    assert ld.hover_thrust_N == pytest.approx(14.0, abs=0.01)
    assert _run(ld, 10.004, 12.0, thrust=10.0, vz_sp=0.7) == {}
    ld = LandDetector(ParamStore(), landed=False)
    _run(ld, 0.0, 10.0, thrust=14.0, vz_sp=0.0)
    assert "ground_contact" in _run(ld, 10.004, 12.0, thrust=8.5, vz_sp=0.7)


def test_disarmed_is_landed():
    ld = LandDetector(ParamStore(), landed=False)
    ld.update(_inp(0.0, 20.0, vz=3.0, armed=False))
    assert ld.ground_contact and ld.maybe_landed and ld.landed


# --------------------------------------------------------------------------- closed loops
def _fly_failed_and_land(motor, seed, spin_s=10.0):
    af = load_airframe()
    v = Vehicle(af, PlantConfig(), seed=seed)
    assert v.arm().ok and v.takeoff(6.0).ok
    for _ in range(int(6.0 / DT)):
        v.tick()
    v.inject_motor_failure(motor, "off")
    for _ in range(int(spin_s / DT)):  # the desaturating mixer lets it spin up in yaw
        v.tick()
    yaw_rate = abs(math.degrees(v.truth.omega_B_rad_s[2]))
    assert v.land().ok
    t_land = v.time_s
    states = []
    while v.armed and v.time_s - t_land < 30.0:
        v.tick()
        states.append(v.landed_state)
    return v, t_land, yaw_rate, states


@pytest.mark.slow
@pytest.mark.parametrize("motor,seed", [(1, 0), (4, 3)])
def test_auto_land_with_a_failed_motor_spinning_lands_and_disarms(motor, seed):
    v, t_land, yaw_rate, states = _fly_failed_and_land(motor, seed)
    assert yaw_rate > 100.0  # it is spinning fast when the landing starts
    assert not v.armed, "never disarmed"
    ev = [e for e in v.events if e.time_us * 1e-6 >= t_land]
    kinds = [e.kind for e in ev]
    assert "crash" not in kinds
    tds = [e.time_us * 1e-6 for e in ev if e.kind == "touchdown"]
    assert len(tds) == 1 and "takeoff" not in kinds, tds  # one contact, no hop
    touchdown = tds[0]
    landed = next(e for e in ev if e.kind == "landed").time_us * 1e-6
    disarm = next(e for e in ev if e.kind == "disarm").time_us * 1e-6
    assert touchdown < landed < touchdown + 4.0  # detected from thrust/speed, after contact
    assert disarm == pytest.approx(landed + 2.0, abs=0.01)  # COM_DISARM_LAND
    # EXTENDED_SYS_STATE's landed_state: LANDING down to the detection, then ON_GROUND
    assert MAV_LANDED_STATE.LANDING in states
    i = states.index(MAV_LANDED_STATE.ON_GROUND)
    assert all(s == MAV_LANDED_STATE.LANDING for s in states[:i])


@pytest.mark.slow
def test_lifted_off_again_in_land_mode_it_keeps_descending():
    """After a landing was detected a hop (here a forced take-off of the detector's state)
    must not leave AUTO_LAND holding in the air: the descent resumes."""
    af = load_airframe()
    v = Vehicle(af, PlantConfig(initial_altitude_m=1.2), seed=2)
    ap = v.autopilot
    assert v.set_mode(*MODE.AUTO_LAND).ok
    ap.traj = None  # the state a landing detected by a bounce leaves: no trajectory
    ap.landing = False
    hs = []
    for _ in range(int(12.0 / DT)):
        v.tick()
        hs.append(-v.truth.pos_N_m[2])
        if not v.armed:
            break
    assert not v.armed and min(hs) < 0.05
    assert np.all(np.isfinite(hs))


@pytest.mark.slow
def test_override_lost_low_in_a_landing_the_plant_lands_and_disarms():
    """Issue 10: the override lapsed 0.46 m up in the descent and the plant's AUTO_LAND then
    hovered at 1.0-1.3 m for 110 s: the release had replaced the descent by a hold. Now the
    plant goes on descending from where it is, detects the landing and disarms."""
    from companion.loop import CompanionConfig
    from hexftc.harness import Harness

    h = Harness(plant=PlantConfig(initial_altitude_m=5.0),
                companion=CompanionConfig(on_failure="land"), seed=0)
    assert h.run_until_converged()
    v = h.vehicle
    v.schedule_motor_failure(1, v.time_s + 1.0, "off", 0.0)
    h.run(30.0, until=lambda hh: hh.vehicle.time_s > 8 and -hh.vehicle.truth.pos_N_m[2] < 0.46)
    assert v.override_engaged and v.mode == MODE.AUTO_LAND
    h.loop = None  # the companion goes silent
    v.engage_override(False)
    t0 = v.time_s
    h.run(30.0, until=lambda hh: not hh.vehicle.armed)
    assert not v.armed and v.time_s - t0 < 10.0
    ev = [e for e in v.events if e.time_us * 1e-6 >= t0]
    kinds = [e.kind for e in ev]
    assert "crash" not in kinds and kinds.count("touchdown") == 1 and "takeoff" not in kinds
    assert "landed" in kinds and kinds[-1] == "disarm"


def test_the_override_thrust_is_the_wire_contracts_speeds_and_compiled_before_flight():
    """The land detector reads an override's collective thrust from its motor commands:
    Σ kf ω², ω from the wire contract's command → speed map (MOTOR_STOP is 0 rpm). Its
    kernel is loaded when the vehicle is built, not in the first override tick."""
    from hexcore import jit
    from hexcore.wire.motor_command import MOTOR_STOP, command_to_rpm
    from sitl_plant import commander

    v = Vehicle(seed=0, config=PlantConfig(initial_altitude_m=5.0))
    if jit.ENABLED:
        assert len(commander._thrust_of_commands.signatures) >= 1
    cmdr = v.autopilot.commander
    af = v.airframe
    cmd = np.array([0.0, 0.25, 0.5, 0.75, 1.0, MOTOR_STOP])
    w = command_to_rpm(cmd, af.motor.omega_min_rpm, af.motor.omega_max_rpm)
    assert w[0] == af.motor.omega_min_rpm and w[5] == 0.0
    assert cmdr._override_thrust_N(cmd) == float(af.kf_N_per_rpm2 @ (w * w))
    assert cmdr._override_thrust_N(list(cmd)) == float(af.kf_N_per_rpm2 @ (w * w))
    with pytest.raises(ValueError, match="5 motor commands for 6 motors"):
        cmdr._override_thrust_N(cmd[:5])
