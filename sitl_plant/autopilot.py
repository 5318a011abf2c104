"""PX4-like onboard autopilot: arming, modes, take-off, hold, goto, orbit, missions, RTL,
land, offboard, land detection and auto-disarm. No MAVLink here: the link layer calls these
methods and turns :class:`CommandResult` into COMMAND_ACKs.

Modes use PX4's custom-mode numbers (``main``, ``sub``); PX4 reports an orbit as
POSCTL/ORBIT (3, 1), which this autopilot does too. Setpoints come from the time-based
trajectories of :mod:`sitl_plant.trajectory`; the cascade of :mod:`sitl_plant.controller`
flies them on the estimate of :mod:`sitl_plant.estimate`. The autopilot has no motor-failure
handling.

The land detector reads the plant's ground-contact flag (held for ``LAND_DETECT_S``); a real
PX4 infers contact from low thrust and no vertical motion. That flag is the only truth the
autopilot reads besides its noisy estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexcore.airframe import Airframe
from hexcore.frames import LocalProjection
from hexcore.messages import MOTOR_STOP, PathTarget
from hexcore.px4 import MODE, MODE_NAMES, PX4_MAIN

from .controller import CascadeController, Estimate, Setpoint
from .params import ParamStore
from .trajectory import Brake, Descent, Hold, Orbit, Segment, VelocityHold, YawRamp

__all__ = [
    "Autopilot", "CommandResult", "MissionItem", "MAV_RESULT", "MODE", "MODE_NAMES",
    "MAV_LANDED_STATE", "MAV_CMD", "mode_name",
]

NAN = float("nan")


class MAV_RESULT:  # noqa: N801 - MAVLink enum names
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5


class MAV_LANDED_STATE:  # noqa: N801
    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class MAV_CMD:  # noqa: N801 - mission commands this autopilot flies
    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178


_NON_AUTO_MAIN = frozenset(PX4_MAIN.values()) - {PX4_MAIN["AUTO"]}
_STICK_MODES = (MODE.MANUAL, MODE.ALTCTL, MODE.ACRO, MODE.STABILIZED)

# MAVLink frames accepted in mission items
FRAME_GLOBAL = 0  # alt AMSL
FRAME_LOCAL_NED = 1
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
_GLOBAL_FRAMES = (FRAME_GLOBAL, FRAME_GLOBAL_INT)
_REL_FRAMES = (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT)

LAND_DETECT_S = 0.3  # ground contact held this long -> landed
SEV_INFO, SEV_NOTICE, SEV_WARNING, SEV_CRITICAL = 6, 5, 4, 2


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


def _ok(reason: str = "") -> CommandResult:
    return CommandResult(MAV_RESULT.ACCEPTED, reason)


def _deny(reason: str, code: int = MAV_RESULT.DENIED) -> CommandResult:
    return CommandResult(code, reason)


@dataclass
class MissionItem:
    """One mission item as MISSION_ITEM_INT carries it, with x/y already in degrees.

    For global frames ``x``/``y`` are latitude/longitude in degrees (the link layer divides
    the INT fields by 1e7) and ``z`` is metres AMSL (frame 0/5) or above home (3/6); for
    MAV_FRAME_LOCAL_NED (1) they are north/east/down metres from home.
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


class Autopilot:
    """Mode logic and setpoint generation; call :meth:`step` once per control tick."""

    def __init__(self, af: Airframe, params: ParamStore, projection: LocalProjection,
                 dt_s: float):
        self.af = af
        self.params = params
        self.proj = projection
        self.dt = dt_s
        self.controller = CascadeController(af, params)
        self.n = af.n_rotors
        self.armed = False
        self.mode = MODE.AUTO_LOITER
        self.traj = None
        self.landed = True
        self._contact_since = 0.0
        self._landed_since = 0.0
        self._armed_at = 0.0
        self._took_off_since_arm = False
        self.crashed = False
        self.t = 0.0
        self.est: Estimate | None = None
        self._statustexts: list[tuple[int, str]] = []
        self._events: list[tuple[str, dict]] = []
        self.counters = {"commands_denied": 0, "offboard_setpoints": 0,
                         "offboard_rejected": 0, "mission_items_ignored": 0}
        # mission
        self.mission: list[MissionItem] = []
        self.mission_current = 0
        self._mission_reached: list[int] = []
        self.mission_finished = False
        self._mission_phase = None
        self._mission_speed = None
        self._hold_until = None
        # offboard
        self._ob_sp = None
        self._ob_time = -math.inf
        self._ob_yaw_hold = NAN
        # RTL / takeoff phases
        self._rtl_phase = None
        self._takeoff_target = None
        self.last_sp: Setpoint | None = None
        self.landing = False
        self._last_cmd = np.full(self.n, MOTOR_STOP)
        self._idle_controller = False  # True while the companion's override drives the motors

    # ------------------------------------------------------------------ messages
    def _say(self, severity: int, text: str) -> None:
        self._statustexts.append((severity, text))

    def _event(self, kind: str, **data) -> None:
        self._events.append((kind, data))

    def pop_statustexts(self):
        out, self._statustexts = self._statustexts, []
        return out

    def pop_events(self):
        out, self._events = self._events, []
        return out

    def pop_mission_reached(self) -> list[int]:
        out, self._mission_reached = self._mission_reached, []
        return out

    def _denied(self, reason: str, code: int = MAV_RESULT.DENIED) -> CommandResult:
        self.counters["commands_denied"] += 1
        return _deny(reason, code)

    # ------------------------------------------------------------------ helpers
    def _p(self, name: str) -> float:
        return self.params.get(name)

    def _cur_pos(self):
        """Where the setpoint is now (continuity), else the estimate."""
        sp = self.last_sp
        if sp is not None and all(v == v for v in sp.pos):
            return sp.pos
        if self.est is None:
            return (0.0, 0.0, 0.0)
        if sp is not None:
            return tuple(sp.pos[i] if sp.pos[i] == sp.pos[i] else self.est.pos[i] for i in range(3))
        return self.est.pos

    def _est_yaw(self) -> float:
        return self.est.yaw if self.est is not None else 0.0

    def _set_mode(self, mode) -> None:
        mode = tuple(mode)
        if mode != self.mode:
            old = self.mode
            self.mode = mode
            self._event("mode", old=mode_name(old), new=mode_name(mode))
            self._say(SEV_INFO, f"mode {mode_name(mode)}")

    def _segment(self, a, b, yaw_target=NAN, kind="position", speed=None) -> Segment:
        p = self._p
        v = speed if speed is not None else p("MPC_XY_CRUISE")
        yaw0 = self.last_sp.yaw if (self.last_sp is not None and self.last_sp.yaw == self.last_sp.yaw) else self._est_yaw()
        yr = YawRamp(self.t, yaw0, yaw_target if yaw_target == yaw_target else yaw0,
                     math.radians(p("MPC_YAWRAUTO_MAX")))
        return Segment(self.t, a, b, v, p("MPC_Z_VEL_MAX_UP"), p("MPC_Z_VEL_MAX_DN"),
                       p("MPC_ACC_HOR"), min(p("MPC_ACC_UP_MAX"), p("MPC_ACC_DOWN_MAX")),
                       yaw=yr, kind=kind)

    def _brake(self):
        """Hold trajectory that brakes from the current motion (PX4 Hold on entry)."""
        if self.est is None:
            return Hold((0.0, 0.0, 0.0))
        yaw = self.last_sp.yaw if (self.last_sp is not None and self.last_sp.yaw == self.last_sp.yaw) else self._est_yaw()
        sp = self.last_sp
        if sp is not None and all(v == v for v in sp.pos) and all(v == v for v in sp.vel):
            p0, v0 = sp.pos, sp.vel
        else:
            p0, v0 = self.est.pos, self.est.vel
        return Brake(self.t, p0, v0, self._p("MPC_ACC_HOR"), yaw, jerk=self._p("MPC_JERK_AUTO"))

    def _descent(self, kind="land") -> Descent:
        p = self._p
        xy = self._cur_pos()
        h = -self.est.pos[2] if self.est is not None else 0.0
        yaw = self.last_sp.yaw if (self.last_sp is not None and self.last_sp.yaw == self.last_sp.yaw) else self._est_yaw()
        return Descent(self.t, xy, h, p("MPC_Z_VEL_MAX_DN"), p("MPC_LAND_SPEED"),
                       p("MPC_LAND_ALT2"), p("MPC_ACC_DOWN_MAX"), yaw, kind=kind)

    # ------------------------------------------------------------------ commands
    def arm(self) -> CommandResult:
        if self.crashed:
            return self._denied("vehicle crashed: arming refused")
        if self.armed:
            return _ok("already armed")
        if not self.landed:
            return self._denied("not on the ground")
        self.armed = True
        self._armed_at = self.t
        self._took_off_since_arm = False
        self.controller.reset()
        self.traj = None
        self.last_sp = None
        self._event("arm")
        self._say(SEV_INFO, "Armed by external command")
        return _ok()

    def disarm(self, force: bool = False, reason: str = "external command") -> CommandResult:
        if not self.armed:
            return _ok("already disarmed")
        if not self.landed and not force:
            return self._denied("in air: disarm needs force (motors stop, the vehicle falls)")
        self.armed = False
        self.traj = None
        self.landing = False
        self._event("disarm", reason=reason, forced=bool(force and not self.landed))
        self._say(SEV_INFO, f"Disarmed by {reason}")
        return _ok()

    def takeoff(self, altitude_m=None) -> CommandResult:
        alt = self._p("MIS_TAKEOFF_ALT") if altitude_m is None or altitude_m != altitude_m else altitude_m
        try:
            alt = float(alt)
        except (TypeError, ValueError):
            return self._denied(f"takeoff altitude {altitude_m!r} is not a number")
        if not math.isfinite(alt) or not 0.5 <= alt <= 1000.0:
            return self._denied(f"takeoff altitude {alt} m outside [0.5, 1000] m")
        if not self.armed:
            return self._denied("not armed")
        if not self.landed:
            return self._denied("already in the air")
        self._start_takeoff(alt)
        self._set_mode(MODE.AUTO_TAKEOFF)
        return _ok()

    def _start_takeoff(self, alt_m: float) -> None:
        e = self.est.pos if self.est is not None else (0.0, 0.0, 0.0)
        a = (e[0], e[1], e[2])
        b = (e[0], e[1], -alt_m)
        p = self._p
        yaw = self._est_yaw()
        self.traj = Segment(self.t, a, b, 1.0, p("MPC_TKO_SPEED"), p("MPC_Z_VEL_MAX_DN"),
                            1.0, p("MPC_ACC_UP_MAX") * 0.5, yaw=YawRamp(self.t, yaw, yaw, 1.0),
                            kind="takeoff")
        self._takeoff_target = alt_m
        self.last_sp = None
        self.controller.reset()
        self._say(SEV_INFO, f"Takeoff to {alt_m:.1f} m")

    def land(self) -> CommandResult:
        if not self.armed:
            return self._denied("not armed")
        if self.landed:
            self._set_mode(MODE.AUTO_LAND)
            return _ok("already landed")
        self.traj = self._descent()
        self.landing = True
        self._set_mode(MODE.AUTO_LAND)
        self._say(SEV_INFO, "Landing at current position")
        return _ok()

    def hold(self, mode=MODE.AUTO_LOITER) -> CommandResult:
        self._set_mode(mode)
        self.landing = False
        if self.armed and not self.landed:
            self.traj = self._brake()
        else:
            self.traj = None
        return _ok()

    def goto(self, pos_N_m, yaw_rad: float = NAN) -> CommandResult:
        try:
            pos = tuple(float(v) for v in pos_N_m)
        except (TypeError, ValueError):
            return self._denied("goto position must be 3 numbers")
        if len(pos) != 3 or any(math.isinf(v) for v in pos) or (yaw_rad == yaw_rad and math.isinf(yaw_rad)):
            return self._denied("goto position must be 3 finite numbers (NaN keeps an axis)")
        if not self.armed or self.landed:
            return self._denied("not flying: take off first")
        cur = self._cur_pos()
        tgt = tuple(pos[i] if pos[i] == pos[i] else cur[i] for i in range(3))
        if tgt[2] > 0.0:
            return self._denied(f"goto altitude {-tgt[2]:.1f} m is below home")
        self.landing = False
        self.traj = self._segment(cur, tgt, yaw_rad)
        self._set_mode(MODE.AUTO_LOITER)
        return _ok()

    def orbit(self, center_N_m, radius_m: float, speed_m_s: float, yaw_behaviour: int = 0) -> CommandResult:
        p = self._p
        if not self.armed or self.landed:
            return self._denied("not flying: take off first")
        try:
            c = [float(v) for v in center_N_m]
            radius_m = float(radius_m)
            speed_m_s = float(speed_m_s)
            yb = int(yaw_behaviour)
        except (TypeError, ValueError):
            return self._denied("orbit parameters must be numbers")
        if len(c) != 3 or any(math.isinf(v) for v in c):
            return self._denied("orbit centre must be 3 numbers (NaN: current position)")
        cur_orbit = self.traj if (self.mode == MODE.ORBIT and isinstance(self.traj, Orbit)) else None
        if radius_m != radius_m or radius_m == 0.0:
            if cur_orbit is None:
                return self._denied("orbit radius missing")
            radius_m = cur_orbit.radius
        if not 1.0 <= abs(radius_m) <= p("MC_ORBIT_RAD_MAX"):
            return self._denied(f"orbit radius {abs(radius_m):g} m outside [1, {p('MC_ORBIT_RAD_MAX'):g}] m")
        if speed_m_s != speed_m_s:
            speed_m_s = cur_orbit.speed if cur_orbit is not None else 1.0
        speed = abs(speed_m_s)
        if math.isinf(speed):
            return self._denied("orbit speed must be finite")
        vmax = p("MPC_XY_VEL_MAX")
        # centripetal limit: the tilt the controller may use, with margin
        a_max = 0.7 * self.af.gravity_m_s2 * math.tan(math.radians(p("MPC_TILTMAX_AIR")))
        v_lim = min(vmax, math.sqrt(a_max * abs(radius_m)))
        if speed > v_lim:
            self._say(SEV_WARNING, f"orbit speed limited to {v_lim:.1f} m/s")
            speed = v_lim
        if yb not in (0, 1, 2, 3, 4):
            return self._denied(f"orbit yaw behaviour {yb} unknown (0..4)")
        est = self.est.pos
        ref = cur_orbit.center if cur_orbit is not None else (est[0], est[1], self._cur_pos()[2])
        center = tuple(c[i] if c[i] == c[i] else ref[i] for i in range(3))
        if center[2] > 0:
            return self._denied("orbit altitude below home")
        r = abs(radius_m)
        dn, de = est[0] - center[0], est[1] - center[1]
        theta0 = math.atan2(de, dn) if math.hypot(dn, de) > 1e-3 else 0.0
        if cur_orbit is not None:
            theta0 = cur_orbit.angle(self.t)
        on_circle = (center[0] + r * math.cos(theta0), center[1] + r * math.sin(theta0), center[2])
        init_yaw = self._est_yaw()
        orbit = Orbit(self.t, center, math.copysign(r, radius_m), speed, theta0,
                      0.5 * p("MPC_ACC_HOR"), 2 if yb == 4 else yb, init_yaw)
        cur = self._cur_pos()
        dist = math.dist(cur, on_circle)
        self.landing = False
        if dist > 0.3 and cur_orbit is None:
            if yb == 0:
                yaw_t = math.atan2(center[1] - on_circle[1], center[0] - on_circle[0])
            elif yb == 3:
                yaw_t = theta0 + math.copysign(math.pi / 2, radius_m)
            else:
                yaw_t = NAN
            seg = self._segment(cur, on_circle, yaw_t, kind="orbit")
            orbit.t0 = self.t + seg.T
            orbit.t0 = max(orbit.t0, seg.yaw.t0 + seg.yaw.T if seg.yaw else orbit.t0)
            self.traj = _Chain(seg, orbit)
        else:
            self.traj = orbit
        self._orbit = orbit
        self._set_mode(MODE.ORBIT)
        return _ok()

    def return_to_launch(self) -> CommandResult:
        if not self.armed:
            return self._denied("not armed")
        if self.landed:
            return self._denied("landed: nothing to return from")
        self._start_rtl()
        self._set_mode(MODE.AUTO_RTL)
        self._say(SEV_INFO, "RTL: returning to launch")
        return _ok()

    def _start_rtl(self) -> None:
        p = self._p
        cur = self._cur_pos()
        ret_alt = max(p("RTL_RETURN_ALT"), -cur[2])
        self._rtl_phase = "climb"
        self.landing = False
        self.traj = self._segment(cur, (cur[0], cur[1], -ret_alt), kind="rtl")

    def _rtl_step(self) -> None:
        p = self._p
        if self._rtl_phase == "climb" and self.traj.done(self.t):
            e = self.traj.end
            self._rtl_phase = "return"
            self.traj = self._segment(e, (0.0, 0.0, e[2]), kind="rtl")
        elif self._rtl_phase == "return" and self.traj.done(self.t):
            e = self.traj.end
            d_alt = p("RTL_DESCEND_ALT")
            self._rtl_phase = "descend"
            if -e[2] > d_alt:
                self.traj = self._segment(e, (0.0, 0.0, -d_alt), kind="rtl")
        elif self._rtl_phase == "descend" and self.traj.done(self.t):
            self._rtl_phase = "land"
            self.traj = self._descent(kind="rtl")
            self.landing = True

    # ------------------------------------------------------------------ offboard
    def set_offboard_setpoint(self, pos_N_m=None, vel_N_m_s=None, yaw_rad=NAN,
                              yaw_rate_rad_s=NAN) -> bool:
        def vec(v):
            if v is None:
                return (NAN, NAN, NAN)
            a = tuple(float(x) for x in v)
            if len(a) != 3:
                raise ValueError
            return a

        try:
            pos = vec(pos_N_m)
            vel = vec(vel_N_m_s)
            yaw = float(yaw_rad)
            yr = float(yaw_rate_rad_s)
        except (TypeError, ValueError):
            self.counters["offboard_rejected"] += 1
            return False
        vals = pos + vel + (yaw, yr)
        if any(math.isinf(v) for v in vals) or not any(v == v for v in pos + vel):
            self.counters["offboard_rejected"] += 1
            return False
        self._ob_sp = (pos, vel, yaw, yr)
        self._ob_time = self.t
        self.counters["offboard_setpoints"] += 1
        return True

    def _offboard_fresh(self) -> bool:
        return self._ob_sp is not None and self.t - self._ob_time <= self._p("COM_OF_LOSS_T")

    def _start_offboard(self) -> CommandResult:
        if not self._offboard_fresh():
            return self._denied("no offboard setpoint received within COM_OF_LOSS_T",
                                MAV_RESULT.TEMPORARILY_REJECTED)
        self._ob_yaw_hold = self.last_sp.yaw if (self.last_sp is not None and self.last_sp.yaw == self.last_sp.yaw) else self._est_yaw()
        self.landing = False
        self._set_mode(MODE.OFFBOARD)
        return _ok()

    # ------------------------------------------------------------------ missions
    def set_mission(self, items) -> CommandResult:
        items = list(items)
        supported = (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_LOITER_UNLIM, MAV_CMD.NAV_LOITER_TIME,
                     MAV_CMD.NAV_RETURN_TO_LAUNCH, MAV_CMD.NAV_LAND, MAV_CMD.NAV_TAKEOFF)
        for i, it in enumerate(items):
            if not isinstance(it, MissionItem):
                return self._denied(f"mission item {i} is not a MissionItem")
            if it.seq != i:
                return self._denied(f"mission item {i} has seq {it.seq}")
            is_nav = it.command < 80
            if is_nav and it.command not in supported:
                return self._denied(f"mission item {i}: command {it.command} unsupported", MAV_RESULT.UNSUPPORTED)
            if is_nav and it.frame not in (*_GLOBAL_FRAMES, *_REL_FRAMES, FRAME_LOCAL_NED):
                return self._denied(f"mission item {i}: frame {it.frame} unsupported", MAV_RESULT.UNSUPPORTED)
            vals = (it.param1, it.param2, it.param3, it.x, it.y, it.z)
            if any(not math.isfinite(float(v)) for v in vals):
                return self._denied(f"mission item {i}: non-finite value")
            if is_nav and it.frame != FRAME_LOCAL_NED and it.command not in (
                    MAV_CMD.NAV_RETURN_TO_LAUNCH, MAV_CMD.NAV_LAND, MAV_CMD.NAV_TAKEOFF):
                if not (-90 <= it.x <= 90 and -180 <= it.y <= 180):
                    return self._denied(f"mission item {i}: latitude/longitude out of range")
        self.mission = items
        self.mission_current = 0
        self.mission_finished = False
        self._mission_phase = None
        if self.mode == MODE.AUTO_MISSION and self.armed and not self.landed:
            self.traj = self._brake()
        return _ok()

    def set_mission_current(self, seq: int) -> CommandResult:
        if not 0 <= int(seq) < max(len(self.mission), 1):
            return self._denied(f"mission item {seq} does not exist")
        self.mission_current = int(seq)
        self.mission_finished = False
        self._mission_phase = None
        return _ok()

    def start_mission(self) -> CommandResult:
        if not self.mission:
            return self._denied("no mission uploaded")
        if not self.armed:
            return self._denied("not armed")
        if self.mission_finished:
            self.mission_current = 0
            self.mission_finished = False
        self._mission_phase = None
        self._mission_speed = None
        self.landing = False
        self._set_mode(MODE.AUTO_MISSION)
        return _ok()

    def _item_target(self, it: MissionItem, default_pos):
        """Target position (NED, home-relative) of a nav item."""
        if it.frame == FRAME_LOCAL_NED:
            return (it.x, it.y, it.z)
        if it.frame in _GLOBAL_FRAMES:
            ned = self.proj.to_ned(it.x, it.y, it.z)
        else:
            ned = self.proj.to_ned(it.x, it.y, self.proj.alt0_m + it.z)
        if it.x == 0.0 and it.y == 0.0:  # no position: stay where we are horizontally
            return (default_pos[0], default_pos[1], float(ned[2]))
        return (float(ned[0]), float(ned[1]), float(ned[2]))

    def _mission_step(self) -> None:
        p = self._p
        if self.mission_finished:
            return
        if self.mission_current >= len(self.mission):
            self._finish_mission()
            return
        it = self.mission[self.mission_current]
        cur = self._cur_pos()
        if self._mission_phase is None:
            # start the current item
            if self.landed and it.command not in (MAV_CMD.NAV_TAKEOFF,) and it.command < 80:
                # PX4 takes off before flying a mission from the ground
                tgt = self._item_target(it, cur)
                alt = max(-tgt[2], p("MIS_TAKEOFF_ALT"))
                self._start_takeoff(alt)
                self._mission_phase = "pre_takeoff"
                return
            self._begin_item(it, cur)
            return
        ph = self._mission_phase
        if ph == "pre_takeoff":
            if self.traj.done(self.t) and self._near(self.traj.end, 1.0):
                self._begin_item(it, self.traj.end)
            return
        if ph == "fly":
            if self.traj.done(self.t) and self._near(self.traj.end, self._acc_rad(it)):
                hold = it.param1 if it.command in (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_LOITER_TIME) else 0.0
                if it.command == MAV_CMD.NAV_LOITER_UNLIM:
                    self._mission_phase = "loiter_unlim"
                    self._reached()
                    return
                self._hold_until = self.t + max(hold, 0.0)
                self._mission_phase = "hold"
            return
        if ph == "hold":
            if self.t >= self._hold_until:
                self._reached()
                self._next_item()
            return
        if ph in ("land", "rtl"):
            if ph == "rtl":
                self._rtl_step()
            if self.landed:
                self._reached()
                self._next_item()
            return

    def _begin_item(self, it: MissionItem, cur) -> None:
        p = self._p
        c = it.command
        if c >= 80:  # DO_* / CONDITION_* items
            if c == MAV_CMD.DO_CHANGE_SPEED:
                if it.param2 > 0:
                    self._mission_speed = min(it.param2, p("MPC_XY_VEL_MAX"))
            else:
                self.counters["mission_items_ignored"] += 1
            self._reached()
            self._next_item()
            return
        yaw = it.param4 if (it.param4 == it.param4 and c in (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_TAKEOFF)) else NAN
        if yaw == yaw:
            yaw = math.radians(yaw)
        if c == MAV_CMD.NAV_TAKEOFF:
            tgt = self._item_target(it, cur)
            tgt = (cur[0], cur[1], tgt[2])
            if self.landed:
                self._start_takeoff(-tgt[2])
            else:
                self.traj = self._segment(cur, tgt, yaw, kind="mission")
            self._mission_phase = "fly"
        elif c in (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_LOITER_TIME, MAV_CMD.NAV_LOITER_UNLIM):
            tgt = self._item_target(it, cur)
            self.traj = self._segment(cur, tgt, yaw, kind="mission", speed=self._mission_speed)
            self._mission_phase = "fly"
        elif c == MAV_CMD.NAV_LAND:
            self.traj = self._descent(kind="land")
            self.landing = True
            self._mission_phase = "land"
        elif c == MAV_CMD.NAV_RETURN_TO_LAUNCH:
            self._start_rtl()
            self._mission_phase = "rtl"

    def _acc_rad(self, it: MissionItem) -> float:
        if it.command == MAV_CMD.NAV_WAYPOINT and it.param2 > 0:
            return it.param2
        if it.command == MAV_CMD.NAV_TAKEOFF:
            return 1.0
        return self._p("NAV_ACC_RAD")

    def _near(self, target, radius: float) -> bool:
        e = self.est.pos
        return math.dist(e, target) <= radius

    def _reached(self) -> None:
        seq = self.mission_current
        self._mission_reached.append(seq)
        self._event("mission_item", seq=seq)

    def _next_item(self) -> None:
        self.mission_current += 1
        self._mission_phase = None
        if self.mission_current >= len(self.mission):
            self._finish_mission()

    def _finish_mission(self) -> None:
        self.mission_finished = True
        self.mission_current = max(len(self.mission) - 1, 0)
        self._say(SEV_INFO, "Mission finished")
        self._event("mission_finished", items=len(self.mission))
        if self.armed and not self.landed:
            self.traj = Hold(self._cur_pos(), self.last_sp.yaw if self.last_sp else NAN)

    # ------------------------------------------------------------------ modes
    def set_mode(self, main: int, sub: int = 0) -> CommandResult:
        mode = (int(main), int(sub))
        if mode[0] in _NON_AUTO_MAIN and mode != MODE.ORBIT:
            mode = (mode[0], 0)  # sub-mode only meaningful for AUTO (and POSCTL orbit)
        if mode == self.mode and mode not in (MODE.AUTO_MISSION,):
            return _ok("already in that mode")
        if mode == MODE.AUTO_LOITER:
            return self.hold()
        if mode == MODE.POSCTL:
            return self.hold(MODE.POSCTL)
        if mode == MODE.AUTO_TAKEOFF:
            return self.takeoff(None)
        if mode == MODE.AUTO_MISSION:
            return self.start_mission()
        if mode == MODE.AUTO_RTL:
            return self.return_to_launch()
        if mode == MODE.AUTO_LAND:
            return self.land()
        if mode == MODE.OFFBOARD:
            return self._start_offboard()
        if mode == MODE.ORBIT:
            return self._denied("orbit needs MAV_CMD_DO_ORBIT (centre, radius, speed)")
        if mode in _STICK_MODES:
            if self.armed and not self.landed:
                return self._denied(f"{mode_name(mode)} needs RC sticks; there are none in SITL")
            self._set_mode(mode)
            self.traj = None
            return _ok()
        return self._denied(f"mode {mode} unsupported", MAV_RESULT.UNSUPPORTED)

    @property
    def landed_state(self) -> int:
        if self.landed:
            return MAV_LANDED_STATE.ON_GROUND
        if self.landing:
            return MAV_LANDED_STATE.LANDING
        if self.traj is not None and getattr(self.traj, "kind", "") == "takeoff" and not self.traj.done(self.t):
            return MAV_LANDED_STATE.TAKEOFF
        return MAV_LANDED_STATE.IN_AIR

    # ------------------------------------------------------------------ per tick
    def step(self, t_s: float, est: Estimate, ground_contact: bool,
             drive: bool = True) -> np.ndarray:
        """Advance the mode logic to time t_s and return the normalised motor commands.

        ``drive=False`` (the companion's override has the motors): modes, land detection and
        setpoints advance as usual, but the attitude/rate loops and the mixer are not run and
        the last command is returned; the controller is reset so that it starts clean if the
        motors come back to it."""
        self.t = t_s
        self.est = est
        p = self._p
        # --- land detector
        if ground_contact:
            if self._contact_since is None:
                self._contact_since = t_s
            if not self.landed and t_s - self._contact_since >= LAND_DETECT_S:
                self.landed = True
                self._landed_since = t_s
                self._event("landed")
                if self.armed:
                    self._say(SEV_INFO, "Landing detected")
                self.landing = False
                if self.traj is not None and self.traj.kind not in ("takeoff",):
                    self.traj = None
        else:
            self._contact_since = None
            if self.landed:
                self.landed = False
                self._took_off_since_arm = True
        if not self.armed:
            self.last_sp = None
            self._last_cmd = np.full(self.n, MOTOR_STOP)
            return self._last_cmd
        # --- auto-disarm
        if self.landed:
            ld = p("COM_DISARM_LAND")
            pf = p("COM_DISARM_PRFLT")
            flying_intent = self.traj is not None and self.traj.kind == "takeoff"
            if self._took_off_since_arm and ld >= 0 and t_s - self._landed_since >= ld and not flying_intent:
                self.disarm(reason="auto disarm after landing")
                return self.step(t_s, est, ground_contact)
            if not self._took_off_since_arm and pf >= 0 and t_s - self._armed_at >= pf and not flying_intent:
                self.disarm(reason="auto disarm: no takeoff")
                return self.step(t_s, est, ground_contact)
        # --- mode logic
        mode = self.mode
        if mode == MODE.AUTO_TAKEOFF:
            if self.traj is not None and self.traj.kind == "takeoff" and self.traj.done(t_s):
                end = self.traj.end
                if abs(est.pos[2] - end[2]) < 0.5:
                    self._set_mode(MODE.AUTO_LOITER)
                    self.traj = Hold(end, self.last_sp.yaw if self.last_sp else NAN)
                    self._event("takeoff_complete", altitude_m=-end[2])
        elif mode == MODE.AUTO_MISSION:
            self._mission_step()
        elif mode == MODE.AUTO_RTL:
            if self.traj is not None:
                self._rtl_step()
        elif mode == MODE.OFFBOARD:
            if not self._offboard_fresh():
                self._say(SEV_WARNING, "Offboard setpoints lost: holding position")
                self._event("offboard_lost")
                self.hold()
            else:
                pos, vel, yaw, yr = self._ob_sp
                if yaw != yaw:
                    yaw = self._ob_yaw_hold if yr != yr else NAN
                self.traj = VelocityHold(pos, vel, yaw, yr,
                                         kind="position" if any(v == v for v in pos) else "velocity")
        if self.landed and (self.traj is None or self.traj.kind not in ("takeoff",)) and not (
                mode == MODE.OFFBOARD and self.traj is not None):
            # armed on the ground with nothing to fly: idle
            self.last_sp = None
            self.controller.reset()
            self._last_cmd = np.zeros(self.n)
            return self._last_cmd
        if self.traj is None:
            self.traj = self._brake()
        pos, vel, acc, yaw, yr = self.traj.sample(t_s)
        sp = Setpoint(pos, vel, acc, yaw, yr)
        self.last_sp = sp
        if not drive:
            if not self._idle_controller:
                self.controller.reset()
                self._idle_controller = True
            return self._last_cmd
        self._idle_controller = False
        self._last_cmd = self.controller.update(self.dt, est, sp)
        return self._last_cmd

    def path_target(self, time_us: int) -> PathTarget:
        """The current trajectory setpoint for the SensorFrame (no truth in it)."""
        sp = self.last_sp
        if sp is None or self.traj is None:
            kind = "idle"
            return PathTarget(time_us, kind)
        kind = self.traj.kind
        if self.mode == MODE.AUTO_MISSION and kind not in ("takeoff", "land", "rtl"):
            kind = "mission"
        tgt = PathTarget(time_us, kind, np.array(sp.pos), np.array(sp.vel), sp.yaw,
                         mission_seq=self.mission_current if self.mode == MODE.AUTO_MISSION else -1)
        orb = self.traj.second if isinstance(self.traj, _Chain) else self.traj
        if isinstance(orb, Orbit):
            tgt.kind = "orbit"
            tgt.orbit_center_N_m = np.array(orb.center)
            tgt.orbit_radius_m = orb.radius
            tgt.orbit_speed_m_s = orb.speed
        return tgt

    @property
    def orbit_params(self):
        orb = self.traj.second if isinstance(self.traj, _Chain) else self.traj
        return orb if isinstance(orb, Orbit) else None


class _Chain:
    """A transfer segment followed by a second trajectory (e.g. onto an orbit)."""

    def __init__(self, first, second):
        self.first = first
        self.second = second
        self.kind = second.kind
        self.end = None

    def sample(self, t: float):
        if t < self.second.t0:
            return self.first.sample(t)
        return self.second.sample(t)

    def done(self, t: float) -> bool:
        return t >= self.second.t0 and self.second.done(t)
