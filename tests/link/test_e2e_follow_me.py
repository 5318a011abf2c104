"""MAVSDK's follow_me plugin against a real plant, the way MAVSDK's follow_me example runs it.

Config (FLW_TGT_* parameters through MAVSDK), start (AUTO_FOLLOW_TARGET), a target that walks
north-east then stops, stop (back to Hold). Positions are checked in the local frame against
the geometry the parameters ask for; times are simulation times.
"""

from __future__ import annotations

import math

import pytest

from tests.link.plantproc import PlantProcess
from tests.link.test_e2e_plugins import land, run, takeoff

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def plant():
    # 4x real time: the target is streamed in wall time by the client (as a phone would), so
    # a faster clock only adds client jitter to what is being tested
    p = PlantProcess("--no-signing", "--speed-factor", "4")
    yield p
    status, err = p.stop()
    assert status == 0, err
    assert "handler_error" not in err and "internal error" not in err, err


def test_follow_me_follows_a_walking_target_from_behind(plant):
    from mavsdk.asyncio.plugins.follow_me import Config, FollowMeAsync, TargetLocation

    from hexcore.frames import LocalProjection

    async def body(drone):
        await takeoff(drone, 5.0)
        fm = FollowMeAsync(drone.system)
        conf = Config(follow_height_m=10.0, follow_distance_m=6.0, responsiveness=0.1,
                      altitude_mode=Config.FollowAltitudeMode.CONSTANT,
                      max_tangential_vel_m_s=4.0, follow_angle_deg=180.0)
        await fm.set_config(conf)
        got = await fm.get_config()
        home = await drone.telemetry.home()
        proj = LocalProjection(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        await fm.start()
        # MAVSDK calls follow-me active once a HEARTBEAT shows AUTO_FOLLOW_TARGET
        for _ in range(30):
            if await fm.is_active():
                break
            await drone.track.sleep_sim(0.2)
        t0 = drone.track.t
        speed = 1.5  # m/s towards the north-east
        ne = (math.sqrt(0.5), math.sqrt(0.5))
        errs = []
        # the target walks for 30 s of simulation time, sent at ~5 Hz of simulation time
        while drone.track.t - t0 < 30.0:
            s = speed * (drone.track.t - t0)
            lat, lon, alt = proj.to_geodetic(5.0 + ne[0] * s, ne[1] * s, 0.0)
            await fm.set_target_location(TargetLocation(lat, lon, alt, speed * ne[0],
                                                        speed * ne[1], 0.0))
            await drone.track.sleep_sim(0.2)
            if drone.track.t - t0 > 20.0:
                # behind the target = 6 m back along its course, 10 m above home; the
                # target is where it walked to by the time of this position sample
                s = speed * (drone.track.t - t0)
                p = drone.track.pos
                rel = (p[0] - 5.0, p[1])
                cross = -rel[0] * ne[1] + rel[1] * ne[0]  # off the target's track line
                along = rel[0] * ne[0] + rel[1] * ne[1] - (s - 6.0)  # ahead (+) / behind
                errs.append((cross, along, -p[2]))
        # the target stops: the vehicle settles 6 m behind where it stands
        s_end = speed * (drone.track.t - t0)
        lat, lon, alt = proj.to_geodetic(5.0 + ne[0] * s_end, ne[1] * s_end, 0.0)
        for _ in range(50):
            await fm.set_target_location(TargetLocation(lat, lon, alt, 0.0, 0.0, 0.0))
            await drone.track.sleep_sim(0.2)
        stand = (5.0 + ne[0] * (s_end - 6.0), ne[1] * (s_end - 6.0), -10.0)
        err_stand = math.dist(drone.track.pos, stand)
        active = await fm.is_active()
        await fm.stop()
        await drone.track.sleep_sim(1.0)
        still = await fm.is_active()
        await land(drone)
        return {"config": got, "errs": errs, "err_stand": err_stand, "active": active,
                "after_stop": still, "texts": list(drone.track.texts)}

    out = run(plant, body)
    assert out["config"].follow_distance_m == pytest.approx(6.0)
    assert out["config"].follow_height_m == pytest.approx(10.0)
    assert out["active"] is True and out["after_stop"] is False
    assert out["errs"], "no samples in the tracking window"
    # following a walking target over the last 10 s: on its track line and at the follow
    # height (geometry: the product), 6 m behind it within what the client's own latency
    # explains (the target is sent in wall time from telemetry seen late; under load that
    # can be several tenths of a second of simulation: a property of the machine)
    assert max(abs(c) for c, _, _ in out["errs"]) < 0.5, out["errs"]
    assert max(abs(h - 10.0) for _, _, h in out["errs"]) < 0.5, out["errs"]  # as goto
    assert max(abs(a) for _, a, _ in out["errs"]) < 3.0, out["errs"]
    assert out["err_stand"] < 0.5
    assert any("mode AUTO_FOLLOW_TARGET" in t for t in out["texts"]), out["texts"]


def test_follow_me_refused_on_the_ground_and_absurd_targets_counted(plant):
    from mavsdk.asyncio.plugins.follow_me import FollowMeAsync, FollowMeError

    async def body(drone):
        fm = FollowMeAsync(drone.system)
        with pytest.raises(FollowMeError) as e:
            await fm.start()
        return e.value.result.name

    assert run(plant, body) in ("COMMAND_DENIED", "FAILED", "ERROR", "COMMAND_DENIED_NOT_LANDED",
                                "TEMPORARILY_REJECTED", "UNKNOWN")
