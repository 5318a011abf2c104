"""Control allocation that honours motor limits and says what it could not allocate.

Given the hover effectiveness ``B`` (4×n, rows ``[Mx, My, Mz, T]``, columns ``u = ω²`` in
rpm²), a requested wrench ``v`` and per-motor bounds ``lo ≤ u ≤ hi``, solve the weighted
least-squares allocation problem (Härkegård 2002, "WLS")::

    min_u  ‖W_v (B u − v)‖² + ε ‖u − u_pref‖²    subject to  lo ≤ u ≤ hi

with an exact active-set method for bounded least squares. The row weights encode the
priorities — roll and pitch before thrust before yaw — so when the request is not attainable
the solution gives up yaw first, then thrust, and keeps the attitude moments. The small
``ε`` term picks, among equally good allocations, the one nearest the preferred point (the
trim), which keeps the solution unique and continuous.

Failed or deliberately stopped motors are fixed at ``u = 0`` (their columns are removed).
:class:`AllocationResult` reports the achieved wrench, the unallocated remainder
``v − B u`` and which motors sit on a limit.

The kernel is a plain loop over at most a dozen variables, compiled by numba when present;
``scipy.optimize.lsq_linear`` solves the same problem in the tests as the reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexcore.airframe import Airframe
from hexcore.effectiveness import hover_effectiveness
from hexcore.jit import njit

#: Default priority weights for the rows [Mx, My, Mz, T] of the normalised problem.
DEFAULT_WEIGHTS = (1000.0, 1000.0, 1.0, 100.0)
DEFAULT_EPSILON = 1e-6
#: Priority levels (rows of [Mx, My, Mz, T]) used when a request cannot be met in full.
PRIORITY_LEVELS = ((0, 1), (3,), (2,))


@njit
def lstsq_full_rank(A, b):
    """min ‖A x − b‖ for a small tall A of full column rank: Householder QR, back-substitution.

    A few dozen flops per entry and no LAPACK call: for the ≤ 16×12 problems of allocation this
    is an order of magnitude cheaper than a general least-squares driver (checked against
    numpy.linalg.lstsq in the tests)."""
    m, n = A.shape
    R = A.copy()
    y = b.copy()
    for j in range(n):
        norm = 0.0
        for i in range(j, m):
            norm += R[i, j] * R[i, j]
        norm = np.sqrt(norm)
        if norm == 0.0:
            continue
        alpha = -norm if R[j, j] >= 0.0 else norm
        v0 = R[j, j] - alpha
        vnorm2 = v0 * v0
        for i in range(j + 1, m):
            vnorm2 += R[i, j] * R[i, j]
        if vnorm2 == 0.0:
            continue
        # apply H = I - 2 v v^T / (v^T v), v = (v0, R[j+1:, j]), to the remaining columns and y
        for c in range(j + 1, n):
            d = v0 * R[j, c]
            for i in range(j + 1, m):
                d += R[i, j] * R[i, c]
            f = 2.0 * d / vnorm2
            R[j, c] -= f * v0
            for i in range(j + 1, m):
                R[i, c] -= f * R[i, j]
        d = v0 * y[j]
        for i in range(j + 1, m):
            d += R[i, j] * y[i]
        f = 2.0 * d / vnorm2
        y[j] -= f * v0
        for i in range(j + 1, m):
            y[i] -= f * R[i, j]
        R[j, j] = alpha
    x = np.zeros(n)
    for j in range(n - 1, -1, -1):
        acc = y[j]
        for c in range(j + 1, n):
            acc -= R[j, c] * x[c]
        x[j] = acc / R[j, j] if R[j, j] != 0.0 else 0.0
    return x


@njit
def bvls_active_set(A, b, lo, hi, x0, max_iter):
    """min ‖A x − b‖ subject to lo ≤ x ≤ hi (A with full column rank).

    Returns (x, iterations, converged). Primal active-set method: keep a working set of
    variables fixed at a bound, solve the free ones by least squares, step to the first bound
    that blocks, release the bound whose multiplier has the wrong sign.
    """
    n = A.shape[1]
    x = np.empty(n)
    ws = np.zeros(n, dtype=np.int64)  # 0 free, -1 at lower, +1 at upper
    for i in range(n):
        xi = x0[i]
        if xi <= lo[i]:
            xi = lo[i]
            ws[i] = -1
        elif xi >= hi[i]:
            xi = hi[i]
            ws[i] = 1
        x[i] = xi
        if hi[i] - lo[i] <= 0.0:
            x[i] = lo[i]
            ws[i] = -1
    tol = 1e-12
    for it in range(max_iter):
        nf = 0
        for i in range(n):
            if ws[i] == 0:
                nf += 1
        xopt = x.copy()
        if nf > 0:
            free = np.empty(nf, dtype=np.int64)
            k = 0
            for i in range(n):
                if ws[i] == 0:
                    free[k] = i
                    k += 1
            r = b.copy()
            for i in range(n):
                if ws[i] != 0:
                    for row in range(A.shape[0]):
                        r[row] -= A[row, i] * x[i]
            Af = np.empty((A.shape[0], nf))
            for k in range(nf):
                Af[:, k] = A[:, free[k]]
            sol = lstsq_full_rank(Af, r)
            for k in range(nf):
                xopt[free[k]] = sol[k]
        # step towards xopt, stopping at the first blocking bound
        alpha = 1.0
        block = -1
        block_side = 0
        for i in range(n):
            if ws[i] != 0:
                continue
            p = xopt[i] - x[i]
            if p > tol and xopt[i] > hi[i]:
                a = (hi[i] - x[i]) / p
                if a < alpha:
                    alpha, block, block_side = a, i, 1
            elif p < -tol and xopt[i] < lo[i]:
                a = (lo[i] - x[i]) / p
                if a < alpha:
                    alpha, block, block_side = a, i, -1
        if block >= 0:
            for i in range(n):
                if ws[i] == 0:
                    x[i] = x[i] + alpha * (xopt[i] - x[i])
            x[block] = hi[block] if block_side == 1 else lo[block]
            ws[block] = block_side
            continue
        for i in range(n):
            if ws[i] == 0:
                x[i] = min(max(xopt[i], lo[i]), hi[i])
        # optimality: gradient g = A^T (A x - b); at a lower bound need g >= 0, upper g <= 0
        res = A @ x - b
        g = A.T @ res
        worst = -1
        worst_val = -1e-10
        for i in range(n):
            if ws[i] == -1 and hi[i] - lo[i] > 0.0:
                lam = g[i]
            elif ws[i] == 1:
                lam = -g[i]
            else:
                continue
            if lam < worst_val:
                worst_val = lam
                worst = i
        if worst < 0:
            return x, it + 1, True
        ws[worst] = 0
    return x, max_iter, False


@njit
def prioritised_wls(Bn, As, Ws, level_of_row, n_levels, sqrt_eps, pref, lo, hi, vn, x0,
                    max_iter):
    """The whole allocation in one compiled call: the weighted problem ``As[0]``/``Ws[0]``,
    and when the request is not attainable the cascade ``As[1..]`` that fixes each priority
    level at what it achieved before the next level is solved. Returns (x, iterations, ok)."""
    m = Bn.shape[0]
    k = Bn.shape[1]
    b = np.empty(m + k)
    for i in range(m):
        b[i] = Ws[0, i] * vn[i]
    for j in range(k):
        b[m + j] = sqrt_eps * pref[j]
    x, iters, ok = bvls_active_set(As[0], b, lo, hi, x0, max_iter)
    worst = 0.0
    for i in range(m):
        r = -vn[i]
        for j in range(k):
            r += Bn[i, j] * x[j]
        worst = max(worst, abs(r))
    if worst <= 1e-6:
        return x, iters, ok
    target = vn.copy()
    for lev in range(n_levels):
        for i in range(m):
            b[i] = Ws[lev + 1, i] * target[i]
        x, it_k, ok_k = bvls_active_set(As[lev + 1], b, lo, hi, x, max_iter)
        iters += it_k
        ok = ok and ok_k
        for i in range(m):
            if level_of_row[i] == lev:
                a = 0.0
                for j in range(k):
                    a += Bn[i, j] * x[j]
                target[i] = a
    return x, iters, ok


@dataclass(frozen=True)
class AllocationResult:
    u_rpm2: np.ndarray  # (n,) squared speeds for every motor; failed/stopped motors are 0
    requested: np.ndarray  # (4,) [Mx, My, Mz, T]
    achieved: np.ndarray  # (4,) B @ u
    saturated_low: np.ndarray  # (n,) bool: at the lower bound (running motors only)
    saturated_high: np.ndarray  # (n,) bool
    iterations: int
    converged: bool

    @property
    def omega_rpm(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.u_rpm2, 0.0))

    @property
    def unallocated(self) -> np.ndarray:
        """requested − achieved, rows [Mx, My, Mz, T] (N·m, N)."""
        return self.requested - self.achieved

    @property
    def saturated(self) -> bool:
        return bool(np.any(self.saturated_low) or np.any(self.saturated_high))


class Allocator:
    """Bounded, prioritised allocation for one airframe and one set of unusable motors.

    Parameters
    ----------
    af : Airframe
    failed : motors (1-based) that produce nothing (failed, or stopped on purpose).
    omega_min_rpm, omega_max_rpm : bounds of every running motor; default the airframe's
        idle and top speed. Scalars or per-motor arrays.
    weights : priority weights of the rows [Mx, My, Mz, T] after each row is normalised by its
        largest coefficient; default roll/pitch ≫ thrust ≫ yaw.
    u_pref_rpm2 : preferred allocation (e.g. the trim); default equal hover speed.
    epsilon : weight of the ‖u − u_pref‖² regulariser in the normalised problem.
    """

    def __init__(self, af: Airframe, failed=(), omega_min_rpm=None, omega_max_rpm=None,
                 weights=DEFAULT_WEIGHTS, u_pref_rpm2=None, epsilon: float = DEFAULT_EPSILON,
                 B=None):
        self.airframe = af
        n = af.n_rotors
        self.failed = af.check_motor_numbers(failed, "failed motor")
        self.B = hover_effectiveness(af) if B is None else np.asarray(B, dtype=float)
        if self.B.shape != (4, n):
            raise ValueError(f"B must be 4×{n}, got {self.B.shape}")
        wmin = af.motor.omega_min_rpm if omega_min_rpm is None else omega_min_rpm
        wmax = af.motor.omega_max_rpm if omega_max_rpm is None else omega_max_rpm
        wmin = np.broadcast_to(np.asarray(wmin, dtype=float), (n,)).copy()
        wmax = np.broadcast_to(np.asarray(wmax, dtype=float), (n,)).copy()
        if np.any(wmin < 0) or np.any(wmax <= wmin):
            raise ValueError("need 0 <= omega_min < omega_max for every motor")
        self.running = np.array([m not in self.failed for m in range(1, n + 1)])
        self.lo_rpm2 = np.where(self.running, wmin**2, 0.0)
        self.hi_rpm2 = np.where(self.running, wmax**2, 0.0)
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (4,) or np.any(weights <= 0):
            raise ValueError("weights must be 4 positive numbers for [Mx, My, Mz, T]")
        # normalisation: u in units of u_scale, each wrench row by its largest coefficient
        self._u_scale = float(np.max(wmax) ** 2)
        Bs = self.B * self._u_scale
        rowscale = np.max(np.abs(Bs), axis=1)
        rowscale[rowscale == 0] = 1.0
        self._rowscale = rowscale
        cols = np.flatnonzero(self.running)
        self._cols = cols
        self._Bn = (Bs / rowscale[:, None])[:, cols]  # normalised rows, running motors only
        self._sqrt_eps = float(np.sqrt(epsilon))
        self._lo = self.lo_rpm2[cols] / self._u_scale
        self._hi = self.hi_rpm2[cols] / self._u_scale
        # One weighted problem when the request is attainable; when it is not, a cascade that
        # fixes each priority level at what it achieved before the next level is solved.
        self._A_main, self._w_main = self._stack(weights)
        stacks = [(self._A_main, self._w_main)]
        for k in range(len(PRIORITY_LEVELS)):
            w = np.empty(4)
            for j, level in enumerate(PRIORITY_LEVELS):
                for row in level:
                    w[row] = 1e4 if j < k else (1.0 if j == k else 1e-3)
            stacks.append(self._stack(w))
        self._As = np.ascontiguousarray(np.stack([a for a, _ in stacks]))
        self._Ws = np.ascontiguousarray(np.stack([w for _, w in stacks]))
        self._level_of_row = np.array(
            [next(j for j, lv in enumerate(PRIORITY_LEVELS) if r in lv) for r in range(4)],
            dtype=np.int64)
        if u_pref_rpm2 is None:
            from hexcore.effectiveness import hover_u_rpm2

            u_pref_rpm2 = np.full(n, hover_u_rpm2(af))
        self.set_preferred(u_pref_rpm2)
        self._last = np.clip(self._pref, self._lo, self._hi)

    def _stack(self, w):
        w = np.asarray(w, dtype=float)
        A = np.vstack([w[:, None] * self._Bn, self._sqrt_eps * np.eye(len(self._cols))])
        return A, w

    def set_preferred(self, u_pref_rpm2) -> None:
        u = np.broadcast_to(np.asarray(u_pref_rpm2, dtype=float), (self.airframe.n_rotors,))
        self._pref = u[self._cols] / self._u_scale

    def allocate(self, wrench, warm_start: bool = True) -> AllocationResult:
        """Allocate the wrench [Mx (N·m), My (N·m), Mz (N·m), T (N, up)]."""
        v = np.asarray(wrench, dtype=float)
        if v.shape != (4,) or not np.all(np.isfinite(v)):
            raise ValueError(f"wrench must be 4 finite numbers [Mx, My, Mz, T], got {wrench!r}")
        vn = v / self._rowscale
        x0 = self._last if warm_start else self._pref
        x, iters, ok = prioritised_wls(self._Bn, self._As, self._Ws, self._level_of_row,
                                       len(PRIORITY_LEVELS), self._sqrt_eps, self._pref,
                                       self._lo, self._hi, vn, x0, 60)
        self._last = x
        n = self.airframe.n_rotors
        u = np.zeros(n)
        u[self._cols] = x * self._u_scale
        tol = 1e-9 * self._u_scale
        sat_lo = np.zeros(n, dtype=bool)
        sat_hi = np.zeros(n, dtype=bool)
        sat_lo[self._cols] = u[self._cols] <= self.lo_rpm2[self._cols] + tol
        sat_hi[self._cols] = u[self._cols] >= self.hi_rpm2[self._cols] - tol
        return AllocationResult(u_rpm2=u, requested=v.copy(), achieved=self.B @ u,
                                saturated_low=sat_lo, saturated_high=sat_hi,
                                iterations=int(iters), converged=bool(ok))

    def kernel_args(self) -> tuple:
        """What a compiled caller passes to fuse this allocation into its own kernel (e.g.
        ``companion.control.cascade_kernel.cascade_tick``): ``(Bn, As, Ws, level_of_row,
        n_levels, sqrt_eps, pref, lo, hi, rowscale, cols, u_scale, lo_rpm2, hi_rpm2, last)``,
        the arguments of :func:`prioritised_wls` plus what turns its solution into speeds; the
        caller writes its solution into ``last`` (the next warm start), as :meth:`allocate`
        does."""
        return (self._Bn, self._As, self._Ws, self._level_of_row, len(PRIORITY_LEVELS),
                self._sqrt_eps, self._pref, self._lo, self._hi, self._rowscale, self._cols,
                self._u_scale, self.lo_rpm2, self.hi_rpm2, self._last)

    def reference_solution(self, wrench) -> np.ndarray:
        """The same problem solved by scipy.optimize.lsq_linear (for tests and checks)."""
        from scipy.optimize import lsq_linear

        v = np.asarray(wrench, dtype=float) / self._rowscale
        A, w = self._A_main, self._w_main
        b = np.concatenate([w * v, self._sqrt_eps * self._pref])
        lo, hi = self._lo.copy(), self._hi.copy()
        fixed = hi - lo <= 0
        hi[fixed] = lo[fixed] + 1e-15
        r = lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-14, max_iter=1000)
        u = np.zeros(self.airframe.n_rotors)
        u[self._cols] = r.x * self._u_scale
        return u
