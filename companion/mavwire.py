"""MAVLink 2 frames on the companion link: split, check, verify signatures, sign.

The companion checks every frame itself before pymavlink sees it: a complete MAVLink 2 frame,
a known message id (so CRC_EXTRA is known), a correct checksum, and — with signing on — a valid
signature whose timestamp is fresh. The signing rules (epoch, key file, the outgoing
timestamp ``max(now, last + 1)``, verification before any timestamp is recorded, the
one-minute window for a new stream) are the plant's, from :mod:`hexcore.wire.signing`;
unknown ids are dropped, never passed on as ``UNKNOWN_<id>``.
"""

from __future__ import annotations

import hashlib
import time
from collections import Counter

from hexcore.mavframe import mavlink, pack_signed_frame, sign_frame, split_frames
from hexcore.wire.signing import (
    EPOCH_2015_UNIX_S,
    SignatureVerifier,
    TimestampClock,
    load_key,
    signing_time_now,
)

__all__ = ["FrameChecker", "Signer", "make_encoder", "make_decoder", "load_key",
           "signing_time_now", "EPOCH_2015_UNIX_S", "mavlink"]


class FrameChecker:
    """Checked frames of the plant's datagrams: :func:`hexcore.mavframe.split_frames` drops
    what is malformed (the same parser as the plant's), this class adds MAVLink 2 only and
    signatures (:class:`hexcore.wire.signing.SignatureVerifier`, the plant's verifier).

    ``last_reject`` is the signing reason of the last frame dropped by :meth:`split`
    (``None`` when the last datagram had no such drop); ``last_accepted`` counts the frames
    of the last datagram that passed."""

    def __init__(self, key: bytes | None, clock=time.time):
        self.key = key
        self.counters: Counter = Counter()
        self.verifier = SignatureVerifier(key, clock) if key is not None else None
        self.last_reject: str | None = None
        self.last_accepted = 0

    def split(self, data: bytes) -> list[bytes]:
        """Checked frames of one datagram; everything else is counted and dropped."""
        out = []
        self.last_reject = None
        for f in split_frames(data, self.counters):
            if not f.v2:
                self.counters["not_mavlink2"] += 1
                continue
            if self.verifier is not None:
                reason = self.verifier.check(f)
                if reason is not None:
                    self.counters[reason] += 1
                    self.last_reject = reason
                    continue
            out.append(f.buf)
        self.last_accepted = len(out)
        return out

    def peek(self, data: bytes) -> list:
        """The frames of a datagram that :meth:`split` would pass now (as
        :class:`hexcore.mavframe.RawFrame`), counting and recording nothing: the newest
        datagram of a backlog looked at before the older ones are split."""
        out = []
        for f in split_frames(data, Counter()):
            if f.v2 and (self.verifier is None or self.verifier.verdict(f) is None):
                out.append(f)
        return out


class Signer:
    """Signs the companion's outgoing frames with the link key and clock-following
    timestamps (:class:`hexcore.wire.signing.TimestampClock`)."""

    def __init__(self, key: bytes, link_id: int = 0, clock=time.time):
        self.key = bytes(key)
        self._key_hash = hashlib.sha256(self.key)
        self.link_id = int(link_id) & 0xFF
        self.clock = TimestampClock(clock)

    def sign(self, frame: bytes) -> bytes:
        return sign_frame(frame, self.key, self.link_id, self.clock.next())

    def pack_signed(self, msgid: int, payload: bytes, seq: int, sysid: int,
                    compid: int) -> bytes:
        """A signed frame straight from a wire-order payload (one pass, no re-CRC)."""
        return pack_signed_frame(msgid, payload, seq, sysid, compid, self._key_hash,
                                 self.link_id, self.clock.next())


def make_encoder(sysid: int, compid: int, key: bytes | None = None, link_id: int = 0):
    """A pymavlink MAVLink object that packs messages.

    :class:`companion.link.CompanionLink` packs unsigned and signs with :class:`Signer`
    (timestamps follow the clock). With ``key`` the object signs by itself, pymavlink's way
    (one unit per frame from the clock at creation): only a stand-in peer for tests and
    tools, never the companion's own sending."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = signing_time_now()
    return mav


def make_decoder():
    """A pymavlink MAVLink object for decoding frames already checked by FrameChecker."""
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    return mav
