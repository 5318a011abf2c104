"""Seed 001 §3.1: the feedback-linearising tracking controller of a quadrotor.

The outputs ``η = (x, y, z, ψ)`` are linearised by dynamic feedback: with the thrust ``U`` and
its rate ``U̇`` as extra states (the dynamic extension ``ς = (U_z, U̇_z)``) the inputs
``ū = (Ü, M_x, M_y, M_z)`` appear in ``p⁽⁴⁾`` and ``ψ̈``,

    [p⁽⁴⁾; ψ̈] = l(ξ, ς) + D(ξ, ς) ū                                    (seed 001 eq. 7)

and ``ū = D⁻¹(v − l)`` gives ``p⁽⁴⁾ = v_p``, ``ψ̈ = v_ψ`` (eq. 13). Eqs. 4–12 are written here
in vector form, in the project's frames (NED, FRD, thrust ``U`` along −z_B, ``b = R_NB e_3``):

    p̈     = g e_3 − (U/m) b
    p⁽³⁾  = −(U̇ b + U ḃ)/m,                     ḃ = R (ω × e_3)
    p⁽⁴⁾  = −(Ü b + 2 U̇ ḃ + U R(ω × (ω × e_3) + ω̇ × e_3))/m,   ω̇ = J⁻¹(M − ω × Jω)
    ψ̈     = c(φ, θ) ω̇ + ċ ω,                   c = [0, sin φ, cos φ]/cos θ  (ZYX Euler)

so ``D = [[−b/m, (U/m) R [e_3]× J⁻¹], [0, c J⁻¹]]`` (4×4; singular only at ``U = 0`` or
``θ = ±90°``, eq. 13's remark) and ``l`` holds the rest. Unlike the paper (which stops at
``ψ̈ = U_ψ/J_r`` near hover) the Euler kinematics and the rigid body's ``ω × Jω`` are kept exact;
drag and the rotors' gyroscopic terms are neglected as in the paper, and the motor lag is not in
the model.

The new input (eq. 14): ``v_p = p_d⁽⁴⁾ + Σ_{j=1..4} C_{j−1} e^{(j−1)}`` with ``e = p_d − p`` per
axis, ``v_ψ = ψ̈_d + C_1 ė_ψ + C_0 e_ψ``. The seed text stops before its gains; ours place each
position chain's four poles at ``−λ_slow`` (double) and ``−λ_fast`` (double), i.e. the
characteristic polynomial ``(s + λ_s)²(s + λ_f)²``, and yaw's two at ``−λ_ψ``. The derivatives
``p̈``, ``p⁽³⁾`` of the state are the model's (from ``U``, ``U̇``, ``R``, ``ω``), not measured.
``Ü`` is integrated twice inside the controller (the dynamic extension) and the wrench
``(M, U)`` goes to :class:`hexcore.allocation.Allocator` on the quadrotor's effectiveness.

As a companion plug-in (``CompanionLoop(controller_factory=FeedbackLinearizingController)``)
the reference comes from :class:`~companion.control.controller.ControlInput` (position and
velocity); its acceleration is the low-passed derivative of the velocity set point and its jerk
and snap are zero. In process :meth:`FeedbackLinearizingController.step_reference` takes the
full reference ``(p_d, ṗ_d, p̈_d, p_d⁽³⁾, p_d⁽⁴⁾, ψ_d, ψ̇_d, ψ̈_d)``.

Pure maths: no I/O, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexcore.airframe import Airframe
from hexcore.allocation import Allocator
from hexcore.effectiveness import hover_effectiveness
from hexcore.frames import tilt_from_dcm_rad

from .controller import ControlInput, ControlOutput, Strategy, allocated_commands

__all__ = ["FlGains", "FeedbackLinearizingController", "fl_terms", "chain_gains", "controller_factory",
           "drag_coefficients"]

_E3 = np.array([0.0, 0.0, 1.0])


def _hat(a) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def chain_gains(poles) -> np.ndarray:
    """``C_0 … C_{k−1}`` of eq. 14 for an error chain with the given (negative real) poles:
    the coefficients of ``Π (s − p_i)`` from the constant term up (leading 1 dropped)."""
    c = np.real(np.poly(np.asarray(poles, dtype=complex)))  # leading first
    return c[1:][::-1].copy()


@dataclass(frozen=True)
class FlGains:
    """Pole placement of eq. 14 (rad/s). Defaults chosen by the step and circle runs of
    docs/seed001.md: the fast pair stays well below the 30 ms motor lag (33 rad/s) that the
    model leaves out, the slow pair sets the position bandwidth."""

    slow_rad_s: float = 1.6
    fast_rad_s: float = 7.0
    yaw_rad_s: float = 3.0
    #: our addition to eq. 14: a fifth pole for an integral of the position error (0: none,
    #: the paper's law). The seed's model has no drag; the plant's rotor and body drag at
    #: 3 m/s (~1.3 N) would leave e = C_2 d / C_0 ≈ 0.5 m of steady error without it.
    integral_rad_s: float = 0.8
    #: our addition: the airframe's drag in the model (:func:`drag_coefficients`)
    drag_model: bool = True

    def position(self) -> np.ndarray:
        """``[C_int, C_0, C_1, C_2, C_3]`` (``C_int`` 0 without the integral)."""
        s, f, i = self.slow_rad_s, self.fast_rad_s, self.integral_rad_s
        if i <= 0:
            return np.concatenate([[0.0], chain_gains([-s, -s, -f, -f])])
        return chain_gains([-s, -s, -f, -f, -i])

    def yaw(self) -> np.ndarray:
        return chain_gains([-self.yaw_rad_s, -self.yaw_rad_s])


def drag_coefficients(af: Airframe):
    """Per NED axis ``(c_lin, c_quad)`` of the drag model ``f = −c_lin v − c_quad v|v|`` near
    hover: the rotor drag ``k_rd Σω`` at hover speed (horizontal) and the body drag
    ``½ρ C_D A`` (the airframe's ``[aero]``; body axes taken as NED at small tilt)."""
    from hexcore.effectiveness import hover_rpm

    a = af.aero
    krd = a.rotor_drag_N_s_per_m_per_rpm * af.n_rotors * hover_rpm(af)
    quad = 0.5 * a.air_density_kg_m3 * np.asarray(a.drag_coefficient) * np.asarray(a.drag_area_m2)
    return np.array([krd, krd, 0.0]), quad


def fl_terms(af: Airframe, R_NB, omega_B, U, U_dot, vel_N=None, drag=None):
    """``(l, D, p̈, p⁽³⁾)`` of eq. 7 at attitude ``R_NB``, body rates ``omega_B`` (rad/s) and
    thrust ``U`` (N) with its rate ``U_dot`` (N/s). ``D`` is 4×4 in the inputs
    ``(Ü, M_x, M_y, M_z)``; ``l`` is ``(x⁽⁴⁾, y⁽⁴⁾, z⁽⁴⁾, ψ̈)`` at ``ū = 0``. With ``drag``
    (:func:`drag_coefficients`) and the velocity ``vel_N`` the drag force is in the model too
    (its derivatives to first order in the velocity's: an addition to the paper's model)."""
    m = af.mass_kg
    J = af.body.inertia_B_kg_m2
    Jinv = np.linalg.inv(J)
    R = np.asarray(R_NB, float)
    w = np.asarray(omega_B, float)
    b = R @ _E3
    bd = R @ np.cross(w, _E3)
    a0 = -Jinv @ np.cross(w, J @ w)  # ω̇ at M = 0
    p2 = af.gravity_m_s2 * _E3 - (U / m) * b
    p3 = -(U_dot * b + U * bd) / m
    lp = -(2.0 * U_dot * bd + U * (R @ (np.cross(w, np.cross(w, _E3)) + np.cross(a0, _E3)))) / m
    if drag is not None and vel_N is not None:
        v = np.asarray(vel_N, float)
        c_lin, c_quad = drag
        slope = (c_lin + 2.0 * c_quad * np.abs(v)) / m  # −∂(f/m)/∂v per axis
        p2 = p2 - (c_lin * v + c_quad * v * np.abs(v)) / m
        p3 = p3 - slope * p2
        lp = lp - slope * p3
    # ZYX Euler angles and rates
    phi = math.atan2(R[2, 1], R[2, 2])
    theta = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    p, q, r = w
    phid = p + (q * sf + r * cf) * st / ct
    thd = q * cf - r * sf
    c = np.array([0.0, sf / ct, cf / ct])
    cd = np.array([0.0, (cf * phid * ct + sf * st * thd) / ct**2,
                   (-sf * phid * ct + cf * st * thd) / ct**2])
    lpsi = float(c @ a0 + cd @ w)
    D = np.zeros((4, 4))
    D[0:3, 0] = -b / m
    D[0:3, 1:4] = (U / m) * R @ _hat(_E3) @ Jinv
    D[3, 1:4] = c @ Jinv
    return np.concatenate([lp, [lpsi]]), D, p2, p3


class FeedbackLinearizingController:
    """Seed 001 §3.1 on the nominal quadrotor (every motor; a Strategy with failed motors is
    refused: the fault-tolerant case is :class:`companion.control.spin.SpinController`)."""

    def __init__(self, af: Airframe, strategy: Strategy | None = None, tick_s: float = 0.004,
                 gains: FlGains | None = None):
        from hexcore.errors import ConfigError

        if af.n_rotors != 4:
            raise ConfigError(f"seed 001's feedback linearisation is for a quadrotor "
                              f"({af.name!r} has {af.n_rotors} rotors)")
        if strategy is not None and (strategy.failed or strategy.stopped):
            raise ConfigError("feedback linearisation needs all four motors "
                              f"(failed {strategy.failed}, stopped {strategy.stopped})")
        self.af = af
        self.s = strategy
        self.tick_s = float(tick_s)
        self.gains = gains or FlGains()
        self.Cp = self.gains.position()
        self.Cpsi = self.gains.yaw()
        self.drag = drag_coefficients(af)
        self.U = af.weight_N  # dynamic extension, started at hover
        self.U_dot = 0.0
        self.B = hover_effectiveness(af)
        self.alloc = Allocator(af)
        self.ref_offset_N = np.zeros(3)  # the loop's bumpless-transfer hooks (unused)
        self.int_N = np.zeros(3)
        self._vref_prev = None
        self._aref = np.zeros(3)
        self.max_acc_err_m_s2 = 6.0  # bound on each error term's demanded acceleration
        self.int_band_m = 0.3  # the integral runs only within this position error

    def reset(self, U=None, U_dot=0.0) -> None:
        self.U = self.af.weight_N if U is None else float(U)
        self.U_dot = float(U_dot)

    def step_reference(self, pos_N_m, vel_N_m_s, R_NB, omega_B_rad_s, ref) -> ControlOutput:
        """One tick with the full reference ``ref = (p, ṗ, p̈, p⁽³⁾, p⁽⁴⁾, ψ, ψ̇, ψ̈)``."""
        pd, vd, ad, jd, sd, psid, psid_d, psid_dd = ref
        R = np.asarray(R_NB, float)
        w = np.asarray(omega_B_rad_s, float)
        l, D, p2, p3 = fl_terms(self.af, R, w, self.U, self.U_dot, vel_N_m_s,
                                self.drag if self.gains.drag_model else None)
        e0 = np.asarray(pd, float) - np.asarray(pos_N_m, float)
        e1 = np.asarray(vd, float) - np.asarray(vel_N_m_s, float)
        e2 = np.asarray(ad, float) - p2
        e3 = np.asarray(jd, float) - p3
        Ci, C = self.Cp[0], self.Cp[1:]
        # eq. 14 (plus the integral), with the position and velocity errors' share bounded
        # (a large step would otherwise ask for snap the thrust cannot follow)
        lim = self.max_acc_err_m_s2 * C[2]
        if Ci > 0:  # conditional integration: not while a step's large error is closing
            near = np.abs(e0) < self.int_band_m
            self.int_N = np.clip(self.int_N + np.where(near, e0, 0.0) * self.tick_s,
                                 -lim / Ci, lim / Ci)
        ep = (np.clip(C[0] * e0, -lim, lim) + np.clip(C[1] * e1, -lim, lim)
              + Ci * self.int_N)
        vp = np.asarray(sd, float) + C[3] * e3 + C[2] * e2 + ep
        psi = math.atan2(R[1, 0], R[0, 0])
        epsi = math.atan2(math.sin(psid - psi), math.cos(psid - psi))
        phi = math.atan2(R[2, 1], R[2, 2])
        theta = -math.asin(max(-1.0, min(1.0, R[2, 0])))
        psi_dot = (w[1] * math.sin(phi) + w[2] * math.cos(phi)) / math.cos(theta)
        vpsi = psid_dd + self.Cpsi[1] * (psid_d - psi_dot) + self.Cpsi[0] * epsi
        v = np.concatenate([vp, [vpsi]])
        ubar = np.linalg.solve(D, v - l)
        U_dd, M = float(ubar[0]), ubar[1:4]
        dt = self.tick_s
        # the dynamic extension (thrust kept inside the motors' range)
        self.U_dot += U_dd * dt
        self.U += self.U_dot * dt
        T_max = self.af.max_thrust_N
        if self.U < 0.1 * self.af.weight_N or self.U > T_max:
            self.U = float(np.clip(self.U, 0.1 * self.af.weight_N, T_max))
            self.U_dot = 0.0
        req = np.array([M[0], M[1], M[2], self.U])
        res = self.alloc.allocate(req)
        u = res.u_rpm2
        cmd, sat = allocated_commands(self.af, self.alloc, res)
        tilt = tilt_from_dcm_rad(R)
        return ControlOutput(command=cmd, u_rpm2=u, wrench_req=req, wrench_ach=self.B @ u,
                             saturation=sat, tilt_err_rad=tilt,
                             info={"U_N": self.U, "U_dot_N_s": self.U_dot, "v": v})

    def step(self, x: ControlInput) -> ControlOutput:
        """The companion plug-in: reference from the path target (acceleration from the
        velocity set point, low-passed; jerk and snap zero)."""
        dt = self.tick_s
        vr = np.asarray(x.vel_ref_N_m_s, float)
        if self._vref_prev is not None and np.all(np.isfinite(vr)):
            a_raw = (vr - self._vref_prev) / dt
            if np.linalg.norm(a_raw) < 20.0:
                self._aref += (dt / (dt + 0.1)) * (a_raw - self._aref)
        self._vref_prev = vr.copy() if np.all(np.isfinite(vr)) else None
        psid = x.yaw_ref_rad
        if not math.isfinite(psid):
            R = np.asarray(x.R_NB, float)
            psid = math.atan2(R[1, 0], R[0, 0])
        z = np.zeros(3)
        ref = (x.pos_ref_N_m, vr if np.all(np.isfinite(vr)) else z, self._aref, z, z,
               psid, 0.0, 0.0)
        return self.step_reference(x.pos_N_m, x.vel_N_m_s, x.R_NB, x.omega_B_rad_s, ref)


def controller_factory(af: Airframe, strategy: Strategy, tick_s: float = 0.004):
    """A ``CompanionLoop(controller_factory=...)`` that flies seed 001 throughout: the §3.1
    controller while all four motors run (partial losses), the §3.2 spin
    (:class:`companion.control.spin.SpinController`) for a ``spin`` strategy, the cascade for
    anything else (it never raises inside the loop)."""
    from .controller import CascadeController

    if strategy.name == "spin":
        from .spin import SpinController

        return SpinController(af, strategy, tick_s)
    if af.n_rotors == 4 and not strategy.failed and not strategy.stopped:
        return FeedbackLinearizingController(af, strategy, tick_s)
    return CascadeController(af, strategy, tick_s)
