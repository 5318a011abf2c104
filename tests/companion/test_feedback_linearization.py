"""Seed 001 §3.1's feedback linearisation: eq. 7 checked by differentiating the model
numerically, eq. 13's singularity, eq. 14's gains, and tracking against the cascade."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control.feedback_linearization import (
    FeedbackLinearizingController,
    FlGains,
    chain_gains,
    fl_terms,
)
from hexcore.airframe import load_airframe
from hexcore.errors import ConfigError
from hexcore.frames import quat_from_euler, quat_to_dcm


@pytest.fixture(scope="module")
def quad():
    return load_airframe("quad-seed000")


def _flow(af, R0, w0, U0, Ud0, ubar, t):
    """The drag-free model (rigid body, thrust U along −z_B, Ü and M constant) integrated
    from t = 0 to t by RK4 in small steps: (p̈, ψ) at t."""
    J = af.body.inertia_B_kg_m2
    m, g = af.mass_kg, af.gravity_m_s2
    Udd, M = ubar[0], np.asarray(ubar[1:4])

    def f(s):
        R = s[0:9].reshape(3, 3)
        w = s[9:12]
        wh = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        dw = np.linalg.solve(J, M - np.cross(w, J @ w))
        return np.concatenate([(R @ wh).ravel(), dw, [s[13], Udd]])

    s = np.concatenate([R0.ravel(), w0, [U0, Ud0]])
    n = max(1, int(abs(t) / 1e-4))
    h = t / n
    for _ in range(n):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    R = s[0:9].reshape(3, 3)
    acc = g * np.array([0, 0, 1.0]) - s[12] * R[:, 2] / m
    return acc, math.atan2(R[1, 0], R[0, 0])


def test_eq7_matches_the_model_differentiated(quad):
    R0 = quat_to_dcm(quat_from_euler(0.2, -0.15, 0.7))  # roll, pitch, yaw
    w0 = np.array([0.3, -0.5, 0.8])
    U0, Ud0 = 21.0, 3.0
    ubar = np.array([5.0, 0.02, -0.03, 0.01])
    l, D, p2, p3 = fl_terms(quad, R0, w0, U0, Ud0)
    h = 2e-3
    a_m, psi_m = _flow(quad, R0, w0, U0, Ud0, ubar, -h)
    a_0, psi_0 = _flow(quad, R0, w0, U0, Ud0, ubar, 0.0)
    a_p, psi_p = _flow(quad, R0, w0, U0, Ud0, ubar, h)
    assert p2 == pytest.approx(a_0, abs=1e-9)
    assert p3 == pytest.approx((a_p - a_m) / (2 * h), rel=1e-4, abs=1e-4)
    p4 = l[0:3] + D[0:3] @ ubar
    assert p4 == pytest.approx((a_p - 2 * a_0 + a_m) / h**2, rel=1e-3, abs=1e-3)
    psidd = l[3] + D[3] @ ubar
    assert psidd == pytest.approx((psi_p - 2 * psi_0 + psi_m) / h**2, rel=1e-3, abs=1e-3)


def test_decoupling_matrix_singular_only_at_zero_thrust(quad):
    R = quat_to_dcm(quat_from_euler(0.3, 0.2, 1.0))
    _, D, _, _ = fl_terms(quad, R, np.zeros(3), quad.weight_N, 0.0)
    assert abs(np.linalg.det(D)) > 1e-6
    _, D0, _, _ = fl_terms(quad, R, np.zeros(3), 0.0, 0.0)
    assert abs(np.linalg.det(D0)) < 1e-12
    # eq. 13's remark: det ∝ U²/(m³ Jp Jq Jr) · 1/cos θ-type factor, nonzero for |φ| < 90°
    dets = [abs(np.linalg.det(fl_terms(quad, quat_to_dcm(quat_from_euler(phi, 0, 0)),
                                       np.zeros(3), 20.0, 0.0)[1])) for phi in (0.0, 0.5, 1.0)]
    assert dets[0] > 0 and all(d > 0 for d in dets)


def test_eq14_gains_place_the_poles():
    g = FlGains()
    C = g.position()  # [C_int, C0, C1, C2, C3]
    poly = np.concatenate([[1.0], C[::-1]])
    assert sorted(np.roots(poly).real) == pytest.approx(
        sorted([-g.slow_rad_s] * 2 + [-g.fast_rad_s] * 2 + [-g.integral_rad_s]), abs=1e-3)
    assert chain_gains([-2.0, -2.0]) == pytest.approx([4.0, 4.0])


def test_plugin_refuses_failures_and_other_airframes(quad):
    from companion.control.controller import Strategy

    with pytest.raises(ConfigError):
        FeedbackLinearizingController(quad, Strategy(name="x", failure_class="spin", failed=(1,)))
    with pytest.raises(ConfigError):
        FeedbackLinearizingController(load_airframe("hex-seed000"))


@pytest.mark.slow
def test_circle_cross_track_within_twice_the_cascade(quad):
    from hexftc.seed001 import fly_tracking

    fl = fly_tracking(quad, "fl-input", "circle")
    cascade = fly_tracking(quad, "cascade", "circle")
    assert fl["cross_track_rms_m"] <= 2.0 * cascade["cross_track_rms_m"]
    step = fly_tracking(quad, "fl", "step")
    assert step["final_err_m"] < 0.05 and step["overshoot_pct"] < 15.0


def test_companion_factory_never_refuses(quad):
    from companion.control.controller import CascadeController, Strategy
    from companion.control.feedback_linearization import controller_factory
    from companion.loop import CompanionConfig, CompanionLoop

    e = np.ones(4)
    e[0] = 0.8
    c = controller_factory(quad, Strategy(name="partial", failure_class="full", effectiveness=e))
    assert isinstance(c, FeedbackLinearizingController)
    c = controller_factory(quad, Strategy(name="descent", failure_class="uncontrollable",
                                          failed=(1,), descend=True))
    assert isinstance(c, CascadeController)
    # accepted as a plug-in (no start-up analysis: the spin searches are the slow tests')
    CompanionLoop(quad, CompanionConfig(precompute_plans=False),
                  controller_factory=controller_factory)
