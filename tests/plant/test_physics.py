"""Truth physics checked against hand-derived values and scipy's adaptive integrator."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hexcore.airframe import load_airframe
from hexcore.effectiveness import effectiveness_matrix, hover_rpm, hover_u_rpm2
from hexcore.errors import AirframeError
from hexcore.frames import euler_from_quat
from sitl_plant.config import WindConfig
from sitl_plant.physics import Physics

G = 9.80665


def _airborne(ph: Physics, omega_rpm, alt_m=100.0, **kw):
    ph.reset(pos_N_m=(0.0, 0.0, -alt_m), omega_rpm=np.asarray(omega_rpm, float), on_ground=False, **kw)
    assert ph.command_rpm(np.asarray(omega_rpm, float))


def test_hover_at_analysed_speed_holds_within_1mm_for_10s(hexa):
    # seed 000: 4273.4 rpm per motor holds a 2 kg hexarotor; noise and wind off
    w = hover_rpm(hexa)
    assert w == pytest.approx(4273.4, abs=0.05)
    ph = Physics(hexa, imu_noise=False)
    _airborne(ph, np.full(6, w), alt_m=10.0)
    ph.advance(10_000)
    assert ph.time_s == pytest.approx(10.0)
    assert np.linalg.norm(ph.x[0:3] - (0, 0, -10.0)) < 1e-3
    assert np.linalg.norm(ph.x[10:13]) < 1e-6


def test_free_fall_accelerates_at_g_and_the_accelerometer_reads_zero(hexa):
    ph = Physics(hexa, imu_noise=False, aero=False)
    _airborne(ph, np.zeros(6), alt_m=1000.0)
    _, imu = ph.advance(1000)
    assert ph.x[5] == pytest.approx(G, rel=1e-9)  # v_D after 1 s
    assert ph.x[2] == pytest.approx(-1000.0 + 0.5 * G, rel=1e-9)
    assert np.max(np.abs(imu[:, 4:7])) < 1e-9  # free fall: no specific force


def test_body_drag_gives_the_seed003_terminal_velocity(hexa):
    # ½ ρ C_D,z A_z v² = m g  →  v_t = sqrt(2 m g / (ρ C_D,z A_z))
    a = hexa.aero
    vt = math.sqrt(2 * hexa.mass_kg * G / (a.air_density_kg_m3 * a.drag_coefficient[2] * a.drag_area_m2[2]))
    ph = Physics(hexa, imu_noise=False)
    _airborne(ph, np.zeros(6), alt_m=5000.0)
    ph.advance(30_000)
    assert ph.x[5] == pytest.approx(vt, rel=1e-3)


def test_yaw_torque_turns_the_nose_as_the_spin_directions_say(hexa):
    # speed up the clockwise rotors (odd) and slow the ccw ones by the same Δu: thrust and
    # roll/pitch unchanged, yaw moment Σ yaw_sign kM Δu = -6 kM Δu: the nose turns
    # counter-clockwise seen from above (yaw angle decreases) with ψ = ½ (Mz/Izz) t².
    u_h = hover_u_rpm2(hexa)
    du = 0.05 * u_h
    u = np.array([u_h + du if r.spin == "cw" else u_h - du for r in hexa.rotors])
    ph = Physics(hexa, imu_noise=False, aero=False)
    _airborne(ph, np.sqrt(u), alt_m=100.0)
    Mz = -6 * hexa.rotors[0].km_Nm_per_rpm2 * du
    t = 0.5
    ph.advance(500)
    yaw = euler_from_quat(ph.x[6:10])[2]
    assert yaw < 0
    assert yaw == pytest.approx(0.5 * Mz / hexa.body.inertia_kg_m2[2] * t * t, rel=1e-6)
    # with the truthful aerodynamics (yaw damping, rotor drag) it still turns the same way
    ph2 = Physics(hexa, imu_noise=False)
    _airborne(ph2, np.sqrt(u), alt_m=100.0)
    ph2.advance(500)
    assert euler_from_quat(ph2.x[6:10])[2] < 0


@pytest.mark.parametrize("name", ["quad-seed000", "hex-seed000", "octo-seed000"])
def test_per_rotor_wrench_equals_companion_model_B_u(name):
    af = load_airframe(name)
    B = effectiveness_matrix(af)
    ph = Physics(af, imu_noise=False)
    rng = np.random.default_rng(7)
    wmax = af.motor.omega_max_rpm
    for _ in range(50):
        u = rng.uniform(0.0, wmax**2, af.n_rotors)
        _airborne(ph, np.sqrt(u))
        w = ph.wrench_B()
        assert np.allclose(w, B @ u, rtol=1e-12, atol=1e-12 * np.max(np.abs(B @ u)))
    # a partial failure scales that rotor's column
    ph.set_fault(2, "partial", 0.4)
    u = rng.uniform(0.0, wmax**2, af.n_rotors)
    _airborne(ph, np.sqrt(u))
    e = np.ones(af.n_rotors)
    e[1] = 0.4
    assert np.allclose(ph.wrench_B(), B @ (e * u), rtol=1e-12, atol=1e-9)


def test_rk4_matches_scipy_adaptive_solver(hexa):
    """Fixed-step RK4 at 1 kHz vs DOP853 (rtol 1e-12) on a tumbling, drifting, spinning-up
    vehicle (body rates reach 20 rad/s) with drag, rotor drag and gyroscopic terms. Stated
    bound after 2 s: position error < 1e-7 m, quaternion error < 1e-8; halving the rate
    multiplies the attitude error by ~16 (fourth order)."""
    wind = WindConfig(mean_speed_m_s=4.0, from_direction_deg=30.0)
    rng = np.random.default_rng(1)
    w0 = rng.uniform(3800, 4700, 6)  # around hover, rotors spinning up and down
    target = rng.uniform(3800, 4700, 6)
    x0 = dict(pos_N_m=(1.0, -2.0, -500.0), vel_N_m_s=(3.0, -1.0, 0.5),
              q_NB=(0.97, 0.1, -0.15, 0.1), omega_B_rad_s=(0.8, -0.5, 1.2))

    def run(rate):
        ph = Physics(hexa, physics_rate_hz=rate, imu_rate_hz=min(rate, 1000), wind=wind,
                     imu_noise=False)
        ph.reset(**x0, omega_rpm=w0, on_ground=False)
        ph.command_rpm(target)
        ph.advance(int(2 * rate))
        return ph

    ph = run(1000)
    ref = Physics(hexa, wind=wind, imu_noise=False)
    ref.reset(**x0, omega_rpm=w0, on_ground=False)
    ref.command_rpm(target)
    x_init = ref.x.copy()
    sol = solve_ivp(lambda t, x: ref.derivative(x, t), (0.0, 2.0), x_init, method="DOP853",
                    rtol=1e-12, atol=1e-12)
    xr = sol.y[:, -1]
    xr[6:10] /= np.linalg.norm(xr[6:10])
    err_pos = np.linalg.norm(ph.x[0:3] - xr[0:3])
    dq = ph.x[6:10] * np.sign(ph.x[6]) - xr[6:10] * np.sign(xr[6])
    err_q = np.linalg.norm(dq)
    assert err_pos < 1e-7
    assert err_q < 1e-8
    assert np.allclose(ph.x[13:], xr[13:], rtol=1e-8)
    # fourth order: the 500 Hz attitude error is ~2^4 times the 1 kHz one
    x500 = run(500).x
    err_half = np.linalg.norm(x500[6:10] * np.sign(x500[6]) - xr[6:10] * np.sign(xr[6]))
    assert 10 < err_half / err_q < 25


def test_motor_lag_step_response_has_the_airframe_time_constant(hexa):
    tau = hexa.motor.time_constant_s
    ph = Physics(hexa, imu_noise=False, physics_rate_hz=10_000)
    w0, w1 = hexa.motor.omega_min_rpm, hexa.motor.omega_max_rpm
    _airborne(ph, np.full(6, w0), alt_m=1000.0)
    ph.command_rpm(np.full(6, w1))
    out, _ = ph.advance(2000)  # 0.2 s at 10 kHz
    t = np.arange(1, 2001) * 1e-4
    w = out[:, 13]
    frac = (w - w0) / (w1 - w0)
    t63 = np.interp(1 - math.exp(-1), frac, t)
    assert t63 == pytest.approx(tau, abs=2e-4)
    # and it is a first-order lag all the way: log of the remaining error is a line of slope -1/τ
    slope = np.polyfit(t[:1000], np.log(1 - frac[:1000]), 1)[0]
    assert -1 / slope == pytest.approx(tau, rel=1e-3)
    assert np.all(np.diff(w) >= 0) and np.max(w) <= w1  # no overshoot beyond the command


def test_commands_saturate_and_speeds_stay_non_negative(hexa):
    ph = Physics(hexa, imu_noise=False)
    _airborne(ph, np.full(6, 3000.0))
    assert ph.command_rpm(np.full(6, 1e6))
    ph.advance(300)
    assert np.all(ph.target_rpm == hexa.motor.omega_max_rpm)
    assert np.allclose(ph.omega_rpm, hexa.motor.omega_max_rpm, rtol=1e-3)  # ten time constants
    assert ph.command_rpm(np.full(6, -500.0))
    ph.advance(500)
    assert np.all(ph.omega_rpm >= 0.0)


def test_ideal_actuators_follow_instantly_and_may_spin_backwards(hexa):
    ph = Physics(hexa, imu_noise=False, ideal_actuators=True, aero=False)
    _airborne(ph, np.full(6, 3000.0))
    ph.command_rpm(np.array([-3000.0, 3000, 3000, 3000, 3000, 3000]))
    ph.advance(1)
    assert ph.omega_rpm[0] == -3000.0
    # negative speed means negative thrust kF ω|ω| on that rotor
    w = ph.wrench_B()
    assert w[5] == pytest.approx(-hexa.rotors[0].kf_N_per_rpm2 * 3000.0**2 * 4, rel=1e-12)


def test_nan_and_inf_commands_are_rejected_counted_and_never_integrated(hexa):
    ph = Physics(hexa, imu_noise=False)
    w = hover_rpm(hexa)
    _airborne(ph, np.full(6, w))
    before = ph.target_rpm.copy()
    assert not ph.command_rpm(np.array([w, w, np.nan, w, w, w]))
    assert not ph.command_rpm(np.array([w, w, w, np.inf, w, w]))
    assert not ph.command_rpm(np.full(5, w))
    assert ph.rejected_commands == 3
    assert np.array_equal(ph.target_rpm, before)
    ph.advance(100)
    assert np.all(np.isfinite(ph.x))


@pytest.mark.parametrize("ideal", [False, True])
def test_normalised_commands_set_what_command_rpm_of_the_wire_map_sets(hexa, ideal):
    """The plant's per-tick path (one compiled call) against the two steps it replaces:
    the same targets bit for bit, the same rejections and counts, faults applied after."""
    from hexcore.wire.motor_command import MOTOR_STOP, command_to_rpm

    lo, hi = hexa.motor.omega_min_rpm, hexa.motor.omega_max_rpm
    a = Physics(hexa, imu_noise=False, ideal_actuators=ideal)
    b = Physics(hexa, imu_noise=False, ideal_actuators=ideal)
    for ph in (a, b):
        _airborne(ph, np.full(6, hover_rpm(hexa)))
        ph.set_fault(2, "off")
        ph.set_fault(4, "stuck")
    rng = np.random.default_rng(7)
    frames = [rng.uniform(-0.2, 1.2, 6) for _ in range(40)]
    frames += [np.full(6, MOTOR_STOP), np.array([0.5, np.inf, -np.inf, 0.0, 1.0, 0.3]),
               np.array([0.5, 0.5, np.nan, 0.5, 0.5, 0.5]), np.full(5, 0.5),
               [0.2, 0.4, 0.6, 0.8, 1.0, 0.0], np.full(12, 0.5)[::2], np.zeros((2, 3))]
    for c in frames:
        ok_a = a.command_normalised(c, lo, hi)
        ok_b = b.command_rpm(command_to_rpm(c, lo, hi))
        assert ok_a == ok_b
        assert np.array_equal(a.target_rpm, b.target_rpm)
    assert a.rejected_commands == b.rejected_commands == 3
    assert a.target_rpm[1] == 0.0  # the failed motor


@pytest.mark.parametrize("change, msg", [
    (lambda af: dataclasses.replace(af, body=dataclasses.replace(af.body, inertia_kg_m2=(-0.03, 0.03, 0.05, 0, 0, 0))), "inertia"),
    (lambda af: dataclasses.replace(af, motor=dataclasses.replace(af.motor, time_constant_s=0.0)), "time_constant"),
    (lambda af: dataclasses.replace(af, motor=dataclasses.replace(af.motor, time_constant_s=-0.01)), "time_constant"),
    (lambda af: dataclasses.replace(af, motor=dataclasses.replace(af.motor, omega_max_rpm=900.0)), "omega_max"),
    (lambda af: dataclasses.replace(af, body=dataclasses.replace(af.body, mass_kg=-1.0)), "mass"),
])
def test_nonphysical_parameters_are_clear_errors(hexa, change, msg):
    with pytest.raises(AirframeError, match=msg):
        Physics(change(hexa))


def test_failed_motor_spins_down_through_its_lag_and_stays_at_zero(hexa):
    w = hover_rpm(hexa)
    ph = Physics(hexa, imu_noise=False)
    _airborne(ph, np.full(6, w), alt_m=1000.0)
    ph.set_fault(1, "off")
    ph.command_rpm(np.full(6, hexa.motor.omega_max_rpm))  # commanded flat out: still stops
    tau = hexa.motor.time_constant_s
    out, _ = ph.advance(int(round(tau * 1000)))
    assert out[-1, 13] == pytest.approx(w * math.exp(-1), rel=1e-3)
    ph.advance(500)
    assert ph.omega_rpm[0] < 1e-3 * w
    # a stuck motor keeps its speed whatever it is told
    ph.set_fault(2, "stuck")
    keep = ph.omega_rpm[1]
    ph.command_rpm(np.zeros(6))
    ph.advance(200)
    assert ph.omega_rpm[1] == pytest.approx(keep, rel=1e-12)


def test_rests_on_the_ground_then_lifts_off_only_when_thrust_exceeds_weight(hexa):
    ph = Physics(hexa, imu_noise=False)
    ph.reset(on_ground=True)
    w = hover_rpm(hexa)
    ph.command_rpm(np.full(6, 0.98 * w))
    _, imu = ph.advance(1000)
    assert ph.on_ground and ph.x[2] == 0.0
    assert np.allclose(imu[-1, 4:7], (0, 0, -G))  # the ground holds it up
    ph.command_rpm(np.full(6, 1.05 * w))
    ph.advance(1000)
    assert not ph.on_ground and ph.x[2] < -0.05


def test_hard_touchdown_is_a_crash_with_speed_and_attitude(hexa):
    ph = Physics(hexa, imu_noise=False, aero=False, crash_speed_m_s=2.0)
    _airborne(ph, np.zeros(6), alt_m=5.0)
    ph.advance(3000)

    td = ph.touchdown()
    assert ph.touchdown_count == 1 and td.crash
    assert td.v_down_m_s == pytest.approx(math.sqrt(2 * G * 5.0), rel=2e-3)
    assert ph.on_ground and ph.wrecked


def test_without_any_failure_handling_a_failed_motor_makes_the_vehicle_depart(hexa):
    # open loop at the analysed hover speeds, motor 1 (front, cw) fails: it spins down, the
    # front loses thrust and the body pitches nose-down and yaws; it departs from hover
    w = hover_rpm(hexa)
    ph = Physics(hexa, imu_noise=False)
    _airborne(ph, np.full(6, w), alt_m=500.0)
    ph.set_fault(1, "off")
    ph.command_rpm(np.full(6, w))
    out, _ = ph.advance(3000)
    tilt = [float(np.degrees(np.arccos(1 - 2 * (r[7] ** 2 + r[8] ** 2)))) for r in out]
    t_depart = (np.argmax(np.array(tilt) > 90.0) + 1) * 1e-3
    assert 0.2 < t_depart < 2.0
    assert out[-1, 13] < 1e-3 * w
    assert euler_from_quat(out[200, 6:10])[1] < 0  # nose down first (pitch negative)
