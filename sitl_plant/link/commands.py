"""COMMAND_LONG / COMMAND_INT dispatch with honest COMMAND_ACKs.

Every command addressed to the plant gets exactly one COMMAND_ACK. The result is the
autopilot's own verdict (``Vehicle`` methods return ``CommandResult(result, reason)``):
ACCEPTED, DENIED (valid command, invalid parameters or a state it can never be done in),
TEMPORARILY_REJECTED (try again later), UNSUPPORTED (commands the plant does not implement),
FAILED. A refusal carries a STATUSTEXT saying why, as PX4 does.

Position arguments follow PX4: COMMAND_INT x/y are degE7 with ``INT32_MAX`` meaning "not
set"; COMMAND_LONG param5/6 are degrees with NaN meaning "not set"; altitudes (param7/z) are
AMSL unless the COMMAND_INT frame is a *_RELATIVE_ALT frame. DO_ORBIT's z is always AMSL
(MAVSDK labels the frame relative but sends an AMSL altitude, and PX4 reads it as AMSL).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl_plant.link.mav import COMPANION_COMPID, COMPANION_SYSID, PX4_AUTO_SUB, PX4_MAIN, mavlink

__all__ = ["CommandArgs", "CommandDispatcher", "result_name"]

M = mavlink
ACCEPTED = M.MAV_RESULT_ACCEPTED
DENIED = M.MAV_RESULT_DENIED
TEMP = M.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
FAILED = M.MAV_RESULT_FAILED
INT32_MAX = 0x7FFFFFFF
FORCE_MAGIC = 21196  # param2 of COMPONENT_ARM_DISARM that forces (PX4 and ArduPilot)

_RELATIVE_FRAMES = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT} | _RELATIVE_FRAMES

_FAILURE_KINDS = {
    M.FAILURE_TYPE_OK: "ok",
    M.FAILURE_TYPE_OFF: "off",
    M.FAILURE_TYPE_STUCK: "stuck",
    M.FAILURE_TYPE_SLOW: "partial",
}


def result_name(result: int) -> str:
    e = M.enums["MAV_RESULT"].get(int(result))
    return e.name if e is not None else str(result)


@dataclass(slots=True)
class CommandArgs:
    """A command with its arguments normalised from COMMAND_LONG or COMMAND_INT."""

    command: int
    p1: float
    p2: float
    p3: float
    p4: float
    lat_deg: float  # NaN = not given
    lon_deg: float
    alt: float  # param7 / z
    frame: int  # COMMAND_INT frame; GLOBAL (AMSL) for COMMAND_LONG
    is_int: bool
    src_system: int
    src_component: int
    confirmation: int = 0

    @classmethod
    def from_msg(cls, msg) -> CommandArgs:
        if msg.get_type() == "COMMAND_INT":
            lat = math.nan if msg.x == INT32_MAX else msg.x * 1e-7
            lon = math.nan if msg.y == INT32_MAX else msg.y * 1e-7
            # x = y = 0 in a global frame also means "not set" for PX4's reposition/orbit
            if msg.x == 0 and msg.y == 0:
                lat = lon = math.nan
            return cls(int(msg.command), msg.param1, msg.param2, msg.param3, msg.param4, lat,
                       lon, msg.z, int(msg.frame), True, msg.get_srcSystem(),
                       msg.get_srcComponent())
        return cls(int(msg.command), msg.param1, msg.param2, msg.param3, msg.param4,
                   msg.param5, msg.param6, msg.param7, M.MAV_FRAME_GLOBAL, False,
                   msg.get_srcSystem(), msg.get_srcComponent(), int(msg.confirmation))

    @property
    def from_companion(self) -> bool:
        return self.src_system == COMPANION_SYSID and self.src_component == COMPANION_COMPID


class CommandDispatcher:
    """Map MAV_CMD ids to autopilot actions.

    ``server`` provides ``vehicle``, ``telemetry`` (a TelemetryBuilder), ``projection()``,
    ``request_message(msgid, link, args) -> (result, reason)``,
    ``set_message_interval(link, msgid, interval_us) -> (result, reason)``,
    ``get_message_interval(link, msgid)``, ``set_mission_current(seq)``,
    ``start_mission(first, last)`` and ``is_companion_link(link)``.
    """

    def __init__(self, server):
        self.s = server
        self.table = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            M.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            M.MAV_CMD_NAV_LAND: self._land,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._rtl,
            M.MAV_CMD_NAV_LOITER_UNLIM: self._hold,
            M.MAV_CMD_DO_SET_MODE: self._set_mode,
            M.MAV_CMD_DO_REPOSITION: self._reposition,
            M.MAV_CMD_DO_ORBIT: self._orbit,
            M.MAV_CMD_INJECT_FAILURE: self._inject_failure,
            M.MAV_CMD_DO_SET_ACTUATOR: self._set_actuator,
            M.MAV_CMD_NAV_GUIDED_ENABLE: self._guided_enable,
            M.MAV_CMD_MISSION_START: self._mission_start,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_mission_current,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_message_interval,
            M.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._request_capabilities,
            M.MAV_CMD_GET_HOME_POSITION: self._get_home,
        }

    def dispatch(self, args: CommandArgs, link) -> tuple[int, str]:
        fn = self.table.get(args.command)
        if fn is None:
            return UNSUPPORTED, f"command {args.command} not supported"
        try:
            return fn(args, link)
        except (ValueError, TypeError) as e:
            # a vehicle method refused its arguments (e.g. out-of-range): never crash the loop
            return DENIED, str(e)

    # ------------------------------------------------------------------ helpers
    @property
    def v(self):
        return self.s.vehicle

    @staticmethod
    def _res(cr) -> tuple[int, str]:
        return int(cr.result), str(getattr(cr, "reason", "") or "")

    def _target_ned(self, a: CommandArgs, *, relative: bool | None = None) -> np.ndarray | None:
        """The NED point a global command names; NaN components mean 'keep current'."""
        proj = self.s.projection()
        pos = np.asarray(self.s.telemetry.state()[0], dtype=float)
        if math.isfinite(a.lat_deg) and math.isfinite(a.lon_deg):
            ned = proj.to_ned(a.lat_deg, a.lon_deg, proj.alt0_m)
            n, e = float(ned[0]), float(ned[1])
        elif math.isfinite(a.lat_deg) or math.isfinite(a.lon_deg):
            return None
        else:
            n, e = float(pos[0]), float(pos[1])
        if math.isfinite(a.alt):
            rel = a.frame in _RELATIVE_FRAMES if relative is None else relative
            d = -a.alt if rel else -(a.alt - proj.alt0_m)
        else:
            d = float(pos[2])
        return np.array([n, e, d])

    # ------------------------------------------------------------------ commands
    def _arm_disarm(self, a: CommandArgs, link):
        if a.p1 == 1.0:
            return self._res(self.v.arm())
        if a.p1 == 0.0:
            return self._res(self.v.disarm(force=int(a.p2) == FORCE_MAGIC))
        return DENIED, "arm/disarm: param1 must be 1 or 0"

    def _takeoff(self, a: CommandArgs, link):
        alt_rel = None
        if math.isfinite(a.alt):
            # PX4: param7 is an AMSL altitude (COMMAND_INT frames may make it relative)
            rel = a.is_int and a.frame in _RELATIVE_FRAMES
            alt_rel = a.alt if rel else a.alt - self.v.home.alt_m
            if alt_rel <= 0:
                return DENIED, f"takeoff altitude {alt_rel:.1f} m is not above home"
        return self._res(self.v.takeoff(alt_rel))

    def _land(self, a: CommandArgs, link):
        return self._res(self.v.land())

    def _rtl(self, a: CommandArgs, link):
        return self._res(self.v.return_to_launch())

    def _hold(self, a: CommandArgs, link):
        return self._res(self.v.hold())

    def _set_mode(self, a: CommandArgs, link):
        base = int(a.p1) if math.isfinite(a.p1) else 0
        if not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return DENIED, "DO_SET_MODE: only PX4 custom modes (base mode flag 1) are supported"
        main = int(a.p2) if math.isfinite(a.p2) else -1
        sub = int(a.p3) if math.isfinite(a.p3) else 0
        if main not in PX4_MAIN.values():
            return DENIED, f"DO_SET_MODE: unknown PX4 main mode {main}"
        if main == PX4_MAIN["AUTO"] and sub not in PX4_AUTO_SUB.values():
            return DENIED, f"DO_SET_MODE: unknown AUTO sub mode {sub}"
        return self._res(self.v.set_mode(main, sub))

    def _reposition(self, a: CommandArgs, link):
        target = self._target_ned(a)
        if target is None:
            return DENIED, "reposition: latitude and longitude must both be given"
        yaw = math.radians(a.p4) if math.isfinite(a.p4) else math.nan
        return self._res(self.v.goto(target, yaw_rad=yaw))

    def _orbit(self, a: CommandArgs, link):
        radius = a.p1
        if not math.isfinite(radius) or radius == 0:
            return DENIED, "orbit: radius must be finite and non-zero"
        speed = a.p2 if math.isfinite(a.p2) else math.nan
        yaw_behaviour = int(a.p3) if math.isfinite(a.p3) else (
            M.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TO_CIRCLE_CENTER)
        centre = self._target_ned(a, relative=False)  # z is AMSL, whatever the frame says
        if centre is None:
            return DENIED, "orbit: latitude and longitude must both be given"
        return self._res(self.v.orbit(centre, float(radius), speed, yaw_behaviour))

    def _inject_failure(self, a: CommandArgs, link):
        if int(self.v.params.get("SYS_FAILURE_EN")) != 1:
            return DENIED, "failure injection disabled (set SYS_FAILURE_EN to 1)"
        unit = int(a.p1) if math.isfinite(a.p1) else -1
        ftype = int(a.p2) if math.isfinite(a.p2) else -1
        inst = int(a.p3) if math.isfinite(a.p3) else -1
        if unit != M.FAILURE_UNIT_SYSTEM_MOTOR:
            return UNSUPPORTED, f"failure unit {unit} not simulated (motors only, unit 101)"
        kind = _FAILURE_KINDS.get(ftype)
        if kind is None:
            return UNSUPPORTED, f"failure type {ftype} not simulated for motors (OK/OFF/STUCK/SLOW)"
        n = self.s.airframe.n_rotors
        if not 1 <= inst <= n:
            return DENIED, f"failure instance {inst}: motor numbers are 1..{n}"
        # "partial" takes its effectiveness from param SIM_FAIL_EFF inside the vehicle
        return self._res(self.v.inject_motor_failure(inst, kind=kind, check_enabled=True))

    def _set_actuator(self, a: CommandArgs, link):
        fn = getattr(self.v, "set_actuators", None)
        if fn is None:
            return UNSUPPORTED, "DO_SET_ACTUATOR: no auxiliary actuators on this vehicle"
        values = [a.p1, a.p2, a.p3, a.p4, a.lat_deg, a.lon_deg]
        return self._res(fn(values, index=int(a.alt) if math.isfinite(a.alt) else 0))

    def _guided_enable(self, a: CommandArgs, link):
        if not self.s.is_companion_link(link) or not a.from_companion:
            return DENIED, "override engagement only from the companion (1/191, companion link)"
        if not math.isfinite(a.p1):
            return DENIED, "NAV_GUIDED_ENABLE: param1 must be 1 (engage) or 0 (release)"
        return self._res(self.v.engage_override(a.p1 > 0.5))

    def _mission_start(self, a: CommandArgs, link):
        return self.s.start_mission(a.p1, a.p2)

    def _set_mission_current(self, a: CommandArgs, link):
        if not math.isfinite(a.p1) or a.p1 < 0:
            return DENIED, "DO_SET_MISSION_CURRENT: param1 must be a sequence number >= 0"
        return self.s.set_mission_current(int(a.p1))

    def _set_message_interval(self, a: CommandArgs, link):
        if not math.isfinite(a.p1) or not math.isfinite(a.p2):
            return DENIED, "SET_MESSAGE_INTERVAL: message id and interval must be numbers"
        return self.s.set_message_interval(link, int(a.p1), float(a.p2))

    def _get_message_interval(self, a: CommandArgs, link):
        if not math.isfinite(a.p1):
            return DENIED, "GET_MESSAGE_INTERVAL: message id must be a number"
        return self.s.get_message_interval(link, int(a.p1))

    def _request_message(self, a: CommandArgs, link):
        if not math.isfinite(a.p1):
            return DENIED, "REQUEST_MESSAGE: message id must be a number"
        return self.s.request_message(link, int(a.p1), a)

    def _request_capabilities(self, a: CommandArgs, link):
        return self.s.request_message(link, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, a)

    def _get_home(self, a: CommandArgs, link):
        return self.s.request_message(link, M.MAVLINK_MSG_ID_HOME_POSITION, a)
