"""The MAVLink parameter protocol over the vehicle's typed parameter store.

Parameters are PX4-style names (``MIS_TAKEOFF_ALT``, ``SYS_FAILURE_EN``, ``COM_OF_LOSS_T``)
held by ``Vehicle.params``. On the wire every value travels in PARAM_VALUE's float field;
integer parameters are encoded **bytewise** (the int32's four bytes reinterpreted as a float),
as PX4 does and as this plant advertises with MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE.

* PARAM_REQUEST_LIST: every parameter, in index order, spread over a few ticks
  (``burst`` per tick per link) so a list never floods a link.
* PARAM_REQUEST_READ: by name (``param_index`` = -1) or by index.
* PARAM_SET: the value is decoded with the type the sender states; a type that does not match
  the parameter's, an unknown name or a value the store refuses is answered with PARAM_ERROR,
  the unchanged PARAM_VALUE and a STATUSTEXT saying why. A successful set is echoed with
  PARAM_VALUE on every link (the protocol asks for a broadcast).
"""

from __future__ import annotations

import math
import struct
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

from sitl_plant.link.mav import mavlink

__all__ = ["ParamProtocol", "encode_value", "decode_value", "ParamInfo"]

INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
_F = struct.Struct("<f")
_I = struct.Struct("<i")


def encode_value(value: float | int, mav_type: int) -> float:
    """The PARAM_VALUE float for a value: bytewise for INT32, plain for REAL32."""
    if mav_type == INT32:
        return _F.unpack(_I.pack(int(value)))[0]
    return float(value)


def decode_value(wire: float, mav_type: int) -> float | int:
    """Inverse of :func:`encode_value`."""
    if mav_type == INT32:
        return _I.unpack(_F.pack(wire))[0]
    return float(wire)


@dataclass(frozen=True, slots=True)
class ParamInfo:
    name: str
    index: int
    mav_type: int  # MAV_PARAM_TYPE_INT32 or MAV_PARAM_TYPE_REAL32


def _store_entries(store) -> list[tuple[str, int]]:
    """(name, MAV_PARAM_TYPE) in index order, from the vehicle's ParamStore."""
    out = []
    for name in store.names():
        t = store.type_of(name)
        if isinstance(t, str):
            t = INT32 if t.lower().startswith("int") else REAL32
        elif t is int:
            t = INT32
        elif t is float:
            t = REAL32
        out.append((name, int(t)))
    return out


class ParamProtocol:
    """Serve one ParamStore on every link.

    ``store`` needs ``names()`` (index order), ``type_of(name)`` (int/float or "int32"/
    "float"), ``get(name)`` and ``set(name, value)`` (raises ValueError/HexftcError with a
    reason if it refuses). ``send(link, msg)`` queues a message on one link, ``broadcast(msg)``
    on every link, ``statustext(severity, text, link)`` tells the user why.
    """

    def __init__(
        self,
        store,
        send: Callable[[object, object], None],
        broadcast: Callable[[object], None],
        statustext: Callable[[int, str, object], None],
        burst: int = 20,
    ):
        self.store = store
        self.send = send
        self.broadcast = broadcast
        self.statustext = statustext
        self.burst = int(burst)
        entries = _store_entries(store)
        self.info = [ParamInfo(n, i, t) for i, (n, t) in enumerate(entries)]
        self.by_name = {p.name: p for p in self.info}
        self._pending: dict[object, list[int]] = {}  # link -> indices still to send
        self.counters: Counter = Counter()

    @property
    def count(self) -> int:
        return len(self.info)

    def value_msg(self, p: ParamInfo):
        v = self.store.get(p.name)
        return mavlink.MAVLink_param_value_message(
            p.name.encode("ascii"), encode_value(v, p.mav_type), p.mav_type, self.count, p.index
        )

    # ------------------------------------------------------------------ handlers
    def handle(self, msg, link) -> None:
        t = msg.get_type()
        if t == "PARAM_REQUEST_LIST":
            self._pending[link] = list(range(self.count))
            self.counters["list_requests"] += 1
        elif t == "PARAM_REQUEST_READ":
            self._read(msg, link)
        elif t == "PARAM_SET":
            self._set(msg, link)

    def poll(self) -> None:
        """Send the next burst of any list in progress (call once per tick)."""
        for link in list(self._pending):
            todo = self._pending[link]
            for idx in todo[: self.burst]:
                self.send(link, self.value_msg(self.info[idx]))
            del todo[: self.burst]
            if not todo:
                del self._pending[link]

    def _lookup(self, name: str, index: int) -> ParamInfo | None:
        if index >= 0:
            return self.info[index] if index < self.count else None
        return self.by_name.get(name)

    def _read(self, msg, link) -> None:
        name = _param_id(msg.param_id)
        p = self._lookup(name, int(msg.param_index))
        if p is None:
            self.counters["unknown_read"] += 1
            self.send(link, self._error(msg, name, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST))
            return
        self.send(link, self.value_msg(p))

    def _set(self, msg, link) -> None:
        name = _param_id(msg.param_id)
        p = self.by_name.get(name)
        if p is None:
            self.counters["unknown_set"] += 1
            self.send(link, self._error(msg, name, mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST))
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"param {name}: no such parameter", link)
            return
        if int(msg.param_type) != p.mav_type:
            self.counters["rejected_set"] += 1
            want = "INT32" if p.mav_type == INT32 else "REAL32"
            self._refuse(msg, link, p, f"param {name}: type {msg.param_type} sent, it is {want}")
            return
        value = decode_value(msg.param_value, p.mav_type)
        if p.mav_type == REAL32 and not math.isfinite(value):
            self.counters["rejected_set"] += 1
            self._refuse(msg, link, p, f"param {name}: value must be finite")
            return
        try:
            self.store.set(name, value)
        except (ValueError, TypeError) as e:  # HexftcError subclasses are ValueErrors too
            self.counters["rejected_set"] += 1
            self._refuse(msg, link, p, f"param {name}: {e}")
            return
        self.counters["set"] += 1
        self.broadcast(self.value_msg(p))

    def _refuse(self, msg, link, p: ParamInfo, why: str) -> None:
        self.send(link, self._error(msg, p.name, mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE))
        self.send(link, self.value_msg(p))
        self.statustext(mavlink.MAV_SEVERITY_WARNING, why, link)  # chunked whole (MAVLink 2 id/chunk_seq)

    def _error(self, msg, name: str, code: int):
        idx = self.by_name[name].index if name in self.by_name else -1
        return mavlink.MAVLink_param_error_message(
            msg.get_srcSystem(), msg.get_srcComponent(), name.encode("ascii", "replace")[:16],
            idx, code,
        )


def _param_id(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]
