"""MAVLink 2 signing as both ends of the companion link do it (plant and companion).

One home for: the signing epoch and unit, the key file format, the outgoing timestamp rule,
the verification of incoming frames (signature first, then freshness) and the watch that
warns when a peer's stream has been rejected for more than a second.

Timestamps follow the MAVLink signing spec: 48-bit, units of 10 µs since 2015-01-01 00:00 UTC,
strictly increasing per stream, a stream being (system id, component id, link id). Outgoing
timestamps **follow the wall clock**: ``max(now, last + 1)`` (a sender that only added one
unit per frame fell a minute behind the clock after about a minute at 250 Hz, and a
restarted peer then refused it as old). A stream seen for the first time is accepted only
if its timestamp is no more than :data:`NEW_STREAM_WINDOW` (one minute) behind the
verifier's own clock (the wall clock, advanced to the newest authenticated timestamp).

The signature is verified **before** any timestamp is recorded, so a forged frame with a
far-future timestamp cannot advance a stream and lock the genuine sender out (pymavlink's
own signing records the timestamp first; neither end uses it for input).

Wall-clock time is used here only because the MAVLink spec defines signing time that way;
no simulation maths depends on it. Clocks are arguments (tests pass fake ones).
"""

from __future__ import annotations

import hashlib
import hmac
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from hexcore.errors import ConfigError
from hexcore.mavframe import RawFrame

__all__ = [
    "EPOCH_2015_UNIX_S",
    "TS_PER_S",
    "NEW_STREAM_WINDOW",
    "SIGNING_REJECTS",
    "signing_time_now",
    "parse_key",
    "load_key",
    "TimestampClock",
    "SignatureVerifier",
    "RejectionWatch",
]

#: 2015-01-01 00:00:00 UTC, the signing epoch (MAVLink spec).
EPOCH_2015_UNIX_S = 1420070400
#: Signing timestamps count 10 µs units.
TS_PER_S = 100_000
#: A new stream's first timestamp may be at most this far behind our clock (1 minute).
NEW_STREAM_WINDOW = 60 * TS_PER_S
#: The reasons a frame fails verification (counted under these names on both ends).
SIGNING_REJECTS = ("unsigned", "bad_signature", "replayed", "old_timestamp")


def signing_time_now(clock: Callable[[], float] = time.time) -> int:
    """The current MAVLink signing timestamp (10 µs units since 2015-01-01)."""
    return int((clock() - EPOCH_2015_UNIX_S) * TS_PER_S)


def parse_key(text: str, source: str = "key") -> bytes:
    """The 32-byte secret from its 64-hex-character form (``openssl rand -hex 32``).

    The one rule both ends use: surrounding whitespace is ignored and an optional ``0x``
    prefix is accepted; anything else (another length, non-hex characters, whitespace inside)
    is a one-line :class:`ConfigError` naming ``source``.
    """
    s = text.strip()
    if s[:2].lower() == "0x":
        s = s[2:]
    if len(s) != 64:
        raise ConfigError(
            f"{source}: a signing key is 64 hex characters (32 bytes, as 'openssl rand -hex 32' "
            f"writes it); got {len(s)} characters"
        )
    try:
        return bytes.fromhex(s)
    except ValueError:
        raise ConfigError(f"{source}: signing key is not hexadecimal") from None


def load_key(path: str | Path) -> bytes:
    """Read a key file holding the 32-byte secret as 64 hex characters (see parse_key)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="ascii")
    except FileNotFoundError:
        raise ConfigError(f"{p}: signing key file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: cannot read signing key ({e.__class__.__name__})") from None
    return parse_key(text, str(p))


class TimestampClock:
    """Outgoing signing timestamps: ``max(now, last + 1)`` — the clock, strictly increasing."""

    def __init__(self, clock: Callable[[], float] = time.time):
        self._clock = clock
        self.last = 0

    def next(self) -> int:
        now = signing_time_now(self._clock)
        ts = now if now > self.last else self.last + 1
        self.last = ts
        return ts

    def take(self, n: int) -> int:
        """The first of ``n`` consecutive timestamps (``first .. first + n - 1``): what ``n``
        calls of :meth:`next` give while the clock stands still (one frame per 10 µs unit),
        for a batch of frames signed together (the plant's per-tick datagram)."""
        if n < 1:
            raise ValueError(f"take({n}): a batch has at least one frame")
        now = signing_time_now(self._clock)
        ts = now if now > self.last else self.last + 1
        self.last = ts + n - 1
        return ts


class SignatureVerifier:
    """Verify incoming signed frames with one key.

    ``check(frame)`` returns ``None`` for an authentic, fresh frame, otherwise the reason it
    was rejected (one of :data:`SIGNING_REJECTS`), which it also counts in :attr:`counters`.
    """

    def __init__(self, key: bytes, clock: Callable[[], float] = time.time):
        if len(key) != 32:
            raise ConfigError("signing key must be 32 bytes")
        self._key = bytes(key)
        self._key_hash = hashlib.sha256(self._key)  # copied per frame (signature_of's hash)
        self._clock = clock
        self._streams: dict[tuple[int, int, int], int] = {}
        self._local_ts = signing_time_now(clock)
        self.counters: Counter = Counter()

    @property
    def key(self) -> bytes:
        return self._key

    def verdict(self, frame: RawFrame) -> str | None:
        """What :meth:`check` would say of ``frame``, recording nothing: a look at a later
        frame before the earlier ones are checked (which recording its timestamp would make
        replays)."""
        return self._examine(frame)[0]

    def _examine(self, frame: RawFrame):
        """(reason or None, timestamp, stream) of ``frame``; the one place the rules are."""
        if not frame.signed:
            return "unsigned", 0, None
        buf = frame.buf
        h = self._key_hash.copy()  # = signature_of(key, buf[:-6]), without hashing the key
        h.update(buf[:-6])  # a copy of the frame: cheaper than slicing a memoryview
        if not hmac.compare_digest(h.digest()[:6], buf[-6:]):
            return "bad_signature", 0, None
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (frame.sysid, frame.compid, buf[-13])
        last = self._streams.get(stream)
        if last is not None:
            if ts <= last:
                return "replayed", ts, stream
        elif ts + NEW_STREAM_WINDOW < max(self._local_ts, signing_time_now(self._clock)):
            return "old_timestamp", ts, stream
        return None, ts, stream

    def check(self, frame: RawFrame) -> str | None:
        reason, ts, stream = self._examine(frame)
        if reason is not None:
            return self._reject(reason)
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


class RejectionWatch:
    """Says when a peer's frames have been rejected (old, replayed, unsigned or badly signed)
    for more than ``window_s`` without one accepted in between, and when they are accepted
    again. Both ends turn the texts into a STATUSTEXT and a line on stderr.

    ``rejected(reason, now)`` / ``accepted(now)`` take a monotonic time in seconds and return
    a text to report, or ``None``. While the rejections go on, the warning is repeated every
    ``repeat_s``.
    """

    def __init__(self, peer: str, window_s: float = 1.0, repeat_s: float = 10.0):
        self.peer = peer
        self.window_s = float(window_s)
        self.repeat_s = float(repeat_s)
        self._since: float | None = None
        self._warned_at: float | None = None
        self._reasons: Counter = Counter()
        self.warnings = 0

    @property
    def rejecting(self) -> bool:
        return self._warned_at is not None

    def rejected(self, reason: str, now: float) -> str | None:
        if self._since is None:
            self._since = now
            self._reasons = Counter()
        self._reasons[reason] += 1
        dt = now - self._since
        due = (self._warned_at is None and dt > self.window_s) or (
            self._warned_at is not None and now - self._warned_at >= self.repeat_s)
        if not due:
            return None
        self._warned_at = now
        self.warnings += 1
        parts = ", ".join(f"{k} {n}" for k, n in sorted(self._reasons.items()))
        hint = ("clocks or a restarted peer?" if set(self._reasons) <= {"old_timestamp", "replayed"}
                else "same signing key on both ends?")
        return f"{self.peer} frames rejected for {dt:.1f} s ({parts}): {hint}"

    def accepted(self, now: float) -> str | None:
        warned = self._warned_at is not None
        self._since = None
        self._warned_at = None
        return f"{self.peer} signed frames accepted again" if warned else None
