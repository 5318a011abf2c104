"""The plant autopilot's navigator (PX4's navigator and flight tasks): what to fly.

Take-off, land, hold, goto/reposition, orbit, RTL, missions (:mod:`sitl_plant.nav_mission`),
offboard setpoints and follow target each turn into a time-based trajectory of
:mod:`sitl_plant.trajectory` in ``AutopilotState.traj``; :meth:`Navigator.setpoint` samples it once per tick for the
controller. Home, the geofence's zones, rally points, the region of interest and speed
changes live here because the trajectories are built from them. Whether the vehicle may be
armed, which mode it is in when things go wrong, and when it has landed are the
:mod:`sitl_plant.commander`'s.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from hexcore.messages import PathTarget
from hexcore.px4 import MODE

from .autopilot_state import (
    MAV_RESULT,
    MAX_RANGE_M,
    NAN,
    SEV_INFO,
    SEV_WARNING,
    AutopilotState,
    CommandResult,
    ok,
)
from .controller import Setpoint
from .follow_target import FollowConfig, FollowTarget, TargetEstimate
from .geofence import Geofence
from .nav_mission import MissionRunner
from .nav_offboard import OffboardInput, OffboardTarget
from .trajectory import Brake, Descent, Hold, Orbit, Segment, YawRamp

__all__ = ["Navigator", "MAX_RANGE_M", "ALT_ABOVE_HOME_MAX_M", "HOME_ALT_RANGE_M"]

# MAV_CMD_DO_ORBIT's yaw behaviours (param3)
_YAW_TO_CENTER = mavlink.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TO_CIRCLE_CENTER
_YAW_UNCONTROLLED = mavlink.ORBIT_YAW_BEHAVIOUR_UNCONTROLLED
_YAW_TANGENT = mavlink.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TANGENT_TO_CIRCLE
_YAW_RC = mavlink.ORBIT_YAW_BEHAVIOUR_RC_CONTROLLED  # no sticks in SITL: flown uncontrolled
_YAW_BEHAVIOURS = range(mavlink.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TO_CIRCLE_CENTER, _YAW_RC + 1)

#: Heights above home (m) a command may ask for.
ALT_ABOVE_HOME_MAX_M = 10_000.0
#: How far (m) above or below the flat ground a home set with DO_SET_HOME may be (a roof).
HOME_ALT_RANGE_M = 500.0


class Navigator:
    """Trajectories for the flying modes; :meth:`update` once per tick, then :meth:`setpoint`."""

    def __init__(self, state: AutopilotState):
        self.s = state
        proj = state.proj
        # home: where RTL returns and what relative altitudes refer to. The local frame's
        # origin (projection) stays where the vehicle started; DO_SET_HOME moves home only.
        self.home_ned = (0.0, 0.0, 0.0)
        self.home_geo = (proj.lat0_deg, proj.lon0_deg, proj.alt0_m)
        self.ground_alt_m = proj.alt0_m  # flat terrain at the origin's altitude
        # geofence, rally points, region of interest, speed changes
        self.geofence = Geofence()
        self.fence_enabled = True
        self.rally_ned: list[tuple[float, float, float]] = []
        self.roi_ned = None
        self._cruise_override = None  # DO_CHANGE_SPEED (m/s) for auto modes, None = param
        self.missions = MissionRunner(state, self)
        # offboard
        self.offboard = OffboardInput(state)
        self._ob_yaw_hold = NAN
        # follow target: the target estimate runs whatever the mode (as PX4's estimator)
        self.follow_target_est = TargetEstimate()
        self._follow_lost_said = False
        # RTL / takeoff phases
        self._rtl_phase = None
        self._rtl_dest = (0.0, 0.0, 0.0)
        self._rtl_loiter_until = None
        self._takeoff_target = None

    # ------------------------------------------------------------------ helpers
    def cur_pos(self):
        """Where the setpoint is now (continuity), else the estimate."""
        s = self.s
        sp = s.last_sp
        if sp is not None and all(v == v for v in sp.pos):
            return sp.pos
        if s.est is None:
            return (0.0, 0.0, 0.0)
        if sp is not None:
            return tuple(sp.pos[i] if sp.pos[i] == sp.pos[i] else s.est.pos[i] for i in range(3))
        return s.est.pos

    def segment(self, a, b, yaw_target=NAN, kind="position", speed=None) -> Segment:
        s, p = self.s, self.s.p
        if speed is None:
            speed = self._cruise_override
        v = min(speed, p("MPC_XY_VEL_MAX")) if speed is not None else p("MPC_XY_CRUISE")
        if yaw_target != yaw_target and self.roi_ned is not None and kind in ("mission",
                                                                               "position"):
            # a region of interest turns the nose towards it (PX4 multicopter ROI)
            yaw_target = math.atan2(self.roi_ned[1] - b[1], self.roi_ned[0] - b[0])
        yaw0 = s.yaw_now()
        yr = YawRamp(s.t, yaw0, yaw_target if yaw_target == yaw_target else yaw0,
                     math.radians(p("MPC_YAWRAUTO_MAX")))
        return Segment(s.t, a, b, v, p("MPC_Z_VEL_MAX_UP"), p("MPC_Z_VEL_MAX_DN"),
                       p("MPC_ACC_HOR"), min(p("MPC_ACC_UP_MAX"), p("MPC_ACC_DOWN_MAX")),
                       yaw=yr, kind=kind)

    def brake(self, from_state: bool = False):
        """Hold trajectory that brakes from the current motion (PX4 Hold on entry).

        It starts from the last setpoint where that is finite, as PX4's flight tasks do on
        activation (``FlightTaskAuto::activate``: the previous task's setpoint, the state
        where it is NaN), so that a mode switch is smooth. ``from_state`` starts from the
        estimate instead: for a setpoint this autopilot did not fly (the companion's
        override had the motors, and the vehicle may be metres and seconds away from it)."""
        s = self.s
        if s.est is None:
            return Hold((0.0, 0.0, 0.0))
        yaw = s.yaw_now()
        sp = None if from_state else s.last_sp
        if sp is not None and all(v == v for v in sp.pos) and all(v == v for v in sp.vel):
            p0, v0 = sp.pos, sp.vel
        else:
            p0, v0 = s.est.pos, s.est.vel
        return Brake(s.t, p0, v0, s.p("MPC_ACC_HOR"), yaw, jerk=s.p("MPC_JERK_AUTO"))

    def descent(self, kind="land") -> Descent:
        s, p = self.s, self.s.p
        xy = self.cur_pos()
        h = -s.est.pos[2] if s.est is not None else 0.0
        return Descent(s.t, xy, h, p("MPC_Z_VEL_MAX_DN"), p("MPC_LAND_SPEED"),
                       p("MPC_LAND_ALT2"), p("MPC_ACC_DOWN_MAX"), s.yaw_now(), kind=kind)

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
        if self.fence_enabled and not self.fence_ok(tgt):
            return f"{what}: target outside the geofence"
        return ""

    # ------------------------------------------------------------------ geofence
    def fence_ok(self, pos) -> bool:
        """Whether ``pos`` (NED) is inside the geofence (zones and GF_MAX_* around home)."""
        p = self.s.p
        return self.geofence.inside(pos, self.home_ned, p("GF_MAX_HOR_DIST"), p("GF_MAX_VER_DIST"))

    @property
    def fence_active(self) -> bool:
        p = self.s.p
        return self.fence_enabled and (self.geofence.has_zones or p("GF_MAX_HOR_DIST") > 0
                                       or p("GF_MAX_VER_DIST") > 0)

    def set_geofence(self, fence: Geofence) -> CommandResult:
        """Replace the geofence (zones already in local NED metres)."""
        self.geofence = fence
        return ok()

    # ------------------------------------------------------------------ take-off, land, hold
    def takeoff(self, altitude_m=None) -> CommandResult:
        s = self.s
        alt = s.p("MIS_TAKEOFF_ALT") if altitude_m is None or altitude_m != altitude_m else altitude_m
        try:
            alt = float(alt)
        except (TypeError, ValueError):
            return s.denied(f"takeoff altitude {altitude_m!r} is not a number")
        if not math.isfinite(alt) or not 0.5 <= alt <= 1000.0:
            return s.denied(f"takeoff altitude {alt} m outside [0.5, 1000] m")
        if not s.armed:
            return s.denied("not armed")
        if not s.landed:
            return s.denied("already in the air")
        self.start_takeoff(alt)
        s.set_mode(MODE.AUTO_TAKEOFF)
        return ok()

    def start_takeoff(self, alt_m: float) -> None:
        """Climb to ``alt_m`` above home (home may have been moved up or down)."""
        s, p = self.s, self.s.p
        e = s.est.pos if s.est is not None else (0.0, 0.0, 0.0)
        a = (e[0], e[1], e[2])
        b = (e[0], e[1], self.home_ned[2] - alt_m)
        yaw = s.est_yaw()
        s.traj = Segment(s.t, a, b, 1.0, p("MPC_TKO_SPEED"), p("MPC_Z_VEL_MAX_DN"),
                         1.0, p("MPC_ACC_UP_MAX") * 0.5, yaw=YawRamp(s.t, yaw, yaw, 1.0),
                         kind="takeoff")
        self._takeoff_target = alt_m
        s.last_sp = None
        s.controller.reset()
        s.say(SEV_INFO, f"Takeoff to {alt_m:.1f} m")

    def land(self) -> CommandResult:
        s = self.s
        if not s.armed:
            return s.denied("not armed")
        if s.landed:
            s.set_mode(MODE.AUTO_LAND)
            return ok("already landed")
        s.traj = self.descent()
        s.landing = True
        s.set_mode(MODE.AUTO_LAND)
        s.say(SEV_INFO, "Landing at current position")
        return ok()

    def take_back(self) -> None:
        """The motors come back from the companion's override: brake to a hold from the
        vehicle's estimated position and velocity (not from the setpoint the navigator kept
        advancing meanwhile: after the companion flew a failure through an orbit that was
        metres away, and braking from it tilted to MPC_TILTMAX_AIR, issue 10), except in a
        landing, which goes on descending from where the vehicle is (a hold there hovered a
        metre up in AUTO_LAND for good, issue 10)."""
        s = self.s
        if not s.armed or s.traj is None:
            return
        if s.landing or s.traj.kind == "land":
            s.traj = self.descent(kind=s.traj.kind)
            s.landing = True
        else:
            s.traj = self.brake(from_state=True)

    def hold(self, mode=MODE.AUTO_LOITER) -> CommandResult:
        s = self.s
        s.set_mode(mode)
        s.landing = False
        if s.armed and not s.landed:
            s.traj = self.brake()
        else:
            s.traj = None
        return ok()

    def goto(self, pos_N_m, yaw_rad: float = NAN, speed_m_s: float | None = None) -> CommandResult:
        s = self.s
        try:
            pos = tuple(float(v) for v in pos_N_m)
        except (TypeError, ValueError):
            return s.denied("goto position must be 3 numbers")
        if len(pos) != 3 or any(math.isinf(v) for v in pos) or (yaw_rad == yaw_rad and math.isinf(yaw_rad)):
            return s.denied("goto position must be 3 finite numbers (NaN keeps an axis)")
        if not s.armed or s.landed:
            return s.denied("not flying: take off first")
        cur = self.cur_pos()
        tgt = tuple(pos[i] if pos[i] == pos[i] else cur[i] for i in range(3))
        why = self._check_target(tgt, "goto")
        if why:
            return s.denied(why)
        if speed_m_s is not None and not (math.isfinite(speed_m_s) and speed_m_s > 0):
            return s.denied("goto speed must be > 0 m/s")
        s.landing = False
        s.traj = self.segment(cur, tgt, yaw_rad, speed=speed_m_s)
        s.set_mode(MODE.AUTO_LOITER)
        return ok()

    # ------------------------------------------------------------------ orbit
    def orbit(self, center_N_m, radius_m: float, speed_m_s: float, yaw_behaviour: int = 0) -> CommandResult:
        s, p = self.s, self.s.p
        if not s.armed or s.landed:
            return s.denied("not flying: take off first")
        try:
            c = [float(v) for v in center_N_m]
            radius_m = float(radius_m)
            speed_m_s = float(speed_m_s)
            yb = int(yaw_behaviour)
        except (TypeError, ValueError):
            return s.denied("orbit parameters must be numbers")
        if len(c) != 3 or any(math.isinf(v) for v in c):
            return s.denied("orbit centre must be 3 numbers (NaN: current position)")
        cur_orbit = s.traj if (s.mode == MODE.ORBIT and isinstance(s.traj, Orbit)) else None
        if radius_m != radius_m or radius_m == 0.0:
            if cur_orbit is None:
                return s.denied("orbit radius missing")
            radius_m = cur_orbit.radius
        if not 1.0 <= abs(radius_m) <= p("MC_ORBIT_RAD_MAX"):
            return s.denied(f"orbit radius {abs(radius_m):g} m outside [1, {p('MC_ORBIT_RAD_MAX'):g}] m")
        if speed_m_s != speed_m_s:
            speed_m_s = cur_orbit.speed if cur_orbit is not None else 1.0
        speed = abs(speed_m_s)
        if math.isinf(speed):
            return s.denied("orbit speed must be finite")
        vmax = p("MPC_XY_VEL_MAX")
        # centripetal limit: the tilt the controller may use, with margin
        a_max = 0.7 * s.af.gravity_m_s2 * math.tan(math.radians(p("MPC_TILTMAX_AIR")))
        v_lim = min(vmax, math.sqrt(a_max * abs(radius_m)))
        if speed > v_lim:
            s.say(SEV_WARNING, f"orbit speed limited to {v_lim:.1f} m/s")
            speed = v_lim
        if yb not in _YAW_BEHAVIOURS:
            return s.denied(f"orbit yaw behaviour {yb} unknown (0..4)")
        est = s.est.pos
        ref = cur_orbit.center if cur_orbit is not None else (est[0], est[1], self.cur_pos()[2])
        center = tuple(c[i] if c[i] == c[i] else ref[i] for i in range(3))
        why = self._check_target(center, "orbit")
        if why:
            return s.denied(why)
        r = abs(radius_m)
        dn, de = est[0] - center[0], est[1] - center[1]
        theta0 = math.atan2(de, dn) if math.hypot(dn, de) > 1e-3 else 0.0
        if cur_orbit is not None:
            theta0 = cur_orbit.angle(s.t)
        on_circle = (center[0] + r * math.cos(theta0), center[1] + r * math.sin(theta0), center[2])
        init_yaw = s.est_yaw()
        orbit = Orbit(s.t, center, math.copysign(r, radius_m), speed, theta0,
                      0.5 * p("MPC_ACC_HOR"), _YAW_UNCONTROLLED if yb == _YAW_RC else yb, init_yaw)
        cur = self.cur_pos()
        dist = math.dist(cur, on_circle)
        s.landing = False
        if dist > 0.3 and cur_orbit is None:
            if yb == _YAW_TO_CENTER:
                yaw_t = math.atan2(center[1] - on_circle[1], center[0] - on_circle[0])
            elif yb == _YAW_TANGENT:
                yaw_t = theta0 + math.copysign(math.pi / 2, radius_m)
            else:
                yaw_t = NAN
            seg = self.segment(cur, on_circle, yaw_t, kind="orbit")
            orbit.t0 = s.t + seg.T
            orbit.t0 = max(orbit.t0, seg.yaw.t0 + seg.yaw.T if seg.yaw else orbit.t0)
            s.traj = _Chain(seg, orbit)
        else:
            s.traj = orbit
        self._orbit = orbit
        s.set_mode(MODE.ORBIT)
        return ok()

    @property
    def orbit_params(self):
        traj = self.s.traj
        orb = traj.second if isinstance(traj, _Chain) else traj
        return orb if isinstance(orb, Orbit) else None

    # ------------------------------------------------------------------ RTL
    def return_to_launch(self) -> CommandResult:
        s = self.s
        if not s.armed:
            return s.denied("not armed")
        if s.landed:
            return s.denied("landed: nothing to return from")
        self.start_rtl()
        s.set_mode(MODE.AUTO_RTL)
        s.say(SEV_INFO, "RTL: returning to launch")
        return ok()

    def _rtl_destination(self):
        """Home or the closest rally point (PX4 RTL_TYPE 0), horizontally from here."""
        cur = self.cur_pos()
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
        p = self.s.p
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

    def start_rtl(self) -> None:
        s = self.s
        cur = self.cur_pos()
        dest, dist = self._rtl_destination()
        self._rtl_dest = dest
        cur_h = -(cur[2] - dest[2])
        h = self.rtl_return_altitude(dist, dest, cur_h)
        self._rtl_phase = "climb"
        self._rtl_loiter_until = None
        s.landing = False
        s.traj = self.segment(cur, (cur[0], cur[1], dest[2] - h), kind="rtl")

    def rtl_step(self) -> None:
        s, p = self.s, self.s.p
        dest = self._rtl_dest
        if self._rtl_phase == "climb" and s.traj.done(s.t):
            e = s.traj.end
            self._rtl_phase = "return"
            s.traj = self.segment(e, (dest[0], dest[1], e[2]), kind="rtl")
        elif self._rtl_phase == "return" and s.traj.done(s.t):
            e = s.traj.end
            d_alt = p("RTL_DESCEND_ALT")
            self._rtl_phase = "descend"
            if -(e[2] - dest[2]) > d_alt:
                s.traj = self.segment(e, (dest[0], dest[1], dest[2] - d_alt), kind="rtl")
        elif self._rtl_phase == "descend" and s.traj.done(s.t):
            delay = p("RTL_LAND_DELAY")
            if self._rtl_loiter_until is None:
                self._rtl_loiter_until = s.t + delay if delay >= 0 else math.inf
                if delay < 0:
                    s.say(SEV_INFO, "RTL: loitering (RTL_LAND_DELAY -1)")
            if s.t >= self._rtl_loiter_until:
                self._rtl_phase = "land"
                s.traj = self.descent(kind="rtl")
                s.landing = True

    def set_rally_points(self, points_N_m) -> CommandResult:
        pts = [tuple(float(v) for v in p) for p in points_N_m]
        if any(len(p) != 3 or not all(map(math.isfinite, p)) for p in pts):
            return self.s.denied("rally points must be finite NED positions")
        self.rally_ned = pts
        return ok()

    # ------------------------------------------------------------------ offboard
    def start_offboard(self) -> CommandResult:
        s = self.s
        if not self.offboard.fresh():
            return s.denied("no offboard setpoint received within COM_OF_LOSS_T",
                            MAV_RESULT.TEMPORARILY_REJECTED)
        self._ob_yaw_hold = s.yaw_now()
        s.landing = False
        s.set_mode(MODE.OFFBOARD)
        return ok()

    # ------------------------------------------------------------------ follow target
    def follow_target_update(self, pos_N_m, vel_N_m_s=None) -> None:
        """One FOLLOW_TARGET (local NED position, velocity if the sender knows it)."""
        self.follow_target_est.update(self.s.t, pos_N_m, vel_N_m_s, self.s.p("FLW_TGT_RS"))

    def start_follow_target(self) -> CommandResult:
        """AUTO_FOLLOW_TARGET: fly FLW_TGT_DST from the target at FLW_TGT_FA, FLW_TGT_HT up."""
        s = self.s
        if not s.armed or s.landed:
            return s.denied("follow target needs the vehicle in the air: take off first",
                            MAV_RESULT.TEMPORARILY_REJECTED)
        est = s.est
        vel = tuple(est.vel) if est is not None else (0.0, 0.0, 0.0)
        yaw = s.yaw_now()
        s.landing = False
        s.set_mode(MODE.AUTO_FOLLOW_TARGET)
        s.traj = FollowTarget(s.t, self.cur_pos(), vel, yaw, self.home_ned,
                              self.follow_target_est, lambda: FollowConfig.from_params(s.p))
        self._follow_lost_said = False
        if self.follow_target_est.lost(s.t):
            self._follow_lost_said = True
            s.say(SEV_INFO, "Follow target: waiting for the target's position, holding")
        return ok()

    def _follow_step(self) -> None:
        s = self.s
        lost = self.follow_target_est.lost(s.t)
        if lost and not self._follow_lost_said:
            s.say(SEV_WARNING, "Follow target lost: holding the last follow point")
            s.event("follow_target_lost")
        elif not lost and self._follow_lost_said:
            s.say(SEV_INFO, "Follow target acquired")
        self._follow_lost_said = lost

    # ------------------------------------------------------------------ home, ROI, speed
    def set_home(self, ned=None) -> CommandResult:
        """DO_SET_HOME: home here (``ned`` None) or at a NED point on the ground or above."""
        s = self.s
        if ned is None:
            if s.est is None:
                return s.denied("no position estimate yet")
            ned = s.est.pos
        try:
            pos = tuple(float(v) for v in ned)
        except (TypeError, ValueError):
            return s.denied("home must be 3 numbers")
        if len(pos) != 3 or not all(map(math.isfinite, pos)):
            return s.denied("home must be 3 finite numbers")
        if math.hypot(pos[0], pos[1]) > MAX_RANGE_M:
            return s.denied(f"home more than {MAX_RANGE_M / 1000:g} km from the origin")
        if abs(pos[2]) > HOME_ALT_RANGE_M:
            return s.denied(f"home altitude {-pos[2]:.4g} m from the ground outside "
                            f"±{HOME_ALT_RANGE_M:g} m")
        self.home_ned = pos
        lat, lon, alt = s.proj.to_geodetic(*pos)
        self.home_geo = (float(lat), float(lon), float(alt))
        s.event("home", north_m=pos[0], east_m=pos[1], down_m=pos[2])
        s.say(SEV_INFO, "Home position set")
        return ok()

    def change_speed(self, speed_m_s: float) -> CommandResult:
        """DO_CHANGE_SPEED: horizontal speed of auto modes (-1 no change, -2 default)."""
        s = self.s
        try:
            v = float(speed_m_s)
        except (TypeError, ValueError):
            return s.denied("speed must be a number")
        if v == -1.0:
            return ok("speed unchanged")
        if v == -2.0:
            self._cruise_override = None
            self.missions.speed_m_s = None
            return ok()
        vmax = s.p("MPC_XY_VEL_MAX")
        if not (math.isfinite(v) and 0.0 < v <= 1000.0):
            return s.denied(f"speed {v:g} m/s outside (0, 1000] (-1 no change, -2 default)")
        if v > vmax:
            s.say(SEV_WARNING, f"speed limited to MPC_XY_VEL_MAX {vmax:g} m/s")
            v = vmax
        self._cruise_override = v
        if s.mode == MODE.AUTO_MISSION:
            self.missions.speed_m_s = v
        return ok()

    def set_roi(self, ned=None) -> CommandResult:
        """Point the nose at a location in auto modes (None clears it)."""
        if ned is None:
            self.roi_ned = None
            return ok()
        pos = tuple(float(v) for v in ned)
        if len(pos) != 3 or not all(map(math.isfinite, pos)) or \
                math.hypot(pos[0], pos[1]) > MAX_RANGE_M:
            return self.s.denied("ROI must be a finite position within range")
        self.roi_ned = pos
        return ok()

    # ------------------------------------------------------------------ per tick
    def update(self, t_s: float, est) -> None:
        """Advance the current mode's trajectory (phases, mission items, offboard).

        In OFFBOARD the setpoint is fresh: the commander has handled a stale one first."""
        s = self.s
        mode = s.mode
        if mode == MODE.AUTO_TAKEOFF:
            if s.traj is not None and s.traj.kind == "takeoff" and s.traj.done(t_s):
                end = s.traj.end
                if abs(est.pos[2] - end[2]) < 0.5:
                    s.set_mode(MODE.AUTO_LOITER)
                    s.traj = Hold(end, s.last_sp.yaw if s.last_sp else NAN)
                    s.event("takeoff_complete", altitude_m=-end[2])
        elif mode == MODE.AUTO_MISSION:
            self.missions.step()
        elif mode == MODE.AUTO_RTL:
            if s.traj is not None:
                self.rtl_step()
        elif mode == MODE.AUTO_FOLLOW_TARGET:
            self._follow_step()
        elif mode == MODE.OFFBOARD:
            s.traj = self.offboard.target(self._ob_yaw_hold)

    def setpoint(self, t_s: float, mode) -> Setpoint | None:
        """This tick's setpoint, or None when armed on the ground with nothing to fly.

        ``mode`` is the mode this tick's logic started in (before :meth:`update`)."""
        s = self.s
        if s.landed and (s.traj is None or s.traj.kind not in ("takeoff",)) and not (
                mode == MODE.OFFBOARD and s.traj is not None):
            return None
        if s.traj is None:
            if mode == MODE.AUTO_LAND or (mode == MODE.AUTO_RTL and self._rtl_phase == "land"):
                # in the air in a landing mode (lifted off again after a landing was detected,
                # or the land trajectory was dropped): keep descending, never hold (PX4's land
                # task descends until the land detector says landed)
                s.traj = self.descent()
                s.landing = True
            else:
                s.traj = self.brake()
        if isinstance(s.traj, OffboardTarget):
            return s.traj.setpoint()
        pos, vel, acc, yaw, yr = s.traj.sample(t_s)
        return Setpoint(pos, vel, acc, yaw, yr)

    def path_target(self, time_us: int) -> PathTarget:
        """The current trajectory setpoint for the SensorFrame (no truth in it)."""
        s = self.s
        sp = s.last_sp
        if sp is None or s.traj is None:
            kind = "idle"
            return PathTarget(time_us, kind)
        kind = s.traj.kind
        if s.mode == MODE.AUTO_MISSION and kind not in ("takeoff", "land", "rtl"):
            kind = "mission"
        tgt = PathTarget(time_us, kind, np.array(sp.pos), np.array(sp.vel), sp.yaw,
                         mission_seq=self.missions.mission_current if s.mode == MODE.AUTO_MISSION else -1)
        orb = self.orbit_params
        if orb is not None:
            tgt.kind = "orbit"
            tgt.orbit_center_N_m = np.array(orb.center)
            tgt.orbit_radius_m = orb.radius
            tgt.orbit_speed_m_s = orb.speed
        return tgt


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
