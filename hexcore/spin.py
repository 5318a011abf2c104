"""Spinning equilibria ("relaxed hover" in a steady spin) after complete motor failures.

A multirotor that cannot hover level after losing rotors (a quadrotor with one rotor gone) may
still hover *spinning*: the body turns at a constant rate ``ω_B`` about an axis fixed in the body
that points straight down in the world, the thrust axis ``−z_B`` is tilted from it by a constant
angle, and the thrust's horizontal part, turning with the body, only moves the centre of mass
round a small circle (seed 001 §3.2: "enter a stable spin around its vertical axis"; Mueller &
D'Andrea's relaxed hover). In body axes such a motion is a constant state, so it is found as an
equilibrium of the body-frame equations

    force   F_B(ω_rpm, ω_B, v_B) + m g d_B − m ω_B × v_B = 0
    moment  M_B(ω_rpm, ω_B, v_B) − ω_B × (I ω_B)        = 0
    ω_B = r d_B,  |d_B| = 1,  v_B = v_⊥ + v_sink d_B,  v_⊥ · d_B = 0

with ``d_B`` the world's down axis seen in the body, ``r`` the signed spin rate about it (rad/s,
positive clockwise seen from above, the NED yaw sense), ``v_B`` the centre of mass velocity in
body axes (horizontal part ``v_⊥`` on the circle, ``v_sink`` an optional steady sink rate).
``F_B``, ``M_B`` are the airframe's own model, the terms the plant's truth kernel sums
(``sitl_plant/physics.py``): thrust ``kF ω²`` along −z_B, reaction torque ``yaw_sign kM ω²``,
rotor drag ``−k_rd ω (v_hub,x, v_hub,y, 0)`` at each hub with ``v_hub = v_B + ω_B × r_i``,
gyroscopic ``−ω_B × h`` of the rotors' angular momentum, body drag ``−½ρ C_D A v|v|`` at the
centre of mass and yaw damping ``−c ω_z``. No wind. The rotor drag of the hubs turning with the
body is what limits a spin: it is a yaw damping ``k_rd L² Σω_i`` (≈ 0.035 N m s/rad for the
seed-000 quadrotor, 17× the body's own) that the remaining rotors' reaction torques must hold.

Six equations, ``3 + 2 + n_remaining`` unknowns (``d_B`` 2, ``r``, ``v_⊥`` 2, the speeds): a
family of solutions. :func:`spin_equilibrium` picks, like :mod:`hexcore.trim`, the one with the
largest **margin**: the largest ``t`` (rpm) with every remaining motor in ``[ω_lo + t, ω_hi − t]``
(negative: how far outside the range the best one has to go), by SLSQP from a fixed set of
starting points (deterministic). It also reports ``omega_needed_rpm``, the lowest top speed with
which the search finds a spinning hover (motors ≥ ω_lo). The search is local (SLSQP from a few
starts): a solution it reports satisfies the equations to 1e-6 N / N m, but "none in range" means
none found, and ``omega_needed_rpm`` is an upper bound of the true least top speed (for the
hexarotor's adjacent pairs it finds spins needing ≥ 8770 rpm while the level hover of
:mod:`hexcore.trim` needs 7401.7 rpm: both above the 7000 rpm top speed).

Pure maths: no I/O.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from hexcore.airframe import Airframe
from hexcore.errors import AirframeError

__all__ = [
    "SpinSolution",
    "SpinModel",
    "spin_equilibrium",
    "spin_up_points",
    "SpinRegulator",
    "SPIN_MARGIN_TOL_RPM",
]

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
#: Margins below this (rpm) count as zero, as :data:`hexcore.trim.MARGIN_TOL_RPM`.
SPIN_MARGIN_TOL_RPM = 10.0
#: Slowest spin searched (rad/s): below it the "circle" is a straight line, forward flight.
SPIN_RATE_MIN_RAD_S = 1.0
#: Largest residual (N, N m) of an accepted equilibrium.
_RES_TOL = 1e-6
#: Starting spin rates (rad/s) of the multistart; both senses.
_START_RATES = (8.0, 20.0)


@dataclass(frozen=True)
class SpinSolution:
    """The max-margin spinning hover of one failure set (or why there is none).

    ``exists``: an equilibrium was found at all (speeds ≥ ω_lo, any top speed);
    ``feasible``: one exists with every motor inside the range and ``margin_rpm`` > tolerance.
    ``margin_rpm`` is signed (negative: the best solution needs speeds outside the range),
    ``omega_needed_rpm`` the least top speed any spinning hover needs. The other fields describe
    the max-margin solution: ``omega_rpm`` every motor (failed 0), ``omega_B_rad_s`` the constant
    body rates, ``yaw_rate_rad_s`` the signed spin rate about the world's down axis,
    ``tilt_deg`` the angle between the thrust axis and the vertical, ``down_B`` the world's down
    axis in body axes, ``vel_B_m_s`` the body-axis velocity, ``circle_radius_m`` the radius of the
    centre of mass's circle, ``thrust_N`` the total rotor thrust, ``residual`` the largest
    force/moment residual (N, N m). ``reason`` says in words why a set is not ``feasible``.
    """

    failed: tuple[int, ...]
    remaining: tuple[int, ...]
    exists: bool
    feasible: bool
    margin_rpm: float | None
    omega_needed_rpm: float | None
    omega_rpm: np.ndarray | None
    omega_B_rad_s: np.ndarray | None
    yaw_rate_rad_s: float | None
    tilt_deg: float | None
    down_B: np.ndarray | None
    vel_B_m_s: np.ndarray | None
    circle_radius_m: float | None
    thrust_N: float | None
    sink_rate_m_s: float
    residual: float | None
    reason: str


class SpinModel:
    """The body-frame steady-state equations of one airframe (the plant's force terms).

    :meth:`wrench` gives ``(F_B, M_B)`` without gravity and inertia; :meth:`residual` the six
    equilibrium residuals. Public so that tests and controllers use the same model.
    """

    def __init__(self, af: Airframe):
        self.af = af
        self.m = af.mass_kg
        self.g = af.gravity_m_s2
        self.I = af.body.inertia_B_kg_m2
        self.pos = af.positions_B_m
        self.kf = af.kf_N_per_rpm2
        self.km = af.km_Nm_per_rpm2
        self.ys = af.yaw_signs
        a = af.aero
        self.k_rd = a.rotor_drag_N_s_per_m_per_rpm
        self.c_yaw = a.yaw_damping_Nm_s_per_rad
        self.drag = 0.5 * a.air_density_kg_m3 * np.asarray(a.drag_coefficient) * np.asarray(
            a.drag_area_m2)
        self.j_r = af.motor.rotor_inertia_kg_m2

    def wrench(self, omega_rpm, omega_B, vel_B):
        """Body force and moment (FRD, N and N m) at rotor speeds ``omega_rpm`` (rpm ≥ 0), body
        rates ``omega_B`` (rad/s) and air-relative velocity ``vel_B`` (m/s); gravity and the
        inertial terms excluded."""
        w = np.asarray(omega_rpm, dtype=float)
        om = np.asarray(omega_B, dtype=float)
        v = np.asarray(vel_B, dtype=float)
        ww = w * np.abs(w)
        hub = v[None, :] + np.cross(om[None, :], self.pos)  # hub velocity, per rotor
        f = np.zeros((len(w), 3))
        f[:, 0] = -self.k_rd * np.abs(w) * hub[:, 0]
        f[:, 1] = -self.k_rd * np.abs(w) * hub[:, 1]
        f[:, 2] = -self.kf * ww
        F = f.sum(axis=0) - self.drag * v * np.abs(v)
        M = np.cross(self.pos, f).sum(axis=0)
        M[2] += float(np.sum(self.ys * self.km * ww)) - self.c_yaw * om[2]
        hz = float(np.sum(-self.ys * self.j_r * w * RPM_TO_RAD_S))
        M += -np.cross(om, np.array([0.0, 0.0, hz]))
        return F, M

    def residual(self, omega_rpm, omega_B, vel_B, down_B):
        """The six steady-state residuals ``[force (N), moment (N m)]`` in body axes."""
        om = np.asarray(omega_B, dtype=float)
        v = np.asarray(vel_B, dtype=float)
        F, M = self.wrench(omega_rpm, om, v)
        rf = F + self.m * self.g * np.asarray(down_B, float) - self.m * np.cross(om, v)
        rm = M - np.cross(om, self.I @ om)
        return np.concatenate([rf, rm])


def _frame(a: float, b: float):
    d = np.array([a, b, 1.0])
    d /= np.linalg.norm(d)
    e1 = np.cross(d, np.array([0.0, 1.0, 0.0]))
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    return d, e1, e2


def _unpack(z, n, rem_idx, w_scale, sink):
    a, b, r, v1, v2 = z[:5]
    d, e1, e2 = _frame(a, b)
    w = np.zeros(n)
    w[rem_idx] = z[5:5 + len(rem_idx)] * w_scale
    return w, r * d, v1 * e1 + v2 * e2 + sink * d, d


def _solve(model: SpinModel, rem_idx, lo, hi, sink, w_scale, starts=None):
    """Max-margin equilibrium: the unknowns ``z`` plus the margin (scaled), or None. With ``hi``
    inf the last entry is instead the top speed (scaled), minimised: the least top speed.
    ``starts``: unknown vectors (without the last entry) to start from; default a fixed set of
    spin rates, both senses, and tilt directions."""
    n = model.af.n_rotors
    k = len(rem_idx)
    scale = np.array([model.m * model.g] * 3 + [1.0] * 3)
    top_free = not np.isfinite(hi)

    def res(x):
        w, om, v, d = _unpack(x[:-1], n, rem_idx, w_scale, sink)
        return model.residual(w, om, v, d) / scale

    def ineq(x):
        s = x[5:5 + k] * w_scale
        t = x[-1]
        spin = [(x[2] * x[2] - SPIN_RATE_MIN_RAD_S**2) / SPIN_RATE_MIN_RAD_S**2]
        if top_free:  # x[-1] is the top speed (scaled): s >= lo, s <= top
            return np.concatenate([(s - lo) / w_scale, x[-1] - s / w_scale, spin])
        return np.concatenate([(s - lo) / w_scale - t, (hi - s) / w_scale - t, spin])

    obj = (lambda x: x[-1]) if top_free else (lambda x: -x[-1])
    if starts is None:
        w_hover = math.sqrt(model.m * model.g / float(np.sum(model.kf[rem_idx]))) / w_scale
        starts = [np.concatenate([[0.1 * math.cos(az), 0.1 * math.sin(az), sgn * r0, 0.0, 0.0],
                                  np.full(k, w_hover)])
                  for r0 in _START_RATES for sgn in (1.0, -1.0) for az in (0.0, math.pi)]
    best = None
    agree = 0
    for z0 in starts:
        s0 = np.asarray(z0[5:5 + k]) * w_scale
        last = (float(np.max(s0)) / w_scale if top_free else
                float(min(np.min(s0 - lo), np.min(hi - s0))) / w_scale)
        x0 = np.concatenate([z0, [last]])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = minimize(obj, x0, method="SLSQP",
                           constraints=[{"type": "eq", "fun": res},
                                        {"type": "ineq", "fun": ineq}],
                           options={"maxiter": 200, "ftol": 1e-12})
        x = sol.x
        if not np.all(np.isfinite(x)) or abs(x[0]) > 20 or abs(x[1]) > 20:
            continue
        if np.max(np.abs(res(x) * scale)) > _RES_TOL or np.min(ineq(x)) < -1e-7:
            continue
        if best is None or obj(x) < obj(best) - 1e-7:
            best, agree = x, 1
        elif abs(obj(x) - obj(best)) <= 1e-7:
            agree += 1
            if agree >= 3:
                break  # three starts agree on the optimum: the rest would repeat it
    return best


def spin_equilibrium(af: Airframe, failed, omega_min_rpm: float | None = None,
                     omega_max_rpm: float | None = None, sink_rate_m_s: float = 0.0,
                     margin_tol_rpm: float = SPIN_MARGIN_TOL_RPM) -> SpinSolution:
    """The max-margin spinning hover (or steady spinning sink at ``sink_rate_m_s``) of the
    failure set ``failed`` (1-based) in the speed range of :func:`hexcore.trim.analysis_range`."""
    from hexcore.trim import analysis_range

    failed = af.check_motor_numbers(failed, "failed motor")
    if len(failed) >= af.n_rotors:
        raise AirframeError(f"all {af.n_rotors} motors of {af.name!r} failed: nothing to analyse")
    lo, hi = analysis_range(af, omega_min_rpm, omega_max_rpm)
    remaining = tuple(m for m in range(1, af.n_rotors + 1) if m not in failed)
    rem_idx = np.array([m - 1 for m in remaining])
    model = SpinModel(af)
    w_scale = af.motor.omega_max_rpm
    n = af.n_rotors

    def empty(reason, exists=False, needed=None):
        return SpinSolution(failed, remaining, exists, False, None, needed, None, None, None,
                            None, None, None, None, None, float(sink_rate_m_s), None, reason)

    # the least top speed any spinning hover needs (motors >= lo, no upper limit)
    zt = _solve(model, rem_idx, lo, math.inf, sink_rate_m_s, w_scale)
    if zt is None:
        return empty("no spinning equilibrium: the force and moment balance has no solution "
                     "with the remaining rotors")
    needed = float(zt[-1] * w_scale)
    z = _solve(model, rem_idx, lo, hi, sink_rate_m_s, w_scale, starts=[zt[:-1]])
    if z is None:  # fall back to the least-top-speed solution for the record
        z = np.concatenate([zt[:-1], [0.0]])
        w = _unpack(zt[:-1], n, rem_idx, w_scale, sink_rate_m_s)[0]
        s = w[rem_idx]
        t_rpm = float(min(np.min(s - lo), np.min(hi - s)))
    else:
        t_rpm = float(z[-1] * w_scale)
    w, om, v, d = _unpack(z[:-1], n, rem_idx, w_scale, sink_rate_m_s)
    resid = float(np.max(np.abs(model.residual(w, om, v, d))))
    r = float(z[2])
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(d[2])))))  # −z_B vs world up
    v_perp = v - sink_rate_m_s * d
    radius = float(np.linalg.norm(v_perp) / abs(r)) if abs(r) > 1e-9 else 0.0
    thrust = float(np.sum(model.kf * w * w))
    feasible = t_rpm > margin_tol_rpm
    if feasible:
        reason = "spinning hover inside the speed range"
    elif t_rpm > -margin_tol_rpm and needed <= hi + margin_tol_rpm:
        reason = "spinning hover only with a motor on a speed limit"
    else:
        wt = _unpack(zt[:-1], n, rem_idx, w_scale, sink_rate_m_s)[0]
        running = [m for m in remaining if wt[m - 1] > lo + 0.05 * w_scale]
        top = float(np.sum(model.kf[[m - 1 for m in running]]) * hi * hi)
        if top < model.m * model.g:
            which = ("the remaining rotors" if len(running) == len(remaining) else
                     f"only motor(s) {', '.join(map(str, running))} can run in the balance and")
            reason = (f"thrust limit: {which} give at most {top:.2f} N at {hi:g} rpm, less "
                      f"than the weight {model.m * model.g:.2f} N")
        else:
            reason = (f"needs {needed:.0f} rpm, above the top speed {hi:g} rpm (the yaw "
                      f"damping of the spin, rotor drag included, takes the yaw torque that "
                      f"the remaining rotors can give)")
    return SpinSolution(failed, remaining, True, feasible, t_rpm, needed, w, om, r, tilt, d, v,
                        radius, thrust, float(sink_rate_m_s), resid, reason)


def spin_up_points(af: Airframe, sol: SpinSolution, fractions=(0.0, 0.25, 0.5, 0.75)):
    """Quasi-steady points of the spin-up towards ``sol``: for each fraction f of its spin rate,
    the rotor speeds, tilt and velocity that balance force and roll/pitch moments at the rate
    ``f r0`` about the vertical, the yaw left free (it accelerates the spin). Among the family
    the one nearest the final equilibrium (speeds, tilt) is taken, by continuation from it.
    Returns ``[(r_rad_s, down_B, omega_B, vel_B, omega_rpm)]`` from the slowest, the final
    equilibrium last. At ``f = 0`` with one rotor of a quadrotor gone this is the level hover on
    the two rotors beside it with the opposite one stopped."""
    model = SpinModel(af)
    n = af.n_rotors
    rem_idx = np.array([m - 1 for m in sol.remaining])
    k = len(rem_idx)
    w_scale = af.motor.omega_max_rpm
    d0 = np.asarray(sol.down_B, float)
    r0 = float(sol.yaw_rate_rad_s)
    _, e1, e2 = _frame(d0[0] / d0[2], d0[1] / d0[2])
    v0 = np.asarray(sol.vel_B_m_s, float)
    z_eq = np.concatenate([[d0[0] / d0[2], d0[1] / d0[2], v0 @ e1, v0 @ e2],
                           np.asarray(sol.omega_rpm)[rem_idx] / w_scale])
    scale = np.array([model.m * model.g] * 3 + [1.0] * 2)
    out = [(r0, d0, np.asarray(sol.omega_B_rad_s, float), v0, np.asarray(sol.omega_rpm, float))]
    z = z_eq.copy()
    for f in sorted(fractions, reverse=True):
        r = f * r0

        def parts(zz, r=r):
            d, b1, b2 = _frame(zz[0], zz[1])
            w = np.zeros(n)
            w[rem_idx] = zz[4:] * w_scale
            return w, r * d, zz[2] * b1 + zz[3] * b2, d

        def res(zz):
            w, om, v, d = parts(zz)
            return model.residual(w, om, v, d)[:5] / scale

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol_k = minimize(lambda zz: float(np.sum((zz - z_eq) ** 2)), z, method="SLSQP",
                             constraints=[{"type": "eq", "fun": res}],
                             bounds=[(None, None)] * 4 + [(0.0, 1.0)] * k,
                             options={"maxiter": 300, "ftol": 1e-12})
        if np.max(np.abs(res(sol_k.x) * scale)) > 1e-5:
            raise AirframeError(f"failure set {sol.failed}: no quasi-steady spin-up point at "
                                f"{r:.2f} rad/s")
        z = sol_k.x
        w, om, v, d = parts(z)
        out.append((r, d, om, v, w))
    return out[::-1]


# --------------------------------------------------------------------------- regulation
#: State of the spin regulator, all in body axes about the equilibrium: body rates (3), the
#: world's down axis' deviation along the equilibrium's two tangent directions (2), the body
#: velocity (3), the height error (world down, m) and the remaining rotors' speeds (rpm).
SPIN_STATE = ("p", "q", "r", "da", "db", "vx", "vy", "vz", "dz")


class SpinRegulator:
    """Full-state LQR about a spinning equilibrium (Mueller & D'Andrea's reduced attitude,
    seed 001 §3.2's "inner loop" on attitude and altitude with yaw left spinning).

    The model is :class:`SpinModel` in body axes, an autonomous system there:
    ``ω̇ = I⁻¹(M − ω × Iω)``, ``ḋ = d × ω`` (the world's down axis seen in the turning body),
    ``v̇ = F/m + g d − ω × v``, ``ż = d · v`` (height, down), and the rotors' first-order lag
    ``ω̇_i = (ω_cmd,i − ω_i)/τ``. It is linearised by central differences at the equilibrium
    and the continuous Riccati equation (Bryson's rule on the deviations below) gives ``K``;
    :meth:`command` returns the rotor speed commands (rpm, every motor, failed ones 0) from the
    state. Horizontal position is not in it (world-frame; an outer loop moves the set point of
    ``d`` for that). ``schedule`` (fractions of the spin rate) adds gains at the quasi-steady
    spin-up points of :func:`spin_up_points`, interpolated on the measured rate (tried for the
    capture after a failure; not used by the companion: it did not help). Pure maths.
    """

    def __init__(self, af: Airframe, sol: SpinSolution, max_rate_rad_s: float = 1.0,
                 max_tilt_rad: float = 0.05, max_vel_m_s: float = 0.5, max_dz_m: float = 0.3,
                 max_rpm: float = 400.0, lag: bool = True, schedule=None):
        import scipy.linalg

        from hexcore.gains import bryson

        if not sol.exists or sol.omega_rpm is None:
            raise AirframeError(f"failure set {sol.failed}: no spinning equilibrium to regulate")
        self.af = af
        self.sol = sol
        self.model = SpinModel(af)
        self.rem_idx = np.array([m - 1 for m in sol.remaining])
        self.d0 = np.asarray(sol.down_B, float)
        _, self.e1, self.e2 = _frame(self.d0[0] / self.d0[2], self.d0[1] / self.d0[2])
        self.w0 = np.asarray(sol.omega_rpm, float)
        self.om0 = np.asarray(sol.omega_B_rad_s, float)
        self.v0 = np.asarray(sol.vel_B_m_s, float)
        self.tau = af.motor.time_constant_s
        self.lag = lag
        k = len(self.rem_idx)
        nx = 9 + (k if lag else 0)
        xs = [max_rate_rad_s] * 3 + [max_tilt_rad] * 2 + [max_vel_m_s] * 3 + [max_dz_m]
        xs += [10.0 * max_rpm] * (nx - 9)
        Q, R = bryson(xs, max_rpm, k)
        # operating points: the equilibrium, and with ``schedule`` (fractions of its spin rate)
        # the quasi-steady spin-up points below it, one gain each, interpolated on the rate
        pts = (spin_up_points(af, sol, tuple(schedule)) if schedule else
               [(float(sol.yaw_rate_rad_s), self.d0, self.om0, self.v0, self.w0)])
        self.points = []
        for r_k, d_k, om_k, v_k, w_k in pts:
            x_k = np.concatenate([om_k, [d_k @ self.e1, d_k @ self.e2], v_k, [0.0],
                                  w_k[self.rem_idx]])
            u_k = w_k[self.rem_idx]
            A, B = self._jacobians(x_k, u_k)
            if not lag:
                A, B = A[:9, :9] + 0.0, A[:9, 9:] + 0.0  # speeds are the inputs
            # hexcore.gains.lqr's Kalman-rank test fails numerically here (the lag's -33/s
            # poles raised to the 11th power); the Riccati solution and its closed loop are
            # the check
            P = scipy.linalg.solve_continuous_are(A, B, Q, R)
            K = np.linalg.solve(R, B.T @ P)
            eig = np.linalg.eigvals(A - B @ K)
            if not np.all(eig.real < 0):
                raise AirframeError(
                    f"failure set {sol.failed}: the spin regulator is not stabilising at "
                    f"{r_k:.2f} rad/s (closed-loop eigenvalue {eig[np.argmax(eig.real)]})")
            self.points.append((r_k, x_k[:nx], u_k, K, A, B, eig))
        _, self.x0, self.u0, self.K, self.A, self.B, self.eigenvalues = self.points[-1]
        self.rates = np.array([p[0] for p in self.points])

    def _f(self, x, u):
        m = self.model
        k = len(self.rem_idx)
        om = x[0:3]
        d = self.d0 + x[3] * self.e1 + x[4] * self.e2
        d = d / np.linalg.norm(d)
        v = x[5:8]
        w = np.zeros(self.af.n_rotors)
        w[self.rem_idx] = x[9:9 + k]
        F, M = m.wrench(w, om, v)
        dom = np.linalg.solve(m.I, M - np.cross(om, m.I @ om))
        dd = np.cross(d, om)
        dv = F / m.m + m.g * d - np.cross(om, v)
        dz = float(d @ v)
        dw = (u - x[9:9 + k]) / self.tau
        return np.concatenate([dom, [dd @ self.e1, dd @ self.e2], dv, [dz], dw])

    def _jacobians(self, x0, u0):
        n, k = len(x0), len(u0)
        A = np.zeros((n, n))
        B = np.zeros((n, k))
        for i in range(n):
            h = 1e-6 * max(1.0, abs(x0[i]))
            e = np.zeros(n)
            e[i] = h
            A[:, i] = (self._f(x0 + e, u0) - self._f(x0 - e, u0)) / (2 * h)
        for j in range(k):
            h = 1e-3 * max(1.0, abs(u0[j]))
            e = np.zeros(k)
            e[j] = h
            B[:, j] = (self._f(x0, u0 + e) - self._f(x0, u0 - e)) / (2 * h)
        return A, B

    def _scheduled(self, r: float):
        """Operating point and gain at the body z rate ``r``, linear between the points."""
        if len(self.points) == 1:
            return self.x0, self.u0, self.K
        f = r / self.rates[-1]  # fraction of the final spin rate (same sign)
        fr = self.rates / self.rates[-1]
        if f >= fr[-1]:
            return self.x0, self.u0, self.K
        # below the spin rate the rate is the schedule's variable, not regulated: the
        # operating points' inputs leave a yaw torque that spins the vehicle up by itself
        if f <= fr[0]:
            p = self.points[0]
            x0, u0, K = p[1].copy(), p[2], p[3]
        else:
            j = int(np.searchsorted(fr, f)) - 1
            t = (f - fr[j]) / (fr[j + 1] - fr[j])
            a, b = self.points[j], self.points[j + 1]
            x0 = (1 - t) * a[1] + t * b[1]
            u0, K = (1 - t) * a[2] + t * b[2], (1 - t) * a[3] + t * b[3]
        x0[2] = r
        return x0, u0, K

    def state(self, omega_B_rad_s, down_B, vel_B_m_s, dz_m, omega_rpm=None) -> np.ndarray:
        """The regulator's state from body rates, the world's down axis and velocity in body
        axes, the height error (down, m: below the set point positive) and the rotor speeds."""
        d = np.asarray(down_B, float)
        x = np.concatenate([omega_B_rad_s, [d @ self.e1, d @ self.e2], vel_B_m_s, [dz_m]])
        if self.lag:
            w = self.w0[self.rem_idx] if omega_rpm is None else np.asarray(omega_rpm)[self.rem_idx]
            x = np.concatenate([x, w])
        return x

    def command(self, x, down_ref_B=None) -> np.ndarray:
        """Rotor speed commands (rpm, every motor; failed 0), saturated to [0, ω_max].
        ``down_ref_B``: a set point of the down axis other than the equilibrium's (an outer
        position loop tilts it), as a deviation along the tangent directions."""
        x = np.asarray(x, float)
        x0, u0, K = self._scheduled(float(x[2]))
        dx = x - x0
        if down_ref_B is not None:
            dx[3] -= float(np.asarray(down_ref_B) @ self.e1)
            dx[4] -= float(np.asarray(down_ref_B) @ self.e2)
        u = u0 - K @ dx
        out = np.zeros(self.af.n_rotors)
        out[self.rem_idx] = np.clip(u, 0.0, self.af.motor.omega_max_rpm)
        return out
