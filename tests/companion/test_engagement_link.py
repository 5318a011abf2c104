"""The companion's MAVLink adapter and the engagement: the plant's OVR_SINCE report, refused
engagements, a backlog after a stall answered once, a faster heartbeat while the link is
lost (a restarted plant hears the companion within 0.2 s), FTC_REENG in the status."""

from __future__ import annotations

import os
import socket

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from companion.link import CompanionLink, FrameDecoder, status_messages  # noqa: E402
from companion.loop import CompanionConfig, CompanionLoop  # noqa: E402
from companion.mavwire import make_decoder, make_encoder, mavlink  # noqa: E402
from hexcore.messages import CompanionStatus, OverrideCommand  # noqa: E402
from tests.companion.test_link import _tick_msgs  # noqa: E402
from tests.conftest import free_udp_port  # noqa: E402

M = mavlink


def _ovr(t_us, value):
    return M.MAVLink_named_value_int_message(t_us // 1000, b"OVR_SINCE", value)


def _decode(msgs):
    enc, dec = make_encoder(1, 1), make_decoder()
    return [dec.decode(bytearray(m.pack(enc))) for m in msgs]


def test_decoder_takes_the_engagement_from_ovr_since():
    d = FrameDecoder(6)
    f = d.frame(_decode(_tick_msgs(8000) + [_ovr(8000, -1)]))
    assert not f.override_engaged and f.override_since_us == -1
    f = d.frame(_decode(_tick_msgs(12000) + [_ovr(12000, 8)]))
    assert f.override_engaged and f.override_since_us == 8000
    # ACTUATOR_OUTPUT_STATUS.active says who drove the motors this tick, not the engagement
    f = d.frame(_decode(_tick_msgs(16000) + [_ovr(16000, -1)]))
    assert not f.override_engaged


class Clock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def _link(hexa, clock=None):
    loop = CompanionLoop(hexa, CompanionConfig(precompute_plans=False))
    lk = CompanionLink(hexa, loop, f"udpin:127.0.0.1:{free_udp_port()}", None, log=lambda _m: None,
                       **({"clock": clock} if clock else {}))
    sent = []
    lk._send = lambda msgs: sent.append(msgs)
    return lk, loop, sent


def test_a_backlog_is_stepped_frame_by_frame_and_answered_once(hexa):
    # a clock that does not move: the whole backlog is read within ANSWER_EVERY_S
    lk, loop, sent = _link(hexa, Clock())
    try:
        port = lk.sock.getsockname()[1]
        enc = make_encoder(1, 1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as plant:
            for k in range(10):  # 40 ms of datagrams queued while the companion was stopped
                t = 8000 + 4000 * k
                plant.sendto(b"".join(m.pack(enc) for m in _tick_msgs(t) + [_ovr(t, -1)]),
                             ("127.0.0.1", port))
            lk.poll(0.5)
        assert loop.counters["frames"] == 10
        answers = [m for msgs in sent for m in msgs
                   if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
        assert [a.time_usec for a in answers] == [8000 + 4000 * 9]  # the newest only
        assert lk.counters["answers_skipped"] == 9
    finally:
        lk.close()


def _poll_a_slow_backlog(lk, clk, engaged_motor):
    """Ten frames (8 … 44 ms, the plant's override report ``engaged_motor``) queued at once,
    then one poll in which stepping each frame takes 8 ms of the link's clock."""
    port = lk.sock.getsockname()[1]
    enc = make_encoder(1, 1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as plant:
        for k in range(10):
            t = 8000 + 4000 * k
            plant.sendto(b"".join(m.pack(enc) for m in _tick_msgs(t) + [_ovr(t, engaged_motor)]),
                         ("127.0.0.1", port))
        real_ingest = lk._ingest

        def slow_ingest(data, addr, control=True):
            real_ingest(data, addr, control)
            clk.t += 0.008

        lk._ingest = slow_ingest
        lk.poll(0.5)


def test_a_long_backlog_is_still_answered_every_20_ms(hexa):
    clk = Clock()
    lk, loop, sent = _link(hexa, clk)
    try:
        _poll_a_slow_backlog(lk, clk, engaged_motor=-1)
        answers = [m.time_usec for msgs in sent for m in msgs
                   if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
        # the first frame read 20 ms or more after the last answer is answered (the 4th and
        # the 8th: 24 ms), and the newest at the end
        assert answers == [20000, 36000, 44000]
    finally:
        lk.close()


def test_a_long_backlogs_keep_alive_answers_hold_the_last_command(hexa):
    """Stress flight 22: after a 300 ms stall the companion worked through its backlog for
    ~90 ms, and its keep-alive answers carried commands flown from frames up to 344 ms old;
    the plant applied them (the vehicle had meanwhile been spun up by the plant's takeover)
    and it rolled to 22°. Only the newest frame is flown; the answers on the way hold the
    last command, and the plant hears them every 20 ms as before."""
    clk = Clock()
    lk, loop, sent = _link(hexa, clk)
    loop.controller = object()  # a failure isolated: the companion wants the motors
    loop._last_cmd = np.full(6, 0.55)
    flown = []

    def step(frame, control=True):
        loop._last_time_us = frame.time_us
        if not control:
            return OverrideCommand(time_us=frame.time_us)
        flown.append(frame.time_us)
        loop._last_cmd = np.full(6, frame.time_us * 1e-5)  # 0.44 for the newest frame
        return OverrideCommand(time_us=frame.time_us, command=loop._last_cmd)

    loop.step = step
    try:
        _poll_a_slow_backlog(lk, clk, engaged_motor=4)
        answers = [(m.time_usec, tuple(round(c, 6) for c in m.controls[:6]))
                   for msgs in sent for m in msgs if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
        assert [a[0] for a in answers] == [20000, 36000, 44000]  # the plant hears us
        assert flown == [44000]  # only the newest frame was flown
        assert answers[0][1] == answers[1][1] == (0.55,) * 6  # held, not flown from old frames
        assert answers[2][1] == (0.44,) * 6
        assert lk.counters["answers_held"] == 2
    finally:
        lk.close()


def test_the_newest_datagram_of_a_signed_backlog_asks_for_the_override_first(hexa):
    """After a stall the plant's newest frame says it took the motors back: the engage
    request goes out before the backlog is stepped, and looking at the newest datagram
    first leaves every older one acceptable (no signature recorded: no replays)."""
    key = bytes(range(32))
    loop = CompanionLoop(hexa, CompanionConfig(precompute_plans=False))
    lk = CompanionLink(hexa, loop, f"udpin:127.0.0.1:{free_udp_port()}", key, log=lambda _m: None,
                       clock=Clock())
    sent, stepped, controls = [], [], []
    lk._send = lambda msgs: sent.append(msgs)
    loop.controller = object()  # a failure isolated: the companion wants the motors
    loop._last_cmd = np.full(6, 0.55)
    loop._last_time_us = 4000
    loop._plant_engaged = True

    def step(frame, control=True):  # records the order; the plant's report synced as the
        stepped.append(frame.time_us)  # loop does
        controls.append(control)
        loop._last_time_us = frame.time_us
        loop._sync_engagement(frame)
        return OverrideCommand(time_us=frame.time_us, command=loop._last_cmd,
                               engage=loop._want_engage(frame.time_us))

    loop.step = step
    try:
        port = lk.sock.getsockname()[1]
        enc = make_encoder(1, 1, key)
        lk.frames.armed = True  # what the frames before the stall said
        lk.peer = ("127.0.0.1", 9)  # and where they came from
        times = [8000 + 4000 * k for k in range(20)]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as plant:
            for t in times:  # engaged (since 4 ms) for 10 frames, then the watchdog's release
                plant.sendto(b"".join(m.pack(enc) for m in _tick_msgs(t) +
                                      [_ovr(t, 4 if t < 48000 else -1)]), ("127.0.0.1", port))
            lk.poll(0.5)
        assert stepped == times  # every frame stepped, in order, none rejected
        assert controls == [False] * 19 + [True]  # only the answered (newest) one flown
        assert lk.checker.counters["replayed"] == 0 and loop.counters["frames"] == 0
        first = next(msgs for msgs in sent  # the first answer (after the heartbeat)
                     if any(m.get_type() == "SET_ACTUATOR_CONTROL_TARGET" for m in msgs))
        kinds = [m.get_type() for m in first]
        assert kinds[0] == "COMMAND_LONG" and first[0].command == M.MAV_CMD_NAV_GUIDED_ENABLE
        act = next(m for m in first if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET")
        assert act.time_usec == times[-1] and act.controls[:6] == pytest.approx([0.55] * 6)
        engages = [m for msgs in sent for m in msgs if m.get_type() == "COMMAND_LONG"
                   and m.command == M.MAV_CMD_NAV_GUIDED_ENABLE and m.param1 == 1.0]
        assert len(engages) == 1 and lk.counters["engaged_ahead"] == 1
    finally:
        lk.close()


def test_a_refused_engagement_is_counted(hexa):
    lk, loop, sent = _link(hexa)
    try:
        ack = M.MAVLink_command_ack_message(M.MAV_CMD_NAV_GUIDED_ENABLE, M.MAV_RESULT_DENIED,
                                            0, 0, 1, 191)
        enc = make_encoder(1, 1)
        lk.handle_datagram(b"".join(m.pack(enc) for m in _tick_msgs(8000) + [ack]), None)
        assert lk.counters["engage_refused"] == 1 and loop.counters["engage_refused"] == 1
    finally:
        lk.close()


def test_heartbeat_goes_to_5_hz_while_the_link_is_lost(hexa):
    clk = Clock()
    lk, loop, sent = _link(hexa, clk)
    lk.peer = ("127.0.0.1", 9)
    try:
        enc = make_encoder(1, 1)
        lk.handle_datagram(b"".join(m.pack(enc) for m in _tick_msgs(8000)), None)

        t_us = [8000]

        def heartbeats_in(seconds, feed=False):
            n0 = sum(m.get_type() == "HEARTBEAT" for msgs in sent for m in msgs)
            for _ in range(round(seconds / 0.01)):
                clk.t += 0.01
                if feed:  # the plant talks: a frame every 10 ms
                    t_us[0] += 4000
                    lk.handle_datagram(b"".join(m.pack(enc) for m in _tick_msgs(t_us[0])),
                                       None)
                lk.poll(0.0)
            return sum(m.get_type() == "HEARTBEAT" for msgs in sent for m in msgs) - n0

        heartbeats_in(0.15)
        assert loop.state == "link-lost"  # 150 ms without frames
        assert 9 <= heartbeats_in(2.0) <= 10  # every 0.2 s: a restarted plant finds us quickly
        assert heartbeats_in(2.0, feed=True) <= 3  # talking again: 1 Hz
        assert loop.state != "link-lost"
    finally:
        lk.close()


def test_status_carries_the_reengagement_count():
    st = CompanionStatus(time_us=1_000_000, state="engaging")
    msgs = {m.name if isinstance(m.name, str) else m.name.decode(): m.value
            for m in status_messages(st, 1_000_000, reengagements=3)}
    assert msgs["FTC_REENG"] == 3 and msgs["FTC_STATE"] == 5
