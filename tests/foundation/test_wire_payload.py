"""hexcore.wire.payload reads the per-tick messages exactly as pymavlink's decode does."""

import math
import random

import pytest

from hexcore.mavframe import mavlink as M
from hexcore.mavframe import pack_frame, sign_frame, split_frames
from hexcore.wire.payload import FAST_IDS, decode_checked


def _encoder():
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    return mav


def _random_value(rng, kind: str, name: str):
    if kind == "f":
        return rng.choice([0.0, -0.0, math.nan, math.inf, 1e-40, rng.uniform(-1e6, 1e6),
                           rng.uniform(-1, 1)])
    bits = {"B": 8, "H": 16, "I": 32, "Q": 64, "b": 8, "h": 16, "i": 32, "q": 64}[kind]
    if kind.isupper():
        return rng.choice([0, 1, (1 << bits) - 1, rng.randrange(1 << bits)])
    return rng.choice([0, -1, -(1 << (bits - 1)), (1 << (bits - 1)) - 1,
                       rng.randrange(-(1 << (bits - 1)), 1 << (bits - 1))])


def _random_message(cls, rng, zeros: bool):
    fmt = cls.unpacker.format
    fmt = fmt.decode() if isinstance(fmt, (bytes, bytearray)) else fmt
    kinds, num = [], ""
    for ch in fmt.lstrip("<"):
        if ch.isdigit():
            num += ch
            continue
        kinds.append((ch, int(num) if num else 1))
        num = ""
    by_wire = {}
    for w, name in enumerate(cls.ordered_fieldnames):
        ch, n = kinds[w]
        if ch == "s":
            txt = "" if zeros else "".join(rng.choice("ABCZ_019") for _ in range(rng.randrange(n + 1)))
            by_wire[name] = txt.encode()
        elif n > 1:
            by_wire[name] = [0.0 if zeros else _random_value(rng, ch, name) for _ in range(n)]
        else:
            by_wire[name] = (0 if ch != "f" else 0.0) if zeros else _random_value(rng, ch, name)
    return cls(*[by_wire[f] for f in cls.fieldnames])


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b and type(a) is type(b)


@pytest.mark.parametrize("msgid", sorted(FAST_IDS))
@pytest.mark.parametrize("signed", [False, True])
def test_every_field_equals_pymavlinks_decoding(msgid, signed):
    cls = M.mavlink_map[msgid]
    rng = random.Random(msgid * 2 + signed)
    enc = _encoder()
    dec = M.MAVLink(None)
    dec.robust_parsing = True
    key = bytes(range(32))
    for k in range(60):
        # every fifth one all zero: the trimmed payload is one byte long
        msg = _random_message(cls, rng, zeros=k % 5 == 0)
        buf = msg.pack(enc)
        if signed:
            buf = sign_frame(buf, key, 3, 1_000_000 + k)
        (f,) = split_frames(buf)
        ours = decode_checked(f.buf)
        ref = dec.decode(bytearray(f.buf))
        assert ours.get_type() == ref.get_type() == cls.msgname
        assert ours.get_msgId() == ref.get_msgId() == msgid
        assert (ours.get_srcSystem(), ours.get_srcComponent()) == (1, 1)
        for name in cls.fieldnames:
            assert _same(getattr(ours, name), getattr(ref, name)), (name, getattr(ours, name),
                                                                    getattr(ref, name))


def test_the_plants_own_struct_packing_decodes_the_same():
    """The plant packs its per-tick payloads with struct (hexcore.mavframe.pack_frame)."""
    import numpy as np

    from hexcore.messages import ImuSample, SensorFrame
    from sitl_plant.link.companion import encode_sensor_frame

    frame = SensorFrame(time_us=4000, imu=[ImuSample(1000 * i, np.array([0.1, -0.2, 0.3]) * i,
                                                     np.array([0.0, 0.5, -9.8]))
                                           for i in range(1, 5)])
    dec = M.MAVLink(None)
    for mid, payload in encode_sensor_frame(frame):
        buf = pack_frame(mid, payload, 7, 1, 1)
        ours, ref = decode_checked(buf), dec.decode(bytearray(buf))
        for name in ref.fieldnames:
            assert _same(getattr(ours, name), getattr(ref, name))


def test_only_the_per_tick_messages_take_the_fast_path():
    assert M.MAVLINK_MSG_ID_HIGHRES_IMU in FAST_IDS
    assert M.MAVLINK_MSG_ID_HEARTBEAT not in FAST_IDS
    hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(_encoder())
    with pytest.raises(KeyError):
        decode_checked(hb)


@pytest.mark.parametrize("msgid", sorted(FAST_IDS))
def test_encode_packs_what_pymavlink_packs(msgid):
    """encode() is decode_checked()'s way back: framed by pack_frame, byte for byte
    pymavlink's own packing (random values, NaN, all-zero payloads trimmed to one byte)."""
    from hexcore.wire.payload import encode

    cls = M.mavlink_map[msgid]
    rng = random.Random(msgid)
    enc = _encoder()
    for k in range(60):
        msg = _random_message(cls, rng, zeros=k % 5 == 0)
        enc.seq = k % 256
        buf = msg.pack(enc)
        wire = decode_checked(split_frames(buf)[0].buf)
        fmt = cls.unpacker.format
        if "s" in (fmt.decode() if isinstance(fmt, (bytes, bytearray)) else fmt):
            with pytest.raises(ValueError, match="char fields"):
                encode(wire)
            return
        mid, payload = encode(wire)
        assert mid == msgid
        assert pack_frame(mid, payload, k % 256, 1, 1) == buf


def test_encode_refuses_an_array_of_the_wrong_length():
    from hexcore.wire.payload import MESSAGE_CLASSES, encode

    cls = MESSAGE_CLASSES[M.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET]
    with pytest.raises(ValueError, match="8 values expected, got 6"):
        encode(cls(1, [0.5] * 6, 0, 1, 1, (1, 191)))
