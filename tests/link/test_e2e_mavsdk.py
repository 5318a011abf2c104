"""End to end: the real MAVSDK v4 client against a started ``hexftc plant`` process.

One plant process, one MAVSDK connection, two flights (the acceptance list in issue 4):

1. connect, read and set parameters, arm, take off to 10 m (within 0.3 m in 15 s of
   simulation), orbit r = 10 m at 3 m/s for a full lap (radius error RMS <= 0.3 m), a
   4-waypoint mission reported item by item, offboard position setpoints reached within
   0.3 m, land and disarm;
2. arm, take off, inject a motor failure through the failure plugin: the baseline autopilot
   (no failure handling, plain mixer MC_MIXER_MODE = 1) crashes and the plant reports it.

Times are simulation times, read from LOCAL_POSITION_NED.time_boot_ms (the plant stamps it
with its simulation clock), so a slow machine makes the test slower, never flaky. The plant
runs at 8x real time to keep the test short; how well it keeps that pace is a figure of the
machine, printed by ``benchmarks/pacing.py``, not asserted here.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math

import numpy as np
import pytest

from tests.link.plantproc import PlantProcess

pytestmark = pytest.mark.e2e

SPEED = 8.0


class Track:
    """LOCAL_POSITION_NED samples (simulation time) and STATUSTEXTs, via mavlink_direct."""

    def __init__(self, system):
        from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync

        self.direct = MavlinkDirectAsync(system)
        self.samples: list[tuple[float, np.ndarray]] = []
        self.texts: list[str] = []
        self.modes: list[int] = []
        self._tasks: list[asyncio.Task] = []
        self._new = asyncio.Event()

    async def start(self):
        self._tasks = [asyncio.create_task(self._pos()), asyncio.create_task(self._text())]

    async def stop(self):
        for t in self._tasks:
            t.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t

    async def _pos(self):
        async for m in self.direct.subscribe_message("LOCAL_POSITION_NED"):
            if (m.system_id, m.component_id) != (1, 1):
                continue
            f = json.loads(m.fields_json)
            self.samples.append((f["time_boot_ms"] / 1000.0,
                                 np.array([f["x"], f["y"], f["z"]], dtype=float)))
            self._new.set()

    async def _text(self):
        async for m in self.direct.subscribe_message("STATUSTEXT"):
            self.texts.append(json.loads(m.fields_json)["text"].rstrip("\x00"))

    @property
    def t(self) -> float:
        return self.samples[-1][0] if self.samples else 0.0

    @property
    def pos(self) -> np.ndarray:
        return self.samples[-1][1]

    async def until(self, pred, sim_s: float, what: str, stall_wall_s: float = 60.0):
        """Wait until pred(t, pos) holds; fail after sim_s of simulation time (or when no
        sample came for ``stall_wall_s`` of wall time: a bound on waiting, generous)."""
        t_end = self.t + sim_s
        while True:
            if self.samples and pred(self.t, self.pos):
                return self.t
            if self.t > t_end:
                raise AssertionError(f"{what}: not within {sim_s} s of simulation "
                                     f"(pos {self.pos}; last texts {self.texts[-6:]})")
            self._new.clear()
            try:
                await asyncio.wait_for(self._new.wait(), stall_wall_s)
            except TimeoutError:
                raise AssertionError(f"{what}: telemetry stalled") from None

    async def sleep_sim(self, sim_s: float):
        t_end = self.t + sim_s
        await self.until(lambda t, p: t >= t_end, sim_s + 1, "sleep")


async def flights(plant: PlantProcess) -> dict:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync, OrbitYawBehavior
    from mavsdk.asyncio.plugins.failure import FailureAsync, FailureType, FailureUnit
    from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
    from mavsdk.asyncio.plugins.param import ParamAsync, ParamError
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

    from hexcore.frames import LocalProjection
    from sitl_plant.params import ParamStore

    out: dict = {}
    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mav.add_any_connection(f"udpin://127.0.0.1:{plant.api_port}")
        system = await mav.first_autopilot(timeout_s=20)
        assert system is not None, "MAVSDK found no autopilot"
        tel, act, par = TelemetryAsync(system), ActionAsync(system), ParamAsync(system)
        mis, off = MissionAsync(system), OffboardAsync(system)
        track = Track(system)
        await track.start()
        await tel.set_rate_position_velocity_ned(25.0)

        async def wait_health():
            async for h in tel.subscribe_health():
                if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
                    return h
        await asyncio.wait_for(wait_health(), 30)
        home = await tel.home()
        proj = LocalProjection(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)

        # ---------------------------------------------------------------- parameters
        store = ParamStore()
        assert await par.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(2.5)
        await par.set_param_float("MIS_TAKEOFF_ALT", 10.0)
        assert await par.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(10.0)
        assert await par.get_param_int("SYS_FAILURE_EN") == 0
        allp = await par.get_all_params()
        n_int = sum(1 for n in store.names() if store.type_of(n) == "INT32")
        assert len(allp.int_params) == n_int
        assert len(allp.float_params) == len(store) - n_int
        with pytest.raises(ParamError):  # out of range: refused, value unchanged
            await par.set_param_float("MIS_TAKEOFF_ALT", 5000.0)
        assert await par.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(10.0)
        # this test streams offboard setpoints at 20 Hz of wall clock = 2.5 Hz of simulation
        # at 8x; a loaded machine (a busy neighbour on one core and other test processes)
        # stalls the stream: gaps of 0.4 s wall (3.4 s of simulation) are common there and
        # 10 s of simulation once tripped the failsafe. Allow 30 s of simulation (3.75 s
        # wall) between setpoints: a property of the client's machine, not of the plant,
        # whose loss failsafe tests/plant/test_autopilot.py covers at the default 0.5 s
        # (PX4 SITL at a speed factor needs the same)
        await par.set_param_float("COM_OF_LOSS_T", 30.0)

        # ---------------------------------------------------------------- take-off
        await act.arm()
        t0 = track.t
        await act.takeoff()
        t_reach = await track.until(lambda t, p: abs(-p[2] - 10.0) <= 0.3, 15.0,
                                    "take-off to 10 m")
        out["takeoff_s"] = t_reach - t0
        await track.sleep_sim(2.0)
        assert abs(-track.pos[2] - 10.0) <= 0.3

        # ---------------------------------------------------------------- orbit
        start = track.pos.copy()
        centre_ned = start + np.array([10.0, 0.0, 0.0])  # the vehicle starts on the circle
        lat, lon, alt = proj.to_geodetic(*centre_ned)
        await act.do_orbit(10.0, 3.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, lat, lon,
                           alt)
        await track.sleep_sim(4.0)  # settle onto the circle at speed
        lap_s = 2 * math.pi * 10.0 / 3.0
        i0 = len(track.samples)
        await track.sleep_sim(1.05 * lap_s)  # a full lap plus a little
        lap = track.samples[i0:]
        xy = np.array([p[:2] - centre_ned[:2] for _, p in lap])
        r = np.hypot(xy[:, 0], xy[:, 1])
        out["orbit_rms_m"] = float(np.sqrt(np.mean((r - 10.0) ** 2)))
        ang = np.unwrap(np.arctan2(xy[:, 1], xy[:, 0]))
        out["orbit_lap_rad"] = float(abs(ang[-1] - ang[0]))
        out["orbit_alt_err_m"] = float(np.max(np.abs(-np.array([p[2] for _, p in lap]) - 10)))

        # ---------------------------------------------------------------- mission
        here = track.pos.copy()
        wps_ned = [here + d for d in (np.array([10.0, 0, 0]), np.array([10.0, 10, 0]),
                                      np.array([0.0, 10, 0]), np.array([0.0, 0, 0]))]
        items = []
        for p in wps_ned:
            la, lo, _ = proj.to_geodetic(*p)
            items.append(MissionItem(latitude_deg=la, longitude_deg=lo, relative_altitude_m=12.0,
                                     speed_m_s=4.0, is_fly_through=False,
                                     acceptance_radius_m=1.0, loiter_time_s=0.0))
        await mis.upload_mission(MissionPlan(items))
        back = await mis.download_mission()
        assert len(back.mission_items) == 4
        for a, b in zip(back.mission_items, items, strict=True):
            assert a.latitude_deg == pytest.approx(b.latitude_deg, abs=1e-7)
            assert a.relative_altitude_m == pytest.approx(12.0, abs=1e-3)
        progress = []

        async def watch_progress():
            async for mp in mis.subscribe_mission_progress():
                progress.append((mp.current, mp.total))
        ptask = asyncio.create_task(watch_progress())
        await mis.start_mission()
        t_start = track.t
        while not await mis.is_mission_finished():
            assert track.t - t_start < 90, "mission not finished in 90 s of simulation"
            await track.sleep_sim(0.5)
        await track.sleep_sim(1.0)
        ptask.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await ptask
        out["mission_progress"] = progress
        out["mission_end_err_m"] = float(np.linalg.norm(track.pos[:2] - wps_ned[-1][:2]))

        # ---------------------------------------------------------------- offboard
        p0 = track.pos.copy()
        await off.set_position_ned(PositionNedYaw(p0[0], p0[1], p0[2], 0.0))
        await off.start()
        errs = []
        for target in (p0 + np.array([5.0, -5.0, -2.0]), p0 + np.array([-3.0, 4.0, 1.0])):
            await off.set_position_ned(PositionNedYaw(*target, 0.0))

            async def keep_streaming(target=target):
                while True:
                    await off.set_position_ned(PositionNedYaw(*target, 0.0))
                    await asyncio.sleep(0.05)
            stream = asyncio.create_task(keep_streaming())
            try:
                await track.until(lambda t, p, tg=target: np.linalg.norm(p - tg) <= 0.3, 25.0,
                                  f"offboard setpoint {target}")
                await track.sleep_sim(3.0)
                errs.append(float(np.linalg.norm(track.pos - target)))
            finally:
                stream.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await stream
        out["offboard_err_m"] = errs
        out["flight_mode_offboard"] = FlightMode(await tel.flight_mode()).name
        await off.stop()

        # ---------------------------------------------------------------- land, disarm
        await act.land()

        async def landed_and_disarmed():
            async for armed in tel.subscribe_armed():
                if not armed:
                    return
        await asyncio.wait_for(landed_and_disarmed(), 60)
        out["landed_alt_m"] = float(-track.pos[2])
        out["in_air_after_land"] = await tel.in_air()

        # ---------------------------------------------------------------- failure
        from mavsdk.asyncio.plugins.failure import FailureError

        # refused while SYS_FAILURE_EN = 0: by the plant (DENIED, with a STATUSTEXT), or by
        # MAVSDK itself (DISABLED) if its failure plugin has already read the parameter
        with pytest.raises(FailureError) as refused:
            await FailureAsync(system).inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
        out["refused_result"] = refused.value.args[0].name
        await par.set_param_int("SYS_FAILURE_EN", 1)
        fail = FailureAsync(system)
        await par.set_param_float("MIS_TAKEOFF_ALT", 6.0)
        # the plain baseline mixer (pseudo-inverse + clipping, no desaturation): with PX4's
        # desaturating mixer (MC_MIXER_MODE 0) this hexarotor survives one dead motor by
        # idling the opposite one, which tests/plant covers
        await par.set_param_int("MC_MIXER_MODE", 1)
        await act.arm()
        await act.takeoff()
        await track.until(lambda t, p: -p[2] >= 5.5, 20.0, "second take-off")
        await track.sleep_sim(1.0)
        await fail.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
        t_fail = track.t
        await track.until(lambda t, p: any("Crash" in x for x in track.texts), 20.0,
                          "crash report after the motor failure")
        out["crash_after_s"] = track.t - t_fail
        out["texts"] = list(track.texts)
        await track.sleep_sim(2.0)
        out["armed_after_crash"] = await tel.armed()
        await track.stop()
    finally:
        mav.destroy()
    return out


def test_mavsdk_flies_the_acceptance_sequence(tmp_path):
    tlog = tmp_path / "e2e.tlog"
    plant = PlantProcess("--no-signing", "--speed-factor", str(SPEED), "--tlog", str(tlog),
                         "--truth-log", str(tmp_path / "truth"))
    try:
        # a bound on waiting only (the flights take ~1 min on an idle machine): every
        # judgement below is in simulation time; the plant's pace is benchmarks/pacing.py's
        out = asyncio.run(asyncio.wait_for(flights(plant), 900))
    finally:
        status, err = plant.stop()
    print(json.dumps({k: v for k, v in out.items() if k != "texts"}, indent=1))
    print(err)
    assert status == 0, err

    assert out["takeoff_s"] <= 15.0
    assert out["orbit_lap_rad"] >= 2 * math.pi
    assert out["orbit_rms_m"] <= 0.3
    assert out["orbit_alt_err_m"] <= 0.5
    # progress reported item by item: 1, 2, 3, 4 of 4 in order
    currents = [c for c, total in out["mission_progress"] if total == 4]
    assert [c for i, c in enumerate(currents) if i == 0 or c != currents[i - 1]][-4:] == [
        1, 2, 3, 4]
    assert out["mission_end_err_m"] <= 1.0
    assert all(e <= 0.3 for e in out["offboard_err_m"])
    assert out["flight_mode_offboard"] == "OFFBOARD"
    assert out["landed_alt_m"] <= 0.2 and out["in_air_after_land"] is False
    assert out["crash_after_s"] <= 15.0 and out["armed_after_crash"] is False
    # the tlog holds the whole conversation and opens with pymavlink
    from pymavlink import mavutil

    from sitl_plant.link.tlog import link_tlog_path

    # one tlog per link: MAVSDK's conversation is on the API link
    log = mavutil.mavlink_connection(str(link_tlog_path(tlog, "api")), dialect="common")
    kinds = set()
    inject_acks = []
    while (m := log.recv_match()) is not None:
        kinds.add(m.get_type())
        if m.get_type() == "COMMAND_ACK" and m.command == mavutil.mavlink.MAV_CMD_INJECT_FAILURE:
            inject_acks.append(mavutil.mavlink.enums["MAV_RESULT"][m.result].name)
    # The refusal while SYS_FAILURE_EN = 0 comes from the plant (DENIED and a STATUSTEXT
    # saying why) unless MAVSDK's failure plugin had already read the parameter (0, as the
    # plant served it) and refused without sending (DISABLED); the plant's answers to what
    # was sent say which, and the enabled injection was the one accepted.
    if out["refused_result"] == "DENIED":
        assert any("SYS_FAILURE_EN" in t for t in out["texts"]), out["texts"]
        assert inject_acks == ["MAV_RESULT_DENIED", "MAV_RESULT_ACCEPTED"], inject_acks
    else:
        assert out["refused_result"] == "DISABLED", out["refused_result"]
        assert inject_acks == ["MAV_RESULT_ACCEPTED"], inject_acks
    for k in ("HEARTBEAT", "COMMAND_LONG", "COMMAND_ACK", "MISSION_ITEM_INT",
              "MISSION_ITEM_REACHED", "SET_POSITION_TARGET_LOCAL_NED", "PARAM_VALUE",
              "GLOBAL_POSITION_INT"):
        assert k in kinds, k
    events = [json.loads(x) for x in (tmp_path / "truth" / "events.jsonl").read_text().splitlines()]
    assert [e["motor"] for e in events if e["kind"] == "fault"] == [1]
    assert any(e["kind"] == "crash" for e in events)
