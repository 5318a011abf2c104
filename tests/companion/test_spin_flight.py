"""Seed 001's spinning hover in the companion: strategy choice, and one flight in process
(the four failures with and without wind are benchmarks/seed001_spin.py's, docs/seed001.md)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.control.strategies import plan
from hexcore.airframe import load_airframe


@pytest.mark.slow  # two spin searches
def test_spin_strategy_only_where_the_core_finds_a_spin():
    q1 = load_airframe("quad-seed001")
    s = plan(q1, (2,))
    assert s.name == "spin" and s.failure_class == "spin" and s.failed == (2,)
    # quad-seed000's motors cannot reach the spin (7284 rpm > 7000): controlled descent
    assert plan(load_airframe("quad-seed000"), (2,)).name == "descent"
    # a deep partial loss on the quadrotor (a rotor spinning down, first isolated partial)
    e = np.ones(4)
    e[1] = 0.5
    s = plan(q1, (), e)
    assert s.name == "spin" and s.failed == (2,)
    e[1] = 0.8
    assert plan(q1, (), e).name == "partial"
    # the hexarotor's single failures are untouched (level yaw-relaxed hovers exist)
    assert plan(load_airframe("hex-seed000"), (1,)).name != "spin"


@pytest.mark.slow
def test_quad_loses_motor_3_in_wind_spins_holds_and_lands():
    from hexftc.seed001 import fly_spin_hover

    r = fly_spin_hover(load_airframe("quad-seed001"), 3, wind=True, seed=1, hover_s=10.0)
    assert r["isolated"] == [3] and r["strategy"] == "spin"
    assert r["detect_ms"] is not None and r["detect_ms"] < 50
    assert r["alt_loss_m"] <= 1.0
    assert r["drift_m"] <= 2.0
    assert not r["crashed_in_hover"]
    assert r["touchdown_m_s"] is not None and r["touchdown_m_s"] <= 1.5
    assert not r["touchdown_crash"]
    assert abs(r["yaw_rate_B_rad_s"]) > 10.0  # it flew the spin, not a level hover


@pytest.mark.slow  # the start-up analysis of the quadrotor's sets
def test_the_spin_regulators_are_built_at_start_up_not_in_the_isolating_tick():
    """Building a spin regulator (linearisation, Riccati solves) took 13 ms inside the tick
    that confirmed the failure: in real time 6 unanswered ticks at 2x while the spin was
    being caught. The loop builds every single failure's regulator at start-up."""
    from companion.control import spin
    from companion.loop import CompanionConfig, CompanionLoop

    q1 = load_airframe("quad-seed001")
    spin._regulator.cache_clear()
    CompanionLoop(q1, CompanionConfig())
    built = spin._regulator.cache_info()
    assert built.currsize == 4  # motors 1-4: each single failure of quad-seed001 spins
    c = spin.SpinController(q1, plan(q1, (3,)))
    after = spin._regulator.cache_info()
    assert after.misses == built.misses and after.hits == built.hits + 1
    assert c.sol.remaining == (1, 2, 4)
    # without the plans precomputed nothing is built ahead (tests that want a cold start)
    spin._regulator.cache_clear()
    CompanionLoop(q1, CompanionConfig(precompute_plans=False))
    assert spin._regulator.cache_info().currsize == 0
