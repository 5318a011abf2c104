"""Seed 000 reproduction: the simulated examples against closed-form responses, and the
real-motor runs against the limits they must respect."""

import json

import numpy as np
import pytest

from hexcore.gains import place_seed000
from hexcore.trim import theorem3
from hexftc.seed000 import PSI0_RAD, Actuator, reproduce, simulate, write_outputs


def _setup(af):
    K, F, G, remaining = place_seed000(af, [1])
    u_op = theorem3(af, [1]).u_rpm2[[m - 1 for m in remaining]]
    return K, F, G, remaining, u_op


def test_example_b_ideal_is_the_closed_form_response(hexa):
    """Each Euler axis is (s + 300)(s + 150): ψ(t) = ψ0 (2 e^{-150t} − e^{-300t}), θ = φ = 0."""
    K, F, G, remaining, u_op = _setup(hexa)
    x0 = np.zeros(6)
    x0[0] = PSI0_RAD
    z = np.zeros(3)
    Jx, Ju = np.zeros((3, 3)), np.zeros((3, 5))
    r = simulate("b", hexa, Actuator(ideal=True), 0.1, x0, z, z, None, u_op, K, remaining,
                 linear=(F, G, Jx, Ju), n_out=201)
    t = r.t_s
    psi = PSI0_RAD * (2 * np.exp(-150 * t) - np.exp(-300 * t))
    assert np.allclose(r.x_rot[:, 0], psi, atol=1e-9 * PSI0_RAD * 1e3)
    assert np.allclose(r.x_rot[:, 1:3], 0, atol=1e-15)
    # the paper's remark: a 0.1° yaw error asks motor 4 for δu = −1.6546e11 · ψ0 < 0 = −u_op(4)
    assert r.du_cmd_rpm2[0, 2] == pytest.approx(-1.6546e11 * PSI0_RAD, rel=1e-4)
    assert np.min(r.du_cmd_rpm2[:, 2] + u_op[2]) < -2.8e8  # ω4² < 0: spins backwards


def test_example_c_nonlinear_tracks_the_linearisation(hexa):
    """For a 0.1° start the nonlinear closed loop (3.27) equals the linear one (3.25) to 1e-3."""
    K, F, G, remaining, u_op = _setup(hexa)
    x0 = np.zeros(6)
    x0[0] = PSI0_RAD
    z = np.zeros(3)
    lin = simulate("b", hexa, Actuator(ideal=True), 0.05, x0, z, z, None, u_op, K, remaining,
                   linear=(F, G, np.zeros((3, 3)), np.zeros((3, 5))), n_out=101)
    non = simulate("c", hexa, Actuator(ideal=True), 0.05, x0, np.array([0, 0, -3.0]), z, None,
                   u_op, K, remaining, n_out=101)
    assert np.allclose(non.x_rot, lin.x_rot, atol=1e-3 * PSI0_RAD, rtol=0)


def test_real_motors_respect_limits_and_lag(hexa):
    K, F, G, remaining, u_op = _setup(hexa)
    x0 = np.zeros(6)
    x0[0] = PSI0_RAD
    act = Actuator(ideal=False, omega_lo_rpm=0.0, omega_hi_rpm=7000.0, tau_s=0.03)
    r = simulate("c", hexa, act, 0.05, x0, np.array([0, 0, -3.0]), np.zeros(3), np.sqrt(u_op),
                 u_op, K, remaining, n_out=501)
    w = r.omega_act_rpm
    assert np.all(w >= -1e-6) and np.all(w <= 7000.0 + 1e-6)
    # a motor cannot move faster than its lag allows: |dω/dt| <= max|ω_cmd − ω| / τ <= 7000/τ
    dw = np.diff(w, axis=0) / np.diff(r.t_s)[:, None]
    assert np.max(np.abs(dw)) <= 7000.0 / 0.03 * 1.01
    # motor 4 (stopped at the operating point) is asked to go below 0 and stays at 0
    assert np.all(r.du_cmd_rpm2[:5, 2] < 0) and np.all(w[:5, 2] == pytest.approx(0.0, abs=1e-6))


@pytest.mark.slow
def test_reproduce_writes_plots_and_summary(hexa, tmp_path):
    summary, runs = reproduce(hexa)
    files = write_outputs(summary, runs, tmp_path)
    names = {f.name for f in files}
    for n in ("fig09-10_example_a_ideal.png", "fig11-15_example_b_ideal.png",
              "fig15-19_example_c_ideal.png", "compare_a_ideal_vs_real.png",
              "compare_b_ideal_vs_real.png", "compare_c_ideal_vs_real.png", "summary.json"):
        assert n in names
        assert (tmp_path / n).stat().st_size > 1000
        if n.endswith(".png"):
            assert (tmp_path / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["theorem3"]["stopped"] == [4]
    assert s["theorem3"]["rpm"][1] == pytest.approx(5233.8205, abs=5e-4)
    assert s["gain"]["max_abs_deviation_from_eq46_1e11"] <= 0.5e-4
    assert s["gain"]["controllability_rank"] == 6
    ex = s["examples"]
    # (a) ideal: the open loop stays at the operating point for 1 s
    assert ex["a_ideal"]["max_abs_angle_rad"] < 1e-9
    assert ex["a_ideal"]["max_abs_pos_dev_m"] < 1e-9
    # (a) real: the spin-up transient from six-motor hover leaves a rate nothing removes
    assert ex["a_real"]["max_abs_angle_rad"] > 0.1
    # (b), (c) ideal converge; the gains ask for ω² < 0 and more than ω_max²
    for k in ("b_ideal", "c_ideal"):
        assert abs(ex[k]["final_angles_rad"]["psi"]) < 1e-3 * PSI0_RAD
        assert ex[k]["min_u_cmd_rpm2"] < 0 and ex[k]["max_u_cmd_rpm2"] > 7000.0**2
    # real motors: commands beyond what motors give the whole time; with 30 ms lag the loop
    # designed for 150-300 rad/s oscillates and grows
    assert ex["c_real"]["fraction_of_time_any_command_beyond_limits"] > 0.9
    assert ex["c_real_extended"]["max_abs_angle_rad"] > 100 * PSI0_RAD
    # limits without lag: bounded (no growth, unlike the lagged run), but the yaw error of
    # this sign is never removed (zero margin: motor 4, clipped at 0, is asked for ω² < 0 the
    # whole run, and the other four cannot act out of their plane), so a tilt is held
    lo = ex["c_limits_only_extended"]
    assert lo["max_abs_angle_rad"] < 10 * PSI0_RAD
    assert lo["fraction_of_time_any_command_beyond_limits"] == 1.0 and lo["min_u_cmd_rpm2"] < 0
    assert abs(lo["final_angles_rad"]["psi"]) > 0.2 * PSI0_RAD
    assert abs(lo["final_angles_rad"]["theta"]) > PSI0_RAD
    assert lo["max_abs_pos_dev_m"] > 0.01  # the held tilt tilts the thrust: it drifts
