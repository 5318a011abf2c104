"""Mixer fast path against hexcore's allocator; trajectory generators against hand values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.effectiveness import hover_effectiveness
from sitl_plant.controller import AutopilotCascade
from sitl_plant.params import ParamStore
from sitl_plant.trajectory import Descent, Orbit, Segment, trapezoid


def test_mixer_fast_path_is_the_allocators_answer(hexa):
    c = AutopilotCascade(hexa, ParamStore())
    rng = np.random.default_rng(0)
    B = hover_effectiveness(hexa)
    for _ in range(500):
        w = np.array([rng.normal(0, 0.6), rng.normal(0, 0.6), rng.normal(0, 0.15), rng.uniform(4, 45)])
        u, sat = c.mix(w)
        ref = c.allocator.allocate(w, warm_start=False)
        assert np.allclose(u, ref.u_rpm2, rtol=0, atol=1e-9 * hexa.motor.omega_max_rpm**2)
        assert sat == ref.saturated
        if not sat:
            assert np.allclose(B @ u, w, rtol=1e-6, atol=1e-6)
    assert c.mixer_fast > 50 and c.mixer_full > 50  # both paths exercised


def test_clip_mixer_is_pseudo_inverse_and_clipping(hexa):
    p = ParamStore()
    p.set("MC_MIXER_MODE", 1)
    c = AutopilotCascade(hexa, p)
    w = np.array([0.0, 0.0, 0.0, hexa.weight_N])
    u, sat = c.mix(w)
    assert not sat and np.allclose(u, hexa.weight_N / (6 * 1.79e-7))
    u, sat = c.mix(np.array([5.0, 0.0, 0.0, hexa.weight_N]))  # far more roll than available
    assert sat and np.all(u >= c.allocator.lo_rpm2) and np.all(u <= c.allocator.hi_rpm2)


def test_trapezoid_and_segment_respect_limits_and_arrive_at_rest():
    ta, tc, vp = trapezoid(20.0, 5.0, 2.0)
    assert (ta, vp) == (2.5, 5.0) and tc == pytest.approx(1.5)
    ta, tc, vp = trapezoid(4.0, 5.0, 2.0)  # too short to reach 5 m/s: triangle
    assert tc == 0.0 and vp == pytest.approx(math.sqrt(8.0))
    s = Segment(0.0, (0, 0, -10), (30, 40, -10), 5.0, 3.0, 1.5, 2.0, 1.0)
    speeds = [math.hypot(*s.sample(t)[1][:2]) for t in np.linspace(0, s.T, 200)]
    assert max(speeds) == pytest.approx(5.0) and speeds[-1] == pytest.approx(0.0, abs=1e-9)
    assert s.sample(s.T + 1)[0] == pytest.approx((30, 40, -10)) and s.done(s.T)
    climb = Segment(0.0, (0, 0, 0), (0, 0, -10), 5.0, 1.5, 1.5, 2.0, 1.0)
    assert min(climb.sample(t)[1][2] for t in np.linspace(0, climb.T, 100)) == pytest.approx(-1.5)


def test_orbit_carrot_speed_centripetal_feed_forward_and_direction():
    o = Orbit(0.0, (10.0, 0.0, -20.0), 10.0, 3.0, math.pi, 1.5, 0, 0.0)
    pos, vel, acc, yaw, yr = o.sample(10.0)  # past the 2 s ramp
    assert math.hypot(pos[0] - 10, pos[1]) == pytest.approx(10.0)
    assert math.hypot(*vel[:2]) == pytest.approx(3.0)
    assert math.hypot(*acc[:2]) == pytest.approx(0.9)  # v²/r towards the centre
    assert (pos[0] - 10) * acc[0] + pos[1] * acc[1] < 0
    # clockwise seen from above: the angle from north towards east increases
    assert o.angle(10.0) > o.angle(9.0)
    # yaw behaviour 0 faces the centre
    assert math.cos(yaw - math.atan2(0 - pos[1], 10 - pos[0])) == pytest.approx(1.0)
    assert yr == pytest.approx(0.3)
    # it starts where the vehicle is, at rest
    p0, v0, *_ = o.sample(0.0)
    assert p0 == pytest.approx((0.0, 0.0, -20.0), abs=1e-9) and math.hypot(*v0) == 0.0
    ccw = Orbit(0.0, (0.0, 0.0, -5.0), -5.0, 2.0, 0.0, 1.0, 1, 0.3)
    assert ccw.angle(5.0) < 0 and ccw.sample(5.0)[3] == 0.3


def test_descent_goes_fast_then_at_land_speed():
    d = Descent(0.0, (1.0, 2.0), 20.0, 1.5, 0.7, 5.0, 3.0)
    v = [d.vz(t)[0] for t in np.linspace(0, 30, 3001)]
    assert max(v) == pytest.approx(1.5) and v[-1] == pytest.approx(0.7)
    # distance covered at the fast speed ends at alt2 above the ground
    t = np.linspace(0, 30, 3001)
    z = np.cumsum(v) * (t[1] - t[0])
    t_slow = t[np.argmax((np.array(v) == 0.7) & (t > 1.0))]
    assert 20.0 - z[np.searchsorted(t, t_slow)] == pytest.approx(5.0, abs=0.05)
    pos, vel, *_ = d.sample(3.0)
    assert pos[:2] == (1.0, 2.0) and math.isnan(pos[2]) and vel[2] > 0


def test_compiled_cascade_equals_the_reference_implementation(hexa):
    """The numba kernel and the plain-float reference give the same commands over a random
    sequence of estimates and setpoints (NaN components, yaw hold, feed-forward), including
    the integrator and filter states they carry from step to step."""
    from hexcore.frames import quat_from_euler
    from sitl_plant.controller import Estimate, Setpoint
    from tests.plant.cascade_reference import ReferenceCascade

    p = ParamStore()
    a, b = AutopilotCascade(hexa, p), AutopilotCascade(hexa, p)
    ref = ReferenceCascade(b)
    rng = np.random.default_rng(3)
    nan3 = (math.nan,) * 3
    worst = 0.0
    for i in range(1500):
        q = tuple(quat_from_euler(*rng.normal(0, 0.3, 3)))
        est = Estimate(tuple(rng.normal(0, 2, 3)), tuple(rng.normal(0, 1, 3)), q, tuple(rng.normal(0, 0.5, 3)))
        sp = Setpoint(tuple(rng.normal(0, 2, 3)) if i % 3 else nan3, tuple(rng.normal(0, 1, 3)),
                      tuple(rng.normal(0, 0.5, 3)), rng.uniform(-3, 3) if i % 5 else math.nan,
                      rng.normal(0, 0.3) if i % 2 else 0.0)
        worst = max(worst, float(np.max(np.abs(a.update(0.004, est, sp) - ref.update(0.004, est, sp)))))
    assert worst < 1e-12
    assert a.mixer_fast > 10 and a.mixer_full > 100  # both mixer paths exercised
    # integer-valued estimates must not reach the compiled kernel as integers
    est = Estimate((0, 0, -10), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0))
    sp = Setpoint((0.0, 0.0, -10.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
    assert np.all(np.isfinite(a.update(0.004, est, sp)))
