"""PX4 behaviours of the autopilot (in process): RTL with its cone and parameters, rally
points, DO_SET_HOME, geofence actions, mission DO items, offboard attitude, body rates and
acceleration setpoints through the inner loops."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.frames import euler_from_quat, quat_from_euler
from sitl_plant.autopilot import MAV_CMD, MissionItem
from sitl_plant.config import PlantConfig
from sitl_plant.geofence import Geofence, Zone, point_in_polygon
from sitl_plant.vehicle import MODE, Vehicle

REL = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MISSION_FRAME = 2


def _hover(alt=10.0, seed=0, **cfg):
    v = Vehicle(seed=seed, config=PlantConfig(initial_altitude_m=alt, **cfg))
    v.run(1.0)
    return v


def _latlon(v, n, e):
    lat, lon, _ = v.projection.to_geodetic(n, e, 0.0)
    return lat, lon


def _run_until(v, pred, seconds):
    for _ in range(int(seconds / v.tick_dt_s)):
        v.tick()
        if pred(v):
            return True
    return False


def test_rtl_return_altitude_follows_px4s_cone():
    v = _hover(2.5)
    ap = v.autopilot
    # PX4 defaults: RTL_RETURN_ALT 60, RTL_MIN_DIST 10, RTL_CONE_ANG 45, NAV_ACC_RAD 2
    assert ap.rtl_return_altitude(0.1, (0, 0, 0), 2.5) == pytest.approx(2.5)  # never lower
    assert ap.rtl_return_altitude(0.1, (0, 0, 0), 0.0) == pytest.approx(0.2)  # 2 x distance
    assert ap.rtl_return_altitude(6.0, (0, 0, 0), 0.0) == pytest.approx(6.0)  # the 45 deg cone
    assert ap.rtl_return_altitude(3.0, (0, 0, 0), 0.0) == pytest.approx(4.0)  # >= 2 NAV_ACC_RAD
    assert ap.rtl_return_altitude(50.0, (0, 0, 0), 0.0) == pytest.approx(60.0)  # far away
    v.params.set("RTL_CONE_ANG", 0)
    assert ap.rtl_return_altitude(6.0, (0, 0, 0), 0.0) == pytest.approx(60.0)


@pytest.mark.slow
def test_rtl_from_just_off_home_lands_without_climbing_to_60_m():
    """Issue 19: from 0.1 m off home at 2.5 m the vehicle climbed to 30 m first."""
    v = _hover(2.5, seed=3)
    v.goto((0.1, 0.0, -2.5))
    v.run(3.0)
    assert v.return_to_launch().ok
    peak = 0.0
    for _ in range(int(20 / v.tick_dt_s)):
        v.tick()
        peak = max(peak, v.truth.altitude_m)
        if v.landed_state == 1:
            break
    assert v.landed_state == 1 and peak < 3.0


@pytest.mark.slow
def test_rtl_goes_to_the_closest_rally_point_descends_and_waits_rtl_land_delay():
    v = _hover(10.0, seed=4)
    v.params.set("RTL_RETURN_ALT", 15.0)
    v.params.set("RTL_DESCEND_ALT", 8.0)
    v.params.set("RTL_LAND_DELAY", 3.0)
    assert v.set_rally_points([(40.0, 0.0, 0.0), (-200.0, 0.0, 0.0)]).ok
    assert v.goto((30.0, 0.0, -10.0)).ok
    v.run(12.0)
    assert v.return_to_launch().ok
    assert _run_until(v, lambda v: v.autopilot._rtl_phase == "descend"
                      and v.autopilot.traj.done(v.autopilot.t), 40.0)
    p = v.truth.pos_N_m
    assert math.hypot(p[0] - 40.0, p[1]) < 0.5 and -p[2] == pytest.approx(8.0, abs=0.3)
    t0 = v.time_s
    assert _run_until(v, lambda v: v.autopilot._rtl_phase == "land", 10.0)
    assert v.time_s - t0 == pytest.approx(3.0, abs=0.1)
    assert _run_until(v, lambda v: v.landed_state == 1, 30.0)
    assert math.hypot(*(v.truth.pos_N_m[:2] - (40.0, 0.0))) < 0.5


@pytest.mark.slow
def test_do_set_home_moves_the_rtl_target_not_the_local_origin():
    v = _hover(10.0, seed=5)
    origin = v.origin
    assert v.set_home((20.0, 5.0, 0.0)).ok
    assert v.origin == origin and v.projection.lat0_deg == origin.lat_deg
    assert v.home.lat_deg > origin.lat_deg
    v.params.set("RTL_RETURN_ALT", 12.0)
    assert v.return_to_launch().ok
    assert _run_until(v, lambda v: v.landed_state == 1, 60.0)
    assert np.linalg.norm(v.truth.pos_N_m[:2] - (20.0, 5.0)) < 0.5


def test_point_in_polygon_and_fence_rules():
    sq = ((-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0))
    assert point_in_polygon(0, 0, sq) and not point_in_polygon(11, 0, sq)
    f = Geofence([Zone(True, sq), Zone(False, centre=(5.0, 5.0), radius_m=2.0)])
    home = (0.0, 0.0, 0.0)
    assert f.inside((0, 0, -5), home)
    assert not f.inside((5, 5, -5), home)  # in the exclusion circle
    assert not f.inside((20, 0, -5), home)  # outside every inclusion zone
    assert f.inside((0, 0, -50), home) and not f.inside((0, 0, -50), home, max_ver_m=30.0)
    assert not Geofence().inside((0, 200, -5), home, max_hor_m=100.0)


@pytest.mark.slow
@pytest.mark.parametrize("action,mode", [(2, MODE.AUTO_LOITER), (3, MODE.AUTO_RTL),
                                         (5, MODE.AUTO_LAND)])
def test_geofence_breach_takes_gf_action(action, mode):
    v = _hover(10.0, seed=6)
    v.params.set("GF_ACTION", action)
    v.params.set("GF_MAX_HOR_DIST", 15.0)
    assert v.fence_active
    # a goto outside the fence is refused outright
    assert not v.goto((30.0, 0.0, -10.0)).ok
    v.set_offboard_setpoint(vel_N_m_s=(4.0, 0.0, 0.0), yaw_rad=0.0)
    assert v.set_mode(*MODE.OFFBOARD).ok
    for i in range(int(10.0 / v.tick_dt_s)):
        if i % 25 == 0 and v.mode == MODE.OFFBOARD:
            v.set_offboard_setpoint(vel_N_m_s=(4.0, 0.0, 0.0), yaw_rad=0.0)
        v.tick()
        if v.fence_breached:
            break
    assert v.fence_breached and v.mode == mode
    assert 15.0 <= v.truth.pos_N_m[0] < 16.0
    assert v.autopilot.counters["geofence_breaches"] == 1
    assert any(e.kind == "geofence_breach" for e in v.events)


def _item(seq, cmd, frame=REL, x=0.0, y=0.0, z=0.0, p1=0.0, p2=0.0, p4=math.nan):
    return MissionItem(seq=seq, command=cmd, frame=frame, param1=p1, param2=p2, param4=p4,
                       x=x, y=y, z=z)


@pytest.mark.slow
def test_mission_do_items_jump_delay_speed_roi_and_payload_skipped():
    v = _hover(10.0, seed=7)
    a = _latlon(v, 10.0, 0.0)
    b = _latlon(v, 10.0, 10.0)
    roi = _latlon(v, 30.0, 30.0)
    items = [
        _item(0, MAV_CMD.DO_CHANGE_SPEED, MISSION_FRAME, p1=1, p2=3.0),
        _item(1, MAV_CMD.DO_SET_ROI_LOCATION, REL, *roi, z=0.0),
        _item(2, MAV_CMD.NAV_WAYPOINT, REL, *a, z=10.0, p2=1.0),
        _item(3, 2000, MISSION_FRAME),  # IMAGE_START_CAPTURE: no camera, skipped
        _item(4, MAV_CMD.NAV_DELAY, MISSION_FRAME, p1=2.0),
        _item(5, MAV_CMD.NAV_WAYPOINT, REL, *b, z=10.0, p2=1.0),
        _item(6, MAV_CMD.DO_JUMP, MISSION_FRAME, p1=2, p2=1),  # once more from item 2
    ]
    assert v.set_mission(items).ok and v.start_mission().ok
    reached = []
    speeds = []
    for _ in range(int(60 / v.tick_dt_s)):
        v.tick()
        reached += v.mission_reached
        speeds.append(float(np.hypot(*v.truth.vel_N_m_s[:2])))
        if v.mission_finished:
            break
    assert v.mission_finished
    assert reached == [0, 1, 2, 3, 4, 5, 6, 2, 3, 4, 5, 6]
    assert max(speeds) < 3.3  # DO_CHANGE_SPEED 3 m/s
    assert v.autopilot.counters["mission_items_ignored"] == 2  # the camera item, twice
    assert sum(e.kind == "mission_item_skipped" for e in v.events) == 2
    # the ROI turned the nose towards (30, 30) on the legs
    yaw = float(euler_from_quat(v.truth.q_NB)[2])
    p = v.truth.pos_N_m
    assert abs(math.remainder(yaw - math.atan2(30 - p[1], 30 - p[0]), 2 * math.pi)) < 0.2


def test_offboard_rules_per_axis():
    v = _hover(10.0, seed=8)
    ap = v.autopilot
    assert v.set_offboard_setpoint(pos_N_m=(math.nan, math.nan, -10.0),
                                   vel_N_m_s=(1.0, 0.0, math.nan))  # PX4: vel xy + alt
    assert v.set_offboard_setpoint(acc_N_m_s2=(0.5, 0.0, 0.0),
                                   pos_N_m=(math.nan, math.nan, -10.0))
    assert ap._ob_sp[-1] == 0b011  # north and east fly their acceleration alone
    assert not v.set_offboard_setpoint(pos_N_m=(1.0, math.nan, -10.0))  # north without east
    assert not v.set_offboard_setpoint(vel_N_m_s=(1.0, 0.0, math.nan))  # down: nothing
    assert not v.set_offboard_attitude((1.0, 0.0, 0.0, 0.0), 1.5)
    assert not v.set_offboard_attitude((2.0, 0.0, 0.0, 0.0), 0.5)  # not a unit quaternion
    assert not v.set_offboard_rates((0.0, 0.0, math.inf), 0.5)


@pytest.mark.slow
def test_offboard_attitude_and_rates_drive_the_inner_loops():
    v = _hover(20.0, seed=9)
    af = v.airframe
    hover = af.weight_N / af.max_thrust_N
    q = tuple(quat_from_euler(math.radians(8.0), 0.0, 0.0))
    v.set_offboard_attitude(q, hover)
    assert v.set_mode(*MODE.OFFBOARD).ok
    for i in range(int(3.0 / v.tick_dt_s)):
        if i % 25 == 0:
            v.set_offboard_attitude(q, hover)
        v.tick()
    roll, pitch, _ = np.degrees(euler_from_quat(v.truth.q_NB))
    assert roll == pytest.approx(8.0, abs=1.0) and abs(pitch) < 1.0
    assert v.truth.vel_N_m_s[1] > 0.5  # rolled right: accelerating east
    # body rates: a constant yaw rate
    for i in range(int(2.0 / v.tick_dt_s)):
        if i % 25 == 0:
            v.set_offboard_rates((0.0, 0.0, 0.5), hover)
        v.tick()
    assert v.truth.omega_B_rad_s[2] == pytest.approx(0.5, abs=0.08)
    assert v.tick().target.kind == "rates"


@pytest.mark.slow
def test_offboard_acceleration_setpoint_accelerates():
    v = _hover(20.0, seed=10)
    sp = dict(acc_N_m_s2=(1.0, 0.0, math.nan), pos_N_m=(math.nan, math.nan, -20.0), yaw_rad=0.0)
    v.set_offboard_setpoint(**sp)
    assert v.set_mode(*MODE.OFFBOARD).ok
    vn = []
    for i in range(int(3.0 / v.tick_dt_s)):
        if i % 25 == 0:
            v.set_offboard_setpoint(**sp)
        v.tick()
        vn.append(float(v.truth.vel_N_m_s[0]))
    # open loop in velocity, as in PX4: 1 m/s^2 at first, less as drag grows with speed
    # (rotor drag ~0.38 N per m/s and body drag on a 1.8 kg vehicle)
    a0 = (vn[int(0.8 / v.tick_dt_s)] - vn[int(0.3 / v.tick_dt_s)]) / 0.5
    assert a0 == pytest.approx(1.0, abs=0.25)
    assert vn[-1] > 1.5 and vn[-1] > vn[len(vn) // 2]
    assert abs(v.truth.altitude_m - 20.0) < 0.5


@pytest.mark.slow
def test_offboard_setpoint_on_the_ground_lands_and_disarms():
    """PX4's land detector needs a descent asked for before it calls ground contact: an
    offboard position setpoint half a metre below the ground keeps asking for one (the
    position loop's vertical speed demand), and the vehicle lands and disarms."""
    v = _hover(5.0, seed=11)
    below = (0.0, 0.0, 0.5)  # 0.5 m below the ground
    v.set_offboard_setpoint(pos_N_m=below, yaw_rad=0.0)
    assert v.set_mode(*MODE.OFFBOARD).ok
    for i in range(int(20 / v.tick_dt_s)):
        if i % 25 == 0:
            v.set_offboard_setpoint(pos_N_m=below, yaw_rad=0.0)
        v.tick()
    assert v.landed_state == 1 and not v.armed
