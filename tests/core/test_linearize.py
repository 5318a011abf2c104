"""Rotational and 12-state models: kinematics against hexcore.frames, physics invariants,
Jacobians against analytic hover values, controllability (seed 000 Theorem 4)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hexcore.frames import quat_from_euler, quat_to_dcm
from hexcore.linearize import (
    FULL_STATE_ORDER,
    SEED000_STATE_ORDER,
    controllability_matrix,
    controllability_rank,
    euler_accel_matrix,
    euler_rate_matrix,
    full_rhs,
    full_u,
    linearize_full,
    linearize_rotational,
    rotational_model_hover,
    rotational_rhs,
)
from hexcore.trim import theorem3

IXX, IYY, IZZ = 0.02973, 0.02931, 0.048315
L, KF, KM, M, G = 0.365, 1.79e-7, 4.38e-9, 2.0, 9.80665
S = math.sqrt(3) / 2


def R_from(psi, theta, phi):
    return quat_to_dcm(quat_from_euler(phi, theta, psi))


def test_euler_rate_matrix_matches_frames_convention():
    """ω_B from skew(ω_B) = R_NBᵀ Ṙ_NB with R from hexcore.frames (ZYX)."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        eta = rng.uniform([-3, -1.2, -1.2], [3, 1.2, 1.2])
        eta_dot = rng.normal(size=3)
        h = 1e-6
        Rd = (R_from(*(eta + h * eta_dot)) - R_from(*(eta - h * eta_dot))) / (2 * h)
        W = R_from(*eta).T @ Rd
        w_ref = np.array([W[2, 1], W[0, 2], W[1, 0]])
        assert np.allclose(euler_rate_matrix(eta[1], eta[2]) @ eta_dot, w_ref, atol=1e-8)


def test_eq_2_12_determinant(hexa):
    theta = 0.4
    E = euler_rate_matrix(theta, 0.3)
    assert np.linalg.det(hexa.body.inertia_B_kg_m2 @ E) == pytest.approx(
        -IXX * IYY * IZZ * math.cos(theta), rel=1e-12)


def test_Z_at_level_maps_moments_to_yaw_pitch_roll(hexa):
    Z = euler_accel_matrix(hexa, (0.0, 0.0, 0.0))
    assert np.allclose(Z, [[0, 0, 1 / IZZ], [0, 1 / IYY, 0], [1 / IXX, 0, 0]])


def test_fast_rhs_equals_the_matrix_forms_Y_and_Z(hexa):
    """rotational_rhs (plain floats) against seed 000's Y(η, η̇) + Z(η) S_rot u (eqs. 2.14-2.15)."""
    from hexcore.effectiveness import seed000_S_rot
    from hexcore.linearize import euler_bias_accel

    rng = np.random.default_rng(7)
    S_rot = seed000_S_rot(hexa)
    for _ in range(10):
        x = np.concatenate([rng.uniform([-3, -1.3, -1.3], [3, 1.3, 1.3]), rng.normal(size=3)])
        u = rng.uniform(0, 7000.0**2, 6)
        ref = euler_bias_accel(hexa, x[0:3], x[3:6]) + euler_accel_matrix(hexa, x[0:3]) @ S_rot @ u
        assert np.allclose(rotational_rhs(hexa, x, u)[3:6], ref, rtol=1e-10, atol=1e-10)


def test_torque_free_rigid_body_conserves_momentum_and_energy(hexa):
    """rotational_rhs with no rotor input: world angular momentum and energy stay constant."""
    I = hexa.body.inertia_B_kg_m2
    x0 = np.array([0.2, 0.3, -0.1, 0.5, -0.4, 1.1])

    def world_L(x):
        w = euler_rate_matrix(x[1], x[2]) @ x[3:6]
        return R_from(*x[0:3]) @ I @ w, 0.5 * w @ I @ w

    sol = solve_ivp(lambda t, x: rotational_rhs(hexa, x, np.zeros(6)), (0, 2.0), x0,
                    rtol=1e-10, atol=1e-12)
    L0, E0 = world_L(x0)
    L1, E1 = world_L(sol.y[:, -1])
    assert np.allclose(L1, L0, rtol=1e-7, atol=1e-10)
    assert E1 == pytest.approx(E0, rel=1e-7)
    # and it did tumble (the check is not trivially at rest)
    assert np.max(np.abs(sol.y[0:3, -1] - x0[0:3])) > 0.5


def test_rotational_jacobians_match_analytic_hover(hexa):
    u_op = theorem3(hexa, [1]).u_rpm2
    F, G_, rem = linearize_rotational(hexa, [1], u_op)
    Fa, Ga, rem_a = rotational_model_hover(hexa, [1])
    assert rem == rem_a == (2, 3, 4, 5, 6)
    assert np.allclose(F, Fa, atol=1e-8)
    assert np.allclose(G_, Ga, rtol=1e-6, atol=1e-14)
    # eq. 3.20 by hand: rows ψ̈, θ̈, φ̈ per rpm² for motors 2..6
    Gh = np.array([
        KM * np.array([1, -1, 1, -1, 1]) / IZZ,
        L * KF * np.array([0.5, -0.5, -1, -0.5, 0.5]) / IYY,
        L * KF * np.array([-S, -S, 0, S, S]) / IXX,
    ])
    assert np.allclose(Ga[3:6], Gh, rtol=1e-12)
    assert np.allclose(Fa, np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 6))]]))


def test_rotational_jacobian_away_from_hover(hexa):
    """At a tilted, rotating state the numerical F differs from hover's (Y and Z terms)."""
    x_op = np.array([0.1, 0.2, -0.15, 0.3, 0.0, -0.2])
    u_op = theorem3(hexa, [1]).u_rpm2
    F, _, _ = linearize_rotational(hexa, [1], u_op, x_op)
    # check one column by a coarser independent difference
    h = 1e-4
    e = np.zeros(6)
    e[4] = h
    u = full_u(hexa, [1], u_op[[1, 2, 3, 4, 5]])
    col = (rotational_rhs(hexa, x_op + e, u) - rotational_rhs(hexa, x_op - e, u)) / (2 * h)
    assert np.allclose(F[:, 4], col, rtol=1e-5, atol=1e-8)
    assert not np.allclose(F[3:6, 3:6], 0, atol=1e-3)


def test_controllability_theorem4(hexa):
    F, G_, _ = rotational_model_hover(hexa, [1])
    assert controllability_matrix(F, G_).shape == (6, 30)
    assert controllability_rank(F, G_) == 6
    # motors 1 and 4 failed: pitch and yaw columns proportional → only 2 independent moment
    # directions, 2 of 3 double integrators controllable
    F, G_, _ = rotational_model_hover(hexa, [1, 4])
    assert controllability_rank(F, G_) == 4
    # motors 1, 2, 3 failed: the three left still give independent roll, pitch and yaw
    F, G_, _ = rotational_model_hover(hexa, [1, 2, 3])
    assert np.linalg.matrix_rank(G_[3:6]) == 3 and controllability_rank(F, G_) == 6


def test_full_model_at_hover_by_hand(hexa):
    u_op = theorem3(hexa, [1]).u_rpm2
    A, B, order = linearize_full(hexa, [1], u_op, aero=False, gyroscopic=False)
    assert order == FULL_STATE_ORDER and A.shape == (12, 12) and B.shape == (12, 5)
    ix = {n: i for i, n in enumerate(order)}
    Ah = np.zeros((12, 12))
    Ah[0:3, 3:6] = np.eye(3)
    Ah[ix["vel_n_m_s"], ix["pitch_rad"]] = -G  # nose up (θ > 0, FRD/ZYX) → accelerate south
    Ah[ix["vel_e_m_s"], ix["roll_rad"]] = G  # roll right → accelerate east
    Ah[6:9, 9:12] = np.eye(3)
    assert np.allclose(A, Ah, atol=1e-7)
    Bh = np.zeros((12, 5))
    Bh[ix["vel_d_m_s"]] = -KF / M
    Bh[ix["p_rad_s"]] = L * KF * np.array([-S, -S, 0, S, S]) / IXX
    Bh[ix["q_rad_s"]] = L * KF * np.array([0.5, -0.5, -1, -0.5, 0.5]) / IYY
    Bh[ix["r_rad_s"]] = KM * np.array([1, -1, 1, -1, 1]) / IZZ
    assert np.allclose(B, Bh, rtol=1e-6, atol=1e-15)
    assert controllability_rank(A, B) == 12


def test_full_model_aero_terms(hexa):
    u_op = theorem3(hexa, [1]).u_rpm2
    A, _, order = linearize_full(hexa, [1], u_op, aero=True, gyroscopic=True)
    ix = {n: i for i, n in enumerate(order)}
    a = hexa.aero
    # rotor drag at hover: −k Σω / m on horizontal velocity; yaw damping −c / Izz on r
    k = a.rotor_drag_N_s_per_m_per_rpm * 4 * theorem3(hexa, [1]).omega_rpm[1] / M
    assert A[ix["vel_n_m_s"], ix["vel_n_m_s"]] == pytest.approx(-k, rel=1e-6)
    assert A[ix["vel_e_m_s"], ix["vel_e_m_s"]] == pytest.approx(-k, rel=1e-6)
    assert A[ix["r_rad_s"], ix["r_rad_s"]] == pytest.approx(-a.yaw_damping_Nm_s_per_rad / IZZ,
                                                           rel=1e-6)
    # no net rotor angular momentum here (2, 6 ccw and 3, 5 cw at equal speed): no gyro coupling
    assert A[ix["p_rad_s"], ix["q_rad_s"]] == pytest.approx(0.0, abs=1e-9)


def test_full_model_gyroscopic_coupling(hexa):
    """Unequal cw/ccw speeds leave rotor momentum h along z: ṗ = −q h / Ixx, q̇ = p h / Iyy."""
    u = np.full(6, 4000.0**2)
    u[1::2] = 4500.0**2  # ccw rotors faster
    x = np.zeros(12)
    x[9:12] = [0.0, 0.5, 0.0]  # pitching at 0.5 rad/s
    d = full_rhs(hexa, x, u, aero=False, gyroscopic=True) - full_rhs(hexa, x, u, aero=False,
                                                                      gyroscopic=False)
    h = hexa.motor.rotor_inertia_kg_m2 * 2 * math.pi / 60 * 3 * (4000.0 - 4500.0)
    # −ω × h ẑ = −(q h, −p h, 0) → Δṗ = −q h / Ixx
    assert d[9] == pytest.approx(-0.5 * h / IXX, rel=1e-9)
    assert np.allclose(d[10:12], 0, atol=1e-12)


def test_state_orders():
    assert SEED000_STATE_ORDER == ("psi", "theta", "phi", "psi_dot", "theta_dot", "phi_dot")
    assert len(FULL_STATE_ORDER) == 12 and FULL_STATE_ORDER[6:9] == ("roll_rad", "pitch_rad",
                                                                      "yaw_rad")


def test_input_shapes_are_checked(hexa):
    with pytest.raises(ValueError):
        linearize_rotational(hexa, [1], np.ones(4))
    with pytest.raises(ValueError):
        linearize_full(hexa, [1], np.ones(3))
