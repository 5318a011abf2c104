"""The flight scenarios, as data: one frozen dataclass per scenario, units in the names.

Each scenario is written once here and read by every flight that flies it: the MAVSDK
mission (``mission.circle``, ``hexftc run``), the in-process harness (``hexftc.harness``,
``hexftc campaign``) and the plant's headless runs (``hexftc sim``). No I/O, no flight
logic: how a scenario is flown (the order of commands, settling times) stays with the
script that flies it; what is flown (where, how fast, what fails when) is here.

Frames: local NED around home (``hexcore.frames``), so a height above home is a negative
down component.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

__all__ = ["CircleScenario", "HoverScenario", "CIRCLE_SEED004", "CIRCLE_SEED004_FACING_CENTRE",
           "HOVER_SEED000", "SIM_HOVER", "SIM_FAILURE", "SIM_CIRCLE", "circle_center_N_m",
           "orbit_yaw_behaviour", "WindCampaignScenario", "SEED003_FIG10",
           "PathFollowScenario", "PATH_SEED004_ALPHA3", "PATH_SEED004_ALPHA15",
           "WaypointScenario", "SQUARE_SEED002"]


def circle_center_N_m(radius_m: float, altitude_m: float,
                     start_offset_m: float = 0.0) -> tuple[float, float, float]:
    """Centre of a scenario circle: home on its southern point, ``start_offset_m`` outside."""
    return (radius_m + start_offset_m, 0.0, -altitude_m)


@dataclass(frozen=True)
class CircleScenario:
    """A horizontal circle flown at constant height and tangential speed.

    Home lies on the circle's southern point, moved ``start_offset_m`` outward (south), so
    the vehicle takes off from (or next to) the path: the centre is ``radius_m +
    start_offset_m`` north of home, ``altitude_m`` up. ``yaw`` is the mission's yaw
    specification (degrees from north, ``"center"`` or ``"tangent"``). A failure of
    ``fail_motor`` (1-based; None: none) comes ``fail_at_lap_fraction`` of a lap after the
    circle starts.
    """

    name: str
    radius_m: float
    speed_m_s: float
    altitude_m: float
    clockwise: bool = True
    yaw: str = "0"
    laps: float = 1.0
    start_offset_m: float = 0.0
    fail_motor: int | None = None
    fail_at_lap_fraction: float = 0.5

    @property
    def center_N_m(self) -> tuple[float, float, float]:
        return circle_center_N_m(self.radius_m, self.altitude_m, self.start_offset_m)

    @property
    def lap_time_s(self) -> float:
        return 2.0 * math.pi * self.radius_m / self.speed_m_s

    @property
    def fail_at_s(self) -> float:
        """Failure time after the circle starts (s)."""
        return self.fail_at_lap_fraction * self.lap_time_s


@dataclass(frozen=True)
class HoverScenario:
    """Hold a point ``altitude_m`` above home; ``fail_motor`` (1-based; None: none) fails
    ``fail_at_s`` after the flight starts (simulation time)."""

    name: str
    altitude_m: float
    fail_motor: int | None = None
    fail_at_s: float | None = None

    @property
    def hold_N_m(self) -> tuple[float, float, float]:
        return (0.0, 0.0, -self.altitude_m)


#: Seed 004's circle: radius 10 m, 3 m/s clockwise, 20 m above home, yaw held at north,
#: one lap, motor 1 failing half a lap into the circle (``hexftc run``'s case).
CIRCLE_SEED004 = CircleScenario(name="seed004-circle", radius_m=10.0, speed_m_s=3.0,
                                altitude_m=20.0, clockwise=True, yaw="0", laps=1.0,
                                start_offset_m=0.0, fail_motor=1, fail_at_lap_fraction=0.5)

#: Seed 004's circle with the nose held at the centre: the in-process harness and the
#: campaign command the orbit at once, without turning to the fixed yaw first.
CIRCLE_SEED004_FACING_CENTRE = replace(CIRCLE_SEED004, name="seed004-circle-facing-centre",
                                       yaw="center")

#: Seed 000's hover at 3 m (the harness's hover failures).
HOVER_SEED000 = HoverScenario(name="seed000-hover", altitude_m=3.0)

#: ``hexftc sim``'s scenarios: hover at 10 m; the same with motor 1 failing at 15 s (the
#: no-companion baseline); seed 004's circle.
SIM_HOVER = HoverScenario(name="hover", altitude_m=10.0)
SIM_FAILURE = HoverScenario(name="failure", altitude_m=10.0, fail_motor=1, fail_at_s=15.0)
SIM_CIRCLE = CIRCLE_SEED004


def orbit_yaw_behaviour(circle: CircleScenario) -> int:
    """MAVLink's ORBIT_YAW_BEHAVIOUR for the circle's yaw specification: 0 front to the
    centre, 3 front along the tangent, 1 hold the initial heading (a fixed yaw, which the
    flight turns to before it starts the orbit)."""
    return {"center": 0, "centre": 0, "tangent": 3}.get(str(circle.yaw).strip().lower(), 1)


@dataclass(frozen=True)
class WindCampaignScenario:
    """Seed 003's wind-rejection campaign (Section II-E, IV-A; Fig. 10) as data.

    Hover at the linearisation point for ``duration_s`` in a wind of mean speed from
    ``wind_speeds_m_s`` (random horizontal direction per episode, the gust along it, from
    the episode start: eq. 38 is written for ``0 < t < t_g``), first-order Gauss-Markov
    turbulence (``turbulence_K``, ``turbulence_tau_s``) and a wandering drag application point
    (``application_point_K``, ``application_point_tau_s``), both integrated by the paper with
    explicit Euler at ``gauss_markov_dt_s``; the rotor-failure case fails ``fail_motor`` at
    ``fail_at_s``.
    """

    name: str
    duration_s: float
    wind_speeds_m_s: tuple[float, ...]
    turbulence_K: float
    turbulence_tau_s: float
    application_point_K: float
    application_point_tau_s: float
    gauss_markov_dt_s: float
    gust_start_s: float
    episodes_paper: int
    fail_motor: int
    fail_at_s: float


SEED003_FIG10 = WindCampaignScenario(
    name="seed003-fig10", duration_s=15.0,
    wind_speeds_m_s=(0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0),
    turbulence_K=100.0, turbulence_tau_s=10.0, application_point_K=20.0,
    application_point_tau_s=20.0, gauss_markov_dt_s=0.01, gust_start_s=0.0,
    episodes_paper=500, fail_motor=1, fail_at_s=2.0)


# --------------------------------------------------------------------------- seed 004's paper
@dataclass(frozen=True)
class PathFollowScenario:
    """Seed 004 section V as it flies: a horizontal circle about ``center_N_m`` (NED about
    home), tangential speed ``speed_m_s`` (α), yaw ``yaw_deg`` (β), and the vehicle's initial
    state (position, velocity, ZYX Euler angles), flown for ``duration_s``.

    The paper writes (x, y, z) = (0, 10, 20) m, (u, v, w) = (−1, 0, 0) m/s, ζ = mg, ζ̇ = 0;
    its frame's orientation is not stated. Here the circle's centre is 20 m above home and
    the vehicle starts 10 m east of it moving south at 1 m/s: clockwise seen from above, so
    the initial velocity lies along the direction of travel (|h3(0)| = α − 1). The initial
    angles are unreadable in the seed's OCR; roll and pitch start level (a 5.5° peak at
    α = 3 m/s leaves no room for a tilted start), yaw at β.
    """

    name: str
    radius_m: float
    speed_m_s: float
    altitude_m: float
    clockwise: bool = True
    yaw_deg: float = 0.0
    initial_pos_N_m: tuple[float, float, float] = (0.0, 10.0, -20.0)
    initial_vel_N_m_s: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    initial_euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # roll, pitch, yaw
    duration_s: float = 40.0
    paper_peak_tilt_deg: float = float("nan")  # max |roll|, |pitch| the paper reports

    @property
    def center_N_m(self) -> tuple[float, float, float]:
        return (0.0, 0.0, -self.altitude_m)

    @property
    def centripetal_m_s2(self) -> float:
        """α²/r: the acceleration on the path-following manifold (max ‖V̇‖ on Γ*, §V)."""
        return self.speed_m_s ** 2 / self.radius_m

    def within_bound(self, gravity_m_s2: float = 9.81) -> bool:
        """Seed 004's sufficient condition (Remark 4.3, §V): α²/r < g."""
        return self.centripetal_m_s2 < gravity_m_s2

    def steady_tilt_deg(self, gravity_m_s2: float = 9.81) -> float:
        """Tilt of the thrust on the manifold (point mass, level circle): atan(α²/(r g))."""
        return math.degrees(math.atan2(self.centripetal_m_s2, gravity_m_s2))

    def steady_thrust_factor(self, gravity_m_s2: float = 9.81) -> float:
        """Thrust on the manifold over the weight: √(1 + (α²/(r g))²)."""
        return math.hypot(1.0, self.centripetal_m_s2 / gravity_m_s2)


#: Seed 004 case 1: α = 3 m/s on r = 10 m at 20 m, yaw 0 (α²/r = 0.9 < g; paper: 5.5°).
PATH_SEED004_ALPHA3 = PathFollowScenario(name="seed004-alpha3", radius_m=10.0, speed_m_s=3.0,
                                         altitude_m=20.0, paper_peak_tilt_deg=5.5)
#: Seed 004 case 2: α = 15 m/s, beyond the bound (α²/r = 22.5 > g; paper: about 45°).
PATH_SEED004_ALPHA15 = replace(PATH_SEED004_ALPHA3, name="seed004-alpha15", speed_m_s=15.0,
                               duration_s=20.0, paper_peak_tilt_deg=45.0)


# --------------------------------------------------------------------------- seed 002's paper
@dataclass(frozen=True)
class WaypointScenario:
    """Seed 002 section V: waypoints reached one per ``leg_s`` from a start at rest, an
    initial yaw, and a payload added at ``payload_at_s`` (mass ``payload_kg``, inertia scaled
    with the mass: "increased proportional mass and inertia").

    The paper's (x, y, z) are read as (north, west, up) (docs/seed004-002.md), so its
    waypoints (0,0,2), (2,0,2), (2,2,2), (0,2,2), (0,0,2) are NED (0,0,−2), (2,0,−2),
    (2,−2,−2), (0,−2,−2), (0,0,−2), and ψ0 = 0.5 rad is a NED yaw of −0.5 rad.
    """

    name: str
    waypoints_N_m: tuple[tuple[float, float, float], ...]
    leg_s: float
    start_N_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_yaw_rad: float = 0.0
    yaw_ref_rad: float = 0.0
    payload_kg: float = 0.0
    payload_at_s: float | None = None
    duration_s: float = 30.0

    @property
    def end_s(self) -> float:
        """When the last waypoint is due."""
        return self.leg_s * len(self.waypoints_N_m)


#: Seed 002's square at 2 m, 5 s per waypoint, ψ0 = 0.5 rad, +1 kg at 13.5 s.
SQUARE_SEED002 = WaypointScenario(
    name="seed002-square",
    waypoints_N_m=((0.0, 0.0, -2.0), (2.0, 0.0, -2.0), (2.0, -2.0, -2.0), (0.0, -2.0, -2.0),
                   (0.0, 0.0, -2.0)),
    leg_s=5.0, initial_yaw_rad=-0.5, payload_kg=1.0, payload_at_s=13.5, duration_s=30.0)
