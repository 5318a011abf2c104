"""The plant's fast per-tick encoders, byte for byte against pymavlink's own packing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.mavframe import pack_frame, split_frames
from hexcore.messages import (
    BaroSample,
    GpsFix,
    ImuSample,
    MagSample,
    MotorOutputs,
    PathTarget,
    SensorFrame,
)
from sitl_plant.link.companion import encode_sensor_frame
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec
from sitl_plant.link.telemetry import actuator_output_status, position_target_local_ned
from sitl_plant.link.transport import UdpLink


def ref(msg, seq=7, sysid=1, compid=1) -> bytes:
    mav = new_codec(sysid, compid)
    mav.seq = seq
    return msg.pack(mav)


def fast(pair, seq=7, sysid=1, compid=1) -> bytes:
    return pack_frame(pair[0], pair[1], seq, sysid, compid)


def frame(rng, with_extras=True):
    t0 = 4_000_000
    imu = [ImuSample(t0 - 3000 + 1000 * k, rng.normal(size=3) * 0.1,
                     np.array([0.1, -0.2, -9.81]) + rng.normal(size=3)) for k in range(4)]
    f = SensorFrame(time_us=t0, imu=imu)
    if with_extras:
        f.mag = MagSample(t0 - 1500, rng.normal(size=3) * 0.3)
        f.baro = BaroSample(t0 - 2500, 488.3 + rng.normal(), 955.1, 21.5)
        f.gps = GpsFix(t0 - 110_000, 3, 47.3977420 + 1e-6 * rng.normal(), 8.5455940, 489.2,
                       np.array([1.2, -0.4, 0.1]), 0.9, 1.3, 0.12, 14)
    f.motors = MotorOutputs(t0, np.array([0.55, 0.56, -1.0, 0.54, 0.0, 1.0]), "override")
    f.target = PathTarget(t0, "orbit", np.array([1.0, 2.0, -10.0]), np.array([0.3, -3.0, 0.0]),
                          0.25)
    return f


@pytest.mark.parametrize("seed", range(5))
def test_sensor_frame_encoding_matches_pymavlink(seed):
    rng = np.random.default_rng(seed)
    f = frame(rng)
    pairs = encode_sensor_frame(f)
    assert [p[0] for p in pairs] == [105] * 4 + [113]
    for k, s in enumerate(f.imu):
        fields = 0x3F
        mx = my = mz = 0.0
        p = alt = temp = 0.0
        if k == 2:  # first sample at or after the mag sample time (t0 - 1500)
            fields |= 0x1C0
            mx, my, mz = f.mag.field_B_gauss
        if k == 1:  # baro at t0 - 2500
            fields |= 0xA00 | 0x1000
            p, alt, temp = f.baro.pressure_hpa, f.baro.pressure_alt_m, f.baro.temperature_degc
        want = M.MAVLink_highres_imu_message(
            s.time_us, *s.accel_B_m_s2, *s.gyro_B_rad_s, mx, my, mz, p, 0.0, alt, temp, fields, 0)
        assert fast(pairs[k]) == ref(want)
    g = f.gps
    want = M.MAVLink_hil_gps_message(
        g.time_us, 3, round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), round(g.alt_m * 1000), 90,
        130, round(math.hypot(1.2, 0.4) * 100), 120, -40, 10,
        round(math.degrees(math.atan2(-0.4, 1.2)) * 100) % 36000, 14, 0, 0)
    assert fast(pairs[4]) == ref(want)


def test_actuator_output_status_and_position_target_match_pymavlink():
    f = frame(np.random.default_rng(0), with_extras=False)
    vals = list(f.motors.command) + [math.nan] * 26
    want = M.MAVLink_actuator_output_status_message(f.time_us, 0b111111, vals)
    assert fast(actuator_output_status(f, f.time_us)) == ref(want)
    want = M.MAVLink_position_target_local_ned_message(
        4000, M.MAV_FRAME_LOCAL_NED, 0x1C0 | 0x800, 1.0, 2.0, -10.0, 0.3, -3.0, 0.0, 0, 0, 0,
        0.25, 0)
    assert fast(position_target_local_ned(f, 4000)) == ref(want)
    # NaN parts of the target are flagged, not sent as NaN
    f.target = PathTarget(4_000_000, "velocity", vel_N_m_s=np.array([1.0, 0, 0]))
    m = new_codec().decode(bytearray(fast(position_target_local_ned(f, 4000))))
    assert m.type_mask & 0x7 == 0x7 and m.type_mask & 0x400 and not m.type_mask & 0x38
    assert m.vx == 1.0 and m.x == 0.0


def test_trailing_zero_truncation_like_pymavlink():
    # an all-but-first-zero payload shrinks to its first byte; an all-zero one keeps a byte
    msg = M.MAVLink_system_time_message(0, 0)
    assert fast((2, bytes(12))) == ref(msg)
    msg = M.MAVLink_system_time_message(5, 0)
    assert fast((2, (5).to_bytes(8, "little") + bytes(4))) == ref(msg)


def test_links_number_their_frames():
    link = UdpLink("t", ("127.0.0.1", 0), None)
    try:
        for _ in range(300):
            link.queue_msg(M.MAVLink_heartbeat_message(13, 12, 0, 0, 4, 3))
            link.queue_msg((2, bytes(12)))
        seqs = [f.seq for f in split_frames(b"".join(link._out))]
        assert seqs == [k % 256 for k in range(600)]
    finally:
        link.close()


def test_one_pass_signed_packing_equals_pack_then_sign():
    import hashlib

    from hexcore.mavframe import pack_signed_frame, sign_frame

    key = bytes(range(32))
    payload = bytes(range(1, 64)) + bytes(5)
    a = pack_signed_frame(105, payload, 9, 1, 1, hashlib.sha256(key), 4, 0x123456789A)
    b = sign_frame(pack_frame(105, payload, 9, 1, 1), key, 4, 0x123456789A)
    assert a == b
    f = split_frames(a)[0]
    assert f.signed and f.link_id == 4 and f.sign_timestamp == 0x123456789A


@pytest.mark.parametrize("controls", [
    [0.5, 0.25, 1.0, 0.0, -1.0, 0.75, 0.0, 0.0],  # trailing zeros: the payload is truncated
    [math.nan, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7],
    [0.0] * 8,
])
def test_fast_override_decode_matches_pymavlink(controls):
    from hexcore.wire.payload import decode_checked

    raw = ref(M.MAVLink_set_actuator_control_target_message(123456789, 0, 1, 0, controls),
              sysid=1, compid=191)
    (f,) = split_frames(raw)
    a = decode_checked(f.buf)  # what the plant reads the answers with
    b = new_codec().decode(bytearray(raw))
    assert a.time_usec == b.time_usec and a.group_mlx == b.group_mlx
    assert (a.target_system, a.target_component) == (b.target_system, b.target_component)
    assert np.array_equal(np.array(a.controls), np.array(b.controls), equal_nan=True)
    assert (a.get_srcSystem(), a.get_srcComponent()) == (1, 191)


def test_a_batch_is_the_frames_packed_then_signed_one_by_one():
    import hashlib

    from hexcore.mavframe import pack_signed_frames, sign_frame

    key = bytes(range(32))
    items = [(105, bytes(range(1, 63))), (375, bytes(140)), (252, b"\x01" * 18),
             (87, bytes(range(51)) + bytes(8))]
    batch = pack_signed_frames(items, 254, 1, 1, hashlib.sha256(key), 2, 0xFFFFFFFFFFFE)
    one_by_one = [sign_frame(pack_frame(mid, p, 254 + k, 1, 1), key, 2, 0xFFFFFFFFFFFE + k)
                  for k, (mid, p) in enumerate(items)]
    assert batch == one_by_one
    assert [f.seq for f in split_frames(b"".join(batch))] == [254, 255, 0, 1]


def test_a_links_batch_equals_queueing_the_messages_one_by_one():
    """UdpLink.queue_payloads (the plant's per-tick datagram to the companion): the same
    bytes, numbers and counters as queue_msg for each pair while the clock stands still,
    timestamps strictly increasing on from the link's last one."""
    from sitl_plant.link.signing import SigningGuard

    key = bytes(range(32))
    items = [(105, bytes(range(1, 63))), (87, bytes(51)), (252, b"\x07" * 18)]
    links = [UdpLink(n, ("127.0.0.1", 0), None,
                     signer=SigningGuard(key, 3, clock=lambda: 1.7e9)) for n in "ab"]
    try:
        a, b = links
        for link in links:
            link.queue_msg((2, bytes(12)))  # the stamp a batch must go on from
        a.queue_payloads(items)
        for m in items:
            b.queue_msg(m)
        assert a._out == b._out and a._out_bytes == b._out_bytes
        assert a.codec.seq == b.codec.seq == 4
        assert a.counters["tx_frames"] == b.counters["tx_frames"] == 4
        stamps = [f.sign_timestamp for f in split_frames(b"".join(a._out))]
        assert stamps == sorted(set(stamps)) and len(stamps) == 4
        a.queue_payloads([])
        assert len(a._out) == 4
    finally:
        for link in links:
            link.close()


def test_timestamps_taken_for_a_batch_are_what_next_gives_while_the_clock_stands():
    from hexcore.wire.signing import TimestampClock

    a, b = TimestampClock(lambda: 1.7e9), TimestampClock(lambda: 1.7e9)
    first = a.take(5)
    assert [b.next() for _ in range(5)] == list(range(first, first + 5))
    assert a.last == b.last and a.next() == b.next()
    c = TimestampClock(lambda: 1.7e9)
    c.last = 10**14  # the last stamp ahead of the clock: the batch goes on after it
    assert c.take(3) == 10**14 + 1 and c.last == 10**14 + 3
    with pytest.raises(ValueError, match="at least one frame"):
        c.take(0)
    assert c.last == 10**14 + 3
