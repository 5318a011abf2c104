"""Seed 002: backstepping control of a hexacopter with a super-twisting disturbance observer.

The paper (Arellano-Muro, Luque-Vega, Castillo-Toledo, Loukianov, CCE 2013) writes the
hexarotor as six double integrators (eq. 3/6, Euler rates taken for body rates, Θ̇ ≈ Ω):

    φ̈ = a1 θ̇ψ̇ − a2 θ̇ Ω̄ + b1 U2 + A_φ      a1 = (Iy − Iz)/Ix, a2 = J_r/Ix, b1 = 1/Ix
    θ̈ = a3 φ̇ψ̇ + a4 φ̇ Ω̄ + b2 U3 + A_θ      a3 = (Iz − Ix)/Iy, a4 = J_r/Iy, b2 = 1/Iy
    ψ̈ = a5 φ̇θ̇ + b3 U4 + A_ψ                a5 = (Ix − Iy)/Iz, b3 = 1/Iz
    z̈ = −g + cφcθ U1/m + A_z,  ẍ = u_x U1/m + A_x,  ÿ = u_y U1/m + A_y   (z up)

with u_x = cφ sθ cψ + sφ sψ, u_y = cφ sθ sψ − sφ cψ, Ω̄ the signed sum of rotor speeds and
A_* the aerodynamic terms (eq. 4: accelerations). Here U2..U4 are the body torques (N·m) and
U1 the thrust (N); the airframe's bounded allocator turns them into rotor speeds, so the
paper's d and b enter through the airframe's effectiveness.

**Backstepping** (eqs. 7-29), for each pair (angle or position e_{2k−1} = ref − state,
virtual rate ref + c e, e_{2k} = that − rate) the law that makes
``ė_{2k−1} = e_{2k} − c_{2k−1} e_{2k−1}``, ``ė_{2k} = −e_{2k−1} − c_{2k} e_{2k}``:
U2..U4 from (16)-(18), U1 from (19), the virtual x/y inputs u_x*, u_y* from (26), (28) and
the desired angles from (27), (29): θ_d = asin((u_x* − sφ sψ)/(cφ cψ)),
φ_d = asin(u_x* sψ − u_y* cψ). The paper does not say how φ̇_d, φ̈_d (and ẍ_d) are obtained:
a second-order command filter (ω_f, critically damped) gives them, documented in
docs/seed004-002.md. The A_* in the laws are the observer's estimates.

**Super-twisting observer** (section IV, Levant's robust exact differentiator used as a
disturbance observer, eqs. 30-32): for each velocity state x_i (i = 2, 4, …, 12: the three
Euler rates and the three velocities) with known model part f_i(x, u),

    σ_i = x_i − x̂_i,   x̂̇_i = f_i + ν_i,   ν_i = λ_i |σ_i|^{1/2} sign σ_i + z_i,   ż_i = α_i sign σ_i

and the equivalent value of the injection, (ν_i)_eq → A_i (plus every model error: a
payload's mass and inertia too) in finite time (eq. 31). On the sliding surface
(ν_i)_eq = z_i; off it (after a step in A_i, for as long as z_i needs to slew there at α_i)
it is ν_i itself. The controller reads Â from the low-pass filtered ν by default
(``Seed002Gains.estimate``; docs/seed004-002.md for why and for the numbers).
The seed's gains: λ = 8, α = 0.4 for the rotational states, λ = 8, α = 0.3 for the
translational ones; controller gains c_{1..6} = 5, c_7 = 0.9, c_8..c_10 = 3, c_11 = 10,
c_12 = 23 (section V).

Frames: the paper's earth frame is read as (x, y, z)_paper = (north, west, up), body
(forward, left, up) (docs/seed004-002.md); this class works in the project's NED/FRD and
converts at its edge: positions/velocities ``(N, −E, −D)``, Euler angles (φ, −θ, −ψ),
torques (τ_x, −τ_y, −τ_z). Pure maths: no I/O, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexcore.airframe import Airframe
from hexcore.allocation import Allocator
from hexcore.effectiveness import hover_effectiveness, hover_u_rpm2
from hexcore.errors import ConfigError
from hexcore.frames import tilt_from_dcm_rad

from .controller import ControlInput, ControlOutput, Strategy, allocated_commands

__all__ = ["Seed002Gains", "SuperTwistingObserver", "Seed002Controller", "seed002_factory",
           "to_paper_frame"]

_T = np.array([1.0, -1.0, -1.0])  # NED -> (N, W, Up), FRD -> (F, L, U): both diag(1, -1, -1)


@dataclass(frozen=True)
class Seed002Gains:
    """Section V's numbers. ``c`` = c_1 … c_12 (index 0 = c_1)."""

    c: tuple[float, ...] = (5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 0.9, 3.0, 3.0, 3.0, 10.0, 23.0)
    lambda_rot: float = 8.0
    alpha_rot: float = 0.4
    lambda_trans: float = 8.0
    alpha_trans: float = 0.3
    #: not in the paper: the command filter that gives φ_d, θ_d their derivatives (rad/s)
    filter_rad_s: float = 40.0
    #: not in the paper: a bound on the desired tilt (asin's argument) so the law stays
    #: defined when the virtual inputs ask for more than the vehicle can lean
    max_tilt_rad: float = math.radians(35.0)
    #: which observer quantity is Â (eqs. 31-32: A is the *equivalent* output injection),
    #: for the three velocities (x, y, z) and the three Euler rates: ``"injection"`` the
    #: whole injection ν = λ|σ|^½ sign σ + z, low-pass filtered at
    #: ``injection_filter_rad_s`` (the usual way to read an equivalent value off a
    #: sliding-mode observer; the filter is ours, not the paper's); ``"integral"`` the
    #: super-twisting integral z alone. Equal while sliding; after a step z only slews at α.
    #: On the rates ν closes a fast loop on the gyro's angular acceleration that late
    #: answers (real time under load) turn into a roll/pitch oscillation: z there by default
    #: (docs/seed004-002.md).
    estimate: str = "injection"
    estimate_rotational: str = "integral"
    injection_filter_rad_s: float = 20.0

    def __post_init__(self):
        for name in ("estimate", "estimate_rotational"):
            v = getattr(self, name)
            if v not in ("integral", "injection"):
                raise ConfigError(f"Seed002Gains.{name} must be 'integral' or 'injection', "
                                  f"not {v!r}")
        if not (self.injection_filter_rad_s > 0.0 and math.isfinite(self.injection_filter_rad_s)):
            raise ConfigError("Seed002Gains.injection_filter_rad_s must be a positive number")


def to_paper_frame(pos_N_m, vel_N_m_s, R_NB, omega_B_rad_s):
    """Project state → the paper's (x, y, z, ẋ, ẏ, ż, φ, θ, ψ, φ̇, θ̇, ψ̇) (z up)."""
    p = np.asarray(pos_N_m, float) * _T
    v = np.asarray(vel_N_m_s, float) * _T
    R = np.asarray(R_NB, float)
    phi = math.atan2(R[2, 1], R[2, 2])
    theta = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    psi = math.atan2(R[1, 0], R[0, 0])
    w = np.asarray(omega_B_rad_s, float)
    sp, cp = math.sin(phi), math.cos(phi)
    ct = max(math.cos(theta), 1e-3)
    tt = math.tan(theta)
    rates = np.array([w[0] + sp * tt * w[1] + cp * tt * w[2], cp * w[1] - sp * w[2],
                      (sp * w[1] + cp * w[2]) / ct])
    # paper Euler angles of the (N, W, U) / (F, L, U) rotation: (φ, −θ, −ψ)
    ang = np.array([phi, -theta, -psi])
    return p, v, ang, rates * _T


class SuperTwistingObserver:
    """Six super-twisting observers (eqs. 30-32) on the velocity states.

    ``update(x_meas, f_model, dt)`` with the measured velocity states and the model's known
    part of their derivatives; it returns ``z``, the integral terms (same units as the
    derivatives: rad/s² and m/s²). ``nu`` is the whole output injection
    ``λ|σ|^{1/2} sign σ + z`` averaged over the tick: what moved ``x̂`` beyond the model, i.e.
    ``(x̂_new − x̂_old)/dt − f``. On the sliding surface (σ ≡ 0) the two are equal (eq. 31's
    equivalent value); after a step in the disturbance ``nu`` follows it within a fraction
    of a second, while ``z`` slews at α."""

    def __init__(self, lam, alpha, x0=None, substeps: int = 4):
        self.lam = np.asarray(lam, float)
        self.alpha = np.asarray(alpha, float)
        n = len(self.lam)
        self.x_hat = np.zeros(n) if x0 is None else np.asarray(x0, float).copy()
        self.z = np.zeros(n)
        self.nu = np.zeros(n)
        self.substeps = max(int(substeps), 1)
        self._x_prev = None

    def start_at(self, x_meas) -> None:
        """Start (again) from a measurement: x̂ = x, no interpolation from an older one; the
        integrals z are kept."""
        self.x_hat = np.asarray(x_meas, float).copy()
        self._x_prev = None

    def update(self, x_meas, f_model, dt: float) -> np.ndarray:
        """One tick: the interval since the last measurement in ``substeps`` Euler steps on
        the measurement interpolated linearly across it (the model part ``f_model`` is the
        held input's). The explicit Euler step of the sign terms leaves an error of order
        λ²·dt in ``z`` (0.06 m/s² for λ = 8 at 250 Hz); four substeps cut it to 0.016."""
        xm = np.asarray(x_meas, float)
        f = np.asarray(f_model, float)
        x0 = xm if self._x_prev is None else self._x_prev
        n = self.substeps
        h = dt / n
        nu = np.zeros_like(self.z)
        for j in range(1, n + 1):
            xj = x0 + (xm - x0) * (j / n)
            sigma = xj - self.x_hat
            sg = np.sign(sigma)
            inj = self.lam * np.sqrt(np.abs(sigma)) * sg + self.z
            nu += inj
            self.x_hat = self.x_hat + h * (f + inj)
            self.z = self.z + h * self.alpha * sg
        self.nu = nu / n
        self._x_prev = xm.copy()
        return self.z


class _CommandFilter:
    """Critically damped second-order filter: value, rate, acceleration of a reference."""

    def __init__(self, w: float):
        self.w = w
        self.x = None
        self.v = 0.0

    def reset(self) -> None:
        """Start again from the next reference (no value, at rest)."""
        self.x, self.v = None, 0.0

    def step(self, r: float, dt: float):
        if self.x is None:
            self.x = r
        w = self.w
        # exact-ish semi-implicit step of ẍ = w²(r − x) − 2 w ẋ
        a = w * w * (r - self.x) - 2.0 * w * self.v
        self.v += a * dt
        self.x += self.v * dt
        return self.x, self.v, w * w * (r - self.x) - 2.0 * w * self.v


class Seed002Controller:
    """Backstepping (section III) with the super-twisting observer's estimates (section IV).

    ``step(ControlInput) -> ControlOutput``: follows the input's ``pos_ref_N_m`` /
    ``vel_ref_N_m_s`` (its acceleration from their change) and ``yaw_ref_rad`` (0 when NaN).
    ``observer=False`` flies the backstepping alone (A = 0), for comparison.
    """

    def __init__(self, af: Airframe, strategy: Strategy | None = None, tick_s: float = 0.004,
                 gains: Seed002Gains | None = None, observer: bool = True):
        self.af = af
        self.tick_s = float(tick_s)
        self.gn = gains or Seed002Gains()
        I = af.body.inertia_B_kg_m2
        Ix, Iy, Iz = float(I[0, 0]), float(I[1, 1]), float(I[2, 2])
        self.m = af.mass_kg
        self.g = af.gravity_m_s2
        self.Jr = af.motor.rotor_inertia_kg_m2
        self.a1, self.a3, self.a5 = (Iy - Iz) / Ix, (Iz - Ix) / Iy, (Ix - Iy) / Iz
        self.a2, self.a4 = self.Jr / Ix, self.Jr / Iy
        self.b = np.array([1.0 / Ix, 1.0 / Iy, 1.0 / Iz])
        gn = self.gn
        self.use_observer = bool(observer)
        self.obs = SuperTwistingObserver([gn.lambda_rot] * 3 + [gn.lambda_trans] * 3,
                                         [gn.alpha_rot] * 3 + [gn.alpha_trans] * 3)
        self._obs_started = False
        self._nu_f = None
        # per observer state (φ, θ, ψ rates; x, y, z velocities): Â from the injection
        self._use_nu = np.array([gn.estimate_rotational == "injection"] * 3
                                + [gn.estimate == "injection"] * 3)
        self._any_nu = bool(self._use_nu.any())
        self.f_phi = _CommandFilter(gn.filter_rad_s)
        self.f_theta = _CommandFilter(gn.filter_rad_s)
        self._vref_prev = None
        self._acc_ref = np.zeros(3)
        self.U = np.array([self.m * self.g, 0.0, 0.0, 0.0])  # last U1..U4 (paper frame)
        self.Omega_bar = 0.0
        self.n = af.n_rotors
        self.reconfigure(strategy or Strategy(name="seed002", failure_class="nominal",
                                              yaw_mode="held"))

    def reconfigure(self, s: Strategy) -> None:
        af, n = self.af, self.n
        self.s = s
        e = np.ones(n) if s.effectiveness is None else np.asarray(s.effectiveness, float)
        unusable = set(s.failed) | set(s.stopped) | {i + 1 for i in range(n) if e[i] <= 0.0}
        B = hover_effectiveness(af) * e[None, :]
        self.B = B
        B_alloc = B.copy() if s.yaw_mode == "none" else B
        if s.yaw_mode == "none":
            B_alloc[2] = 0.0
        u_pref = s.u_pref_rpm2 if s.u_pref_rpm2 is not None else np.full(n, hover_u_rpm2(af))
        self.alloc = Allocator(af, failed=tuple(sorted(unusable)), B=B_alloc,
                               u_pref_rpm2=np.asarray(u_pref, float))
        self.yaw_sign = np.array([r.yaw_sign for r in af.rotors], float)

    def restart(self) -> None:
        """After a gap in the control ticks (the companion stalled, its backlog estimated
        but not flown; ``CompanionLoop`` calls this): the observer's velocity estimate and
        the command filters start again from the next measurement and desired angles; the
        disturbance estimates (z, the filtered ν) are kept. Stepped on across the gap, the
        observer's σ is the whole gap's motion and its injection a large, wrong Â (a 300 ms
        stall at 2× recaptured at 62° of tilt)."""
        self._obs_started = False
        self._vref_prev = None
        self._acc_ref = np.zeros(3)
        self.f_phi.reset()
        self.f_theta.reset()

    # ------------------------------------------------------------------ model
    def _model_f(self, rates, U):
        """The known part of the six velocity derivatives (paper frame), A = 0."""
        ph, th, ps = self._ang
        dph, dth, dps = rates
        Ob = self.Omega_bar
        f = np.empty(6)
        f[0] = self.a1 * dth * dps - self.a2 * dth * Ob + self.b[0] * U[1]
        f[1] = self.a3 * dph * dps + self.a4 * dph * Ob + self.b[1] * U[2]
        f[2] = self.a5 * dph * dth + self.b[2] * U[3]
        cph, sph, cth, sth, cps, sps = (math.cos(ph), math.sin(ph), math.cos(th), math.sin(th),
                                        math.cos(ps), math.sin(ps))
        ux = cph * sth * cps + sph * sps
        uy = cph * sth * sps - sph * cps
        f[3] = ux * U[0] / self.m
        f[4] = uy * U[0] / self.m
        f[5] = -self.g + cph * cth * U[0] / self.m
        return f

    # ------------------------------------------------------------------ law
    def step(self, x: ControlInput) -> ControlOutput:
        dt = self.tick_s
        gn = self.gn
        c = gn.c
        p, v, ang, rates = to_paper_frame(x.pos_N_m, x.vel_N_m_s, x.R_NB, x.omega_B_rad_s)
        self._ang = ang
        # the observer on the six velocity states, with last tick's inputs
        meas = np.array([rates[0], rates[1], rates[2], v[0], v[1], v[2]])
        if not self._obs_started:
            self.obs.start_at(meas)
            self._obs_started = True
        A = self.obs.update(meas, self._model_f(rates, self.U), dt)
        if self._any_nu:
            if self._nu_f is None:
                self._nu_f = self.obs.nu.copy()
            else:
                k = 1.0 - math.exp(-gn.injection_filter_rad_s * dt)
                self._nu_f += k * (self.obs.nu - self._nu_f)
            A = np.where(self._use_nu, self._nu_f, A)
        Ah = A if self.use_observer else np.zeros(6)
        # references (paper frame)
        pr = np.asarray(x.pos_ref_N_m, float)
        vr = np.asarray(x.vel_ref_N_m_s, float)
        if not np.all(np.isfinite(pr)):
            pr = np.asarray(x.pos_N_m, float)
        if not np.all(np.isfinite(vr)):
            vr = np.zeros(3)
        if self._vref_prev is not None:
            self._acc_ref = (vr - self._vref_prev) / dt
        self._vref_prev = vr.copy()
        pd, vd, ad = pr * _T, vr * _T, self._acc_ref * _T
        psi_d = 0.0 if not math.isfinite(x.yaw_ref_rad) else -float(x.yaw_ref_rad)
        phi, theta, psi = ang
        dphi, dtheta, dpsi = rates
        # altitude (19)
        e7 = pd[2] - p[2]
        e8 = vd[2] + c[6] * e7 - v[2]
        Zs = ad[2] + c[6] * (vd[2] - v[2]) + e7 + c[7] * e8
        cc = max(math.cos(phi) * math.cos(theta), 0.3)
        U1 = self.m * (self.g + Zs - Ah[5]) / cc
        U1 = max(U1, 0.05 * self.m * self.g)
        # x, y virtual inputs (26), (28)
        e9 = pd[0] - p[0]
        e10 = vd[0] + c[8] * e9 - v[0]
        Xs = ad[0] + c[8] * (vd[0] - v[0]) + e9 + c[9] * e10
        e11 = pd[1] - p[1]
        e12 = vd[1] + c[10] * e11 - v[1]
        Ys = ad[1] + c[10] * (vd[1] - v[1]) + e11 + c[11] * e12
        ux = self.m * (Xs - Ah[3]) / U1
        uy = self.m * (Ys - Ah[4]) / U1
        # desired angles (27), (29)
        st = math.sin(gn.max_tilt_rad)
        sphi_d = float(np.clip(ux * math.sin(psi) - uy * math.cos(psi), -st, st))
        phi_d_raw = math.asin(sphi_d)
        arg = (ux - math.sin(phi) * math.sin(psi)) / max(math.cos(phi) * math.cos(psi), 1e-3) \
            if abs(math.cos(psi)) > 0.2 else (
                (uy + math.sin(phi) * math.cos(psi)) / (math.cos(phi) * math.sin(psi)))
        theta_d_raw = math.asin(float(np.clip(arg, -st, st)))
        phi_d, dphi_d, ddphi_d = self.f_phi.step(phi_d_raw, dt)
        theta_d, dtheta_d, ddtheta_d = self.f_theta.step(theta_d_raw, dt)
        # attitude (16)-(18)
        Ob = self.Omega_bar
        e1 = phi_d - phi
        e2 = dphi_d + c[0] * e1 - dphi
        U2 = (e1 + ddphi_d + c[0] * (dphi_d - dphi) + c[1] * e2
              - self.a1 * dtheta * dpsi + self.a2 * dtheta * Ob - Ah[0]) / self.b[0]
        e3 = theta_d - theta
        e4 = dtheta_d + c[2] * e3 - dtheta
        U3 = (e3 + ddtheta_d + c[2] * (dtheta_d - dtheta) + c[3] * e4
              - self.a3 * dphi * dpsi - self.a4 * dphi * Ob - Ah[1]) / self.b[1]
        e5 = math.atan2(math.sin(psi_d - psi), math.cos(psi_d - psi))
        e6 = c[4] * e5 - dpsi
        U4 = (e5 + c[4] * (-dpsi) + c[5] * e6 - self.a5 * dphi * dtheta - Ah[2]) / self.b[2]
        # paper frame torques -> FRD; allocate
        tau_B = np.array([U2, U3, U4]) * _T
        req = np.array([tau_B[0], tau_B[1], tau_B[2], U1])
        res = self.alloc.allocate(req)
        u = res.u_rpm2
        w = np.sqrt(np.maximum(u, 0.0))
        ach = self.B @ u
        # what was applied, in the paper's frame, for the observer's model next tick
        self.U = np.array([ach[3], ach[0], -ach[1], -ach[2]])
        w_rad = w * (2.0 * math.pi / 60.0)
        # Ω̄ (paper: −Ω1 + Ω2 − …): rotor angular momentum sign per the FLU z axis
        self.Omega_bar = float(np.sum(self.yaw_sign * w_rad))
        cmd, sat = allocated_commands(self.af, self.alloc, res)
        return ControlOutput(command=cmd, u_rpm2=u, wrench_req=req, wrench_ach=ach,
                             saturation=sat, tilt_err_rad=tilt_from_dcm_rad(x.R_NB),
                             info={"A_hat": A.copy(), "phi_d": phi_d, "theta_d": theta_d,
                                   "U1": U1})


def seed002_factory(gains: Seed002Gains | None = None, observer: bool = True):
    """A ``controller_factory(airframe, strategy, tick_s)`` for :class:`CompanionLoop`."""

    def make(af: Airframe, strategy: Strategy, tick_s: float) -> Seed002Controller:
        return Seed002Controller(af, strategy, tick_s, gains, observer)

    return make
