"""MAVLink 2 frames on the companion link: split, check, verify signatures, sign.

The companion checks every frame itself before pymavlink sees it: a complete MAVLink 2 frame,
a known message id (so CRC_EXTRA is known), a correct checksum, and — with signing on — a valid
signature whose timestamp is newer than the last one of its stream. The signature is verified
*before* any timestamp is recorded, so a forged frame with a far-future timestamp cannot lock
out the real sender (pymavlink records the timestamp first); unknown ids are dropped, never
passed on as ``UNKNOWN_<id>``.
"""

from __future__ import annotations

import hashlib
import os
import struct
import time
from collections import Counter

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

MAGIC_V2 = 0xFD
IFLAG_SIGNED = 0x01
SIG_LEN = 13
_CRC_EXTRA = {mid: cls.crc_extra for mid, cls in mavlink.mavlink_map.items()}
EPOCH_2015 = 1420070400.0


def signing_timestamp_now(clock=time.time) -> int:
    """MAVLink signing timestamp: 10 µs units since 2015-01-01 00:00 UTC."""
    return int((clock() - EPOCH_2015) * 1e5)


def load_key(path) -> bytes:
    """A 32-byte key from a file holding 64 hex characters (whitespace ignored)."""
    from hexcore.errors import ConfigError

    try:
        text = open(path, encoding="ascii").read()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"signing key {path}: cannot read ({e})") from None
    s = "".join(text.split())
    if len(s) != 64:
        raise ConfigError(f"signing key {path}: need 64 hex characters (got {len(s)})")
    try:
        return bytes.fromhex(s)
    except ValueError:
        raise ConfigError(f"signing key {path}: not hexadecimal") from None


class FrameChecker:
    def __init__(self, key: bytes | None):
        self.key = key
        self.counters: Counter = Counter()
        self._stream_ts: dict[tuple[int, int, int], int] = {}

    def split(self, data: bytes) -> list[bytes]:
        """Checked frames of one datagram; everything else is counted and dropped."""
        out = []
        i, n = 0, len(data)
        c = self.counters
        while i < n:
            if data[i] != MAGIC_V2:
                c["not_mavlink2"] += 1
                j = data.find(bytes((MAGIC_V2,)), i + 1)
                if j < 0:
                    break
                i = j
                continue
            if i + 10 > n:
                c["truncated"] += 1
                break
            plen = data[i + 1]
            incompat = data[i + 2]
            if incompat & ~IFLAG_SIGNED:
                c["unknown_incompat"] += 1
                i += 1
                continue
            total = 10 + plen + 2 + (SIG_LEN if incompat & IFLAG_SIGNED else 0)
            if i + total > n:
                c["truncated"] += 1
                break
            frame = data[i:i + total]
            msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
            extra = _CRC_EXTRA.get(msgid)
            if extra is None:
                c["unknown_id"] += 1
                i += total
                continue
            crc = mavlink.x25crc(frame[1:10 + plen])
            crc.accumulate(bytes((extra,)))
            if crc.crc != struct.unpack_from("<H", frame, 10 + plen)[0]:
                c["bad_crc"] += 1
                i += 1
                continue
            if self.key is not None and not self._signature_ok(frame, incompat, plen):
                i += total
                continue
            out.append(bytes(frame))
            i += total
        return out

    def _signature_ok(self, frame: bytes, incompat: int, plen: int) -> bool:
        c = self.counters
        if not incompat & IFLAG_SIGNED:
            c["unsigned"] += 1
            return False
        sig = frame[-6:]
        h = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if h != sig:
            c["bad_signature"] += 1
            return False
        link_id = frame[-SIG_LEN]
        ts = int.from_bytes(frame[-12:-6], "little")
        key = (link_id, frame[5], frame[6])
        last = self._stream_ts.get(key)
        if last is not None and ts <= last:
            c["replayed"] += 1
            return False
        self._stream_ts[key] = ts
        return True


def make_encoder(sysid: int, compid: int, key: bytes | None, link_id: int = 0):
    """A pymavlink MAVLink object that packs (and signs) our outgoing messages."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = signing_timestamp_now()
    return mav


def make_decoder():
    """A pymavlink MAVLink object for decoding frames already checked by FrameChecker."""
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    return mav
