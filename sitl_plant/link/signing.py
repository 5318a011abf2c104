"""MAVLink 2 message signing for the companion link: key files, verification, outgoing signing.

The guard differs from pymavlink's built-in signing in the two ways that matter for a link
that carries motor commands:

* the signature is verified **before** any timestamp state is touched, so a forged frame with
  a far-future timestamp cannot advance a stream's timestamp and lock the genuine sender out;
* frames are only ever checked after :func:`hexcore.mavframe.split_frames` has dropped
  unknown message ids, so nothing unverifiable gets through.

Timestamps follow the MAVLink signing spec: 48-bit, units of 10 µs since 2015-01-01 00:00 UTC,
strictly increasing per stream, a stream being (system id, component id, link id). A stream
seen for the first time is accepted only if its timestamp is no more than one minute behind
the guard's own clock (which is the wall clock, advanced to the newest authenticated
timestamp). Wall-clock time is used here only because the MAVLink spec defines signing time
that way; no simulation maths depends on it.
"""

from __future__ import annotations

import hashlib
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from hexcore.errors import ConfigError
from hexcore.mavframe import RawFrame, pack_signed_frame, sign_frame, signature_of

__all__ = [
    "load_key",
    "parse_key",
    "SigningGuard",
    "signing_time_now",
    "EPOCH_2015_UNIX_S",
    "NEW_STREAM_WINDOW",
]

EPOCH_2015_UNIX_S = 1420070400
#: A new stream's first timestamp may be at most this far behind our clock (1 minute).
NEW_STREAM_WINDOW = 60 * 100_000


def signing_time_now(clock: Callable[[], float] = time.time) -> int:
    """The current MAVLink signing timestamp (10 µs units since 2015-01-01)."""
    return int((clock() - EPOCH_2015_UNIX_S) * 100_000)


def parse_key(text: str, source: str = "key") -> bytes:
    """The 32-byte secret from its 64-hex-character form (``openssl rand -hex 32``)."""
    s = text.strip()
    if s.lower().startswith("0x"):
        s = s[2:]
    if len(s) != 64:
        raise ConfigError(
            f"{source}: a signing key is 64 hex characters (32 bytes, as 'openssl rand -hex 32' "
            f"writes it); got {len(s)} characters"
        )
    try:
        key = bytes.fromhex(s)
    except ValueError:
        raise ConfigError(f"{source}: signing key is not hexadecimal") from None
    return key


def load_key(path: str | Path) -> bytes:
    """Read a key file holding the 32-byte secret as 64 hex characters."""
    p = Path(path)
    try:
        text = p.read_text(encoding="ascii")
    except FileNotFoundError:
        raise ConfigError(f"{p}: signing key file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: cannot read signing key ({e.__class__.__name__})") from None
    return parse_key(text, str(p))


class SigningGuard:
    """Verify incoming signed frames and sign outgoing ones with one link key.

    ``check(frame)`` returns ``None`` for an authentic, fresh frame, otherwise the reason it
    was rejected (``unsigned``, ``bad_signature``, ``replayed``, ``old_timestamp``), which it
    also counts in :attr:`counters`.
    """

    def __init__(self, key: bytes, link_id: int = 0, clock: Callable[[], float] = time.time):
        if len(key) != 32:
            raise ConfigError("signing key must be 32 bytes")
        self._key = bytes(key)
        self._key_hash = hashlib.sha256(self._key)
        self.link_id = int(link_id) & 0xFF
        self._clock = clock
        self._streams: dict[tuple[int, int, int], int] = {}
        self._local_ts = signing_time_now(clock)
        self._tx_ts = 0
        self.counters: Counter = Counter()

    # ------------------------------------------------------------------ incoming
    def check(self, frame: RawFrame) -> str | None:
        if not frame.signed:
            return self._reject("unsigned")
        buf = frame.buf
        if signature_of(self._key, memoryview(buf)[:-6]) != buf[-6:]:
            return self._reject("bad_signature")
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (frame.sysid, frame.compid, buf[-13])
        last = self._streams.get(stream)
        if last is not None:
            if ts <= last:
                return self._reject("replayed")
        else:
            now = max(self._local_ts, signing_time_now(self._clock))
            if ts + NEW_STREAM_WINDOW < now:
                return self._reject("old_timestamp")
        self._streams[stream] = ts
        if ts > self._local_ts:
            self._local_ts = ts
        self.counters["accepted"] += 1
        return None

    def _reject(self, reason: str) -> str:
        self.counters[reason] += 1
        return reason

    def stream_timestamp(self, sysid: int, compid: int, link_id: int) -> int | None:
        return self._streams.get((sysid, compid, link_id))

    # ------------------------------------------------------------------ outgoing
    def _next_ts(self) -> int:
        now = signing_time_now(self._clock)
        ts = now if now > self._tx_ts else self._tx_ts + 1
        self._tx_ts = ts
        return ts

    def sign(self, frame: bytes) -> bytes:
        """Sign an unsigned MAVLink 2 frame with a fresh, strictly increasing timestamp."""
        return sign_frame(frame, self._key, self.link_id, self._next_ts())

    def pack_signed(self, msgid: int, payload: bytes, seq: int, sysid: int,
                    compid: int) -> bytes:
        """A signed frame straight from a wire-order payload (one pass, no re-CRC)."""
        return pack_signed_frame(msgid, payload, seq, sysid, compid, self._key_hash,
                                 self.link_id, self._next_ts())
