"""Seed 003 vehicle A: the airframe file, its hover point, and the plant flying it at 1 kHz."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.airframe import load_airframe
from hexcore.effectiveness import effectiveness_matrix
from hexcore.errors import AirframeError
from sitl_plant.config import GustConfig, WindConfig
from sitl_plant.physics import Physics

RPM = 30.0 / math.pi  # rpm per rad/s


@pytest.fixture(scope="module")
def af():
    return load_airframe("uam-seed003-a")


def _hover_rpm(af):
    return math.sqrt(af.weight_N / float(np.sum(af.kf_N_per_rpm2)))


def test_vehicle_a_parameters(af):
    assert af.n_rotors == 16 and af.mass_kg == 489.0
    # the loader's rad/s conversion: kf 5.64e-3 N s^2 and 326.08 rad/s
    assert af.rotors[0].kf_N_per_rpm2 / RPM**-2 == pytest.approx(5.64e-3, rel=1e-12)
    assert af.rotors[0].km_Nm_per_rpm2 / RPM**-2 == pytest.approx(3.00e-4, rel=1e-12)
    assert af.motor.omega_max_rpm / RPM == pytest.approx(326.08, rel=1e-12)
    assert af.motor_torque_max_Nm == 66.0 and af.motor.brake_torque_max_Nm == 0.0
    # eight rotors each way, and every module's four reaction torques cancel at equal speed
    signs = af.yaw_signs
    assert signs.sum() == 0
    assert np.all(signs.reshape(4, 4).sum(axis=1) == 0)
    # rotor z offset: 0.72 m above the cabin, 0.6066 m above the vehicle's centre of mass
    assert np.allclose(af.positions_B_m[:, 2], -0.6066)


def test_hover_speed_against_the_paper(af):
    """sqrt(m g / (16 kf)) = 230.52 rad/s; the paper's 232.17 rad/s is its thrust table's
    2217 rpm, 0.71 % above what its own least-squares kf gives (docs/seed003.md)."""
    w = _hover_rpm(af) / RPM
    assert w == pytest.approx(230.5235, abs=1e-3)
    assert abs(w - 232.17) / 232.17 < 0.0075
    # level hover: no moment, thrust = weight
    wrench = effectiveness_matrix(af) @ np.full(16, _hover_rpm(af) ** 2)
    assert np.allclose(wrench[:5], 0.0, atol=1e-9)
    assert -wrench[5] == pytest.approx(af.weight_N)


def test_rad_s_and_rpm_keys_together_rejected(tmp_path):
    from hexcore.airframe import builtin_airframe_path

    text = builtin_airframe_path("uam-seed003-a").read_text()
    bad = text.replace("omega_max_rad_s = 326.08", "omega_max_rad_s = 326.08\nomega_max_rpm = 3000.0")
    p = tmp_path / "bad.toml"
    p.write_text(bad)
    with pytest.raises(AirframeError, match="omega_max_rad_s: given together with motor.omega_max_rpm"):
        load_airframe(p)


def _hovering_physics(af, wind=None):
    ph = Physics(af, wind=wind, imu_noise=False)
    w = _hover_rpm(af)
    ph.reset(pos_N_m=(0.0, 0.0, -50.0), omega_rpm=np.full(16, w), on_ground=False)
    ph.command_rpm(np.full(16, w))
    return ph


def test_plant_holds_vehicle_a_at_hover(af):
    """3 s of the truth plant at 1 kHz RK4 with every motor held at the hover speed: the
    vehicle stays put (no drift the hover point does not explain) and the motors hold 16 kf
    ω² = m g at a torque kτ n² = 16.2 N m each."""
    ph = _hovering_physics(af)
    ph.advance(3000)
    assert np.linalg.norm(ph.x[0:3] - (0, 0, -50)) < 1e-6
    assert np.linalg.norm(ph.x[10:13]) < 1e-9
    assert np.allclose(ph.motor_torque_Nm, 3.00e-4 * (_hover_rpm(af) / RPM) ** 2, rtol=1e-6)
    # eq. 64's integrand: Σ n τ = 16 · 230.52 · 15.94 W
    assert ph.shaft_power_W == pytest.approx(16 * 3e-4 * (_hover_rpm(af) / RPM) ** 3, rel=1e-6)


@pytest.mark.slow
def test_rk4_1khz_matches_solve_ivp(af):
    """A held episode (hover commands, one rotor 3 % fast, 10 m/s mean wind and a 2.5 m/s
    gust from t = 0, no turbulence): the plant's fixed-step RK4 at 1 kHz against scipy's
    adaptive RK45 at rtol 1e-6 on the same right-hand side. Seed 003 integrated with a
    variable-step RK3 at alpha = 1e-3; the integrators differ by far less than the metrics'
    scale, so the integrator is not a difference between the two."""
    from scipy.integrate import solve_ivp

    wind = WindConfig(mean_speed_m_s=10.0, from_direction_deg=30.0,
                      gust=GustConfig(start_s=0.0, direction_deg=30.0))
    ph = _hovering_physics(af, wind)
    cmd = np.full(16, _hover_rpm(af))
    cmd[0] *= 1.03
    ph.command_rpm(cmd)
    ref = Physics(af, wind=wind, imu_noise=False)  # the same right-hand side, for solve_ivp
    ref.reset(pos_N_m=(0.0, 0.0, -50.0), omega_rpm=np.full(16, _hover_rpm(af)), on_ground=False)
    ref.command_rpm(cmd)
    x0 = ph.x.copy()
    T = 2.0
    sol = solve_ivp(lambda t, x: ref.derivative(x, t), (0.0, T), x0, method="RK45",
                    rtol=1e-6, atol=1e-9)
    ph.advance(int(round(T / ph.dt_s)))
    x_ivp = sol.y[:, -1]
    pos_err = np.linalg.norm(ph.x[0:3] - x_ivp[0:3])
    moved = np.linalg.norm(x_ivp[0:3] - x0[0:3])
    assert moved > 1.0  # the episode is not trivial: the wind and the fast rotor moved it
    assert pos_err < 1e-4 * max(moved, 1.0)
    assert np.abs(ph.x[13:] - x_ivp[13:]).max() < 1e-5 * af.motor.omega_max_rpm  # rpm (RK45 rtol)
    # the paper's own integrator class: variable-step RK3 (scipy's RK23) at rtol 1e-3
    rk3 = solve_ivp(lambda t, x: ref.derivative(x, t), (0.0, T), x0, method="RK23",
                    rtol=1e-3, atol=1e-6).y[:, -1]
    # RK4 at 1 kHz is closer to the reference than the paper's integrator is, and both are
    # within a centimetre: far below the metres the wind campaign measures
    assert pos_err <= np.linalg.norm(rk3[0:3] - x_ivp[0:3]) + 1e-9
    assert np.linalg.norm(rk3[0:3] - ph.x[0:3]) < 0.01
    print(f"moved {moved:.3f} m; RK4-RK45 {pos_err:.2e} m; RK23(1e-3)-RK45 "
          f"{np.linalg.norm(rk3[0:3] - x_ivp[0:3]):.2e} m")
