"""PX4's "remove and restore every motor" with the companion flying: OFF, fly, OK, fly, each
motor in turn, in process (seeded plant, companion and link, as tests/companion's closed loops).

A restored motor must come back into the allocation: the companion that isolated it has to
notice that it works again, or the next failure is judged together with a motor that is no
longer failed (before the detector's restoration probe: motor 2 failing next was classed with
motor 1 as an adjacent pair, "uncontrollable, landing", and the vehicle crashed). Without the
companion the plant's own desaturating mixer does this (tests/plant/test_lifecycle_flights.py).
"""

from __future__ import annotations

import numpy as np
import pytest


def test_the_probe_signature_is_tick_residuals_column():
    """companion.fdi.detector._signature (one motor, the probe's hypothesis) against the
    compiled tick_residual's signature column for the same speeds."""
    from companion.fdi.detector import _signature, tick_residual
    from hexcore.airframe import load_airframe
    from hexcore.effectiveness import hover_effectiveness

    af = load_airframe("hex-seed000")
    B = hover_effectiveness(af)
    rng = np.random.default_rng(3)
    n = af.n_rotors
    for _ in range(5):
        pu, u = rng.uniform(0, 3e7, (4, n)), rng.uniform(0, 3e7, (4, n))
        pdts, dts = rng.uniform(8e-4, 1.2e-3, 4), rng.uniform(8e-4, 1.2e-3, 4)
        g = rng.normal(0, 0.3, 3)
        _, sig, _ = tick_residual(pu, pdts, u, dts, g, g, -9.8, np.ascontiguousarray(B[:3]),
                                  np.ascontiguousarray(B[3]), af.body.inertia_B_kg_m2,
                                  af.mass_kg, 0.0, np.asarray(af.yaw_signs, float),
                                  np.zeros(n), np.zeros(n))
        for i in range(n):
            np.testing.assert_allclose(_signature(pu[:, i], pdts, u[:, i], dts, B[:3, i],
                                                  float(B[3, i])), sig[:, i], rtol=1e-12)


@pytest.mark.slow
def test_a_dead_motor_is_probed_and_stays_isolated_in_gusts():
    """10 m/s seed-003 wind (gusts, turbulence, wandering application point), motor 2 dead
    for 20 s: probed every 1.5 s at 45 % of top speed for 0.25 s, never believed back."""
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig, WindConfig

    h = Harness(plant=PlantConfig(initial_altitude_m=3.0, wind=WindConfig.seed003(10.0)),
                seed=1)
    assert h.run_until_converged()
    h.run(1.0)
    v, loop = h.vehicle, h.loop
    assert v.inject_motor_failure(2, "off").ok
    cmd2 = []  # what motor 2 was commanded each tick (normalised; MOTOR_STOP -1)
    for _ in range(5000):
        h.tick()
        cmd2.append(float(v.truth.motor_command[1]))
    det = loop.detector
    assert loop.failed == (2,) and loop.overriding and not v.crashed
    assert det.state.counters["probes"] >= 10
    assert det.state.counters.get("restorations", 0) == 0
    m, eta, g_rel, _ = det.last_probe
    assert m == 2 and abs(eta) < 0.3 and g_rel < 0.5
    # the motors got the probe command in its windows (45 % of top speed, as a normalised
    # command), a stop otherwise; the dead rotor stayed at 0 rpm throughout
    mot = loop.af.motor
    probe = (0.45 * mot.omega_max_rpm - mot.omega_min_rpm) / (mot.omega_max_rpm - mot.omega_min_rpm)
    c = np.array(cmd2[500:])  # after the isolation
    on = np.isclose(c, probe)
    assert np.all(on | (c == -1.0))
    starts = np.flatnonzero(np.diff(on.astype(int)) == 1)
    assert len(starts) >= 8  # 18 s after the isolation, one every 1.85 s
    np.testing.assert_allclose(np.diff(starts) * 0.004, 1.5 + 0.25 + 0.1, atol=0.02)
    assert abs(np.mean(on) - 0.25 / 1.85) < 0.02
    assert np.all(np.array(h.rec.omega_rpm)[-4000:, 1] < 1.0)


@pytest.mark.slow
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
    loop = h.loop
    assert loop.counters["restorations"] == v.n and loop.detector.state.counters["restorations"] == v.n
    texts = [t for _, _, t in h.statustexts]
    assert sum("works again, autopilot flies every motor" in t for t in texts) == v.n
    # each failure after a restoration is a new engagement, not a re-engagement
    assert loop.counters["engagements"] == v.n and loop.counters["reengagements"] == 0
