"""Landing under the override ends in one touchdown: the companion idles the motors on the
ground (PX4-style land detection) instead of holding hover thrust until the disarm."""

import pytest

from companion.loop import CompanionConfig
from hexftc.harness import Harness
from sitl_plant.config import PlantConfig


@pytest.mark.slow
def test_landing_after_a_failure_touches_down_once_and_idles():
    h = Harness(plant=PlantConfig(initial_altitude_m=3.0),
                companion=CompanionConfig(on_failure="land"), seed=0)
    assert h.run_until_converged()
    v = h.vehicle
    v.schedule_motor_failure(1, v.time_s + 1.0, "off", 0.0)
    h.run(30.0, until=lambda hh: not hh.vehicle.armed and hh.vehicle.time_s > 5.0)
    assert not v.armed, "never disarmed after landing"
    kinds = [e.kind for e in v.events]
    assert "crash" not in kinds
    touchdowns = [e for e in v.events if e.kind == "touchdown"]
    assert len(touchdowns) == 1, [(e.time_us * 1e-6, e.data) for e in touchdowns]
    assert touchdowns[0].data["speed_m_s"] < 1.5
    assert kinds.count("takeoff") == 0  # no hop after the touchdown
    texts = [t for _, _, t in h.statustexts]
    assert any(t.startswith("touchdown (") for t in texts), texts
    assert all(len(t) <= 50 for t in texts)  # STATUSTEXT carries 50 characters
