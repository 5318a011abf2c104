"""The braking trajectory (PX4 Hold on entry): jerk- and deceleration-limited, consistent."""

import math

import numpy as np
import pytest

from sitl_plant.trajectory import Brake


def samples(b, dt=1e-4):
    ts = np.arange(b.t0, b.t0 + b.T + 0.2, dt)
    out = [b.sample(t) for t in ts]
    pos = np.array([o[0] for o in out])
    vel = np.array([o[1] for o in out])
    acc = np.array([o[2] for o in out])
    return ts, pos, vel, acc


@pytest.mark.parametrize("v0", [3.0, 0.5])  # trapezoidal and triangular deceleration
def test_brake_is_continuous_limited_and_stops_where_it_says(v0):
    d = np.array([0.6, -0.8, 0.0])
    b = Brake(10.0, (1.0, 2.0, -20.0), tuple(v0 * d), decel=3.0, jerk=4.0)
    ts, pos, vel, acc = samples(b)
    dt = ts[1] - ts[0]
    # starts at the given state, ends at rest at .end, holds there
    assert np.allclose(pos[0], (1.0, 2.0, -20.0)) and np.allclose(vel[0], v0 * d)
    assert np.allclose(vel[-1], 0) and np.allclose(pos[-1], b.end)
    # velocity is the derivative of position, acceleration of velocity (no jumps anywhere)
    assert np.max(np.abs(np.diff(pos, axis=0) / dt - 0.5 * (vel[1:] + vel[:-1]))) < 1e-3
    assert np.max(np.abs(np.diff(vel, axis=0) / dt - 0.5 * (acc[1:] + acc[:-1]))) < 1e-3
    amag = np.linalg.norm(acc, axis=1)
    assert amag.max() <= 3.0 + 1e-9
    jerk = np.abs(np.diff(amag)) / dt
    assert jerk.max() <= 4.0 * 1.001
    # braking along the motion only, speed decreasing monotonically
    speed = np.linalg.norm(vel, axis=1)
    assert np.all(np.diff(speed) <= 1e-12)
    # stopping distance: v0²/(2A) + v0·ta/2 for the trapezoid, 2·v0·sqrt(v0/J)/2 for the triangle
    dist = np.linalg.norm(np.array(b.end) - np.array((1.0, 2.0, -20.0)))
    if v0 >= 3.0**2 / 4.0:
        expect = v0**2 / (2 * 3.0) + v0 * (3.0 / 4.0) / 2
    else:
        expect = v0 * math.sqrt(v0 / 4.0)
    assert dist == pytest.approx(expect, rel=1e-6)


def test_infinite_jerk_is_the_constant_deceleration_stop():
    b = Brake(0.0, (0, 0, 0), (2.0, 0, 0), decel=4.0)
    assert b.T == pytest.approx(0.5)
    assert b.end[0] == pytest.approx(0.5)
    assert b.sample(0.25)[2][0] == pytest.approx(-4.0)


def test_brake_from_rest_holds():
    b = Brake(0.0, (1, 1, -5), (0, 0, 0), decel=3.0, jerk=4.0)
    assert b.T == 0 and b.sample(1.0)[0] == (1.0, 1.0, -5.0)
