"""COMMAND_LONG / COMMAND_INT dispatch with honest COMMAND_ACKs.

Every command addressed to the plant gets exactly one COMMAND_ACK. The result is the
autopilot's own verdict (``Vehicle`` methods return ``CommandResult(result, reason)``):
ACCEPTED, DENIED (valid command, invalid parameters or a state it can never be done in),
TEMPORARILY_REJECTED (try again later), UNSUPPORTED (commands the plant does not implement),
FAILED. A refusal carries a STATUSTEXT saying why, as PX4 does.

Arguments are validated before anything acts on them (:meth:`CommandDispatcher.dispatch`):

* NaN is MAVLink's "unset" everywhere (MAVSDK and QGroundControl send it for every parameter a
  command does not use); each handler says what unset means for it;
* ±inf is never a valid value: a command with an infinite parameter is DENIED, whichever
  parameter it is;
* every used parameter is range-checked (:func:`_int_in`, :func:`_lat`, ...), and a target
  position is checked by the autopilot (within range of home, above the ground, inside the
  geofence) before it flies there.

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

__all__ = ["CommandArgs", "CommandDispatcher", "result_name", "HANDLED_COMMANDS"]

M = mavlink
ACCEPTED = M.MAV_RESULT_ACCEPTED
DENIED = M.MAV_RESULT_DENIED
TEMP = M.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
FAILED = M.MAV_RESULT_FAILED
INT32_MAX = 0x7FFFFFFF
FORCE_MAGIC = 21196  # param2 of COMPONENT_ARM_DISARM that forces (PX4 and ArduPilot)
MSGID_MAX = 0xFFFFFF  # MAVLink 2 message ids are 24 bits
MAX_INTERVAL_US = 3_600_000_000  # SET_MESSAGE_INTERVAL: at most one message an hour
SPEED_MAX_M_S = 1000.0  # any speed above this is a unit error, not a request

_RELATIVE_FRAMES = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_TERRAIN_FRAMES = {M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
_GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT} | _RELATIVE_FRAMES | _TERRAIN_FRAMES

_FAILURE_KINDS = {
    M.FAILURE_TYPE_OK: "ok",
    M.FAILURE_TYPE_OFF: "off",
    M.FAILURE_TYPE_STUCK: "stuck",
    M.FAILURE_TYPE_SLOW: "partial",
}


#: MAVLink FAILURE_UNIT -> the plant's sensor name, and per sensor the FAILURE_TYPEs it
#: simulates (PX4 SITL's simulator module: OFF blocks the data, STUCK repeats the last value,
#: WRONG offsets GPS; here WRONG is a glitch of SIM_GPS_GLT_M metres, GARBAGE IMU noise).
_SENSOR_UNITS = {
    M.FAILURE_UNIT_SENSOR_GPS: "gps",
    M.FAILURE_UNIT_SENSOR_BARO: "baro",
    M.FAILURE_UNIT_SENSOR_MAG: "mag",
    M.FAILURE_UNIT_SENSOR_ACCEL: "accel",
    M.FAILURE_UNIT_SENSOR_GYRO: "gyro",
}
_OK_OFF_STUCK = {M.FAILURE_TYPE_OK: "ok", M.FAILURE_TYPE_OFF: "off", M.FAILURE_TYPE_STUCK: "stuck"}
_SENSOR_FAILURES = {
    "gps": {**_OK_OFF_STUCK, M.FAILURE_TYPE_WRONG: "glitch"},
    "baro": dict(_OK_OFF_STUCK),
    "mag": dict(_OK_OFF_STUCK),
    # no OFF for the IMU: the companion link's frames are its samples (docs/mavlink.md)
    "accel": {M.FAILURE_TYPE_OK: "ok", M.FAILURE_TYPE_STUCK: "stuck",
              M.FAILURE_TYPE_GARBAGE: "noise"},
    "gyro": {M.FAILURE_TYPE_OK: "ok", M.FAILURE_TYPE_STUCK: "stuck",
             M.FAILURE_TYPE_GARBAGE: "noise"},
}


def _failure_type_name(t: int) -> str:
    e = M.enums["FAILURE_TYPE"].get(int(t))
    return e.name.removeprefix("FAILURE_TYPE_") if e is not None else str(t)


def _failure_unit_name(u: int) -> str:
    e = M.enums["FAILURE_UNIT"].get(int(u))
    return e.name.removeprefix("FAILURE_UNIT_") if e is not None else str(u)


def result_name(result: int) -> str:
    e = M.enums["MAV_RESULT"].get(int(result))
    return e.name if e is not None else str(result)


class BadArg(Exception):
    """A command argument that fails validation; its text is the user-facing reason."""


def _int_in(v: float, lo: int, hi: int, what: str, default: int | None = None) -> int:
    """An integer-valued float in [lo, hi] (NaN -> default, if there is one)."""
    if math.isnan(v):
        if default is None:
            raise BadArg(f"{what} is not set")
        return default
    r = round(v)
    if not lo <= r <= hi or abs(v - r) > 1e-3:
        raise BadArg(f"{what} must be an integer in [{lo}, {hi}] (got {v:g})")
    return int(r)


def _float_in(v: float, lo: float, hi: float, what: str, default: float | None = None) -> float:
    if math.isnan(v):
        if default is None:
            raise BadArg(f"{what} is not set")
        return default
    if not lo <= v <= hi:
        raise BadArg(f"{what} {v:g} outside [{lo:g}, {hi:g}]")
    return float(v)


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

    def params(self) -> tuple[float, ...]:
        return (self.p1, self.p2, self.p3, self.p4, self.lat_deg, self.lon_deg, self.alt)


class CommandDispatcher:
    """Map MAV_CMD ids to autopilot actions.

    ``server`` provides ``vehicle``, ``telemetry`` (a TelemetryBuilder), ``projection()``,
    ``request_message(msgid, link, args) -> (result, reason)``,
    ``set_message_interval(link, msgid, interval_us) -> (result, reason)``,
    ``get_message_interval(link, msgid)``, ``set_mission_current(seq)``,
    ``start_mission(first, last)``, ``is_companion_link(link)`` and ``airframe``.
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
            M.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            M.MAV_CMD_DO_SET_HOME: self._set_home,
            M.MAV_CMD_DO_LAND_START: self._land_start,
            M.MAV_CMD_DO_SET_ROI_LOCATION: self._roi_location,
            M.MAV_CMD_DO_SET_ROI_NONE: self._roi_none,
            M.MAV_CMD_DO_SET_ROI: self._roi,
            M.MAV_CMD_DO_PAUSE_CONTINUE: self._pause_continue,
            M.MAV_CMD_DO_FENCE_ENABLE: self._fence_enable,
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
        """(MAV_RESULT, reason). Never raises for bad arguments: they are a DENIED answer."""
        fn = self.table.get(args.command)
        if fn is None:
            return UNSUPPORTED, f"command {args.command} not supported"
        for i, v in enumerate(args.params(), start=1):
            if math.isinf(v):
                return DENIED, f"command {args.command}: param{i} is infinite"
        try:
            return fn(args, link)
        except BadArg as e:
            return DENIED, f"{_name(args.command)}: {e}"

    # ------------------------------------------------------------------ helpers
    @property
    def v(self):
        return self.s.vehicle

    @staticmethod
    def _res(cr) -> tuple[int, str]:
        return int(cr.result), str(getattr(cr, "reason", "") or "")

    def _target_ned(self, a: CommandArgs, *, relative: bool | None = None,
                    need_latlon: bool = False) -> np.ndarray:
        """The NED point a global command names; unset components mean 'keep current'."""
        if a.is_int and a.frame not in _GLOBAL_FRAMES:
            raise BadArg(f"frame {a.frame} unsupported (global frames only)")
        lat_set, lon_set = not math.isnan(a.lat_deg), not math.isnan(a.lon_deg)
        if lat_set != lon_set:
            raise BadArg("latitude and longitude must both be given")
        if need_latlon and not lat_set:
            raise BadArg("latitude and longitude are not set")
        proj = self.s.projection()
        pos = np.asarray(self.s.telemetry.state()[0], dtype=float)
        if lat_set:
            if not -90.0 <= a.lat_deg <= 90.0:
                raise BadArg(f"latitude {a.lat_deg:g} outside [-90, 90]")
            if not -180.0 <= a.lon_deg <= 180.0:
                raise BadArg(f"longitude {a.lon_deg:g} outside [-180, 180]")
            ned = proj.to_ned(a.lat_deg, a.lon_deg, proj.alt0_m)
            n, e = float(ned[0]), float(ned[1])
            if not (math.isfinite(n) and math.isfinite(e)):
                raise BadArg("position cannot be projected into the local frame")
        else:
            n, e = float(pos[0]), float(pos[1])
        if not math.isnan(a.alt):
            if a.frame in _TERRAIN_FRAMES:
                d = -a.alt  # flat terrain at the origin's altitude
            elif (a.frame in _RELATIVE_FRAMES) if relative is None else relative:
                d = -a.alt + float(self.v.home_N_m[2])
            else:
                d = -(a.alt - proj.alt0_m)
        else:
            d = float(pos[2])
        return np.array([n, e, d])

    # ------------------------------------------------------------------ commands
    def _arm_disarm(self, a: CommandArgs, link):
        # PX4: param1 rounds to 1 (arm) or 0 (disarm); param2 = 21196 forces, anything
        # else (NaN = unset, as MAVSDK sends it) does not
        action = _int_in(a.p1, 0, 1, "param1 (1 arm, 0 disarm)")
        forced = math.isfinite(a.p2) and round(a.p2) == FORCE_MAGIC
        if action == 1:
            return self._res(self.v.arm())
        r, why = self._res(self.v.disarm(force=forced))
        if r == DENIED and not forced:
            # PX4 answers a refused disarm (in the air) TEMPORARILY_REJECTED
            return TEMP, f"Disarming denied: {why}"
        return r, why

    def _takeoff(self, a: CommandArgs, link):
        alt_rel = None
        if not math.isnan(a.alt):
            # PX4: param7 is an AMSL altitude (COMMAND_INT frames may make it relative)
            rel = a.is_int and a.frame in _RELATIVE_FRAMES
            alt_rel = a.alt if rel else a.alt - self.v.home.alt_m
            if not 0.0 < alt_rel <= 1000.0:
                return DENIED, f"takeoff altitude {alt_rel:.4g} m above home outside (0, 1000]"
        return self._res(self.v.takeoff(alt_rel))

    def _land(self, a: CommandArgs, link):
        if not math.isnan(a.lat_deg) or not math.isnan(a.lon_deg):
            self._target_ned(a)  # validated; PX4 lands where it is
        return self._res(self.v.land())

    def _rtl(self, a: CommandArgs, link):
        return self._res(self.v.return_to_launch())

    def _hold(self, a: CommandArgs, link):
        return self._res(self.v.hold())

    def _set_mode(self, a: CommandArgs, link):
        base = _int_in(a.p1, 0, 255, "base mode", default=0)
        if not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return DENIED, "DO_SET_MODE: only PX4 custom modes (base mode flag 1) are supported"
        main = _int_in(a.p2, 0, 255, "custom main mode")
        sub = _int_in(a.p3, 0, 255, "custom sub mode", default=0)
        if main not in PX4_MAIN.values():
            return DENIED, f"DO_SET_MODE: unknown PX4 main mode {main}"
        if main == PX4_MAIN["AUTO"] and sub not in PX4_AUTO_SUB.values():
            return DENIED, f"DO_SET_MODE: unknown AUTO sub mode {sub}"
        return self._res(self.v.set_mode(main, sub))

    def _reposition(self, a: CommandArgs, link):
        speed = None
        if not math.isnan(a.p1) and a.p1 != -1:
            speed = _float_in(a.p1, 0.0, SPEED_MAX_M_S, "ground speed")
            if speed == 0:
                speed = None
        _int_in(a.p2, 0, 255, "flags", default=0)
        target = self._target_ned(a)
        yaw = math.radians(a.p4) if not math.isnan(a.p4) else math.nan
        return self._res(self.v.goto(target, yaw_rad=yaw, speed_m_s=speed))

    def _orbit(self, a: CommandArgs, link):
        radius = a.p1
        if math.isnan(radius) or radius == 0:
            return DENIED, "orbit: radius must be finite and non-zero"
        speed = math.nan if math.isnan(a.p2) else _float_in(a.p2, -SPEED_MAX_M_S, SPEED_MAX_M_S,
                                                            "orbit speed")
        yaw_behaviour = _int_in(a.p3, 0, 4, "yaw behaviour",
                                default=M.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TO_CIRCLE_CENTER)
        centre = self._target_ned(a, relative=False)  # z is AMSL, whatever the frame says
        return self._res(self.v.orbit(centre, float(radius), speed, yaw_behaviour))

    def _change_speed(self, a: CommandArgs, link):
        kind = _int_in(a.p1, 0, 3, "speed type", default=1)
        if kind in (2, 3):
            return DENIED, "DO_CHANGE_SPEED: climb/descent speed changes are not supported"
        if math.isnan(a.p2):
            return DENIED, "DO_CHANGE_SPEED: speed (param2) is not set"
        if a.p2 < 0 and a.p2 not in (-1.0, -2.0):
            return DENIED, "DO_CHANGE_SPEED: speed must be > 0, -1 (no change) or -2 (default)"
        return self._res(self.v.change_speed(a.p2))

    def _set_home(self, a: CommandArgs, link):
        use_current = _int_in(a.p1, 0, 1, "param1 (1 current position, 0 given)", default=0)
        if use_current:
            return self._res(self.v.set_home(None))
        if math.isnan(a.alt):
            return DENIED, "DO_SET_HOME: altitude (param7) is not set"
        return self._res(self.v.set_home(self._target_ned(a, relative=False, need_latlon=True)))

    def _land_start(self, a: CommandArgs, link):
        return self._res(self.v.land_start())

    def _roi_location(self, a: CommandArgs, link):
        return self._res(self.v.set_roi(self._target_ned(a, need_latlon=True)))

    def _roi_none(self, a: CommandArgs, link):
        return self._res(self.v.set_roi(None))

    def _roi(self, a: CommandArgs, link):
        mode = _int_in(a.p1, 0, 4, "ROI mode", default=0)
        if mode == M.MAV_ROI_NONE:
            return self._res(self.v.set_roi(None))
        if mode != M.MAV_ROI_LOCATION:
            return DENIED, f"DO_SET_ROI: mode {mode} unsupported (0 none, 3 location)"
        return self._res(self.v.set_roi(self._target_ned(a, need_latlon=True)))

    def _pause_continue(self, a: CommandArgs, link):
        return self._res(self.v.pause_continue(_int_in(a.p1, 0, 1, "param1 (0 pause, 1 continue)")
                                               == 1))

    def _fence_enable(self, a: CommandArgs, link):
        mode = _int_in(a.p1, 0, 2, "param1 (0 disable, 1 enable)")
        if mode == 2:
            return DENIED, "DO_FENCE_ENABLE: disabling the floor only is not supported"
        return self._res(self.v.set_fence_enabled(mode == 1))

    def _inject_failure(self, a: CommandArgs, link):
        """MAV_CMD_INJECT_FAILURE as PX4 SITL answers it: param1 FAILURE_UNIT, param2
        FAILURE_TYPE, param3 instance (0 = all, as PX4; NaN = unset = all). Motors: instance =
        motor number. Sensors (one of each): see _SENSOR_FAILURES for what is simulated."""
        if int(self.v.params.get("SYS_FAILURE_EN")) != 1:
            return DENIED, "failure injection disabled (set SYS_FAILURE_EN to 1)"
        unit = _int_in(a.p1, 0, 0xFF, "param1 (failure unit)")
        ftype = _int_in(a.p2, 0, 0xFF, "param2 (failure type)")
        inst = _int_in(a.p3, 0, 0xFF, "param3 (instance)", default=0)
        tname = _failure_type_name(ftype)
        if unit == M.FAILURE_UNIT_SYSTEM_MOTOR:
            kind = _FAILURE_KINDS.get(ftype)
            if kind is None:
                return UNSUPPORTED, f"failure type {tname} not simulated for motors (OK/OFF/STUCK/SLOW)"
            n = self.s.airframe.n_rotors
            if not 1 <= inst <= n:
                return DENIED, f"failure instance {inst}: motor numbers are 1..{n}"
            # "partial" takes its effectiveness from param SIM_FAIL_EFF inside the vehicle
            res = self._res(self.v.inject_motor_failure(inst, kind=kind, check_enabled=True))
            word = "repaired" if kind == "ok" else kind
            return res if res[0] != ACCEPTED else (ACCEPTED, f"Failure injected: motor {inst} {word}")
        sensor = _SENSOR_UNITS.get(unit)
        if sensor is None:
            return UNSUPPORTED, (f"failure unit {_failure_unit_name(unit)} not simulated "
                                 f"(motors, GPS, baro, mag, accel, gyro)")
        kinds = _SENSOR_FAILURES[sensor]
        kind = kinds.get(ftype)
        if kind is None:
            have = "/".join(_failure_type_name(t) for t in kinds)
            return UNSUPPORTED, f"failure type {tname} not simulated for {sensor} ({have})"
        if inst not in (0, 1):
            return DENIED, f"failure instance {inst}: the vehicle has one {sensor} (0 = all, 1)"
        res = self._res(self.v.inject_sensor_failure(sensor, kind, check_enabled=True))
        word = "repaired" if kind == "ok" else kind
        return res if res[0] != ACCEPTED else (ACCEPTED, f"Failure injected: {sensor} {word}")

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
        first = _int_in(a.p1, 0, 0xFFFF, "first item", default=0)
        _int_in(a.p2, 0, 0xFFFF, "last item", default=0)
        return self.s.start_mission(first, a.p2)

    def _set_mission_current(self, a: CommandArgs, link):
        seq = _int_in(a.p1, -1, 0xFFFF, "param1 (sequence number)")
        if seq < 0:
            return DENIED, "DO_SET_MISSION_CURRENT: param1 must be a sequence number >= 0"
        return self.s.set_mission_current(seq)

    def _set_message_interval(self, a: CommandArgs, link):
        msgid = _int_in(a.p1, 0, MSGID_MAX, "message id")
        iv = a.p2
        if math.isnan(iv) or not (iv in (-1.0, 0.0) or 0 < iv <= MAX_INTERVAL_US):
            return DENIED, (f"SET_MESSAGE_INTERVAL: interval {iv:g} us invalid (-1 off, "
                            f"0 default, 1..{MAX_INTERVAL_US} us)")
        target = _int_in(a.alt, 0, 2, "response target", default=0)
        if target == 2:
            return DENIED, "SET_MESSAGE_INTERVAL: broadcast response target not supported"
        return self.s.set_message_interval(link, msgid, float(iv))

    def _get_message_interval(self, a: CommandArgs, link):
        # MESSAGE_INTERVAL.message_id is a uint16
        return self.s.get_message_interval(link, _int_in(a.p1, 0, 0xFFFF, "message id"))

    def _request_message(self, a: CommandArgs, link):
        return self.s.request_message(link, _int_in(a.p1, 0, MSGID_MAX, "message id"), a)

    def _request_capabilities(self, a: CommandArgs, link):
        return self.s.request_message(link, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, a)

    def _get_home(self, a: CommandArgs, link):
        return self.s.request_message(link, M.MAVLINK_MSG_ID_HOME_POSITION, a)


def _name(cmd: int) -> str:
    e = M.enums["MAV_CMD"].get(int(cmd))
    return e.name.removeprefix("MAV_CMD_") if e is not None else f"command {cmd}"


#: The MAV_CMD ids the plant answers with more than UNSUPPORTED (for tests and docs).
HANDLED_COMMANDS = tuple(CommandDispatcher(None).table)
