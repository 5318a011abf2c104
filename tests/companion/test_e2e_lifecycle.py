"""The override's lifecycle with the real processes (issues 10, 18, 20): kill -9 of the
companion while it overrides, SIGSTOP of the plant and of the companion, a plant restarted
under a running companion. Signed link, real time, the plant hovering armed at 5 m; motor
failures injected over the GCS link (MAV_CMD_INJECT_FAILURE). Only what the product decides
is asserted (event order, counts, simulation-time bounds); wall-clock figures are in
``benchmarks/override_lifecycle.py``."""

from __future__ import annotations

import ast
import re
import signal
import time

import pytest

from tests.companion.lifecycle import Stack

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

LOSS_MS = 100.0  # COM_OVR_LOSS_T default
TICK_MS = 4.0


def _counters(proc) -> dict:
    line = next(x for _, x in reversed(proc.out) if "stopped; {" in x)
    return ast.literal_eval(line.split("stopped; ", 1)[1])


def _overriding(st: Stack) -> float:
    st.start_plant()
    st.start_companion()
    t = st.converged()
    time.sleep(1.0)
    st.gcs.fail_motor(1)
    t_eng, _ = st.plant.wait_line("override_engaged", 15, "err", after=t)
    time.sleep(1.0)
    return t_eng


@pytest.fixture
def stack(tmp_path):
    st = Stack(tmp_path)
    yield st
    st.close()


def test_kill_9_of_the_overriding_companion_and_a_restarted_companion(stack):
    st = stack
    _overriding(st)
    st.companion.kill9()
    time.sleep(1.0)
    # the plant has the motors back: its last override event is a timeout (on a loaded
    # machine the companion may have lapsed and re-engaged before; every timeout obeys the
    # rule): more than COM_OVR_LOSS_T of silence, taken back within one more tick
    last = max(st.plant.events("override_timeout") + st.plant.events("override_engaged"),
               key=lambda e: e[1])
    assert last[2] == "override_timeout"
    for ev in st.plant.events("override_timeout"):
        silent_ms = float(re.search(r"silent_ms=([0-9.]+)", ev[3]).group(1))
        assert LOSS_MS < silent_ms <= LOSS_MS + TICK_MS
    assert any("timed out" in text for t, text in st.gcs.texts if t >= last[0] - 0.5)
    # (what the plant's own mixer then does with five motors is not this test's business)
    # a restarted companion is heard and answered at once (its frames are fresh: the
    # signing timestamps follow the clock)
    t_restart = time.monotonic()
    st.start_companion()
    st.plant.wait_line("companion connected", 20, "err", after=t_restart)
    time.sleep(2.0)
    st.companion.stop()
    c = _counters(st.companion)
    assert c["frames"] > 100 and c.get("wire_old_timestamp", 0) == 0
    assert c.get("wire_bad_signature", 0) == 0


def test_a_restarted_companion_takes_over_the_already_failed_motor(stack):
    st = stack
    _overriding(st)
    t_kill = st.companion.kill9()
    st.plant.wait_line("override_timeout", 10, "err", after=t_kill)
    st.start_companion()
    st.plant.wait_line("override_engaged", 30, "err", after=t_kill)


def test_stalls_of_the_plant_and_of_the_companion_while_overriding(stack):
    st = stack
    _overriding(st)
    # the plant descheduled for 100 ms: it catches up without calling that a loss
    for _ in range(3):
        st.plant.signal(signal.SIGSTOP)
        time.sleep(0.1)
        st.plant.signal(signal.SIGCONT)
        time.sleep(1.0)
    assert st.plant.events("override_timeout") == []
    # the companion stopped for 100 ms: the plant may take the motors back (no answer for
    # COM_OVR_LOSS_T); the companion sees the release in its next frame and re-engages
    for _ in range(3):
        st.companion.signal(signal.SIGSTOP)
        time.sleep(0.1)
        st.companion.signal(signal.SIGCONT)
        time.sleep(1.0)
    timeouts = st.plant.events("override_timeout")
    engaged = st.plant.events("override_engaged")
    assert len(engaged) == 1 + len(timeouts)
    for to, eng in zip(timeouts, engaged[1:], strict=True):
        assert eng[1] > to[1]  # every loss re-engaged
    assert not st.plant.events("crash")
    st.companion.stop()
    c = _counters(st.companion)
    assert c["reengagements"] == len(timeouts) == c["override_lapses"]


def test_plant_restarted_under_a_running_companion(stack):
    st = stack
    _overriding(st)
    t_kill = st.plant.kill9()
    time.sleep(0.5)
    plant2 = st.start_plant(1)
    _, line = plant2.wait_line("companion connected", 10, "err")
    # accepted again within 1 s of simulation time of the new plant (the companion
    # heartbeats at 5 Hz while it hears nothing)
    assert float(re.search(r"t=([0-9.]+) s", line).group(1)) <= 1.0
    st.companion.wait_line("plant time reset", 10, after=t_kill)
    # a new flight: converges again, takes over when a motor fails on the new plant
    t_conv = st.converged(after=t_kill)
    time.sleep(1.0)
    st.gcs.fail_motor(3)
    plant2.wait_line("override_engaged", 15, "err", after=t_conv)
    time.sleep(1.0)
    assert not plant2.events("crash") and not plant2.events("override_timeout")
    st.companion.stop()
    c = _counters(st.companion)
    assert c["time_resets"] == 1 and c.get("wire_old_timestamp", 0) == 0
