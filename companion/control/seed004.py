"""Seed 004's path-following law: feedback linearisation with a dynamic extension of the thrust.

The paper (Akhtar, Waslander, Nielsen-style path following, sections III-IV) takes four
outputs whose zero set is the path-following manifold of a horizontal circle of radius r at
a height, travelled at tangential speed α with yaw β:

    h1 = x² + y² − r²                 (relative to the circle's centre, horizontal)
    h2 = z − z0                       (height; NED down here)
    h3 = τ(X)·V − α,  τ = ∂h1 × ∂h2 / |∂h1 × ∂h2|   (tangential speed)
    h4 = ψ − β                        (yaw, ZYX Euler)

With the thrust u1 as an input the decoupling matrix is singular everywhere (relative degree
{2, 2, 1, 2} is not defined). Two integrators on the thrust (eq. 4: u1 = ζ, ζ̇ = ξ, ξ̇ = ū1)
give relative degree {4, 4, 3, 2} where ζ ≠ 0 and θ, φ ≠ ±π/2 (Lemma 4.1: det D ∝ ζ²). Then
(eq. 8) ``u = D⁻¹(χ)(−b(χ) + v)`` with ``b = col(L_f^{r_i} h_i)``, ``D_ij = L_gj L_f^{r_i−1} h_i``,
and (eq. 9) ``v_i = −Σ_k k_{i,k} L_f^k h_i`` with Hurwitz polynomials, so each output obeys
a linear, stable ODE of its relative degree.

The Lie derivatives are written out in the vehicle's own variables (NED, body FRD, ``ω`` the
body rates, ``J`` the inertia, thrust ``ζ`` along −z_B):

    a = g e3 − (ζ/m) b3,            b3 = R e3
    j = −(ξ/m) b3 − (ζ/m) R (ω × e3)
    s = −(ū1/m) b3 − 2(ξ/m) R(ω × e3) − (ζ/m) R(ω × (ω × e3)) − (ζ/m) R(ω̇ × e3),
        ω̇ = J⁻¹(τ − ω × Jω)

(velocity V, acceleration a, jerk j, snap s), so with q = x² + y², L = x v_y − y v_x:

    h1⁽⁴⁾ = 6|a_h|² + 8 v_h·j_h + 2 p_h·s_h,       h2⁽⁴⁾ = s_z
    h3 = d L q^(−1/2) − α   (d = +1 clockwise seen from above), differentiated three times
    with L⁽³⁾ = 2 (v × j)_z + (p × s)_z,          h4⁽²⁾ = ψ̈ from ω̇.

The inputs ``(ū1, τ_x, τ_y, τ_z)`` enter only through the snap and ``ω̇``: that is the
decoupling matrix. The thrust applied is the extension's state ζ, the torques are τ; the
bounded allocator of the airframe (``hexcore.allocation.Allocator``, failed or stopped motors
of a :class:`~companion.control.controller.Strategy` removed) turns them into rotor speeds.
Real motors saturate; the law does not know it, and ``ControlOutput.saturation`` says how
often it happened. ζ is kept in [ζ_min, the airframe's total thrust] (the paper's
condition ζ ≠ 0 with a margin); when ζ or the attitude reach the singular set the output is
flagged ``info["singular"]`` and the law is evaluated at the clamped values.

Pure maths: no I/O, no clock; ``tick_s`` is the integration step of the extension.
The paper gives no gains; :class:`Seed004Gains` holds ours (poles, documented in
docs/seed004-002.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexcore.airframe import Airframe
from hexcore.allocation import Allocator
from hexcore.effectiveness import hover_effectiveness, hover_u_rpm2
from hexcore.frames import tilt_from_dcm_rad

from .controller import ControlInput, ControlOutput, Strategy, allocated_commands

__all__ = ["Seed004Gains", "Seed004Circle", "Seed004Controller", "seed004_factory",
           "hurwitz_coefficients"]


def hurwitz_coefficients(poles) -> np.ndarray:
    """``[k_0, …, k_{r−1}]`` of ``Π (s − p_i) = s^r + k_{r−1} s^{r−1} + … + k_0`` (real)."""
    c = np.real(np.poly(np.asarray(poles, dtype=complex)))  # [1, c_{r-1}, ..., c_0]
    return c[1:][::-1].copy()


@dataclass(frozen=True)
class Seed004Gains:
    """Closed-loop poles of each output's linear error dynamics (eq. 9), rad/s, all real
    negative. The seed prints no gains: these are ours (docs/seed004-002.md)."""

    h1_poles: tuple[float, ...] = (-1.0, -1.2, -1.4, -1.6)  # relative degree 4
    h2_poles: tuple[float, ...] = (-1.5, -1.8, -2.1, -2.4)  # 4
    h3_poles: tuple[float, ...] = (-0.5, -0.7, -0.9)  # 3
    h4_poles: tuple[float, ...] = (-2.0, -2.5)  # 2
    #: Not in the paper: one more pole per output for an integral of h_i (``v_i`` then also
    #: feeds back ``∫h_i``), which removes the steady errors an unmodelled constant force
    #: (drag) leaves in the paper's law. None = the paper's law (8)-(9) as printed.
    integral_pole: float | None = None
    integral_limit: float = 500.0  # |∫h_i| bound (units of h_i times s): anti-windup


@dataclass(frozen=True)
class Seed004Circle:
    """The path and its specifications: centre (NED, m), radius, tangential speed α (m/s),
    direction (clockwise seen from above = +1), yaw β (rad)."""

    center_N_m: tuple[float, float, float]
    radius_m: float
    speed_m_s: float
    clockwise: bool = True
    yaw_rad: float = 0.0


def _euler_zyx(R):
    phi = math.atan2(R[2, 1], R[2, 2])
    theta = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    psi = math.atan2(R[1, 0], R[0, 0])
    return phi, theta, psi


def _cz(a, b) -> float:
    """z component of a × b (horizontal parts)."""
    return float(a[0] * b[1] - a[1] * b[0])


class Seed004Controller:
    """Seed 004's law (8)-(9) with the dynamic extension (4), following ``circle`` itself.

    ``step(ControlInput) -> ControlOutput``: the companion's plug-in interface; the path
    target of the input is ignored (the controller flies the circle, the autopilot only holds
    the mission state).
    """

    def __init__(self, af: Airframe, circle: Seed004Circle, strategy: Strategy | None = None,
                 tick_s: float = 0.004, gains: Seed004Gains | None = None,
                 zeta0_N: float | None = None, zeta_min_fraction: float = 0.1):
        self.af = af
        self.c = circle
        self.tick_s = float(tick_s)
        self.m = af.mass_kg
        self.g = af.gravity_m_s2
        self.J = af.body.inertia_B_kg_m2
        self.Jinv = np.linalg.inv(self.J)
        gn = gains or Seed004Gains()
        self.gains = gn
        extra = () if gn.integral_pole is None else (gn.integral_pole,)
        # with the integral, the coefficients are [k_I, k_0, ..., k_{r-1}] of r + 1 poles
        self.k1 = hurwitz_coefficients(gn.h1_poles + extra)
        self.k2 = hurwitz_coefficients(gn.h2_poles + extra)
        self.k3 = hurwitz_coefficients(gn.h3_poles + extra)
        self.k4 = hurwitz_coefficients(gn.h4_poles + extra)
        self.integral = gn.integral_pole is not None
        self.int_h = np.zeros(4)
        self.n = af.n_rotors
        self.reconfigure(strategy or Strategy(name="seed004", failure_class="nominal"))
        self.zeta_min_N = zeta_min_fraction * self.m * self.g
        self.zeta = float(self.m * self.g if zeta0_N is None else zeta0_N)  # ζ(0) = mg (§V)
        self.xi = 0.0  # ζ̇(0) = 0
        self.d = 1.0 if circle.clockwise else -1.0
        self.singular_ticks = 0
        # the yaw reference unwrapped near the yaw (h4 = ψ − β with ψ, β on the circle)
        self._E = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])

    def reconfigure(self, s: Strategy) -> None:
        """Fly on the motors ``s`` leaves (failed and stopped removed, partial ones scaled):
        a new allocator; the law and the extension's states ζ, ξ carry on."""
        af, n = self.af, self.n
        self.s = s
        e = np.ones(n) if s.effectiveness is None else np.asarray(s.effectiveness, float)
        unusable = set(s.failed) | set(s.stopped) | {i + 1 for i in range(n) if e[i] <= 0.0}
        self.unusable = tuple(sorted(unusable))
        B = hover_effectiveness(af) * e[None, :]
        self.B = B
        B_alloc = B
        if s.yaw_mode == "none":  # a failure set flown without yaw (seed 000 Type I): the
            B_alloc = B.copy()  # h4 row's torque is not allocated, yaw drifts (h1-h3 hold:
            B_alloc[2] = 0.0  # with a diagonal J they do not depend on τ_z)
        u_pref = s.u_pref_rpm2 if s.u_pref_rpm2 is not None else np.full(n, hover_u_rpm2(af))
        self.alloc = Allocator(af, failed=self.unusable, B=B_alloc,
                               u_pref_rpm2=np.asarray(u_pref, float))
        w_max = af.motor.omega_max_rpm
        self.T_max_N = float(np.sum(B[3][self.alloc.running])) * w_max * w_max

    # ------------------------------------------------------------------ outputs
    def outputs(self, pos_N_m, vel_N_m_s, R_NB, omega_B_rad_s, zeta=None, xi=None,
                torque_B_Nm=None, u1_bar=0.0):
        """The outputs and their derivatives up to the relative degrees, plus ``b`` and ``D``.

        Returns a dict: ``h`` (4,), ``dh`` list of arrays (h_i, ḣ_i, …, h_i^{(r_i−1)}),
        ``b`` (4,), ``D`` (4×4) and, when ``torque_B_Nm`` is given, ``top`` = b + D u (the
        highest derivatives that input gives; a test differentiates the lower ones
        numerically against it)."""
        c = self.c
        zeta = self.zeta if zeta is None else float(zeta)
        xi = self.xi if xi is None else float(xi)
        m, g = self.m, self.g
        R = np.asarray(R_NB, float)
        w = np.asarray(omega_B_rad_s, float)
        p = np.asarray(pos_N_m, float) - np.asarray(c.center_N_m, float)
        v = np.asarray(vel_N_m_s, float)
        b3 = R[:, 2]
        wxe3 = np.array([w[1], -w[0], 0.0])
        wxwxe3 = np.cross(w, wxe3)
        wdot0 = self.Jinv @ (-np.cross(w, self.J @ w))
        a = np.array([0.0, 0.0, g]) - (zeta / m) * b3
        jv = -(xi / m) * b3 - (zeta / m) * (R @ wxe3)
        s0 = (-2.0 * (xi / m) * (R @ wxe3) - (zeta / m) * (R @ wxwxe3)
              - (zeta / m) * (R @ np.array([wdot0[1], -wdot0[0], 0.0])))
        S = np.empty((3, 4))
        S[:, 0] = -b3 / m
        S[:, 1:4] = -(zeta / m) * (R @ self._E @ self.Jinv)
        ph, vh, ah, jh = p[:2], v[:2], a[:2], jv[:2]
        # h1
        q = float(ph @ ph)
        h1 = q - c.radius_m ** 2
        q1 = 2.0 * float(ph @ vh)
        q2 = 2.0 * float(vh @ vh) + 2.0 * float(ph @ ah)
        q3 = 6.0 * float(vh @ ah) + 2.0 * float(ph @ jh)
        b1 = 6.0 * float(ah @ ah) + 8.0 * float(vh @ jh) + 2.0 * float(ph @ s0[:2])
        D1 = 2.0 * (ph @ S[:2, :])
        # h2
        h2 = float(p[2])
        b2 = float(s0[2])
        D2 = S[2, :].copy()
        # h3 = d L q^-1/2 - alpha
        L0 = _cz(ph, vh)
        L1 = _cz(ph, ah)
        L2 = _cz(vh, ah) + _cz(ph, jh)
        L3b = 2.0 * _cz(vh, jh) + _cz(ph, s0[:2])
        qq = max(q, 1e-6)
        gq0 = qq ** -0.5
        gp1 = -0.5 * qq ** -1.5
        gp2 = 0.75 * qq ** -2.5
        gp3 = -1.875 * qq ** -3.5
        g1 = gp1 * q1
        g2 = gp2 * q1 * q1 + gp1 * q2
        g3 = gp3 * q1 ** 3 + 3.0 * gp2 * q1 * q2 + gp1 * q3
        d = self.d
        h3 = d * L0 * gq0 - c.speed_m_s
        h3d1 = d * (L1 * gq0 + L0 * g1)
        h3d2 = d * (L2 * gq0 + 2.0 * L1 * g1 + L0 * g2)
        b3_ = d * (L3b * gq0 + 3.0 * L2 * g1 + 3.0 * L1 * g2 + L0 * g3)
        D3 = d * gq0 * (ph[0] * S[1, :] - ph[1] * S[0, :])
        # h4 = psi - beta
        phi, theta, psi = _euler_zyx(R)
        sp, cp = math.sin(phi), math.cos(phi)
        ct = math.cos(theta)
        ct = math.copysign(max(abs(ct), 1e-3), ct)
        st = math.sin(theta)
        e_psi = math.atan2(math.sin(psi - c.yaw_rad), math.cos(psi - c.yaw_rad))
        phid = w[0] + sp * st / ct * w[1] + cp * st / ct * w[2]
        thd = cp * w[1] - sp * w[2]
        psid = (sp * w[1] + cp * w[2]) / ct
        b4 = ((sp * wdot0[1] + cp * wdot0[2]) / ct + phid * (cp * w[1] - sp * w[2]) / ct
              + (sp * w[1] + cp * w[2]) * st * thd / (ct * ct))
        D4 = np.zeros(4)
        D4[1:4] = np.array([0.0, sp / ct, cp / ct]) @ self.Jinv
        out = {
            "h": np.array([h1, h2, h3, e_psi]),
            "dh": [np.array([h1, q1, q2, q3]), np.array([h2, v[2], a[2], jv[2]]),
                   np.array([h3, h3d1, h3d2]), np.array([e_psi, psid])],
            "b": np.array([b1, b2, b3_, b4]),
            "D": np.vstack([D1, D2, D3, D4]),
            "euler": (phi, theta, psi),
        }
        if torque_B_Nm is not None:
            u = np.array([u1_bar, *np.asarray(torque_B_Nm, float)])
            out["top"] = out["b"] + out["D"] @ u
        return out

    # ------------------------------------------------------------------ law
    def step(self, x: ControlInput) -> ControlOutput:
        dt = self.tick_s
        singular = False
        if self.zeta < self.zeta_min_N:  # Lemma 4.1: ζ ≠ 0 (with a margin)
            self.zeta = self.zeta_min_N
            singular = True
        o = self.outputs(x.pos_N_m, x.vel_N_m_s, x.R_NB, x.omega_B_rad_s)
        phi, theta, _ = o["euler"]
        if abs(math.cos(theta)) < 0.05 or abs(math.cos(phi)) < 0.05:
            singular = True
        D = o["D"]
        dh = o["dh"]
        if self.integral:
            lim = self.gains.integral_limit
            self.int_h = np.clip(self.int_h + o["h"] * dt, -lim, lim)
            dh = [np.concatenate(([self.int_h[i]], dh[i])) for i in range(4)]
        v = np.array([-(self.k1 @ dh[0]), -(self.k2 @ dh[1]), -(self.k3 @ dh[2]),
                      -(self.k4 @ dh[3])])
        try:
            u = np.linalg.solve(D, v - o["b"])
            if not np.all(np.isfinite(u)):
                raise np.linalg.LinAlgError("non-finite")
        except np.linalg.LinAlgError:
            singular = True
            u = np.linalg.lstsq(D, v - o["b"], rcond=1e-9)[0]
        if singular:
            self.singular_ticks += 1
        u1_bar = float(u[0])
        tau_B = u[1:4]
        # torques act now with the current thrust ζ; then the extension integrates ū1
        T = float(np.clip(self.zeta, 0.0, self.T_max_N))
        req = np.array([tau_B[0], tau_B[1], tau_B[2], T])
        res = self.alloc.allocate(req)
        z_new = self.zeta + self.xi * dt + 0.5 * u1_bar * dt * dt
        self.xi += u1_bar * dt
        self.zeta = float(np.clip(z_new, self.zeta_min_N, self.T_max_N))
        if self.zeta in (self.zeta_min_N, self.T_max_N):
            self.xi = 0.0  # the extension stopped at a bound: do not wind it up
        uu = res.u_rpm2
        cmd, sat = allocated_commands(self.af, self.alloc, res)
        return ControlOutput(command=cmd, u_rpm2=uu, wrench_req=req, wrench_ach=self.B @ uu,
                             saturation=sat, tilt_err_rad=tilt_from_dcm_rad(x.R_NB),
                             info={"h": o["h"], "u1_bar": u1_bar, "zeta_N": T,
                                   "singular": singular, "det_D": float(np.linalg.det(D))})


def seed004_factory(circle: Seed004Circle, gains: Seed004Gains | None = None):
    """A ``controller_factory(airframe, strategy, tick_s)`` for :class:`CompanionLoop`."""

    def make(af: Airframe, strategy: Strategy, tick_s: float) -> Seed004Controller:
        return Seed004Controller(af, circle, strategy, tick_s, gains)

    return make
