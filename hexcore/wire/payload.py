"""MAVLink payloads decoded straight from frames that were already checked.

pymavlink's ``MAVLink.decode`` parses the header again, re-checks the CRC and the signature,
builds a header object and then the message through its generic path: about 10 µs a
message, and the companion link carries seven a tick (four HIGHRES_IMU,
ACTUATOR_OUTPUT_STATUS, NAMED_VALUE_INT, POSITION_TARGET_LOCAL_NED). A frame reaching a
receiver here has passed :func:`hexcore.mavframe.split_frames` (complete, known id, CRC) and
the receiver's signature check, so only the payload is left to read.

:func:`decode_checked` reads it with the message class's own layout from pymavlink (its
``unpacker`` in wire order, ``lengths`` and ``ordered_fieldnames``), zero-extends a payload
MAVLink 2 trimmed, gives arrays as lists and cuts char fields at the first NUL and decodes
them as ASCII, as pymavlink does. The result carries the message's field attributes and
pymavlink's accessors (``get_type``, ``get_msgId``, ``get_srcSystem``, ``get_srcComponent``)
and nothing else: not ``pack`` (a decoded message is read, not resent). Only the messages in
:data:`FAST_IDS` (the per-tick stream) take this path; a receiver decodes every other
message with pymavlink. ``tests/foundation/test_wire_payload.py`` holds every field of every
fast message equal to pymavlink's decoding (random values, NaN, trimmed payloads, both
senders).
"""

from __future__ import annotations

from hexcore.mavframe import HEADER_V2, mavlink

__all__ = ["FAST_IDS", "WireMessage", "decode_checked"]

M = mavlink


class WireMessage:
    """A decoded message: its fields as attributes, with pymavlink's accessors."""

    __slots__ = ("_msgid", "_type", "_src", "__dict__")

    def get_type(self) -> str:
        return self._type

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's name
        return self._msgid

    def get_srcSystem(self) -> int:  # noqa: N802 - pymavlink's name
        return self._src[0]

    def get_srcComponent(self) -> int:  # noqa: N802 - pymavlink's name
        return self._src[1]

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in self.__dict__.items())
        return f"{self._type} {{{fields}}}"


def _layout(cls):
    """(unpacker, fields): per wire position the name, the first index into the unpacked
    tuple, its length (arrays) and whether it is a char field."""
    fmt = cls.unpacker.format
    fmt = fmt.decode() if isinstance(fmt, (bytes, bytearray)) else fmt
    kinds = []  # one per unpacked-format element, in wire order: its type character
    num = ""
    for ch in fmt.lstrip("<>=!@"):
        if ch.isdigit():
            num += ch
            continue
        count = int(num) if num else 1
        num = ""
        kinds.extend([ch] * (1 if ch == "s" else count))
    fields = []
    start = 0
    for w, name in enumerate(cls.ordered_fieldnames):
        n = cls.lengths[w]
        char = kinds[start] == "s"
        fields.append((name, start, 1 if char else n, char))
        start += 1 if char else n
    if start != len(kinds):  # pragma: no cover - a pymavlink whose layout we misread
        raise RuntimeError(f"{cls.msgname}: layout of {fmt!r} not understood")
    return cls.unpacker, tuple(fields)


#: The per-tick messages of the companion link, read without pymavlink's decode.
FAST_IDS = frozenset({
    M.MAVLINK_MSG_ID_HIGHRES_IMU,
    M.MAVLINK_MSG_ID_HIL_GPS,
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    M.MAVLINK_MSG_ID_NAMED_VALUE_INT,
    M.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET,
})
_LAYOUTS = {mid: (M.mavlink_map[mid].msgname,) + _layout(M.mavlink_map[mid]) for mid in FAST_IDS}


def decode_checked(buf: bytes) -> WireMessage:
    """The message of one checked MAVLink 2 frame (its id in :data:`FAST_IDS`)."""
    msgid = buf[7] | (buf[8] << 8) | (buf[9] << 16)
    name, unpacker, fields = _LAYOUTS[msgid]
    size = unpacker.size
    plen = buf[1]
    payload = buf[HEADER_V2:HEADER_V2 + plen]
    if plen < size:  # MAVLink 2 trims trailing zero bytes
        payload = payload + bytes(size - plen)
    t = unpacker.unpack_from(payload)
    d = {}
    for fname, i, n, char in fields:
        if char:
            d[fname] = t[i].split(b"\x00", 1)[0].decode("ascii", errors="replace")
        elif n == 1:
            d[fname] = t[i]
        else:
            d[fname] = list(t[i:i + n])
    m = WireMessage()
    m._msgid = msgid
    m._type = name
    m._src = (buf[5], buf[6])
    m.__dict__.update(d)
    return m
