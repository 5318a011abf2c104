"""Control effectiveness: the design model's map from squared rotor speeds to the wrench.

With ``u_i = ω_i²`` (rpm²) the body wrench is ``w = B @ u``. Rows of the 6×n matrix
:func:`effectiveness_matrix` are ``[Mx, My, Mz, Fx, Fy, Fz]`` in FRD (N·m, N); for rotors
whose thrust acts along -z_B, ``Fz = -kF Σu``. Seed 000's matrices are special cases:
``S_rot = B[0:3]`` (eq. 2.6 read in FRD) and ``S_tra`` is thrust up, the negated ``Fz`` row.

The hover model used by allocation and trim is the 4×n matrix :func:`hover_effectiveness`
with rows ``[Mx, My, Mz, T]`` where ``T = -Fz`` is the total thrust (N, up).

Failed motors are removed by deleting their columns (seed 000 eqs. 3.1–3.3):
:func:`remove_motors` returns the reduced matrix and the 1-based numbers of the motors
that are left, in order.
"""

from __future__ import annotations

import numpy as np

from hexcore.airframe import Airframe

ROWS_6 = ("Mx", "My", "Mz", "Fx", "Fy", "Fz")
ROWS_4 = ("Mx", "My", "Mz", "T")


def effectiveness_matrix(af: Airframe) -> np.ndarray:
    """6×n matrix from rotor geometry: moment r_i × f_i plus reaction torque, and force f_i."""
    B = np.zeros((6, af.n_rotors))
    for j, r in enumerate(af.rotors):
        f_B = np.array([0.0, 0.0, -r.kf_N_per_rpm2])  # force per unit u, along -z_B
        B[0:3, j] = np.cross(np.asarray(r.position_B_m), f_B)
        B[2, j] += r.yaw_sign * r.km_Nm_per_rpm2
        B[3:6, j] = f_B
    return B


def hover_effectiveness(af: Airframe) -> np.ndarray:
    """4×n matrix with rows [Mx, My, Mz, T], T = total thrust up (N)."""
    B = effectiveness_matrix(af)
    return np.vstack([B[0:3], -B[5:6]])


def seed000_S_rot(af: Airframe) -> np.ndarray:
    """Seed 000's S_rot (3×n): roll, pitch, yaw moments per u, in FRD."""
    return effectiveness_matrix(af)[0:3]


def seed000_S_tra(af: Airframe) -> np.ndarray:
    """Seed 000's S_tra (3×n, eq. 2.10): zero rows and the thrust row kF (thrust up)."""
    S = np.zeros((3, af.n_rotors))
    S[2] = -effectiveness_matrix(af)[5]
    return S


def remove_motors(B: np.ndarray, failed: tuple[int, ...] | list[int]) -> tuple[np.ndarray, tuple[int, ...]]:
    """Delete the columns of the failed motors (1-based). Returns (B_reduced, remaining)."""
    n = B.shape[1]
    failed_set = set(int(m) for m in failed)
    for m in failed_set:
        if not 1 <= m <= n:
            raise ValueError(f"motor {m} out of range 1..{n}")
    remaining = tuple(m for m in range(1, n + 1) if m not in failed_set)
    cols = [m - 1 for m in remaining]
    return B[:, cols], remaining


def hover_u_rpm2(af: Airframe) -> float:
    """Equal-speed hover: u = m g / Σ kF (rpm²); √ of it is seed 000's 4273.4 rpm."""
    return af.weight_N / float(np.sum(af.kf_N_per_rpm2))


def hover_rpm(af: Airframe) -> float:
    return float(np.sqrt(hover_u_rpm2(af)))
