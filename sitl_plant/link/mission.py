"""The MAVLink mission protocol (MISSION_INT) as a small state machine.

Upload (the client drives)::

    client MISSION_COUNT(n)      -> plant MISSION_REQUEST_INT(0)
    client MISSION_ITEM_INT(0)   -> plant MISSION_REQUEST_INT(1) ... (n-1)
    client MISSION_ITEM_INT(n-1) -> plant MISSION_ACK(result)      (mission committed if ACCEPTED)

Download: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT(i) -> MISSION_ITEM_INT(i),
client MISSION_ACK. Clear: MISSION_CLEAR_ALL -> MISSION_ACK. A request that is not answered
within ``retry_s`` is repeated up to ``retries`` times, then the upload is cancelled (the
stored mission is untouched). Only mission type MISSION is served; fences and rally points
get MAV_MISSION_UNSUPPORTED.

Every item is checked before anything is committed (supported command, supported frame,
finite coordinates); one bad item rejects the whole upload with the MAV_MISSION_RESULT that
names the problem and a STATUSTEXT, as PX4 does. Time is passed in (``now_s``, a monotonic
wall clock: protocol timeouts are about the network, not the simulation).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, replace

from sitl_plant.link.mav import mavlink

__all__ = ["WireItem", "MissionProtocol", "check_item", "SUPPORTED_COMMANDS", "POSITION_FRAMES"]

M = mavlink
#: Mission item commands the plant's autopilot flies.
SUPPORTED_COMMANDS = {
    M.MAV_CMD_NAV_WAYPOINT: "waypoint",
    M.MAV_CMD_NAV_LOITER_UNLIM: "loiter",
    M.MAV_CMD_NAV_LOITER_TIME: "loiter_time",
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: "rtl",
    M.MAV_CMD_NAV_LAND: "land",
    M.MAV_CMD_NAV_TAKEOFF: "takeoff",
    M.MAV_CMD_DO_CHANGE_SPEED: "speed",
}
#: Commands whose x/y/z are a position (and therefore need a position frame).
_POSITIONAL = {
    M.MAV_CMD_NAV_WAYPOINT,
    M.MAV_CMD_NAV_LOITER_UNLIM,
    M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_TAKEOFF,
}
#: Frames accepted for positional items: z is AMSL (GLOBAL) or relative to home (RELATIVE_ALT).
POSITION_FRAMES = {
    M.MAV_FRAME_GLOBAL: "amsl",
    M.MAV_FRAME_GLOBAL_INT: "amsl",
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT: "relative",
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "relative",
}


@dataclass(frozen=True, slots=True)
class WireItem:
    """One mission item exactly as MISSION_ITEM_INT carries it (x/y are degE7)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    @classmethod
    def from_msg(cls, msg) -> WireItem:
        if msg.get_type() == "MISSION_ITEM":  # float lat/lon variant (MAVProxy, old QGC)
            frame = int(msg.frame)
            x = int(round(msg.x * 1e7)) if math.isfinite(msg.x) else 0x7FFFFFFF
            y = int(round(msg.y * 1e7)) if math.isfinite(msg.y) else 0x7FFFFFFF
            frame = {M.MAV_FRAME_GLOBAL: M.MAV_FRAME_GLOBAL_INT,
                     M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}.get(
                         frame, frame)
        else:
            frame, x, y = int(msg.frame), int(msg.x), int(msg.y)
        return cls(int(msg.seq), frame, int(msg.command), int(msg.current),
                   int(msg.autocontinue), float(msg.param1), float(msg.param2),
                   float(msg.param3), float(msg.param4), x, y, float(msg.z))

    def to_msg(self, target_system: int, target_component: int):
        return M.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x,
            self.y, self.z, M.MAV_MISSION_TYPE_MISSION,
        )

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7


def check_item(it: WireItem) -> tuple[int, str]:
    """(MAV_MISSION_RESULT, reason) for one item; ACCEPTED with '' if the plant can fly it."""
    if it.command not in SUPPORTED_COMMANDS:
        return M.MAV_MISSION_UNSUPPORTED, f"item {it.seq}: command {it.command} unsupported"
    if it.command in _POSITIONAL:
        if it.frame not in POSITION_FRAMES:
            return M.MAV_MISSION_UNSUPPORTED_FRAME, f"item {it.seq}: frame {it.frame} unsupported"
        latlon_needed = it.command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM,
                                       M.MAV_CMD_NAV_LOITER_TIME)
        if latlon_needed or (it.x, it.y) != (0, 0):
            if not -900_000_000 <= it.x <= 900_000_000:
                return M.MAV_MISSION_INVALID_PARAM5_X, f"item {it.seq}: latitude out of range"
            if not -1_800_000_000 <= it.y <= 1_800_000_000:
                return M.MAV_MISSION_INVALID_PARAM6_Y, f"item {it.seq}: longitude out of range"
        if not math.isfinite(it.z) and it.command != M.MAV_CMD_NAV_LAND:
            return M.MAV_MISSION_INVALID_PARAM7, f"item {it.seq}: altitude not finite"
        if it.command == M.MAV_CMD_NAV_WAYPOINT:
            if math.isfinite(it.param1) and it.param1 < 0:
                return M.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: hold time < 0"
            if math.isfinite(it.param2) and it.param2 < 0:
                return M.MAV_MISSION_INVALID_PARAM2, f"item {it.seq}: acceptance radius < 0"
        if it.command == M.MAV_CMD_NAV_LOITER_TIME and not (
            math.isfinite(it.param1) and it.param1 >= 0
        ):
            return M.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: loiter time must be >= 0"
    if it.command == M.MAV_CMD_DO_CHANGE_SPEED:
        # param2 speed (m/s, -1 = no change); anything else non-finite or negative is invalid
        if not math.isfinite(it.param2) or (it.param2 < 0 and it.param2 != -1):
            return M.MAV_MISSION_INVALID_PARAM2, f"item {it.seq}: speed must be >= 0 or -1"
    return M.MAV_MISSION_ACCEPTED, ""


@dataclass
class _Upload:
    link: object
    partner: tuple[int, int]
    count: int
    items: list
    next_seq: int
    last_request_s: float
    tries: int


class MissionProtocol:
    """Serve the mission protocol for one vehicle on any number of links.

    ``commit(items)`` hands a fully checked upload to the autopilot and returns
    (MAV_MISSION_RESULT, reason); ``send(link, msg)`` queues a message on one link;
    ``statustext(severity, text, link)`` tells the user why something was refused.
    """

    def __init__(
        self,
        commit: Callable[[list[WireItem]], tuple[int, str]],
        send: Callable[[object, object], None],
        statustext: Callable[[int, str, object], None],
        *,
        max_items: int = 500,
        retry_s: float = 0.25,
        retries: int = 5,
    ):
        self.commit = commit
        self.send = send
        self.statustext = statustext
        self.max_items = int(max_items)
        self.retry_s = float(retry_s)
        self.retries = int(retries)
        self.items: list[WireItem] = []
        self._upload: _Upload | None = None
        self.counters: Counter = Counter()

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    def handle(self, msg, link, now_s: float) -> None:
        t = msg.get_type()
        mtype = getattr(msg, "mission_type", M.MAV_MISSION_TYPE_MISSION)
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if t in ("MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL") and mtype not in (
            M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_ALL if t == "MISSION_CLEAR_ALL" else -1
        ):
            self._ack(link, src, M.MAV_MISSION_UNSUPPORTED, mtype)
            self.counters["unsupported_type"] += 1
            return
        if t == "MISSION_COUNT":
            self._start_upload(msg, link, src, now_s)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(msg, link, src, now_s)
        elif t == "MISSION_REQUEST_LIST":
            self.send(link, M.MAVLink_mission_count_message(
                src[0], src[1], len(self.items), M.MAV_MISSION_TYPE_MISSION))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)
            if mtype != M.MAV_MISSION_TYPE_MISSION:
                self._ack(link, src, M.MAV_MISSION_UNSUPPORTED, mtype)
            elif 0 <= seq < len(self.items):
                self.send(link, self.items[seq].to_msg(src[0], src[1]))
            else:
                self.counters["bad_request_seq"] += 1
                self._ack(link, src, M.MAV_MISSION_INVALID_SEQUENCE)
        elif t == "MISSION_CLEAR_ALL":
            if self._upload is not None:
                self._upload = None
            result, reason = self.commit([])
            if result == M.MAV_MISSION_ACCEPTED:
                self.items = []
            elif reason:
                self.statustext(M.MAV_SEVERITY_WARNING, f"mission clear refused: {reason}", link)
            self._ack(link, src, result)
        elif t == "MISSION_ACK":
            if self._upload is not None and self._upload.partner == src:
                # the client gave up (or answered an error of ours): end the transaction
                self._upload = None
                self.counters["upload_cancelled_by_client"] += 1

    def poll(self, now_s: float) -> None:
        """Repeat an unanswered item request; give up after ``retries``."""
        up = self._upload
        if up is None or now_s - up.last_request_s < self.retry_s:
            return
        if up.tries >= self.retries:
            self._upload = None
            self.counters["upload_timeout"] += 1
            self._ack(up.link, up.partner, M.MAV_MISSION_OPERATION_CANCELLED)
            self.statustext(M.MAV_SEVERITY_WARNING, "mission upload timed out", up.link)
            return
        up.tries += 1
        up.last_request_s = now_s
        self._request(up)

    # ------------------------------------------------------------------ internals
    def _start_upload(self, msg, link, src, now_s: float) -> None:
        n = int(msg.count)
        if self._upload is not None and self._upload.partner != src:
            self.counters["upload_busy"] += 1
            self._ack(link, src, M.MAV_MISSION_DENIED)
            self.statustext(M.MAV_SEVERITY_WARNING, "mission upload busy with another client", link)
            return
        if n > self.max_items:
            self._ack(link, src, M.MAV_MISSION_NO_SPACE)
            self.statustext(M.MAV_SEVERITY_WARNING, f"mission of {n} items: max {self.max_items}",
                            link)
            return
        if n == 0:
            self._upload = None
            result, reason = self.commit([])
            if result == M.MAV_MISSION_ACCEPTED:
                self.items = []
            self._ack(link, src, result)
            return
        self._upload = _Upload(link, src, n, [None] * n, 0, now_s, 0)
        self.counters["uploads_started"] += 1
        self._request(self._upload)

    def _request(self, up: _Upload) -> None:
        self.send(up.link, M.MAVLink_mission_request_int_message(
            up.partner[0], up.partner[1], up.next_seq, M.MAV_MISSION_TYPE_MISSION))

    def _item(self, msg, link, src, now_s: float) -> None:
        up = self._upload
        if up is None or up.partner != src:
            self.counters["unexpected_item"] += 1
            return
        if getattr(msg, "mission_type", 0) != M.MAV_MISSION_TYPE_MISSION:
            self._ack(link, src, M.MAV_MISSION_UNSUPPORTED)
            self._upload = None
            return
        seq = int(msg.seq)
        if seq != up.next_seq:
            # a duplicate or out-of-order item: ask again for the one we need
            self.counters["out_of_order_item"] += 1
            if seq < up.next_seq:
                return
            self._request(up)
            return
        item = WireItem.from_msg(msg)
        up.items[seq] = item
        up.next_seq += 1
        up.tries = 0
        up.last_request_s = now_s
        if up.next_seq < up.count:
            self._request(up)
            return
        self._upload = None
        items = [replace(it, seq=i) for i, it in enumerate(up.items)]
        for it in items:
            result, reason = check_item(it)
            if result != M.MAV_MISSION_ACCEPTED:
                self.counters["upload_rejected"] += 1
                self.statustext(M.MAV_SEVERITY_WARNING, f"mission rejected: {reason}", link)
                self._ack(link, src, result)
                return
        result, reason = self.commit(items)
        if result == M.MAV_MISSION_ACCEPTED:
            self.items = items
            self.counters["uploads_accepted"] += 1
        else:
            self.counters["upload_rejected"] += 1
            if reason:
                self.statustext(M.MAV_SEVERITY_WARNING, f"mission rejected: {reason}", link)
        self._ack(link, src, result)

    def _ack(self, link, partner, result: int, mtype: int = M.MAV_MISSION_TYPE_MISSION) -> None:
        self.send(link, M.MAVLink_mission_ack_message(partner[0], partner[1], result, mtype))
