"""MAVLink frames on the wire: split a datagram into checked frames, sign, strip signatures.

A UDP datagram may hold several MAVLink frames back to back (the plant packs a whole control
tick into one datagram). :func:`split_frames` walks such a buffer and returns only frames
that are structurally sound: a known message id (so its CRC_EXTRA is known), a complete
frame, a matching checksum and no unknown incompatibility flags. Everything else is counted
by reason and dropped; nothing unknown is ever passed on (pymavlink's own parser hands
unknown ids through as ``UNKNOWN_<id>``).

Both sides of the link use it: the plant's MAVLink server and the companion. Signature
checking is *not* done here; it is the receiver's job (the plant's
:class:`sitl_plant.link.signing.SigningGuard`, the companion's
:class:`companion.mavwire.FrameChecker`), which verifies the signature before it touches any
timestamp state. Pure bytes in, frames out: no sockets.

Layout (MAVLink 2)::

    0xFD len incompat compat seq sysid compid msgid(3, LE) payload[len] crc(2, LE) [signature]
    signature = link_id(1) timestamp(6, LE, 10 µs since 2015-01-01) sha256_48(key + frame[:-6])
"""

from __future__ import annotations

import hashlib
import os
import struct
from collections import Counter
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")  # pymavlink picks its protocol version at import
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

__all__ = [
    "pack_frame",
    "pack_signed_frame",
    "RawFrame",
    "split_frames",
    "crc_of",
    "strip_signature",
    "sign_frame",
    "signature_of",
    "MAGIC_V1",
    "MAGIC_V2",
    "SIGNATURE_LEN",
]

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
HEADER_V1 = 6  # magic, len, seq, sysid, compid, msgid
HEADER_V2 = 10
SIGNATURE_LEN = 13  # link_id + 6-byte timestamp + 6-byte signature
IFLAG_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED

_CRC_EXTRA: dict[int, int] = {mid: cls.crc_extra for mid, cls in mavlink.mavlink_map.items()}
_EXTRA_BYTE = [bytes((i,)) for i in range(256)]

try:  # pymavlink depends on fastcrc (C); fall back to pymavlink's own CRC class without it
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover
    _mcrf4xx = None


def crc_of(frame_body: bytes | bytearray | memoryview, crc_extra: int) -> int:
    """MAVLink's CRC-16/MCRF4XX of header-without-magic + payload, then CRC_EXTRA."""
    if _mcrf4xx is not None:
        return _mcrf4xx(bytes(frame_body) + _EXTRA_BYTE[crc_extra])
    c = mavlink.x25crc(bytes(frame_body))
    c.accumulate(_EXTRA_BYTE[crc_extra])
    return c.crc


_HDR = struct.Struct("<BBBBBBBBBB")
_LINK_TS = struct.Struct("<BQ")
_MAGIC_BYTE = bytes((MAGIC_V2,))


def pack_frame(msgid: int, payload: bytes, seq: int, sysid: int, compid: int) -> bytes:
    """An unsigned MAVLink 2 frame around a payload already packed in wire order.

    Trailing zero bytes of the payload are trimmed (MAVLink 2 payload truncation, at least
    one byte kept), exactly as pymavlink packs; tests hold the two byte for byte. The fast
    path for the messages the plant sends every tick.
    """
    p = payload.rstrip(b"\x00") or payload[:1]
    hdr = _HDR.pack(MAGIC_V2, len(p), 0, 0, seq & 0xFF, sysid, compid, msgid & 0xFF,
                    (msgid >> 8) & 0xFF, msgid >> 16)
    body = hdr + p
    return body + crc_of(memoryview(body)[1:], _CRC_EXTRA[msgid]).to_bytes(2, "little")


def pack_signed_frame(msgid: int, payload: bytes, seq: int, sysid: int, compid: int,
                      key_hash, link_id: int, timestamp: int) -> bytes:
    """:func:`pack_frame` and :func:`sign_frame` in one pass (the signed per-tick path).

    ``key_hash`` is ``hashlib.sha256(key)``, copied for each frame.
    """
    p = payload.rstrip(b"\x00") or payload[:1]
    hdr = _HDR.pack(MAGIC_V2, len(p), IFLAG_SIGNED, 0, seq & 0xFF, sysid, compid,
                    msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16)
    body = hdr + p
    body += crc_of(memoryview(body)[1:], _CRC_EXTRA[msgid]).to_bytes(2, "little")
    body += _LINK_TS.pack(link_id & 0xFF, timestamp & 0xFFFFFFFFFFFF)[:7]
    h = key_hash.copy()
    h.update(body)
    return body + h.digest()[:6]


@dataclass(slots=True)
class RawFrame:
    """One checked frame as it appeared on the wire."""

    buf: bytes  # the whole frame, signature included
    msgid: int
    sysid: int
    compid: int
    seq: int
    v2: bool
    signed: bool

    @property
    def link_id(self) -> int:
        return self.buf[-13] if self.signed else -1

    @property
    def sign_timestamp(self) -> int:
        return int.from_bytes(self.buf[-12:-6], "little") if self.signed else -1

    def unsigned(self) -> bytes:
        """The frame without its signature (what tlogs and unsigned links get)."""
        return strip_signature(self.buf) if self.signed else self.buf


def _checked_frame_end(data: bytes, i: int) -> int:
    """End of a complete, CRC-valid frame with known flags starting at ``i``, else -1."""
    n = len(data)
    if data[i] == MAGIC_V2:
        if i + HEADER_V2 > n or data[i + 2] & ~IFLAG_SIGNED:
            return -1
        msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        body_end = i + HEADER_V2 + data[i + 1]
        end = body_end + 2 + (SIGNATURE_LEN if data[i + 2] & IFLAG_SIGNED else 0)
    elif data[i] == MAGIC_V1:
        if i + HEADER_V1 > n:
            return -1
        msgid = data[i + 5]
        body_end = i + HEADER_V1 + data[i + 1]
        end = body_end + 2
    else:
        return -1
    extra = _CRC_EXTRA.get(msgid)
    if extra is None or end > n:
        return -1
    crc_rx = data[body_end] | (data[body_end + 1] << 8)
    return end if crc_of(memoryview(data)[i + 1 : body_end], extra) == crc_rx else -1


def _resume_after_unchecked(data: bytes, start: int, end: int) -> int:
    """Where to go on after a frame at ``start`` whose CRC could not be checked.

    Its claimed length proves nothing: it may be a false start marker inside a corrupted
    frame. If a checked frame begins inside the claimed span, resume there (the unchecked
    one was a false start); otherwise skip the span whole.
    """
    j = _next_magic(data, start + 1)
    while 0 <= j < end:
        if _checked_frame_end(data, j) >= 0:
            return j
        j = _next_magic(data, j + 1)
    return end


def split_frames(data: bytes, counters: Counter | None = None) -> list[RawFrame]:
    """Split one datagram into checked frames; count what is dropped in ``counters``.

    Counter keys: ``garbage`` (bytes skipped looking for a start marker; counted once per
    run), ``truncated`` (a frame running past the end of the datagram), ``unknown_id``,
    ``bad_crc``, ``bad_flags`` (unknown incompatibility flags), ``frames_ok``.
    """
    out: list[RawFrame] = []
    n = len(data)
    i = 0
    mv = memoryview(data)
    while i < n:
        magic = data[i]
        if magic != MAGIC_V2 and magic != MAGIC_V1:
            j = i + 1
            while j < n and data[j] != MAGIC_V2 and data[j] != MAGIC_V1:
                j += 1
            if counters is not None:
                counters["garbage"] += 1
            i = j
            continue
        if magic == MAGIC_V2:
            if i + HEADER_V2 > n:
                _count(counters, "truncated")
                break
            plen = data[i + 1]
            incompat = data[i + 2]
            seq = data[i + 4]
            sysid = data[i + 5]
            compid = data[i + 6]
            msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
            signed = bool(incompat & IFLAG_SIGNED)
            end = i + HEADER_V2 + plen + 2 + (SIGNATURE_LEN if signed else 0)
            body_end = i + HEADER_V2 + plen
            v2 = True
        else:
            if i + HEADER_V1 > n:
                _count(counters, "truncated")
                break
            plen = data[i + 1]
            incompat = 0
            seq = data[i + 2]
            sysid = data[i + 3]
            compid = data[i + 4]
            msgid = data[i + 5]
            signed = False
            body_end = i + HEADER_V1 + plen
            end = body_end + 2
            v2 = False
        if end > n:
            # Either a frame cut short, or a false start marker inside garbage: look for a
            # later marker before giving up on the rest of the datagram.
            nxt = _next_magic(data, i + 1)
            _count(counters, "truncated")
            if nxt < 0:
                break
            i = nxt
            continue
        # A frame we cannot CRC-check (unknown flags or message id) must not swallow a
        # good frame that its claimed length runs over.
        if incompat & ~IFLAG_SIGNED:
            _count(counters, "bad_flags")
            i = _resume_after_unchecked(data, i, end)
            continue
        extra = _CRC_EXTRA.get(msgid)
        if extra is None:
            _count(counters, "unknown_id")
            i = _resume_after_unchecked(data, i, end)
            continue
        crc_rx = data[body_end] | (data[body_end + 1] << 8)
        if crc_of(mv[i + 1 : body_end], extra) != crc_rx:
            _count(counters, "bad_crc")
            nxt = _next_magic(data, i + 1)
            if nxt < 0:
                break
            i = nxt
            continue
        out.append(RawFrame(bytes(mv[i:end]), msgid, sysid, compid, seq, v2, signed))
        if counters is not None:
            counters["frames_ok"] += 1
        i = end
    return out


def _count(counters: Counter | None, key: str) -> None:
    if counters is not None:
        counters[key] += 1


def _next_magic(data: bytes, start: int) -> int:
    a = data.find(bytes((MAGIC_V2,)), start)
    b = data.find(bytes((MAGIC_V1,)), start)
    if a < 0:
        return b
    if b < 0:
        return a
    return min(a, b)


def signature_of(key: bytes, frame_without_sig6: bytes | bytearray | memoryview) -> bytes:
    """The 6-byte MAVLink 2 signature: first 48 bits of sha256(key + frame up to timestamp)."""
    h = hashlib.sha256(key)
    h.update(frame_without_sig6)
    return h.digest()[:6]


def strip_signature(frame: bytes) -> bytes:
    """A signed MAVLink 2 frame without its signature block (flag cleared, CRC recomputed)."""
    if frame[0] != MAGIC_V2 or not frame[2] & IFLAG_SIGNED:
        return frame
    plen = frame[1]
    msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    body = bytearray(frame[: HEADER_V2 + plen])
    body[2] &= ~IFLAG_SIGNED & 0xFF
    crc = crc_of(memoryview(body)[1:], _CRC_EXTRA[msgid])
    body += crc.to_bytes(2, "little")
    return bytes(body)


def sign_frame(frame: bytes, key: bytes, link_id: int, timestamp: int) -> bytes:
    """Sign an unsigned MAVLink 2 frame (sets the flag, recomputes the CRC, appends the block)."""
    if frame[0] != MAGIC_V2:
        raise ValueError("only MAVLink 2 frames can be signed")
    plen = frame[1]
    msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    body = bytearray(frame[: HEADER_V2 + plen])
    body[2] |= IFLAG_SIGNED
    crc = crc_of(memoryview(body)[1:], _CRC_EXTRA[msgid])
    body += crc.to_bytes(2, "little")
    body.append(link_id & 0xFF)
    body += (timestamp & 0xFFFFFFFFFFFF).to_bytes(6, "little")
    body += signature_of(key, body)
    return bytes(body)
