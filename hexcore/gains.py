"""State-feedback gains: seed 000's pole placement, scipy's place_poles, LQR with Bryson's rule.

Every gain here is for ``δu = −K δx`` with ``δu`` in rpm² (squared speeds of the remaining
motors, ascending motor number) and ``δx`` the deviation from the operating point, so K is in
rpm²/(state unit): rpm²/rad and rpm²/(rad/s) for seed 000's rotational model.

- :func:`decoupling_gain` / :func:`place_seed000` — the construction that reproduces seed 000
  eq. 4.6: with ``G_acc = Z(η_op) S_rot`` (3×m, δu → (ψ̈, θ̈, φ̈)) of full row rank, the
  minimum-norm right inverse ``G_acc⁺`` decouples the three Euler axes and
  ``K = G_acc⁺ [diag(λᵢλᵢ₊₃), −diag(λᵢ + λᵢ₊₃)]`` gives axis i the characteristic polynomial
  ``(s − λᵢ)(s − λᵢ₊₃)``. For the paper's poles (−300 ×3, −150 ×3) each axis is
  ``(s + 300)(s + 150)``: angle gain 45000, rate gain 450 (the factor 100 between the columns).
- :func:`place` — ``scipy.signal.place_poles`` (a different K with the same eigenvalues; the
  cross-check).
- :func:`bryson` (seed 003 eqs. 51–53) and :func:`lqr` / :func:`lqr_gain` via
  ``scipy.linalg.solve_continuous_are``.

Compute gains when the configuration changes (a failure is isolated), never per control tick.
Pure maths; bad arguments raise :class:`hexcore.errors.ConfigError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from hexcore.airframe import Airframe
from hexcore.errors import ConfigError
from hexcore.linearize import (
    controllability_rank,
    rotational_model_hover,
)

__all__ = [
    "SEED000_POLES",
    "SEED000_EQ46_MAGNITUDES_1E11",
    "LqrResult",
    "check_poles",
    "decoupling_gain",
    "place_seed000",
    "place",
    "bryson",
    "lqr",
    "lqr_gain",
    "closed_loop_eigenvalues",
    "SEED003_BRYSON",
    "SEED003_COST_SETS",
    "Seed003Lqr",
    "seed003_hover_u_rpm2",
    "seed003_lqr",
]

#: Seed 000 example (b): poles of the rotational closed loop (eq. 3.25).
SEED000_POLES = (-300.0, -300.0, -300.0, -150.0, -150.0, -150.0)

#: Seed 000 eq. 4.6 as printed, magnitudes only (the OCR lost most signs), in 1e11 rpm² per
#: rad or per rad/s; rows motors 2, 3, 4, 5, 6, columns ψ, θ, φ, ψ̇, θ̇, φ̇. Published reference
#: numbers to compare against, never used to compute anything.
SEED000_EQ46_MAGNITUDES_1E11 = np.array([
    [0.8273, 0.0336, 0.0591, 0.0083, 0.0003, 0.0006],
    [0.8273, 0.0336, 0.0591, 0.0083, 0.0003, 0.0006],
    [1.6546, 0.1346, 0.0, 0.0165, 0.0013, 0.0],
    [0.8273, 0.0336, 0.0591, 0.0083, 0.0003, 0.0006],
    [0.8273, 0.0336, 0.0591, 0.0083, 0.0003, 0.0006],
])


def check_poles(poles, n: int, what: str = "poles") -> np.ndarray:
    """Validate a pole set: n finite values, strictly stable, complex ones in conjugate pairs."""
    try:
        p = np.asarray([complex(x) for x in poles])
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be numbers (got {poles!r})") from None
    if p.size != n:
        raise ConfigError(f"{what}: need exactly {n} poles for {n} states (got {p.size})")
    if not np.all(np.isfinite(p)):
        raise ConfigError(f"{what} must be finite (got {list(poles)})")
    if np.any(p.real >= 0):
        bad = [complex(x) for x in p if x.real >= 0]
        raise ConfigError(f"{what}: every pole must have a negative real part (got {bad})")
    cplx = p[np.abs(p.imag) > 0]
    if not np.allclose(np.sort_complex(cplx), np.sort_complex(cplx.conj())):
        raise ConfigError(f"{what}: complex poles must come in conjugate pairs (got {list(poles)})")
    return p


# --------------------------------------------------------------------------- seed 000
def decoupling_gain(G_acc: np.ndarray, poles=SEED000_POLES) -> np.ndarray:
    """K (m×6) placing each Euler axis i of ``ẍ = G_acc δu`` at ``(s − λᵢ)(s − λᵢ₊₃)``.

    ``G_acc`` is 3×m (rows ψ̈, θ̈, φ̈ per rpm²) and must have rank 3; ``poles`` are six values
    paired as (λ₁, λ₄), (λ₂, λ₅), (λ₃, λ₆) for ψ, θ, φ, each pair real or complex conjugate.
    """
    G = np.asarray(G_acc, dtype=float)
    if G.ndim != 2 or G.shape[0] != 3:
        raise ValueError(f"G_acc must be 3×m, got {G.shape}")
    p = check_poles(poles, 6)
    a, b = p[:3], p[3:]
    prod, summ = a * b, a + b
    if np.any(np.abs(prod.imag) > 1e-9 * np.abs(prod)) or np.any(
            np.abs(summ.imag) > 1e-9 * np.maximum(np.abs(summ), 1.0)):
        raise ConfigError(
            "seed 000 pole placement pairs pole i with pole i+3 on Euler axis i (psi, theta, phi):"
            f" each pair must be real or complex conjugate (got {list(poles)})")
    s = np.linalg.svd(G, compute_uv=False)
    if s[-1] <= 1e-9 * s[0]:
        raise ConfigError("the remaining motors cannot produce independent roll, pitch and yaw "
                          "accelerations (rank < 3): no decoupling gain exists")
    K = np.linalg.pinv(G) @ np.hstack([np.diag(prod.real), np.diag(-summ.real)])
    K[np.abs(K) < 1e-12 * np.max(np.abs(K))] = 0.0  # round-off of the pseudo-inverse
    return K


def place_seed000(af: Airframe, failed, poles=SEED000_POLES):
    """Seed 000's gain (eq. 4.6 for motor 1 failed) for a failure set at level hover.

    Returns ``(K, F, G, remaining)`` with ``F, G`` the rotational model (eq. 3.19–3.20) at
    level hover (:func:`hexcore.linearize.rotational_model_hover`; exact wherever the operating
    point holds yaw, i.e. ``S_rot u_op = 0``), K of shape (len(remaining), 6) in the state order
    :data:`hexcore.linearize.SEED000_STATE_ORDER`.
    """
    F, G, remaining = rotational_model_hover(af, failed)
    K = decoupling_gain(G[3:6], poles)
    return K, F, G, remaining


# --------------------------------------------------------------------------- generic
def place(A, B, poles) -> np.ndarray:
    """``scipy.signal.place_poles`` gain (robust method): eig(A − B K) = poles."""
    import scipy.signal  # 0.5 s to import: only when asked for

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    p = check_poles(poles, A.shape[0])
    mult = max(int(np.sum(np.isclose(p, x))) for x in p)
    rank_B = np.linalg.matrix_rank(B)
    if mult > rank_B:
        raise ConfigError(f"a pole repeated {mult} times needs at least {mult} independent "
                          f"inputs (B has rank {rank_B})")
    # place_poles needs B of full column rank and prefers inputs of comparable size: scale the
    # columns, keep an orthonormal basis V_r of B's row space (B = B V_r V_rᵀ), place for
    # B_r = B V_r and map back with K = V_r K_r (the least-norm input for the same B K).
    cn = np.linalg.norm(B, axis=0)
    cn[cn == 0] = 1.0
    Bs = B / cn
    _, sv, Vt = np.linalg.svd(Bs)
    Vr = Vt[:rank_B].T
    res = scipy.signal.place_poles(A, Bs @ Vr, p)
    return (Vr @ res.gain_matrix) / cn[:, None]


def bryson(max_state, max_input, n_inputs: int | None = None):
    """Bryson's rule (seed 003 eqs. 51–53): ``Q = diag(1/x̄ₙ²)``, ``R = diag(1/ūₘ²)``.

    ``max_state``: acceptable deviation of each state (state units). ``max_input``: one value
    for every actuator (eq. 53) with ``n_inputs`` given, or one per input.
    """
    xs = np.atleast_1d(np.asarray(max_state, dtype=float))
    us = np.atleast_1d(np.asarray(max_input, dtype=float))
    if n_inputs is not None and us.size == 1:
        us = np.full(n_inputs, float(us[0]))
    for name, v in (("acceptable state deviations", xs), ("acceptable inputs", us)):
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ConfigError(f"Bryson's rule: {name} must be finite and > 0 (got {v.tolist()})")
    return np.diag(1.0 / xs**2), np.diag(1.0 / us**2)


@dataclass(frozen=True)
class LqrResult:
    K: np.ndarray  # m×n, δu = −K δx
    P: np.ndarray  # n×n stabilising solution of the continuous algebraic Riccati equation
    closed_loop_eigenvalues: np.ndarray


def lqr(A, B, Q, R) -> LqrResult:
    """Continuous LQR: minimise ∫ δxᵀQδx + δuᵀRδu. ``K = R⁻¹ Bᵀ P``."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    Q = np.asarray(Q, dtype=float)
    R = np.asarray(R, dtype=float)
    n, m = B.shape
    if A.shape != (n, n) or Q.shape != (n, n) or R.shape != (m, m):
        raise ValueError(f"shape mismatch: A {A.shape}, B {B.shape}, Q {Q.shape}, R {R.shape}")
    if controllability_rank(A, B) < n:
        # not fatal for LQR in general (stabilisable suffices) but it is for every use here
        raise ConfigError(f"(A, B) is not controllable (rank {controllability_rank(A, B)} < {n})")
    # Inputs in rpm² make B ~1e-6 and R ~1e-15: solve in scaled inputs δu = D δũ with unit
    # columns of B D, then K = D K̃ and P is unchanged (the cost is the same).
    d = np.linalg.norm(B, axis=0)
    d[d == 0] = 1.0
    D = np.diag(1.0 / d)
    Bs, Rs = B @ D, D @ R @ D
    P = scipy.linalg.solve_continuous_are(A, Bs, Q, Rs)
    K = D @ np.linalg.solve(Rs, Bs.T @ P)
    return LqrResult(K=K, P=P, closed_loop_eigenvalues=closed_loop_eigenvalues(A, B, K))


def lqr_gain(A, B, Q, R) -> np.ndarray:
    """The gain of :func:`lqr` alone."""
    return lqr(A, B, Q, R).K


def closed_loop_eigenvalues(A, B, K) -> np.ndarray:
    """Eigenvalues of ``A − B K``, sorted by real part then imaginary part."""
    ev = np.linalg.eigvals(np.asarray(A) - np.asarray(B) @ np.asarray(K))
    return ev[np.lexsort((ev.imag, ev.real))]



# --------------------------------------------------------------------------- seed 003
#: Seed 003 Table 6, vehicle A's columns: Bryson's acceptable deviations per cost set (the
#: units of the paper: degrees, m, deg/s, m/s and rad/s for the input). ``instability_m`` is
#: Section IV-A's divergence distance for that set (20 m for Loose, 15 m otherwise).
SEED003_BRYSON = {
    "loose": {"eta_xy_deg": 30.0, "psi_deg": 1.0, "r_xy_m": 0.5, "r_z_m": 0.01,
              "omega_xy_deg_s": 30.0, "omega_z_deg_s": 0.5, "v_xy_m_s": 0.1, "v_z_m_s": 0.01,
              "u_rad_s": 50.0, "instability_m": 20.0},
    "nominal": {"eta_xy_deg": 30.0, "psi_deg": 0.5, "r_xy_m": 0.1, "r_z_m": 0.01,
                "omega_xy_deg_s": 30.0, "omega_z_deg_s": 0.5, "v_xy_m_s": 0.1, "v_z_m_s": 0.01,
                "u_rad_s": 50.0, "instability_m": 15.0},
    "tight": {"eta_xy_deg": 30.0, "psi_deg": 0.05, "r_xy_m": 0.01, "r_z_m": 0.01,
              "omega_xy_deg_s": 30.0, "omega_z_deg_s": 0.5, "v_xy_m_s": 0.1, "v_z_m_s": 0.01,
              "u_rad_s": 50.0, "instability_m": 15.0},
}
SEED003_COST_SETS = tuple(SEED003_BRYSON)


@dataclass(frozen=True)
class Seed003Lqr:
    """Seed 003's LQR (eqs. 44–53, 49) for one airframe, cost set and failure set.

    ``u = u_op − K (x − x_op)`` with ``x`` the 12-state of
    :data:`hexcore.linearize.FULL_STATE_ORDER` (NED position, velocity, roll/pitch/yaw, body
    rates) and ``u`` the squared speeds (rpm²) of ``remaining`` (ascending motor numbers).
    """

    cost_set: str
    failed: tuple[int, ...]
    remaining: tuple[int, ...]
    u_op_rpm2: np.ndarray  # (len(remaining),): level hover, zero moment, thrust = weight
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray  # len(remaining) × 12, rpm² per state unit
    closed_loop_eigenvalues: np.ndarray
    u_max_rpm2: float  # Bryson's acceptable input deviation, in rpm² (see seed003_lqr)


def seed003_hover_u_rpm2(af: Airframe, failed=()) -> tuple[np.ndarray, tuple[int, ...]]:
    """Least-norm level-hover operating point of the remaining motors: the ``u`` nearest to
    equal speeds with zero roll, pitch and yaw moment and thrust = weight (rpm²)."""
    from hexcore.effectiveness import hover_effectiveness, hover_u_rpm2

    failed = af.check_motor_numbers(failed, "failed motor")
    remaining = tuple(m for m in range(1, af.n_rotors + 1) if m not in failed)
    H = hover_effectiveness(af)[:, [m - 1 for m in remaining]]
    target = np.array([0.0, 0.0, 0.0, af.weight_N])
    u0 = np.full(len(remaining), hover_u_rpm2(af))
    u = u0 + H.T @ np.linalg.solve(H @ H.T, target - H @ u0)
    if np.any(u < 0) or np.any(u > af.motor.omega_max_rpm ** 2):
        raise ConfigError(f"no level hover within [0, omega_max] with motors {list(failed)} "
                          f"failed (least-norm point {np.round(np.sqrt(np.abs(u))).tolist()} rpm)")
    return u, remaining


def seed003_lqr(af: Airframe, cost_set: str = "nominal", failed=()) -> Seed003Lqr:
    """Seed 003's controller for ``af``: LQR on the reduced 12-state model linearised at
    level hover (no motor dynamics, no gyroscopic or aerodynamic terms: Section II-C), with
    u = n² inputs and Bryson's weights from Table 6 (``cost_set`` loose, nominal or tight).

    The acceptable input deviation ū = 50 rad/s is on the speed n; on u = n² it is the
    first-order image ``2 n_op ū`` at the hover speed ``n_op`` (converted to rpm²).
    """
    from hexcore.linearize import linearize_full

    if cost_set not in SEED003_BRYSON:
        raise ConfigError(f"cost set {cost_set!r} unknown (known: {', '.join(SEED003_BRYSON)})")
    c = SEED003_BRYSON[cost_set]
    u_op, remaining = seed003_hover_u_rpm2(af, failed)
    failed = tuple(m for m in range(1, af.n_rotors + 1) if m not in remaining)
    A, B, _order = linearize_full(af, failed, u_op, aero=False, gyroscopic=False)
    d = np.radians
    x_max = [c["r_xy_m"], c["r_xy_m"], c["r_z_m"], c["v_xy_m_s"], c["v_xy_m_s"], c["v_z_m_s"],
             d(c["eta_xy_deg"]), d(c["eta_xy_deg"]), d(c["psi_deg"]),
             d(c["omega_xy_deg_s"]), d(c["omega_xy_deg_s"]), d(c["omega_z_deg_s"])]
    n_op_rpm = float(np.sqrt(np.mean(u_op)))
    u_max = 2.0 * n_op_rpm * c["u_rad_s"] * 30.0 / np.pi
    Q, R = bryson(x_max, [u_max], n_inputs=len(remaining))
    res = lqr(A, B, Q, R)
    return Seed003Lqr(cost_set=cost_set, failed=failed, remaining=remaining, u_op_rpm2=u_op,
                      A=A, B=B, Q=Q, R=R, K=res.K,
                      closed_loop_eigenvalues=res.closed_loop_eigenvalues, u_max_rpm2=u_max)
