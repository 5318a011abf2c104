"""A structure-aware MAVLink fuzzer over pymavlink's message definitions.

For every message id the plant handles (and a share of ids it does not), every field gets a
value drawn from its type's classes: boundary values (0, ±1, the type's min and max), NaN,
±inf and huge floats, random values in range, and *plausible* values where the plant looks at
a field (target ids 0/1, handled command ids, known parameter names, mission types 0/1/2/255,
small sequence numbers) so that frames reach the handlers instead of being dropped at the
door. A share of the frames are raw byte mutations of valid frames (bit flips, truncation,
junk, duplicated headers), with or without a recomputed CRC.

Everything comes from one seeded ``numpy.random.Generator``: the same seed gives the same
frames. Each frame comes with what it must cause: a COMMAND_LONG / COMMAND_INT that is intact
and addressed to the plant must be answered by exactly one COMMAND_ACK (``Frame.command``).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from hexcore.mavframe import crc_of, sign_frame, split_frames
from sitl_plant.link.commands import HANDLED_COMMANDS
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec
from sitl_plant.params import PARAM_SPECS

__all__ = ["Fuzzer", "Frame", "HANDLED_MESSAGES"]

#: Messages the plant's handlers look at (server._handle), by name.
HANDLED_MESSAGES = (
    "HEARTBEAT", "COMMAND_LONG", "COMMAND_INT", "SET_ACTUATOR_CONTROL_TARGET",
    "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET",
    "MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST",
    "MISSION_REQUEST_INT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL", "MISSION_ACK",
    "MISSION_SET_CURRENT", "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
    "SET_ATTITUDE_TARGET", "FILE_TRANSFER_PROTOCOL", "TIMESYNC", "PING", "STATUSTEXT",
    "NAMED_VALUE_INT", "NAMED_VALUE_FLOAT", "FOLLOW_TARGET",
)
_CLASSES = {cls.msgname: cls for cls in M.mavlink_map.values()}
_HANDLED = [_CLASSES[n] for n in HANDLED_MESSAGES]
# what the plant acts on is drawn more often than what it only counts
_WEIGHT = {"COMMAND_LONG": 8, "COMMAND_INT": 8, "MISSION_ITEM_INT": 3, "MISSION_ITEM": 2,
           "MISSION_COUNT": 2, "PARAM_SET": 3, "SET_POSITION_TARGET_LOCAL_NED": 3,
           "SET_POSITION_TARGET_GLOBAL_INT": 2, "SET_ATTITUDE_TARGET": 2, "FOLLOW_TARGET": 2}
_P_HANDLED = np.array([_WEIGHT.get(n, 1) for n in HANDLED_MESSAGES], dtype=float)
_P_HANDLED /= _P_HANDLED.sum()
_OTHER = [c for c in M.mavlink_map.values() if c.msgname not in HANDLED_MESSAGES]
_INT_RANGE = {
    "uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767), "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1),
    "uint64_t": (0, 2**64 - 1), "int64_t": (-2**63, 2**63 - 1), "char": (0, 255),
}
_F32_MAX = 3.4028234663852886e38
_FLOAT_SPECIALS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, _F32_MAX, -_F32_MAX,
                   1e30, -1e30, 1e-45, 1e6, -1e6, 21196.0, 0.5, 360.0, -360.0, 1000.0)
_COMMANDS = tuple(HANDLED_COMMANDS) + (
    M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_DO_REPOSITION,
    M.MAV_CMD_DO_ORBIT, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_GET_MESSAGE_INTERVAL,
    M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_DO_SET_MODE,
    M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 0, 65535, 31000)
_MISSION_CMDS = (16, 17, 19, 20, 21, 22, 177, 178, 179, 189, 195, 197, 201, 183, 203, 205,
                 206, 211, 1000, 1001, 2000, 2500, 530, 5000, 5001, 5002, 5003, 5004, 5100, 84,
                 18, 0, 65535)
_PARAM_NAMES = tuple(s.name for s in PARAM_SPECS) + ("NO_SUCH_PARAM", "", "X" * 16)
# specific-field plausible values (name -> values); a plausible value is picked half the time
_PLAUSIBLE = {
    "target_system": (0, 1, 1, 1, 2, 255),
    "target_component": (0, 1, 1, 1, 191, 255),
    "command": _COMMANDS,
    "mission_type": (0, 0, 1, 2, 255, 7),
    "seq": (0, 1, 2, 3, 4, 65535),
    "count": (0, 1, 2, 3, 5, 500, 501, 65535),
    "frame": (0, 2, 3, 5, 6, 10, 11, 1, 8, 21, 255),
    "coordinate_frame": (1, 8, 5, 6, 0, 7, 255),
    "param_type": (M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT32, 1, 0, 255),
    "param_index": (-1, 0, 1, 75, 76, 32767, -32768),
    "x": (0, 473977420, 2**31 - 1, -2**31, 900000001, 1800000001),
    "y": (0, 85455940, 2**31 - 1, -2**31),
    "lat_int": (0, 473977420, 2**31 - 1, -2**31, 900000001),
    "lon_int": (0, 85455940, 2**31 - 1),
    "tc1": (0, 0, 1),
    "group_mlx": (0, 0, 1, 255),
}


@dataclass(slots=True)
class Frame:
    data: bytes
    kind: str  # "msg" (a valid frame), "mutated", "junk"
    msgname: str
    command: int | None = None  # an intact command for the plant: must get one COMMAND_ACK
    src: tuple[int, int] = (0, 0)
    param: str = ""  # PARAM_SET: the parameter name


class Fuzzer:
    """Seeded frames for one link. ``sign_key`` (companion link): a share of frames is
    signed with this *wrong* key; the rest are unsigned."""

    def __init__(self, seed: int, *, p_mutate: float = 0.12, p_other: float = 0.05,
                 wrong_key: bytes | None = None):
        self.rng = np.random.default_rng(seed)
        self.p_mutate = p_mutate
        self.p_other = p_other
        self.wrong_key = wrong_key
        self._codecs: dict[tuple[int, int], object] = {}
        self._sign_ts = 1_000_000

    # ------------------------------------------------------------------ values
    def _pick(self, seq):
        return seq[int(self.rng.integers(len(seq)))]

    def _int(self, name: str, ftype: str) -> int:
        lo, hi = _INT_RANGE[ftype]
        r = self.rng.random()
        if name in _PLAUSIBLE and r < (0.9 if name.startswith("target_") else 0.6):
            v = int(self._pick(_PLAUSIBLE[name]))
            return min(max(v, lo), hi)
        if r < 0.8:
            return int(self._pick((lo, hi, 0, 1, lo + 1, hi - 1, (lo + hi) // 2)))
        if hi > 2**62:  # 64-bit fields: numpy draws within int64
            return int(self.rng.integers(max(lo, -2**62), 2**62))
        return int(self.rng.integers(lo, hi, endpoint=True))

    def _float(self, name: str) -> float:
        r = self.rng.random()
        if r < 0.5:
            return float(self._pick(_FLOAT_SPECIALS))
        if r < 0.75:
            return float(self.rng.uniform(-200, 200))
        if r < 0.9:
            return float(self.rng.integers(-5, 70000))
        return float(np.float32(self.rng.standard_normal() * 10 ** self.rng.uniform(-3, 38)))

    def _field(self, cls, name: str, ftype: str, alen: int):
        if name == "param_id" or name == "name":
            if self.rng.random() < 0.7:
                return self._pick(_PARAM_NAMES).encode()[:alen] if name == "param_id" else \
                    self._pick((b"FTC_STATE", b"FTC_FAILED", b"X"))
            return bytes(self.rng.integers(0, 256, int(self.rng.integers(0, alen + 1)),
                                           dtype=np.uint8))
        if ftype == "char":
            n = int(self.rng.integers(0, alen + 1))
            return bytes(self.rng.integers(0, 256, n, dtype=np.uint8))
        if name == "command" and cls.msgname.startswith("MISSION_ITEM"):
            return int(self._pick(_MISSION_CMDS)) if self.rng.random() < 0.8 else \
                self._int(name, ftype)
        if alen:
            if ftype in ("float", "double"):
                if name == "q" and self.rng.random() < 0.5:
                    v = self.rng.standard_normal(4)
                    return [float(x) for x in v / np.linalg.norm(v)]
                return [self._float(name) for _ in range(alen)]
            return [self._int(name, ftype) for _ in range(alen)]
        if ftype in ("float", "double"):
            return self._float(name)
        return self._int(name, ftype)

    def message(self):
        """One pymavlink message of a handled type (or, sometimes, any other type)."""
        cls = (self._pick(_OTHER) if self.rng.random() < self.p_other
               else _HANDLED[int(self.rng.choice(len(_HANDLED), p=_P_HANDLED))])
        lens = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        kw = {}
        for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
            kw[name] = self._field(cls, name, ftype, lens[name])
        return cls(**kw)

    # ------------------------------------------------------------------ frames
    def _codec(self, src):
        c = self._codecs.get(src)
        if c is None:
            c = self._codecs[src] = new_codec(*src)
        return c

    def frame(self, src: tuple[int, int] | None = None) -> Frame:
        if src is None:
            src = (int(self._pick((255, 245, 42, 1, 7))), int(self._pick((190, 0, 191, 50))))
            if src == (1, 1):
                src = (1, 2)
        msg = self.message()
        codec = self._codec(src)
        try:
            raw = msg.pack(codec)
        except (struct.error, OverflowError, ValueError):
            return Frame(bytes(self.rng.integers(0, 256, 40, dtype=np.uint8)), "junk", "junk")
        codec.seq = (codec.seq + 1) & 0xFF
        if self.wrong_key is not None and self.rng.random() < 0.5:
            self._sign_ts += int(self.rng.integers(1, 1000))
            raw = sign_frame(raw, self.wrong_key, 0, self._sign_ts)
        if self.rng.random() < self.p_mutate:
            data = self.mutate(raw)
            # a mutation can leave a valid command (junk around an intact frame, a payload
            # changed with its CRC fixed): then it must be answered like any other
            cmds = commands_in(data)
            cmd, src_ = cmds[0] if len(cmds) == 1 else (None, src)
            return Frame(data, "mutated", msg.msgname, cmd, src_)
        cmd = None
        if msg.msgname in ("COMMAND_LONG", "COMMAND_INT") and msg.target_system in (0, 1) \
                and msg.target_component in (0, 1):
            cmd = int(msg.command)
        name = ""
        if msg.msgname == "PARAM_SET":
            pid = msg.param_id
            name = (pid.decode("ascii", "replace") if isinstance(pid, bytes) else
                    str(pid)).split("\x00", 1)[0]
        return Frame(raw, "msg", msg.msgname, cmd, src, name)

    def mutate(self, raw: bytes) -> bytes:
        b = bytearray(raw)
        r = self.rng.random()
        if r < 0.3:  # bit flips
            for _ in range(int(self.rng.integers(1, 4))):
                i = int(self.rng.integers(len(b)))
                b[i] ^= 1 << int(self.rng.integers(8))
        elif r < 0.45:  # truncation
            b = b[:int(self.rng.integers(1, len(b)))]
        elif r < 0.6:  # junk around it, false start markers
            junk = bytes(self.rng.integers(0, 256, int(self.rng.integers(1, 30)), dtype=np.uint8))
            b = bytearray(junk + bytes(b) + b"\xfd" + junk[:3])
        elif r < 0.7:  # a length byte that lies
            b[1] = int(self.rng.integers(256))
        else:  # payload corruption with a recomputed CRC: reaches the decoder
            if b[0] == 0xFD and not b[2] & 1 and len(b) > 12:
                plen = b[1]
                for _ in range(int(self.rng.integers(1, 4))):
                    i = 10 + int(self.rng.integers(max(plen, 1)))
                    if i < 10 + plen:
                        b[i] = int(self.rng.integers(256))
                msgid = b[7] | (b[8] << 8) | (b[9] << 16)
                cls = M.mavlink_map.get(msgid)
                if cls is not None:
                    crc = crc_of(memoryview(b)[1:10 + plen], cls.crc_extra)
                    b[10 + plen:12 + plen] = crc.to_bytes(2, "little")
        return bytes(b)


_DEC = new_codec(250, 0)


def commands_in(data: bytes) -> list[tuple[int, tuple[int, int]]]:
    """(command, source) of every frame in ``data`` the plant must answer, found the way the
    plant finds them (its frame splitter, pymavlink's decoder, the target check)."""
    out = []
    for f in split_frames(data):
        if f.msgid not in (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT):
            continue
        if (f.sysid, f.compid) == (1, 1):
            continue
        try:
            m = _DEC.decode(bytearray(f.buf))
        except Exception:  # noqa: BLE001 - what the plant also drops as decode_error
            continue
        if m.target_system in (0, 1) and m.target_component in (0, 1):
            out.append((int(m.command), (f.sysid, f.compid)))
    return out
