"""The plant autopilot's commander (PX4's commander and land detector): may it fly, in which
mode, and what happens when something goes wrong.

Arming and disarming, the mode switch (``set_mode``: which navigator task a PX4 custom mode
starts), land detection (PX4's :mod:`sitl_plant.land_detector`, fed from the thrust being
commanded and the estimate, never from the physics' ground contact), auto-disarm
(COM_DISARM_LAND, COM_DISARM_PRFLT) and the failsafes: geofence breach (GF_ACTION) and
offboard loss (COM_OBL_RC_ACT). The actions themselves (hold, RTL, land) are the
:class:`sitl_plant.navigator.Navigator`'s. No motor-failure handling: the nominal autopilot
knows none. The companion's override arbitration is the vehicle's
(:mod:`sitl_plant.vehicle`), not the commander's.
"""

from __future__ import annotations

import numpy as np

from hexcore.jit import njit
from hexcore.px4 import MODE, PX4_MAIN
from hexcore.wire.motor_command import command_to_rpm_scalar

from .autopilot_state import (
    MAV_LANDED_STATE,
    MAV_RESULT,
    NAN,
    SEV_CRITICAL,
    SEV_INFO,
    SEV_WARNING,
    AutopilotState,
    CommandResult,
    mode_name,
    ok,
)
from .controller import CASCADE
from .land_detector import LandDetector, LandDetectorInput
from .navigator import Navigator

__all__ = ["Commander"]

_NON_AUTO_MAIN = frozenset(PX4_MAIN.values()) - {PX4_MAIN["AUTO"]}
_STICK_MODES = (MODE.MANUAL, MODE.ALTCTL, MODE.ACRO, MODE.STABILIZED)

# PX4's GF_ACTION values
_GF_NONE, _GF_WARN, _GF_HOLD, _GF_RTL, _GF_TERMINATE, _GF_LAND = range(6)
_GF_NAMES = {_GF_NONE: "none", _GF_WARN: "warning", _GF_HOLD: "hold", _GF_RTL: "return",
             _GF_TERMINATE: "terminate", _GF_LAND: "land"}
# PX4's COM_OBL_RC_ACT values this SITL acts on (0/1/2 need RC sticks)
_OBL_RTL, _OBL_LAND, _OBL_TERMINATE, _OBL_DISARM = 3, 4, 6, 7


class Commander:
    """Arming, modes, land detection, auto-disarm and failsafes of one vehicle."""

    def __init__(self, state: AutopilotState, navigator: Navigator):
        self.s = state
        self.nav = navigator
        af = state.af
        self.land_detector = LandDetector(state.params, landed=True)
        self._landed_since = 0.0
        self._armed_at = 0.0
        self._took_off_since_arm = False
        self.crashed = False
        self.fence_breached = False
        self._kf = af.kf_N_per_rpm2
        self._w_range_rpm = (af.motor.omega_min_rpm, af.motor.omega_max_rpm)
        # load (on a fresh checkout: compile) the override-thrust kernel now, not in the
        # plant's first override tick, right after a failure, where it would stall real time
        self._override_thrust_N(np.zeros(self._kf.shape))

    # ------------------------------------------------------------------ arming
    def arm(self) -> CommandResult:
        s = self.s
        if self.crashed:
            return s.denied("vehicle crashed: arming refused")
        if s.armed:
            return ok("already armed")
        if not s.landed:
            return s.denied("not on the ground")
        s.armed = True
        self._armed_at = s.t
        self._took_off_since_arm = False
        s.controller.reset()
        s.traj = None
        s.last_sp = None
        s.event("arm")
        s.say(SEV_INFO, "Armed by external command")
        return ok()

    def disarm(self, force: bool = False, reason: str = "external command") -> CommandResult:
        s = self.s
        if not s.armed:
            return ok("already disarmed")
        if not s.landed and not force:
            return s.denied("in air: disarm needs force (motors stop, the vehicle falls)")
        s.armed = False
        s.traj = None
        s.landing = False
        s.event("disarm", reason=reason, forced=bool(force and not s.landed))
        s.say(SEV_INFO, f"Disarmed by {reason}")
        return ok()

    def auto_disarm(self, t_s: float) -> bool:
        """COM_DISARM_LAND after a landing, COM_DISARM_PRFLT without a take-off; True if it
        disarmed."""
        s, p = self.s, self.s.p
        if not s.landed:
            return False
        ld = p("COM_DISARM_LAND")
        pf = p("COM_DISARM_PRFLT")
        flying_intent = s.traj is not None and s.traj.kind == "takeoff"
        if self._took_off_since_arm and ld >= 0 and t_s - self._landed_since >= ld and not flying_intent:
            self.disarm(reason="auto disarm after landing")
            return True
        if not self._took_off_since_arm and pf >= 0 and t_s - self._armed_at >= pf and not flying_intent:
            self.disarm(reason="auto disarm: no takeoff")
            return True
        return False

    # ------------------------------------------------------------------ modes
    def set_mode(self, main: int, sub: int = 0) -> CommandResult:
        s, nav = self.s, self.nav
        mode = (int(main), int(sub))
        if mode[0] in _NON_AUTO_MAIN and mode != MODE.ORBIT:
            mode = (mode[0], 0)  # sub-mode only meaningful for AUTO (and POSCTL orbit)
        if mode == s.mode and mode not in (MODE.AUTO_MISSION,):
            return ok("already in that mode")
        if mode == MODE.AUTO_LOITER:
            return nav.hold()
        if mode == MODE.POSCTL:
            return nav.hold(MODE.POSCTL)
        if mode == MODE.AUTO_TAKEOFF:
            return nav.takeoff(None)
        if mode == MODE.AUTO_MISSION:
            return nav.missions.start_mission()
        if mode == MODE.AUTO_RTL:
            return nav.return_to_launch()
        if mode == MODE.AUTO_LAND:
            return nav.land()
        if mode == MODE.OFFBOARD:
            return nav.start_offboard()
        if mode == MODE.AUTO_FOLLOW_TARGET:
            return nav.start_follow_target()
        if mode == MODE.ORBIT:
            return s.denied("orbit needs MAV_CMD_DO_ORBIT (centre, radius, speed)")
        if mode in _STICK_MODES:
            if s.armed and not s.landed:
                return s.denied(f"{mode_name(mode)} needs RC sticks; there are none in SITL")
            s.set_mode(mode)
            s.traj = None
            return ok()
        return s.denied(f"mode {mode} unsupported", MAV_RESULT.UNSUPPORTED)

    # ------------------------------------------------------------------ failsafes
    def check_geofence(self, pos_N_m) -> None:
        """GF_ACTION on the transition from inside to outside the fence (as PX4)."""
        if self.s.landed or not self.nav.fence_active:
            return
        inside = self.nav.fence_ok(pos_N_m)
        if not inside and not self.fence_breached:
            self._fence_breach()
        self.fence_breached = not inside

    def _fence_breach(self) -> None:
        s = self.s
        act = int(s.p("GF_ACTION"))
        s.counters["geofence_breaches"] += 1
        s.event("geofence_breach", action=_GF_NAMES.get(act, str(act)))
        if act == _GF_NONE:
            return
        s.say(SEV_CRITICAL, "Geofence violated" + ("" if act == _GF_WARN else
                                                   f": {_GF_NAMES.get(act, act)}"))
        if act == _GF_HOLD:
            self.nav.hold()
        elif act == _GF_RTL:
            self.nav.return_to_launch()
        elif act == _GF_TERMINATE:
            self.disarm(force=True, reason="geofence: terminate")
        elif act == _GF_LAND:
            self.nav.land()

    def offboard_lost(self) -> None:
        """COM_OBL_RC_ACT (no sticks in SITL: the position-mode choices hold)."""
        s, nav = self.s, self.nav
        s.say(SEV_WARNING, "Offboard setpoints lost: failsafe")
        s.event("offboard_lost")
        act = int(s.p("COM_OBL_RC_ACT"))
        nav.offboard.drop()
        if act == _OBL_RTL and not s.landed:
            if nav.return_to_launch().ok:
                return
        elif act == _OBL_LAND and not s.landed:
            if nav.land().ok:
                return
        elif act == _OBL_TERMINATE:
            self.disarm(force=True, reason="offboard loss: terminate")
            return
        elif act == _OBL_DISARM:
            if self.disarm(force=False, reason="offboard loss").ok:
                return
        # 0/1/2 (position/altitude/manual) need sticks; without RC PX4 falls back to Hold
        nav.hold()

    # ------------------------------------------------------------------ land detection
    @property
    def landed(self) -> bool:
        return self.s.landed

    @landed.setter
    def landed(self, value: bool) -> None:
        """Set the landed state (a vehicle started in the air); the detector follows."""
        self.s.landed = bool(value)
        self.land_detector.reset(self.s.landed)

    @property
    def landed_state(self) -> int:
        s = self.s
        if s.landed:
            return MAV_LANDED_STATE.ON_GROUND
        if s.landing:
            return MAV_LANDED_STATE.LANDING
        if s.traj is not None and getattr(s.traj, "kind", "") == "takeoff" and not s.traj.done(s.t):
            return MAV_LANDED_STATE.TAKEOFF
        return MAV_LANDED_STATE.IN_AIR

    def _override_thrust_N(self, cmd) -> float:
        """Collective thrust of normalised motor commands (what ACTUATOR_OUTPUT_STATUS
        reports), assuming every motor delivers what it is told (the autopilot knows no
        failure)."""
        c = np.ascontiguousarray(cmd, dtype=np.float64)
        if c.shape != self._kf.shape:  # the vehicle checked the length: not reached in flight
            raise ValueError(f"{c.size} motor commands for {self._kf.size} motors")
        lo, hi = self._w_range_rpm
        return _thrust_of_commands(c, float(lo), float(hi), self._kf)

    def detect_landing(self, t_s: float, est, thrust_N: float, motor_cmd=None) -> None:
        """One land-detector update. ``thrust_N``: the collective thrust the controller
        commanded last tick; ``motor_cmd``: the override's motor commands when the companion
        has the motors (their thrust is read instead)."""
        s, p = self.s, self.s.p
        thrust = thrust_N if motor_cmd is None else self._override_thrust_N(motor_cmd)
        sp = s.last_sp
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
        was = s.landed
        now = ld.update(LandDetectorInput(
            t_s=t_s, armed=s.armed, vel_N_m_s=tuple(est.vel), omega_B_rad_s=tuple(est.omega),
            thrust_N=thrust, thrust_min_N=s.controller.T_min, thrust_hover_N=s.af.weight_N,
            vz_sp_m_s=vz_sp, climb_rate_control=climb))
        if now and not was:
            s.landed = True
            self._landed_since = t_s
            s.event("landed")
            if s.armed:
                s.say(SEV_INFO, "Landing detected")
            s.landing = False
            if s.traj is not None and s.traj.kind not in ("takeoff",):
                s.traj = None
        elif was and not now:
            s.landed = False
            self._took_off_since_arm = True


@njit
def _thrust_of_commands(cmd, omega_min_rpm, omega_max_rpm, kf_N_per_rpm2):
    """Σ kf ω² of normalised commands (the wire contract's command → speed map), in motor
    order as ``kf @ (w * w)`` sums them (one compiled call instead of four numpy ones)."""
    T = 0.0
    for i in range(cmd.shape[0]):
        w = command_to_rpm_scalar(cmd[i], omega_min_rpm, omega_max_rpm)
        T += kf_N_per_rpm2[i] * (w * w)
    return T
