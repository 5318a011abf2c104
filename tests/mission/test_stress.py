"""``hexftc stress``: the draw plan, the per-flight metrics and the acceptance, without
flying (synthetic truth tracks and event lists with hand-derived expected values)."""

from __future__ import annotations

import math
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest

from hexftc.stress import (
    LIMITS,
    LIMITS_SPIN,
    TICK_S,
    FlightPlan,
    FlightRecord,
    Stall,
    acceptance,
    companion_counters,
    figure,
    flight_metrics,
    judge,
    limits_for,
    make_plan,
    table,
    tilt_deg,
)
from mission.scoring import Event, Track


# --------------------------------------------------------------------------- the plan
def test_plan_is_seeded():
    a, b = make_plan(30, 7, cores=[0, 1]), make_plan(30, 7, cores=[0, 1])
    assert a == b
    assert a != make_plan(30, 8, cores=[0, 1])


def test_plan_proportions_and_ranges():
    plan = make_plan(30, 3, cores=[0, 1])
    assert [p.index for p in plan] == list(range(1, 31))
    assert sum(p.hog for p in plan) == 15  # half
    stalled = [p for p in plan if p.stall_target]
    assert len(stalled) == 10  # a third
    ms = Counter(p.stall_ms for p in stalled)
    assert set(ms) == {50, 100, 300} and max(ms.values()) - min(ms.values()) <= 1
    tg = Counter(p.stall_target for p in stalled)
    assert tg == {"plant": 5, "companion": 5}
    assert Counter(p.speed_factor for p in plan) == {1.0: 15, 2.0: 15}
    assert Counter(p.pattern for p in plan) == {"hover": 15, "orbit": 15}
    for p in plan:
        assert 3.0 <= p.altitude_m <= 20.0
        assert 1 <= p.motor <= 6
        assert 3.0 <= p.fail_after_s <= 8.0
        assert 15.0 <= p.post_failure_s <= 20.0
        assert (p.hog_core in (0, 1)) if p.hog else p.hog_core is None
        if p.stall_target:
            assert 0.5 <= p.stall_after_s <= p.post_failure_s - 3.0
        else:
            assert p.stall_ms is None and p.stall_after_s is None
    # every motor and both cores are drawn somewhere in 30 flights
    assert {p.motor for p in plan} == set(range(1, 7))


def test_plan_short_version_has_one_stall_and_one_hog():
    for seed in range(5):
        plan = make_plan(3, seed, speed_factors=(2.0,), altitude_m=(3.0, 5.0), cores=[1])
        assert sum(p.hog for p in plan) == 1
        assert sum(p.stall_target is not None for p in plan) == 1
        assert all(p.speed_factor == 2.0 and 3.0 <= p.altitude_m <= 5.0 for p in plan)
        assert all(p.hog_core == 1 for p in plan if p.hog)


def test_plan_rejects_no_flights():
    from hexcore.errors import ConfigError

    with pytest.raises(ConfigError):
        make_plan(0, 1)


# --------------------------------------------------------------------------- tilt
def _q_roll_pitch(roll_deg, pitch_deg, yaw_deg=0.0):
    from hexcore.frames import quat_from_euler

    return np.asarray(quat_from_euler(*np.radians([roll_deg, pitch_deg, yaw_deg])))


def test_tilt_from_quaternion():
    q = np.array([
        [math.cos(math.radians(5)), math.sin(math.radians(5)), 0, 0],  # roll 10°
        [1.0, 0, 0, 0],
        [math.cos(math.radians(60)), 0, 0, math.sin(math.radians(60))],  # yaw 120°: level
        2.0 * _q_roll_pitch(30, 40, 75),  # not normalised; acos(cos30·cos40) = 48.44°
    ])
    tr = Track(np.arange(4.0), np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 3)), q_NB=q)
    np.testing.assert_allclose(tilt_deg(tr), [10.0, 0.0, 0.0, 48.4393], atol=1e-3)


def test_tilt_from_euler_without_quaternion():
    e = np.array([[30.0, 40.0, 75.0], [0.0, 0.0, 0.0]])
    tr = Track(np.arange(2.0), np.zeros((2, 3)), np.zeros((2, 3)), e)
    np.testing.assert_allclose(tilt_deg(tr), [48.4393, 0.0], atol=1e-3)


# --------------------------------------------------------------------------- metrics
PLAN = FlightPlan(index=1, speed_factor=2.0, altitude_m=10.0, pattern="hover",
                  orbit_radius_m=5.0, orbit_speed_m_s=2.0, motor=3, fail_after_s=4.0,
                  post_failure_s=18.0, hog=False, hog_core=None, stall_target="companion",
                  stall_ms=100, stall_after_s=9.9)


def synthetic_track() -> Track:
    """100 Hz: on the ground until 2 s, climb to 10 m by 6 s, a 0.5 m sag after the failure at
    10 s (lowest 9.5 m at 11 s), hover, land command at 30 s, linear descent to the ground at
    38 s. Level except roll 12° in [11, 11.5] s and roll 30° at 8 s (before the failure)."""
    t = np.round(np.arange(0.0, 42.0, 0.01), 2)
    alt = np.interp(t, [0, 2, 6, 30, 38, 42], [0, 0, 10, 10, 0, 0])
    sag = (t >= 10) & (t <= 12)
    alt[sag] -= 0.5 * np.sin(math.pi * (t[sag] - 10) / 2)
    pos = np.zeros((t.size, 3))
    pos[:, 2] = -alt
    pos[:, 0] = 0.1 * np.sin(t)  # small drift, well inside the box
    roll = np.zeros(t.size)
    roll[(t >= 11) & (t <= 11.5)] = 12.0
    roll[np.isclose(t, 8.0)] = 30.0
    q = np.array([_q_roll_pitch(r, 0.0, 45.0) for r in roll])
    euler = np.column_stack([roll, np.zeros_like(t), np.full_like(t, 45.0)])
    override = ((t >= 10.02) & ~((t >= 20.0) & (t < 20.01))).astype(float)
    return Track(t, pos, np.zeros_like(pos), euler, override=override, q_NB=q)


def synthetic_events(extra=()) -> list[Event]:
    ev = [Event(1.0, "arm"), Event(2.0, "takeoff"),
          Event(10.0, "fault", {"motor": 3, "type": "off"}),
          Event(10.012, "override_engaged"),
          Event(20.0, "override_timeout", {"reason": "no valid frame for COM_OVR_LOSS_T"}),
          Event(20.008, "override_engaged"),
          Event(30.0, "mode", {"old": "AUTO_LOITER", "new": "AUTO_LAND"}),
          Event(38.0, "touchdown", {"speed_m_s": 0.7, "crash": False}),
          Event(38.3, "landed"),
          Event(40.5, "disarm", {"reason": "auto disarm after landing"}),
          Event(40.5, "override_released", {"reason": "disarmed"}),
          *extra]
    return sorted(ev, key=lambda e: e.t_s)


STALL = Stall("companion", 100, wall_ms=101.0, start_sim_s=19.9, resume_sim_s=20.004)


def test_metrics_of_a_synthetic_flight():
    m = flight_metrics(synthetic_track(), synthetic_events(), PLAN, [STALL])
    assert m["fault_s"] == 10.0 and m["fault_motor"] == 3
    assert m["lost"] is False and m["lost_why"] == ""
    assert m["touchdowns"] == 1
    assert m["alt_at_fault_m"] == pytest.approx(10.0)
    assert m["alt_loss_m"] == pytest.approx(0.5, abs=1e-6)  # 10 m at the failure, 9.5 m lowest
    assert m["max_tilt_deg"] == pytest.approx(12.0, abs=1e-4)  # the 30° at 8 s is before it
    assert m["land_cmd_s"] == 30.0 and m["disarm_s"] == 40.5
    assert m["land_to_disarm_s"] == pytest.approx(10.5)
    assert m["landed_disarmed_30s"] is True
    assert m["engagements_plant"] == 2 and m["reengagements_plant"] == 1
    assert m["engage_after_fault_ms"] == pytest.approx(12.0)
    assert m["engaged_before_fault"] is False
    assert m["override_losses"] == 1  # the release at the disarm is not a loss
    (loss,) = m["losses"]
    # the companion ran again at 20.004 s (after the timeout at 20.0 s), re-engaged at 20.008
    assert loss["stall"] == "companion" and loss["ran_again_s"] == pytest.approx(20.004)
    assert loss["ticks_after_running_again"] == 1 and loss["within_limit"] is True
    # override flag 0 in [10.012, 10.02) (no 100 Hz sample there) and [20.0, 20.01): the
    # sample at 20.00 s, 10 ms
    assert m["unengaged_s"] == pytest.approx(0.01, abs=1e-9)
    assert judge(PLAN, m) == []


def test_loss_without_stall_counts_from_the_loss():
    plan = FlightPlan(**{**PLAN.__dict__, "stall_target": None, "stall_ms": None,
                         "stall_after_s": None})
    ev = [e for e in synthetic_events() if not (e.kind == "override_engaged" and e.t_s > 20)]
    ev.append(Event(20.1, "override_engaged"))
    m = flight_metrics(synthetic_track(), sorted(ev, key=lambda e: e.t_s), plan, [])
    (loss,) = m["losses"]
    assert loss["stall"] is None and loss["ran_again_s"] == 20.0
    assert loss["ticks_after_running_again"] == round(0.1 / TICK_S) == 25
    # and without a stall the 0.5 m sag is over its 0.3 m limit
    assert judge(plan, m) == ["override lost without a stall", "altitude loss > 0.3 m"]


def test_a_companion_stall_counts_from_when_the_plant_heard_it_again():
    # SIGCONT at 20.004 s, but a loaded machine scheduled the companion only at 20.016 s
    # (companion_resumed) and it re-engaged at 20.020 s: 1 tick after it ran, 4 after SIGCONT
    ev = [e for e in synthetic_events() if not (e.kind == "override_engaged" and e.t_s > 20)]
    ev += [Event(20.016, "companion_resumed", {"silent_s": 0.116}),
           Event(20.020, "override_engaged")]
    m = flight_metrics(synthetic_track(), sorted(ev, key=lambda e: e.t_s), PLAN, [STALL])
    (loss,) = m["losses"]
    assert loss["ran_again_s"] == pytest.approx(20.016)
    assert loss["ticks_after_running_again"] == 1 and loss["within_limit"] is True
    assert loss["ticks_after_sigcont"] == 4
    # a companion that was heard again and still took 3 ticks is over the limit
    ev = [e for e in ev if not (e.kind == "override_engaged" and e.t_s > 20)]
    ev.append(Event(20.028, "override_engaged"))
    m = flight_metrics(synthetic_track(), sorted(ev, key=lambda e: e.t_s), PLAN, [STALL])
    (loss,) = m["losses"]
    assert loss["ticks_after_running_again"] == 3 and loss["within_limit"] is False


def test_plant_stall_catch_up_loss_counts_from_the_loss():
    # a stopped plant resumes at the tick where it stopped (start = resume); its catch-up burst
    # times out later: re-engagement is counted from the loss
    st = Stall("plant", 100, wall_ms=100.0, start_sim_s=19.9, resume_sim_s=19.9)
    m = flight_metrics(synthetic_track(), synthetic_events(), PLAN, [st])
    (loss,) = m["losses"]
    assert loss["stall"] == "plant" and loss["ran_again_s"] == 20.0
    assert loss["ticks_after_running_again"] == 2 and loss["within_limit"] is True


def test_loss_never_reengaged_and_long_after_the_stall():
    ev = [e for e in synthetic_events() if not (e.kind == "override_engaged" and e.t_s > 20)]
    st = Stall("companion", 50, wall_ms=50.0, start_sim_s=12.0, resume_sim_s=12.1)
    m = flight_metrics(synthetic_track(), ev, PLAN, [st])
    (loss,) = m["losses"]
    assert loss["stall"] is None  # 7.9 s after the stall: not its loss
    assert loss["reengaged_s"] is None and loss["ticks_after_running_again"] is None
    assert loss["within_limit"] is False
    assert "loss not re-engaged in 2 ticks" in judge(PLAN, m)


def test_second_touchdown_and_slow_disarm():
    ev = [e for e in synthetic_events() if e.kind != "disarm"]
    ev += [Event(38.6, "touchdown", {"crash": False}), Event(68.5, "disarm", {"reason": "x"})]
    m = flight_metrics(synthetic_track(), sorted(ev, key=lambda e: e.t_s), PLAN, [STALL])
    assert m["touchdowns"] == 2 and m["lost"] is False
    assert m["land_to_disarm_s"] == pytest.approx(38.5)
    assert m["landed_disarmed_30s"] is False
    assert judge(PLAN, m) == ["not disarmed on the ground in 30 s", "touchdowns 2"]


@pytest.mark.parametrize("extra, why", [
    ([Event(15.0, "touchdown", {"crash": False})], "ground contact at 15.00 s"),
    ([Event(39.0, "crash", {"reason": "speed"})], "crash (speed)"),
])
def test_lost_by_event(extra, why):
    m = flight_metrics(synthetic_track(), synthetic_events(extra), PLAN, [STALL])
    assert m["lost"] is True and why in m["lost_why"]
    assert "lost" in judge(PLAN, m)


def test_lost_by_leaving_the_box():
    tr = synthetic_track()
    tr.pos_N_m[(tr.t_s > 15) & (tr.t_s < 16), 1] = PLAN.box_horizontal_m + 0.5
    m = flight_metrics(tr, synthetic_events(), PLAN, [STALL])
    assert m["lost"] is True and "left the box at 15.01 s" in m["lost_why"]
    assert m["max_horizontal_m"] == pytest.approx(PLAN.box_horizontal_m + 0.5, abs=0.2)


def test_limits_of_altitude_and_tilt():
    tr = synthetic_track()
    w = (tr.t_s >= 10) & (tr.t_s <= 12)
    tr.pos_N_m[w, 2] += 0.6 * np.sin(math.pi * (tr.t_s[w] - 10) / 2)  # sag 0.5 m -> 1.1 m
    tr.q_NB[(tr.t_s >= 25) & (tr.t_s <= 26)] = _q_roll_pitch(0, 16)
    m = flight_metrics(tr, synthetic_events(), PLAN, [STALL])
    assert m["alt_loss_m"] == pytest.approx(1.1, abs=1e-6)
    assert m["max_tilt_deg"] == pytest.approx(16.0, abs=1e-4)
    assert judge(PLAN, m) == ["altitude loss > 1 m", "tilt > 15°"]
    no_stall = FlightPlan(**{**PLAN.__dict__, "stall_target": None, "stall_ms": None,
                             "stall_after_s": None})
    assert "altitude loss > 0.3 m" in judge(no_stall, m)


def test_a_spinning_airframe_is_judged_by_issue_14s_limits_not_the_hexarotors():
    """quad-seed001 flies every single failure as a spin (11.5° of steady tilt, a capture
    that overshoots): tilt is reported, not judged, and height by issue 14's 1.0 m."""
    from hexcore.airframe import load_airframe

    assert limits_for(load_airframe("hex-seed000")) is LIMITS
    assert limits_for(load_airframe("quad-seed001")) is LIMITS_SPIN
    tr = synthetic_track()
    w = (tr.t_s >= 10) & (tr.t_s <= 12)
    tr.pos_N_m[w, 2] += 0.6 * np.sin(math.pi * (tr.t_s[w] - 10) / 2)  # 1.1 m lost
    tr.q_NB[(tr.t_s >= 25) & (tr.t_s <= 26)] = _q_roll_pitch(0, 40)
    m = flight_metrics(tr, synthetic_events(), PLAN, [STALL])
    assert judge(PLAN, m, LIMITS_SPIN) == ["altitude loss > 1 m"]
    tr.pos_N_m[w, 2] -= 0.3 * np.sin(math.pi * (tr.t_s[w] - 10) / 2)  # 0.8 m lost
    m = flight_metrics(tr, synthetic_events(), PLAN, [STALL])
    assert judge(PLAN, m, LIMITS_SPIN) == []
    assert judge(PLAN, m) == ["tilt > 15°"]
    rec = FlightRecord(PLAN, None, metrics=m, failed=[])
    a = acceptance([rec], LIMITS_SPIN)
    assert a["flights_tilt_over_limit"] is None and "(not judged: spin)" in figure(a)
    assert acceptance([rec])["flights_tilt_over_limit"] == 1


def test_no_failure_is_a_failed_flight():
    ev = [e for e in synthetic_events() if e.kind != "fault"]
    m = flight_metrics(synthetic_track(), ev, PLAN, [STALL])
    assert m["fault_s"] is None and math.isnan(m["alt_loss_m"])
    assert m["engaged_before_fault"] is True  # engaged with no failure: a false detection
    assert judge(PLAN, m) == ["no failure"]  # nothing after a failure to judge


# --------------------------------------------------------------------------- the rest
def test_companion_counters(tmp_path):
    p = tmp_path / "companion.log"
    p.write_text("hexftc companion: estimate converged\n"
                 "hexftc companion: stopped; {'frames': 10, 'engagements': 2, "
                 "'reengagements': 1, 'link_lost': 0}\n")
    assert companion_counters(p) == {"frames": 10, "engagements": 2, "reengagements": 1,
                                     "link_lost": 0}
    p.write_text("hexftc companion: stopped; {broken\n")
    assert companion_counters(p) is None
    assert companion_counters(tmp_path / "missing.log") is None


def test_acceptance_table_and_figure(tmp_path):
    good = FlightRecord(PLAN, tmp_path)
    good.metrics = flight_metrics(synthetic_track(), synthetic_events(), PLAN, [STALL])
    good.failed = judge(PLAN, good.metrics)
    bad_plan = FlightPlan(**{**PLAN.__dict__, "index": 2, "stall_target": None,
                             "stall_ms": None, "stall_after_s": None, "hog": True,
                             "hog_core": 0})
    bad = FlightRecord(bad_plan, tmp_path)
    bad.metrics = flight_metrics(synthetic_track(), synthetic_events(), bad_plan, [])
    bad.failed = judge(bad_plan, bad.metrics)
    err = FlightRecord(FlightPlan(**{**PLAN.__dict__, "index": 3}), tmp_path,
                       error="plant not ready")
    err.metrics = {"error": "plant not ready"}
    err.failed = judge(err.plan, err.metrics)
    a = acceptance([good, bad, err])
    assert a["flights"] == 3 and a["passed"] == 1 and a["errors"] == 1
    assert a["override_losses_without_stall"] == 1 and a["override_losses_with_stall"] == 1
    assert a["stall_losses_not_reengaged_in_2_ticks"] == 0
    assert a["max_alt_loss_without_stall_m"] == pytest.approx(0.5)
    assert a["accepted"] is False
    f = figure(a)
    assert f.startswith("stress: 1/3 flights pass;") and f.endswith("NOT accepted")
    t = table([good, bad, err]).splitlines()
    assert len(t) == 4 and t[1].split()[-1] == "y" and t[2].split()[-1] == "FAIL"
    assert t[3].split()[-1] == "ERR"
    assert LIMITS["reengage_ticks"] == 2


@pytest.mark.parametrize("argv, msg", [
    (["--flights", "0"], "--flights"),
    (["--altitude", "5,3"], "--altitude"),
    (["--speed-factors", "1,x"], "--speed-factors"),
    (["--rescore", "/nonexistent/dir"], "--rescore"),
])
def test_cli_bad_input_is_one_line(argv, msg, tmp_path):
    r = subprocess.run([sys.executable, "-m", "hexftc.cli", "stress", "--out",
                        str(tmp_path / "o"), *argv], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert msg in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
