"""End to end: a MAVSDK mission that ends in a return to launch, flown from the ground.

MAVSDK's ``set_return_to_launch_after_mission(True)`` appends a NAV_RETURN_TO_LAUNCH item
(MAV_FRAME_MISSION) to the upload; PX4 then climbs to RTL_RETURN_ALT, flies home, lands and
disarms. Judged on the plant's truth log (where the vehicle really is, simulation time), not
on what MAVSDK reports.
"""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from tests.link.plantproc import PlantProcess
from tests.link.test_e2e_mavsdk import Track

pytestmark = pytest.mark.e2e


async def _fly(plant: PlantProcess) -> dict:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    from hexcore.frames import LocalProjection

    out: dict = {}
    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mav.add_any_connection(f"udpin://127.0.0.1:{plant.api_port}")
        system = await mav.first_autopilot(timeout_s=20)
        assert system is not None, "MAVSDK found no autopilot"
        tel, act, mis = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
        track = Track(system)
        await track.start()
        async with asyncio.timeout(60):
            async for h in tel.subscribe_health():
                if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
                    break
        home = await tel.home()
        proj = LocalProjection(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        # a lower return height than PX4's 60 m keeps the flight short; it is still climbed to
        await ParamAsync(system).set_param_float("RTL_RETURN_ALT", 20.0)
        items = []
        for n, e in ((15.0, 0.0), (15.0, 15.0)):
            la, lo, _ = proj.to_geodetic(n, e, -10.0)
            items.append(MissionItem(latitude_deg=la, longitude_deg=lo, relative_altitude_m=10.0,
                                     speed_m_s=5.0, is_fly_through=False,
                                     acceptance_radius_m=1.0, loiter_time_s=0.0))
        await mis.set_return_to_launch_after_mission(True)
        await mis.upload_mission(MissionPlan(items))
        out["rtl_after_mission"] = await mis.get_return_to_launch_after_mission()
        await act.arm()
        await mis.start_mission()
        t0 = track.t

        async def disarmed():
            async for armed in tel.subscribe_armed():
                if not armed and track.t - t0 > 5.0:
                    return
        # a bound on waiting only: the flight is ~70 s of simulation at 4x
        await asyncio.wait_for(disarmed(), 300)
        out["flight_s"] = track.t - t0
        out["mission_finished"] = await mis.is_mission_finished()
        out["in_air"] = await tel.in_air()
        out["texts"] = list(track.texts)
        await track.stop()
    finally:
        mav.destroy()
    return out


def test_mavsdk_mission_with_rtl_after_it_returns_home_lands_and_disarms(tmp_path):
    truth = tmp_path / "truth"
    tlog = tmp_path / "flight.tlog"
    plant = PlantProcess("--no-signing", "--speed-factor", "4", "--truth-log", str(truth),
                         "--tlog", str(tlog))
    try:
        out = asyncio.run(asyncio.wait_for(_fly(plant), 600))
    finally:
        status, err = plant.stop()
    assert status == 0, err
    assert out["rtl_after_mission"] is True
    assert out["mission_finished"] is True and out["in_air"] is False
    assert "Mission finished" in out["texts"] and "Landing detected" in out["texts"], out["texts"]

    from mission.logs import read_events, read_truth

    tr, _ = read_truth(truth)
    events, _ = read_events(truth)
    # flew the mission's far corner at 10 m, climbed to RTL_RETURN_ALT, came home
    at_corner = (np.hypot(tr.pos_N_m[:, 0] - 15.0, tr.pos_N_m[:, 1] - 15.0) < 1.0) & (
        np.abs(tr.pos_N_m[:, 2] + 10.0) < 0.5)
    assert at_corner.any()
    after = tr.t_s > tr.t_s[np.argmax(at_corner)]
    assert -tr.pos_N_m[after, 2].min() == pytest.approx(20.0, abs=0.5)
    assert np.hypot(*tr.pos_N_m[-1, :2]) < 0.5 and abs(tr.pos_N_m[-1, 2]) < 0.1  # home
    kinds = [e.kind for e in events]
    assert "crash" not in kinds
    td = [e for e in events if e.kind == "touchdown"]
    assert len(td) == 1 and not td[0].data.get("crash") and td[0].data["speed_m_s"] < 1.0
    # the end of the mission was MAVSDK's RTL item, as uploaded (MISSION_ITEM_INT, cmd 20)
    from pymavlink import mavutil

    from sitl_plant.link.tlog import link_tlog_path

    log = mavutil.mavlink_connection(str(link_tlog_path(tlog, "api")), dialect="common")
    cmds = []
    while (m := log.recv_match(type="MISSION_ITEM_INT")) is not None:
        cmds.append(m.command)
    assert cmds and cmds[-1] == mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, cmds
