"""Failure detection and isolation against the independent truth-state hexarotor (truthsim)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.fdi import FailureDetector, MotorModel, commands_to_rpm
from hexcore.messages import MOTOR_STOP

from .truthsim import TruthHex

DTS = np.full(4, 1e-3)


def run(af, seed, failures=(), duration_s=1.6, disturbance_Nm=0.02, det=None):
    """failures: list of (t_s, motor, kind, effectiveness). Returns (detector, detections with
    latency from the failure they answer)."""
    sim = TruthHex(af, np.random.default_rng(seed), disturbance_Nm=disturbance_Nm)
    det = det or FailureDetector(af)
    pending = sorted(failures)
    injected = []
    found = []
    tilt = 0.0
    for _ in range(int(duration_s / 0.004)):
        while pending and sim.t_us * 1e-6 >= pending[0][0]:
            t, m, kind, eff = pending.pop(0)
            sim.fail(m, kind, eff)
            injected.append((sim.t_us, m))
        gy, ac, cmd = sim.tick()
        for d in det.update(sim.t_us, gy.mean(0), ac.mean(0), cmd, DTS, airborne=True):
            found.append(d)
            if d.kind == "complete":
                sim.reconfigure(det.failed)
        tilt = max(tilt, sim.tilt_deg())
    return det, injected, found


def test_motor_model_lag_matches_closed_form(hexa):
    mm = MotorModel(hexa)
    mm.reset(np.full(6, 4000.0))
    cmd = np.array([0.5, 0.5, 0.5, 0.5, 0.5, MOTOR_STOP])
    w_cmd = commands_to_rpm(hexa, cmd)
    assert w_cmd[0] == pytest.approx(1000 + 0.5 * 6000) and w_cmd[5] == 0.0
    for _ in range(30):
        mm.step(w_cmd, DTS)
    # after 120 ms: ω = ω_c + (ω0 − ω_c) e^{−t/τ}
    a = np.exp(-0.12 / hexa.motor.time_constant_s)
    np.testing.assert_allclose(mm.omega_rpm, w_cmd + (4000 - w_cmd) * a, rtol=1e-12)


def test_motor_model_follows_the_plants_torque_limited_rotors_of_vehicle_a():
    """Vehicle A's motors (seed 003: τ_max = 66 N m, no braking, J_r = 0.0407 kg m²) cannot
    follow a 40 ms lag: a stopped rotor slows by its drag alone (k_τ n²/J_r = 390 rad/s² at
    hover), a full-throttle step is torque-limited. The detector's model runs the plant's law
    (hexcore.esc) and predicts the plant's rotor speeds within 0.1 %; the plain lag it used
    before is off by half the hover speed half a second after the stop."""
    from hexcore.airframe import load_airframe
    from sitl_plant.physics import Physics

    af = load_airframe("uam-seed003-a")
    n = af.n_rotors
    w_h = math.sqrt(af.weight_N / sum(r.kf_N_per_rpm2 for r in af.rotors))
    ph = Physics(af, imu_noise=False)
    ph.reset(pos_N_m=(0.0, 0.0, -1000.0), omega_rpm=np.full(n, w_h), on_ground=False)
    target = np.full(n, w_h)
    target[0] = 0.0  # stopped: spins down on its drag
    target[1] = af.motor.omega_max_rpm  # full throttle: torque-limited
    assert ph.command_rpm(target)
    mm = MotorModel(af)
    mm.reset(np.full(n, w_h))
    dts = np.full(4, 1e-3)
    a = np.exp(-np.arange(1, 126) * 0.004 / af.motor.time_constant_s)
    for _ in range(125):  # 0.5 s
        ph.advance(4)
        mm.step(target, dts)
        np.testing.assert_allclose(mm.omega_rpm, ph.x[13:13 + n], rtol=1e-3)
    lag0 = w_h * a[-1]  # what the plain lag predicts for the stopped rotor
    assert ph.x[13] > 0.5 * w_h and lag0 < 0.01 * w_h


def test_motor_model_is_the_plain_lag_where_the_torque_is_within_its_limits(hexa):
    """The seed 000 hexarotor's ESC never saturates between 0 and ω_max (its τ_max is the
    lag's need at full speed; braking 1.26 N m): the model is bit for bit the closed form,
    also for a full-range step up and a stop from top speed."""
    mm = MotorModel(hexa)
    w_max = hexa.motor.omega_max_rpm
    mm.reset(np.array([0.0, w_max, 0.0, w_max, 3000.0, 3000.0]))
    w_cmd = np.array([w_max, 0.0, w_max, 0.0, 3000.0, 3000.0])
    for _ in range(30):
        mm.step(w_cmd, DTS)
    a = np.exp(-0.12 / hexa.motor.time_constant_s)
    w0 = np.array([0.0, w_max, 0.0, w_max, 3000.0, 3000.0])
    np.testing.assert_allclose(mm.omega_rpm, w_cmd + (w0 - w_cmd) * a, rtol=1e-12)


@pytest.mark.parametrize("motor", [1, 2, 3, 4, 5, 6])
def test_complete_failure_isolated_fast(hexa, motor):
    det, injected, found = run(hexa, motor, [(1.0 + 0.0013 * motor, motor, "off", 0.0)])
    assert found, "not detected"
    first = found[0]
    assert first.motor == motor
    latency_ms = (first.time_us - injected[0][0]) / 1000
    assert 0 < latency_ms <= 30
    assert det.failed == {motor}  # declared complete after the spin-down
    assert det.effectiveness[motor - 1] == 0.0
    assert all(d.motor == motor for d in found)


@pytest.mark.parametrize("motor", [2, 5])
def test_partial_loss_isolated_and_estimated(hexa, motor):
    det, injected, found = run(hexa, 10 + motor, [(1.0, motor, "partial", 0.5)])
    assert found and found[0].motor == motor
    assert (found[0].time_us - injected[0][0]) / 1000 <= 300
    assert det.effectiveness[motor - 1] == pytest.approx(0.5, abs=0.1)
    assert det.failed == set()
    others = np.delete(det.effectiveness, motor - 1)
    np.testing.assert_array_equal(others, 1.0)


def test_second_failure_after_the_first(hexa):
    # motor 1 dies (the truth controller reallocates on 5 rotors once it is declared), then
    # motor 3 loses 70 %
    det, injected, found = run(hexa, 99, [(1.0, 1, "off", 0.0), (1.5, 3, "partial", 0.3)],
                               duration_s=2.0)
    motors = [d.motor for d in found if d.first]
    assert motors == [1, 3]
    second = [d for d in found if d.motor == 3][0]
    assert (second.time_us - injected[1][0]) / 1000 <= 60
    assert det.effectiveness[2] == pytest.approx(0.3, abs=0.12)


def test_no_false_alarm_with_disturbance_torques(hexa):
    # 20 s of hover with 0.05 N·m (1σ, 0.2 s correlation) random torques on every axis
    det, _, found = run(hexa, 5, [], duration_s=20.0, disturbance_Nm=0.05)
    assert found == []
    assert det.state.counters["ticks"] == 5000


def test_no_detection_without_commands_or_on_ground(hexa):
    det = FailureDetector(hexa)
    z = np.zeros(3)
    f = np.array([0, 0, -9.8])
    for k in range(300):
        assert det.update(k * 4000, z, f, None, DTS, airborne=True) == []
    assert det.state.counters["skipped"] == 300
    cmd = np.zeros(6)  # idle on the ground: thrust far below the weight
    for k in range(300):
        assert det.update(k * 4000, z, np.zeros(3), cmd, DTS, airborne=False) == []


def test_tick_residual_kernel_against_plain_numpy(hexa):
    from companion.fdi.detector import tick_residual
    from hexcore.effectiveness import hover_effectiveness

    rng = np.random.default_rng(3)
    B = hover_effectiveness(hexa)
    J = hexa.body.inertia_B_kg_m2
    Jr = hexa.motor.rotor_inertia_kg_m2
    ys = np.asarray(hexa.yaw_signs, float)
    pu, u = rng.uniform(1e7, 3e7, (4, 6)), rng.uniform(1e7, 3e7, (4, 6))
    pd, d = np.full(4, 1e-3), np.array([1e-3, 1.1e-3, 0.9e-3, 1e-3])
    g0, g1 = rng.normal(0, 1, 3), rng.normal(0, 1, 3)
    wb0, wb1 = rng.uniform(300, 600, 6), rng.uniform(300, 600, 6)
    r, sig, T_pred = tick_residual(pu, pd, u, d, g0, g1, -9.5, np.ascontiguousarray(B[0:3]),
                                   np.ascontiguousarray(B[3]), J, 2.0, Jr, ys, wb1, wb0)
    # reference: triangle weights over the two ticks, peak at their boundary
    w = np.concatenate([(np.arange(4) + 0.5) / 4, 1 - (np.arange(4) + 0.5) / 4])
    wdt = w * np.concatenate([pd, d])
    imp = wdt @ np.vstack([pu, u])
    om = 0.5 * (g0 + g1)
    hz = -Jr * ys @ (0.5 * (wb0 + wb1))
    M_imp = B[0:3] @ imp - np.cross(om, J @ om) * wdt.sum() - np.cross(om, [0, 0, hz]) * wdt.sum()
    M_imp[2] += Jr * ys @ (wb1 - wb0)
    np.testing.assert_allclose(r[0:3], J @ (g1 - g0) - M_imp, rtol=1e-12, atol=1e-15)
    T_ref = B[3] @ (d @ u) / d.sum()
    assert T_pred == pytest.approx(T_ref, rel=1e-12)
    assert r[3] == pytest.approx((2.0 * 9.5 - T_ref) * d.sum(), rel=1e-12)
    np.testing.assert_allclose(sig[0:3], -B[0:3] * imp, rtol=1e-12)
    np.testing.assert_allclose(sig[3], -B[3] * (d @ u), rtol=1e-12)


@pytest.mark.parametrize("case", ["healthy", "dead-and-shadow", "start", "saturating"])
def test_the_fused_tick_kernel_equals_the_separate_steps_bit_for_bit(hexa, case):
    """FailureDetector.update's one call (tick_front) against the steps it replaced:
    command_to_rpm, dead motors at 0, motor_step, ω² scaled by the modelled effectiveness, the
    shadow lag, the mean speed in rad/s and tick_residual."""
    from companion.fdi.detector import motor_step, tick_front, tick_residual
    from hexcore.effectiveness import hover_effectiveness

    rng = np.random.default_rng(11)
    n = 6
    mm = MotorModel(hexa)
    B = hover_effectiveness(hexa)
    B_rot, kf = np.ascontiguousarray(B[0:3]), np.ascontiguousarray(B[3])
    J, Jr = hexa.body.inertia_B_kg_m2, hexa.motor.rotor_inertia_kg_m2
    ys = np.asarray(hexa.yaw_signs, float)
    lo, hi = hexa.motor.omega_min_rpm, hexa.motor.omega_max_rpm
    rpm2rad = 2.0 * math.pi / 60.0
    cmd = rng.uniform(0.2, 0.8, n)
    if case == "saturating":
        cmd[:3] = [1.0, 0.0, MOTOR_STOP]
    dead = np.zeros(n, bool)
    eff = np.ones(n)
    shadow_on = case == "dead-and-shadow"
    if shadow_on:
        dead[2] = True
        eff[4] = 0.6
    omega = rng.uniform(lo, hi, n) if case != "saturating" else np.full(n, 0.5 * (lo + hi))
    shadow = rng.uniform(lo, hi, n)
    dts = np.array([1e-3, 1.1e-3, 0.9e-3, 1e-3])
    pu, pd = rng.uniform(1e7, 3e7, (4, n)), np.full(4, 1e-3)
    g0, g1 = rng.normal(0, 1, 3), rng.normal(0, 1, 3)
    pw = rng.uniform(300, 600, n)
    start = case == "start"
    k = len(dts)

    def outputs():
        # the update's buffers; omega_end and shadow_end are the inputs themselves (in place,
        # as FailureDetector.update passes them), so the inputs are read before written
        w_io, s_io = omega.copy(), shadow.copy()
        return (w_io, s_io, np.full(n, np.nan), np.full((k, n), np.nan), w_io,
                np.full(n, np.nan), np.full((k, n), np.nan), s_io, np.full(n, np.nan),
                np.full(4, np.nan), np.full((4, n), np.nan), np.full(2, np.nan))

    w_io, s_io, *outs = outputs()
    ok = tick_front(cmd, float(lo), float(hi), dead, w_io, start, dts, mm.tau_s, mm._eff,
                    mm._km, mm._jc, mm._taumax, mm._brake, eff, shadow_on, s_io, rpm2rad,
                    True, pu, pd, g0, g1, -9.6, B_rot, kf, J, hexa.mass_kg, Jr, ys, pw, *outs)
    w_cmd, ue, w_end, mean, su, s_end, wbar, r, sig, scalars = outs
    T_dt, T_pred = scalars
    w_applied = commands_to_rpm(hexa, cmd)
    w_ref = np.where(dead, 0.0, w_applied)
    u_ref, w_end_ref, mean_ref = motor_step(w_ref.copy() if start else omega, w_ref, dts,
                                            mm.tau_s, mm._eff, mm._km, mm._jc, mm._taumax,
                                            mm._brake)
    ue_ref = u_ref * eff
    wbar_ref = mean_ref * rpm2rad
    r_ref, sig_ref, T_ref = tick_residual(pu, pd, ue_ref, dts, g0, g1, -9.6, B_rot, kf, J,
                                          hexa.mass_kg, Jr, ys, wbar_ref, pw)
    assert ok
    for a, b in [(w_cmd, w_ref), (ue, ue_ref), (w_end, w_end_ref), (mean, mean_ref),
                 (wbar, wbar_ref), (r, r_ref), (sig, sig_ref)]:
        assert np.array_equal(a, b)
    assert T_pred == T_ref and T_dt == float(np.sum(dts))
    if shadow_on:
        su_ref, s_end_ref, _ = motor_step(shadow, w_applied, dts, mm.tau_s, mm._eff, mm._km,
                                          mm._jc, mm._taumax, mm._brake)
        assert np.array_equal(su, su_ref) and np.array_equal(s_end, s_end_ref)
    else:
        assert np.all(np.isnan(su)) and np.array_equal(s_end, shadow)  # not written
    bad = cmd.copy()
    bad[1] = math.nan
    w_io, s_io, *outs = outputs()
    assert not tick_front(bad, float(lo), float(hi), dead, w_io, start, dts, mm.tau_s,
                          mm._eff, mm._km, mm._jc, mm._taumax, mm._brake, eff, shadow_on,
                          s_io, rpm2rad, True, pu, pd, g0, g1, -9.6, B_rot, kf, J,
                          hexa.mass_kg, Jr, ys, pw, *outs)
    # a rejected tick leaves the model's and the shadow's speeds as they were (no NaN in)
    assert np.array_equal(w_io, omega) and np.array_equal(s_io, shadow)
    ue_, _, mean_, su_, _, *rest = outs[1:]
    assert all(np.all(np.isnan(o)) for o in [ue_, mean_, su_, *rest])  # nothing written
    # without the previous tick the residual outputs are zeros
    w_io, s_io, *outs = outputs()
    assert tick_front(cmd, float(lo), float(hi), dead, w_io, start, dts, mm.tau_s, mm._eff,
                      mm._km, mm._jc, mm._taumax, mm._brake, eff, shadow_on, s_io, rpm2rad,
                      False, pu, pd, g0, g1, -9.6, B_rot, kf, J, hexa.mass_kg, Jr, ys, pw,
                      *outs)
    assert not np.any(outs[7]) and not np.any(outs[8]) and outs[9][1] == 0.0


def test_a_non_finite_command_skips_the_tick_and_poisons_no_model_state(hexa):
    """A tick whose applied commands hold a NaN is skipped (counted, history reset); the
    failed motor's shadow speeds — which the restoration probes read — and the detections
    carry on untouched."""
    sim = TruthHex(hexa, np.random.default_rng(8), disturbance_Nm=0.02)
    det = FailureDetector(hexa)
    for k in range(400):
        if k == 300:
            sim.fail(2, "off")
        gy, ac, cmd = sim.tick()
        det.update(sim.t_us, gy.mean(0), ac.mean(0), cmd, DTS, True)
    assert det.failed == {2}
    shadow = det._shadow_rpm.copy()
    skipped = det.state.counters["skipped"]
    gy, ac, cmd = sim.tick()
    bad = np.array(cmd, float)
    bad[3] = math.nan
    assert det.update(sim.t_us, gy.mean(0), ac.mean(0), bad, DTS, True) == []
    assert det.state.counters["skipped"] == skipped + 1
    assert np.array_equal(det._shadow_rpm, shadow) and np.all(np.isfinite(shadow))
    assert det.motor.omega_rpm is None  # the model restarts from the next commands
    for _ in range(50):
        gy, ac, cmd = sim.tick()
        det.update(sim.t_us, gy.mean(0), ac.mean(0), cmd, DTS, True)
    assert det.failed == {2} and np.all(np.isfinite(det.motor.omega_rpm))


def test_rpm_telemetry_path_declares_a_stopping_motor(hexa):
    sim = TruthHex(hexa, np.random.default_rng(8), disturbance_Nm=0.02)
    det = FailureDetector(hexa)
    rng = np.random.default_rng(9)
    t_fail = None
    found = []
    for k in range(400):
        if k == 300:
            sim.fail(4, "off")
            t_fail = sim.t_us
        gy, ac, cmd = sim.tick()
        rpm = sim.w * (1 + rng.normal(0, 0.005, 6))  # 0.5 % telemetry noise
        found += det.update(sim.t_us, gy.mean(0), ac.mean(0), cmd, DTS, True, rpm=rpm)
    rpm_d = [d for d in found if d.source == "rpm"]
    assert found[0].motor == 4 and rpm_d and rpm_d[0].motor == 4
    # the IMU isolates it first (12 ms); the measured spin-down confirms it complete within
    # 16 ms, about twice as fast as the effectiveness tracking alone (~32 ms)
    assert rpm_d[0].kind == "complete" and (rpm_d[0].time_us - t_fail) / 1000 <= 16
    assert not rpm_d[0].first  # the same failure, not a new one
    assert det.failed == {4}
