"""MAVLink 2 frames on the companion link: split, check, verify signatures, sign.

The companion checks every frame itself before pymavlink sees it: a complete MAVLink 2 frame,
a known message id (so CRC_EXTRA is known), a correct checksum, and — with signing on — a valid
signature whose timestamp is newer than the last one of its stream. The signature is verified
*before* any timestamp is recorded, so a forged frame with a far-future timestamp cannot lock
out the real sender (pymavlink records the timestamp first); unknown ids are dropped, never
passed on as ``UNKNOWN_<id>``.
"""

from __future__ import annotations

import time
from collections import Counter

from hexcore.mavframe import RawFrame, mavlink, signature_of, split_frames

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
    """Checked frames of the plant's datagrams: :func:`hexcore.mavframe.split_frames` drops
    what is malformed (the same parser as the plant's), this class adds MAVLink 2 only and
    signatures."""

    def __init__(self, key: bytes | None):
        self.key = key
        self.counters: Counter = Counter()
        self._stream_ts: dict[tuple[int, int, int], int] = {}

    def split(self, data: bytes) -> list[bytes]:
        """Checked frames of one datagram; everything else is counted and dropped."""
        out = []
        for f in split_frames(data, self.counters):
            if not f.v2:
                self.counters["not_mavlink2"] += 1
                continue
            if self.key is not None and not self._signature_ok(f):
                continue
            out.append(f.buf)
        return out

    def _signature_ok(self, f: RawFrame) -> bool:
        c = self.counters
        if not f.signed:
            c["unsigned"] += 1
            return False
        if signature_of(self.key, memoryview(f.buf)[:-6]) != f.buf[-6:]:
            c["bad_signature"] += 1
            return False
        key = (f.link_id, f.sysid, f.compid)
        ts = f.sign_timestamp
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
