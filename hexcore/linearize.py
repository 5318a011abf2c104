"""Rotational (seed 000) and full 12-state models, their Jacobians and controllability.

Two models, both derived from the airframe file through :mod:`hexcore.effectiveness`:

**Seed 000's rotational model** (eqs. 2.13–2.15, 3.4, 3.17–3.24). State
``x = (ψ, θ, φ, ψ̇, θ̇, φ̇)`` (:data:`SEED000_STATE_ORDER`: ZYX Euler angles in rad and their
rates in rad/s, yaw first as in the paper), input ``u = ω²`` (rpm²) of the remaining motors::

    d/dt (η, η̇) = (η̇, Y(η, η̇) + Z(η) S_rot u)

with ``ω_B = E(η) η̇`` the body rates (FRD), ``Z(η) = E(η)⁻¹ I⁻¹`` and
``Y = E⁻¹ (−I⁻¹ (ω_B × I ω_B) − Ė η̇)`` — the rigid body alone, no aerodynamics or rotor
gyroscopics, exactly the paper's model. ``det(I E) = −I₁₁ I₂₂ I₃₃ cos θ`` is eq. 2.12.

**The full 12-state model** (:data:`FULL_STATE_ORDER`): position and velocity in NED (m, m/s),
ZYX Euler angles roll, pitch, yaw (rad) and **body rates** p, q, r (FRD, rad/s), input
``u = ω²`` (rpm²) of the remaining motors. Forces and moments come from the 6×n effectiveness
matrix; by default (``aero=True``) it adds what the airframe file says about aerodynamics
(body drag ``½ρ C_D A v|v|`` per body axis, rotor drag ``k ω v_⊥`` per rotor, yaw damping) and
(``gyroscopic=True``) the rotors' gyroscopic moment ``−ω_B × h_rotors``. There is no wind in
the design model.

Jacobians are central differences of the nonlinear right-hand sides (:func:`jacobians`), so
they hold at any operating point, not just hover; :func:`rotational_model_hover` gives the
analytic values at level hover that the tests hold the differences against.

All functions are pure: no I/O, no clock, no randomness.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.airframe import Airframe
from hexcore.effectiveness import effectiveness_matrix
from hexcore.frames import quat_from_euler, quat_to_dcm

__all__ = [
    "SEED000_STATE_ORDER",
    "FULL_STATE_ORDER",
    "RPM_TO_RAD_S",
    "euler_rate_matrix",
    "euler_rate_matrix_dot",
    "euler_accel_matrix",
    "euler_bias_accel",
    "rotational_rhs",
    "translational_accel_N",
    "full_rhs",
    "jacobians",
    "linearize_rotational",
    "rotational_model_hover",
    "linearize_full",
    "controllability_matrix",
    "controllability_rank",
    "full_u",
]

SEED000_STATE_ORDER = ("psi", "theta", "phi", "psi_dot", "theta_dot", "phi_dot")
FULL_STATE_ORDER = (
    "pos_n_m", "pos_e_m", "pos_d_m",
    "vel_n_m_s", "vel_e_m_s", "vel_d_m_s",
    "roll_rad", "pitch_rad", "yaw_rad",
    "p_rad_s", "q_rad_s", "r_rad_s",
)
RPM_TO_RAD_S = 2.0 * np.pi / 60.0


# --------------------------------------------------------------------------- kinematics
def euler_rate_matrix(theta: float, phi: float) -> np.ndarray:
    """E(η) with ``ω_B = E @ (ψ̇, θ̇, φ̇)`` for ZYX angles (``R_NB = Rz(ψ) Ry(θ) Rx(φ)``)."""
    st, ct = np.sin(theta), np.cos(theta)
    sp, cp = np.sin(phi), np.cos(phi)
    return np.array([
        [-st, 0.0, 1.0],
        [sp * ct, cp, 0.0],
        [cp * ct, -sp, 0.0],
    ])


def euler_rate_matrix_dot(theta: float, phi: float, theta_dot: float, phi_dot: float) -> np.ndarray:
    """Time derivative of :func:`euler_rate_matrix`."""
    st, ct = np.sin(theta), np.cos(theta)
    sp, cp = np.sin(phi), np.cos(phi)
    return np.array([
        [-ct * theta_dot, 0.0, 0.0],
        [cp * ct * phi_dot - sp * st * theta_dot, -sp * phi_dot, 0.0],
        [-sp * ct * phi_dot - cp * st * theta_dot, -cp * phi_dot, 0.0],
    ])


def _inertia(af: Airframe) -> np.ndarray:
    return af.body.inertia_B_kg_m2


def euler_accel_matrix(af: Airframe, eta) -> np.ndarray:
    """Seed 000's Z(η) (eq. 2.14): body moment (N·m, FRD) → (ψ̈, θ̈, φ̈) (rad/s²)."""
    _, theta, phi = eta
    E = euler_rate_matrix(theta, phi)
    return np.linalg.solve(E, np.linalg.inv(_inertia(af)))


def euler_bias_accel(af: Airframe, eta, eta_dot) -> np.ndarray:
    """Seed 000's Y(η, η̇) (eq. 2.15): the Euler accelerations with no applied moment."""
    _, theta, phi = eta
    _, theta_dot, phi_dot = eta_dot
    E = euler_rate_matrix(theta, phi)
    Ed = euler_rate_matrix_dot(theta, phi, theta_dot, phi_dot)
    eta_dot = np.asarray(eta_dot, dtype=float)
    I = _inertia(af)
    w = E @ eta_dot
    wdot_free = -np.linalg.solve(I, np.cross(w, I @ w))
    return np.linalg.solve(E, wdot_free - Ed @ eta_dot)


def full_u(af: Airframe, failed, u_remaining_rpm2) -> np.ndarray:
    """Squared speeds of every motor (failed ones 0) from those of the remaining motors."""
    failed = set(af.check_motor_numbers(failed, "failed motor"))
    cols = [m - 1 for m in range(1, af.n_rotors + 1) if m not in failed]
    u = np.zeros(af.n_rotors)
    u[cols] = np.asarray(u_remaining_rpm2, dtype=float)
    return u


# --------------------------------------------------------------------------- seed 000 model
def _euler_accel(I, I_inv, psi_d, theta, theta_d, phi, phi_d, Mx, My, Mz):
    """(ψ̈, θ̈, φ̈) = Y + Z M in plain floats (the same equations as the matrix forms, ~10× faster).

    ``I``, ``I_inv``: 3×3 nested tuples. Used by the ODE right-hand sides.
    """
    st, ct = math.sin(theta), math.cos(theta)
    sp, cp = math.sin(phi), math.cos(phi)
    p = phi_d - st * psi_d
    q = cp * theta_d + sp * ct * psi_d
    r = -sp * theta_d + cp * ct * psi_d
    hx = I[0][0] * p + I[0][1] * q + I[0][2] * r
    hy = I[1][0] * p + I[1][1] * q + I[1][2] * r
    hz = I[2][0] * p + I[2][1] * q + I[2][2] * r
    tx = Mx - (q * hz - r * hy)
    ty = My - (r * hx - p * hz)
    tz = Mz - (p * hy - q * hx)
    wx = I_inv[0][0] * tx + I_inv[0][1] * ty + I_inv[0][2] * tz
    wy = I_inv[1][0] * tx + I_inv[1][1] * ty + I_inv[1][2] * tz
    wz = I_inv[2][0] * tx + I_inv[2][1] * ty + I_inv[2][2] * tz
    # subtract Ė η̇, then invert E
    ax = wx + ct * theta_d * psi_d
    ay = wy - ((cp * ct * phi_d - sp * st * theta_d) * psi_d - sp * phi_d * theta_d)
    az = wz - ((-sp * ct * phi_d - cp * st * theta_d) * psi_d - cp * phi_d * theta_d)
    psi_dd = (sp * ay + cp * az) / ct
    theta_dd = cp * ay - sp * az
    phi_dd = ax + st * psi_dd
    return psi_dd, theta_dd, phi_dd


def inertia_tuples(af: Airframe):
    I = _inertia(af)
    return tuple(map(tuple, I)), tuple(map(tuple, np.linalg.inv(I)))


def rotational_rhs(af: Airframe, x, u_rpm2, B6: np.ndarray | None = None,
                   inertia=None) -> np.ndarray:
    """Seed 000 eq. 2.17: d/dt (ψ, θ, φ, ψ̇, θ̇, φ̇) for squared speeds ``u_rpm2`` (all motors).

    ``inertia``: ``inertia_tuples(af)`` precomputed, for speed inside an ODE solver.
    """
    B6 = effectiveness_matrix(af) if B6 is None else B6
    M = B6[0:3] @ np.asarray(u_rpm2, dtype=float)
    I, I_inv = inertia_tuples(af) if inertia is None else inertia
    _, th, ph, psd, thd, phd = (float(v) for v in x)
    acc = _euler_accel(I, I_inv, psd, th, thd, ph, phd, float(M[0]), float(M[1]), float(M[2]))
    return np.array([psd, thd, phd, *acc])


def translational_accel_N(af: Airframe, eta, u_rpm2, B6: np.ndarray | None = None) -> np.ndarray:
    """Seed 000 eq. 2.18 in NED: gravity plus the rotor thrust rotated into the world (m/s²).

    ``eta = (ψ, θ, φ)``. No drag: the paper's model.
    """
    psi, theta, phi = eta
    B6 = effectiveness_matrix(af) if B6 is None else B6
    F_B = B6[3:6] @ np.asarray(u_rpm2, dtype=float)
    R_NB = quat_to_dcm(quat_from_euler(float(phi), float(theta), float(psi)))
    return np.array([0.0, 0.0, af.gravity_m_s2]) + R_NB @ F_B / af.mass_kg


# --------------------------------------------------------------------------- full model
def full_rhs(af: Airframe, x, u_rpm2, aero: bool = True, gyroscopic: bool = True,
             B6: np.ndarray | None = None) -> np.ndarray:
    """d/dt of the 12-state model (:data:`FULL_STATE_ORDER`) for squared speeds of all motors.

    ``aero`` adds body drag, rotor drag and yaw damping from the airframe's ``[aero]`` table;
    ``gyroscopic`` adds ``−ω_B × h`` with ``h`` the rotors' angular momentum along z_B. Rotor
    speeds for these terms are ``√max(u, 0)``.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u_rpm2, dtype=float)
    B6 = effectiveness_matrix(af) if B6 is None else B6
    vel_N = x[3:6]
    roll, pitch, yaw = x[6], x[7], x[8]
    w_B = x[9:12]
    R_NB = quat_to_dcm(quat_from_euler(float(roll), float(pitch), float(yaw)))
    F_B = B6[3:6] @ u
    M_B = B6[0:3] @ u
    omega_rpm = np.sqrt(np.maximum(u, 0.0))
    if aero:
        a = af.aero
        v_B = R_NB.T @ vel_N
        F_B = F_B - 0.5 * a.air_density_kg_m3 * np.asarray(a.drag_coefficient) * np.asarray(
            a.drag_area_m2) * v_B * np.abs(v_B)
        k_rd = a.rotor_drag_N_s_per_m_per_rpm * float(np.sum(omega_rpm))
        F_B = F_B - k_rd * np.array([v_B[0], v_B[1], 0.0])
        M_B = M_B - np.array([0.0, 0.0, a.yaw_damping_Nm_s_per_rad * w_B[2]])
    if gyroscopic:
        spin = -af.yaw_signs  # rotor spin along +z_B for a cw rotor (reaction torque −z_B)
        h_B = np.array([0.0, 0.0, af.motor.rotor_inertia_kg_m2 * RPM_TO_RAD_S
                        * float(spin @ omega_rpm)])
        M_B = M_B - np.cross(w_B, h_B)
    I = _inertia(af)
    acc_N = np.array([0.0, 0.0, af.gravity_m_s2]) + R_NB @ F_B / af.mass_kg
    w_dot = np.linalg.solve(I, M_B - np.cross(w_B, I @ w_B))
    # Euler rates from body rates: (ψ̇, θ̇, φ̇) = E⁻¹ ω_B, reordered to (φ̇, θ̇, ψ̇)
    ypr_dot = np.linalg.solve(euler_rate_matrix(pitch, roll), w_B)
    return np.concatenate([vel_N, acc_N, ypr_dot[::-1], w_dot])


# --------------------------------------------------------------------------- Jacobians
def jacobians(f, x_op, u_op, x_step: float = 1e-6, u_step: float | np.ndarray = 1.0):
    """Central-difference Jacobians ``(∂f/∂x, ∂f/∂u)`` of ``f(x, u)`` at ``(x_op, u_op)``.

    ``u_step`` (input units, scalar or per input) should be small against the operating point
    but far above round-off: for rpm² around 10⁷ a step of ~10 rpm² is right.
    """
    x_op = np.asarray(x_op, dtype=float)
    u_op = np.asarray(u_op, dtype=float)
    f0 = np.asarray(f(x_op, u_op), dtype=float)
    A = np.empty((f0.size, x_op.size))
    B = np.empty((f0.size, u_op.size))
    hx = np.broadcast_to(np.asarray(x_step, dtype=float), x_op.shape)
    hu = np.broadcast_to(np.asarray(u_step, dtype=float), u_op.shape)
    for i in range(x_op.size):
        d = np.zeros_like(x_op)
        d[i] = hx[i]
        A[:, i] = (np.asarray(f(x_op + d, u_op)) - np.asarray(f(x_op - d, u_op))) / (2 * hx[i])
    for j in range(u_op.size):
        d = np.zeros_like(u_op)
        d[j] = hu[j]
        B[:, j] = (np.asarray(f(x_op, u_op + d)) - np.asarray(f(x_op, u_op - d))) / (2 * hu[j])
    return A, B


def _u_step(af: Airframe) -> float:
    return 1e-6 * af.motor.omega_max_rpm**2  # ~49 rpm² for 7000 rpm: round-off is ~1e-9 of it


def _operating_point(af: Airframe, failed, u_op_rpm2):
    """Validated (failed, remaining, u_op of the remaining motors) for the linearisers."""
    failed = af.check_motor_numbers(failed, "failed motor")
    remaining = tuple(m for m in range(1, af.n_rotors + 1) if m not in failed)
    u_op = np.asarray(u_op_rpm2, dtype=float)
    if u_op.shape == (af.n_rotors,):
        u_op = u_op[[m - 1 for m in remaining]]
    if u_op.shape != (len(remaining),):
        raise ValueError(f"u_op_rpm2 must have {len(remaining)} or {af.n_rotors} entries")
    return failed, remaining, u_op


def linearize_rotational(af: Airframe, failed, u_op_rpm2, x_op=None):
    """Seed 000 eqs. 3.17–3.23: ``(F, G, remaining)`` of the rotational model at an operating point.

    ``u_op_rpm2``: squared speeds of the remaining motors (or of all n motors; failed ones are
    then ignored). ``x_op``: (ψ, θ, φ, ψ̇, θ̇, φ̇), default level and still. ``F`` is 6×6, ``G``
    is 6×m with columns in the order of ``remaining`` (1-based motor numbers).
    """
    failed, remaining, u_op = _operating_point(af, failed, u_op_rpm2)
    x_op = np.zeros(6) if x_op is None else np.asarray(x_op, dtype=float)
    B6 = effectiveness_matrix(af)

    def f(x, ur):
        return rotational_rhs(af, x, full_u(af, failed, ur), B6)

    F, G = jacobians(f, x_op, u_op, 1e-6, _u_step(af))
    return F, G, remaining


def rotational_model_hover(af: Airframe, failed=()):
    """Analytic ``(F, G, remaining)`` at level, still hover where ``S_rot u_op = 0``.

    There ``Y`` and its derivatives vanish and ``Z_η S_rot u_op = 0``, so
    ``F = [[0, I], [0, 0]]`` and ``G = [0; Z(0) S_rot]`` with ``Z(0)`` mapping (Mx, My, Mz) to
    (ψ̈, θ̈, φ̈) = (Mz/Izz, My/Iyy, Mx/Ixx) for a diagonal inertia.
    """
    failed = af.check_motor_numbers(failed, "failed motor")
    remaining = tuple(m for m in range(1, af.n_rotors + 1) if m not in failed)
    S = effectiveness_matrix(af)[0:3][:, [m - 1 for m in remaining]]
    F = np.zeros((6, 6))
    F[0:3, 3:6] = np.eye(3)
    G = np.zeros((6, len(remaining)))
    G[3:6] = euler_accel_matrix(af, (0.0, 0.0, 0.0)) @ S
    return F, G, remaining


def linearize_full(af: Airframe, failed, u_op_rpm2, x_op=None, aero: bool = True,
                   gyroscopic: bool = True):
    """``(A, B, state_order)`` of the 12-state model at an operating point.

    ``state_order`` is :data:`FULL_STATE_ORDER`; ``B`` has one column per remaining motor
    (ascending motor number) in (state units)/rpm². ``u_op_rpm2`` holds the remaining motors'
    squared speeds (or all n). ``x_op`` defaults to level, still, at the origin; position and
    yaw do not enter the dynamics, so the model holds anywhere for any heading.
    """
    failed, remaining, u_op = _operating_point(af, failed, u_op_rpm2)
    x_op = np.zeros(12) if x_op is None else np.asarray(x_op, dtype=float)
    B6 = effectiveness_matrix(af)

    def f(x, ur):
        return full_rhs(af, x, full_u(af, failed, ur), aero=aero, gyroscopic=gyroscopic, B6=B6)

    # the rotor-speed terms use √u: step inside the positive side for running motors
    A, B = jacobians(f, x_op, u_op, 1e-6, _u_step(af))
    return A, B, FULL_STATE_ORDER


# --------------------------------------------------------------------------- controllability
def controllability_matrix(A, B) -> np.ndarray:
    """``[B, AB, A²B, …, Aⁿ⁻¹B]`` (seed 000 eq. 3.24)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.shape[0]
    blocks = [B]
    for _ in range(n - 1):
        blocks.append(A @ blocks[-1])
    return np.hstack(blocks)


def controllability_rank(A, B, rtol: float = 1e-9) -> int:
    """Numerical rank of the controllability matrix (Theorem 4 asks for full rank).

    Each block row and column is scaled to unit size first, so that inputs in rpm² and states
    in rad do not make the rank depend on units.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    # balance input units: scale each column of B to unit norm
    cn = np.linalg.norm(B, axis=0)
    cn[cn == 0] = 1.0
    C = controllability_matrix(A, B / cn)
    rn = np.linalg.norm(C, axis=1)
    rn[rn == 0] = 1.0
    C = C / rn[:, None]
    s = np.linalg.svd(C, compute_uv=False)
    if s.size == 0 or s[0] == 0:
        return 0
    return int(np.sum(s > rtol * s[0]))
