"""The companion's plug-in controllers by name (``hexftc companion --controller``).

``cascade`` is the companion's own controller (no factory: the loop builds it); the others
are the seeds' controllers with the factory :class:`~companion.loop.CompanionLoop` takes:

* ``seed004``: seed 004's FL path follower (companion/control/seed004.py) on the circle of
  ``hexcore.scenarios.CIRCLE_SEED004`` (r 10 m, 3 m/s clockwise, 20 m, yaw 0; home on its
  southern point), the law as printed; ``seed004-integral`` with the integral on each output
  (ours: the printed law loses speed to drag, docs/seed004-002.md);
* ``seed001``: seed 001 throughout (companion/control/feedback_linearization.py): §3.1's
  feedback-linearising tracker on the healthy quadrotor, §3.2's spin
  (companion/control/spin.py) after a failure whose class is ``spin``, the cascade otherwise;
* ``seed002``: seed 002's backstepping + super-twisting observer (companion/control/seed002.py)
  following the autopilot's path target, the paper's gains; ``seed002-retuned`` with the y
  loop at the x loop's gains (ours: the paper's need lag-free motors).
"""

from __future__ import annotations

import math

from hexcore.errors import ConfigError
from hexcore.scenarios import CIRCLE_SEED004, CircleScenario

from .seed002 import Seed002Gains, seed002_factory
from .seed004 import Seed004Circle, Seed004Gains, seed004_factory

__all__ = ["CONTROLLER_CHOICES", "SEED002_RETUNED", "SEED004_INTEGRAL", "controller_factory",
           "seed004_circle"]

CONTROLLER_CHOICES = ("cascade", "seed001", "seed004", "seed004-integral", "seed002",
                      "seed002-retuned")
#: Seed 002 with the y loop at the x loop's gains (c11 = c12 = 3): the paper's c11 = 10,
#: c12 = 23 put the y loop above the attitude loop's bandwidth, which the 30 ms motor lag
#: turns into a roll oscillation (docs/seed004-002.md).
SEED002_RETUNED = Seed002Gains(c=(5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 0.9, 3.0, 3.0, 3.0, 3.0, 3.0))
#: Seed 004 with one more pole per output on the integral of h_i (not in the paper).
SEED004_INTEGRAL = Seed004Gains(integral_pole=-0.4)


def seed004_circle(circle: CircleScenario = CIRCLE_SEED004) -> Seed004Circle:
    """The scenario circle as seed 004's path specification (a fixed yaw in degrees; a
    centre- or tangent-facing yaw is not a constant β and is refused)."""
    try:
        yaw = math.radians(float(circle.yaw))
    except ValueError:
        raise ConfigError(f"seed 004 flies a fixed yaw; circle {circle.name!r} has yaw "
                          f"{circle.yaw!r}") from None
    return Seed004Circle(circle.center_N_m, circle.radius_m, circle.speed_m_s,
                         circle.clockwise, yaw)


def controller_factory(name: str):
    """The ``controller_factory`` for ``name`` (None for the cascade)."""
    if name == "cascade":
        return None
    if name == "seed001":
        from .feedback_linearization import controller_factory as seed001_factory

        return seed001_factory
    if name == "seed004":
        return seed004_factory(seed004_circle())
    if name == "seed004-integral":
        return seed004_factory(seed004_circle(), SEED004_INTEGRAL)
    if name == "seed002":
        return seed002_factory()
    if name == "seed002-retuned":
        return seed002_factory(SEED002_RETUNED)
    raise ConfigError(f"--controller {name!r} unknown (known: {', '.join(CONTROLLER_CHOICES)})")
