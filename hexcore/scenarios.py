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
           "orbit_yaw_behaviour", "WindCampaignScenario", "SEED003_FIG10"]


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
