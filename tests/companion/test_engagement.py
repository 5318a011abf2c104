"""The companion's side of the engagement (issue 10): it compares what the plant reports
every frame with what it wants, re-engages with a back-off and a STATUSTEXT, infers nothing
from a link loss, hands back an engagement it does not want, and re-synchronises when the
plant's clock restarts (issue 18/20). In process: a Vehicle and a CompanionLoop stepped by
hand, with answers or frames withheld as a real link would lose them."""

from __future__ import annotations

import numpy as np
import pytest

from companion.loop import ENGAGE_WAIT_US, CompanionConfig, CompanionLoop
from sitl_plant.autopilot import MAV_RESULT, CommandResult
from sitl_plant.config import PlantConfig
from sitl_plant.vehicle import Vehicle

pytestmark = pytest.mark.slow


class Flight:
    """Vehicle + CompanionLoop, answers applied as the plant's server applies them."""

    def __init__(self, hexa, seed=7, altitude=3.0, loop=None):
        self.v = Vehicle(hexa, PlantConfig(initial_altitude_m=altitude), seed=seed)
        self.loop = loop or CompanionLoop(hexa, CompanionConfig())
        self.answers = []  # (frame time, OverrideCommand)
        self.texts = []

    def tick(self, deliver=True, answer=True):
        f = self.v.tick()
        if not deliver:
            return f, None
        ans = self.loop.step(f)
        self.answers.append((f.time_us, ans))
        self.texts += [t for _, t in self.loop.pop_statustexts()]
        if answer:
            if ans.engage:
                self.v.engage_override(True)
            if ans.command is not None:
                self.v.submit_override(ans.command)
            if ans.release:
                self.v.engage_override(False)
        return f, ans

    def run(self, s, **kw):
        for _ in range(int(round(s / 0.004))):
            self.tick(**kw)

    def converge(self):
        for _ in range(int(20 / 0.004)):
            self.tick()
            if self.loop.converged:
                break
        assert self.loop.converged

    def orbit_and_fail(self, radius, speed, motor, altitude):
        """Converge, orbit ``radius`` at ``speed`` for 12 s, then fail ``motor``."""
        self.converge()
        p = self.v.truth.pos_N_m
        assert self.v.orbit(np.array([p[0] + radius, p[1], -altitude]), radius, speed, 0).ok
        self.run(12.0)
        self.v.inject_motor_failure(motor, "off")

    def resume(self, backlog):
        """The companion runs again after a stall: its backlog estimated, the newest frame
        flown and answered (as companion.link does). Returns that answer."""
        for f in backlog[:-1]:
            self.loop.step(f, control=False)
        ans = self.loop.step(backlog[-1])
        if ans.engage:
            self.v.engage_override(True)
        self.v.submit_override(ans.command)
        return ans

    def tilts_deg(self, ticks):
        """Fly ``ticks`` ticks; the truth tilt of each (degrees)."""
        from hexcore.frames import tilt_angle_rad

        out = []
        for _ in range(ticks):
            self.tick()
            out.append(np.degrees(tilt_angle_rad(np.asarray(self.v.truth.q_NB))))
        return out

    def converge_and_fail(self, motor=1):
        self.converge()
        self.run(1.0)
        self.v.inject_motor_failure(motor, "off")
        self.run(0.5)
        assert self.loop.failed == (motor,) and self.v.override_engaged
        assert self.loop.counters["engagements"] == 1
        assert self.loop.status.state == "overriding"


def _engage_times(fl, since=0):
    return [t for t, a in fl.answers if a.engage and t >= since]


def test_answers_lost_for_150_ms_the_plant_releases_and_the_companion_re_engages(hexa):
    fl = Flight(hexa)
    fl.converge_and_fail()
    t_loss = fl.v.time_us
    states = []
    for _ in range(38):  # the companion hears every frame, the plant none of its answers
        fl.tick(answer=False)
        states.append(fl.loop.status.state)
    assert not fl.v.override_engaged
    assert fl.v.counters["override_timeouts"] == 1
    # as soon as a frame said "not engaged", the companion asked again (answer lost), then
    # backed off; it never claimed to be overriding while the plant flew its mixer
    t_rel = next(e.time_us for e in fl.v.events if e.kind == "override_timeout")
    asks = _engage_times(fl, t_loss)
    assert asks and asks[0] == t_rel + 4000  # the first frame reporting the release
    assert states[-1] == "engaging"
    assert all(s == "overriding"
               for s, (t, _) in zip(states, fl.answers[-38:], strict=True) if t <= t_rel)
    fl.run(0.2)  # answers get through again
    assert fl.v.override_engaged and fl.loop.status.state == "overriding"
    c = fl.loop.counters
    asks = _engage_times(fl, t_loss)  # the lost ones and the one that got through
    assert c["reengagements"] == len(asks) == 3 and c["override_lapses"] == 1
    assert any("re-engaging" in t for t in fl.texts)
    assert fl.v.truth.altitude_m == pytest.approx(3.0, abs=0.5) and not fl.v.crashed


def test_back_off_while_the_plant_keeps_refusing(hexa, monkeypatch):
    fl = Flight(hexa)
    fl.converge_and_fail()
    fl.v.engage_override(False)  # taken back (as by another party) ...
    real = fl.v.engage_override
    refused = []

    def refuse(engage=True):  # ... and refused for 1 s
        if engage and fl.v.time_us < t_end:
            refused.append(fl.v.time_us)
            return CommandResult(MAV_RESULT.DENIED, "test refuses")
        return real(engage)

    t_end = fl.v.time_us + 1_000_000
    monkeypatch.setattr(fl.v, "engage_override", refuse)
    t0 = fl.v.time_us
    fl.run(1.5)
    asks = _engage_times(fl, t0)
    gaps = np.diff(asks)
    # 20 ms, then doubling: 20, 40, 80, 160, 320 ms (simulation time)
    assert list(gaps[:5]) == [ENGAGE_WAIT_US * 2**k for k in range(5)]
    assert len(refused) == len([t for t in asks if t < t_end])
    assert fl.v.override_engaged  # accepted once the plant stopped refusing
    n = fl.loop.counters["reengagements"]
    assert n == len(asks) and sum("re-engaging" in t for t in fl.texts) == n


def test_a_stalled_plant_is_not_a_release(hexa):
    """No frames for 300 ms of wall time (the adapter's watchdog fires) while the plant,
    stopped, still has the override engaged: the companion carries on without asking."""
    fl = Flight(hexa)
    fl.converge_and_fail()
    fl.loop.on_link_timeout()  # what CompanionLink.poll does after link_loss_s of wall time
    assert fl.loop.status.state == "link-lost"
    fl.run(1.0)
    c = fl.loop.counters
    assert c["engagements"] == 1 and c["reengagements"] == 0 and c["override_lapses"] == 0
    assert fl.v.override_engaged and fl.loop.status.state == "overriding"
    assert fl.v.counters["override_timeouts"] == 0


def test_a_companion_stall_releases_at_the_plant_and_it_re_engages_in_its_first_answer(hexa):
    fl = Flight(hexa)
    fl.converge_and_fail()
    for _ in range(38):  # 152 ms of frames the companion does not hear
        fl.tick(deliver=False)
    assert not fl.v.override_engaged
    f, ans = fl.tick()
    assert ans.engage and ans.command is not None  # the very first answer asks again
    f, _ = fl.tick()
    assert f.override_engaged and fl.loop.status.state == "overriding"
    assert fl.loop.counters["reengagements"] == 1


def test_a_backlog_after_a_stall_is_engaged_ahead_from_its_newest_frame(hexa):
    """A 300 ms companion stall: 75 frames queue while the plant's watchdog takes the motors
    back. engage_ahead on the newest asks at once (with the last command); stepping the
    backlog afterwards neither cancels that request nor asks again."""
    fl = Flight(hexa)
    fl.converge_and_fail()
    last_cmd = fl.loop._last_cmd.copy()
    backlog = [fl.tick(deliver=False)[0] for _ in range(75)]
    newest = backlog[-1]
    assert not newest.override_engaged and backlog[0].override_engaged
    # frames the loop has stepped already are not ahead of anything
    assert fl.loop.engage_ahead(fl.answers[-1][0], False) is None
    ans = fl.loop.engage_ahead(newest.time_us, newest.override_engaged)
    assert ans.engage and ans.time_us == newest.time_us
    np.testing.assert_array_equal(ans.command, last_cmd)
    assert fl.loop.engage_ahead(newest.time_us, False) is None  # asked: not twice
    fl.v.engage_override(True)
    fl.v.submit_override(ans.command)
    t_ekf = fl.loop.ekf.time_us
    # as companion.link steps a backlog: the estimator takes every frame, only the newest
    # (the one answered) is flown
    answers = [fl.loop.step(f, control=False) for f in backlog[:-1]]
    assert all(a.command is None and not a.engage and not a.release for a in answers)
    assert fl.loop.ekf.time_us > t_ekf and fl.loop.counters["control_skipped"] == 74
    last = fl.loop.step(backlog[-1])
    assert last.command is not None and not last.engage  # asked already (ahead)
    assert fl.loop.counters["override_lapses"] == 1
    fl.v.submit_override(last.command)
    fl.run(0.5)
    c = fl.loop.counters
    assert c["engagements"] == 2 and c["reengagements"] == 1 and c["engaged_ahead"] == 1
    assert fl.loop._engage_req_us is None  # the plant's engagement honoured the request
    assert fl.v.override_engaged and fl.loop.status.state == "overriding"
    assert sum("re-engaging" in t for t in fl.texts) == 1
    assert not fl.v.crashed


def test_a_lapse_seen_only_by_the_newest_frame_of_a_backlog_is_counted(hexa):
    """A companion that falls behind (a loaded machine) steps every frame up to the plant's
    watchdog loss in one poll, its answers too late; the next poll's backlog holds only
    frames from after the loss. engage_ahead sees the lapse in the newest report, and no
    frame of the backlog shows an engaged plant any more: the lapse is counted there, once,
    beside its re-engagement (found by `make test` beside a CPU hog: override_lapses 0, one
    re-engagement, one plant timeout)."""
    fl = Flight(hexa)
    fl.converge_and_fail()
    # frames stepped, their answers never reaching the plant, until its watchdog lets go
    while True:
        f, _ = fl.tick(deliver=False)
        if not f.override_engaged:
            break
        fl.loop.step(f)
    backlog = [f] + [fl.tick(deliver=False)[0] for _ in range(4)]
    assert not any(b.override_engaged for b in backlog)
    assert fl.loop.counters["override_lapses"] == 0
    ans = fl.loop.engage_ahead(backlog[-1].time_us, False)
    assert ans is not None and ans.engage
    fl.v.engage_override(True)
    fl.v.submit_override(ans.command)
    fl.resume(backlog)
    fl.run(0.5)
    c = fl.loop.counters
    assert c["override_lapses"] == 1 and c["reengagements"] == 1 and c["engaged_ahead"] == 1
    assert fl.v.override_engaged and fl.loop.status.state == "overriding"


def test_engage_ahead_does_nothing_when_the_plant_has_the_override_or_none_is_wanted(hexa):
    fl = Flight(hexa)
    for _ in range(500):
        fl.tick()
    t = fl.v.time_us + 4000
    assert fl.loop.engage_ahead(t, False) is None  # monitoring: nothing isolated
    fl.converge_and_fail()
    t = fl.v.time_us + 4000
    assert fl.loop.engage_ahead(t, True) is None  # still engaged at the plant
    assert fl.loop.counters["engagements"] == 1


def test_an_engagement_the_companion_does_not_want_is_handed_back(hexa):
    fl = Flight(hexa)
    for _ in range(500):
        fl.tick()
    fl.v.engage_override(True)  # left engaged by a companion that was restarted
    f, ans = fl.tick()
    assert f.override_engaged and ans.release and ans.command is None  # at once
    f, _ = fl.tick()
    fl.tick()
    assert not f.override_engaged and fl.loop.counters["unwanted_releases"] == 1


def test_the_override_is_kept_through_landing_until_disarm(hexa):
    """Land after the failure: the companion never releases while armed; the plant's
    release, if any, is the disarm."""
    fl = Flight(hexa)
    fl.converge_and_fail()
    fl.v.land()
    armed_releases = []
    sources = set()
    for _ in range(int(30 / 0.004)):
        f, ans = fl.tick()
        if ans is not None and ans.release and f.armed:
            armed_releases.append(f.time_us)
        if f.armed:
            sources.add(f.motors.source)
        if not fl.v.armed:
            break
    assert not fl.v.armed  # landed and disarmed within 30 s
    assert armed_releases == [] and sources == {"override"}  # no lapse on the way down
    kinds = [e.kind for e in fl.v.events]
    assert "override_timeout" not in kinds and kinds.count("touchdown") == 1
    rel = [e for e in fl.v.events if e.kind == "override_released"]
    assert len(rel) == 1 and rel[0].data["reason"] == "disarmed"
    assert fl.loop.counters["reengagements"] == 0


def test_a_restarted_plant_is_detected_and_the_companion_takes_over_again(hexa):
    fl = Flight(hexa)
    fl.converge_and_fail()
    t_old = fl.v.time_us
    # the plant restarts: a new vehicle, simulation time from 0
    fl.v = Vehicle(hexa, PlantConfig(initial_altitude_m=3.0), seed=8)
    fl.tick()
    assert fl.loop.counters["time_resets"] == 0  # one frame behind could be a stray one
    for _ in range(4):
        fl.tick()
    c = fl.loop.counters
    assert c["time_resets"] == 1
    assert any("time reset" in t for t in fl.texts)
    assert fl.loop.state == "converging" and fl.loop.failed == ()
    t_reset = fl.v.time_us
    # accepted again at once: every frame from the 5th on is answered with a command
    fl.run(0.1)
    assert all(a.command is not None or not fl.loop.overriding for t, a in fl.answers[-25:])
    assert c["frames_out_of_order"] == 4 and fl.loop._last_time_us == fl.v.time_us
    assert t_reset < t_old
    # converges on the new vehicle and takes over when a motor fails there
    for _ in range(int(20 / 0.004)):
        fl.tick()
        if fl.loop.converged:
            break
    assert fl.loop.converged
    fl.run(1.0)
    fl.v.inject_motor_failure(2, "off")
    fl.run(0.5)
    assert fl.loop.failed == (2,) and fl.v.override_engaged
    assert c["reengagements"] == 1  # the second engagement of this companion's life
    fl.run(2.0)
    assert not fl.v.crashed and fl.v.truth.altitude_m == pytest.approx(3.0, abs=0.5)


def test_the_plants_takeover_brakes_from_where_the_vehicle_is_not_from_its_orbit_setpoint(hexa):
    """Stress flight 22 (issue 10), in process: an orbit (4.7 m at 2.9 m/s, 19.2 m), motor 3
    fails, the companion flies it off the orbit, then stalls for 600 ms (300 ms at 2×). The
    plant takes the motors back after COM_OVR_LOSS_T and brakes to a hold. Its navigator kept
    the orbit going meanwhile, metres from the vehicle; braking from that setpoint tilted to
    MPC_TILTMAX_AIR (46°). The hold starts from the estimate, and the takeover stays level;
    the companion's recapture after its stall too."""
    from hexcore.frames import tilt_angle_rad

    fl = Flight(hexa, seed=3, altitude=19.2)
    v = fl.v
    v.params.set("CA_FAILURE_MODE", 1)
    fl.orbit_and_fail(4.7, 2.9, motor=3, altitude=19.2)
    fl.run(0.5)
    v.report_motor_failures(fl.loop.failed)  # as the server passes FTC_FAILED
    fl.run(4.5)
    assert fl.loop.failed == (3,) and v.override_engaged
    sp = v.autopilot.last_sp
    est = v.autopilot.state.est
    # the companion does not fly the autopilot's orbit: the setpoint is metres away
    assert np.hypot(sp.pos[0] - est.pos[0], sp.pos[1] - est.pos[1]) > 3.0
    tilt_deg, first_sp, released, backlog = [], None, False, []
    for _ in range(150):  # 600 ms the companion does not hear
        backlog.append(fl.tick(deliver=False)[0])
        if released and first_sp is None:  # the first setpoint the autopilot flies again
            first_sp, est = v.autopilot.last_sp, v.autopilot.state.est
        released = released or not v.override_engaged
        tilt_deg.append(np.degrees(tilt_angle_rad(np.asarray(v.truth.q_NB))))
    assert first_sp is not None and type(v.autopilot.state.traj).__name__ == "Brake"
    np.testing.assert_allclose(first_sp.pos, est.pos, atol=0.1)
    np.testing.assert_allclose(first_sp.vel, est.vel, atol=0.1)
    assert max(tilt_deg) < 15.0, max(tilt_deg)
    assert not v.crashed
    # the companion runs again: its backlog estimated, the newest frame flown (as
    # companion.link does). Its reference shaper's state is 600 ms old: it restarts from the
    # vehicle's state (catching up from the old reference tilted this recapture to 17°)
    ans = fl.resume(backlog)
    assert ans.engage and ans.command is not None
    tilt_deg = fl.tilts_deg(375)
    assert max(tilt_deg) < 15.0, max(tilt_deg)
    assert v.override_engaged and fl.loop.counters.get("shaper_restarts") == 1


def test_a_short_companion_stall_in_an_orbit_does_not_jump_the_reference(hexa):
    """Stress flight 12 (issue 10): orbit 3.7 m at 2.7 m/s, 5 m up, motor 1 failed, a 100 ms
    companion stall 9.6 s later, its backlog estimated and the newest frame flown. The shaped
    reference lags the orbit's setpoint; restarting the shaper on that setpoint after the gap
    stepped the reference and tilted to 18°. It restarts from the vehicle's state."""
    fl = Flight(hexa, seed=3, altitude=5.0)
    v = fl.v
    fl.orbit_and_fail(3.7, 2.7, motor=1, altitude=5.0)
    fl.run(9.6)
    assert fl.loop.failed == (1,) and v.override_engaged
    fl.resume([fl.tick(deliver=False)[0] for _ in range(25)])
    assert fl.loop.counters.get("shaper_restarts") == 1
    tilt_deg = fl.tilts_deg(500)
    assert max(tilt_deg) < 12.0, max(tilt_deg)
    assert not v.crashed


@pytest.mark.slow
def test_a_plug_in_restarts_its_own_states_after_a_companion_stall():
    """Seed 002's plug-in holding the seed 002 hexacopter at 2 m; the companion stalls for
    600 ms of simulation (300 ms at 2×), the plant takes the motors back, and the companion
    runs again from its backlog's newest frame. Stepped on across the gap, the observer's
    σ is the whole gap's motion and its injection a large, wrong disturbance estimate (in
    real time at 2× this recapture tilted to 62°); the loop calls the plug-in's ``restart``
    after a control gap, as it restarts its reference shaper."""
    from companion.control.plugins import controller_factory
    from hexcore.airframe import load_airframe
    from hexcore.frames import tilt_angle_rad

    af = load_airframe("hex-seed002")
    loop = CompanionLoop(af, CompanionConfig(plugin_engage_height_m=1.0),
                         controller_factory=controller_factory("seed002-retuned"))
    fl = Flight(af, seed=3, altitude=2.0, loop=loop)
    fl.converge()
    fl.run(4.0)
    v = fl.v
    assert loop.status.strategy == "plugin" and v.override_engaged
    backlog = [fl.tick(deliver=False)[0] for _ in range(150)]
    assert not v.override_engaged  # the plant took the motors back
    ans = fl.resume(backlog)
    assert ans.engage and ans.command is not None
    tilt_deg = []
    for _ in range(500):
        fl.tick()
        tilt_deg.append(np.degrees(tilt_angle_rad(np.asarray(v.truth.q_NB))))
    assert loop.counters.get("controller_restarts") == 1
    assert v.override_engaged and not v.crashed
    assert max(tilt_deg) < 10.0, max(tilt_deg)
