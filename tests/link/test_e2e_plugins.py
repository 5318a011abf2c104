"""One end-to-end test per MAVSDK plugin, written the way MAVSDK's examples are written.

A real ``hexftc plant`` process (8x real time) and the real MAVSDK v4 client: action (arm,
take-off, goto, a refused disarm in the air, land, disarm on the ground with MAVSDK's NaN
param2), mission (a camera and a gimbal item, RTL after the mission), offboard attitude,
geofence (upload, a breach, GF_ACTION hold), param (PX4 names and defaults), telemetry (the
streams MAVSDK asks for, HIGHRES_IMU on the API link), failure (motor failures injected and
repaired). Times are simulation times (LOCAL_POSITION_NED.time_boot_ms), so a slow machine
makes the tests slower, never flaky.
"""

from __future__ import annotations

import asyncio
import contextlib
import math

import numpy as np
import pytest

from tests.link.plantproc import PlantProcess
from tests.link.test_e2e_mavsdk import Track

pytestmark = pytest.mark.e2e

SPEED = 8.0


@pytest.fixture(scope="module")
def plant():
    p = PlantProcess("--no-signing", "--speed-factor", str(SPEED), "--param",
                     "COM_OF_LOSS_T=3", "--param", "SYS_FAILURE_EN=1")
    yield p
    status, err = p.stop()
    assert status == 0, err
    assert "handler_error" not in err and "internal error" not in err, err


class Drone:
    """What MAVSDK's examples call ``drone``: one connection and its plugins."""

    async def connect(self, port: int):
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.failure import FailureAsync
        from mavsdk.asyncio.plugins.geofence import GeofenceAsync
        from mavsdk.asyncio.plugins.mission import MissionAsync
        from mavsdk.asyncio.plugins.offboard import OffboardAsync
        from mavsdk.asyncio.plugins.param import ParamAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        self.mavsdk = Mavsdk(Configuration.create_with_component_type(
            ComponentType.GROUND_STATION))
        await self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await self.mavsdk.first_autopilot(timeout_s=20)
        assert system is not None, "MAVSDK found no autopilot"
        self.system = system
        self.action, self.telemetry = ActionAsync(system), TelemetryAsync(system)
        self.mission, self.offboard = MissionAsync(system), OffboardAsync(system)
        self.param, self.geofence = ParamAsync(system), GeofenceAsync(system)
        self.failure = FailureAsync(system)
        self.track = Track(system)
        await self.track.start()
        await self.telemetry.set_rate_position_velocity_ned(25.0)
        print("Waiting for drone to have a global position estimate...")
        async for health in self.telemetry.subscribe_health():
            if health.is_global_position_ok and health.is_home_position_ok:
                print("-- Global position estimate OK")
                break
        return self

    async def close(self):
        await self.track.stop()
        self.mavsdk.destroy()

    async def wait_disarmed(self, sim_s: float = 60.0):
        await self.track.until(lambda t, p: False if self._armed else True, sim_s,
                               "disarmed")

    _armed = True

    async def watch_armed(self):
        async for a in self.telemetry.subscribe_armed():
            self._armed = a


def run(plant, body, timeout_s: float = 400.0):
    async def main():
        drone = await Drone().connect(plant.api_port)
        watcher = asyncio.create_task(drone.watch_armed())
        try:
            return await body(drone)
        finally:
            watcher.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watcher
            await drone.close()
    return asyncio.run(asyncio.wait_for(main(), timeout_s))


async def takeoff(drone, alt_m: float = 5.0):
    await drone.action.set_takeoff_altitude(alt_m)
    print("-- Arming")
    await drone.action.arm()
    print("-- Taking off")
    await drone.action.takeoff()
    await drone.track.until(lambda t, p: -p[2] >= alt_m - 0.3, 20.0, "take-off")


async def land(drone):
    print("-- Landing")
    await drone.action.land()
    await drone.wait_disarmed()


def test_action_arm_takeoff_goto_land_disarm(plant):
    from mavsdk.asyncio.plugins.action import ActionError

    async def body(drone):
        out = {}
        await takeoff(drone, 5.0)
        home = await drone.telemetry.home()
        from hexcore.frames import LocalProjection

        proj = LocalProjection(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        lat, lon, _ = proj.to_geodetic(8.0, 0.0, 0.0)
        print("-- Going 8 m north")
        await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 6.0, math.nan)
        await drone.track.until(lambda t, p: abs(p[0] - 8.0) < 0.5 and abs(-p[2] - 6) < 0.5,
                                20.0, "goto")
        # a disarm in the air is refused (not forced), and the vehicle keeps flying
        with pytest.raises(ActionError) as e:
            await drone.action.disarm()
        out["disarm_in_air"] = e.value.result.name
        await drone.track.sleep_sim(1.0)
        out["alt_after_refusal"] = float(-drone.track.pos[2])
        out["texts_after_refusal"] = list(drone.track.texts)
        await land(drone)
        # arm on the ground and disarm again: MAVSDK sends param2 = NaN ("unset")
        await drone.action.arm()
        await drone.action.disarm()
        await drone.track.sleep_sim(0.5)
        out["armed_after_disarm"] = await drone.telemetry.armed()
        return out

    out = run(plant, body)
    # refused by the plant (DENIED, saying why), or by MAVSDK itself, which reads the landed
    # state the plant reports (EXTENDED_SYS_STATE: in air) and does not send the command
    if out["disarm_in_air"] == "COMMAND_DENIED":
        assert any("disarm needs force" in t for t in out["texts_after_refusal"]), out
    else:
        assert out["disarm_in_air"] == "COMMAND_DENIED_NOT_LANDED", out["disarm_in_air"]
    assert out["alt_after_refusal"] > 5.0
    assert out["armed_after_disarm"] is False


def test_mission_with_camera_gimbal_items_and_rtl_after_mission(plant):
    from mavsdk.asyncio.plugins.mission import MissionItem, MissionPlan

    async def body(drone):
        home = await drone.telemetry.home()
        from hexcore.frames import LocalProjection

        proj = LocalProjection(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        items = []
        for i, (n, e) in enumerate(((12.0, 0.0), (12.0, 12.0))):
            lat, lon, _ = proj.to_geodetic(n, e, 0.0)
            items.append(MissionItem(
                latitude_deg=lat, longitude_deg=lon, relative_altitude_m=8.0, speed_m_s=5.0,
                is_fly_through=False, gimbal_pitch_deg=-45.0 if i else math.nan,
                gimbal_yaw_deg=0.0 if i else math.nan, acceptance_radius_m=1.0,
                camera_action=MissionItem.CameraAction.TAKE_PHOTO if i else
                MissionItem.CameraAction.NONE, loiter_time_s=1.0, yaw_deg=math.nan))
        print("-- Uploading mission")
        await drone.mission.set_return_to_launch_after_mission(True)
        await drone.mission.upload_mission(MissionPlan(items))
        print("-- Arming")
        await drone.action.arm()
        print("-- Starting mission")
        await drone.mission.start_mission()
        far = 0.0
        while True:
            await drone.track.sleep_sim(0.5)
            far = max(far, float(np.hypot(*drone.track.pos[:2])))
            if not drone._armed and drone.track.t > 5:
                break
            assert drone.track.t < 200, "mission + RTL not done in 200 s of simulation"
        return {"far": far, "end": drone.track.pos.copy(), "texts": list(drone.track.texts),
                "finished": await drone.mission.is_mission_finished()}

    out = run(plant, body)
    assert out["far"] > 15.0  # flew the mission
    assert float(np.hypot(*out["end"][:2])) < 1.5  # RTL after the mission: landed at home
    assert out["finished"]
    assert any("skipped" in t for t in out["texts"]), out["texts"][-10:]


def test_offboard_attitude(plant):
    from mavsdk.asyncio.plugins.offboard import Attitude

    async def body(drone):
        await takeoff(drone, 10.0)
        from hexcore.airframe import load_airframe

        af = load_airframe("hex-seed000")
        hover = af.weight_N / af.max_thrust_N  # thrust is a fraction of the maximum
        print("-- Setting initial setpoint")
        await drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, hover))
        print("-- Starting offboard")
        await drone.offboard.start()
        rolls = []

        async def stream(att):
            while True:
                await drone.offboard.set_attitude(att)
                await asyncio.sleep(0.05)

        print("-- Roll 10 at hover thrust")
        task = asyncio.create_task(stream(Attitude(10.0, 0.0, 0.0, hover)))
        try:
            await drone.track.sleep_sim(2.0)
            for _ in range(5):
                e = await drone.telemetry.attitude_euler()
                rolls.append(e.roll_deg)
                await drone.track.sleep_sim(0.2)
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        mode = (await drone.telemetry.flight_mode()).name
        await drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, hover))
        await drone.offboard.stop()
        await land(drone)
        return {"rolls": rolls, "mode": mode}

    out = run(plant, body)
    assert out["mode"] == "OFFBOARD"
    assert all(abs(r - 10.0) < 2.0 for r in out["rolls"]), out["rolls"]


def test_geofence_breach_holds(plant):
    from mavsdk.asyncio.plugins.geofence import FenceType, GeofenceData, Point, Polygon
    from mavsdk.asyncio.plugins.offboard import VelocityNedYaw

    async def body(drone):
        home = await drone.telemetry.home()
        from hexcore.frames import LocalProjection

        proj = LocalProjection(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        pts = [Point(*proj.to_geodetic(n, e, 0.0)[:2]) for n, e in
               ((-15, -15), (15, -15), (15, 15), (-15, 15))]
        print("-- Uploading geofence")
        await drone.geofence.upload_geofence(GeofenceData(
            polygons=[Polygon(pts, FenceType.INCLUSION)], circles=[]))
        await takeoff(drone, 5.0)
        await drone.offboard.set_velocity_ned(VelocityNedYaw(3.0, 0.0, 0.0, 0.0))
        await drone.offboard.start()

        async def stream():
            while True:
                await drone.offboard.set_velocity_ned(VelocityNedYaw(3.0, 0.0, 0.0, 0.0))
                await asyncio.sleep(0.05)
        task = asyncio.create_task(stream())
        try:
            await drone.track.until(lambda t, p: any("Geofence" in x for x in drone.track.texts),
                                    20.0, "geofence breach")
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        await drone.track.sleep_sim(3.0)
        mode = (await drone.telemetry.flight_mode()).name
        north = float(drone.track.pos[0])
        await drone.geofence.clear_geofence()
        await land(drone)
        return {"mode": mode, "north": north}

    out = run(plant, body)
    assert out["mode"] == "HOLD"
    assert 14.0 < out["north"] < 20.0  # stopped just outside the fence


def test_param_px4_names_and_defaults(plant):
    from mavsdk.asyncio.plugins.param import ParamError

    async def body(drone):
        p = drone.param
        out = {n: await p.get_param_float(n) for n in ("RTL_RETURN_ALT", "RTL_DESCEND_ALT",
                                                        "RTL_MIN_DIST", "RTL_LAND_DELAY")}
        out.update({n: await p.get_param_int(n) for n in ("NAV_DLL_ACT", "COM_RCL_EXCEPT",
                                                           "COM_RC_IN_MODE", "GF_ACTION",
                                                           "EKF2_HGT_REF")})
        await p.set_param_float("RTL_RETURN_ALT", 25.0)
        out["set"] = await p.get_param_float("RTL_RETURN_ALT")
        await p.set_param_float("RTL_RETURN_ALT", 60.0)
        with pytest.raises(ParamError):
            await p.set_param_float("RTL_RETURN_ALT", 1e6)
        with pytest.raises(ParamError):
            await p.set_param_int("EKF2_HGT_REF", 0)
        allp = await p.get_all_params()
        out["n"] = len(allp.int_params) + len(allp.float_params)
        return out

    out = run(plant, body)
    from sitl_plant.params import ParamStore

    assert out["RTL_RETURN_ALT"] == 60 and out["RTL_DESCEND_ALT"] == 30
    assert out["RTL_MIN_DIST"] == 10 and out["RTL_LAND_DELAY"] == 0
    assert out["NAV_DLL_ACT"] == 0 and out["COM_RC_IN_MODE"] == 3 and out["GF_ACTION"] == 2
    assert out["set"] == pytest.approx(25.0)
    assert out["n"] == len(ParamStore())


def test_telemetry_streams_and_highres_imu(plant):
    async def body(drone):
        t = drone.telemetry
        await t.set_rate_imu(50.0)
        await t.set_rate_attitude_euler(20.0)
        n0 = drone.track.t
        imus = []

        async def grab():
            async for imu in t.subscribe_imu():
                imus.append(imu)
        task = asyncio.create_task(grab())
        await drone.track.sleep_sim(2.0)
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        span = drone.track.t - n0
        gps = await t.gps_info()
        pos = await t.position()
        home = await t.home()
        fm = (await t.flight_mode()).name
        return {"imu_rate": len(imus) / span, "acc_z": imus[-1].acceleration_frd.down_m_s2,
                "fix": gps.fix_type.name, "sats": gps.num_satellites,
                # GLOBAL_POSITION_INT and LOCAL_POSITION_NED agree (north, metres)
                "dpos": abs((pos.latitude_deg - home.latitude_deg) * 111_195.0
                            - float(drone.track.pos[0])), "fm": fm}

    out = run(plant, body)
    assert 30.0 < out["imu_rate"] < 70.0  # 50 Hz of simulation time
    assert out["acc_z"] == pytest.approx(-9.81, abs=0.3)  # on the ground: the gear's reaction
    assert out["fix"] == "FIX_3D" and out["sats"] > 5 and out["dpos"] < 1.0
    assert out["fm"] in ("HOLD", "LAND")  # whatever the previous flight ended in


def test_failure_injection_and_repair(plant):
    from mavsdk.asyncio.plugins.failure import FailureError, FailureType, FailureUnit

    async def body(drone):
        await takeoff(drone, 6.0)
        f = drone.failure
        await f.inject(FailureUnit.SYSTEM_MOTOR, FailureType.SLOW, 2)
        await drone.track.sleep_sim(2.0)
        alt_partial = float(-drone.track.pos[2])
        await f.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OK, 2)
        with pytest.raises(FailureError) as e:
            await f.inject(FailureUnit.SENSOR_AIRSPEED, FailureType.OFF, 0)
        refused = e.value.result.name
        await drone.track.sleep_sim(1.0)
        texts = list(drone.track.texts)
        await land(drone)
        return {"alt_partial": alt_partial, "refused": refused, "texts": texts}

    out = run(plant, body)
    assert out["alt_partial"] > 4.5  # a 50 % motor is flown through
    assert out["refused"] == "UNSUPPORTED"  # no airspeed sensor on a multicopter
    assert any("Failure injected: motor 2 partial" in t for t in out["texts"])


def test_failure_injection_example_gps_off(plant):
    """MAVSDK's failure_injection example flow, for GPS: inject(SENSOR_GPS, OFF, 0) is
    ACCEPTED and effective (GPS_RAW_INT says no fix, as PX4 SITL's blocked receiver)."""
    from mavsdk.asyncio.plugins.failure import FailureType, FailureUnit
    from mavsdk.asyncio.plugins.telemetry import FixType

    async def gps_fix(drone):
        async for g in drone.telemetry.subscribe_gps_info():
            return g.fix_type

    async def body(drone):
        await drone.param.set_param_int("SYS_FAILURE_EN", 1)
        await takeoff(drone, 5.0)
        before = await gps_fix(drone)
        print("-- Injecting GPS failure")
        await drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
        await drone.track.sleep_sim(3.0)
        during = await gps_fix(drone)
        texts = list(drone.track.texts)
        await drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)
        await drone.track.sleep_sim(2.0)
        after = await gps_fix(drone)
        await land(drone)
        return before, during, after, texts

    before, during, after, texts = run(plant, body)
    assert before == FixType.FIX_3D and during == FixType.NO_FIX and after == FixType.FIX_3D
    assert any("Failure injected: gps off" in t for t in texts)
