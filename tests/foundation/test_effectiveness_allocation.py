import numpy as np
import pytest
from scipy.optimize import linprog

from hexcore.allocation import Allocator
from hexcore.effectiveness import (
    effectiveness_matrix,
    hover_effectiveness,
    hover_rpm,
    remove_motors,
    seed000_S_rot,
)

S = np.sqrt(3) / 2


def test_hover_speed_seed000(hexa):
    assert hover_rpm(hexa) == pytest.approx(4273.40, abs=0.01)


def test_S_rot_equals_eq_2_6_in_frd(hexa):
    L, kF, kM = 0.365, 1.79e-7, 4.38e-9
    expected = np.array([
        L * kF * np.array([0, -S, -S, 0, S, S]),
        L * kF * np.array([1, 0.5, -0.5, -1, -0.5, 0.5]),
        kM * np.array([-1, 1, -1, 1, -1, 1]),
    ])
    assert np.allclose(seed000_S_rot(hexa), expected, rtol=1e-10, atol=1e-20)
    B = effectiveness_matrix(hexa)
    assert np.allclose(B[3:5], 0) and np.allclose(B[5], -kF)


def test_remove_motors(hexa):
    B4 = hover_effectiveness(hexa)
    Br, remaining = remove_motors(B4, (1, 4))
    assert remaining == (2, 3, 5, 6)
    assert np.array_equal(Br, B4[:, [1, 2, 4, 5]])
    with pytest.raises(ValueError):
        remove_motors(B4, (7,))


def test_allocator_reproduces_attainable_wrench(hexa):
    rng = np.random.default_rng(0)
    al = Allocator(hexa)
    for _ in range(20):
        w = np.array([*rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.05, 0.05), rng.uniform(15, 30)])
        r = al.allocate(w)
        assert r.converged
        assert np.allclose(r.achieved, w, rtol=1e-6, atol=1e-7)
        assert not r.saturated
        assert np.allclose(r.u_rpm2, al.reference_solution(w), rtol=1e-6, atol=1.0)


def test_allocator_saturates_honestly_and_keeps_priorities(hexa):
    al = Allocator(hexa, failed=[1])
    r = al.allocate([0.0, 0.0, 0.0, hexa.weight_N])
    # motor 4 hits idle; roll, pitch and thrust are held, the yaw remainder is reported
    assert r.u_rpm2[0] == 0.0
    assert r.saturated_low[3]
    assert np.allclose(r.unallocated[[0, 1, 3]], 0, atol=1e-5)
    assert r.unallocated[2] == pytest.approx(-3 * 4.38e-9 * 1000.0**2, rel=1e-3)
    # an impossible request: thrust beyond what five motors give; attitude kept, thrust short
    big = al.allocate([0.2, -0.1, 0.0, 60.0])
    assert big.saturated and big.unallocated[3] > 10
    assert np.allclose(big.unallocated[:2], 0, atol=1e-5)
    assert np.all(big.omega_rpm[1:] <= hexa.motor.omega_max_rpm + 1e-6)
    # the thrust it gives is the most any allocation gives while holding roll and pitch (LP)
    B = al.B[:, 1:]
    lp = linprog(-B[3], A_eq=B[:2], b_eq=[0.2, -0.1],
                 bounds=[(1000.0**2, 7000.0**2)] * 5, method="highs")
    assert lp.status == 0
    assert big.achieved[3] == pytest.approx(-lp.fun, rel=1e-4)


def test_allocator_rejects_bad_input(hexa):
    al = Allocator(hexa)
    with pytest.raises(ValueError):
        al.allocate([np.nan, 0, 0, 10])
    with pytest.raises(ValueError):
        al.allocate([0, 0, 10])


def test_small_least_squares_kernel_matches_numpy():
    from hexcore.allocation import lstsq_full_rank

    rng = np.random.default_rng(3)
    for m, n in ((4, 4), (10, 6), (16, 12)):
        A = rng.normal(size=(m, n)) * np.logspace(0, 3, n)  # badly scaled columns
        b = rng.normal(size=m)
        assert np.allclose(lstsq_full_rank(A, b), np.linalg.lstsq(A, b, rcond=None)[0],
                           rtol=1e-9, atol=1e-12)
