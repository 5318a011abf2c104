"""The MAVLink mission protocol for missions, geofences and rally points, as a state machine.

Upload (the client drives), for each mission type (0 MISSION, 1 FENCE, 2 RALLY)::

    client MISSION_COUNT(n, type)      -> plant MISSION_REQUEST_INT(0, type)
    client MISSION_ITEM_INT(0, type)   -> plant MISSION_REQUEST_INT(1, type) ... (n-1)
    client MISSION_ITEM_INT(n-1, type) -> plant MISSION_ACK(result, type)   (committed if ACCEPTED)

Download: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT(i) -> MISSION_ITEM_INT(i)
(MISSION_REQUEST(i) -> MISSION_ITEM(i), the float form), client MISSION_ACK. Clear:
MISSION_CLEAR_ALL (type 255 clears all three) -> MISSION_ACK. A request that is not answered
within ``retry_s`` is repeated up to ``retries`` times, then the upload is cancelled (the stored
items are untouched). An item out of order is ignored and counted; the item wanted is asked for
again at most once per sequence number (a flood of wrong items never becomes a flood of
requests), after that only by the retry timer.

Every item is checked before anything is committed (:func:`check_item`: the command is one the
plant can fly or skip, the frame is one PX4 reads for it, every used field is finite and in
range, no field is infinite, altitudes are above home); the whole upload is checked again
(:func:`check_plan`: DO_JUMP targets, fence polygons). One bad item rejects the whole upload
with the MAV_MISSION_RESULT that names the problem and a STATUSTEXT, as PX4 does. Time is passed
in (``now_s``, a monotonic wall clock: protocol timeouts are about the network, not the
simulation).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, replace

from sitl_plant.link.mav import mavlink
from sitl_plant.navigator import ALT_ABOVE_HOME_MAX_M

__all__ = ["WireItem", "MissionProtocol", "check_item", "check_plan", "FLOWN_COMMANDS",
           "SKIPPED_COMMANDS", "GLOBAL_FRAMES", "MISSION_TYPES", "ALT_ABOVE_HOME_MAX_M"]

M = mavlink
INT32_MAX = 0x7FFFFFFF
MISSION, FENCE, RALLY = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE,
                         M.MAV_MISSION_TYPE_RALLY)
MISSION_TYPES = (MISSION, FENCE, RALLY)
_TYPE_NAME = {MISSION: "mission", FENCE: "geofence", RALLY: "rally points"}

#: Mission item commands the plant's autopilot flies or acts on.
FLOWN_COMMANDS = {
    M.MAV_CMD_NAV_WAYPOINT: "waypoint",
    M.MAV_CMD_NAV_LOITER_UNLIM: "loiter",
    M.MAV_CMD_NAV_LOITER_TIME: "loiter_time",
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: "rtl",
    M.MAV_CMD_NAV_LAND: "land",
    M.MAV_CMD_NAV_TAKEOFF: "takeoff",
    M.MAV_CMD_NAV_DELAY: "delay",
    M.MAV_CMD_DO_JUMP: "jump",
    M.MAV_CMD_DO_CHANGE_SPEED: "speed",
    M.MAV_CMD_DO_SET_HOME: "set_home",
    M.MAV_CMD_DO_LAND_START: "land_start",
    M.MAV_CMD_DO_SET_ROI_LOCATION: "roi",
    M.MAV_CMD_DO_SET_ROI: "roi",
    M.MAV_CMD_DO_SET_ROI_NONE: "roi_none",
}
#: Payload items the vehicle has nothing to do with (no gimbal, camera, servo, gripper,
#: winch): accepted, ACKed, logged when reached and skipped, as PX4 does without the device.
SKIPPED_COMMANDS = {
    M.MAV_CMD_DO_SET_SERVO: "servo",
    M.MAV_CMD_DO_SET_RELAY: "relay",
    M.MAV_CMD_DO_REPEAT_SERVO: "servo",
    M.MAV_CMD_DO_REPEAT_RELAY: "relay",
    M.MAV_CMD_DO_DIGICAM_CONFIGURE: "camera",
    M.MAV_CMD_DO_DIGICAM_CONTROL: "camera",
    M.MAV_CMD_DO_MOUNT_CONFIGURE: "gimbal",
    M.MAV_CMD_DO_MOUNT_CONTROL: "gimbal",
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST: "camera",
    M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL: "camera",
    M.MAV_CMD_DO_GRIPPER: "gripper",
    M.MAV_CMD_DO_WINCH: "winch",
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: "gimbal",
    M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE: "gimbal",
    M.MAV_CMD_IMAGE_START_CAPTURE: "camera",
    M.MAV_CMD_IMAGE_STOP_CAPTURE: "camera",
    M.MAV_CMD_VIDEO_START_CAPTURE: "camera",
    M.MAV_CMD_VIDEO_STOP_CAPTURE: "camera",
    M.MAV_CMD_SET_CAMERA_MODE: "camera",
    M.MAV_CMD_SET_CAMERA_ZOOM: "camera",
    M.MAV_CMD_SET_CAMERA_FOCUS: "camera",
    M.MAV_CMD_DO_TRIGGER_CONTROL: "camera",
}
FENCE_COMMANDS = {
    M.MAV_CMD_NAV_FENCE_RETURN_POINT: "return_point",
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: "polygon_inclusion",
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: "polygon_exclusion",
    M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: "circle_inclusion",
    M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: "circle_exclusion",
}
RALLY_COMMANDS = {M.MAV_CMD_NAV_RALLY_POINT: "rally"}

#: Frames with a latitude/longitude: z is AMSL, above home, or above the (flat) terrain.
GLOBAL_FRAMES = {
    M.MAV_FRAME_GLOBAL: "amsl",
    M.MAV_FRAME_GLOBAL_INT: "amsl",
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT: "relative",
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "relative",
    M.MAV_FRAME_GLOBAL_TERRAIN_ALT: "terrain",
    M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: "terrain",
}
_FLOAT_TO_INT_FRAME = {M.MAV_FRAME_GLOBAL: M.MAV_FRAME_GLOBAL_INT,
                       M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                       M.MAV_FRAME_GLOBAL_TERRAIN_ALT: M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
_INT_TO_FLOAT_FRAME = {v: k for k, v in _FLOAT_TO_INT_FRAME.items()}
#: Nav items that go to a position (lat/lon/alt); takeoff and land may leave lat/lon unset.
_NEEDS_LATLON = {M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME}
_POSITIONAL = _NEEDS_LATLON | {M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND}
#: Items without a position that may use MAV_FRAME_MISSION (2) or any global frame.
_ANY_FRAME = {M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_DO_JUMP,
              M.MAV_CMD_DO_CHANGE_SPEED,
              M.MAV_CMD_DO_SET_ROI_NONE} | set(SKIPPED_COMMANDS)
_INVALID_PARAM = {1: M.MAV_MISSION_INVALID_PARAM1, 2: M.MAV_MISSION_INVALID_PARAM2,
                  3: M.MAV_MISSION_INVALID_PARAM3, 4: M.MAV_MISSION_INVALID_PARAM4,
                  5: M.MAV_MISSION_INVALID_PARAM5_X, 6: M.MAV_MISSION_INVALID_PARAM6_Y,
                  7: M.MAV_MISSION_INVALID_PARAM7}


@dataclass(frozen=True, slots=True)
class WireItem:
    """One item as MISSION_ITEM_INT carries it (x/y are degE7 in global frames)."""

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
    mission_type: int = MISSION

    @classmethod
    def from_msg(cls, msg) -> WireItem:
        """The int form of MISSION_ITEM_INT or MISSION_ITEM (float lat/lon, MAVProxy).

        A float latitude/longitude that is not finite or does not fit in degE7 becomes
        ``INT32_MAX`` ("not set"), which :func:`check_item` then refuses where a position is
        needed; nothing here raises.
        """
        mtype = int(getattr(msg, "mission_type", MISSION))
        if msg.get_type() == "MISSION_ITEM":
            frame = int(msg.frame)
            if frame in _FLOAT_TO_INT_FRAME:
                frame = _FLOAT_TO_INT_FRAME[frame]
                x, y = _deg_e7(msg.x), _deg_e7(msg.y)
            else:  # params 5/6 of a frame without coordinates, as ints
                x, y = _int32(msg.x), _int32(msg.y)
        else:
            frame, x, y = int(msg.frame), int(msg.x), int(msg.y)
        return cls(int(msg.seq), frame, int(msg.command), int(msg.current),
                   int(msg.autocontinue), float(msg.param1), float(msg.param2),
                   float(msg.param3), float(msg.param4), x, y, float(msg.z), mtype)

    def to_msg(self, target_system: int, target_component: int):
        return M.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x,
            self.y, self.z, self.mission_type,
        )

    def to_float_msg(self, target_system: int, target_component: int):
        """MISSION_ITEM (float lat/lon) for a client that asked with MISSION_REQUEST."""
        glob = self.frame in GLOBAL_FRAMES
        frame = _INT_TO_FLOAT_FRAME.get(self.frame, self.frame)
        x = self.x * 1e-7 if glob else float(self.x)
        y = self.y * 1e-7 if glob else float(self.y)
        return M.MAVLink_mission_item_message(
            target_system, target_component, self.seq, frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, x, y, self.z,
            self.mission_type)

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    @property
    def has_latlon(self) -> bool:
        """A position is given (PX4 reads x = y = 0 as "here" for take-off and land)."""
        return (self.x, self.y) != (0, 0) and INT32_MAX not in (self.x, self.y)


def _deg_e7(v: float) -> int:
    if not math.isfinite(v) or abs(v) > 214.0:
        return INT32_MAX
    return int(round(v * 1e7))


def _int32(v: float) -> int:
    if not math.isfinite(v):
        return 0
    return int(max(-2**31, min(2**31 - 1, round(v))))


def _bad(it: WireItem, param: int, why: str) -> tuple[int, str]:
    return _INVALID_PARAM[param], f"item {it.seq}: {why}"


def height_above_home(it: WireItem, home_alt_m: float, ground_alt_m: float) -> float:
    """The item's z as metres above home (ground_alt_m: the flat terrain's altitude AMSL)."""
    kind = GLOBAL_FRAMES.get(it.frame)
    if kind == "amsl":
        return it.z - home_alt_m
    if kind == "terrain":
        return it.z + ground_alt_m - home_alt_m
    return it.z


def check_item(it: WireItem, home_alt_m: float | None = None,
               ground_alt_m: float | None = None) -> tuple[int, str]:
    """(MAV_MISSION_RESULT, reason) for one item; ACCEPTED with '' if the plant can take it.

    ``home_alt_m``/``ground_alt_m`` (AMSL) enable the altitude checks: a position item's
    height above home must lie in [0, ``ALT_ABOVE_HOME_MAX_M``].
    """
    params = (it.param1, it.param2, it.param3, it.param4)
    for i, p in enumerate(params, start=1):
        if math.isinf(p):
            return _bad(it, i, f"param{i} is infinite")
    if math.isinf(it.z):
        return _bad(it, 7, "z is infinite")
    if it.mission_type == FENCE:
        return _check_fence_item(it, params)
    if it.mission_type == RALLY:
        if it.command not in RALLY_COMMANDS:
            return M.MAV_MISSION_UNSUPPORTED, f"rally item {it.seq}: command {it.command} is not " \
                                              "NAV_RALLY_POINT (5100)"
        return _check_position(it, home_alt_m, ground_alt_m, need_latlon=True)
    if it.mission_type != MISSION:
        return M.MAV_MISSION_UNSUPPORTED, f"mission type {it.mission_type} unknown"
    c = it.command
    if c not in FLOWN_COMMANDS and c not in SKIPPED_COMMANDS:
        return M.MAV_MISSION_UNSUPPORTED, f"item {it.seq}: command {c} unsupported"
    if c in _ANY_FRAME:
        if it.frame != M.MAV_FRAME_MISSION and it.frame not in GLOBAL_FRAMES:
            return M.MAV_MISSION_UNSUPPORTED_FRAME, f"item {it.seq}: frame {it.frame} unsupported"
    elif c in _POSITIONAL or c == M.MAV_CMD_DO_SET_ROI_LOCATION:
        if c == M.MAV_CMD_NAV_LAND and it.frame == M.MAV_FRAME_MISSION:
            pass  # land here (QGC/MAVSDK "land" items without a position)
        elif it.frame not in GLOBAL_FRAMES:
            return M.MAV_MISSION_UNSUPPORTED_FRAME, f"item {it.seq}: frame {it.frame} unsupported"
        else:
            need = c in _NEEDS_LATLON or c == M.MAV_CMD_DO_SET_ROI_LOCATION
            ok = _check_position(it, home_alt_m, ground_alt_m, need_latlon=need,
                                 alt_optional=c == M.MAV_CMD_NAV_LAND)
            if ok[0] != M.MAV_MISSION_ACCEPTED:
                return ok
    elif c in (M.MAV_CMD_DO_SET_HOME, M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_SET_ROI):
        if it.frame != M.MAV_FRAME_MISSION and it.frame not in GLOBAL_FRAMES:
            return M.MAV_MISSION_UNSUPPORTED_FRAME, f"item {it.seq}: frame {it.frame} unsupported"
        uses_pos = ((c == M.MAV_CMD_DO_SET_HOME and not _is(it.param1, 1.0))
                    or (c == M.MAV_CMD_DO_SET_ROI and _is(it.param1, M.MAV_ROI_LOCATION)))
        if uses_pos:
            if it.frame not in GLOBAL_FRAMES:
                return M.MAV_MISSION_UNSUPPORTED_FRAME, \
                    f"item {it.seq}: a position needs a global frame, not {it.frame}"
            ok = _check_position(it, home_alt_m, ground_alt_m, need_latlon=True,
                                 below_home_ok=c == M.MAV_CMD_DO_SET_HOME)
            if ok[0] != M.MAV_MISSION_ACCEPTED:
                return ok
        if c == M.MAV_CMD_DO_SET_ROI and not (math.isnan(it.param1) or _is(it.param1, 0)
                                              or _is(it.param1, M.MAV_ROI_LOCATION)):
            return _bad(it, 1, "ROI mode must be 0 (none) or 3 (location)")
    # per-command parameters
    if c == M.MAV_CMD_NAV_WAYPOINT:
        if _neg(it.param1):
            return _bad(it, 1, "hold time < 0")
        if _neg(it.param2):
            return _bad(it, 2, "acceptance radius < 0")
    elif c == M.MAV_CMD_NAV_LOITER_TIME:
        if not (math.isfinite(it.param1) and it.param1 >= 0):
            return _bad(it, 1, "loiter time must be >= 0")
    elif c == M.MAV_CMD_NAV_DELAY:
        # param1 delay in seconds; -1 (wait until a time of day, params 2-4) is not supported
        if not (math.isfinite(it.param1) and 0 <= it.param1 <= 86_400):
            return _bad(it, 1, "delay must be in [0, 86400] s (time-of-day delays unsupported)")
    elif c == M.MAV_CMD_DO_CHANGE_SPEED:
        # param2 speed (m/s), -1 no change, -2 back to the default
        if not math.isfinite(it.param2) or (it.param2 < 0 and it.param2 not in (-1.0, -2.0)):
            return _bad(it, 2, "speed must be >= 0, -1 (no change) or -2 (default)")
    elif c == M.MAV_CMD_DO_JUMP:
        if not (math.isfinite(it.param1) and it.param1 >= 0 and it.param1 == int(it.param1)):
            return _bad(it, 1, "jump target must be an item number")
        if not (math.isfinite(it.param2) and -1 <= it.param2 <= 1e6):
            return _bad(it, 2, "repeat count must be in [-1, 1e6]")
    return M.MAV_MISSION_ACCEPTED, ""


def _is(v: float, target: float) -> bool:
    return math.isfinite(v) and round(v) == target


def _neg(v: float) -> bool:
    return math.isfinite(v) and v < 0


def _check_position(it: WireItem, home_alt_m, ground_alt_m, *, need_latlon: bool,
                    alt_optional: bool = False, below_home_ok: bool = False) -> tuple[int, str]:
    if it.frame not in GLOBAL_FRAMES:
        return M.MAV_MISSION_UNSUPPORTED_FRAME, f"item {it.seq}: frame {it.frame} unsupported"
    if need_latlon or it.has_latlon:
        if not -900_000_000 <= it.x <= 900_000_000:
            return _bad(it, 5, "latitude out of range")
        if not -1_800_000_000 <= it.y <= 1_800_000_000:
            return _bad(it, 6, "longitude out of range")
    if alt_optional and math.isnan(it.z):
        return M.MAV_MISSION_ACCEPTED, ""
    if not math.isfinite(it.z):
        return _bad(it, 7, "altitude not finite")
    if home_alt_m is not None:
        h = height_above_home(it, home_alt_m, ground_alt_m if ground_alt_m is not None
                              else home_alt_m)
        if h < 0 and not below_home_ok and not alt_optional:
            return _bad(it, 7, f"altitude {h:.1f} m below home")
        if abs(h) > ALT_ABOVE_HOME_MAX_M:
            return _bad(it, 7, f"altitude {h:.3g} m above home outside "
                               f"[0, {ALT_ABOVE_HOME_MAX_M:g}] m")
    return M.MAV_MISSION_ACCEPTED, ""


def _check_fence_item(it: WireItem, params) -> tuple[int, str]:
    if it.command not in FENCE_COMMANDS:
        return M.MAV_MISSION_UNSUPPORTED, f"fence item {it.seq}: command {it.command} unsupported"
    if it.frame not in GLOBAL_FRAMES:
        return M.MAV_MISSION_UNSUPPORTED_FRAME, f"fence item {it.seq}: frame {it.frame} " \
                                                "unsupported"
    if not -900_000_000 <= it.x <= 900_000_000:
        return _bad(it, 5, "latitude out of range")
    if not -1_800_000_000 <= it.y <= 1_800_000_000:
        return _bad(it, 6, "longitude out of range")
    c = it.command
    if c in (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
             M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
        n = it.param1
        if not (math.isfinite(n) and n == int(n) and 3 <= n <= 500):
            return _bad(it, 1, "polygon vertex count must be an integer in [3, 500]")
    elif c in (M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION):
        r = it.param1
        # radius 0 is accepted, as PX4 does: MAVSDK's geofence example sends an empty
        # inclusion circle (0, 0, r = 0) next to its polygon; it contains nothing
        if not (math.isfinite(r) and 0 <= r <= 100_000):
            return _bad(it, 1, "circle radius must be in [0, 100000] m")
    return M.MAV_MISSION_ACCEPTED, ""


def check_plan(items: list[WireItem], mission_type: int) -> tuple[int, str]:
    """Checks of the whole upload: DO_JUMP targets exist, fence polygons are complete."""
    n = len(items)
    if mission_type == MISSION:
        for it in items:
            if it.command == M.MAV_CMD_DO_JUMP:
                tgt = int(it.param1)
                if not 0 <= tgt < n or tgt == it.seq:
                    return _bad(it, 1, f"jump target {tgt} is not another item of the mission")
    elif mission_type == FENCE:
        i = 0
        while i < n:
            it = items[i]
            if it.command in (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                              M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
                k = int(it.param1)
                group = items[i:i + k]
                if len(group) < k or any(g.command != it.command or int(g.param1) != k
                                         for g in group):
                    return _bad(it, 1, f"polygon of {k} vertices starting at item {i} is "
                                       "incomplete")
                i += k
            else:
                i += 1
    return M.MAV_MISSION_ACCEPTED, ""


@dataclass
class _Upload:
    link: object
    partner: tuple[int, int]
    mtype: int
    count: int
    items: list
    next_seq: int
    last_request_s: float
    tries: int
    rerequested: int = -1  # the seq last asked for again after an out-of-order item


class MissionProtocol:
    """Serve the mission protocol (missions, fence, rally) for one vehicle on any links.

    ``commit(mission_type, items)`` hands a fully checked upload to the autopilot and
    returns (MAV_MISSION_RESULT, reason); ``send(link, msg)`` queues a message on one link;
    ``statustext(severity, text, link)`` tells the user why something was refused;
    ``altitudes()`` returns (home AMSL, ground AMSL) for the altitude checks.
    """

    def __init__(
        self,
        commit: Callable[[int, list[WireItem]], tuple[int, str]],
        send: Callable[[object, object], None],
        statustext: Callable[[int, str, object], None],
        *,
        altitudes: Callable[[], tuple[float, float]] | None = None,
        max_items: int = 500,
        retry_s: float = 0.25,
        retries: int = 5,
    ):
        self.commit = commit
        self.send = send
        self.statustext = statustext
        self.altitudes = altitudes
        self.max_items = int(max_items)
        self.retry_s = float(retry_s)
        self.retries = int(retries)
        self.stores: dict[int, list[WireItem]] = {t: [] for t in MISSION_TYPES}
        self._upload: _Upload | None = None
        self.counters: Counter = Counter()

    @property
    def items(self) -> list[WireItem]:
        """The stored mission (type MISSION)."""
        return self.stores[MISSION]

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    def handle(self, msg, link, now_s: float) -> None:
        t = msg.get_type()
        mtype = int(getattr(msg, "mission_type", MISSION))
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        known = mtype in MISSION_TYPES or (t == "MISSION_CLEAR_ALL"
                                           and mtype == M.MAV_MISSION_TYPE_ALL)
        if not known and t != "MISSION_ACK":
            self.counters["bad_mission_type"] += 1
            self._ack(link, src, M.MAV_MISSION_UNSUPPORTED, mtype & 0xFF)
            return
        if t == "MISSION_COUNT":
            self._start_upload(msg, link, src, mtype, now_s)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(msg, link, src, mtype, now_s)
        elif t == "MISSION_REQUEST_LIST":
            self.send(link, M.MAVLink_mission_count_message(
                src[0], src[1], len(self.stores[mtype]), mtype))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)
            store = self.stores[mtype]
            if 0 <= seq < len(store):
                it = store[seq]
                self.send(link, it.to_msg(*src) if t == "MISSION_REQUEST_INT"
                          else it.to_float_msg(*src))
            else:
                self.counters["bad_request_seq"] += 1
                self._ack(link, src, M.MAV_MISSION_INVALID_SEQUENCE, mtype)
        elif t == "MISSION_CLEAR_ALL":
            self._clear(link, src, mtype)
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
            self._ack(up.link, up.partner, M.MAV_MISSION_OPERATION_CANCELLED, up.mtype)
            self.statustext(M.MAV_SEVERITY_WARNING, f"{_TYPE_NAME[up.mtype]} upload timed out",
                            up.link)
            return
        up.tries += 1
        up.last_request_s = now_s
        self._request(up)

    # ------------------------------------------------------------------ internals
    def _clear(self, link, src, mtype: int) -> None:
        if self._upload is not None and (mtype == M.MAV_MISSION_TYPE_ALL
                                         or self._upload.mtype == mtype):
            self._upload = None
        types = MISSION_TYPES if mtype == M.MAV_MISSION_TYPE_ALL else (mtype,)
        result, reason = M.MAV_MISSION_ACCEPTED, ""
        for t in types:
            r, why = self.commit(t, [])
            if r == M.MAV_MISSION_ACCEPTED:
                self.stores[t] = []
            else:
                result, reason = r, why
        if result != M.MAV_MISSION_ACCEPTED and reason:
            self.statustext(M.MAV_SEVERITY_WARNING, f"clear refused: {reason}", link)
        self._ack(link, src, result, mtype)

    def _start_upload(self, msg, link, src, mtype: int, now_s: float) -> None:
        n = int(msg.count)
        if self._upload is not None and self._upload.partner != src:
            self.counters["upload_busy"] += 1
            self._ack(link, src, M.MAV_MISSION_DENIED, mtype)
            self.statustext(M.MAV_SEVERITY_WARNING, "mission upload busy with another client", link)
            return
        if n > self.max_items:
            self.counters["upload_too_long"] += 1
            self._ack(link, src, M.MAV_MISSION_NO_SPACE, mtype)
            self.statustext(M.MAV_SEVERITY_WARNING,
                            f"{_TYPE_NAME[mtype]} of {n} items: max {self.max_items}", link)
            return
        if n == 0:
            self._upload = None
            result, reason = self.commit(mtype, [])
            if result == M.MAV_MISSION_ACCEPTED:
                self.stores[mtype] = []
            self._ack(link, src, result, mtype)
            return
        self._upload = _Upload(link, src, mtype, n, [None] * n, 0, now_s, 0)
        self.counters["uploads_started"] += 1
        self._request(self._upload)

    def _request(self, up: _Upload) -> None:
        self.send(up.link, M.MAVLink_mission_request_int_message(
            up.partner[0], up.partner[1], up.next_seq, up.mtype))

    def _item(self, msg, link, src, mtype: int, now_s: float) -> None:
        up = self._upload
        if up is None or up.partner != src:
            self.counters["unexpected_item"] += 1
            return
        if mtype != up.mtype:
            self.counters["wrong_type_item"] += 1
            self._ack(link, src, M.MAV_MISSION_UNSUPPORTED, mtype)
            self._upload = None
            return
        seq = int(msg.seq)
        if seq != up.next_seq:
            # a duplicate or out-of-order item: ignored; the wanted item is asked for again
            # once, then only by the retry timer (never one request per stray item)
            self.counters["out_of_order_item"] += 1
            if seq > up.next_seq and up.rerequested != up.next_seq:
                up.rerequested = up.next_seq
                up.last_request_s = now_s
                self._request(up)
            return
        up.items[seq] = WireItem.from_msg(msg)
        up.next_seq += 1
        up.tries = 0
        up.last_request_s = now_s
        if up.next_seq < up.count:
            self._request(up)
            return
        self._upload = None
        items = [replace(it, seq=i) for i, it in enumerate(up.items)]
        alts = self.altitudes() if self.altitudes is not None else (None, None)
        for it in items:
            result, reason = check_item(it, *alts)
            if result != M.MAV_MISSION_ACCEPTED:
                self._reject(link, src, up.mtype, result, reason)
                return
        result, reason = check_plan(items, up.mtype)
        if result != M.MAV_MISSION_ACCEPTED:
            self._reject(link, src, up.mtype, result, reason)
            return
        result, reason = self.commit(up.mtype, items)
        if result == M.MAV_MISSION_ACCEPTED:
            self.stores[up.mtype] = items
            self.counters["uploads_accepted"] += 1
            self._ack(link, src, result, up.mtype)
        else:
            self._reject(link, src, up.mtype, result, reason)

    def _reject(self, link, src, mtype: int, result: int, reason: str) -> None:
        self.counters["upload_rejected"] += 1
        if reason:
            self.statustext(M.MAV_SEVERITY_WARNING, f"{_TYPE_NAME[mtype]} rejected: {reason}",
                            link)
        self._ack(link, src, result, mtype)

    def _ack(self, link, partner, result: int, mtype: int = MISSION) -> None:
        self.send(link, M.MAVLink_mission_ack_message(partner[0], partner[1], result, mtype))
