"""The companion link's signing guard: key files, replay, old timestamps, forged futures."""

from __future__ import annotations

import pytest

from hexcore.errors import ConfigError
from hexcore.mavframe import sign_frame, split_frames
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec
from sitl_plant.link.signing import (
    EPOCH_2015_UNIX_S,
    NEW_STREAM_WINDOW,
    SigningGuard,
    load_key,
    parse_key,
    signing_time_now,
)

KEY = bytes.fromhex("00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff")
WALL = EPOCH_2015_UNIX_S + 300_000_000.0  # a fixed wall clock for the guard (2024-ish)
NOW_TS = int((WALL - EPOCH_2015_UNIX_S) * 100_000)


def frame(ts, key=KEY, link_id=0, sysid=1, compid=191, t_us=4000):
    mav = new_codec(sysid, compid)
    raw = M.MAVLink_set_actuator_control_target_message(t_us, 0, 1, 1, [0.5] * 8).pack(mav)
    return split_frames(sign_frame(raw, key, link_id, ts))[0]


def unsigned_frame():
    raw = M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(new_codec(1, 191))
    return split_frames(raw)[0]


def guard():
    return SigningGuard(KEY, clock=lambda: WALL)


def test_signing_time_units():
    assert signing_time_now(lambda: EPOCH_2015_UNIX_S + 1.0) == 100_000  # 10 µs units


def test_parse_key_accepts_openssl_hex_with_newline():
    assert parse_key(KEY.hex() + "\n") == KEY
    assert parse_key("0x" + KEY.hex().upper()) == KEY


@pytest.mark.parametrize("text,needle", [
    ("abcd", "64 hex characters"),
    ("zz" * 32, "not hexadecimal"),
    (KEY.hex() + "00", "64 hex characters"),
])
def test_parse_key_rejects_bad_keys_with_one_line_errors(text, needle):
    with pytest.raises(ConfigError) as e:
        parse_key(text, "k.key")
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_load_key_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_key(tmp_path / "nope.key")
    p = tmp_path / "k.key"
    p.write_text(KEY.hex() + "\n")
    assert load_key(p) == KEY


def test_authentic_fresh_frames_accepted_in_order():
    g = guard()
    assert g.check(frame(NOW_TS)) is None
    assert g.check(frame(NOW_TS + 1)) is None
    assert g.counters["accepted"] == 2


def test_unsigned_rejected():
    g = guard()
    assert g.check(unsigned_frame()) == "unsigned"
    assert g.counters["unsigned"] == 1


def test_wrong_key_rejected():
    g = guard()
    assert g.check(frame(NOW_TS, key=bytes(32))) == "bad_signature"


def test_replayed_frame_rejected():
    g = guard()
    f = frame(NOW_TS + 5)
    assert g.check(f) is None
    assert g.check(f) == "replayed"
    assert g.check(frame(NOW_TS + 4)) == "replayed"  # older than the stream's newest
    assert g.counters["replayed"] == 2


def test_old_timestamp_on_a_new_stream_rejected():
    g = guard()
    assert g.check(frame(NOW_TS - NEW_STREAM_WINDOW - 1)) == "old_timestamp"
    assert g.check(frame(NOW_TS - NEW_STREAM_WINDOW + 100)) is None  # within a minute


def test_forged_future_timestamp_cannot_lock_out_the_genuine_sender():
    g = guard()
    assert g.check(frame(NOW_TS)) is None
    # attacker without the key sends a frame with a timestamp far in the future
    forged = frame(NOW_TS + 10**9, key=b"\x55" * 32)
    assert g.check(forged) == "bad_signature"
    # the genuine sender's next frame is still accepted
    assert g.check(frame(NOW_TS + 1)) is None
    assert g.stream_timestamp(1, 191, 0) == NOW_TS + 1


def test_pymavlink_builtin_signing_is_locked_out_by_the_same_attack():
    """Why the guard exists: pymavlink records the forged timestamp before checking."""
    mav = new_codec(1, 1)
    mav.signing.secret_key = KEY
    mav.signing.timestamp = NOW_TS
    ok = frame(NOW_TS).buf
    forged = frame(NOW_TS + 10**9, key=b"\x55" * 32).buf
    later = frame(NOW_TS + 1).buf
    mav.decode(bytearray(ok))
    with pytest.raises(M.MAVError, match="Invalid signature"):
        mav.decode(bytearray(forged))
    with pytest.raises(M.MAVError, match="Invalid signature"):  # genuine frame now "old"
        mav.decode(bytearray(later))


def test_streams_are_per_system_component_and_link_id():
    g = guard()
    assert g.check(frame(NOW_TS + 10, link_id=0)) is None
    # a different link id is its own stream: an older timestamp there is fine
    assert g.check(frame(NOW_TS + 5, link_id=1)) is None
    assert g.check(frame(NOW_TS + 5, link_id=1)) == "replayed"
    assert g.check(frame(NOW_TS + 11, link_id=0)) is None


def test_outgoing_signatures_verify_and_timestamps_increase():
    tx = SigningGuard(KEY, link_id=7, clock=lambda: WALL)
    rx = SigningGuard(KEY, clock=lambda: WALL)
    raw = M.MAVLink_heartbeat_message(13, 12, 0, 0, 4, 3).pack(new_codec(1, 191))
    a = split_frames(tx.sign(raw))[0]
    b = split_frames(tx.sign(raw))[0]
    assert a.link_id == 7 and b.sign_timestamp == a.sign_timestamp + 1
    assert rx.check(a) is None and rx.check(b) is None
