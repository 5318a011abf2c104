"""Wind and aerodynamic disturbance of the truth plant (seed 003 Section II-E, seed 002 V).

Pure numba-compiled functions of physical quantities (no parameter-array offsets, no RNG,
no I/O): :func:`sitl_plant.physics.tick_kernel` calls them with its packed parameters and
pre-drawn unit normals, so a compiled call costs nothing. See docs/plant.md, "Wind".

- :func:`gust_speed_m_s`: the extreme operating gust (eq. 38); :func:`gust_shape` its
  default amplitude and duration (eqs. 39-40).
- :func:`total_wind_N`: mean + turbulence + gust along its direction (eq. 41).
- :func:`gauss_markov_step`: one exact step of a 3-axis first-order Gauss-Markov process
  (turbulence, the drag's application point).
- :func:`seed002_disturbance`: seed 002's time-varying force and moment.
"""

from __future__ import annotations

import math

from hexcore.jit import njit

from .config import WindConfig

__all__ = ["gust_shape", "gust_speed_m_s", "total_wind_N", "gauss_markov_step",
           "seed002_disturbance", "seed002_paper_accelerations", "seed002_paper_disturbance"]


def gust_shape(wind: WindConfig) -> tuple[float, float]:
    """(Δv in m/s, t_g in s) of ``wind.gust``: the given values, else eq. 39 (Δv = 0.25 · mean
    speed) and eq. 40 (t_g = 0.71 Δv + 3.51 s)."""
    gc = wind.gust
    dv = 0.25 * wind.mean_speed_m_s if gc.amplitude_m_s is None else gc.amplitude_m_s
    tg = 0.71 * dv + 3.51 if gc.duration_s is None else gc.duration_s
    return dv, tg


@njit
def gust_speed_m_s(t_s, start_s, duration_s, amplitude_m_s):
    """Seed 003 eq. 38: gust speed (m/s) at ``t_s``, 0 outside ``(start, start + t_g)``."""
    tau = t_s - start_s
    tg = duration_s
    if tau <= 0.0 or tau >= tg:
        return 0.0
    return -amplitude_m_s * math.sin(3.0 * math.pi * tau / tg) * (1.0 - math.cos(2.0 * math.pi * tau / tg))


@njit
def total_wind_N(mean_N, turbulence_N, gust_m_s, gust_dir_NE, wind_N):
    """Eq. 41 into ``wind_N``: mean + turbulence state + the (horizontal) gust along the unit
    direction ``gust_dir_NE`` it blows towards."""
    wind_N[0] = mean_N[0] + turbulence_N[0] + gust_m_s * gust_dir_NE[0]
    wind_N[1] = mean_N[1] + turbulence_N[1] + gust_m_s * gust_dir_NE[1]
    wind_N[2] = mean_N[2] + turbulence_N[2]


@njit
def gauss_markov_step(state, phi, gain, normals):
    """Exact discretisation of a first-order Gauss-Markov process, 3 axes in place:
    ``s ← φ s + σ √(1 − φ²) z`` with ``phi = exp(−dt/τ)``, ``gain = σ √(1 − φ²)``."""
    for k in range(3):
        state[k] = phi * state[k] + gain * normals[k]


@njit
def seed002_disturbance(t_s, scale, fext_N, mext_B):
    """Seed 002's time-varying aerodynamic disturbance (Section V), reconstructed, × ``scale``.

    Forces (N, NED; seed 002's z is up): (1 + 0.5 sin 0.2t, 0.2 + 0.1 sin 0.2t,
    −(0.4 + 0.2 sin 0.2t)); body moments (N·m): (0.02, 0.005 cos 0.3t, 0) — see docs/plant.md.
    """
    s = scale
    sn = math.sin(0.2 * t_s)
    fext_N[0] = s * (1.0 + 0.5 * sn)
    fext_N[1] = s * (0.2 + 0.1 * sn)
    fext_N[2] = -s * (0.4 + 0.2 * sn)
    mext_B[0] = s * 0.02
    mext_B[1] = s * 0.005 * math.cos(0.3 * t_s)
    mext_B[2] = 0.0


@njit
def seed002_paper_accelerations(t_s, acc_out):
    """Seed 002 Section V as the paper writes it, in its own frame and units (eq. 4):
    ``acc_out = (A_x, A_y, A_z, A_φ, A_θ, A_ψ)`` with ``A_x = 1 + 0.5 sin 0.2t``,
    ``A_y = 0.2 + 0.1 sin 0.2t``, ``A_z = 0.4 + 0.2 sin 0.2t`` (m/s², earth frame, z up:
    eq. 4 defines them as ``(1/m) R(Θ) F_aero``) and ``A_φ = 2``, ``A_θ = 0.5 cos 0.3t``
    (rad/s², eq. 4 ``J⁻¹ M_aero``); the sixth term (``4.5…``) is unreadable in the seed and
    is 0 here (docs/seed004-002.md)."""
    sn = math.sin(0.2 * t_s)
    acc_out[0] = 1.0 + 0.5 * sn
    acc_out[1] = 0.2 + 0.1 * sn
    acc_out[2] = 0.4 + 0.2 * sn
    acc_out[3] = 2.0
    acc_out[4] = 0.5 * math.cos(0.3 * t_s)
    acc_out[5] = 0.0


@njit
def seed002_paper_disturbance(t_s, scale, mass_kg, ixx, iyy, izz, fext_N, mext_B):
    """The paper's accelerations (:func:`seed002_paper_accelerations`) as the physical
    force and moment on the vehicle it describes (``mass_kg``, principal inertia), × scale.

    Frames: the paper's earth frame is read as right-handed with z up and x north, i.e.
    (x, y, z)_paper = (N, W, Up), body (forward, left, up); so ``F_N = m (A_x, −A_y, −A_z)``
    and ``M_B = (I_xx A_φ, −I_yy A_θ, −I_zz A_ψ)`` in FRD."""
    a0 = 1.0 + 0.5 * math.sin(0.2 * t_s)
    a1 = 0.2 + 0.1 * math.sin(0.2 * t_s)
    a2 = 0.4 + 0.2 * math.sin(0.2 * t_s)
    s = scale
    fext_N[0] = s * mass_kg * a0
    fext_N[1] = -s * mass_kg * a1
    fext_N[2] = -s * mass_kg * a2
    mext_B[0] = s * ixx * 2.0
    mext_B[1] = -s * iyy * 0.5 * math.cos(0.3 * t_s)
    mext_B[2] = -s * izz * 0.0
