"""CompanionLoop against the independent truth-state MiniPlant (no sitl_plant needed)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from companion.loop import CompanionConfig, CompanionLoop
from hexcore.errors import ConfigError
from hexcore.messages import MOTOR_STOP

from .truthsim import MiniPlant


def fly(af, motor=None, strategy="auto", seconds=11.0, fail_at_s=8.0, seed=0, mutate=None):
    pl = MiniPlant(af, np.random.default_rng(seed))
    loop = CompanionLoop(af, CompanionConfig(strategy=strategy))
    answers = []
    tilt, drop = 0.0, 0.0
    for k in range(int(seconds * 250)):
        if motor is not None and k == int(fail_at_s * 250):
            pl.fail(motor)
        fr = pl.tick()
        if mutate is not None:
            fr = mutate(k, fr)
        ans = loop.step(fr)
        answers.append((fr.time_us, ans))
        pl.apply(ans)
        if k >= fail_at_s * 250:
            tilt = max(tilt, pl.sim.tilt_deg())
            drop = max(drop, pl.sim.pos[2] - pl.target[2])
    return pl, loop, answers, tilt, drop


@pytest.mark.slow
@pytest.mark.parametrize("motor,strategy", [(1, "auto"), (4, "yaw-held")])
def test_single_failure_engages_within_one_tick_and_flies_on(hexa, motor, strategy):
    pl, loop, answers, tilt, drop = fly(hexa, motor, strategy)
    assert loop.failed == (motor,)
    latency_ms = (loop.detection_time_us - pl.fault_time_us) / 1000
    assert 0 < latency_ms <= 30
    # the answer to the detecting frame engages and carries the first command
    engaged = [a for t, a in answers if a.engage]
    assert len(engaged) == 1 and engaged[0].time_us == loop.detection_time_us
    assert engaged[0].command is not None and np.all(np.isfinite(engaged[0].command))
    # once the spin-down confirms a complete failure the dead motor is commanded to stop
    assert answers[-1][1].command[motor - 1] == MOTOR_STOP
    assert tilt < 15 and drop < 0.2
    assert np.linalg.norm(pl.sim.pos - pl.target) < 0.5
    texts = [t for _, t in loop.pop_statustexts()]
    assert any(t.startswith(f"motor {motor} failed, yaw-relaxed, continuing") for t in texts)
    st = loop.status
    assert st.state == "overriding" and st.failed_motors == (motor,)
    assert st.strategy == "yaw-held"  # auto flies seed 000's Type I for a single failure


def test_bad_config_is_a_user_error(hexa):
    with pytest.raises(ConfigError):
        CompanionConfig(strategy="magic")
    with pytest.raises(ConfigError):
        CompanionConfig(on_failure="panic")


def test_stale_duplicated_and_bad_frames_are_counted(hexa):
    pl = MiniPlant(hexa, np.random.default_rng(1))
    loop = CompanionLoop(hexa)
    frames = [pl.tick() for _ in range(50)]
    for fr in frames[:40]:
        loop.step(fr)
    dup = loop.step(copy.deepcopy(frames[39]))
    old = loop.step(copy.deepcopy(frames[10]))
    assert dup.command is None and not dup.engage and old.command is None
    assert loop.counters["frames_duplicate"] == 1
    assert loop.counters["frames_out_of_order"] == 1
    fr = frames[40]
    fr.imu[0].accel_B_m_s2 = np.array([np.nan, 1.0, 2.0])
    loop.step(fr)
    assert loop.ekf.status.counters["imu_rejected"] == 1
    # a 200 ms hole in the stream is a lost link, reported, then the link comes back
    for _ in range(50):
        pl.tick()
    loop.step(pl.tick())
    assert loop.counters["link_lost"] == 1
    texts = [t for _, t in loop.pop_statustexts()]
    assert "companion: link lost, override stopped" in texts
    assert "companion: link back" in texts
    assert loop.state != "link-lost"


@pytest.mark.parametrize("t_us, first_s, expect, total", [
    ([1000, 2000, 3000, 4000], 1e-3, [1e-3, 1e-3, 1e-3, 1e-3], 4e-3),
    ([1000, 2500, 3000, 3000], 1e-3, [1.5e-3, 1.5e-3, 0.5e-3, 1e-4], 3.5e-3),  # 0 → 0.1 ms
    ([0, 9000], 1e-3, [5e-3, 5e-3], 18e-3),  # a gap: clipped to 5 ms, the sum is not
    ([7000], 1e-3, [1e-3], 1e-3),  # one sample: the nominal interval
])
def test_tick_intervals_by_hand(t_us, first_s, expect, total):
    """The detector's sample intervals (CompanionLoop._tick_dts's compiled part): the
    intervals between the tick's IMU samples, the first equal to the second, clipped to
    [0.1, 5] ms; the unclipped sum is the tick's length."""
    from companion.loop import _tick_intervals

    out = np.full(len(t_us), np.nan)
    got = _tick_intervals(np.array(t_us, dtype=np.int64), first_s, out)
    assert out == pytest.approx(expect, abs=1e-15)
    assert got == pytest.approx(total, abs=1e-15)
