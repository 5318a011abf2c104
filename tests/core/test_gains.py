"""Gains: seed 000 eq. 4.6 reproduced, pole placement cross-checks, LQR with Bryson's rule."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hexcore.errors import ConfigError
from hexcore.gains import (
    SEED000_EQ46_MAGNITUDES_1E11,
    SEED000_POLES,
    bryson,
    check_poles,
    closed_loop_eigenvalues,
    decoupling_gain,
    lqr,
    lqr_gain,
    place,
    place_seed000,
)
from hexcore.linearize import controllability_rank, linearize_full, rotational_model_hover
from hexcore.trim import theorem3

# seed 000 eq. 4.6 as printed (magnitudes; 4 decimals of 1e11 rpm² per rad or rad/s)
EQ46 = np.array([
    [0.8273, 0.0336, 0.0591, 0.0083, 0.0003, 0.0006],
    [0.8273, 0.0336, 0.0591, 0.0083, 0.0003, 0.0006],
    [1.6546, 0.1346, 0.0, 0.0165, 0.0013, 0.0],
    [0.8273, 0.0336, 0.0591, 0.0083, 0.0003, 0.0006],
    [0.8273, 0.0336, 0.0591, 0.0083, 0.0003, 0.0006],
])


def test_reference_table_is_the_paper_one():
    assert np.array_equal(SEED000_EQ46_MAGNITUDES_1E11, EQ46)


def test_place_seed000_reproduces_eq_4_6(hexa):
    K, F, G, remaining = place_seed000(hexa, [1])
    assert remaining == (2, 3, 4, 5, 6) and K.shape == (5, 6)
    mag = np.abs(K) / 1e11
    # every printed digit: |difference| within half a unit of the 4th decimal
    assert np.max(np.abs(mag - EQ46)) <= 0.5e-4
    # the entries printed with 4 or more significant digits agree when rounded to 4
    big = EQ46 >= 0.1
    assert [float(f"{v:.4g}") for v in mag[big]] == [float(f"{v:.4g}") for v in EQ46[big]]
    # structure the OCR kept: motor 4's row is twice the others in yaw; angle/rate = 100
    assert K[2, 0] == pytest.approx(2 * abs(K[0, 0]), rel=1e-12)
    nz = np.abs(K[:, 3:6]) > 0
    assert np.allclose(K[:, 0:3][nz] / K[:, 3:6][nz], 100.0, rtol=1e-9)
    # eigenvalues −300 ×3, −150 ×3 and Theorem 4's rank
    ev = closed_loop_eigenvalues(F, G, K)
    assert np.allclose(ev, [-300, -300, -300, -150, -150, -150], atol=1e-6)
    assert controllability_rank(F, G) == 6


def test_eq_4_6_is_not_just_any_gain_with_those_poles(hexa):
    """A null-space change of K keeps the eigenvalues but breaks the match with eq. 4.6."""
    K, F, G, _ = place_seed000(hexa, [1])
    Gacc = G[3:6]
    n = np.linalg.svd(Gacc)[2][-1]  # δu direction with no angular acceleration (thrust)
    assert np.allclose(Gacc @ n, 0, atol=1e-20)
    K2 = K + 3e10 * np.outer(n, [1, 0, 0, 0, 0, 0])
    assert np.allclose(closed_loop_eigenvalues(F, G, K2), closed_loop_eigenvalues(F, G, K),
                       atol=1e-6)
    assert np.max(np.abs(np.abs(K2) / 1e11 - EQ46)) > 1e-2


def test_scipy_place_poles_cross_check(hexa):
    K, F, G, _ = place_seed000(hexa, [1])
    Kp = place(F, G, SEED000_POLES)
    assert np.allclose(np.sort(closed_loop_eigenvalues(F, G, Kp).real),
                       sorted(SEED000_POLES), atol=1e-6)
    # a triple pole with three input directions leaves one non-defective closed loop, and the
    # row-space reduction picks the least-norm K: place_poles lands on the paper's gain
    assert np.allclose(Kp, K, rtol=1e-6, atol=1e-6 * np.max(np.abs(K)))


def test_decoupling_with_other_poles(hexa):
    F, G, _ = rotational_model_hover(hexa, [2])
    poles = [-40 + 30j, -60, -80, -40 - 30j, -70, -90]
    K = decoupling_gain(G[3:6], poles)
    ev = closed_loop_eigenvalues(F, G, K)
    assert np.allclose(np.sort_complex(ev), np.sort_complex(np.array(poles)), atol=1e-6)
    # pairs must be real or conjugate on each axis
    with pytest.raises(ConfigError, match="pair"):
        decoupling_gain(G[3:6], [-40 + 30j, -40 - 30j, -80, -60, -70, -90])


def test_decoupling_refuses_rank_deficient_moments(hexa):
    _, G, _ = rotational_model_hover(hexa, [1, 4])
    with pytest.raises(ConfigError, match="rank"):
        decoupling_gain(G[3:6])


@pytest.mark.parametrize("poles, match", [
    ([-300, -300, -300, -150, -150], "exactly 6"),
    ([-300, -300, -300, -150, -150, 10], "negative real part"),
    ([-300, -300, -300, -150, -150, -5 + 1j], "conjugate"),
    ([-300, -300, -300, -150, -150, float("nan")], "finite"),
    (["a"] * 6, "numbers"),
])
def test_bad_pole_sets(poles, match):
    with pytest.raises(ConfigError, match=match):
        check_poles(poles, 6)


def test_bryson_rule():
    Q, R = bryson([0.1, 2.0], 1e7, n_inputs=3)
    assert np.allclose(np.diag(Q), [100.0, 0.25]) and np.allclose(np.diag(R), [1e-14] * 3)
    Q, R = bryson([1.0], [2.0, 4.0])
    assert np.allclose(np.diag(R), [0.25, 0.0625])
    with pytest.raises(ConfigError):
        bryson([0.0], 1.0)
    with pytest.raises(ConfigError):
        bryson([1.0], -1.0)


def test_lqr_solves_the_riccati_equation_and_its_cost(hexa):
    F, G, _ = rotational_model_hover(hexa, [1])
    Q, R = bryson([0.1] * 3 + [1.0] * 3, 2e7, n_inputs=5)
    res = lqr(F, G, Q, R)
    P, K = res.P, res.K
    resid = F.T @ P + P @ F - P @ G @ np.linalg.solve(R, G.T @ P) + Q
    assert np.max(np.abs(resid)) < 1e-8 * np.max(np.abs(Q))
    assert np.allclose(K, np.linalg.solve(R, G.T @ P), rtol=1e-9)
    assert np.all(res.closed_loop_eigenvalues.real < 0)
    assert np.array_equal(lqr_gain(F, G, Q, R), K)
    # the optimal cost from x0 is x0ᵀ P x0: integrate it along the closed loop
    x0 = np.array([0.05, -0.02, 0.03, 0.0, 0.1, 0.0])
    Acl = F - G @ K
    W = Q + K.T @ R @ K

    def f(t, y):
        x = y[:6]
        return np.append(Acl @ x, x @ W @ x)

    sol = solve_ivp(f, (0, 30.0), np.append(x0, 0.0), rtol=1e-10, atol=1e-14)
    assert sol.y[6, -1] == pytest.approx(x0 @ P @ x0, rel=1e-5)
    # a perturbed gain costs more
    K2 = K * 1.2
    Acl2, W2 = F - G @ K2, Q + K2.T @ R @ K2
    sol2 = solve_ivp(lambda t, y: np.append(Acl2 @ y[:6], y[:6] @ W2 @ y[:6]), (0, 30.0),
                     np.append(x0, 0.0), rtol=1e-10, atol=1e-14)
    assert sol2.y[6, -1] > sol.y[6, -1]


def test_lqr_on_the_full_model(hexa):
    A, B, _ = linearize_full(hexa, [1], theorem3(hexa, [1]).u_rpm2)
    Q, R = bryson([1.0] * 6 + [0.1] * 3 + [1.0] * 3, 2e7, n_inputs=5)
    res = lqr(A, B, Q, R)
    assert res.K.shape == (5, 12)
    assert np.all(res.closed_loop_eigenvalues.real < -0.1)


def test_lqr_refuses_uncontrollable(hexa):
    F, G, _ = rotational_model_hover(hexa, [1, 4])
    Q, R = bryson([0.1] * 6, 1e7, n_inputs=4)
    with pytest.raises(ConfigError, match="not controllable"):
        lqr(F, G, Q, R)
