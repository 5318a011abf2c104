"""Seed 003's vehicle A (489 kg, 16 rotors, issue 13) flown by the plant with the companion in
process: a rotor stopped in hover is isolated by the companion and the vehicle flies on.

Physics of the case: vehicle A's ESCs cannot brake, so a stopped rotor slows by its drag alone,
``ω(t) = ω0 / (1 + ω0 k_τ t / J_r)``: from ω0 = 237.3 rad/s (2266 rpm, hover with the plant's
trim) with k_τ = 3.00e-4 N m s² and J_r = 0.0407 kg m² the speed falls below the telemetry
rule's ``0.8 ω_pred − 200 rpm`` = 168.9 rad/s after (237.3/168.9 − 1)/(237.3 · 3e-4/0.0407) =
0.23 s (less when the autopilot raises that rotor's command, which raises ω_pred).
"""

from __future__ import annotations

import numpy as np
import pytest

from hexftc.harness import Harness
from sitl_plant.config import PlantConfig

pytestmark = pytest.mark.slow


def test_vehicle_a_rotor_stopped_in_hover_is_isolated_from_its_speed_and_flown_on():
    h = Harness("uam-seed003-a", plant=PlantConfig(initial_altitude_m=3.0), seed=0)
    assert h.vehicle.sensors.rpm_enabled  # the airframe's ESC telemetry
    assert h.run_until_converged()
    h.run(1.5)
    t_fail_us = h.vehicle.time_us
    alt0 = -h.vehicle.truth.pos_N_m[2]
    h.vehicle.inject_motor_failure(1, "off")
    h.run(3.0)
    dets = h.loop.detector.detections
    assert dets, "not isolated"
    first = dets[0]
    assert (first.motor, first.kind, first.source) == (1, "complete", "rpm")
    assert 0.1 < (first.time_us - t_fail_us) * 1e-6 <= 0.25
    assert all(d.motor == 1 for d in dets), [(d.motor, d.kind) for d in dets]
    assert h.loop.failed == (1,) and h.loop.overriding and h.vehicle.override_engaged
    a = h.rec.arrays()
    after = a["t_s"] >= t_fail_us * 1e-6
    assert a["tilt_deg"][after].max() < 10.0
    assert alt0 - (-a["pos_N_m"][after, 2]).min() < 0.3
    assert not h.vehicle.crashed and np.isfinite(a["pos_N_m"]).all()
