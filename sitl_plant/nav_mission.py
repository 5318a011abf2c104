"""AUTO_MISSION for the plant autopilot's navigator (PX4's navigator ``Mission``).

The uploaded mission is checked whole (:meth:`MissionRunner.set_mission`) and flown item by
item (:meth:`MissionRunner.step`): NAV_* items through the navigator's trajectories, DO_*
items acted on when reached (jumps, speed, home, ROI), payload items skipped. The mission's
position frames are read here; the MAVLink mission protocol is the link layer's
(:mod:`sitl_plant.link.mission`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from hexcore.px4 import MODE

from .autopilot_state import (
    MAV_CMD,
    MAV_RESULT,
    MAX_RANGE_M,
    NAN,
    SEV_INFO,
    AutopilotState,
    CommandResult,
    ok,
)
from .trajectory import Hold

if TYPE_CHECKING:
    from .navigator import Navigator

__all__ = ["MissionRunner", "MissionItem"]

_NAV_FLOWN = (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_LOITER_UNLIM, MAV_CMD.NAV_LOITER_TIME,
              MAV_CMD.NAV_RETURN_TO_LAUNCH, MAV_CMD.NAV_LAND, MAV_CMD.NAV_TAKEOFF)
#: Mission commands below this are positional NAV_* items (NAV_ROI, 80, and above: DO_*,
#: CONDITION_*, NAV_DELAY, which carry no position to fly to).
_NAV_POSITIONAL_END = 80

# MAVLink frames accepted in mission items
FRAME_GLOBAL = mavlink.MAV_FRAME_GLOBAL  # alt AMSL
FRAME_LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED
FRAME_MISSION = mavlink.MAV_FRAME_MISSION
FRAME_GLOBAL_RELATIVE_ALT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
FRAME_GLOBAL_INT = mavlink.MAV_FRAME_GLOBAL_INT
FRAME_GLOBAL_RELATIVE_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
FRAME_GLOBAL_TERRAIN_ALT = mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT
FRAME_GLOBAL_TERRAIN_ALT_INT = mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
_GLOBAL_FRAMES = (FRAME_GLOBAL, FRAME_GLOBAL_INT)
_REL_FRAMES = (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT)
_TERRAIN_FRAMES = (FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT)
_POSITION_FRAMES = _GLOBAL_FRAMES + _REL_FRAMES + _TERRAIN_FRAMES


@dataclass
class MissionItem:
    """One mission item as MISSION_ITEM_INT carries it, with x/y already in degrees.

    For global frames ``x``/``y`` are latitude/longitude in degrees (the link layer divides
    the INT fields by 1e7) and ``z`` is metres AMSL (frame 0/5), above home (3/6) or above
    the terrain (10/11: the plant's ground is flat at the origin's altitude); for
    MAV_FRAME_LOCAL_NED (1) they are north/east/down metres from the origin; MAV_FRAME_MISSION
    (2) items carry no position. Payload items (camera, gimbal, servo, ...) are kept and
    skipped when reached.
    """

    seq: int
    command: int
    frame: int = FRAME_GLOBAL_RELATIVE_ALT_INT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = NAN
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    autocontinue: bool = True
    current: bool = False


class MissionRunner:
    """The mission, where in it the vehicle is, and how the current item is being flown."""

    def __init__(self, state: AutopilotState, navigator: Navigator):
        self.s = state
        self.nav = navigator
        self.mission: list[MissionItem] = []
        self.mission_current = 0
        self.mission_finished = False
        self._mission_reached: list[int] = []
        self._mission_phase = None
        self.speed_m_s = None  # DO_CHANGE_SPEED within the mission, None: cruise
        self._hold_until = None
        self._jumps_done: dict[int, int] = {}

    def pop_mission_reached(self) -> list[int]:
        out, self._mission_reached = self._mission_reached, []
        return out

    def set_mission(self, items) -> CommandResult:
        """Replace the mission (checked whole; the link layer checked each field first)."""
        s = self.s
        items = list(items)
        n = len(items)
        for i, it in enumerate(items):
            if not isinstance(it, MissionItem):
                return s.denied(f"mission item {i} is not a MissionItem")
            if it.seq != i:
                return s.denied(f"mission item {i} has seq {it.seq}")
            c = it.command
            if c < _NAV_POSITIONAL_END and c not in _NAV_FLOWN:
                return s.denied(f"mission item {i}: command {c} unsupported", MAV_RESULT.UNSUPPORTED)
            vals = (it.param1, it.param2, it.param3, it.x, it.y, it.z)
            if any(not math.isfinite(float(v)) for v in vals) or math.isinf(float(it.param4)):
                return s.denied(f"mission item {i}: non-finite value")
            positional = c in (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_LOITER_UNLIM,
                               MAV_CMD.NAV_LOITER_TIME, MAV_CMD.NAV_TAKEOFF, MAV_CMD.NAV_LAND,
                               MAV_CMD.DO_SET_ROI_LOCATION)
            if positional and it.frame not in (*_POSITION_FRAMES, FRAME_LOCAL_NED):
                if not (c == MAV_CMD.NAV_LAND and it.frame == FRAME_MISSION):
                    return s.denied(f"mission item {i}: frame {it.frame} unsupported",
                                    MAV_RESULT.UNSUPPORTED)
            if positional and it.frame in _POSITION_FRAMES:
                if not (-90 <= it.x <= 90 and -180 <= it.y <= 180):
                    return s.denied(f"mission item {i}: latitude/longitude out of range")
                if (it.x, it.y) != (0.0, 0.0):
                    ned = s.proj.to_ned(it.x, it.y, s.proj.alt0_m)
                    if not math.hypot(float(ned[0]), float(ned[1])) <= MAX_RANGE_M:
                        return s.denied(f"mission item {i}: more than "
                                        f"{MAX_RANGE_M / 1000:g} km from home")
            if c == MAV_CMD.DO_JUMP and not 0 <= int(it.param1) < n:
                return s.denied(f"mission item {i}: jump target {it.param1:g} does not exist")
        self.mission = items
        self.mission_current = 0
        self.mission_finished = False
        self._mission_phase = None
        self._jumps_done = {}
        if s.mode == MODE.AUTO_MISSION and s.armed and not s.landed:
            s.traj = self.nav.brake()
        return ok()

    def land_start(self) -> CommandResult:
        """DO_LAND_START: fly the mission's landing sequence (from its DO_LAND_START item)."""
        s = self.s
        idx = next((i for i, it in enumerate(self.mission)
                    if it.command == MAV_CMD.DO_LAND_START), None)
        if idx is None:
            return s.denied("no DO_LAND_START item in the mission", MAV_RESULT.FAILED)
        if not s.armed or s.landed:
            return s.denied("not flying")
        self.set_mission_current(idx)
        return self.start_mission()

    def pause_continue(self, resume: bool) -> CommandResult:
        """DO_PAUSE_CONTINUE: 0 holds where it is, 1 continues the mission."""
        s = self.s
        if resume:
            if not self.mission:
                return s.denied("no mission to continue")
            return self.start_mission()
        if not s.armed or s.landed:
            return s.denied("not flying")
        return self.nav.hold()

    def set_mission_current(self, seq: int) -> CommandResult:
        if not 0 <= int(seq) < max(len(self.mission), 1):
            return self.s.denied(f"mission item {seq} does not exist")
        self.mission_current = int(seq)
        self.mission_finished = False
        self._mission_phase = None
        return ok()

    def start_mission(self) -> CommandResult:
        s = self.s
        if not self.mission:
            return s.denied("no mission uploaded")
        if not s.armed:
            return s.denied("not armed")
        if self.mission_finished:
            self.mission_current = 0
            self.mission_finished = False
        self._mission_phase = None
        self.speed_m_s = None
        s.landing = False
        s.set_mode(MODE.AUTO_MISSION)
        return ok()

    def _item_target(self, it: MissionItem, default_pos):
        """Target position (NED from the origin) of a nav item."""
        if it.frame == FRAME_LOCAL_NED:
            return (it.x, it.y, it.z)
        if it.frame not in _POSITION_FRAMES:  # MAV_FRAME_MISSION: here, at this height
            return tuple(default_pos)
        if it.frame in _GLOBAL_FRAMES:
            alt = it.z
        elif it.frame in _TERRAIN_FRAMES:
            alt = self.nav.ground_alt_m + it.z
        else:
            alt = self.nav.home_geo[2] + it.z
        ned = self.s.proj.to_ned(it.x, it.y, alt)
        if it.x == 0.0 and it.y == 0.0:  # no position: stay where we are horizontally
            return (default_pos[0], default_pos[1], float(ned[2]))
        return (float(ned[0]), float(ned[1]), float(ned[2]))

    def step(self) -> None:
        s, p = self.s, self.s.p
        if self.mission_finished:
            return
        if self.mission_current >= len(self.mission):
            self._finish_mission()
            return
        it = self.mission[self.mission_current]
        cur = self.nav.cur_pos()
        if self._mission_phase is None:
            # start the current item
            if s.landed and it.command not in (MAV_CMD.NAV_TAKEOFF,) and it.command < _NAV_POSITIONAL_END:
                # PX4 takes off before flying a mission from the ground
                tgt = self._item_target(it, cur)
                alt = max(self.nav.home_ned[2] - tgt[2], p("MIS_TAKEOFF_ALT"))
                self.nav.start_takeoff(alt)
                self._mission_phase = "pre_takeoff"
                return
            self._begin_item(it, cur)
            return
        ph = self._mission_phase
        if ph == "pre_takeoff":
            if s.traj.done(s.t) and self._near(s.traj.end, 1.0):
                self._begin_item(it, s.traj.end)
            return
        if ph == "fly":
            if s.traj.done(s.t) and self._near(s.traj.end, self._acc_rad(it)):
                hold = it.param1 if it.command in (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_LOITER_TIME) else 0.0
                if it.command == MAV_CMD.NAV_LOITER_UNLIM:
                    self._mission_phase = "loiter_unlim"
                    self._reached()
                    return
                self._hold_until = s.t + max(hold, 0.0)
                self._mission_phase = "hold"
            return
        if ph == "hold":
            if s.t >= self._hold_until:
                self._reached()
                self._next_item()
            return
        if ph == "land_approach":
            if s.traj.done(s.t):
                s.traj = self.nav.descent(kind="land")
                s.landing = True
                self._mission_phase = "land"
            return
        if ph in ("land", "rtl"):
            if ph == "rtl":
                self.nav.rtl_step()
            if s.landed:
                self._reached()
                self._next_item()
            return

    def _begin_item(self, it: MissionItem, cur) -> None:
        c = it.command
        if c >= _NAV_POSITIONAL_END:
            self._act_on_item(it, cur)
            return
        s, p = self.s, self.s.p
        yaw = it.param4 if (it.param4 == it.param4 and c in (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_TAKEOFF)) else NAN
        if yaw == yaw:
            yaw = math.radians(yaw)
        if c == MAV_CMD.NAV_TAKEOFF:
            tgt = self._item_target(it, cur)
            tgt = (cur[0], cur[1], tgt[2])
            if s.landed:
                self.nav.start_takeoff(self.nav.home_ned[2] - tgt[2])
            else:
                s.traj = self.nav.segment(cur, tgt, yaw, kind="mission")
            self._mission_phase = "fly"
        elif c in (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_LOITER_TIME, MAV_CMD.NAV_LOITER_UNLIM):
            tgt = self._item_target(it, cur)
            s.traj = self.nav.segment(cur, tgt, yaw, kind="mission", speed=self.speed_m_s)
            self._mission_phase = "fly"
        elif c == MAV_CMD.NAV_LAND:
            if it.frame in _POSITION_FRAMES and (it.x, it.y) != (0.0, 0.0):
                tgt = self._item_target(it, cur)
                if math.hypot(tgt[0] - cur[0], tgt[1] - cur[1]) > p("NAV_ACC_RAD"):
                    # fly to the landing point at the current height, then land
                    s.traj = self.nav.segment(cur, (tgt[0], tgt[1], cur[2]), kind="mission",
                                           speed=self.speed_m_s)
                    self._mission_phase = "land_approach"
                    return
            s.traj = self.nav.descent(kind="land")
            s.landing = True
            self._mission_phase = "land"
        elif c == MAV_CMD.NAV_RETURN_TO_LAUNCH:
            self.nav.start_rtl()
            self._mission_phase = "rtl"

    def _act_on_item(self, it: MissionItem, cur) -> None:
        """DO_* / CONDITION_* items (and NAV_DELAY, which has no position)."""
        s, p = self.s, self.s.p
        c = it.command
        if c == MAV_CMD.NAV_DELAY:
            # hold where the last item left the vehicle for param1 seconds (PX4)
            if s.traj is None or not s.traj.done(s.t):
                s.traj = self.nav.brake()
            self._hold_until = s.t + max(it.param1, 0.0)
            self._mission_phase = "hold"
            return
        if c == MAV_CMD.DO_JUMP:
            self._reached()
            tgt, repeat = int(it.param1), int(it.param2)
            done = self._jumps_done.get(it.seq, 0)
            if repeat < 0 or done < repeat:
                self._jumps_done[it.seq] = done + 1
                self.mission_current = tgt
                self._mission_phase = None
            else:
                self._next_item()
            return
        if c == MAV_CMD.DO_CHANGE_SPEED:
            if it.param2 > 0:
                self.speed_m_s = min(it.param2, p("MPC_XY_VEL_MAX"))
            elif it.param2 == -2.0:
                self.speed_m_s = None
        elif c == MAV_CMD.DO_SET_HOME:
            if round(it.param1) == 1:
                self.nav.set_home(None)
            else:
                self.nav.set_home(self._item_target(it, cur))
        elif c in (MAV_CMD.DO_SET_ROI_LOCATION, MAV_CMD.DO_SET_ROI):
            if c == MAV_CMD.DO_SET_ROI and round(it.param1) != mavlink.MAV_ROI_LOCATION:
                self.nav.set_roi(None)
            else:
                self.nav.set_roi(self._item_target(it, cur))
        elif c == MAV_CMD.DO_SET_ROI_NONE:
            self.nav.set_roi(None)
        elif c == MAV_CMD.DO_LAND_START:
            pass  # a marker: where DO_LAND_START (the command) starts the mission
        else:
            # payload items (camera, gimbal, servo, ...): this vehicle has none
            s.counters["mission_items_ignored"] += 1
            s.event("mission_item_skipped", seq=it.seq, command=c)
            s.say(SEV_INFO, f"Mission item {it.seq}: command {c} skipped (no payload)")
        self._reached()
        self._next_item()

    def _acc_rad(self, it: MissionItem) -> float:
        if it.command == MAV_CMD.NAV_WAYPOINT and it.param2 > 0:
            return it.param2
        if it.command == MAV_CMD.NAV_TAKEOFF:
            return 1.0
        return self.s.p("NAV_ACC_RAD")

    def _near(self, target, radius: float) -> bool:
        e = self.s.est.pos
        return math.dist(e, target) <= radius

    def _reached(self) -> None:
        seq = self.mission_current
        self._mission_reached.append(seq)
        self.s.event("mission_item", seq=seq)

    def _next_item(self) -> None:
        self.mission_current += 1
        self._mission_phase = None
        if self.mission_current >= len(self.mission):
            self._finish_mission()

    def _finish_mission(self) -> None:
        s = self.s
        self.mission_finished = True
        self.mission_current = max(len(self.mission) - 1, 0)
        s.say(SEV_INFO, "Mission finished")
        s.event("mission_finished", items=len(self.mission))
        if s.armed and not s.landed:
            s.traj = Hold(self.nav.cur_pos(), s.last_sp.yaw if s.last_sp else NAN)
