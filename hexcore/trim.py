"""Operating points after complete motor failures, and the classification of failure sets.

Three answers to "where can the vehicle still hover, and with which motor speeds?" for a set of
failed motors (1-based numbers), all at level attitude with zero rates:

1. :func:`theorem3` — seed 000 Theorem 3 exactly: the "add-on to underdetermined system
   equations" method. The remaining motors' ``u = ω²`` solve the hover equations
   ``Z(0) S_rot u = 0`` (no angular acceleration) and ``kF Σu / m = g`` (eq. 3.13–3.15),
   stacked with the add-on rows ``Q u = 0``: stop the motor opposite each failed one, and make
   the next two running motors after it spin equally. Rows that add no rank are dropped (the
   paper's "remove arbitrary rows to obtain square matrices"), so the system solved is square
   and nonsingular. No motor limits: this is the paper's ideal setting.
2. :func:`yaw_held_hover` — every solution of ``[Mx, My, Mz, T] = [0, 0, 0, m g]`` with every
   remaining motor inside the analysis range ``[ω_lo, ω_hi]``.
3. :func:`yaw_relaxed_hover` — the same with the yaw moment left free (roll, pitch, thrust
   held): the vehicle turns, seed 000's Type II.

For 2 and 3 the **margin** is the largest ``t`` (rpm) such that some hover solution keeps every
remaining motor in ``[ω_lo + t, ω_hi − t]``. In ``u = ω²`` the constraint is the box
``[(ω_lo + t)², (ω_hi − t)²]``, which shrinks monotonically with t, so the margin is found by
bisection on t with a linear-programming feasibility check (``scipy.optimize.linprog``, HiGHS).
Margins below ``margin_tol_rpm`` (default 10 rpm, :data:`MARGIN_TOL_RPM`) are numerically zero:
an LP feasibility tolerance of ~1e-9 on u/ω_hi² corresponds to a few rpm near 0 rpm.

:func:`classify` names the best robust hover:
``full`` (yaw held, rank 4, margin > 0) › ``yaw-relaxed`` (roll/pitch/thrust held, rank 3,
margin > 0) › ``spin`` (only with ``spin=True``: a spinning hover with margin, :mod:`hexcore.spin`)
› ``boundary`` (a hover exists only with some motor on a limit) › ``uncontrollable``
(no hover in the range). :func:`analyze_failures` runs all of it over every set of 1…k failed
motors.

Pure maths: no I/O. User-fixable problems raise :class:`hexcore.errors.ConfigError` or
:class:`hexcore.errors.AirframeError`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from hexcore.airframe import Airframe
from hexcore.effectiveness import hover_effectiveness, hover_u_rpm2
from hexcore.errors import AirframeError, ConfigError
from hexcore.linearize import euler_accel_matrix

__all__ = [
    "MARGIN_TOL_RPM",
    "CLASSES",
    "Theorem3Solution",
    "HoverSolution",
    "FailureCase",
    "analysis_range",
    "failure_sets",
    "theorem3",
    "theorem3_addon_rows",
    "hover_margin",
    "yaw_held_hover",
    "yaw_relaxed_hover",
    "classify",
    "analyze_failure",
    "analyze_failures",
]

#: Margins below this (rpm) count as zero (see the module docstring).
MARGIN_TOL_RPM = 10.0
#: Classes from best to worst.
CLASSES = ("full", "yaw-relaxed", "spin", "boundary", "uncontrollable")
#: Rows of the hover effectiveness [Mx, My, Mz, T].
ROWS_YAW_HELD = (0, 1, 2, 3)
ROWS_YAW_RELAXED = (0, 1, 3)
_BISECT_TOL_RPM = 0.05


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Theorem3Solution:
    """Seed 000 Theorem 3 for one failure set (ideal actuators, no limits).

    ``omega_rpm``/``u_rpm2`` hold every motor (failed ones 0) or are ``None`` when the method
    gives no real solution; ``reason`` says why. ``addon_rows`` is the add-on matrix Q actually
    kept (rows over all n motors), ``dropped_rows`` the candidate rows removed because they were
    already implied (the paper's row removal).
    """

    failed: tuple[int, ...]
    omega_rpm: np.ndarray | None
    u_rpm2: np.ndarray | None
    stopped: tuple[int, ...]
    addon_rows: np.ndarray
    dropped_rows: np.ndarray
    within_limits: bool  # every speed <= the airframe's omega_max
    reason: str

    @property
    def exists(self) -> bool:
        return self.omega_rpm is not None


@dataclass(frozen=True)
class HoverSolution:
    """A hover search over the analysis range, holding the wrench rows ``held``.

    ``margin_rpm`` is 0.0 when the best margin is below the tolerance and ``None`` when no
    hover exists; ``margin_raw_rpm`` is the bisection result before the tolerance. ``omega_rpm``
    and ``u_rpm2`` (every motor, failed ones 0) are the max-margin solution. ``yaw_torque_Nm`` is
    the yaw moment that solution leaves (0 when yaw is held); ``min_yaw_torque_Nm`` the smallest
    |yaw moment| of any hover solution in the range (for the yaw-relaxed search).

    When the margin is zero, ``pinned`` lists the motors every solution puts on a limit and
    ``free_margin_rpm`` is the margin the other motors keep with those pinned; the reported
    solution is the one that maximises it (otherwise ``free_margin_rpm == margin_rpm``).
    """

    held: tuple[str, ...]
    feasible: bool
    rank: int
    margin_rpm: float | None
    margin_raw_rpm: float | None
    omega_rpm: np.ndarray | None
    u_rpm2: np.ndarray | None
    yaw_torque_Nm: float | None
    min_yaw_torque_Nm: float | None
    pinned: tuple[int, ...] = ()
    free_margin_rpm: float | None = None


@dataclass(frozen=True)
class FailureCase:
    failed: tuple[int, ...]
    remaining: tuple[int, ...]
    classification: str
    theorem3: Theorem3Solution
    yaw_held: HoverSolution
    yaw_relaxed: HoverSolution
    #: the spinning hover (:mod:`hexcore.spin`), searched when asked (``spin=True``) for sets
    #: with no robust level hover; a feasible one makes the class ``spin``
    spin: object | None = None


# --------------------------------------------------------------------------- helpers
def analysis_range(af: Airframe, omega_min_rpm: float | None = None,
                   omega_max_rpm: float | None = None) -> tuple[float, float]:
    """The speed range searched: default ``[0, ω_max]`` (an ESC can stop a motor).

    ``omega_min_rpm``/``omega_max_rpm`` may only narrow it (e.g. to the airframe's idle).
    """
    top = af.motor.omega_max_rpm
    lo = 0.0 if omega_min_rpm is None else float(omega_min_rpm)
    hi = top if omega_max_rpm is None else float(omega_max_rpm)
    if not np.isfinite(lo) or not np.isfinite(hi):
        raise ConfigError(f"speed range must be finite (got [{lo}, {hi}] rpm)")
    if lo < 0:
        raise ConfigError(f"--omega-min must be >= 0 rpm (got {lo:g})")
    if hi > top:
        raise ConfigError(
            f"--omega-max {hi:g} rpm exceeds the airframe's omega_max_rpm {top:g} "
            f"(edit the airframe file for other motors)")
    if hi <= lo:
        raise ConfigError(f"speed range is empty: omega-min {lo:g} >= omega-max {hi:g} rpm")
    return lo, hi


def failure_sets(n: int, max_failed: int = 2) -> list[tuple[int, ...]]:
    """Every set of 1…max_failed failed motors (1-based), singles first then pairs."""
    if max_failed < 1 or max_failed >= n:
        raise ConfigError(f"max_failed must be in 1..{n - 1} (got {max_failed})")
    out: list[tuple[int, ...]] = []
    for k in range(1, max_failed + 1):
        out.extend(itertools.combinations(range(1, n + 1), k))
    return out


def _remaining(af: Airframe, failed) -> tuple[tuple[int, ...], tuple[int, ...]]:
    failed = af.check_motor_numbers(failed, "failed motor")
    if len(failed) >= af.n_rotors:
        raise AirframeError(f"all {af.n_rotors} motors of {af.name!r} failed: nothing to analyse")
    remaining = tuple(m for m in range(1, af.n_rotors + 1) if m not in failed)
    return failed, remaining


def _rank(M: np.ndarray, rtol: float = 1e-9) -> int:
    if M.size == 0:
        return 0
    rn = np.max(np.abs(M), axis=1, keepdims=True)
    rn[rn == 0] = 1.0
    s = np.linalg.svd(M / rn, compute_uv=False)
    return int(np.sum(s > rtol * max(s[0], 1e-300))) if s.size else 0


# --------------------------------------------------------------------------- Theorem 3
def theorem3_addon_rows(af: Airframe, failed) -> list[np.ndarray]:
    """The add-on rows Q (over all n motors, each meaning ``q·u = 0``), in the order tried.

    The reconstruction of seed 000's Q (eq. 4.1): for each failed motor i, stop the opposite
    motor (``u_opp = 0``, unless it failed too); then, for each failed i, make the next two
    running motors clockwise after it spin equally. For motor 1 failed:
    ``Q = [[0, 0, 0, 1, 0, 0], [0, 1, -1, 0, 0, 0]]``.
    """
    failed, remaining = _remaining(af, failed)
    n = af.n_rotors
    rows: list[np.ndarray] = []
    stops: list[int] = []
    for i in failed:
        opp = (i - 1 + n // 2) % n + 1
        if n % 2 == 0 and opp not in failed and opp not in stops:
            stops.append(opp)
            r = np.zeros(n)
            r[opp - 1] = 1.0
            rows.append(r)
    running = [m for m in remaining if m not in stops]
    for i in failed:
        after = [((i - 1 + k) % n) + 1 for k in range(1, n)]
        nxt = [m for m in after if m in running]
        if len(nxt) >= 2:
            r = np.zeros(n)
            r[nxt[0] - 1], r[nxt[1] - 1] = 1.0, -1.0
            rows.append(r)
    return rows


def theorem3(af: Airframe, failed) -> Theorem3Solution:
    """Seed 000 Theorem 3: the level-hover speeds of the remaining motors, ideal actuators.

    Solves ``A″ u = b`` with ``A″ = [Z(0) S_rot; kF/m row; Q]`` restricted to the remaining
    motors and ``b = (0, 0, 0, g, 0…)`` (eqs. 3.12–3.15 with c = 0, χ = 0). The add-on rows of
    :func:`theorem3_addon_rows` are stacked in order; a row that adds no rank (already implied
    by the others) or would make the system inconsistent is removed — the paper's "remove
    arbitrary rows to obtain square matrices" — so the system kept is square and nonsingular.
    If these rows leave freedom (airframes with more than six rotors), the last add-on
    rows are an orthonormal basis of the remaining null space, which picks the solution of
    least ‖u‖ — basis-independent, so symmetric failures get symmetric answers. The solution
    is the unique one; motors it leaves at 0 are ``stopped``.
    """
    failed, remaining = _remaining(af, failed)
    n = af.n_rotors
    cols = [m - 1 for m in remaining]
    B4 = hover_effectiveness(af)
    Z0 = euler_accel_matrix(af, (0.0, 0.0, 0.0))
    P = np.vstack([Z0 @ B4[0:3], B4[3:4] / af.mass_kg])  # (ψ̈, θ̈, φ̈, thrust accel) per u
    b = np.array([0.0, 0.0, 0.0, af.gravity_m_s2])
    # normalise u by the hover value and every row by its largest entry
    uh = hover_u_rpm2(af)
    Pn = P[:, cols] * uh
    scale = np.max(np.abs(Pn), axis=1)
    scale[scale == 0] = 1.0
    Pn = Pn / scale[:, None]
    bn = b / scale

    def solve(M, rhs):
        x, *_ = np.linalg.lstsq(M, rhs, rcond=None)
        return x, float(np.max(np.abs(M @ x - rhs)))

    def none(reason, kept=(), dropped=()):
        return Theorem3Solution(
            failed=failed, omega_rpm=None, u_rpm2=None, stopped=(),
            addon_rows=np.array(kept).reshape(-1, n), dropped_rows=np.array(dropped).reshape(-1, n),
            within_limits=False, reason=reason)

    m = len(remaining)
    if solve(Pn, bn)[1] > 1e-9:
        return none(f"no level hover holds roll, pitch and yaw with motors "
                    f"{', '.join(map(str, remaining))}: the hover equations (rank {_rank(Pn)}) "
                    f"are inconsistent")
    M, rhs = Pn, bn
    kept: list[np.ndarray] = []
    dropped: list[np.ndarray] = []
    for q in theorem3_addon_rows(af, failed):
        qr = q[cols]
        M2 = np.vstack([M, qr])
        rhs2 = np.append(rhs, 0.0)
        if _rank(M2) > _rank(M) and solve(M2, rhs2)[1] < 1e-9:
            M, rhs = M2, rhs2
            kept.append(q)
        else:
            dropped.append(q)
    r = _rank(M)
    if r < m:  # close the remaining freedom with the null space: least-norm solution
        _, sv, Vt = np.linalg.svd(M)
        for v in Vt[r:]:
            q = np.zeros(n)
            q[cols] = v
            kept.append(q)
            M = np.vstack([M, v])
            rhs = np.append(rhs, 0.0)
    if _rank(M) < m:
        return none(f"the add-on rows leave the system underdetermined (rank {_rank(M)} < {m})",
                    kept, dropped)
    x, _ = solve(M, rhs)
    u_rem = x * uh
    tiny = 1e-8 * uh  # round-off level of the solve (rpm^2), ~0.4 rpm
    if np.any(u_rem < -tiny):
        bad = [remaining[i] for i in np.flatnonzero(u_rem < -tiny)]
        return none(f"the unique solution needs omega^2 < 0 on motor(s) "
                    f"{', '.join(map(str, bad))}", kept, dropped)
    u = np.zeros(n)
    u[cols] = np.where(u_rem < tiny, 0.0, u_rem)
    omega = np.sqrt(u)
    stopped = tuple(mm for mm in remaining if u[mm - 1] == 0.0)
    over = [mm for mm in remaining if omega[mm - 1] > af.motor.omega_max_rpm * (1 + 1e-12)]
    reason = "unique solution" if not over else (
        f"unique solution, but motor(s) {', '.join(map(str, over))} exceed omega_max "
        f"{af.motor.omega_max_rpm:g} rpm")
    return Theorem3Solution(failed=failed, omega_rpm=omega, u_rpm2=u, stopped=stopped,
                            addon_rows=np.array(kept).reshape(-1, n),
                            dropped_rows=np.array(dropped).reshape(-1, n),
                            within_limits=not over, reason=reason)


# --------------------------------------------------------------------------- margins
def _lp(c, A_eq, b_eq, lo, hi, A_ub=None, b_ub=None):
    return linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq,
                   bounds=list(zip(lo, hi, strict=True)), method="highs")


def hover_margin(af: Airframe, failed, rows=ROWS_YAW_HELD, omega_min_rpm: float | None = None,
                 omega_max_rpm: float | None = None,
                 margin_tol_rpm: float = MARGIN_TOL_RPM) -> HoverSolution:
    """Hover holding the given rows of ``[Mx, My, Mz, T] = [0, 0, 0, m g]`` within the range.

    ``rows`` is a subset of (0, 1, 2, 3); yaw (2) left out means the yaw moment is free.
    Returns feasibility, the rank of the held rows over the remaining motors, the margin
    (rpm, see the module docstring) and the max-margin solution. Among max-margin solutions the
    one with the smallest |yaw moment| is reported.
    """
    failed, remaining = _remaining(af, failed)
    lo_w, hi_w = analysis_range(af, omega_min_rpm, omega_max_rpm)
    if margin_tol_rpm < 0:
        raise ConfigError(f"margin tolerance must be >= 0 rpm (got {margin_tol_rpm})")
    rows = tuple(rows)
    names = tuple(("Mx", "My", "Mz", "T")[r] for r in rows)
    n = af.n_rotors
    cols = [m - 1 for m in remaining]
    m = len(cols)
    B4 = hover_effectiveness(af)
    target = np.array([0.0, 0.0, 0.0, af.weight_N])
    us = hi_w**2  # u in units of the top speed squared
    Bn = B4[:, cols] * us
    scale = np.max(np.abs(Bn), axis=1)
    scale[scale == 0] = 1.0
    Bn = Bn / scale[:, None]
    tn = target / scale
    A_eq = Bn[list(rows)]
    b_eq = tn[list(rows)]
    rank = _rank(A_eq)
    yaw = Bn[2]

    pinned_lo = np.zeros(m, dtype=bool)  # motors every solution puts on a limit
    pinned_hi = np.zeros(m, dtype=bool)

    def bounds(t):
        lo = np.full(m, ((lo_w + t) / hi_w) ** 2)
        hi = np.full(m, ((hi_w - t) / hi_w) ** 2)
        lo[pinned_lo] = hi[pinned_lo] = (lo_w / hi_w) ** 2
        lo[pinned_hi] = hi[pinned_hi] = 1.0
        return lo, hi

    def feasible(t):
        return _lp(np.zeros(m), A_eq, b_eq, *bounds(t)).status == 0

    def min_abs_yaw(t):
        # min s  subject to  -s <= yaw·x <= s, rows held, x in the box
        lo, hi = bounds(t)
        c = np.zeros(m + 1)
        c[-1] = 1.0
        A_ub = np.vstack([np.append(yaw, -1.0), np.append(-yaw, -1.0)])
        Aeq = np.hstack([A_eq, np.zeros((A_eq.shape[0], 1))])
        return _lp(c, Aeq, b_eq, np.append(lo, 0.0), np.append(hi, np.inf), A_ub, np.zeros(2))

    def bisect():
        t_lo, t_hi = 0.0, 0.5 * (hi_w - lo_w)
        if feasible(t_hi):
            return t_hi
        while t_hi - t_lo > _BISECT_TOL_RPM:
            mid = 0.5 * (t_lo + t_hi)
            if feasible(mid):
                t_lo = mid
            else:
                t_hi = mid
        return t_lo

    if not feasible(0.0):
        return HoverSolution(held=names, feasible=False, rank=rank, margin_rpm=None,
                             margin_raw_rpm=None, omega_rpm=None, u_rpm2=None,
                             yaw_torque_Nm=None, min_yaw_torque_Nm=None, pinned=(),
                             free_margin_rpm=None)
    t_raw = bisect()
    margin = t_raw if t_raw >= margin_tol_rpm else 0.0
    free_margin = margin
    if margin == 0.0:
        # Zero margin: find the motors that every hover solution puts on a limit (their range
        # over the solution set is within the tolerance of a bound), pin them there and
        # maximise the margin of the others. This picks the meaningful boundary solution
        # (for motor 1 failed: motor 4 at 0 and the others at seed 000's 5233.8 rpm).
        lo0, hi0 = bounds(0.0)
        tol_u_lo = ((lo_w + margin_tol_rpm) / hi_w) ** 2
        tol_u_hi = ((hi_w - margin_tol_rpm) / hi_w) ** 2
        for j in range(m):
            e = np.zeros(m)
            e[j] = 1.0
            rmax = _lp(-e, A_eq, b_eq, lo0, hi0)
            rmin = _lp(e, A_eq, b_eq, lo0, hi0)
            if rmax.status == 0 and -rmax.fun <= tol_u_lo:
                pinned_lo[j] = True
            elif rmin.status == 0 and rmin.fun >= tol_u_hi:
                pinned_hi[j] = True
        if (pinned_lo.any() or pinned_hi.any()) and feasible(0.0):
            free_margin = bisect()
        else:  # pragma: no cover - a zero margin always has a motor pinned within tolerance
            pinned_lo[:] = pinned_hi[:] = False
            free_margin = 0.0
    # The reported solution sits at the (free) margin. Near the edge of feasibility the LP with
    # the extra |yaw| variable can disagree with the plain check by its tolerance; back off a
    # little until it solves.
    sol = None
    for t_sol in (free_margin, 0.999 * free_margin, 0.99 * free_margin, 0.0):
        sol = min_abs_yaw(t_sol) if 2 not in rows else _lp(np.zeros(m), A_eq, b_eq,
                                                             *bounds(t_sol))
        if sol.status == 0:
            break
    if sol is None or sol.status != 0:  # pragma: no cover - t = 0 was feasible a moment ago
        raise RuntimeError(f"hover LP failed at a feasible margin: {sol.message}")
    u = np.zeros(n)
    u[cols] = np.clip(sol.x[:m], *bounds(t_sol)) * us
    mz = float(B4[2] @ u)
    min_yaw = None
    if 2 not in rows:
        pinned_lo[:] = pinned_hi[:] = False
        r0 = min_abs_yaw(0.0)
        min_yaw = float(r0.x[-1] * scale[2]) if r0.status == 0 else None
    pinned = tuple(remaining[j] for j in range(m) if pinned_lo[j] or pinned_hi[j])
    return HoverSolution(held=names, feasible=True, rank=rank, margin_rpm=float(margin),
                         margin_raw_rpm=float(t_raw), omega_rpm=np.sqrt(u), u_rpm2=u,
                         yaw_torque_Nm=0.0 if 2 in rows else mz,
                         min_yaw_torque_Nm=0.0 if 2 in rows else min_yaw, pinned=pinned,
                         free_margin_rpm=float(free_margin))


def yaw_held_hover(af: Airframe, failed, omega_min_rpm=None, omega_max_rpm=None,
                   margin_tol_rpm: float = MARGIN_TOL_RPM) -> HoverSolution:
    """Hover holding roll, pitch, yaw moments at zero and thrust at m g (see :func:`hover_margin`)."""
    return hover_margin(af, failed, ROWS_YAW_HELD, omega_min_rpm, omega_max_rpm, margin_tol_rpm)


def yaw_relaxed_hover(af: Airframe, failed, omega_min_rpm=None, omega_max_rpm=None,
                      margin_tol_rpm: float = MARGIN_TOL_RPM) -> HoverSolution:
    """Hover holding roll and pitch moments at zero and thrust at m g; yaw left free."""
    return hover_margin(af, failed, ROWS_YAW_RELAXED, omega_min_rpm, omega_max_rpm,
                        margin_tol_rpm)


# --------------------------------------------------------------------------- classification
def classify(yaw_held: HoverSolution, yaw_relaxed: HoverSolution) -> str:
    """The best robust hover a failure set has (margins already have the tolerance applied).

    ``full``: yaw held with margin > 0 and rank 4. ``yaw-relaxed``: roll, pitch and thrust held
    with margin > 0 and rank 3. ``boundary``: some hover exists but only with a motor on a
    limit. ``uncontrollable``: no hover in the range.
    """
    if yaw_held.feasible and yaw_held.rank == 4 and (yaw_held.margin_rpm or 0.0) > 0:
        return "full"
    if yaw_relaxed.feasible and yaw_relaxed.rank == 3 and (yaw_relaxed.margin_rpm or 0.0) > 0:
        return "yaw-relaxed"
    if yaw_held.feasible or yaw_relaxed.feasible:
        return "boundary"
    return "uncontrollable"


def analyze_failure(af: Airframe, failed, omega_min_rpm=None, omega_max_rpm=None,
                    margin_tol_rpm: float = MARGIN_TOL_RPM, spin: bool = False) -> FailureCase:
    """Theorem 3, the yaw-held and yaw-relaxed hovers and the class of one failure set.

    ``spin``: for a set that is ``boundary`` or ``uncontrollable`` level, also search the
    spinning hover (:func:`hexcore.spin.spin_equilibrium`, ~1 s a set); one with margin makes
    the class ``spin`` (between ``yaw-relaxed`` and ``boundary``)."""
    failed, remaining = _remaining(af, failed)
    yh = yaw_held_hover(af, failed, omega_min_rpm, omega_max_rpm, margin_tol_rpm)
    yr = yaw_relaxed_hover(af, failed, omega_min_rpm, omega_max_rpm, margin_tol_rpm)
    cls = classify(yh, yr)
    sp = None
    if spin and cls in ("boundary", "uncontrollable"):
        from hexcore.spin import spin_equilibrium

        sp = spin_equilibrium(af, failed, omega_min_rpm, omega_max_rpm,
                              margin_tol_rpm=margin_tol_rpm)
        if sp.feasible:
            cls = "spin"
    return FailureCase(failed=failed, remaining=remaining, classification=cls,
                       theorem3=theorem3(af, failed), yaw_held=yh, yaw_relaxed=yr, spin=sp)


def analyze_failures(af: Airframe, omega_min_rpm: float | None = None,
                     omega_max_rpm: float | None = None, max_failed: int = 2,
                     margin_tol_rpm: float = MARGIN_TOL_RPM,
                     spin: bool = False) -> list[FailureCase]:
    """:func:`analyze_failure` for every set of 1…max_failed failed motors (21 for a hexarotor)."""
    analysis_range(af, omega_min_rpm, omega_max_rpm)  # validate once, before any work
    return [analyze_failure(af, f, omega_min_rpm, omega_max_rpm, margin_tol_rpm, spin)
            for f in failure_sets(af.n_rotors, max_failed)]
