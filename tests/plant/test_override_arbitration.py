"""Override arbitration, rule by rule (issue 10): engaged, released, timeout, re-engage,
catch-up. The plant reports the engagement every tick (SensorFrame and, on the link, the
OVR_SINCE NAMED_VALUE_INT); the watchdog counts simulation time without a valid frame; the
pacer never bursts through a stall while the override is engaged."""

from __future__ import annotations

import numpy as np
import pytest

from hexcore.wire.engagement import NOT_ENGAGED, decode_since_us, encode_since
from sitl_plant.autopilot import MAV_RESULT
from sitl_plant.link.pacing import Pacer
from sitl_plant.vehicle import PlantConfig, Vehicle

CMD = np.full(6, 0.55)
TICK_US = 4000


def _hovering():
    v = Vehicle(seed=0, config=PlantConfig(initial_altitude_m=10.0))
    v.run(0.5)
    return v


def test_engaged_state_and_since_when_are_reported_every_tick():
    v = _hovering()
    f = v.tick()
    assert not f.override_engaged and f.override_since_us == -1
    t_eng = v.time_us
    assert v.engage_override(True).ok
    for _ in range(5):
        v.submit_override(CMD)
        f = v.tick()
        assert f.override_engaged and f.override_since_us == t_eng == v.override_since_us
    # engaging again while engaged changes nothing (same since)
    assert v.engage_override(True).reason == "already engaged"
    v.submit_override(CMD)
    assert v.tick().override_since_us == t_eng


def test_released_by_the_companion_or_by_disarm():
    v = _hovering()
    v.engage_override(True)
    v.submit_override(CMD)
    v.tick()
    assert v.engage_override(False).ok
    f = v.tick()
    assert not f.override_engaged and f.override_since_us == -1
    assert f.motors.source == "autopilot"
    ev = [e for e in v.events if e.kind == "override_released"]
    assert ev and ev[-1].data["reason"] == "companion released"
    v.engage_override(True)
    v.submit_override(CMD)
    v.tick()
    assert v.disarm(force=True).ok
    assert not v.tick().override_engaged
    assert [e for e in v.events if e.kind == "override_released"][-1].data["reason"] == "disarmed"
    assert v.engage_override(True).result == MAV_RESULT.DENIED  # not armed


def test_timeout_is_com_ovr_loss_t_plus_at_most_one_tick_and_is_reported():
    v = _hovering()
    v.engage_override(True)
    v.submit_override(CMD)
    t_last = v.time_us  # the plant's time when the last valid frame arrived
    v.tick()
    released_at = None
    for _ in range(100):
        f = v.tick()
        if not f.override_engaged:
            released_at = f.motors.time_us - TICK_US  # the tick whose start released it
            break
    loss_us = int(v.params.get("COM_OVR_LOSS_T") * 1e6)
    assert released_at is not None
    assert loss_us < released_at - t_last <= loss_us + TICK_US
    ev = [e for e in v.events if e.kind == "override_timeout"][-1]
    assert ev.data["silent_ms"] == pytest.approx((released_at - t_last) / 1000)
    assert any(sev <= 2 and "timed out" in text for sev, text in v.pop_statustexts())
    # the last tick before the release still flew the companion's command
    assert f.motors.source == "autopilot"


def test_frames_just_inside_the_timeout_keep_the_override():
    v = _hovering()
    v.engage_override(True)
    loss_ticks = int(round(v.params.get("COM_OVR_LOSS_T") * 1e6 / TICK_US))
    for _ in range(10):
        v.submit_override(CMD)
        for _ in range(loss_ticks):  # exactly COM_OVR_LOSS_T between valid frames
            assert v.tick().override_engaged
    assert v.counters["override_timeouts"] == 0


def test_re_engagement_after_a_timeout_is_a_new_engagement():
    v = _hovering()
    v.engage_override(True)
    first = v.override_since_us
    v.submit_override(CMD)
    v.run(0.3)  # silence: timed out
    assert not v.override_engaged
    assert v.engage_override(True).ok
    v.submit_override(CMD)
    f = v.tick()
    assert f.override_engaged and f.override_since_us > first
    assert f.motors.source == "override"
    kinds = [e.kind for e in v.events]
    assert kinds.count("override_engaged") == 2 and kinds.count("override_timeout") == 1


def test_engagement_wire_value():
    assert encode_since(False, 123_000) == NOT_ENGAGED == -1
    assert encode_since(True, 12_345_000) == 12_345
    assert decode_since_us(12_345) == 12_345_000 and decode_since_us(-1) == -1
    assert encode_since(True, 10**15) == 2**31 - 1


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def _burst_after_stall(stall_s: float, max_lag_s: float | None, speed: float = 1.0) -> int:
    """Ticks run back to back (at one wall instant) after the plant was stopped stall_s."""
    c = Clock()
    p = Pacer(speed, c, max_lag_s=0.2)
    p.start(0)
    sim = 0
    dt = TICK_US / 1e6 / speed
    for _ in range(10):  # on time
        c.t += dt
        sim += TICK_US
        p.check_lag(sim, c.t, max_lag_s)
    c.t += stall_s  # SIGSTOP: the clock went on, the loop did not
    burst = 0
    while p.due_at(sim + TICK_US) <= c.t:  # the ticks due now run with no wait between them
        sim += TICK_US
        p.check_lag(sim, c.t, max_lag_s)
        burst += 1
        if burst > 10_000:
            break
    return burst


@pytest.mark.parametrize("speed", [1.0, 2.0])
@pytest.mark.parametrize("stall_s", [0.05, 0.1, 0.15])
def test_catch_up_never_bursts_far_while_engaged(stall_s, speed):
    """Not engaged: the pacer catches up (up to 0.2 s of wall time); engaged (the server's
    limit, a quarter of COM_OVR_LOSS_T of simulation time): at most that much, so a burst
    can never make COM_OVR_LOSS_T of simulation time pass without a chance to answer."""
    free = _burst_after_stall(stall_s, None, speed)
    assert free * TICK_US / 1e6 / speed == pytest.approx(stall_s, abs=0.005 / speed)
    limit_wall = 0.25 * 0.1 / speed
    engaged = _burst_after_stall(stall_s, limit_wall, speed)
    assert engaged * TICK_US / 1e6 <= 0.25 * 0.1 + 1e-9
    assert engaged <= 1


def test_server_catch_up_limit_follows_engagement_and_com_ovr_loss_t():
    from tests.link.rig import Rig

    rig = Rig()
    try:
        s = rig.server
        s.pacer.speed = 2.0
        assert s.catch_up_limit_s() is None  # not engaged
        v = rig.vehicle
        v.autopilot.armed = True
        v.engage_override(True)
        assert s.catch_up_limit_s() == pytest.approx(0.25 * 0.1 / 2.0)
        v.params.set("COM_OVR_LOSS_T", 0.4)
        assert s.catch_up_limit_s() == pytest.approx(0.05)
    finally:
        rig.close()


def test_a_paced_plant_hears_the_companion_between_the_ticks_of_a_catch_up():
    """The plant, not engaged, falls 60 ms behind (descheduled: here one tick sleeps) and
    catches up in a burst of ticks. A datagram the companion sent meanwhile is read before
    the burst's first tick. Such a burst once ran 12 ticks without reading the companion's
    engagement request after an override timeout (stress flight 12). Engaged, the plant
    already heard the companion before every tick, and never bursts far
    (test_catch_up_never_bursts_far_while_engaged)."""
    import threading
    import time

    from sitl_plant.link.mav import mavlink as M
    from tests.link.rig import Rig

    rig = Rig(vehicle=Vehicle(seed=0, config=PlantConfig(initial_altitude_m=5.0)))
    s, v = rig.server, rig.vehicle
    s.cfg.stop_at_s = 1.0
    s.pacer.speed = 1.0
    heard: list[int] = []
    stalled = threading.Event()
    stall_end_us: list[int] = []
    real_datagram, real_tick = s._datagram, s.tick

    def datagram(link, data, addr):
        if link is s.companion and stalled.is_set():
            heard.append(int(v.time_us))
        real_datagram(link, data, addr)

    def tick():
        real_tick()
        if s.ticks == 50:
            stalled.set()
            time.sleep(0.06)  # descheduled: the companion's datagram arrives meanwhile
            stall_end_us.append(int(v.time_us))

    s._datagram, s.tick = datagram, tick
    t = threading.Thread(target=s.run, daemon=True)
    try:
        t.start()
        assert stalled.wait(10.0)
        ovr = [0.5] * 6 + [0.0] * 2
        rig.comp.send(M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3),
                      M.MAVLink_set_actuator_control_target_message(v.time_us, 0, 1, 1, ovr))
        t.join(10.0)
        assert not t.is_alive()
    finally:
        s.stop()
        t.join(5)
        rig.close()
    assert stall_end_us and heard, "the stall did not happen or nothing was heard"
    # read at the end of the stalled tick, before the burst (15 ticks) ran
    assert heard[0] <= stall_end_us[0] + TICK_US
    assert s.pacer.slips == 0  # a burst, not a re-anchoring: the case this is about


def test_every_companion_datagram_reports_the_engagement():
    """On the link: NAMED_VALUE_INT OVR_SINCE from 1/1 in every tick's datagram, -1 before
    the engagement, then the engagement's simulation time in ms; a timeout makes it -1."""
    import math

    from hexcore.mavframe import split_frames
    from sitl_plant.link.mav import mavlink as M
    from sitl_plant.link.mav import new_codec
    from tests.link.rig import Rig

    rig = Rig(vehicle=Vehicle(seed=0, config=PlantConfig(initial_altitude_m=5.0)))
    try:
        rig.comp.send(M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        rig.pump()
        dec = new_codec(250, 0)

        def values(n):
            out = []
            for _ in range(n):
                rig.server.tick()
                msgs = []
                while True:  # the tick's datagram (and one with its STATUSTEXTs, if any)
                    try:
                        data, _ = rig.comp.sock.recvfrom(65535)
                    except BlockingIOError:
                        break
                    msgs += [dec.decode(bytearray(f.buf)) for f in split_frames(data)]
                ovr = [m for m in msgs if m.get_type() == "NAMED_VALUE_INT"
                       and m.name == "OVR_SINCE"]
                assert len(ovr) == 1 and ovr[0].get_srcComponent() == 1
                assert ovr[0].time_boot_ms == rig.vehicle.time_us // 1000
                out.append(ovr[0].value)
            return out

        assert values(3) == [-1] * 3
        rig.comp.drain()
        rig.comp.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_GUIDED_ENABLE, 0, 1,
                                                     *[math.nan] * 6))
        rig.pump()
        t_eng_ms = rig.vehicle.override_since_us // 1000
        assert t_eng_ms > 0
        rig.comp.drain()
        assert values(5) == [t_eng_ms] * 5
        assert values(40)[-1] == -1  # nobody answered for 160 ms: timed out
    finally:
        rig.close()
