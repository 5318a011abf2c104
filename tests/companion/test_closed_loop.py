"""Seeded in-process closed loops: the plant's Vehicle + CompanionLoop (hexftc.harness).

Acceptance of issue 5: every single complete failure in hover at 3 m (seed 000) and while
circling at 20 m (seed 004) survives with altitude loss ≤ 0.2 m, tilt ≤ 15° and the path
regained within 0.5 m after 3 s; isolation ≤ 30 ms median / ≤ 60 ms worst; every 2-motor set
the core classes yaw-relaxed survives and lands; a boundary/uncontrollable set touches down
slower than the baseline crash; no false alarm in 10 minutes of 10 m/s turbulence. Path
errors are measured on the truth, so they include the GPS receiver's drift (0.15 m 1σ per
axis), which no estimator can remove.
"""

from __future__ import annotations

import statistics
from functools import cache

import numpy as np
import pytest

from companion.control.strategies import AUTO_SINGLE_FAILURE, opposite
from hexftc.harness import fly_failure, fly_nominal

pytestmark = pytest.mark.slow


@cache
def single(where: str, motor: int, strategy: str = "auto") -> dict:
    return fly_failure(where, ((0.0, motor, "off", 0.0),), seed=motor, strategy=strategy)


@pytest.mark.parametrize("where", ["hover", "circle"])
@pytest.mark.parametrize("motor", [1, 2, 3, 4, 5, 6])
def test_single_complete_failure_flies_on(where, motor):
    r = single(where, motor)
    assert not r["crashed"], r["crash"]
    assert r["isolated"] == [motor]
    assert r["class"] == "yaw-relaxed"
    assert r["detection_ms"][0] is not None and r["detection_ms"][0] <= 60
    assert r["alt_loss_m"] <= 0.2 * 0.75  # margin: measured ≤ 0.06 m
    assert r["max_tilt_deg"] <= 15
    assert r["path_err_after_m"] <= 0.5
    texts = r["statustexts"]
    assert f"motor {motor} failed, yaw-relaxed, continuing" in texts


def test_isolation_latency_median():
    lat = [single(w, m)["detection_ms"][0] for w in ("hover", "circle") for m in range(1, 7)]
    assert statistics.median(lat) <= 30
    assert max(lat) <= 60


@pytest.mark.parametrize("motor", [2, 5])
def test_partial_loss_isolated_within_300ms(motor):
    r = fly_failure("hover", ((0.0, motor, "partial", 0.5),), seed=20 + motor)
    assert not r["crashed"]
    assert r["detection_ms"][0] is not None and r["detection_ms"][0] <= 300
    assert r["isolated"] == []  # partial: still in use, with its estimated effectiveness
    assert r["effectiveness"][motor - 1] == pytest.approx(0.5, abs=0.15)
    assert r["max_tilt_deg"] <= 15 and r["alt_loss_m"] <= 0.2


def _sets_of_class(classes):
    from hexcore.airframe import load_airframe
    from hexcore.trim import analyze_failures

    return [c.failed for c in analyze_failures(load_airframe())
            if len(c.failed) == 2 and c.classification in classes]


@pytest.mark.parametrize("pair", _sets_of_class({"yaw-relaxed"}))
def test_yaw_relaxed_pairs_survive_and_land(hexa, pair):
    a, b = pair
    # the second failure 1 s after the first, while the companion already flies on 5 motors
    r = fly_failure("hover", ((0.0, a, "off", 0.0), (1.0, b, "off", 0.0)), seed=10 * a + b,
                    on_failure="land")
    assert not r["crashed"], r["crash"]
    if b == opposite(hexa, a) and r["strategy"] == "yaw-held":
        # seed 000 Type I already stopped motor b on purpose: its failure changes nothing
        # and cannot be seen (a stopped rotor has no signature); the vehicle flies on
        assert r["isolated"] == [a]
    else:
        assert sorted(r["isolated"]) == [a, b]
    td = r["touchdown"]
    assert td is not None and not td["crash"]
    assert td["speed_m_s"] < 1.5
    assert any(t.startswith(f"motor {a} failed") and t.endswith("landing")
               for t in r["statustexts"])


@pytest.mark.parametrize("pair", [(1, 2), (4, 5)])
def test_uncontrollable_pair_touches_down_slower_than_baseline(pair):
    assert pair in _sets_of_class({"boundary", "uncontrollable"})
    a, b = pair
    fails = ((0.0, a, "off", 0.0), (1.0, b, "off", 0.0))
    ours = fly_failure("hover", fails, seed=10 * a + b, on_failure="land")
    base = fly_failure("hover", fails, seed=10 * a + b, with_companion=False)
    assert ours["strategy"] == "descent"
    # no hover exists: the companion brakes the fall with the thrust it can point up; the
    # baseline (the plant's own controller) tumbles in (measured 6.3 m/s vertical)
    v_ours = ours["touchdown"]["v_down_m_s"]
    v_base = base["touchdown"]["v_down_m_s"]
    assert v_ours < v_base - 0.3, (v_ours, v_base)


def test_the_other_single_failure_strategy_flies_too():
    # auto flies seed 000's Type I (yaw held, opposite motor stopped): more motor headroom;
    # the yaw-relaxed alternative (opposite motor idling, slow turn) must survive as well
    assert AUTO_SINGLE_FAILURE == "yaw-held"
    r = single("hover", 1, "yaw-relaxed")
    assert not r["crashed"]
    assert r["strategy"] == "yaw-relaxed"
    assert r["max_tilt_deg"] <= 15 and r["alt_loss_m"] <= 0.2
    held = single("hover", 1)
    assert held["strategy"] == "yaw-held"
    assert held["min_headroom_rpm"] > 2 * r["min_headroom_rpm"]


def test_paper_gain_saturates_on_the_real_loop():
    r = single("hover", 1, "paper")
    assert r["strategy"] == "paper"
    # eq. 4.6 asks for several times the operating point per 0.1° of error: with real motor
    # limits the motors sit on their limits most of the time
    assert r["mean_saturation"] > 0.3


def test_no_false_alarm_in_ten_minutes_of_10ms_turbulence():
    r = fly_nominal(600.0, seed=3, wind_mean_m_s=10.0)
    assert not r["crashed"]
    assert r["false_alarms"] == 0 and r["overridden"] == 0
    assert r["g_over_threshold_max"] < 0.7  # margin: measured ≈ 0.4


# --------------------------------------------------------------------------- bad input, in loop
def _overriding_harness(seed=7, **kw):
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    h = Harness(plant=PlantConfig(initial_altitude_m=3.0, **kw.pop("plant", {})), seed=seed,
                **kw)
    assert h.run_until_converged()
    h.run(1.0)
    h.vehicle.inject_motor_failure(1, "off")
    h.run(1.0)
    assert h.loop.overriding and h.loop.failed == (1,)
    return h


def test_nees_against_plant_truth():
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    h = Harness(plant=PlantConfig(initial_altitude_m=3.0), seed=2, record_nees=True)
    h.run(20.0)
    nees = h.rec.arrays()["nees"]
    m = nees[len(nees) // 2:].mean()
    assert 9 / 4 < m < 2 * 9, m  # χ²₉ has mean 9


def test_lost_link_then_back_while_overriding():
    h = _overriding_harness()
    for _ in range(50):  # 200 ms of frames lost: the plant's own controller takes over
        h.tick(deliver=False)
    kinds = [e.kind for e in h.vehicle.events]
    assert "override_timeout" in kinds
    h.run(4.0)
    texts = [t for _, _, t in h.statustexts]
    assert "companion: link lost, override stopped" in texts
    assert "companion: link back" in texts
    assert h.loop.counters["engagements"] == 2  # re-engaged with the failure still known
    assert h.loop.overriding and not h.vehicle.crashed
    a = h.rec.arrays()
    assert abs(a["pos_N_m"][-1, 2] + 3.0) < 0.5


def test_nan_sensor_fields_and_duplicates_in_flight():
    import copy

    rng = np.random.default_rng(0)
    state = {"last": None}

    def corrupt(frame):
        if rng.random() < 0.05:
            frame.imu[int(rng.integers(len(frame.imu)))].gyro_B_rad_s = np.array(
                [np.nan, 0.0, 0.0])
        if frame.gps is not None and rng.random() < 0.3:
            frame.gps.lat_deg = float("nan")
        if frame.baro is not None and rng.random() < 0.3:
            frame.baro.pressure_alt_m = float("inf")
        return frame

    h = _overriding_harness(frame_filter=corrupt)
    # and every 10th frame arrives twice
    for k in range(1000):
        fr = h.tick()
        if k % 10 == 0:
            state["last"] = h.loop.step(copy.deepcopy(fr))
    c = h.loop.ekf.status.counters
    assert c["imu_rejected"] > 20 and c["gps_rejected"] > 5 and c["baro_rejected"] > 20
    assert h.loop.counters["frames_duplicate"] == 100
    assert state["last"].command is None  # a duplicate is never acted on
    assert not h.vehicle.crashed
    assert abs(h.rec.arrays()["pos_N_m"][-1, 2] + 3.0) < 0.3


def test_gps_dropout_while_overriding():
    # dead reckoning through a 5 s dropout; landing on GPS loss (default after 5 s, which
    # this dropout reaches) is off here and tested in test_navhealth.py
    from companion.loop import CompanionConfig
    from companion.navhealth import NavHealthConfig

    h = _overriding_harness(plant={"gps_outages_s": ((7.0, 12.0),)},
                            companion=CompanionConfig(nav=NavHealthConfig(land_after_s=None)))
    t0 = h.vehicle.time_s
    assert t0 < 7.0
    h.run(12.0 - t0 - 0.5)
    assert not h.loop.ekf.status.gps_ok  # dead reckoning, reported
    sig = h.loop.ekf.sigma()["pos_m"]
    h.run(4.0)
    assert h.loop.ekf.status.gps_ok and h.loop.ekf.sigma()["pos_m"] < sig
    a = h.rec.arrays()
    assert not h.vehicle.crashed
    assert np.abs(a["pos_N_m"][:, 2] + 3.0).max() < 0.5
    assert np.linalg.norm(a["pos_N_m"][-1, :2]) < 2.0


def test_full_class_flies_yaw_held_lqr_on_the_octorotor():
    # no hexarotor set is `full`; the octorotor's single failures are: LQR with heading held
    from hexcore.airframe import load_airframe

    r = fly_failure("hover", ((0.0, 1, "off", 0.0),), seed=1,
                    airframe=load_airframe("octo-seed000"))
    assert not r["crashed"] and r["isolated"] == [1]
    assert r["class"] == "full" and r["strategy"] == "lqr-yaw-held"
    assert r["detection_ms"][0] <= 30
    assert r["max_tilt_deg"] <= 15 and r["alt_loss_m"] <= 0.2 and r["path_err_after_m"] <= 0.5
    assert r["max_yaw_rate_rad_s"] < 0.6  # heading held, only the transient turns it


@pytest.mark.parametrize("pair", [(1, 3), (3, 5)])
def test_simultaneous_non_adjacent_pair_is_isolated_as_a_pair(pair):
    # motors 60° either side of a third add up to its roll/pitch column: only the doubled
    # thrust loss tells them apart, and a wrong single isolation would crash a vehicle that
    # can fly on (class yaw-relaxed)
    a, b = pair
    r = fly_failure("hover", ((0.0, a, "off", 0.0), (0.0, b, "off", 0.0)), seed=9 + a + b,
                    on_failure="land")
    assert sorted(r["isolated"]) == [a, b]
    assert max(r["detection_ms"]) <= 30
    assert not r["crashed"] and r["touchdown"] is not None and not r["touchdown"]["crash"]
