"""PX4-style multicopter land detector: ground contact → maybe landed → landed.

The autopilot never reads the physics' ground-contact flag (truth); like PX4's
``MulticopterLandDetector`` it infers the landing from what the flight controller knows: the
collective thrust it is commanding, its estimate of the velocity and body rates, and whether
its trajectory asks for a descent. Three stages, each a hysteresis that must hold for a third
of ``LNDMC_TRIG_TIME`` before it becomes true and drops at once when its condition fails:

1. **ground contact** — low thrust (at most ``LOW_THRUST_FRACTION`` of the way from the
   minimum to the hover thrust), no vertical motion (``|v_D| ≤ LNDMC_Z_VEL_MAX``), no
   horizontal motion (``|v_NE| ≤ LNDMC_XY_VEL_MAX``) and, until the vehicle is on the
   ground, a descent asked for by the trajectory (``v_D,sp > DESCENT_VZ_M_S``);
2. **maybe landed** — ground contact held, minimal thrust (``MIN_THRUST_FRACTION`` of that
   range) and no *roll/pitch* rotation (``|ω_xy| ≤ LNDMC_ROT_MAX``). The yaw rate is not
   tested (PX4 does not either): a vehicle with a failed motor lands turning;
3. **landed** — maybe landed held.

While in "maybe landed" the vertical-speed and rotation bounds are widened 2.5× (PX4: the
estimate is disturbed on the ground, by the props' up/down throttling). Disarmed counts as
landed.

The thrust bounds are relative to a **hover-thrust estimate** (PX4's hover thrust estimator,
simplified): the collective thrust commanded in flight, low-passed (``HOVER_TAU_S``), learning
only while airborne, not in contact and not moving fast vertically, and frozen while a
commanded descent has stopped. With a failed motor the thrust the controller commands to hover
is well above the weight (the dead rotor's share is commanded and not delivered), and "low
thrust" must be judged against that, as PX4 does against its estimate. The autopilot turns the thrust down once ground contact is detected during a landing
(PX4's ``limit_thrust_during_landing``): that is what moves it from stage 1 to 2 to 3.

Pure logic: time, thrust and estimate as arguments, no physics, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["LandDetector", "LandDetectorInput", "LOW_THRUST_FRACTION", "MIN_THRUST_FRACTION",
           "DESCENT_VZ_M_S"]

#: Ground contact: thrust at most this far from the minimum to the hover thrust (PX4: 0.6 with
#: a valid hover-thrust estimate, its default ``MPC_USE_HTE``; the hover thrust here is the
#: airframe's weight, known exactly).
LOW_THRUST_FRACTION = 0.6
#: Maybe landed: thrust at most this far from the minimum to the hover thrust (PX4: 0.1).
MIN_THRUST_FRACTION = 0.1
#: The trajectory asks for a descent when its down-velocity setpoint exceeds this (m/s).
DESCENT_VZ_M_S = 0.3
#: Widening of the vertical-speed and rotation bounds while maybe landed (PX4: 2.5).
WIDEN = 2.5
#: Time constant (s) of the hover-thrust estimate's low-pass.
HOVER_TAU_S = 1.0
#: The hover-thrust estimate learns only while the vertical speed is below this (m/s).
HOVER_VZ_MAX_M_S = 2.0


@dataclass(slots=True)
class LandDetectorInput:
    """What the flight controller knows in one tick (no truth). Made every tick and only
    read: not frozen, because a frozen dataclass's ``__init__`` costs five times as much
    (2.1 against 0.4 µs here)."""

    t_s: float
    armed: bool
    vel_N_m_s: tuple[float, float, float]  # the autopilot's estimate
    omega_B_rad_s: tuple[float, float, float]  # the autopilot's estimate (gyro)
    thrust_N: float  # collective thrust commanded (controller setpoint or override motors)
    thrust_min_N: float  # MPC_THR_MIN equivalent: the controller's minimum collective thrust
    thrust_hover_N: float  # nominal hover thrust (the weight): the hover estimate's start
    vz_sp_m_s: float = math.nan  # trajectory down-velocity setpoint (NaN: none)
    climb_rate_control: bool = True  # the setpoint controls the vertical speed


class _Hysteresis:
    """False → true only after the condition held ``rise_s``; true → false at once."""

    def __init__(self, state: bool = False):
        self.state = state
        self._since: float | None = None

    def update(self, t_s: float, cond: bool, rise_s: float) -> bool:
        if not cond:
            self.state = False
            self._since = None
        elif not self.state:
            if self._since is None:
                self._since = t_s
            if t_s - self._since >= rise_s - 1e-9:
                self.state = True
        return self.state

    def force(self, state: bool) -> None:
        self.state = state
        self._since = None


class LandDetector:
    """See the module docstring. ``params`` is a :class:`sitl_plant.params.ParamStore` (or
    anything with ``get(name)``) holding the ``LNDMC_*`` values; read live each update."""

    def __init__(self, params, landed: bool = True):
        self.params = params
        self._contact = _Hysteresis(landed)
        self._maybe = _Hysteresis(landed)
        self._landed = _Hysteresis(landed)
        self.in_descend = False
        self.low_thrust = False
        self.min_thrust = False
        self.vertical_movement = False
        self.horizontal_movement = False
        self.rotational_movement = False
        self.hover_thrust_N = math.nan  # NaN until the first armed update
        self._last_t: float | None = None

    # ------------------------------------------------------------------ state
    @property
    def ground_contact(self) -> bool:
        return self._contact.state

    @property
    def maybe_landed(self) -> bool:
        return self._maybe.state

    @property
    def landed(self) -> bool:
        return self._landed.state

    def reset(self, landed: bool) -> None:
        """Force the state (start in the air, or on the ground)."""
        for h in (self._contact, self._maybe, self._landed):
            h.force(landed)

    # ------------------------------------------------------------------ update
    def update(self, x: LandDetectorInput) -> bool:
        """Advance to ``x.t_s``; returns ``landed``."""
        p = self.params.get
        stage_s = p("LNDMC_TRIG_TIME") / 3.0
        if not x.armed:
            for h in (self._contact, self._maybe, self._landed):
                h.update(x.t_s, True, 0.0)
            self.hover_thrust_N = math.nan  # learnt again in the next flight
            self._last_t = x.t_s
            return True
        thrust = x.thrust_N if math.isfinite(x.thrust_N) else math.inf
        dt = 0.0 if self._last_t is None else max(x.t_s - self._last_t, 0.0)
        self._last_t = x.t_s
        vx, vy, vz = x.vel_N_m_s
        z_max = p("LNDMC_Z_VEL_MAX") * (WIDEN if self.maybe_landed else 1.0)
        self.vertical_movement = not (abs(vz) <= z_max)  # NaN counts as moving
        self.horizontal_movement = not (math.hypot(vx, vy) <= p("LNDMC_XY_VEL_MAX"))
        self.in_descend = bool(x.climb_rate_control and math.isfinite(x.vz_sp_m_s)
                               and x.vz_sp_m_s > DESCENT_VZ_M_S)
        # hover-thrust estimate
        if not math.isfinite(self.hover_thrust_N):
            self.hover_thrust_N = float(x.thrust_hover_N)
        stalled_descent = self.in_descend and not self.vertical_movement
        if (not (self.ground_contact or self.maybe_landed or self.landed) and not stalled_descent
                and abs(vz) <= HOVER_VZ_MAX_M_S and math.isfinite(thrust)):
            self.hover_thrust_N += (dt / (dt + HOVER_TAU_S)) * (thrust - self.hover_thrust_N)
        span = max(self.hover_thrust_N - x.thrust_min_N, 0.0)
        self.low_thrust = thrust <= x.thrust_min_N + LOW_THRUST_FRACTION * span
        self.min_thrust = thrust <= x.thrust_min_N + MIN_THRUST_FRACTION * span
        contact = self.low_thrust
        if x.climb_rate_control and not (self.maybe_landed or self.landed):
            contact = contact and self.in_descend  # ground contact needs a descent asked for
        contact = contact and not self.vertical_movement and not self.horizontal_movement
        rot_max = math.radians(p("LNDMC_ROT_MAX")) * (WIDEN if self.maybe_landed else 1.0)
        wx, wy, _wz = x.omega_B_rad_s  # yaw is not tested
        self.rotational_movement = not (math.hypot(wx, wy) <= rot_max)
        # evaluate the stages on the previous states (as PX4 does), then update them
        maybe = self.min_thrust and not self.rotational_movement and self.ground_contact
        landed = self.maybe_landed
        self._contact.update(x.t_s, contact, stage_s)
        self._maybe.update(x.t_s, maybe, stage_s)
        self._landed.update(x.t_s, landed, stage_s)
        return self.landed
