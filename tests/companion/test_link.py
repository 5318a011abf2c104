"""The companion's MAVLink adapter without a plant: frames in, checks, answers out."""

from __future__ import annotations

import os
import secrets
import socket

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from companion.link import CompanionLink, FrameDecoder, parse_connect  # noqa: E402
from companion.loop import CompanionLoop  # noqa: E402
from companion.mavwire import EPOCH_2015_UNIX_S, FrameChecker, make_encoder, mavlink  # noqa: E402
from hexcore.errors import ConfigError  # noqa: E402
from hexftc.cli import main as hexftc_main  # noqa: E402

M = mavlink


def _tick_msgs(t_us: int):
    msgs = []
    for j in range(4):
        ts = t_us - 3000 + 1000 * j
        fields = 0x3F | (0x1C0 if j == 0 else 0) | (0xA00 if j == 1 else 0)
        msgs.append(M.MAVLink_highres_imu_message(ts, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03,
                                                  0.2, 0.0, 0.4, 1000.0, 0, 490.0, 20.0,
                                                  fields, 0))
    msgs.append(M.MAVLink_actuator_output_status_message(t_us, 0, [0.5] * 6 + [0.0] * 26))
    msgs.append(M.MAVLink_position_target_local_ned_message(0, 1, 0x1C0 | 0x800, 1.0, 2.0,
                                                            -3.0, 0.5, 0, 0, 0, 0, 0, 0.3, 0))
    msgs.append(M.MAVLink_heartbeat_message(M.MAV_TYPE_HEXAROTOR, M.MAV_AUTOPILOT_PX4,
                                            M.MAV_MODE_FLAG_SAFETY_ARMED | 1,
                                            (4 << 16) | (3 << 24), 4, 3))
    msgs.append(M.MAVLink_home_position_message(473977420, 85455940, 488000, 0, 0, 0,
                                                [1, 0, 0, 0], 0, 0, 0, 0))
    return msgs


def _datagram(enc, msgs) -> bytes:
    return b"".join(m.pack(enc) for m in msgs)


@pytest.fixture
def link(hexa):
    key = secrets.token_bytes(32)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        loop = CompanionLoop(hexa)
        lk = CompanionLink(hexa, loop, f"udpout:127.0.0.1:{port}", key, log=lambda _m: None)
        sent = []
        lk._send = lambda msgs: sent.append(msgs)
        yield lk, key, sent, loop
        lk.close()


def test_datagram_becomes_one_frame_and_one_answer(link):
    lk, key, sent, loop = link
    plant = make_encoder(1, 1, key)
    lk.handle_datagram(_datagram(plant, _tick_msgs(8000)), ("127.0.0.1", 1))
    assert loop.counters["frames"] == 1
    ans = sent[-1]
    act = [m for m in ans if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
    assert len(act) == 1 and act[0].time_usec == 8000 and act[0].group_mlx == 0
    np.testing.assert_allclose(act[0].controls[:6], 0.5)  # echo: a lockstep answer only
    assert not [m for m in ans if m.get_type() == "COMMAND_LONG"]


def test_decoder_maps_fields(hexa):
    from companion.mavwire import make_decoder

    enc, mdec = make_encoder(1, 1, None), make_decoder()
    msgs = [mdec.decode(bytearray(m.pack(enc))) for m in _tick_msgs(8000)]
    dec = FrameDecoder(6)
    fr = dec.frame(msgs)
    assert fr.time_us == 8000 and len(fr.imu) == 4
    np.testing.assert_allclose(fr.imu[0].accel_B_m_s2, [0.1, 0.2, -9.8])
    np.testing.assert_allclose(fr.imu[0].gyro_B_rad_s, [0.01, 0.02, 0.03])
    assert fr.mag is not None and fr.mag.time_us == 5000
    assert fr.baro is not None and fr.baro.pressure_alt_m == pytest.approx(490.0)
    assert fr.armed and fr.target.kind == "hold"
    np.testing.assert_allclose(fr.target.pos_N_m, [1, 2, -3])
    assert fr.target.yaw_rad == pytest.approx(0.3)
    assert fr.home.alt_m == pytest.approx(488.0) and fr.home.lat_deg == pytest.approx(47.397742)
    np.testing.assert_allclose(fr.motors.command, 0.5)


def test_unsigned_forged_replayed_and_unknown_frames_are_dropped(link):
    lk, key, sent, loop = link
    good = make_encoder(1, 1, key)
    lk.handle_datagram(_datagram(good, _tick_msgs(8000)), None)
    assert loop.counters["frames"] == 1
    # unsigned
    lk.handle_datagram(_datagram(make_encoder(1, 1, None), _tick_msgs(12000)), None)
    # signed with another key, with a far-future timestamp (must not lock the real sender out)
    forger = make_encoder(1, 1, secrets.token_bytes(32))
    forger.signing.timestamp += 10**12
    lk.handle_datagram(_datagram(forger, _tick_msgs(16000)), None)
    assert loop.counters["frames"] == 1
    c = lk.checker.counters
    assert c["unsigned"] >= 8 and c["bad_signature"] >= 8
    # the real sender still gets through; a replay of its datagram does not
    d = _datagram(good, _tick_msgs(20000))
    lk.handle_datagram(d, None)
    lk.handle_datagram(d, None)
    assert loop.counters["frames"] == 2 and c["replayed"] >= 8
    # garbage and a frame with an unknown message id
    raw = bytearray(M.MAVLink_heartbeat_message(1, 1, 0, 0, 0, 3).pack(make_encoder(1, 1, None)))
    raw[7] = 0xFE
    fc = FrameChecker(None)
    assert fc.split(bytes(raw) + b"\x00\x01garbage") == []
    assert fc.counters["unknown_id"] + fc.counters["bad_crc"] >= 1


def test_wrong_source_is_dropped(link):
    lk, key, sent, loop = link
    lk.handle_datagram(_datagram(make_encoder(7, 1, key), _tick_msgs(8000)), None)
    assert loop.counters["frames"] == 0 and lk.counters["wrong_source"] > 0


def test_connect_and_cli_errors(capsys):
    assert parse_connect("udpout:127.0.0.1:14560") == ("udpout", ("127.0.0.1", 14560))
    for bad in ("udp:1.2.3.4:5", "udpout:host", "udpin:h:99999"):
        with pytest.raises(ConfigError):
            parse_connect(bad)
    assert hexftc_main(["companion", "--no-signing", "--connect", "nope"]) == 2
    assert hexftc_main(["companion"]) == 2  # neither a key nor --no-signing
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err


def test_a_false_start_in_a_corrupted_frame_does_not_hide_the_next_signed_frame():
    key = bytes(range(32))
    enc = make_encoder(1, 1, key)
    enc.signing.timestamp = 10**12  # fixed, so no other byte is a start marker by chance
    bad = bytearray(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(enc))
    # a false MAVLink 2 header with unknown flags in the signature bytes, its claimed length
    # running over the good frame that follows
    bad[-10:] = bytes([0xFD, 30, 0x04, 0, 1, 1, 0, 0, 0, 0])
    bad[-14] ^= 0xFF  # and a broken checksum, so the parser looks for a frame inside it
    good = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(enc)
    # the checker's clock at that timestamp (a stream's first frame must be within a minute)
    fc = FrameChecker(key, clock=lambda: EPOCH_2015_UNIX_S + 10**12 / 100_000)
    assert fc.split(bytes(bad) + bytes(good)) == [bytes(good)]
    assert fc.counters["bad_crc"] == 1 and fc.counters["bad_flags"] == 1


def test_only_frames_much_faster_than_real_time_make_the_companion_poll_before_sleeping(link):
    """An unpaced lockstep plant (frames > SPIN_ABOVE_SPEED x real time) is answered by a
    companion that polls for the next frame (hexcore.realtime.wait_readable); frames paced
    to the wall clock at 1x or 2x never make it spin."""
    from companion.link import SPIN_ABOVE_SPEED

    lk, key, _sent, _loop = link
    plant = make_encoder(1, 1, key)
    wall = [100.0]
    lk.clock = lambda: wall[0]
    t_us = 8000
    for speed, spins in [(1.0, False), (2.0, False), (SPIN_ABOVE_SPEED * 2, True),
                         (1.0, False), (50.0, True)]:
        for _ in range(3):
            t_us += 4000
            wall[0] += 0.004 / speed
            lk.handle_datagram(_datagram(plant, _tick_msgs(t_us)), ("127.0.0.1", 1))
        assert lk._spin is spins, speed


def test_the_answer_is_packed_as_pymavlink_packs_and_signs_it(link):
    """The per-tick SET_ACTUATOR_CONTROL_TARGET goes out through hexcore.wire.payload's
    encode and one-pass signing: the same bytes as pymavlink's packing signed afterwards."""
    from hexcore.mavframe import sign_frame, split_frames

    lk, key, sent, loop = link
    plant = make_encoder(1, 1, key)
    lk.handle_datagram(_datagram(plant, _tick_msgs(8000)), ("127.0.0.1", 1))
    (act,) = [m for m in sent[-1] if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
    seq = lk.enc.seq
    fast = lk._pack(act)
    f = split_frames(fast)[0]
    assert f.signed and f.seq == seq and (f.sysid, f.compid) == (lk.enc.srcSystem,
                                                                  lk.enc.srcComponent)
    ref = make_encoder(lk.enc.srcSystem, lk.enc.srcComponent)
    ref.seq = seq
    slow = M.MAVLink_set_actuator_control_target_message(
        act.time_usec, act.group_mlx, act.target_system, act.target_component,
        act.controls).pack(ref)
    assert fast == sign_frame(slow, key, f.link_id, f.sign_timestamp)
    assert lk.enc.seq == (seq + 1) % 256
