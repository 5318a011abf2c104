"""The seeds' controllers as companion plug-ins: names, the engage height, the loop."""

from __future__ import annotations

import numpy as np
import pytest

from companion.control.plugins import CONTROLLER_CHOICES, controller_factory
from companion.control.seed002 import Seed002Controller
from companion.control.seed004 import Seed004Controller
from companion.loop import CompanionConfig
from hexcore.airframe import load_airframe
from hexcore.errors import ConfigError


def test_controller_names():
    af = load_airframe("hex-seed000")
    assert controller_factory("cascade") is None
    from companion.control.controller import Strategy

    s = Strategy(name="plugin", failure_class="full", yaw_mode="held")
    assert isinstance(controller_factory("seed004")(af, s, 0.004), Seed004Controller)
    assert isinstance(controller_factory("seed002-retuned")(af, s, 0.004), Seed002Controller)
    assert set(CONTROLLER_CHOICES) >= {"cascade", "seed004", "seed002"}
    with pytest.raises(ConfigError):
        controller_factory("pid")


def test_engage_height_is_checked():
    with pytest.raises(ConfigError, match="engage height"):
        CompanionConfig(plugin_engage_height_m=-1.0)


def test_cli_refuses_an_engage_height_for_the_cascade(capsys):
    from companion.cli import main

    assert main(["--no-signing", "--engage-height", "5"]) == 2
    assert "seed controller" in capsys.readouterr().err


@pytest.mark.slow
def test_plugin_flies_the_healthy_vehicle_from_the_engage_height():
    """In process on the EKF: the loop engages seed 002 once converged and above 1 m, flies
    the autopilot's hold (truth within the GPS drift of it) and says so."""
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    h = Harness("hex-seed002", plant=PlantConfig(initial_altitude_m=2.0),
                companion=CompanionConfig(plugin_engage_height_m=1.0),
                controller_factory=controller_factory("seed002-retuned"), seed=3)
    assert h.run_until_converged()
    h.run(6.0)
    kinds = [e.kind for e in h.vehicle.events]
    assert "override_engaged" in kinds and "crash" not in kinds
    assert h.loop.status.strategy == "plugin" and h.loop.plant_engaged
    assert any("plug-in controller engaged" in s for _, _, s in h.statustexts)
    a = h.rec.arrays()
    late = a["t_s"] >= a["t_s"][-1] - 3.0
    err = np.linalg.norm(a["pos_N_m"][late] - np.array([0.0, 0.0, -2.0]), axis=1)
    assert err.max() < 0.5


@pytest.mark.slow
def test_without_engage_height_a_plugin_waits_for_a_failure():
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    h = Harness("hex-seed002", plant=PlantConfig(initial_altitude_m=2.0),
                companion=CompanionConfig(),
                controller_factory=controller_factory("seed002-retuned"), seed=3)
    h.run_until_converged()
    h.run(1.0)
    assert h.loop.controller is None and not h.vehicle.override_engaged


@pytest.mark.slow
def test_seed001_flies_the_quadrotor_from_the_engage_height_and_spins_after_a_failure():
    """seed001 as the companion's controller on the quadrotor that can spin: §3.1's
    feedback linearisation holds the healthy vehicle from 2 m up, and when motor 2 fails the
    loop's next controller is §3.2's spin (class spin), which keeps it in the air."""
    from companion.control.feedback_linearization import FeedbackLinearizingController
    from companion.control.spin import SpinController
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    h = Harness("quad-seed001", plant=PlantConfig(initial_altitude_m=5.0),
                companion=CompanionConfig(plugin_engage_height_m=2.0),
                controller_factory=controller_factory("seed001"), seed=4)
    assert h.run_until_converged()
    h.run(3.0)
    assert isinstance(h.loop.controller, FeedbackLinearizingController)
    assert h.loop.plant_engaged and h.loop.status.strategy == "plugin"
    z0 = h.vehicle.truth.altitude_m
    assert abs(z0 - 5.0) < 0.3
    h.vehicle.schedule_motor_failure(2, h.vehicle.time_s + 0.2)
    h.run(6.0)
    assert h.loop.failed == (2,) and isinstance(h.loop.controller, SpinController)
    assert not h.vehicle.crashed
    assert h.vehicle.truth.altitude_m > z0 - 1.0
