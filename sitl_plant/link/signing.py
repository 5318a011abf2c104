"""MAVLink 2 message signing for the plant's companion link: verification and outgoing signing.

The rules (epoch, key files, the outgoing timestamp ``max(now, last + 1)``, signature-first
verification, the one-minute new-stream window) live once in :mod:`hexcore.wire.signing`,
which the companion imports too; this module wraps them for the plant's link. Frames are
only ever checked after :func:`hexcore.mavframe.split_frames` has dropped unknown message
ids, so nothing unverifiable gets through.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable

from hexcore.mavframe import RawFrame, pack_signed_frames, sign_frame
from hexcore.wire.signing import (
    EPOCH_2015_UNIX_S,
    NEW_STREAM_WINDOW,
    SignatureVerifier,
    TimestampClock,
    load_key,
    parse_key,
    signing_time_now,
)

__all__ = [
    "load_key",
    "parse_key",
    "SigningGuard",
    "signing_time_now",
    "EPOCH_2015_UNIX_S",
    "NEW_STREAM_WINDOW",
]


class SigningGuard:
    """Verify incoming signed frames and sign outgoing ones with one link key.

    ``check(frame)`` returns ``None`` for an authentic, fresh frame, otherwise the reason it
    was rejected (``unsigned``, ``bad_signature``, ``replayed``, ``old_timestamp``), which it
    also counts in :attr:`counters`.
    """

    def __init__(self, key: bytes, link_id: int = 0, clock: Callable[[], float] = time.time):
        self.verifier = SignatureVerifier(key, clock)  # checks the key (32 bytes)
        self._key = self.verifier.key
        self._key_hash = hashlib.sha256(self._key)
        self.link_id = int(link_id) & 0xFF
        self.tx_clock = TimestampClock(clock)

    @property
    def counters(self):
        return self.verifier.counters

    def check(self, frame: RawFrame) -> str | None:
        return self.verifier.check(frame)

    def stream_timestamp(self, sysid: int, compid: int, link_id: int) -> int | None:
        return self.verifier.stream_timestamp(sysid, compid, link_id)

    def sign(self, frame: bytes) -> bytes:
        """Sign an unsigned MAVLink 2 frame with a fresh, strictly increasing timestamp."""
        return sign_frame(frame, self._key, self.link_id, self.tx_clock.next())

    def pack_signed_batch(self, items, seq: int, sysid: int, compid: int) -> list[bytes]:
        """Signed frames of ``(msgid, payload)`` pairs numbered from ``seq``, stamped with
        consecutive timestamps taken from the clock once (``TimestampClock.take``)."""
        return pack_signed_frames(items, seq, sysid, compid, self._key_hash, self.link_id,
                                  self.tx_clock.take(len(items)))
