"""PX4's "remove and restore every motor" with the companion flying: OFF, fly, OK, fly, each
motor in turn, in process (seeded plant, companion and link, as tests/companion's closed loops).

A restored motor must come back into the allocation: the companion that isolated it has to
notice that it works again (or be told), or the next failure is judged together with a motor
that is no longer failed. Without the companion the plant's own desaturating mixer does this
(tests/plant/test_lifecycle_flights.py).
"""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.slow


@pytest.mark.xfail(strict=True, reason=(
    "issue 20: the companion latches an isolated motor: restored, motor 1 stays isolated "
    "(commanded 0), and motor 2 failing next is classed with it as an adjacent pair, "
    "'uncontrollable, landing', and the vehicle crashes"))
def test_remove_and_restore_every_motor_in_turn_with_the_companion():
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    h = Harness(plant=PlantConfig(initial_altitude_m=3.0), seed=7)
    assert h.run_until_converged()
    h.run(1.0)
    v = h.vehicle
    for m in range(1, v.n + 1):
        assert v.inject_motor_failure(m, "off").ok
        h.run(3.0)
        assert not v.crashed, m
        assert h.loop.overriding and h.loop.failed == (m,), (m, h.loop.failed)
        assert abs(v.truth.altitude_m - 3.0) < 0.5, (m, v.truth.altitude_m)
        assert v.inject_motor_failure(m, "ok").ok
        h.run(5.0)
        assert not v.crashed, m
        assert h.loop.failed == (), (m, h.loop.failed)  # the restored motor is back in use
        w = v.truth.omega_rpm
        assert np.all(np.abs(w / w.mean() - 1.0) < 0.1), (m, w)
        assert abs(v.truth.altitude_m - 3.0) < 0.5, (m, v.truth.altitude_m)
    assert not any(e.kind == "crash" for e in v.events)
