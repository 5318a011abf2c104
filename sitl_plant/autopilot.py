"""PX4-like onboard autopilot: arming, modes, take-off, hold, goto, orbit, missions, RTL,
land, offboard, land detection and auto-disarm. No MAVLink here: the link layer calls these
methods and turns :class:`CommandResult` into COMMAND_ACKs.

Modes use PX4's custom-mode numbers (``main``, ``sub``); PX4 reports an orbit as
POSCTL/ORBIT (3, 1), which this autopilot does too. Setpoints come from the time-based
trajectories of :mod:`sitl_plant.trajectory`; the cascade of :mod:`sitl_plant.controller`
flies them on the estimate of :mod:`sitl_plant.estimate`. The autopilot has no motor-failure
handling.

Landing is detected as PX4 does (:mod:`sitl_plant.land_detector`): from the collective thrust
being commanded, the estimate's velocity and roll/pitch rates and the trajectory's descent
setpoint; never from the physics' ground contact. The autopilot reads no truth besides its
noisy estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from hexcore.airframe import Airframe
from hexcore.frames import LocalProjection
from hexcore.messages import MOTOR_STOP, PathTarget
from hexcore.px4 import MODE, MODE_NAMES, PX4_MAIN

from .autopilot_state import (
    MAV_CMD,
    MAV_LANDED_STATE,
    MAV_RESULT,
    NAN,
    SEV_CRITICAL,
    SEV_INFO,
    SEV_NOTICE,
    SEV_WARNING,
    CommandResult,
    deny,
    mode_name,
    ok,
)
from .controller import ATTITUDE, CASCADE, RATES, AutopilotCascade, Estimate, Setpoint
from .follow_target import FollowConfig, FollowTarget, TargetEstimate
from .geofence import Geofence
from .land_detector import LandDetector, LandDetectorInput
from .params import ParamStore
from .trajectory import Brake, Descent, Hold, Orbit, Segment, YawRamp

__all__ = [
    "Autopilot", "CommandResult", "MissionItem", "MAV_RESULT", "MODE", "MODE_NAMES",
    "MAV_LANDED_STATE", "MAV_CMD", "mode_name",
    "SEV_INFO", "SEV_NOTICE", "SEV_WARNING", "SEV_CRITICAL",
]

_NAV_FLOWN = (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_LOITER_UNLIM, MAV_CMD.NAV_LOITER_TIME,
              MAV_CMD.NAV_RETURN_TO_LAUNCH, MAV_CMD.NAV_LAND, MAV_CMD.NAV_TAKEOFF)


_NON_AUTO_MAIN = frozenset(PX4_MAIN.values()) - {PX4_MAIN["AUTO"]}
_STICK_MODES = (MODE.MANUAL, MODE.ALTCTL, MODE.ACRO, MODE.STABILIZED)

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
#: How far (m) a commanded position may be from the local-frame origin: the plant's world is
#: a flat local tangent plane (docs/plant.md), and a target beyond this is refused.
MAX_RANGE_M = 100_000.0
#: Heights above home (m) a command may ask for.
ALT_ABOVE_HOME_MAX_M = 10_000.0
#: How far (m) above or below the flat ground a home set with DO_SET_HOME may be (a roof).
HOME_ALT_RANGE_M = 500.0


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


class Autopilot:
    """Mode logic and setpoint generation; call :meth:`step` once per control tick."""

    def __init__(self, af: Airframe, params: ParamStore, projection: LocalProjection,
                 dt_s: float):
        self.af = af
        self.params = params
        self.proj = projection
        self.dt = dt_s
        self.controller = AutopilotCascade(af, params)
        self.n = af.n_rotors
        self.armed = False
        self.mode = MODE.AUTO_LOITER
        self.traj = None
        self.land_detector = LandDetector(params, landed=True)
        self._landed = True
        self._landed_since = 0.0
        self._armed_at = 0.0
        self._took_off_since_arm = False
        self.crashed = False
        self.t = 0.0
        self.est: Estimate | None = None
        self._statustexts: list[tuple[int, str]] = []
        self._events: list[tuple[str, dict]] = []
        self.counters = {"commands_denied": 0, "offboard_setpoints": 0,
                         "offboard_rejected": 0, "mission_items_ignored": 0,
                         "geofence_breaches": 0}
        # home: where RTL returns and what relative altitudes refer to. The local frame's
        # origin (projection) stays where the vehicle started; DO_SET_HOME moves home only.
        self.home_ned = (0.0, 0.0, 0.0)
        self.home_geo = (projection.lat0_deg, projection.lon0_deg, projection.alt0_m)
        self.ground_alt_m = projection.alt0_m  # flat terrain at the origin's altitude
        # geofence, rally points, region of interest, speed changes
        self.geofence = Geofence()
        self.fence_enabled = True
        self.fence_breached = False
        self.rally_ned: list[tuple[float, float, float]] = []
        self.roi_ned = None
        self._cruise_override = None  # DO_CHANGE_SPEED (m/s) for auto modes, None = param
        self._jumps_done: dict[int, int] = {}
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
        # follow target: the target estimate runs whatever the mode (as PX4's estimator)
        self.follow_target_est = TargetEstimate()
        self._follow_lost_said = False
        # RTL / takeoff phases
        self._rtl_phase = None
        self._rtl_dest = (0.0, 0.0, 0.0)
        self._rtl_loiter_until = None
        self._takeoff_target = None
        self.last_sp: Setpoint | None = None
        self.landing = False
        self._last_cmd = np.full(self.n, MOTOR_STOP)
        self._idle_controller = False  # True while the companion's override drives the motors
        self._thrust_N = 0.0  # collective thrust the controller commanded last tick
        self._kf = af.kf_N_per_rpm2
        self._w_min = af.motor.omega_min_rpm
        self._w_span = af.motor.omega_max_rpm - af.motor.omega_min_rpm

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
        return deny(reason, code)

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

    def _yaw_now(self) -> float:
        """The yaw to carry on from: the last setpoint's, else the estimate's (0 without one)."""
        sp = self.last_sp
        if sp is not None and sp.yaw == sp.yaw:  # NaN: no yaw in the setpoint
            return sp.yaw
        return self._est_yaw()

    def _set_mode(self, mode) -> None:
        mode = tuple(mode)
        if mode != self.mode:
            old = self.mode
            self.mode = mode
            self._event("mode", old=mode_name(old), new=mode_name(mode))
            self._say(SEV_INFO, f"mode {mode_name(mode)}")

    def _segment(self, a, b, yaw_target=NAN, kind="position", speed=None) -> Segment:
        p = self._p
        if speed is None:
            speed = self._cruise_override
        v = min(speed, p("MPC_XY_VEL_MAX")) if speed is not None else p("MPC_XY_CRUISE")
        if yaw_target != yaw_target and self.roi_ned is not None and kind in ("mission",
                                                                               "position"):
            # a region of interest turns the nose towards it (PX4 multicopter ROI)
            yaw_target = math.atan2(self.roi_ned[1] - b[1], self.roi_ned[0] - b[0])
        yaw0 = self._yaw_now()
        yr = YawRamp(self.t, yaw0, yaw_target if yaw_target == yaw_target else yaw0,
                     math.radians(p("MPC_YAWRAUTO_MAX")))
        return Segment(self.t, a, b, v, p("MPC_Z_VEL_MAX_UP"), p("MPC_Z_VEL_MAX_DN"),
                       p("MPC_ACC_HOR"), min(p("MPC_ACC_UP_MAX"), p("MPC_ACC_DOWN_MAX")),
                       yaw=yr, kind=kind)

    def _brake(self):
        """Hold trajectory that brakes from the current motion (PX4 Hold on entry)."""
        if self.est is None:
            return Hold((0.0, 0.0, 0.0))
        yaw = self._yaw_now()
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
        yaw = self._yaw_now()
        return Descent(self.t, xy, h, p("MPC_Z_VEL_MAX_DN"), p("MPC_LAND_SPEED"),
                       p("MPC_LAND_ALT2"), p("MPC_ACC_DOWN_MAX"), yaw, kind=kind)

    # ------------------------------------------------------------------ commands
    def arm(self) -> CommandResult:
        if self.crashed:
            return self._denied("vehicle crashed: arming refused")
        if self.armed:
            return ok("already armed")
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
        return ok()

    def disarm(self, force: bool = False, reason: str = "external command") -> CommandResult:
        if not self.armed:
            return ok("already disarmed")
        if not self.landed and not force:
            return self._denied("in air: disarm needs force (motors stop, the vehicle falls)")
        self.armed = False
        self.traj = None
        self.landing = False
        self._event("disarm", reason=reason, forced=bool(force and not self.landed))
        self._say(SEV_INFO, f"Disarmed by {reason}")
        return ok()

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
        return ok()

    def _start_takeoff(self, alt_m: float) -> None:
        """Climb to ``alt_m`` above home (home may have been moved up or down)."""
        e = self.est.pos if self.est is not None else (0.0, 0.0, 0.0)
        a = (e[0], e[1], e[2])
        b = (e[0], e[1], self.home_ned[2] - alt_m)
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
            return ok("already landed")
        self.traj = self._descent()
        self.landing = True
        self._set_mode(MODE.AUTO_LAND)
        self._say(SEV_INFO, "Landing at current position")
        return ok()

    def take_back(self) -> None:
        """The motors come back from the companion's override: brake to a hold from the
        current motion, except in a landing, which goes on descending from where the vehicle
        is (a hold there hovered a metre up in AUTO_LAND for good, issue 10)."""
        if not self.armed or self.traj is None:
            return
        if self.landing or self.traj.kind == "land":
            self.traj = self._descent(kind=self.traj.kind)
            self.landing = True
        else:
            self.traj = self._brake()

    def hold(self, mode=MODE.AUTO_LOITER) -> CommandResult:
        self._set_mode(mode)
        self.landing = False
        if self.armed and not self.landed:
            self.traj = self._brake()
        else:
            self.traj = None
        return ok()

    def goto(self, pos_N_m, yaw_rad: float = NAN, speed_m_s: float | None = None) -> CommandResult:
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
        why = self._check_target(tgt, "goto")
        if why:
            return self._denied(why)
        if speed_m_s is not None and not (math.isfinite(speed_m_s) and speed_m_s > 0):
            return self._denied("goto speed must be > 0 m/s")
        self.landing = False
        self.traj = self._segment(cur, tgt, yaw_rad, speed=speed_m_s)
        self._set_mode(MODE.AUTO_LOITER)
        return ok()

    def _check_target(self, tgt, what: str) -> str:
        """'' if a NED target is one the vehicle may fly to, else the reason."""
        if not all(math.isfinite(v) for v in tgt):
            return f"{what}: target not finite"
        if math.hypot(tgt[0], tgt[1]) > MAX_RANGE_M:
            return (f"{what}: target {math.hypot(tgt[0], tgt[1]) / 1000:.3g} km away "
                    f"(limit {MAX_RANGE_M / 1000:g} km)")
        h_home = -(tgt[2] - self.home_ned[2])
        if tgt[2] > 0.0:
            return f"{what}: altitude {-tgt[2]:.1f} m is below the ground"
        if h_home > ALT_ABOVE_HOME_MAX_M:
            return f"{what}: altitude {h_home:.3g} m above home (limit {ALT_ABOVE_HOME_MAX_M:g} m)"
        if self.fence_enabled and not self._fenceok(tgt):
            return f"{what}: target outside the geofence"
        return ""

    def _fenceok(self, pos) -> bool:
        p = self._p
        return self.geofence.inside(pos, self.home_ned, p("GF_MAX_HOR_DIST"), p("GF_MAX_VER_DIST"))

    @property
    def fence_active(self) -> bool:
        p = self._p
        return self.fence_enabled and (self.geofence.has_zones or p("GF_MAX_HOR_DIST") > 0
                                       or p("GF_MAX_VER_DIST") > 0)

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
        why = self._check_target(center, "orbit")
        if why:
            return self._denied(why)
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
        return ok()

    def return_to_launch(self) -> CommandResult:
        if not self.armed:
            return self._denied("not armed")
        if self.landed:
            return self._denied("landed: nothing to return from")
        self._start_rtl()
        self._set_mode(MODE.AUTO_RTL)
        self._say(SEV_INFO, "RTL: returning to launch")
        return ok()

    def _rtl_destination(self):
        """Home or the closest rally point (PX4 RTL_TYPE 0), horizontally from here."""
        cur = self._cur_pos()
        best = self.home_ned
        d_best = math.hypot(cur[0] - best[0], cur[1] - best[1])
        for r in self.rally_ned:
            d = math.hypot(cur[0] - r[0], cur[1] - r[1])
            if d < d_best:
                best, d_best = r, d
        return best, d_best

    def rtl_return_altitude(self, dist_m: float, dest, cur_h_m: float) -> float:
        """Return height above the destination (m), as PX4 computes it.

        Far away (beyond ``RTL_MIN_DIST``): ``RTL_RETURN_ALT``. Closer: the height of the
        cone of half-angle ``RTL_CONE_ANG`` above the destination, at least twice
        ``NAV_ACC_RAD`` (inside the acceptance radius: twice the distance), at most
        ``RTL_RETURN_ALT``. Never lower than the vehicle already is.
        """
        p = self._p
        ret = p("RTL_RETURN_ALT")
        acc = p("NAV_ACC_RAD")
        cone = p("RTL_CONE_ANG")
        if dist_m <= acc:
            h = 2.0 * dist_m
        else:
            h = ret
            if dist_m <= p("RTL_MIN_DIST") and cone > 0:
                ang = math.radians(min(max(cone, 1.0), 89.0))
                h = min(max(dist_m / math.tan(ang), 2.0 * acc), ret)
            h = max(h, 2.0 * acc)
        return max(h, cur_h_m)

    def _start_rtl(self) -> None:
        cur = self._cur_pos()
        dest, dist = self._rtl_destination()
        self._rtl_dest = dest
        cur_h = -(cur[2] - dest[2])
        h = self.rtl_return_altitude(dist, dest, cur_h)
        self._rtl_phase = "climb"
        self._rtl_loiter_until = None
        self.landing = False
        self.traj = self._segment(cur, (cur[0], cur[1], dest[2] - h), kind="rtl")

    def _rtl_step(self) -> None:
        p = self._p
        dest = self._rtl_dest
        if self._rtl_phase == "climb" and self.traj.done(self.t):
            e = self.traj.end
            self._rtl_phase = "return"
            self.traj = self._segment(e, (dest[0], dest[1], e[2]), kind="rtl")
        elif self._rtl_phase == "return" and self.traj.done(self.t):
            e = self.traj.end
            d_alt = p("RTL_DESCEND_ALT")
            self._rtl_phase = "descend"
            if -(e[2] - dest[2]) > d_alt:
                self.traj = self._segment(e, (dest[0], dest[1], dest[2] - d_alt), kind="rtl")
        elif self._rtl_phase == "descend" and self.traj.done(self.t):
            delay = p("RTL_LAND_DELAY")
            if self._rtl_loiter_until is None:
                self._rtl_loiter_until = self.t + delay if delay >= 0 else math.inf
                if delay < 0:
                    self._say(SEV_INFO, "RTL: loitering (RTL_LAND_DELAY -1)")
            if self.t >= self._rtl_loiter_until:
                self._rtl_phase = "land"
                self.traj = self._descent(kind="rtl")
                self.landing = True

    # ------------------------------------------------------------------ offboard
    def set_offboard_setpoint(self, pos_N_m=None, vel_N_m_s=None, yaw_rad=NAN,
                              yaw_rate_rad_s=NAN, acc_N_m_s2=None) -> bool:
        """A position/velocity/acceleration setpoint (NaN components: not set).

        PX4's rules (PositionControl's input check): every axis needs a position, a velocity
        or an acceleration; north and east are set together; an axis with neither position
        nor velocity flies its acceleration alone. Infinite values are refused.
        """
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
            acc = vec(acc_N_m_s2)
            yaw = float(yaw_rad)
            yr = float(yaw_rate_rad_s)
        except (TypeError, ValueError):
            self.counters["offboard_rejected"] += 1
            return False
        vals = pos + vel + acc + (yaw, yr)
        ok = not any(math.isinf(v) for v in vals)
        for part in (pos, vel, acc):
            if (part[0] == part[0]) != (part[1] == part[1]):
                ok = False  # north without east (or the reverse)
        acc_only = 0
        for i in range(3):
            has_pv = pos[i] == pos[i] or vel[i] == vel[i]
            if not has_pv:
                if acc[i] != acc[i]:
                    ok = False
                else:
                    acc_only |= 1 << i
        if not ok:
            self.counters["offboard_rejected"] += 1
            return False
        self._ob_sp = ("cascade", pos, vel, acc, yaw, yr, acc_only)
        self._ob_time = self.t
        self.counters["offboard_setpoints"] += 1
        return True

    def set_offboard_attitude(self, q_NB, thrust: float, yaw_rate_rad_s: float = NAN) -> bool:
        """PX4 offboard attitude: a unit quaternion (w, x, y, z) and thrust in [0, 1]."""
        try:
            q = tuple(float(v) for v in q_NB)
            th = float(thrust)
            yr = float(yaw_rate_rad_s)
        except (TypeError, ValueError):
            q, th, yr = (), NAN, NAN
        nq = math.sqrt(sum(v * v for v in q)) if len(q) == 4 and all(map(math.isfinite, q)) \
            else NAN
        if not (abs(nq - 1.0) <= 0.1 and math.isfinite(th) and 0.0 <= th <= 1.0
                and not math.isinf(yr)):
            self.counters["offboard_rejected"] += 1
            return False
        self._ob_sp = ("attitude", tuple(v / nq for v in q), th, yr)
        self._ob_time = self.t
        self.counters["offboard_setpoints"] += 1
        return True

    def set_offboard_rates(self, rates_B_rad_s, thrust: float) -> bool:
        """PX4 offboard body rates (rad/s, FRD) and thrust in [0, 1]."""
        try:
            r = tuple(float(v) for v in rates_B_rad_s)
            th = float(thrust)
        except (TypeError, ValueError):
            r, th = (), NAN
        lim = math.radians(1800.0)
        if not (len(r) == 3 and all(math.isfinite(v) and abs(v) <= lim for v in r)
                and math.isfinite(th) and 0.0 <= th <= 1.0):
            self.counters["offboard_rejected"] += 1
            return False
        self._ob_sp = ("rates", r, th)
        self._ob_time = self.t
        self.counters["offboard_setpoints"] += 1
        return True

    def _offboard_lost(self) -> None:
        """COM_OBL_RC_ACT (no sticks in SITL: the position-mode choices hold)."""
        self._say(SEV_WARNING, "Offboard setpoints lost: failsafe")
        self._event("offboard_lost")
        act = int(self._p("COM_OBL_RC_ACT"))
        self._ob_sp = None
        if act == 3 and not self.landed:
            if self.return_to_launch().ok:
                return
        elif act == 4 and not self.landed:
            if self.land().ok:
                return
        elif act == 6:
            self.disarm(force=True, reason="offboard loss: terminate")
            return
        elif act == 7:
            if self.disarm(force=False, reason="offboard loss").ok:
                return
        # 0/1/2 (position/altitude/manual) need sticks; without RC PX4 falls back to Hold
        self.hold()

    # ------------------------------------------------------------------ follow target
    def follow_target_update(self, pos_N_m, vel_N_m_s=None) -> None:
        """One FOLLOW_TARGET (local NED position, velocity if the sender knows it)."""
        self.follow_target_est.update(self.t, pos_N_m, vel_N_m_s, self._p("FLW_TGT_RS"))

    def start_follow_target(self) -> CommandResult:
        """AUTO_FOLLOW_TARGET: fly FLW_TGT_DST from the target at FLW_TGT_FA, FLW_TGT_HT up."""
        if not self.armed or self.landed:
            return self._denied("follow target needs the vehicle in the air: take off first",
                                MAV_RESULT.TEMPORARILY_REJECTED)
        est = self.est
        vel = tuple(est.vel) if est is not None else (0.0, 0.0, 0.0)
        yaw = self._yaw_now()
        self.landing = False
        self._set_mode(MODE.AUTO_FOLLOW_TARGET)
        self.traj = FollowTarget(self.t, self._cur_pos(), vel, yaw, self.home_ned,
                                 self.follow_target_est, lambda: FollowConfig.from_params(self._p))
        self._follow_lost_said = False
        if self.follow_target_est.lost(self.t):
            self._follow_lost_said = True
            self._say(SEV_INFO, "Follow target: waiting for the target's position, holding")
        return ok()

    def _follow_step(self) -> None:
        lost = self.follow_target_est.lost(self.t)
        if lost and not self._follow_lost_said:
            self._say(SEV_WARNING, "Follow target lost: holding the last follow point")
            self._event("follow_target_lost")
        elif not lost and self._follow_lost_said:
            self._say(SEV_INFO, "Follow target acquired")
        self._follow_lost_said = lost

    def _offboard_fresh(self) -> bool:
        return self._ob_sp is not None and self.t - self._ob_time <= self._p("COM_OF_LOSS_T")

    def _start_offboard(self) -> CommandResult:
        if not self._offboard_fresh():
            return self._denied("no offboard setpoint received within COM_OF_LOSS_T",
                                MAV_RESULT.TEMPORARILY_REJECTED)
        self._ob_yaw_hold = self._yaw_now()
        self.landing = False
        self._set_mode(MODE.OFFBOARD)
        return ok()

    # ------------------------------------------------------------------ missions
    def set_mission(self, items) -> CommandResult:
        """Replace the mission (checked whole; the link layer checked each field first)."""
        items = list(items)
        n = len(items)
        for i, it in enumerate(items):
            if not isinstance(it, MissionItem):
                return self._denied(f"mission item {i} is not a MissionItem")
            if it.seq != i:
                return self._denied(f"mission item {i} has seq {it.seq}")
            c = it.command
            if c < 80 and c not in _NAV_FLOWN:
                return self._denied(f"mission item {i}: command {c} unsupported", MAV_RESULT.UNSUPPORTED)
            vals = (it.param1, it.param2, it.param3, it.x, it.y, it.z)
            if any(not math.isfinite(float(v)) for v in vals) or math.isinf(float(it.param4)):
                return self._denied(f"mission item {i}: non-finite value")
            positional = c in (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_LOITER_UNLIM,
                               MAV_CMD.NAV_LOITER_TIME, MAV_CMD.NAV_TAKEOFF, MAV_CMD.NAV_LAND,
                               MAV_CMD.DO_SET_ROI_LOCATION)
            if positional and it.frame not in (*_POSITION_FRAMES, FRAME_LOCAL_NED):
                if not (c == MAV_CMD.NAV_LAND and it.frame == FRAME_MISSION):
                    return self._denied(f"mission item {i}: frame {it.frame} unsupported",
                                        MAV_RESULT.UNSUPPORTED)
            if positional and it.frame in _POSITION_FRAMES:
                if not (-90 <= it.x <= 90 and -180 <= it.y <= 180):
                    return self._denied(f"mission item {i}: latitude/longitude out of range")
                if (it.x, it.y) != (0.0, 0.0):
                    ned = self.proj.to_ned(it.x, it.y, self.proj.alt0_m)
                    if not math.hypot(float(ned[0]), float(ned[1])) <= MAX_RANGE_M:
                        return self._denied(f"mission item {i}: more than "
                                            f"{MAX_RANGE_M / 1000:g} km from home")
            if c == MAV_CMD.DO_JUMP and not 0 <= int(it.param1) < n:
                return self._denied(f"mission item {i}: jump target {it.param1:g} does not exist")
        self.mission = items
        self.mission_current = 0
        self.mission_finished = False
        self._mission_phase = None
        self._jumps_done = {}
        if self.mode == MODE.AUTO_MISSION and self.armed and not self.landed:
            self.traj = self._brake()
        return ok()

    def set_geofence(self, fence: Geofence) -> CommandResult:
        """Replace the geofence (zones already in local NED metres)."""
        self.geofence = fence
        self.fence_breached = False
        return ok()

    def set_rally_points(self, points_N_m) -> CommandResult:
        pts = [tuple(float(v) for v in p) for p in points_N_m]
        if any(len(p) != 3 or not all(map(math.isfinite, p)) for p in pts):
            return self._denied("rally points must be finite NED positions")
        self.rally_ned = pts
        return ok()

    def set_home(self, ned=None) -> CommandResult:
        """DO_SET_HOME: home here (``ned`` None) or at a NED point on the ground or above."""
        if ned is None:
            if self.est is None:
                return self._denied("no position estimate yet")
            ned = self.est.pos
        try:
            pos = tuple(float(v) for v in ned)
        except (TypeError, ValueError):
            return self._denied("home must be 3 numbers")
        if len(pos) != 3 or not all(map(math.isfinite, pos)):
            return self._denied("home must be 3 finite numbers")
        if math.hypot(pos[0], pos[1]) > MAX_RANGE_M:
            return self._denied(f"home more than {MAX_RANGE_M / 1000:g} km from the origin")
        if abs(pos[2]) > HOME_ALT_RANGE_M:
            return self._denied(f"home altitude {-pos[2]:.4g} m from the ground outside "
                                f"±{HOME_ALT_RANGE_M:g} m")
        self.home_ned = pos
        lat, lon, alt = self.proj.to_geodetic(*pos)
        self.home_geo = (float(lat), float(lon), float(alt))
        self._event("home", north_m=pos[0], east_m=pos[1], down_m=pos[2])
        self._say(SEV_INFO, "Home position set")
        return ok()

    def change_speed(self, speed_m_s: float) -> CommandResult:
        """DO_CHANGE_SPEED: horizontal speed of auto modes (-1 no change, -2 default)."""
        try:
            v = float(speed_m_s)
        except (TypeError, ValueError):
            return self._denied("speed must be a number")
        if v == -1.0:
            return ok("speed unchanged")
        if v == -2.0:
            self._cruise_override = None
            self._mission_speed = None
            return ok()
        vmax = self._p("MPC_XY_VEL_MAX")
        if not (math.isfinite(v) and 0.0 < v <= 1000.0):
            return self._denied(f"speed {v:g} m/s outside (0, 1000] (-1 no change, -2 default)")
        if v > vmax:
            self._say(SEV_WARNING, f"speed limited to MPC_XY_VEL_MAX {vmax:g} m/s")
            v = vmax
        self._cruise_override = v
        if self.mode == MODE.AUTO_MISSION:
            self._mission_speed = v
        return ok()

    def set_roi(self, ned=None) -> CommandResult:
        """Point the nose at a location in auto modes (None clears it)."""
        if ned is None:
            self.roi_ned = None
            return ok()
        pos = tuple(float(v) for v in ned)
        if len(pos) != 3 or not all(map(math.isfinite, pos)) or \
                math.hypot(pos[0], pos[1]) > MAX_RANGE_M:
            return self._denied("ROI must be a finite position within range")
        self.roi_ned = pos
        return ok()

    def land_start(self) -> CommandResult:
        """DO_LAND_START: fly the mission's landing sequence (from its DO_LAND_START item)."""
        idx = next((i for i, it in enumerate(self.mission)
                    if it.command == MAV_CMD.DO_LAND_START), None)
        if idx is None:
            return self._denied("no DO_LAND_START item in the mission", MAV_RESULT.FAILED)
        if not self.armed or self.landed:
            return self._denied("not flying")
        self.set_mission_current(idx)
        return self.start_mission()

    def pause_continue(self, resume: bool) -> CommandResult:
        """DO_PAUSE_CONTINUE: 0 holds where it is, 1 continues the mission."""
        if resume:
            if not self.mission:
                return self._denied("no mission to continue")
            return self.start_mission()
        if not self.armed or self.landed:
            return self._denied("not flying")
        return self.hold()

    def set_mission_current(self, seq: int) -> CommandResult:
        if not 0 <= int(seq) < max(len(self.mission), 1):
            return self._denied(f"mission item {seq} does not exist")
        self.mission_current = int(seq)
        self.mission_finished = False
        self._mission_phase = None
        return ok()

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
            alt = self.ground_alt_m + it.z
        else:
            alt = self.home_geo[2] + it.z
        ned = self.proj.to_ned(it.x, it.y, alt)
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
                alt = max(self.home_ned[2] - tgt[2], p("MIS_TAKEOFF_ALT"))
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
        if ph == "land_approach":
            if self.traj.done(self.t):
                self.traj = self._descent(kind="land")
                self.landing = True
                self._mission_phase = "land"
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
        if c >= 80:  # DO_* / CONDITION_* items (and NAV_DELAY, which has no position)
            if c == MAV_CMD.NAV_DELAY:
                # hold where the last item left the vehicle for param1 seconds (PX4)
                if self.traj is None or not self.traj.done(self.t):
                    self.traj = self._brake()
                self._hold_until = self.t + max(it.param1, 0.0)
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
                    self._mission_speed = min(it.param2, p("MPC_XY_VEL_MAX"))
                elif it.param2 == -2.0:
                    self._mission_speed = None
            elif c == MAV_CMD.DO_SET_HOME:
                if round(it.param1) == 1:
                    self.set_home(None)
                else:
                    self.set_home(self._item_target(it, cur))
            elif c in (MAV_CMD.DO_SET_ROI_LOCATION, MAV_CMD.DO_SET_ROI):
                if c == MAV_CMD.DO_SET_ROI and round(it.param1) != 3:
                    self.set_roi(None)
                else:
                    self.set_roi(self._item_target(it, cur))
            elif c == MAV_CMD.DO_SET_ROI_NONE:
                self.set_roi(None)
            elif c == MAV_CMD.DO_LAND_START:
                pass  # a marker: where DO_LAND_START (the command) starts the mission
            else:
                # payload items (camera, gimbal, servo, ...): this vehicle has none
                self.counters["mission_items_ignored"] += 1
                self._event("mission_item_skipped", seq=it.seq, command=c)
                self._say(SEV_INFO, f"Mission item {it.seq}: command {c} skipped (no payload)")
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
                self._start_takeoff(self.home_ned[2] - tgt[2])
            else:
                self.traj = self._segment(cur, tgt, yaw, kind="mission")
            self._mission_phase = "fly"
        elif c in (MAV_CMD.NAV_WAYPOINT, MAV_CMD.NAV_LOITER_TIME, MAV_CMD.NAV_LOITER_UNLIM):
            tgt = self._item_target(it, cur)
            self.traj = self._segment(cur, tgt, yaw, kind="mission", speed=self._mission_speed)
            self._mission_phase = "fly"
        elif c == MAV_CMD.NAV_LAND:
            if it.frame in _POSITION_FRAMES and (it.x, it.y) != (0.0, 0.0):
                tgt = self._item_target(it, cur)
                if math.hypot(tgt[0] - cur[0], tgt[1] - cur[1]) > p("NAV_ACC_RAD"):
                    # fly to the landing point at the current height, then land
                    self.traj = self._segment(cur, (tgt[0], tgt[1], cur[2]), kind="mission",
                                              speed=self._mission_speed)
                    self._mission_phase = "land_approach"
                    return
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
            return ok("already in that mode")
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
        if mode == MODE.AUTO_FOLLOW_TARGET:
            return self.start_follow_target()
        if mode == MODE.ORBIT:
            return self._denied("orbit needs MAV_CMD_DO_ORBIT (centre, radius, speed)")
        if mode in _STICK_MODES:
            if self.armed and not self.landed:
                return self._denied(f"{mode_name(mode)} needs RC sticks; there are none in SITL")
            self._set_mode(mode)
            self.traj = None
            return ok()
        return self._denied(f"mode {mode} unsupported", MAV_RESULT.UNSUPPORTED)

    def _fence_breach(self) -> None:
        """GF_ACTION on the transition from inside to outside the fence (as PX4)."""
        act = int(self._p("GF_ACTION"))
        self.counters["geofence_breaches"] += 1
        names = {0: "none", 1: "warning", 2: "hold", 3: "return", 4: "terminate", 5: "land"}
        self._event("geofence_breach", action=names.get(act, str(act)))
        if act == 0:
            return
        self._say(SEV_CRITICAL, "Geofence violated" + ("" if act == 1 else
                                                       f": {names.get(act, act)}"))
        if act == 2:
            self.hold()
        elif act == 3:
            self.return_to_launch()
        elif act == 4:
            self.disarm(force=True, reason="geofence: terminate")
        elif act == 5:
            self.land()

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
    def step(self, t_s: float, est: Estimate, drive: bool = True,
             motor_cmd: np.ndarray | None = None) -> np.ndarray:
        """Advance the mode logic to time t_s and return the normalised motor commands.

        ``drive=False`` (the companion's override has the motors): modes, land detection and
        setpoints advance as usual, but the attitude/rate loops and the mixer are not run and
        the last command is returned; the controller is reset so that it starts clean if the
        motors come back to it. ``motor_cmd`` is then the command the motors are getting (the
        override's): the land detector reads its collective thrust."""
        self.t = t_s
        self.est = est
        p = self._p
        # --- land detector (PX4's: thrust, estimate and descent setpoint; no truth)
        self._detect_landing(t_s, est, None if drive else motor_cmd)
        if not self.armed:
            self.last_sp = None
            self._thrust_N = 0.0
            self._last_cmd = np.full(self.n, MOTOR_STOP)
            return self._last_cmd
        # --- auto-disarm
        if self.landed:
            ld = p("COM_DISARM_LAND")
            pf = p("COM_DISARM_PRFLT")
            flying_intent = self.traj is not None and self.traj.kind == "takeoff"
            if self._took_off_since_arm and ld >= 0 and t_s - self._landed_since >= ld and not flying_intent:
                self.disarm(reason="auto disarm after landing")
                return self.step(t_s, est, drive, motor_cmd)
            if not self._took_off_since_arm and pf >= 0 and t_s - self._armed_at >= pf and not flying_intent:
                self.disarm(reason="auto disarm: no takeoff")
                return self.step(t_s, est, drive, motor_cmd)
        # --- geofence
        if not self.landed and self.fence_active:
            inside = self._fenceok(est.pos)
            if not inside and not self.fence_breached:
                self._fence_breach()
            self.fence_breached = not inside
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
        elif mode == MODE.AUTO_FOLLOW_TARGET:
            self._follow_step()
        elif mode == MODE.OFFBOARD:
            if not self._offboard_fresh():
                self._offboard_lost()
            else:
                self.traj = _OffboardTarget(self._ob_sp, self._ob_yaw_hold)
        if self.landed and (self.traj is None or self.traj.kind not in ("takeoff",)) and not (
                mode == MODE.OFFBOARD and self.traj is not None):
            # armed on the ground with nothing to fly: idle
            self.last_sp = None
            self.controller.reset()
            self._last_cmd = np.zeros(self.n)
            self._thrust_N = 0.0
            return self._last_cmd
        if self.traj is None:
            if mode == MODE.AUTO_LAND or (mode == MODE.AUTO_RTL and self._rtl_phase == "land"):
                # in the air in a landing mode (lifted off again after a landing was detected,
                # or the land trajectory was dropped): keep descending, never hold (PX4's land
                # task descends until the land detector says landed)
                self.traj = self._descent()
                self.landing = True
            else:
                self.traj = self._brake()
        if isinstance(self.traj, _OffboardTarget):
            sp = self.traj.setpoint()
        else:
            pos, vel, acc, yaw, yr = self.traj.sample(t_s)
            sp = Setpoint(pos, vel, acc, yaw, yr)
        self.last_sp = sp
        if not drive:
            if not self._idle_controller:
                self.controller.reset()
                self._idle_controller = True
            return self._last_cmd
        self._idle_controller = False
        ld = self.land_detector
        if self.landing and (ld.ground_contact or ld.maybe_landed):
            # PX4's limit_thrust_during_landing: on ground contact in a descent, thrust to
            # zero (motors idle) and the integrators reset; this is what lets the detector
            # go on to "maybe landed" and "landed"
            self.controller.reset()
            self._last_cmd = np.zeros(self.n)
            self._thrust_N = 0.0
            return self._last_cmd
        self._last_cmd = self.controller.update(self.dt, est, sp)
        self._thrust_N = self.controller.last_thrust_N
        return self._last_cmd

    # ------------------------------------------------------------------ land detection
    @property
    def landed(self) -> bool:
        return self._landed

    @landed.setter
    def landed(self, value: bool) -> None:
        """Set the landed state (a vehicle started in the air); the detector follows."""
        self._landed = bool(value)
        self.land_detector.reset(self._landed)

    def _override_thrust_N(self, cmd) -> float:
        """Collective thrust of normalised motor commands (what ACTUATOR_OUTPUT_STATUS
        reports), assuming every motor delivers what it is told (the autopilot knows no
        failure)."""
        c = np.asarray(cmd, float)
        w = self._w_min + np.clip(c, 0.0, 1.0) * self._w_span
        w = np.where(c == MOTOR_STOP, 0.0, w)
        return float(self._kf @ (w * w))

    def _detect_landing(self, t_s: float, est: Estimate, motor_cmd) -> None:
        p = self._p
        thrust = self._thrust_N if motor_cmd is None else self._override_thrust_N(motor_cmd)
        sp = self.last_sp
        vz_sp = NAN
        climb = True
        if sp is not None:
            if getattr(sp, "mode", CASCADE) != CASCADE:
                climb = False  # offboard attitude/rates: no climb-rate control
            else:
                # the vertical speed the setpoint asks for: its velocity (feed-forward) plus
                # what the position loop adds (a position setpoint below the vehicle descends)
                vz_sp = float(sp.vel[2]) if sp.vel[2] == sp.vel[2] else 0.0
                if sp.pos[2] == sp.pos[2]:
                    vz_sp += p("MPC_Z_P") * (float(sp.pos[2]) - float(est.pos[2]))
                if not (sp.vel[2] == sp.vel[2] or sp.pos[2] == sp.pos[2]):
                    vz_sp = NAN
        ld = self.land_detector
        was = self._landed
        now = ld.update(LandDetectorInput(
            t_s=t_s, armed=self.armed, vel_N_m_s=tuple(est.vel), omega_B_rad_s=tuple(est.omega),
            thrust_N=thrust, thrust_min_N=self.controller.T_min, thrust_hover_N=self.af.weight_N,
            vz_sp_m_s=vz_sp, climb_rate_control=climb))
        if now and not was:
            self._landed = True
            self._landed_since = t_s
            self._event("landed")
            if self.armed:
                self._say(SEV_INFO, "Landing detected")
            self.landing = False
            if self.traj is not None and self.traj.kind not in ("takeoff",):
                self.traj = None
        elif was and not now:
            self._landed = False
            self._took_off_since_arm = True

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


class _OffboardTarget:
    """The latest offboard setpoint as this tick's controller setpoint (see set_offboard_*)."""

    def __init__(self, ob, yaw_hold: float):
        self.ob = ob
        self.end = None
        if ob[0] == "cascade":
            _, pos, vel, acc, yaw, yr, acc_only = ob
            if yaw != yaw:
                yaw = yaw_hold if yr != yr else NAN
            self.kind = ("position" if any(v == v for v in pos) else
                         "velocity" if any(v == v for v in vel) else "acceleration")
            self._sp = Setpoint(pos, vel, tuple(0.0 if a != a else a for a in acc), yaw,
                                0.0 if yr != yr else yr, CASCADE, acc_only)
            self.end = pos
        elif ob[0] == "attitude":
            _, q, th, yr = ob
            self.kind = "attitude"
            self._sp = Setpoint(yaw_rate=0.0 if yr != yr else yr, mode=ATTITUDE, q=q, thrust=th)
        else:
            _, r, th = ob
            self.kind = "rates"
            self._sp = Setpoint(mode=RATES, rates=r, thrust=th)

    def setpoint(self) -> Setpoint:
        return self._sp

    def sample(self, t: float):
        sp = self._sp
        return sp.pos, sp.vel, sp.acc, sp.yaw, sp.yaw_rate

    def done(self, t: float) -> bool:
        return True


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
