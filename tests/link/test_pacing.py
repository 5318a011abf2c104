"""Real-time pacing and the lockstep gate, with a fake clock, and lockstep over UDP."""

from __future__ import annotations

import threading
import time

import pytest

from hexcore.mavframe import split_frames
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.pacing import LockstepGate, Pacer
from tests.link.rig import Rig


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_pacer_maps_simulation_time_to_wall_time_at_the_speed_factor():
    c = Clock()
    p = Pacer(4.0, c)
    p.start(0)
    assert p.due_at(4000) == pytest.approx(100.001)  # 4 ms of simulation at 4x = 1 ms
    assert p.due_at(1_000_000) == pytest.approx(100.25)
    c.t = 100.25
    assert p.achieved_speed(1_000_000) == pytest.approx(4.0)


def test_pacer_unpaced_is_always_due():
    p = Pacer(0.0, Clock())
    p.start(0)
    assert p.due_at(10**9) == float("-inf")


def test_pacer_reanchors_instead_of_sprinting_after_a_stall():
    c = Clock()
    p = Pacer(1.0, c, max_lag_s=0.2)
    p.start(0)
    c.t += 5.0  # the machine stalled 5 s
    p.check_lag(4000)
    assert p.slips == 1
    assert p.due_at(4000) == pytest.approx(c.t)
    assert p.due_at(8000) == pytest.approx(c.t + 0.004)


def test_gate_holds_until_the_matching_answer():
    c = Clock()
    g = LockstepGate(True, c, alive_s=1.0, answer_timeout_s=0.5)
    g.companion_seen()
    g.sent(4000)
    assert not g.is_open()
    assert not g.answered(0)  # stale answer for an older tick
    assert not g.is_open()
    assert g.answered(4000) and g.is_open()
    assert g.counters["stale_answers"] == 1 and g.counters["answered"] == 1


def test_gate_times_out_a_lost_answer_and_counts_it():
    c = Clock()
    g = LockstepGate(True, c, alive_s=1.0, answer_timeout_s=0.5)
    g.companion_seen()
    g.sent(4000)
    c.t += 0.4
    assert not g.is_open()
    c.t += 0.2
    assert g.is_open() and g.counters["answer_timeouts"] == 1


def test_gate_runs_free_without_a_companion():
    c = Clock()
    g = LockstepGate(True, c, alive_s=1.0)
    g.sent(4000)  # nobody ever heard
    assert g.is_open()
    g.companion_seen()
    c.t += 1.5
    g.sent(8000)
    assert g.is_open()


def test_gate_disabled_never_holds():
    c = Clock()
    g = LockstepGate(False, c)
    g.companion_seen()
    g.sent(4000)
    assert g.is_open()


def _record_spins(monkeypatch) -> list:
    """The spin each of the server's waits asked for (hexcore.realtime.wait_readable)."""
    import sitl_plant.link.server as server

    spins = []
    real = server.wait_readable

    def recording(fds, timeout_s, spin_s=0.0):
        spins.append(spin_s)
        return real(fds, timeout_s, spin_s)

    monkeypatch.setattr(server, "wait_readable", recording)
    return spins


def test_lockstep_over_udp_waits_for_each_answer(monkeypatch):
    """A tick's sensor datagram is sent only after the previous one was answered; unpaced,
    the plant polls for the answer before it sleeps."""
    from hexcore.realtime import LOCKSTEP_SPIN_S

    spins = _record_spins(monkeypatch)
    rig = Rig(lockstep=True)
    rig.server.cfg.stop_at_s = 3.0
    rig.server.cfg.speed_factor = 0.0
    rig.server.pacer.speed = 0.0
    comp = rig.comp
    hb = M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)
    comp.send(hb)
    t = threading.Thread(target=rig.server.run, daemon=True)
    from sitl_plant.link.mav import new_codec

    dec = new_codec(250, 0)
    seen = []
    try:
        t.start()
        comp.sock.setblocking(True)
        comp.sock.settimeout(20.0)  # bounds waiting only
        withheld = False
        while len(seen) < 300:
            data, _ = comp.sock.recvfrom(65535)
            msgs = [dec.decode(bytearray(f.buf)) for f in split_frames(data)]
            imu = [m for m in msgs if m.get_type() == "HIGHRES_IMU"]
            if not imu:
                continue
            tick_us = imu[-1].time_usec
            seen.append(tick_us)
            if len(seen) == 100 and not withheld:
                # hold the answer for 0.2 s: no new tick may arrive meanwhile
                withheld = True
                comp.sock.settimeout(0.2)
                with pytest.raises(TimeoutError):
                    comp.sock.recvfrom(65535)
                comp.sock.settimeout(20.0)  # bounds waiting only
            comp.send(M.MAVLink_set_actuator_control_target_message(tick_us, 0, 1, 1, [0.0] * 8))
            if len(seen) % 50 == 0:
                comp.send(hb)
        assert seen == [seen[0] + 4000 * k for k in range(len(seen))]  # no tick skipped
        assert rig.server.gate.counters["answered"] >= 299
        assert rig.server.gate.counters["answer_timeouts"] == 0
        assert spins.count(LOCKSTEP_SPIN_S) >= 250  # awaiting the answers
    finally:
        rig.server.stop()
        t.join(5)
        for c in (rig.api, rig.gcs, rig.comp):
            c.close()


def test_realtime_pacing_runs_near_the_speed_factor(monkeypatch):
    """Not a timing assertion on this machine's speed: 2x is far below what it can do. A
    paced plant never spins while it waits."""
    spins = _record_spins(monkeypatch)
    rig = Rig()
    rig.server.cfg.stop_at_s = 1.0
    rig.server.pacer.speed = 2.0
    t0 = time.monotonic()
    summary = rig.server.run()
    wall = time.monotonic() - t0
    for c in (rig.api, rig.gcs, rig.comp):
        c.close()
    assert summary["sim_time_s"] == pytest.approx(1.0, abs=0.005)
    assert wall >= 0.49  # never faster than asked
    assert summary["achieved_speed"] <= 2.05
    assert spins and set(spins) == {0.0}
