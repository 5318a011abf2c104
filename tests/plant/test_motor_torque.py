"""The motor torque model (docs/plant.md, "Motors") against hand-derived values.

Each rotor obeys ``J_r ω̇ = τ_m − τ_a`` with the drag torque ``τ_a = kM ω²`` (the reaction
torque's kM) and ``τ_m = sat_[0, τ_max](J_r (ω_cmd − ω)/τ + τ_a)``. Units: ω in rpm as in the
airframe files, ``c = 2π/60`` converts to rad/s, so ``J_r c`` is the inertia in N m per rpm/s.
Seed 000 hexarotor: m = 2 kg, kF = 1.79e-7 N/rpm², kM = 4.38e-9 N m/rpm², J_r = 6e-5 kg m²,
τ = 30 ms, ω_max = 7000 rpm; its files give an ESC braking torque of 1.26 N m, and
``_seed003`` takes it away (seed 003: τ_m ≥ 0, no regenerative braking).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hexcore.airframe import load_airframe
from hexcore.effectiveness import hover_rpm
from sitl_plant.physics import Physics

C = 2.0 * math.pi / 60.0
KM = 4.38e-9
KF = 1.79e-7
JR = 6.0e-5
TAU = 0.030
WMAX = 7000.0
JC = JR * C  # 6.2832e-6 N m per rpm/s


def _with_torque_max(af, tau_max):
    return dataclasses.replace(af, motor=dataclasses.replace(af.motor, torque_max_Nm=tau_max))


def _seed003(af):
    """The airframe with seed 003's ESC: no braking torque (τ_m ≥ 0)."""
    return dataclasses.replace(af, motor=dataclasses.replace(af.motor, brake_torque_max_Nm=0.0))


def _airborne(ph, omega_rpm, alt_m=1000.0):
    ph.reset(pos_N_m=(0.0, 0.0, -alt_m), omega_rpm=np.asarray(omega_rpm, float), on_ground=False)
    assert ph.command_rpm(np.asarray(omega_rpm, float))


def test_default_torque_limit_is_top_speed_drag_plus_the_lags_largest_acceleration(hexa):
    # kM ω_max² + J_r ω_max c / τ = 4.38e-9 × 7000² + 6e-5 × 733.04 / 0.03 = 0.2146 + 1.4661
    expect = KM * WMAX**2 + JR * WMAX * C / TAU
    assert expect == pytest.approx(1.6807, abs=1e-4)
    assert hexa.motor.torque_max_Nm is None
    assert hexa.motor_torque_max_Nm == pytest.approx(expect, rel=1e-12)
    assert _with_torque_max(hexa, 0.5).motor_torque_max_Nm == 0.5


def test_steady_hover_motor_torque_is_the_drag_torque_and_power_is_sum_tau_omega(hexa):
    # ω_h = sqrt(m g / (6 kF)) = 4273.4 rpm; τ_m = kM ω_h² = 0.07999 N m;
    # Σ τ ω = 6 × 0.07999 × 4273.4 × c = 214.77 W; over 2 s: 429.5 J
    w_h = math.sqrt(2.0 * 9.80665 / (6 * KF))
    assert w_h == pytest.approx(hover_rpm(hexa), rel=1e-9)
    tau_h = KM * w_h**2
    assert tau_h == pytest.approx(0.07999, abs=1e-5)
    p_h = 6 * tau_h * w_h * C
    assert p_h == pytest.approx(214.77, abs=0.01)
    ph = Physics(hexa, imu_noise=False)
    _airborne(ph, np.full(6, w_h))
    assert np.allclose(ph.motor_torque_Nm, tau_h, rtol=1e-12)  # already at reset
    ph.advance(2000)
    assert np.allclose(ph.motor_torque_Nm, tau_h, rtol=1e-9)
    assert ph.shaft_power_W == pytest.approx(p_h, rel=1e-9)
    assert ph.shaft_energy_J == pytest.approx(2.0 * p_h, rel=1e-9)


def test_spin_up_against_the_torque_limit_follows_the_hand_derived_ramp(hexa):
    """τ_max = 0.4 N m, from 1000 rpm commanded to 7000 rpm: the speed loop asks
    J_r c × 6000/0.03 + kM × 1000² = 1.2566 + 0.0044 N m, so the motor gives 0.4 N m and the
    initial ramp is (τ_max − kM ω0²)/(J_r c) = 0.39562 / 6.2832e-6 = 62 965 rpm/s (6594 rad/s²).
    While limited, J_r c ω̇ = τ_max − kM ω² has the closed form
    ω(t) = ω∞ tanh(atanh(ω0/ω∞) + t √(τ_max kM)/(J_r c)), ω∞ = √(τ_max/kM) = 9556 rpm;
    it hands over to the lag where J_r c (ω_cmd − ω)/τ + kM ω² = τ_max (ω ≈ 5792 rpm)."""
    tau_max = 0.4
    w0 = 1000.0
    ramp0 = (tau_max - KM * w0**2) / JC
    assert ramp0 == pytest.approx(62965, abs=2)
    ph = Physics(_seed003(_with_torque_max(hexa, tau_max)), imu_noise=False,
                 physics_rate_hz=10_000)
    _airborne(ph, np.full(6, w0))
    ph.command_rpm(np.full(6, WMAX))
    out, _ = ph.advance(1)  # 0.1 ms
    assert (out[0, 13] - w0) / 1e-4 == pytest.approx(ramp0, rel=2e-3)  # ω̈ < 0 over the step
    assert np.allclose(ph.motor_torque_Nm, tau_max)
    w_inf = math.sqrt(tau_max / KM)
    rate = math.sqrt(tau_max * KM) / JC
    # the hand-over speed: J c (7000 − ω)/τ + kM ω² = τ_max, the root in [0, 7000]
    a, b, c0 = KM, -JC / TAU, JC * WMAX / TAU - tau_max
    w_sw = (-b - math.sqrt(b * b - 4 * a * c0)) / (2 * a)
    assert w_sw == pytest.approx(5792, abs=1)
    t_sw = (math.atanh(w_sw / w_inf) - math.atanh(w0 / w_inf)) / rate
    ph2 = Physics(_seed003(_with_torque_max(hexa, tau_max)), imu_noise=False,
                  physics_rate_hz=10_000)
    _airborne(ph2, np.full(6, w0))
    ph2.command_rpm(np.full(6, WMAX))
    n = int(t_sw / 1e-4) - 1
    out, _ = ph2.advance(n)
    t = np.arange(1, n + 1) * 1e-4
    w_exact = w_inf * np.tanh(np.arctanh(w0 / w_inf) + t * rate)
    assert np.allclose(out[:, 13], w_exact, rtol=1e-9)
    assert np.allclose(ph2.motor_torque_Nm, tau_max)
    # after the hand-over, the first-order lag: a 63 % step takes longer than τ, reaches 7000
    out, _ = ph2.advance(3000)
    assert ph2.motor_torque_Nm[0] < tau_max
    assert out[-1, 13] == pytest.approx(WMAX, rel=1e-3) and np.all(out[:, 13] <= WMAX)


def test_spin_down_with_no_torque_is_drag_only_and_hand_derived(hexa):
    """Commanded 0 from hover: the speed loop asks J_r c (0 − ω)/τ + kM ω², negative for every
    ω < J_r c/(τ kM) = 47 800 rpm, so τ_m = 0 (no regenerative braking) and
    J_r c ω̇ = −kM ω²: ω(t) = ω0 / (1 + kM ω0 t/(J_r c)); from 4273.4 rpm the rate constant is
    kM ω0/(J_r c) = 2.979 /s: half speed after 0.336 s, not the lag's 21 ms."""
    w0 = hover_rpm(hexa)
    k = KM * w0 / JC
    assert k == pytest.approx(2.979, abs=1e-3)
    ph = Physics(_seed003(hexa), imu_noise=False)
    ph.reset(omega_rpm=np.full(6, w0), on_ground=True)  # held by the ground: only the motors move
    ph.command_rpm(np.zeros(6))
    out, _ = ph.advance(3000)
    t = np.arange(1, 3001) * 1e-3
    assert np.allclose(out[:, 13:19], (w0 / (1 + k * t))[:, None], rtol=1e-9)
    assert np.all(ph.motor_torque_Nm == 0.0) and ph.shaft_power_W == 0.0
    t_half = np.interp(0.5, (out[::-1, 13] / w0), t[::-1])
    assert t_half == pytest.approx(1 / k, abs=1e-3)
    # no energy goes in while it coasts: the counter stands still
    e = ph.shaft_energy_J
    ph.advance(100)
    assert ph.shaft_energy_J == e


def test_without_braking_a_failed_motor_coasts_down_by_its_drag(hexa):
    w = hover_rpm(hexa)
    ph = Physics(_seed003(hexa), imu_noise=False)
    _airborne(ph, np.full(6, w))
    ph.set_fault(1, "off")
    ph.command_rpm(np.full(6, WMAX))  # commanded flat out: still no torque
    out, _ = ph.advance(200)
    t = np.arange(1, 201) * 1e-3
    assert np.allclose(out[:, 13], w / (1 + KM * w * t / JC), rtol=1e-9)
    assert ph.motor_torque_Nm[0] == 0.0 and np.all(ph.motor_torque_Nm[1:] > 0)


@pytest.mark.parametrize("braking", ["shipped", "seed003"])
def test_default_torque_limit_reproduces_the_old_first_order_lag(hexa, braking):
    """With the default τ_max the upper limit never binds for a command in [0, ω_max] from a
    speed in [0, ω_max] (J c (ω_c − ω)/τ + kM ω² ≤ J c ω_max/τ + kM ω_max² = τ_max). The
    shipped braking torque 1.26 N m covers the hardest deceleration, J c ω_max/τ − kM ω_max² =
    1.2515 N m (7000 rpm to 0), so any step is the old lag; without braking only down-steps
    smaller than τ kM ω²/(J c) (382 rpm at hover) are. Inside that the
    speed derivative is the lag's, so the RK4 solution is the old one: for the linear lag one
    step multiplies the error by R(z) = 1 + z + z²/2 + z³/6 + z⁴/24, z = −dt/τ, exactly the
    discrete response of today's model (compared to 1e-12: only float rounding differs). The
    continuous exponential e^{nz} is within max_n n |z|⁵/120 e^{-n|z|} = |z|⁴/(120 e) = 3.8e-9
    of the step (RK4's error at dt/τ = 1/30)."""
    z = -1e-3 / TAU
    R = 1 + z + z * z / 2 + z**3 / 6 + z**4 / 24
    assert JR * WMAX * C / TAU - KM * WMAX**2 == pytest.approx(1.2515, abs=1e-4)
    assert hexa.motor.brake_torque_max_Nm == 1.26
    af = hexa if braking == "shipped" else _seed003(hexa)
    rng = np.random.default_rng(7)
    w0 = rng.uniform(0.0, WMAX, 6)
    w0[0], w0[1] = 0.0, WMAX  # the extremes: from standstill, and from top speed
    up = rng.uniform(w0, WMAX)  # every up-step
    if braking == "shipped":  # every down-step, top speed to 0 included
        down = rng.uniform(0.0, w0)
        down[1] = 0.0
    else:  # down-steps just inside the no-braking bound
        down = w0 - 0.95 * TAU * KM * w0**2 / JC * rng.uniform(0, 1, 6)
    for target in (up, down, np.full(6, WMAX)):
        ph = Physics(af, imu_noise=False)
        ph.reset(omega_rpm=w0, on_ground=True)
        ph.command_rpm(target)
        out, _ = ph.advance(300)
        n = np.arange(1, 301)[:, None]
        old = target + (w0 - target) * R**n
        assert np.allclose(out[:, 13:19], old, rtol=1e-12, atol=1e-9)
        assert np.all(ph.motor_torque_Nm >= -af.motor.brake_torque_max_Nm)
        assert np.all(ph.motor_torque_Nm <= hexa.motor_torque_max_Nm)
        cont = target + (w0 - target) * np.exp(-n * 1e-3 / TAU)
        assert np.allclose(out[:, 13:19], cont, rtol=0, atol=4e-9 * WMAX)


def test_largest_default_torque_is_reached_only_by_a_full_step_from_standstill(hexa):
    ph = Physics(hexa, imu_noise=False)
    ph.reset(omega_rpm=np.zeros(6), on_ground=True)
    ph.command_rpm(np.full(6, WMAX))
    assert np.allclose(ph.motor_torque_Nm, 0.0)  # reset computes the torque of the old targets
    ph.advance(1)
    # after one step: J c (7000 − ω1)/τ + kM ω1², below τ_max by J c ω1/τ − kM ω1²
    w1 = ph.omega_rpm[0]
    expect = JC * (WMAX - w1) / TAU + KM * w1**2
    assert ph.motor_torque_Nm[0] == pytest.approx(expect, rel=1e-12)
    assert expect < hexa.motor_torque_max_Nm


def test_stuck_motor_holds_its_speed_with_the_drag_torque(hexa):
    ph = Physics(hexa, imu_noise=False)
    _airborne(ph, np.full(6, 5000.0))
    ph.set_fault(2, "stuck")
    ph.command_rpm(np.zeros(6))
    ph.advance(50)
    assert ph.omega_rpm[1] == 5000.0
    assert ph.motor_torque_Nm[1] == pytest.approx(KM * 5000.0**2, rel=1e-12)


def test_partial_failure_scales_the_drag_torque_the_motor_holds(hexa):
    ph = Physics(hexa, imu_noise=False)
    _airborne(ph, np.full(6, 5000.0))
    ph.set_fault(3, "partial", 0.5)
    ph.command_rpm(np.full(6, 5000.0))
    ph.advance(10)
    assert ph.motor_torque_Nm[2] == pytest.approx(0.5 * KM * 5000.0**2, rel=1e-12)
    assert ph.motor_torque_Nm[0] == pytest.approx(KM * 5000.0**2, rel=1e-12)


def test_truth_state_and_truth_log_carry_the_motor_torques(tmp_path):
    from sitl_plant.config import PlantConfig
    from sitl_plant.link.truthlog import TruthLogWriter
    from sitl_plant.vehicle import Vehicle

    af = load_airframe("hex-seed000")
    v = Vehicle(af, PlantConfig(initial_altitude_m=10.0), seed=3)
    w = TruthLogWriter(tmp_path, af.n_rotors)
    for _ in range(50):
        frame = v.tick()
        w.maybe_write(v.truth, frame)
    w.close()
    tr = v.truth
    assert tr.motor_torque_Nm.shape == (6,)
    assert tr.shaft_power_W == pytest.approx(float(np.sum(tr.motor_torque_Nm * tr.omega_rpm)) * C,
                                             rel=1e-12)
    assert 150 < tr.shaft_power_W < 300 and tr.shaft_energy_J > 0
    lines = (tmp_path / "truth.csv").read_text().splitlines()
    head = lines[0].split(",")
    i = head.index("torque1_Nm")
    assert head[i:i + 8] == [f"torque{k}_Nm" for k in range(1, 7)] + ["shaft_power_W",
                                                                      "shaft_energy_J"]
    last = dict(zip(head, map(float, lines[-1].split(",")), strict=True))
    assert 0 < last["torque1_Nm"] < af.motor_torque_max_Nm and last["shaft_energy_J"] > 0


def test_braking_torque_is_limited_and_its_power_is_negative(hexa):
    """A 7000 → 0 rpm step with the shipped ESC: the loop asks J c (0 − 7000)/τ + kM 7000² =
    −1.4661 + 0.2146 = −1.2515 N m, inside the 1.26 N m braking limit: the motor brakes
    (negative shaft power, energy back out of the rotor) and the speed is the lag's. With a
    1.0 N m limit the first part of the slow-down is braked at −1.0 N m:
    J c ω̇ = −1.0 − kM ω² (ramp −(1.0 + 0.2146)/(J c) = −193 300 rpm/s)."""
    ph = Physics(hexa, imu_noise=False)
    ph.reset(omega_rpm=np.full(6, WMAX), on_ground=True)
    ph.command_rpm(np.zeros(6))
    ph.advance(1)
    w1 = ph.omega_rpm[0]
    assert ph.motor_torque_Nm[0] == pytest.approx(JC * (0 - w1) / TAU + KM * w1**2, rel=1e-12)
    assert ph.motor_torque_Nm[0] < 0 and ph.shaft_power_W < 0
    e0 = ph.shaft_energy_J
    assert e0 < 0  # the rotors gave energy back while braking
    af = dataclasses.replace(hexa, motor=dataclasses.replace(hexa.motor, brake_torque_max_Nm=1.0))
    ph = Physics(af, imu_noise=False, physics_rate_hz=10_000)
    ph.reset(omega_rpm=np.full(6, WMAX), on_ground=True)
    ph.command_rpm(np.zeros(6))
    out, _ = ph.advance(1)
    ramp = -(1.0 + KM * WMAX**2) / JC
    assert ramp == pytest.approx(-193_300, abs=100)
    assert (out[0, 13] - WMAX) / 1e-4 == pytest.approx(ramp, rel=2e-3)
    assert np.allclose(ph.motor_torque_Nm, -1.0)


def test_torques_and_energy_are_deterministic_for_a_seed():
    from sitl_plant.config import FaultSpec, PlantConfig
    from sitl_plant.vehicle import Vehicle

    def fly():
        v = Vehicle("hex-seed000", PlantConfig(initial_altitude_m=10.0,
                                               faults=(FaultSpec(2, 0.4, "off"),)), seed=11)
        for _ in range(200):
            v.tick()
        return v.truth

    a, b = fly(), fly()
    assert np.array_equal(a.motor_torque_Nm, b.motor_torque_Nm)
    assert a.shaft_energy_J == b.shaft_energy_J and a.shaft_energy_J > 0
