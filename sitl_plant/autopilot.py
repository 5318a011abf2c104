"""PX4-like onboard autopilot: arming, modes, take-off, hold, goto, orbit, missions, RTL,
land, offboard, land detection and auto-disarm. No MAVLink here: the link layer calls these
methods and turns :class:`CommandResult` into COMMAND_ACKs.

Split as PX4 splits it: :class:`sitl_plant.commander.Commander` decides whether the vehicle
may fly and in which mode (arming, mode switches, land detection, auto-disarm, failsafes);
:class:`sitl_plant.navigator.Navigator` decides what it flies (take-off, missions, orbit,
RTL, goto, offboard setpoints, follow target). Both share one
:class:`sitl_plant.autopilot_state.AutopilotState`. :class:`Autopilot` is the façade the
vehicle and the tests use: it runs one tick in PX4's order (land detector, commander,
navigator, controller) and forwards the rest.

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

import functools

import numpy as np

from hexcore.airframe import Airframe
from hexcore.frames import LocalProjection
from hexcore.messages import MOTOR_STOP
from hexcore.px4 import MODE, MODE_NAMES

from .autopilot_state import (
    MAV_CMD,
    MAV_LANDED_STATE,
    MAV_RESULT,
    SEV_CRITICAL,
    SEV_INFO,
    SEV_NOTICE,
    SEV_WARNING,
    AutopilotState,
    CommandResult,
    mode_name,
)
from .commander import Commander
from .controller import AutopilotCascade, Estimate
from .geofence import Geofence
from .nav_mission import MissionItem, MissionRunner
from .nav_offboard import OffboardInput
from .navigator import Navigator
from .params import ParamStore

__all__ = [
    "Autopilot", "CommandResult", "MissionItem", "MAV_RESULT", "MODE", "MODE_NAMES",
    "MAV_LANDED_STATE", "MAV_CMD", "mode_name",
    "SEV_INFO", "SEV_NOTICE", "SEV_WARNING", "SEV_CRITICAL",
]


def _attr(part: str, name: str) -> property:
    """Attribute ``name`` of ``self.<part>`` (state, commander, navigator, missions,
    offboard), read and written through the façade."""
    return property(lambda self: getattr(getattr(self, part), name),
                    lambda self, v: setattr(getattr(self, part), name, v))


def _call(part: str, fn):
    """A method of ``self.<part>``, with ``fn``'s signature and docstring."""
    name = fn.__name__

    @functools.wraps(fn)
    def forward(self, *args, **kwargs):
        return getattr(getattr(self, part), name)(*args, **kwargs)
    return forward


class Autopilot:
    """Mode logic and setpoint generation; call :meth:`step` once per control tick."""

    def __init__(self, af: Airframe, params: ParamStore, projection: LocalProjection,
                 dt_s: float):
        self.dt = dt_s
        self.n = af.n_rotors
        self.state = AutopilotState(af, params, projection, AutopilotCascade(af, params))
        self.navigator = Navigator(self.state)
        self.commander = Commander(self.state, self.navigator)
        self.missions = self.navigator.missions
        self.offboard = self.navigator.offboard
        self._last_cmd = np.full(self.n, MOTOR_STOP)
        self._idle_controller = False  # True while the companion's override drives the motors
        self._thrust_N = 0.0  # collective thrust the controller commanded last tick

    # ------------------------------------------------------------------ shared state
    af = _attr("state", "af")
    params = _attr("state", "params")
    proj = _attr("state", "proj")
    controller = _attr("state", "controller")
    t = _attr("state", "t")
    est = _attr("state", "est")
    armed = _attr("state", "armed")
    mode = _attr("state", "mode")
    traj = _attr("state", "traj")
    last_sp = _attr("state", "last_sp")
    landing = _attr("state", "landing")
    counters = _attr("state", "counters")
    pop_statustexts = _call("state", AutopilotState.pop_statustexts)
    pop_events = _call("state", AutopilotState.pop_events)
    _denied = _call("state", AutopilotState.denied)

    # ------------------------------------------------------------------ commander
    land_detector = _attr("commander", "land_detector")
    landed = _attr("commander", "landed")
    landed_state = property(lambda self: self.commander.landed_state)
    crashed = _attr("commander", "crashed")
    fence_breached = _attr("commander", "fence_breached")
    _took_off_since_arm = _attr("commander", "_took_off_since_arm")
    arm = _call("commander", Commander.arm)
    disarm = _call("commander", Commander.disarm)
    set_mode = _call("commander", Commander.set_mode)

    # ------------------------------------------------------------------ navigator
    home_ned = _attr("navigator", "home_ned")
    home_geo = _attr("navigator", "home_geo")
    ground_alt_m = _attr("navigator", "ground_alt_m")
    geofence = _attr("navigator", "geofence")
    fence_enabled = _attr("navigator", "fence_enabled")
    fence_active = property(lambda self: self.navigator.fence_active)
    rally_ned = _attr("navigator", "rally_ned")
    roi_ned = _attr("navigator", "roi_ned")
    follow_target_est = _attr("navigator", "follow_target_est")
    orbit_params = property(lambda self: self.navigator.orbit_params)
    _cruise_override = _attr("navigator", "_cruise_override")
    _rtl_phase = _attr("navigator", "_rtl_phase")
    takeoff = _call("navigator", Navigator.takeoff)
    land = _call("navigator", Navigator.land)
    take_back = _call("navigator", Navigator.take_back)
    hold = _call("navigator", Navigator.hold)
    goto = _call("navigator", Navigator.goto)
    orbit = _call("navigator", Navigator.orbit)
    return_to_launch = _call("navigator", Navigator.return_to_launch)
    rtl_return_altitude = _call("navigator", Navigator.rtl_return_altitude)
    follow_target_update = _call("navigator", Navigator.follow_target_update)
    start_follow_target = _call("navigator", Navigator.start_follow_target)
    set_rally_points = _call("navigator", Navigator.set_rally_points)
    set_home = _call("navigator", Navigator.set_home)
    change_speed = _call("navigator", Navigator.change_speed)
    set_roi = _call("navigator", Navigator.set_roi)
    path_target = _call("navigator", Navigator.path_target)

    # ------------------------------------------------------------------ navigator: missions
    mission = _attr("missions", "mission")
    mission_current = _attr("missions", "mission_current")
    mission_finished = _attr("missions", "mission_finished")
    _mission_speed = _attr("missions", "speed_m_s")
    set_mission = _call("missions", MissionRunner.set_mission)
    set_mission_current = _call("missions", MissionRunner.set_mission_current)
    start_mission = _call("missions", MissionRunner.start_mission)
    land_start = _call("missions", MissionRunner.land_start)
    pause_continue = _call("missions", MissionRunner.pause_continue)
    pop_mission_reached = _call("missions", MissionRunner.pop_mission_reached)

    # ------------------------------------------------------------------ navigator: offboard
    _ob_sp = _attr("offboard", "latest")
    set_offboard_setpoint = _call("offboard", OffboardInput.set_offboard_setpoint)
    set_offboard_attitude = _call("offboard", OffboardInput.set_offboard_attitude)
    set_offboard_rates = _call("offboard", OffboardInput.set_offboard_rates)

    # ------------------------------------------------------------------ both
    def set_geofence(self, fence: Geofence) -> CommandResult:
        """Replace the geofence (zones already in local NED metres); no breach yet."""
        res = self.navigator.set_geofence(fence)
        self.commander.fence_breached = False
        return res

    # ------------------------------------------------------------------ per tick
    def step(self, t_s: float, est: Estimate, drive: bool = True,
             motor_cmd: np.ndarray | None = None) -> np.ndarray:
        """Advance the mode logic to time t_s and return the normalised motor commands.

        ``drive=False`` (the companion's override has the motors): modes, land detection and
        setpoints advance as usual, but the attitude/rate loops and the mixer are not run and
        the last command is returned; the controller is reset so that it starts clean if the
        motors come back to it. ``motor_cmd`` is then the command the motors are getting (the
        override's): the land detector reads its collective thrust."""
        s, cmdr, nav = self.state, self.commander, self.navigator
        s.t = t_s
        s.est = est
        # --- land detector (PX4's: thrust, estimate and descent setpoint; no truth)
        cmdr.detect_landing(t_s, est, self._thrust_N, None if drive else motor_cmd)
        if not s.armed:
            s.last_sp = None
            self._thrust_N = 0.0
            self._last_cmd = np.full(self.n, MOTOR_STOP)
            return self._last_cmd
        # --- commander: auto-disarm, failsafes
        if cmdr.auto_disarm(t_s):
            return self.step(t_s, est, drive, motor_cmd)
        cmdr.check_geofence(est.pos)
        mode = s.mode
        if mode == MODE.OFFBOARD and not nav.offboard.fresh():
            cmdr.offboard_lost()
        else:
            # --- navigator: the mode's trajectory
            nav.update(t_s, est)
        sp = nav.setpoint(t_s, mode)
        if sp is None:
            # armed on the ground with nothing to fly: idle
            s.last_sp = None
            s.controller.reset()
            self._last_cmd = np.zeros(self.n)
            self._thrust_N = 0.0
            return self._last_cmd
        s.last_sp = sp
        # --- controller
        if not drive:
            if not self._idle_controller:
                s.controller.reset()
                self._idle_controller = True
            return self._last_cmd
        self._idle_controller = False
        ld = cmdr.land_detector
        if s.landing and (ld.ground_contact or ld.maybe_landed):
            # PX4's limit_thrust_during_landing: on ground contact in a descent, thrust to
            # zero (motors idle) and the integrators reset; this is what lets the detector
            # go on to "maybe landed" and "landed"
            s.controller.reset()
            self._last_cmd = np.zeros(self.n)
            self._thrust_N = 0.0
            return self._last_cmd
        self._last_cmd = s.controller.update(self.dt, est, sp)
        self._thrust_N = s.controller.last_thrust_N
        return self._last_cmd
