"""Seed 004's path-following law: its Lie derivatives, the decoupling matrix, the flight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control.controller import ControlInput
from companion.control.seed004 import (
    Seed004Circle,
    Seed004Controller,
    Seed004Gains,
    hurwitz_coefficients,
)
from hexcore.airframe import load_airframe
from hexcore.frames import quat_from_euler, quat_to_dcm
from hexcore.scenarios import PATH_SEED004_ALPHA3, PATH_SEED004_ALPHA15

CIRCLE = Seed004Circle(center_N_m=(0.0, 0.0, -20.0), radius_m=10.0, speed_m_s=3.0,
                       clockwise=True, yaw_rad=0.0)


@pytest.fixture(scope="module")
def quad():
    return load_airframe("quad-seed004")


def _hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _model_rhs(c, y, u):
    """The paper's model (1)-(2) with the extension (4), state y = (p, v, R, ω, ζ, ξ)."""
    p, v, R, w, zeta, xi = y
    m, g, J = c.m, c.g, c.J
    dv = np.array([0.0, 0.0, g]) - (zeta / m) * R[:, 2]
    dw = c.Jinv @ (u[1:4] - np.cross(w, J @ w))
    return (v, dv, R @ _hat(w), dw, xi, u[0])


def _rk4(c, y, u, h):
    def add(a, b, s):
        return tuple(ai + s * bi for ai, bi in zip(a, b, strict=True))

    k1 = _model_rhs(c, y, u)
    k2 = _model_rhs(c, add(y, k1, h / 2), u)
    k3 = _model_rhs(c, add(y, k2, h / 2), u)
    k4 = _model_rhs(c, add(y, k3, h), u)
    return tuple(yi + h / 6 * (a + 2 * b + 2 * cc + d)
                 for yi, a, b, cc, d in zip(y, k1, k2, k3, k4, strict=True))


def _outs(c, y, u):
    p, v, R, w, zeta, xi = y
    return c.outputs(p, v, R, w, zeta=zeta, xi=xi, torque_B_Nm=u[1:4], u1_bar=u[0])


def test_lie_derivatives_match_the_model_numerically(quad):
    """Every derivative the law uses is the time derivative of the one below it along the
    paper's model, and the top ones (b + D u) are the derivatives the input makes: checked
    by central differences of the model integrated ±h (a sign or factor error fails)."""
    c = Seed004Controller(quad, CIRCLE)
    rng = np.random.default_rng(4)
    for _ in range(3):
        R = quat_to_dcm(quat_from_euler(*rng.uniform(-0.4, 0.4, 3)))
        y = (np.array([3.0, 9.0, -19.0]) + rng.normal(0, 0.5, 3), rng.normal(0, 2.0, 3), R,
             rng.normal(0, 0.3, 3), 21.0 + rng.normal(0, 2.0), rng.normal(0, 1.0))
        u = np.array([rng.normal(0, 3.0), *rng.normal(0, 0.5, 3)])
        h = 1e-4
        up, dn = _outs(c, _rk4(c, y, u, h), u), _outs(c, _rk4(c, y, u, -h), u)
        o = _outs(c, y, u)
        for i in range(4):
            r = len(o["dh"][i])
            fd = (up["dh"][i] - dn["dh"][i]) / (2 * h)
            want = np.concatenate((o["dh"][i][1:], [o["top"][i]]))
            scale = 1.0 + np.abs(want)
            assert np.all(np.abs(fd - want) / scale < 1e-5), (i, r, fd, want)


def test_relative_degrees_and_the_zeta_condition(quad):
    """Relative degree {4, 4, 3, 2}: the inputs appear only in the top derivatives, and the
    decoupling matrix is regular for ζ ≠ 0 and singular at ζ = 0 (Lemma 4.1, det ∝ ζ²)."""
    c = Seed004Controller(quad, CIRCLE)
    assert [len(d) for d in c.outputs(np.array([0.0, 10.0, -20.0]), np.array([3.0, 0, 0]),
                                      np.eye(3), np.zeros(3))["dh"]] == [4, 4, 3, 2]
    R = quat_to_dcm(quat_from_euler(0.1, -0.05, 0.2))
    args = (np.array([1.0, 9.5, -20.2]), np.array([2.9, -0.3, 0.1]), R, np.array([0.1, 0, 0]))
    dets = {z: np.linalg.det(c.outputs(*args, zeta=z, xi=0.3)["D"]) for z in (5.0, 10.0, 20.0)}
    assert all(abs(d) > 0 for d in dets.values())
    ratios = [dets[z] / z ** 2 for z in dets]
    assert np.allclose(ratios, ratios[0], rtol=1e-9)
    D0 = c.outputs(*args, zeta=0.0, xi=0.3)["D"]
    assert abs(np.linalg.det(D0)) < 1e-12 * abs(dets[20.0])
    # with the thrust alone as input (no extension) the x/y rows would carry no torque:
    # here the snap rows do, through ζ
    assert np.linalg.matrix_rank(D0) < 4


def test_hurwitz_coefficients():
    k = hurwitz_coefficients((-1.0, -2.0))
    assert np.allclose(k, [2.0, 3.0])  # s² + 3 s + 2


def test_scenarios_state_the_bound():
    s3, s15 = PATH_SEED004_ALPHA3, PATH_SEED004_ALPHA15
    assert s3.within_bound() and not s15.within_bound()
    assert s3.centripetal_m_s2 == pytest.approx(0.9)
    assert s15.centripetal_m_s2 == pytest.approx(22.5)
    assert s3.steady_tilt_deg() == pytest.approx(5.24, abs=0.01)
    # a level 15 m/s circle of 10 m needs 66.4° of tilt and 2.5 × the weight in thrust
    assert s15.steady_tilt_deg() == pytest.approx(66.44, abs=0.01)
    assert s15.steady_thrust_factor() == pytest.approx(2.503, abs=0.001)


def test_singular_zeta_is_flagged_not_raised(quad):
    c = Seed004Controller(quad, CIRCLE, zeta0_N=0.0)
    z = np.zeros(3)
    out = c.step(ControlInput(pos_N_m=np.array([0.0, 10.0, -20.0]), vel_N_m_s=z.copy(),
                              R_NB=np.eye(3), omega_B_rad_s=z.copy(), pos_ref_N_m=z.copy(),
                              vel_ref_N_m_s=z.copy()))
    assert out.info["singular"] and c.singular_ticks == 1
    assert np.all(np.isfinite(out.command))


@pytest.mark.slow
def test_alpha3_on_the_papers_quadrotor_matches_the_paper():
    """Case 1 as the paper simulates it (its model has no drag: aero off; motors real):
    peak roll/pitch 5.5 ± 1°, cross-track error converging under 0.1 m."""
    from hexcore import scoring
    from hexftc.paperflight import InitialState, fly
    from sitl_plant.config import PlantConfig

    s = PATH_SEED004_ALPHA3
    circ = Seed004Circle(s.center_N_m, s.radius_m, s.speed_m_s, s.clockwise, 0.0)
    f = fly(lambda af: Seed004Controller(af, circ), "quad-seed004",
            InitialState(s.initial_pos_N_m, s.initial_vel_N_m_s, s.initial_euler_deg), 25.0,
            plant=PlantConfig(aero=False))
    assert not f.aborted
    peak = float(np.abs(f.euler_deg[:, :2]).max())
    assert abs(peak - s.paper_peak_tilt_deg) < 1.0, peak
    ct = np.abs(scoring.circle_cross_track_m(f.pos_N_m, s.center_N_m, s.radius_m))
    assert ct[f.t_s > 12.0].max() < 0.1
    speed = np.linalg.norm(f.vel_N_m_s[f.t_s > 20.0, :2], axis=1)
    assert np.all(np.abs(speed - s.speed_m_s) < 0.1)
    assert math.isfinite(peak)


@pytest.mark.slow
def test_alpha3_with_drag_needs_the_integral():
    """On the truthful plant (body and rotor drag) the printed law loses speed; the
    integral extension (ours, labelled) restores speed and path."""
    from hexcore import scoring
    from hexftc.paperflight import InitialState, fly

    s = PATH_SEED004_ALPHA3
    circ = Seed004Circle(s.center_N_m, s.radius_m, s.speed_m_s, s.clockwise, 0.0)
    init = InitialState(s.initial_pos_N_m, s.initial_vel_N_m_s, s.initial_euler_deg)
    plain = fly(lambda af: Seed004Controller(af, circ), "quad-seed004", init, 25.0)
    integ = fly(lambda af: Seed004Controller(af, circ, gains=Seed004Gains(integral_pole=-0.4)),
                "quad-seed004", init, 25.0)
    late = plain.t_s > 20.0
    sp_plain = np.linalg.norm(plain.vel_N_m_s[late, :2], axis=1).mean()
    sp_int = np.linalg.norm(integ.vel_N_m_s[late, :2], axis=1).mean()
    assert sp_plain < s.speed_m_s - 0.5  # drag: the printed law has no integral action
    assert abs(sp_int - s.speed_m_s) < 0.15
    ct = np.abs(scoring.circle_cross_track_m(integ.pos_N_m, s.center_N_m, s.radius_m))
    assert ct[late].max() < 0.15
