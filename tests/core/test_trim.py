"""Operating points and classification: Theorem 3, yaw-held and yaw-relaxed hovers, margins.

Reference values are derived by hand in the comments (seed 000 Table 4 numbers) or computed by
an independent formulation (nonlinear programme in ω with SLSQP, not the LP bisection).
"""

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from hexcore.effectiveness import hover_effectiveness
from hexcore.errors import AirframeError, ConfigError
from hexcore.trim import (
    MARGIN_TOL_RPM,
    ROWS_YAW_HELD,
    ROWS_YAW_RELAXED,
    HoverSolution,
    analysis_range,
    analyze_failure,
    analyze_failures,
    classify,
    failure_sets,
    hover_margin,
    theorem3,
    yaw_held_hover,
    yaw_relaxed_hover,
)

M, G, KF, KM = 2.0, 9.80665, 1.79e-7, 4.38e-9
U4 = M * G / (4 * KF)  # four motors share the weight: seed 000 Fig. 8
W4 = math.sqrt(U4)  # 5233.8205 rpm
W2 = math.sqrt(M * G / (2 * KF))  # two motors carry it all: 7401.74 rpm
BISECT = 0.05  # rpm, the bisection step of hexcore.trim


def single_failure_yaw_relaxed_margin(omega_max):
    """Hand-derived yaw-relaxed margin for one failed motor, range [0, omega_max].

    Motor 1 failed; mirror symmetry about the x axis (2↔6, 3↔5) lets the optimum be taken
    with u2 = u6 = a, u3 = u5 = b, u4 = c. Roll holds by symmetry, pitch gives c = a - b and
    thrust 2a + 2b + c = 4 U4, so b = 4 U4 - 3a and c = 4a - 4 U4. The binding limits are motor 4
    from below and motors 2, 6 from above: sqrt(c) = W - sqrt(a) = t. With x = sqrt(a):
    2 sqrt(x² - U4) = W - x  →  3x² + 2Wx - (W² + 4 U4) = 0  →  x = (-W + sqrt(4W² + 12 U4)) / 3.
    """
    x = (-omega_max + math.sqrt(4 * omega_max**2 + 12 * U4)) / 3
    b = 4 * U4 - 3 * x**2
    assert math.sqrt(b) > omega_max - x  # motors 3, 5 are not binding
    return omega_max - x


def slsqp_margin(af, failed, rows, lo, hi, starts=10, seed=0):
    """Independent reference: max t over (ω, t) s.t. B(ω²) = target, lo + t <= ω <= hi - t."""
    B = hover_effectiveness(af)
    rem = [m for m in range(1, af.n_rotors + 1) if m not in failed]
    A = B[list(rows)][:, [m - 1 for m in rem]]
    target = np.array([0.0, 0.0, 0.0, af.weight_N])[list(rows)]
    sc = np.abs(A).max(axis=1)
    eq = {"type": "eq", "fun": lambda z: (A @ (z[:-1] ** 2) - target) / sc}
    ineq = {"type": "ineq",
            "fun": lambda z: np.concatenate([z[:-1] - lo - z[-1], hi - z[:-1] - z[-1]]) / 1e3}
    rng = np.random.default_rng(seed)
    best = -np.inf
    for _ in range(starts):
        z0 = np.append(rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo), len(rem)), 0.0)
        r = minimize(lambda z: -z[-1] / 1e3, z0, constraints=[eq, ineq], method="SLSQP",
                     options={"maxiter": 500, "ftol": 1e-12})
        if np.max(np.abs(eq["fun"](r.x))) < 1e-6 and np.min(ineq["fun"](r.x)) > -1e-6:
            best = max(best, r.x[-1])
    return best


# --------------------------------------------------------------------------- Theorem 3
def test_theorem3_motor1_failed_reproduces_fig8(hexa):
    t3 = theorem3(hexa, [1])
    assert t3.exists and t3.within_limits
    assert t3.stopped == (4,)
    assert W4 == pytest.approx(5233.8205, abs=5e-5)
    assert t3.omega_rpm[[1, 2, 4, 5]] == pytest.approx([5233.8205] * 4, abs=5e-4)
    assert t3.omega_rpm[0] == 0.0 and t3.omega_rpm[3] == 0.0
    # it is a hover: zero moments, thrust = weight
    w = hover_effectiveness(hexa) @ t3.u_rpm2
    assert np.allclose(w[:3], 0, atol=1e-9) and w[3] == pytest.approx(M * G, rel=1e-12)
    # reconstructed Q of eq. 4.1: stop motor 4 (implied by the hover equations, so removed) and
    # u2 = u3 (kept: it makes the square system nonsingular)
    assert t3.addon_rows.tolist() == [[0, 1, -1, 0, 0, 0]]
    assert t3.dropped_rows.tolist() == [[0, 0, 0, 1, 0, 0]]


def test_theorem3_every_single_failure_is_a_rotation_of_fig8(hexa):
    for i in range(1, 7):
        t3 = theorem3(hexa, [i])
        opp = (i + 2) % 6 + 1
        assert t3.stopped == (opp,)
        running = [m for m in range(1, 7) if m not in (i, opp)]
        assert t3.omega_rpm[[m - 1 for m in running]] == pytest.approx([W4] * 4, abs=1e-3)


def test_theorem3_pairs(hexa):
    # adjacent pair 1,2: hover equations alone force u4 = u5 = 0 and u3 = u6 = mg/(2kF)
    t3 = theorem3(hexa, [1, 2])
    assert t3.stopped == (4, 5)
    assert t3.omega_rpm[[2, 5]] == pytest.approx([W2, W2], abs=1e-3)
    assert not t3.within_limits and "exceed omega_max" in t3.reason
    # opposite pair 1,4: the four others share the weight equally, nothing stopped
    t3 = theorem3(hexa, [1, 4])
    assert t3.stopped == ()
    assert t3.omega_rpm[[1, 2, 4, 5]] == pytest.approx([W4] * 4, abs=1e-3)


def test_theorem3_quadrotor_has_no_solution():
    from hexcore.airframe import load_airframe

    t3 = theorem3(load_airframe("quad-seed000"), [1])
    assert not t3.exists and "inconsistent" in t3.reason


# --------------------------------------------------------------------------- hovers
def test_seed000_type_I_is_yaw_held_with_zero_margin(hexa):
    yh = yaw_held_hover(hexa, [1])
    assert yh.feasible and yh.rank == 4
    assert yh.margin_rpm == 0.0  # motor 4 must be exactly stopped
    assert yh.margin_raw_rpm < MARGIN_TOL_RPM
    assert yh.pinned == (4,)
    # with motor 4 pinned the others keep omega_max - 5233.82 rpm and sit at Theorem 3's speeds
    assert yh.free_margin_rpm == pytest.approx(7000 - W4, abs=BISECT + 1e-6)
    assert yh.omega_rpm[[1, 2, 4, 5]] == pytest.approx([W4] * 4, abs=0.1)
    assert yh.omega_rpm[3] == 0.0


def test_yaw_held_needs_a_stopped_motor_when_idle_is_enforced(hexa):
    # roll = pitch = yaw = 0 with motor 1 failed forces u4 = 0: impossible at idle >= 1000 rpm
    assert not yaw_held_hover(hexa, [1], omega_min_rpm=1000.0).feasible
    yr = yaw_relaxed_hover(hexa, [1], omega_min_rpm=1000.0)
    assert yr.feasible and yr.rank == 3 and yr.margin_rpm > 0
    # least yaw torque left: motor 4 at idle, i.e. 3 kM idle² (pitch and yaw rows give 3 u4)
    assert yr.min_yaw_torque_Nm == pytest.approx(3 * KM * 1000.0**2, rel=1e-6)
    # with the motor allowed to stop, the yaw torque can be cancelled
    assert yaw_relaxed_hover(hexa, [1]).min_yaw_torque_Nm == pytest.approx(0.0, abs=1e-9)


def test_yaw_relaxed_margin_matches_hand_derivation(hexa):
    yr = yaw_relaxed_hover(hexa, [1])
    ref = single_failure_yaw_relaxed_margin(7000.0)
    assert ref == pytest.approx(1697.784, abs=1e-3)
    assert yr.margin_rpm == pytest.approx(ref, abs=BISECT)
    assert yr.margin_rpm <= ref + 1e-9  # the bisection reports a feasible lower bound
    # the reported solution keeps every running motor inside [t, omega_max - t] and is a hover
    w = yr.omega_rpm[1:]
    assert np.all(w >= yr.margin_rpm - 1e-6) and np.all(w <= 7000 - yr.margin_rpm + 1e-6)
    wr = hover_effectiveness(hexa) @ yr.u_rpm2
    assert np.allclose(wr[:2], 0, atol=1e-9) and wr[3] == pytest.approx(M * G, rel=1e-9)
    assert wr[2] == pytest.approx(yr.yaw_torque_Nm, rel=1e-9)


@pytest.mark.parametrize("failed", [(1, 3), (2, 6)])
def test_yaw_relaxed_margin_matches_independent_nlp(hexa, failed):
    ref = slsqp_margin(hexa, failed, ROWS_YAW_RELAXED, 0.0, 7000.0)
    got = hover_margin(hexa, failed, ROWS_YAW_RELAXED)
    assert got.margin_rpm == pytest.approx(ref, abs=BISECT + 0.01)


def test_opposite_pair_failure(hexa):
    # 1 and 4 failed: pitch and yaw columns of 2, 3, 5, 6 are proportional → rank 3 even with yaw
    # held; all four at 5233.82 rpm, margin omega_max - 5233.82
    yh = yaw_held_hover(hexa, [1, 4])
    assert yh.rank == 3
    assert yh.margin_rpm == pytest.approx(7000 - W4, abs=BISECT)
    assert analyze_failure(hexa, [1, 4]).classification == "yaw-relaxed"


# --------------------------------------------------------------------------- margins move
def test_margins_follow_omega_max(hexa, hexa_omega_max):
    """Margins are derived: a different top speed (airframe file or --omega-max) moves them."""
    for w_max in (6500.0, 8000.0):
        af, _ = hexa_omega_max(w_max)
        yr = yaw_relaxed_hover(af, [1])
        assert yr.margin_rpm == pytest.approx(single_failure_yaw_relaxed_margin(w_max), abs=BISECT)
        assert yaw_held_hover(af, [1]).free_margin_rpm == pytest.approx(w_max - W4, abs=BISECT)
    # narrowing the range of the seed airframe gives the same numbers as the smaller motor
    narrowed = yaw_relaxed_hover(hexa, [1], omega_max_rpm=6500.0)
    assert narrowed.margin_rpm == pytest.approx(single_failure_yaw_relaxed_margin(6500.0),
                                                abs=BISECT)
    # raising omega_min narrows the margin too, and the range is reported
    lo = yaw_relaxed_hover(hexa, [1], omega_min_rpm=1000.0)
    assert lo.margin_rpm < yaw_relaxed_hover(hexa, [1]).margin_rpm


def test_classes_follow_omega_max(hexa, hexa_omega_max):
    # adjacent pair: needs 7401.74 rpm on two motors and the other two stopped
    assert analyze_failure(hexa, [1, 2]).classification == "uncontrollable"
    af, _ = hexa_omega_max(7500.0)
    case = analyze_failure(af, [1, 2])
    assert case.classification == "boundary"
    assert case.yaw_held.feasible and case.yaw_held.margin_rpm == 0.0
    assert case.yaw_held.pinned == (4, 5)
    assert case.yaw_held.free_margin_rpm == pytest.approx(7500.0 - W2, abs=BISECT)
    af, _ = hexa_omega_max(7300.0)
    assert analyze_failure(af, [1, 2]).classification == "uncontrollable"


def test_all_21_sets_of_the_seed_hexarotor(hexa):
    cases = analyze_failures(hexa)
    assert [c.failed for c in cases] == failure_sets(6, 2)
    assert len(cases) == 21
    by = {c.failed: c.classification for c in cases}
    # singles, opposite pairs and "one apart" pairs keep a hover with yaw free; adjacent pairs
    # need 7401.74 rpm > 7000 rpm and are lost
    for f, cls in by.items():
        gap = (f[1] - f[0]) if len(f) == 2 else None
        if gap in (1, 5):
            assert cls == "uncontrollable", f
        else:
            assert cls == "yaw-relaxed", f
    # no hexarotor failure keeps yaw authority in both directions with margin
    assert all(not (c.yaw_held.feasible and c.yaw_held.margin_rpm > 0 and c.yaw_held.rank == 4)
               for c in cases)


def test_octorotor_keeps_full_authority_after_one_failure():
    from hexcore.airframe import load_airframe

    case = analyze_failure(load_airframe("octo-seed000"), [1])
    assert case.classification == "full"
    assert case.yaw_held.rank == 4 and case.yaw_held.margin_rpm > 1000


# --------------------------------------------------------------------------- classify, input
def _h(feasible, rank, margin):
    return HoverSolution(held=(), feasible=feasible, rank=rank, margin_rpm=margin,
                         margin_raw_rpm=margin, omega_rpm=None, u_rpm2=None, yaw_torque_Nm=None,
                         min_yaw_torque_Nm=None)


def test_classify_rules():
    assert classify(_h(True, 4, 5.0), _h(True, 3, 9.0)) == "full"
    assert classify(_h(True, 3, 500.0), _h(True, 3, 500.0)) == "yaw-relaxed"
    assert classify(_h(True, 4, 0.0), _h(True, 3, 100.0)) == "yaw-relaxed"
    assert classify(_h(True, 4, 0.0), _h(True, 3, 0.0)) == "boundary"
    assert classify(_h(False, 4, None), _h(True, 2, 300.0)) == "boundary"
    assert classify(_h(False, 4, None), _h(False, 3, None)) == "uncontrollable"


def test_bad_ranges_and_motor_numbers(hexa):
    assert analysis_range(hexa) == (0.0, 7000.0)
    assert analysis_range(hexa, 1000.0) == (1000.0, 7000.0)
    with pytest.raises(ConfigError, match="omega-min"):
        analysis_range(hexa, -5.0)
    with pytest.raises(ConfigError, match="exceeds"):
        analysis_range(hexa, None, 9000.0)
    with pytest.raises(ConfigError, match="empty"):
        analysis_range(hexa, 7000.0)
    with pytest.raises(AirframeError, match="out of range"):
        theorem3(hexa, [7])
    with pytest.raises(AirframeError, match="twice"):
        yaw_held_hover(hexa, [2, 2])
    with pytest.raises(ConfigError):
        failure_sets(6, 6)
    assert len(failure_sets(6, 2)) == 21 and len(failure_sets(8, 2)) == 36
    assert ROWS_YAW_HELD == (0, 1, 2, 3)


def test_trim_agrees_with_the_allocator(hexa):
    """hexcore.allocation (bounded WLS, independent code) meets the same physics as trim."""
    from hexcore.allocation import Allocator

    hover = [0.0, 0.0, 0.0, M * G]
    # range [0, 7000]: the yaw-held hover is attainable, with motor 4 stopped
    r = Allocator(hexa, failed=[1], omega_min_rpm=0.0).allocate(hover)
    assert np.allclose(r.unallocated, 0, atol=1e-6)
    assert r.omega_rpm[3] < MARGIN_TOL_RPM  # stopped, up to the allocator's regulariser
    # idle enforced: the allocator gives up yaw; what it cannot allocate is the smallest yaw
    # torque trim finds for any yaw-free hover in [1000, 7000]
    r = Allocator(hexa, failed=[1], omega_min_rpm=1000.0).allocate(hover)
    yr = yaw_relaxed_hover(hexa, [1], omega_min_rpm=1000.0)
    assert abs(r.unallocated[2]) == pytest.approx(yr.min_yaw_torque_Nm, rel=1e-3)
    assert np.allclose(r.unallocated[[0, 1, 3]], 0, atol=1e-5)
