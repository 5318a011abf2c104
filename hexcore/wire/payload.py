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
them as ASCII, as pymavlink does. The result is a named tuple (read-only) of the message's
fields with pymavlink's accessors (``get_type``, ``get_msgId``, ``get_srcSystem``,
``get_srcComponent``) and nothing else: not ``pack``. :func:`encode` is the way back, for a
sender that builds its per-tick message as such a tuple (the companion's
SET_ACTUATOR_CONTROL_TARGET): the payload in wire order, which
:func:`hexcore.mavframe.pack_frame` or ``pack_signed_frame`` frames. A tuple because
building it costs 0.2 µs where an object with sixteen attributes cost 1.5. The plant packs
the same messages with the same layouts (:func:`layout`). Only the messages in
:data:`FAST_IDS` (the per-tick stream) take this path; a receiver decodes every other
message with pymavlink. ``tests/foundation/test_wire_payload.py`` holds every field of every
fast message equal to pymavlink's decoding (random values, NaN, trimmed payloads, both
senders), and :func:`encode`'s payloads byte for byte equal to pymavlink's packing.
"""

from __future__ import annotations

import collections

from hexcore.mavframe import HEADER_V2, mavlink

__all__ = ["FAST_IDS", "MESSAGE_CLASSES", "WireMessage", "decode_checked", "encode", "layout"]

M = mavlink


class WireMessage:
    """What every decoded message has besides its fields: pymavlink's accessors. Each
    message type is a named tuple of its fields in wire order (arrays as lists) plus
    ``wire_source`` (sysid, compid), with this class mixed in (:data:`MESSAGE_CLASSES`)."""

    __slots__ = ()
    _type = ""
    _msgid = -1

    def get_type(self) -> str:
        return self._type

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's name
        return self._msgid

    def get_srcSystem(self) -> int:  # noqa: N802 - pymavlink's name
        return self.wire_source[0]

    def get_srcComponent(self) -> int:  # noqa: N802 - pymavlink's name
        return self.wire_source[1]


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
def _message_class(cls):
    names = tuple(cls.ordered_fieldnames)
    if "wire_source" in names:  # pragma: no cover - no MAVLink field is called so
        raise RuntimeError(f"{cls.msgname}: a field named wire_source")
    fields = collections.namedtuple(cls.msgname, names + ("wire_source",))
    return type(cls.msgname, (WireMessage, fields),
                {"__slots__": (), "_type": cls.msgname, "_msgid": cls.id})


#: The message type each id in :data:`FAST_IDS` decodes to.
MESSAGE_CLASSES = {mid: _message_class(M.mavlink_map[mid]) for mid in sorted(FAST_IDS)}
_LAYOUTS = {}
for _mid in FAST_IDS:
    _unpacker, _fields = _layout(M.mavlink_map[_mid])
    # a message of scalars only: the unpacked tuple is its fields as they are
    _plain = all(n == 1 and not char for _, _, n, char in _fields)
    _LAYOUTS[_mid] = (MESSAGE_CLASSES[_mid], _unpacker, None if _plain else _fields)
_new = tuple.__new__


def layout(msgid: int):
    """pymavlink's wire-order :class:`struct.Struct` of message ``msgid``: the one layout the
    per-tick senders pack with (``layout(id).pack(*fields in wire order)``, then
    :func:`hexcore.mavframe.pack_frame`) and :func:`decode_checked` reads with."""
    return M.mavlink_map[msgid].unpacker


def decode_checked(buf: bytes) -> WireMessage:
    """The message of one checked MAVLink 2 frame (its id in :data:`FAST_IDS`)."""
    msgid = buf[7] | (buf[8] << 8) | (buf[9] << 16)
    cls, unpacker, fields = _LAYOUTS[msgid]
    size = unpacker.size
    plen = buf[1]
    payload = buf[HEADER_V2:HEADER_V2 + plen]
    if plen < size:  # MAVLink 2 trims trailing zero bytes
        payload = payload + bytes(size - plen)
    t = unpacker.unpack_from(payload)
    src = (buf[5], buf[6])
    if fields is None:
        return _new(cls, t + (src,))
    vals = []
    for _name, i, n, char in fields:
        if char:
            vals.append(t[i].split(b"\x00", 1)[0].decode("ascii", errors="replace"))
        elif n == 1:
            vals.append(t[i])
        else:
            vals.append(list(t[i:i + n]))
    vals.append(src)
    return _new(cls, vals)


def encode(msg: WireMessage) -> tuple[int, bytes]:
    """``(msgid, payload)`` of a message of :data:`MESSAGE_CLASSES`, packed with :func:`layout`
    in wire order (arrays given as sequences of their full length): what
    :func:`decode_checked` reads back. Char fields are not supported (no per-tick message
    has one to send)."""
    msgid = msg._msgid
    _cls, unpacker, fields = _LAYOUTS[msgid]
    if fields is None:
        return msgid, unpacker.pack(*msg[:-1])
    vals = []
    for w, (name, _i, n, char) in enumerate(fields):
        v = msg[w]
        if char:
            raise ValueError(f"{msg._type}: encode() does not pack char fields")
        if n == 1:
            vals.append(v)
        elif len(v) != n:
            raise ValueError(f"{msg._type}.{name}: {n} values expected, got {len(v)}")
        else:
            vals.extend(v)
    return msgid, unpacker.pack(*vals)
