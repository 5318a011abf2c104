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
    "pack_signed_frames",
    "reseq_frame",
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
    return pack_signed_frames(((msgid, payload),), seq, sysid, compid, key_hash, link_id,
                              timestamp)[0]


def pack_signed_frames(items, seq: int, sysid: int, compid: int, key_hash, link_id: int,
                       timestamp: int) -> list[bytes]:
    """:func:`pack_signed_frame` for each ``(msgid, payload)`` of ``items``, numbered from
    ``seq`` and stamped from ``timestamp`` on, one apart each: what :func:`pack_frame` then
    :func:`sign_frame` make of each with those numbers and stamps (tests hold it byte for
    byte). The plant's per-tick batch; :func:`pack_signed_frame` is its one-frame case."""
    out = []
    crc_table = _CRC_EXTRA
    hdr_pack = _HDR.pack
    ts_pack = _LINK_TS.pack
    link = link_id & 0xFF
    for msgid, payload in items:
        p = payload.rstrip(b"\x00") or payload[:1]
        hdr = hdr_pack(MAGIC_V2, len(p), IFLAG_SIGNED, 0, seq & 0xFF, sysid, compid,
                       msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16)
        body = hdr + p
        crc = crc_of(body[1:], crc_table[msgid])
        body += crc.to_bytes(2, "little") + ts_pack(link, timestamp & 0xFFFFFFFFFFFF)[:7]
        h = key_hash.copy()
        h.update(body)
        out.append(body + h.digest()[:6])
        seq += 1
        timestamp += 1
    return out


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


def _frame_at(data: bytes, i: int) -> tuple[str | None, int]:
    """Check the frame whose start marker is at ``i``.

    Returns ``(None, end)`` for a sound frame, else ``(reason, end)`` with the counter key of
    what is wrong and the end the header claims (-1 when the header itself is cut short).
    """
    n = len(data)
    if data[i] == MAGIC_V2:
        if i + HEADER_V2 > n:
            return "truncated", -1
        incompat = data[i + 2]
        msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        body_end = i + HEADER_V2 + data[i + 1]
        end = body_end + 2 + (SIGNATURE_LEN if incompat & IFLAG_SIGNED else 0)
    else:
        if i + HEADER_V1 > n:
            return "truncated", -1
        incompat = 0
        msgid = data[i + 5]
        body_end = i + HEADER_V1 + data[i + 1]
        end = body_end + 2
    if end > n:
        return "truncated", end
    if incompat & ~IFLAG_SIGNED:
        return "bad_flags", end
    extra = _CRC_EXTRA.get(msgid)
    if extra is None:
        return "unknown_id", end
    crc_rx = data[body_end] | (data[body_end + 1] << 8)
    if crc_of(memoryview(data)[i + 1 : body_end], extra) != crc_rx:
        return "bad_crc", end
    return None, end


def _raw_frame(data: bytes, i: int, end: int) -> RawFrame:
    """The checked frame ``data[i:end]`` with its header fields."""
    if data[i] == MAGIC_V2:
        msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        return RawFrame(bytes(data[i:end]), msgid, data[i + 5], data[i + 6], data[i + 4], True,
                        bool(data[i + 2] & IFLAG_SIGNED))
    return RawFrame(bytes(data[i:end]), data[i + 5], data[i + 3], data[i + 4], data[i + 2],
                    False, False)


def _resume_after_unchecked(data: bytes, start: int, end: int) -> int:
    """Where to go on after a frame at ``start`` whose CRC could not be checked.

    Its claimed length proves nothing: it may be a false start marker inside a corrupted
    frame. If a sound frame begins inside the claimed span, resume there (the unchecked
    one was a false start); otherwise skip the span whole.
    """
    j = _next_magic(data, start + 1)
    while 0 <= j < end:
        if _frame_at(data, j)[0] is None:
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
    crc_table = _CRC_EXTRA
    while i < n:
        magic = data[i]
        if magic == MAGIC_V2 and i + HEADER_V2 <= n:
            # the common case inline (a sound MAVLink 2 frame; every tick brings seven):
            # the same checks as _frame_at, in the same order, and the same RawFrame
            incompat = data[i + 2]
            body_end = i + HEADER_V2 + data[i + 1]
            end = body_end + 2 + (SIGNATURE_LEN if incompat & IFLAG_SIGNED else 0)
            msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
            extra = crc_table.get(msgid)
            if (end <= n and not incompat & ~IFLAG_SIGNED and extra is not None
                    and crc_of(data[i + 1:body_end], extra)
                    == data[body_end] | (data[body_end + 1] << 8)):
                out.append(RawFrame(bytes(data[i:end]), msgid, data[i + 5], data[i + 6],
                                    data[i + 4], True, bool(incompat & IFLAG_SIGNED)))
                if counters is not None:
                    counters["frames_ok"] += 1
                i = end
                continue
        if magic != MAGIC_V2 and magic != MAGIC_V1:
            j = _next_magic(data, i + 1)
            _count(counters, "garbage")
            if j < 0:
                break
            i = j
            continue
        problem, end = _frame_at(data, i)
        if problem is None:
            out.append(_raw_frame(data, i, end))
            _count(counters, "frames_ok")
            i = end
            continue
        _count(counters, problem)
        if end < 0:  # the header itself is cut short: nothing more in this datagram
            break
        if problem in ("bad_flags", "unknown_id"):
            # a frame we cannot CRC-check must not swallow a good frame its length runs over
            i = _resume_after_unchecked(data, i, end)
        else:
            # a bad checksum, or a frame cut short that may be a false start inside garbage:
            # look for the next marker from the next byte
            i = _next_magic(data, i + 1)
            if i < 0:
                break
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


def reseq_frame(frame: bytes, seq: int) -> bytes:
    """An unsigned MAVLink 1 or 2 frame with another sequence number (CRC recomputed)."""
    body = bytearray(frame)
    if frame[0] == MAGIC_V2:
        if frame[2] & IFLAG_SIGNED:
            raise ValueError("a signed frame cannot be renumbered")
        plen, msgid, hdr, seq_at = frame[1], frame[7] | (frame[8] << 8) | (frame[9] << 16), \
            HEADER_V2, 4
    else:
        plen, msgid, hdr, seq_at = frame[1], frame[5], 6, 2
    body[seq_at] = seq & 0xFF
    end = hdr + plen
    crc = crc_of(memoryview(body)[1:end], _CRC_EXTRA[msgid])
    body[end:end + 2] = crc.to_bytes(2, "little")
    return bytes(body[:end + 2])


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
