"""Seed 004's path-following law: geometry, outputs, exact linearisation, realisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hexcore.errors import ConfigError
from mission.pathfollow import (
    Circle,
    PathFollower,
    PathGains,
    SpeedBoundError,
    check_speed_bound,
    cross_track_m,
    outputs,
    path_acceleration,
    steady_tilt_deg,
    tangential_speed_m_s,
    unit_vectors,
    yaw_spec_rad,
)

SEED004 = Circle(center_N_m=(10.0, 0.0, -20.0), radius_m=10.0, speed_m_s=3.0)


def test_tangent_direction_follows_the_compass():
    # North of the centre, clockwise seen from above is heading east; counter-clockwise west.
    p = (20.0, 0.0, -20.0)
    rho, n, tau = unit_vectors(SEED004, p)
    assert rho == pytest.approx(10.0)
    np.testing.assert_allclose(n, [1, 0, 0])
    np.testing.assert_allclose(tau, [0, 1, 0])
    ccw = Circle(center_N_m=(10.0, 0.0, -20.0), radius_m=10.0, speed_m_s=3.0, clockwise=False)
    np.testing.assert_allclose(unit_vectors(ccw, p)[2], [0, -1, 0])
    # East of the centre, clockwise heads south.
    np.testing.assert_allclose(unit_vectors(SEED004, (10.0, 10.0, -20.0))[2], [-1, 0, 0], atol=1e-12)


def test_outputs_vanish_on_the_manifold_and_measure_the_errors():
    ang = 0.7
    p = SEED004.point_N_m(ang)
    _, _, tau = unit_vectors(SEED004, p)
    h = outputs(SEED004, p, 3.0 * tau, 0.0)
    np.testing.assert_allclose(h, 0.0, atol=1e-12)
    # 1 m outside, 2 m low, 0.5 m/s slow, 10° of yaw: h1 = 11² − 10², h2 = +2 (down), ...
    q = SEED004.point_N_m(ang) + np.array([math.cos(ang), math.sin(ang), 2.0])
    h = outputs(SEED004, q, 2.5 * tau, math.radians(10))
    np.testing.assert_allclose(h, [21.0, 2.0, -0.5, math.radians(10)], atol=1e-12)
    assert cross_track_m(SEED004, q) == pytest.approx(1.0)
    assert tangential_speed_m_s(SEED004, q, 2.5 * tau) == pytest.approx(2.5)


def test_yaw_specifications():
    p = (20.0, 0.0, -20.0)  # north of the centre
    assert yaw_spec_rad(SEED004, p) == 0.0
    centre = Circle((10.0, 0.0, -20.0), 10.0, 3.0, yaw_mode="center")
    assert abs(yaw_spec_rad(centre, p)) == pytest.approx(math.pi)
    tangent = Circle((10.0, 0.0, -20.0), 10.0, 3.0, yaw_mode="tangent")
    assert yaw_spec_rad(tangent, p) == pytest.approx(math.pi / 2)  # heading east


def test_gains_from_poles():
    g = PathGains(transverse_poles=(-0.8, -1.0), vertical_poles=(-1 + 1j, -1 - 1j))
    assert (g.k1, g.k0) == pytest.approx((1.8, 0.8))
    assert (g.c1, g.c0) == pytest.approx((2.0, 2.0))
    with pytest.raises(ConfigError):
        PathGains(transverse_poles=(0.5, -1.0))
    with pytest.raises(ConfigError):
        PathGains(transverse_poles=(-1 + 1j, -2 - 1j))
    assert PathGains(max_tilt_deg=45).max_horizontal_m_s2 == pytest.approx(9.80665)


def test_speed_bound_is_seed004s():
    assert check_speed_bound(SEED004) is None
    fast = Circle((10.0, 0.0, -20.0), 10.0, 15.0)
    with pytest.raises(SpeedBoundError, match="9.90 m/s"):
        check_speed_bound(fast)
    assert "violated" in check_speed_bound(fast, force=True)
    # α²/r = g exactly is a tilt of 45°, the edge of the bound.
    edge = Circle((0.0, 0.0, -20.0), 10.0, math.sqrt(98.0665))
    assert steady_tilt_deg(edge) == pytest.approx(45.0)
    with pytest.raises(SpeedBoundError):
        check_speed_bound(edge)


def test_centripetal_on_the_manifold():
    p = SEED004.point_N_m(2.0)
    _, n, tau = unit_vectors(SEED004, p)
    a = path_acceleration(SEED004, PathGains(), p, 3.0 * tau)
    np.testing.assert_allclose(a, -0.9 * n, atol=1e-12)


def _point_mass(circle, gains, x0, t_end, limit=False):
    def rhs(_t, x):
        return np.concatenate([x[3:], path_acceleration(circle, gains, x[:3], x[3:], limit=limit)])

    return solve_ivp(rhs, (0.0, t_end), x0, rtol=1e-10, atol=1e-10, dense_output=True)


def test_output_error_dynamics_are_the_designed_linear_ones():
    """Feedback linearisation is exact: each h_i obeys its linear ODE (independent solver)."""
    gains = PathGains(transverse_poles=(-0.8, -1.0), vertical_poles=(-1.0, -1.2),
                      tangential_pole=-0.8)
    # 3 m outside the circle, 2 m low, moving slowly inwards.
    x0 = np.array([23.0, 0.0, -18.0, -0.5, 1.0, 0.3])
    sol = _point_mass(SEED004, gains, x0, 12.0)
    t = np.linspace(0.0, 12.0, 61)
    X = sol.sol(t)
    h = np.array([outputs(SEED004, X[:3, i], X[3:, i], 0.0) for i in range(t.size)])
    # Reference solutions of the linear error dynamics from the initial outputs.
    p0, v0 = x0[:3], x0[3:]
    c = np.array(SEED004.center_N_m)
    h1_0 = (p0[0] - c[0]) ** 2 + (p0[1] - c[1]) ** 2 - 100.0
    h1d_0 = 2 * ((p0[0] - c[0]) * v0[0] + (p0[1] - c[1]) * v0[1])
    lin1 = solve_ivp(lambda _t, y: [y[1], -gains.k1 * y[1] - gains.k0 * y[0]], (0, 12),
                     [h1_0, h1d_0], t_eval=t, rtol=1e-10, atol=1e-10)
    lin2 = solve_ivp(lambda _t, y: [y[1], -gains.c1 * y[1] - gains.c0 * y[0]], (0, 12),
                     [p0[2] - c[2], v0[2]], t_eval=t, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(h[:, 0], lin1.y[0], atol=1e-5 * abs(h1_0))
    np.testing.assert_allclose(h[:, 1], lin2.y[0], atol=1e-6)
    np.testing.assert_allclose(h[:, 2], h[0, 2] * np.exp(-0.8 * t), atol=1e-6)


def test_limited_acceleration_respects_tilt_and_priority():
    g = PathGains(max_tilt_deg=20.0)
    amax = 9.80665 * math.tan(math.radians(20.0))
    # Far outside and much too slow: both components saturate, the normal one wins.
    p, v = np.array([40.0, 0.0, -20.0]), np.zeros(3)
    a = path_acceleration(SEED004, g, p, v)
    _, n, tau = unit_vectors(SEED004, p)
    assert np.hypot(a[0], a[1]) == pytest.approx(amax)
    assert a @ n == pytest.approx(-amax)
    assert abs(a @ tau) < 1e-12
    assert abs(a[2]) <= g.max_vertical_m_s2 + 1e-12


def _fly(follower, x0, t_end, dt=0.02, tau_v=0.3):
    """Point mass whose velocity tracks the reference with a first-order lag (an autopilot)."""
    p, v = x0[:3].copy(), x0[3:].copy()
    v_ref = v.copy()
    log = []
    for k in range(int(round(t_end / dt))):
        t = k * dt
        sp = follower.update(t, p, v, 0.0)
        if sp is not None:
            v_ref = sp.vel_N_m_s
        for _ in range(10):  # integrate the plant finer than the setpoint rate
            acc = (v_ref - v) / tau_v
            v = v + acc * dt / 10
            p = p + v * dt / 10
        log.append((t, cross_track_m(follower.circle, p), tangential_speed_m_s(follower.circle, p, v), p[2]))
    return np.array(log)


def test_follower_converges_from_3m_off_through_a_lagging_velocity_loop():
    f = PathFollower(SEED004, PathGains(velocity_lag_s=0.3, velocity_lag_z_s=0.3))
    # Start 3 m outside the circle at 20 m, hovering (the acceptance case for the offboard follower).
    log = _fly(f, np.array([23.0, 0.0, -20.0, 0.0, 0.0, 0.0]), 40.0, tau_v=0.3)
    late = log[log[:, 0] > 25.0]
    assert np.max(np.abs(log[:5, 1])) == pytest.approx(3.0, abs=0.1)
    assert np.max(np.abs(late[:, 1])) < 0.01
    assert np.max(np.abs(late[:, 2] - 3.0)) < 0.01
    assert np.max(np.abs(late[:, 3] + 20.0)) < 0.01
    assert f.rejected == 0 and f.updates == len(log)


def test_lag_compensation_removes_the_steady_speed_error():
    """Without the lead term a lagging velocity loop leaves a steady speed error on the circle.

    Hand-derived: in steady turning at ω = α/r the reference leads the velocity by
    T·α²/r inwards, its rotation asks for a tangential ω·T·α²/r that the vehicle never
    gets, so h3 settles at −(ω T α²/r)/k3 = 0.3·0.3·0.9/0.8 ≈ 0.10 m/s (sign: too fast).
    """
    x0 = np.array([20.0, 0.0, -20.0, 0.0, 3.0, 0.0])
    plain = _fly(PathFollower(SEED004, PathGains(velocity_lag_s=0.0, velocity_lag_z_s=0.0)), x0, 40.0, tau_v=0.3)
    comp = _fly(PathFollower(SEED004, PathGains(velocity_lag_s=0.3, velocity_lag_z_s=0.3)), x0, 40.0, tau_v=0.3)
    late = plain[:, 0] > 25.0
    assert np.mean(plain[late, 2]) - 3.0 == pytest.approx(0.3 * 0.3 * 0.9 / 0.8, rel=0.25)
    assert abs(np.mean(comp[late, 2]) - 3.0) < 0.01
    # A 50 % wrong guess of the loop's lag still converges, with a smaller residual.
    off = _fly(PathFollower(SEED004, PathGains(velocity_lag_s=0.3, velocity_lag_z_s=0.3)), x0, 40.0, tau_v=0.45)
    assert abs(np.mean(off[late, 2]) - 3.0) < 0.06
    assert np.max(np.abs(off[late, 1])) < 0.1


def test_follower_rejects_bad_samples_and_restarts_after_gaps():
    f = PathFollower(SEED004, PathGains(velocity_lag_s=0.0, velocity_lag_z_s=0.0))
    assert f.update(0.0, [20.0, 0.0, -20.0], [0.0, 3.0, 0.0], 0.0) is not None
    assert f.update(0.1, [np.nan, 0.0, -20.0], [0.0, 3.0, 0.0], 0.0) is None
    assert f.update(0.1, [20.0, 0.0, -20.0], [0.0, np.inf, 0.0], 0.0) is None
    assert f.update(-0.05, [20.0, 0.0, -20.0], [0.0, 3.0, 0.0], 0.0) is None  # out of order
    assert f.rejected == 3
    sp = f.update(0.12, [20.0, 0.0, -20.0], [0.0, 3.0, 0.0], 0.0)
    # Integrated over 0.12 s of the centripetal command (−0.9 m/s² north).
    np.testing.assert_allclose(sp.vel_N_m_s, [-0.9 * 0.12, 3.0, 0.0], atol=1e-9)
    sp = f.update(5.0, [20.0, 0.0, -20.0], [0.1, 3.0, 0.0], 0.0)  # gap: restart at the measurement
    np.testing.assert_allclose(sp.vel_N_m_s, [0.1, 3.0, 0.0])
    assert f.restarts == 1


def test_velocity_reference_lead_is_bounded():
    f = PathFollower(SEED004, PathGains(max_lead_m_s=1.0, velocity_lag_s=0.0, velocity_lag_z_s=0.0))
    f.update(0.0, [40.0, 0.0, -20.0], [0.0, 0.0, 0.0], 0.0)
    for k in range(1, 200):  # the vehicle never moves: the reference must not wind up
        sp = f.update(0.02 * k, [40.0, 0.0, -20.0], [0.0, 0.0, 0.0], 0.0)
    assert np.linalg.norm(sp.vel_N_m_s) == pytest.approx(1.0)


def test_circle_rejects_nonsense():
    with pytest.raises(ConfigError):
        Circle((0.0, 0.0, -20.0), -1.0, 3.0)
    with pytest.raises(ConfigError):
        Circle((0.0, 0.0, -20.0), 10.0, 0.0)
    with pytest.raises(ConfigError):
        Circle((0.0, np.nan, -20.0), 10.0, 3.0)
    with pytest.raises(ConfigError):
        Circle((0.0, 0.0, -20.0), 10.0, 3.0, yaw_mode="spin")
