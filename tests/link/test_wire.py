"""Frame splitting, CRC, signing and signature stripping against pymavlink as reference."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from hexcore.mavframe import sign_frame, split_frames, strip_signature
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec

KEY = bytes(range(32))


def hb(sysid=1, compid=191):
    mav = new_codec(sysid, compid)
    return M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(mav)


def sact(t_us=4000, controls=(0.5,) * 8, sysid=1, compid=191):
    mav = new_codec(sysid, compid)
    return M.MAVLink_set_actuator_control_target_message(t_us, 0, 1, 1, list(controls)).pack(mav)


def pymav_signed(msg, key=KEY, link_id=3, ts=123456789, sysid=1, compid=191):
    """A frame signed by pymavlink's own signing code (the independent reference)."""
    mav = new_codec(sysid, compid)
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    mav.signing.timestamp = ts
    mav.signing.sign_outgoing = True
    return msg.pack(mav)


def test_several_frames_in_one_datagram_in_order():
    a, b, c = hb(), sact(4000), sact(8000)
    cnt = Counter()
    frames = split_frames(a + b + c, cnt)
    assert [f.msgid for f in frames] == [0, 139, 139]
    assert frames[1].buf == b and frames[2].buf == c
    assert cnt["frames_ok"] == 3 and sum(cnt.values()) == 3


def test_garbage_between_frames_is_skipped_and_counted():
    cnt = Counter()
    frames = split_frames(b"\x00\x11junk" + hb() + b"\x42\x42" + sact(), cnt)
    assert [f.msgid for f in frames] == [0, 139]
    assert cnt["garbage"] == 2


def test_bad_crc_is_dropped_and_next_frame_still_found():
    bad = bytearray(sact())
    bad[-1] ^= 0xFF
    cnt = Counter()
    frames = split_frames(bytes(bad) + hb(), cnt)
    assert [f.msgid for f in frames] == [0]
    assert cnt["bad_crc"] == 1


def test_corrupted_payload_fails_crc():
    bad = bytearray(sact())
    bad[12] ^= 0x01  # one bit of time_usec
    cnt = Counter()
    assert split_frames(bytes(bad), cnt) == []
    assert cnt["bad_crc"] == 1


def test_truncated_frame_is_dropped():
    full = sact()
    cnt = Counter()
    frames = split_frames(hb() + full[:-3], cnt)
    assert [f.msgid for f in frames] == [0]
    assert cnt["truncated"] >= 1


def test_unknown_message_id_is_dropped_never_passed_on():
    # a structurally valid MAVLink 2 frame with id 0xABCDE that no dialect defines
    body = bytes([0xFD, 4, 0, 0, 7, 1, 191, 0xDE, 0xBC, 0x0A]) + b"\x01\x02\x03\x04"
    frame = body + b"\x00\x00"
    assert 0xABCDE not in M.mavlink_map
    cnt = Counter()
    frames = split_frames(frame + hb(), cnt)
    assert [f.msgid for f in frames] == [0]
    assert cnt["unknown_id"] == 1
    # pymavlink itself would have handed it on as UNKNOWN_<id>:
    mav = new_codec()
    msg = mav.decode(bytearray(frame))
    assert msg.get_type().startswith("UNKNOWN")


def test_unknown_incompat_flag_is_dropped():
    f = bytearray(hb())
    f[2] |= 0x02
    cnt = Counter()
    assert split_frames(bytes(f), cnt) == []
    assert cnt["bad_flags"] == 1


@pytest.mark.parametrize("incompat, msgid", [(0x04, 0), (0x00, 0x099999)],
                         ids=["bad_flags", "unknown_id"])
def test_false_start_inside_a_corrupted_frame_does_not_swallow_the_next_frame(incompat, msgid):
    # A corrupted frame whose bytes happen to contain a start marker (signature and payload
    # bytes are arbitrary). The false header cannot be CRC-checked, and its length runs into
    # the good frame that follows: that frame must still be found.
    bad = bytearray(sact())
    i = len(bad) - 2 - 10  # a false 10-byte v2 header at the end of the payload
    bad[i:i + 10] = bytes([0xFD, 10, incompat, 0, 1, 1, 191, msgid & 0xFF,
                           (msgid >> 8) & 0xFF, msgid >> 16])
    good = hb()
    data = bytes(bad) + good
    assert i + 10 + 10 + 2 < len(data) and data[i + 22] not in (0xFD, 0xFE)
    cnt = Counter()
    frames = split_frames(data, cnt)
    assert [f.buf for f in frames] == [good]
    assert cnt["bad_crc"] == 1 and cnt["frames_ok"] == 1


def test_unknown_frame_followed_by_a_frame_is_skipped_whole():
    body = bytes([0xFD, 4, 0, 0, 7, 1, 191, 0xDE, 0xBC, 0x0A]) + b"\xfd\x01\x02\x03"
    cnt = Counter()
    frames = split_frames(body + b"\x00\x00" + hb(), cnt)
    assert [f.msgid for f in frames] == [0]
    assert cnt["unknown_id"] == 1 and cnt["truncated"] == 0 and cnt["bad_crc"] == 0


def test_no_good_frame_is_lost_among_random_junk_and_corrupted_frames():
    """Fuzz: good frames between junk (rich in start markers) and corrupted signed frames."""
    rng = np.random.default_rng(7)
    lost = 0
    total = 0
    for trial in range(2000):
        parts, goods = [], []
        for _ in range(rng.integers(1, 5)):
            kind = rng.integers(3)
            if kind == 0:
                junk = rng.integers(0, 256, rng.integers(1, 40)).astype(np.uint8)
                junk[rng.random(junk.size) < 0.2] = 0xFD
                parts.append(junk.tobytes())
            elif kind == 1:
                bad = bytearray(sign_frame(sact(int(rng.integers(1, 2**40))), KEY, 1,
                                           int(rng.integers(1, 2**40))))
                bad[int(rng.integers(1, len(bad)))] ^= 1 << int(rng.integers(8))
                parts.append(bytes(bad))
            goods.append(sign_frame(hb(), KEY, 1, trial * 10 + len(goods)))
            parts.append(goods[-1])
        frames = split_frames(b"".join(parts), Counter())
        found = {f.buf for f in frames}
        lost += sum(g not in found for g in goods)
        total += len(goods)
    assert total > 4000 and lost == 0


def test_mavlink1_frames_are_parsed():
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.WIRE_PROTOCOL_VERSION = "1.0"
    # pymavlink picks the protocol at import; build a v1 frame by hand instead
    payload = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    v2 = payload.pack(new_codec(255, 190))
    plen = v2[1]
    body = bytes([0xFE, plen, 5, 255, 190, 0]) + v2[10:10 + plen]
    from hexcore.mavframe import crc_of

    crc = crc_of(body[1:], M.MAVLink_heartbeat_message.crc_extra)
    frames = split_frames(body + crc.to_bytes(2, "little"))
    assert len(frames) == 1 and not frames[0].v2 and frames[0].sysid == 255


def test_our_signature_matches_pymavlink_reference():
    msg = M.MAVLink_set_actuator_control_target_message(4000, 0, 1, 1, [0.5] * 8)
    ref = pymav_signed(msg, ts=987654321)
    unsigned = sact(4000)
    # same seq (both codecs start at 0) and same content -> same bytes
    ours = sign_frame(unsigned, KEY, 3, 987654321)
    assert ours == ref
    f = split_frames(ours)[0]
    assert f.signed and f.link_id == 3 and f.sign_timestamp == 987654321


def test_pymavlink_accepts_our_signed_frames():
    ours = sign_frame(sact(), KEY, 1, 5_000_000_000)
    mav = new_codec(1, 1)
    mav.signing.secret_key = KEY
    mav.signing.timestamp = 5_000_000_000 - 10
    msg = mav.decode(bytearray(ours))
    assert msg._signed and msg.get_type() == "SET_ACTUATOR_CONTROL_TARGET"


def test_strip_signature_gives_a_valid_unsigned_frame():
    signed = sign_frame(sact(1234), KEY, 0, 777)
    stripped = strip_signature(signed)
    assert len(stripped) == len(signed) - 13
    assert stripped[2] & 0x01 == 0
    assert KEY not in stripped and signed[-6:] not in stripped
    msg = new_codec().decode(bytearray(stripped))
    assert msg.time_usec == 1234
    assert stripped == sact(1234)  # identical to the frame before signing


@pytest.mark.parametrize("cut", [1, 5, 9])
def test_header_cut_short(cut):
    cnt = Counter()
    assert split_frames(hb()[:cut], cnt) == []
    assert cnt["truncated"] >= 1
