"""What the plant autopilot's commander and navigator share: the state both read and write,
command results, the MAVLink enums they speak in, and the message queues.

:class:`AutopilotState` is the one object :class:`sitl_plant.commander.Commander` and
:class:`sitl_plant.navigator.Navigator` are both given (PX4's ``vehicle_status``,
``vehicle_land_detected`` and the trajectory setpoint, as plain fields instead of topics).
Who writes what:

- ``armed``, ``landed``: the commander (arming, land detection).
- ``mode``: :meth:`AutopilotState.set_mode`, from the commander's mode switching and from the
  navigator's commands that enter a mode (take-off, land, goto, orbit, ...).
- ``traj``, ``landing``: the navigator; the commander drops them on arming, disarming and a
  detected landing.
- ``t``, ``est``, ``last_sp``: the autopilot's tick (:meth:`sitl_plant.autopilot.Autopilot.step`).

Enum values are pymavlink's (``pymavlink.dialects.v20.common``, what ``mavutil.mavlink`` is
with MAVLink 2); the small classes below only give them the short names the autopilot and
its callers use (``MAV_RESULT.DENIED``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from hexcore.airframe import Airframe
from hexcore.frames import LocalProjection
from hexcore.px4 import MODE, MODE_NAMES

from .controller import AutopilotCascade, Estimate, Setpoint
from .params import ParamStore

__all__ = [
    "AutopilotState", "CommandResult", "MAV_RESULT", "MAV_LANDED_STATE", "MAV_CMD",
    "SEV_INFO", "SEV_NOTICE", "SEV_WARNING", "SEV_CRITICAL", "mode_name", "ok", "deny", "NAN",
    "MAX_RANGE_M",
]

NAN = float("nan")
#: How far (m) a commanded position may be from the local-frame origin: the plant's world is
#: a flat local tangent plane (docs/plant.md), and a target beyond this is refused.
MAX_RANGE_M = 100_000.0


class MAV_RESULT:  # noqa: N801 - MAVLink enum names
    ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
    TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    DENIED = mavlink.MAV_RESULT_DENIED
    UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
    FAILED = mavlink.MAV_RESULT_FAILED
    IN_PROGRESS = mavlink.MAV_RESULT_IN_PROGRESS


class MAV_LANDED_STATE:  # noqa: N801
    UNDEFINED = mavlink.MAV_LANDED_STATE_UNDEFINED
    ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
    IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
    TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
    LANDING = mavlink.MAV_LANDED_STATE_LANDING


class MAV_CMD:  # noqa: N801 - mission commands this autopilot flies or acts on
    NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
    NAV_LOITER_UNLIM = mavlink.MAV_CMD_NAV_LOITER_UNLIM
    NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME
    NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
    NAV_LAND = mavlink.MAV_CMD_NAV_LAND
    NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
    NAV_DELAY = mavlink.MAV_CMD_NAV_DELAY
    DO_JUMP = mavlink.MAV_CMD_DO_JUMP
    DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
    DO_SET_HOME = mavlink.MAV_CMD_DO_SET_HOME
    DO_LAND_START = mavlink.MAV_CMD_DO_LAND_START
    DO_SET_ROI_LOCATION = mavlink.MAV_CMD_DO_SET_ROI_LOCATION
    DO_SET_ROI_NONE = mavlink.MAV_CMD_DO_SET_ROI_NONE
    DO_SET_ROI = mavlink.MAV_CMD_DO_SET_ROI


SEV_INFO = mavlink.MAV_SEVERITY_INFO
SEV_NOTICE = mavlink.MAV_SEVERITY_NOTICE
SEV_WARNING = mavlink.MAV_SEVERITY_WARNING
SEV_CRITICAL = mavlink.MAV_SEVERITY_CRITICAL


def mode_name(mode) -> str:
    return MODE_NAMES.get(tuple(mode), f"MODE{tuple(mode)}")


@dataclass(frozen=True)
class CommandResult:
    result: int  # MAV_RESULT
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.result == MAV_RESULT.ACCEPTED

    def __bool__(self) -> bool:
        return self.ok


def ok(reason: str = "") -> CommandResult:
    return CommandResult(MAV_RESULT.ACCEPTED, reason)


def deny(reason: str, code: int = MAV_RESULT.DENIED) -> CommandResult:
    return CommandResult(code, reason)


@dataclass
class AutopilotState:
    """The state the commander and the navigator share (see the module docstring)."""

    af: Airframe
    params: ParamStore
    proj: LocalProjection
    controller: AutopilotCascade
    t: float = 0.0
    est: Estimate | None = None
    armed: bool = False
    mode: tuple = MODE.AUTO_LOITER
    landed: bool = True
    #: a descent to the ground is being flown (land, RTL's last leg, a mission's NAV_LAND)
    landing: bool = False
    traj: object = None  # the trajectory being flown (sitl_plant.trajectory), None: none
    last_sp: Setpoint | None = None  # the setpoint the controller flew last tick
    counters: dict = field(default_factory=lambda: {
        "commands_denied": 0, "offboard_setpoints": 0, "offboard_rejected": 0,
        "mission_items_ignored": 0, "geofence_breaches": 0})
    statustexts: list = field(default_factory=list)  # (severity, text), popped by the link
    events: list = field(default_factory=list)  # (kind, data), popped by the vehicle

    def p(self, name: str) -> float:
        return self.params.get(name)

    def say(self, severity: int, text: str) -> None:
        self.statustexts.append((severity, text))

    def event(self, kind: str, **data) -> None:
        self.events.append((kind, data))

    def pop_statustexts(self):
        out, self.statustexts = self.statustexts, []
        return out

    def pop_events(self):
        out, self.events = self.events, []
        return out

    def denied(self, reason: str, code: int = MAV_RESULT.DENIED) -> CommandResult:
        self.counters["commands_denied"] += 1
        return deny(reason, code)

    def set_mode(self, mode) -> None:
        """Enter ``mode`` (the caller has started what it flies); says so once."""
        mode = tuple(mode)
        if mode != self.mode:
            old = self.mode
            self.mode = mode
            self.event("mode", old=mode_name(old), new=mode_name(mode))
            self.say(SEV_INFO, f"mode {mode_name(mode)}")

    def est_yaw(self) -> float:
        return self.est.yaw if self.est is not None else 0.0

    def yaw_now(self) -> float:
        """The yaw to carry on from: the last setpoint's, else the estimate's (0 without one)."""
        sp = self.last_sp
        if sp is not None and sp.yaw == sp.yaw:  # NaN: no yaw in the setpoint
            return sp.yaw
        return self.est_yaw()
