"""Wind and disturbances: seed 003 turbulence, gust and application point; seed 002 profile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.effectiveness import hover_rpm
from hexcore.errors import ConfigError
from sitl_plant.config import GustConfig, WindConfig, seed003_turbulence_sigma
from sitl_plant.physics import Physics


def test_seed003_turbulence_intensity_matches_the_papers_euler_recursion():
    # Independent check of how K_t is read: run seed 003's own explicit-Euler recursion
    # v[k+1] = (1 - ΔT/τ) v[k] + (K/τ) ΔT w[k] on many chains and compare the variance.
    K, tau, dT = 100.0, 10.0, 0.01
    rng = np.random.default_rng(0)
    v = np.zeros(4000)
    for _ in range(20_000):  # 200 s = 20 correlation times: stationary
        v = (1 - dT / tau) * v + (K / tau) * dT * rng.standard_normal(v.shape)
    assert np.std(v) == pytest.approx(seed003_turbulence_sigma(K, tau), rel=0.03)
    assert seed003_turbulence_sigma(K, tau) == pytest.approx(2.237, abs=0.001)


def _wind_series(wind: WindConfig, seconds: float, hexa, seed=0, every=10):
    ph = Physics(hexa, wind=wind, imu_noise=False)
    ph.reset(on_ground=True)
    rng = np.random.default_rng(seed)
    chunk = 10_000
    out = []
    for _ in range(int(seconds * 1000 / chunk)):
        noise = np.zeros((chunk, 18))
        noise[:, 12:] = rng.standard_normal((chunk, 6))  # wind columns only
        rec, _ = ph.advance(chunk, noise)
        out.append(rec[::every, -3:].copy())
    return np.vstack(out), every * 1e-3


def test_turbulence_variance_and_correlation_time_match_gauss_markov(hexa):
    sigma, tau = 1.5, 0.5
    w, dt = _wind_series(WindConfig(turbulence_sigma_m_s=sigma, turbulence_tau_s=tau), 1000.0, hexa)
    # N_eff ≈ T/(2τ) = 1000 per axis, 3 axes: relative std of the variance ≈ 2.6 %
    var = np.var(w, axis=0).mean()
    assert var == pytest.approx(sigma**2, rel=0.10)
    lag = int(round(tau / dt))
    rho = np.mean([np.corrcoef(w[:-lag, k], w[lag:, k])[0, 1] for k in range(3)])
    assert rho == pytest.approx(math.exp(-1.0), abs=0.04)
    tau_hat = -tau / math.log(rho)
    assert tau_hat == pytest.approx(tau, rel=0.12)


def test_mean_wind_direction_is_meteorological(hexa):
    # a wind "from" the east (90°) blows towards the west: NED velocity (0, -10, 0)
    w = WindConfig(mean_speed_m_s=10.0, from_direction_deg=90.0)
    assert np.allclose(w.mean_N_m_s, (0.0, -10.0, 0.0), atol=1e-12)
    ph = Physics(hexa, wind=w, imu_noise=False)
    ph.reset(pos_N_m=(0, 0, -50), omega_rpm=np.full(6, hover_rpm(hexa)), on_ground=False)
    ph.command_rpm(np.full(6, hover_rpm(hexa)))
    ph.advance(200)
    assert ph.x[4] < -0.01 and abs(ph.x[3]) < 1e-3  # pushed west, not north


def test_body_drag_is_seed003_eq35_and_acts_at_the_application_point(hexa):
    ph = Physics(hexa, imu_noise=False, gyroscopic=False)
    ph.rotor_kf_N_per_rpm2[:] = 0.0  # no rotors: only body drag
    ph.rotor_km_Nm_per_rpm2[:] = 0.0
    ph.reset(pos_N_m=(0, 0, -50), vel_N_m_s=(4.0, 0.0, 0.0), omega_rpm=np.zeros(6), on_ground=False)
    a = hexa.aero
    F = -0.5 * a.air_density_kg_m3 * a.drag_coefficient[0] * a.drag_area_m2[0] * 16.0
    assert ph.body_drag_N_per_m2_s2[0] * 16.0 == pytest.approx(-F)
    w = ph.wrench_B()
    assert w[3] == pytest.approx(F) and abs(w[4]) < 1e-12
    ph.application_point_B_m[:] = (0.0, 0.0, -0.1)  # force applied 10 cm above the centre of mass
    w = ph.wrench_B()
    # M = r × F = (0, 0, -0.1) × (F, 0, 0) = (0, -0.1 F, 0)
    assert w[1] == pytest.approx(-0.1 * F) and abs(w[0]) < 1e-12


def test_extreme_operating_gust_follows_eqs_38_to_40(hexa):
    vm = 12.0
    ph = Physics(hexa, wind=WindConfig(mean_speed_m_s=vm, gust=GustConfig(start_s=2.0, direction_deg=0.0)))
    dv = 0.25 * vm  # eq. 39
    tg = 0.71 * dv + 3.51  # eq. 40
    assert ph.gust_speed_m_s(2.0 + tg / 2) == pytest.approx(2 * dv)  # peak 2Δv mid-gust
    for tau in (0.3, 1.1, 2.7):
        ref = -dv * math.sin(3 * math.pi * tau / tg) * (1 - math.cos(2 * math.pi * tau / tg))
        assert ph.gust_speed_m_s(2.0 + tau) == pytest.approx(ref)
    assert ph.gust_speed_m_s(1.9) == 0.0 and ph.gust_speed_m_s(2.0 + tg + 0.01) == 0.0
    # a gust "from" the north adds to a wind from the north: blows south (-N)
    out, _ = ph.advance(int((2.0 + tg / 2) * 1000))
    assert out[-1, -3] == pytest.approx(-vm - 2 * dv, rel=1e-3)


def test_random_gust_direction_is_horizontal_and_drawn_from_the_seed(hexa):
    from sitl_plant.vehicle import PlantConfig, Vehicle

    cfg = PlantConfig(wind=WindConfig(mean_speed_m_s=8.0, gust=GustConfig(start_s=0.0)))
    d1 = Vehicle(hexa, cfg, seed=1).physics.gust_direction_rad
    assert d1 == Vehicle(hexa, cfg, seed=1).physics.gust_direction_rad
    assert d1 != Vehicle(hexa, cfg, seed=2).physics.gust_direction_rad


def test_seed002_sinusoidal_disturbance_profile(hexa):
    ph = Physics(hexa, imu_noise=False, aero=False, gyroscopic=False, disturbance="seed002")
    ph.reset(pos_N_m=(0, 0, -50), omega_rpm=np.zeros(6), on_ground=False)
    t = 3.0
    d = ph.derivative(t=t)
    s = math.sin(0.2 * t)
    m = hexa.mass_kg
    assert d[3] == pytest.approx((1 + 0.5 * s) / m)
    assert d[4] == pytest.approx((0.2 + 0.1 * s) / m)
    assert d[5] == pytest.approx(9.80665 - (0.4 + 0.2 * s) / m)
    assert d[10] == pytest.approx(0.02 / hexa.body.inertia_kg_m2[0])


def test_bad_wind_values_are_clear_errors():
    with pytest.raises(ConfigError, match="mean_speed"):
        WindConfig(mean_speed_m_s=-1.0)
    with pytest.raises(ConfigError, match="turbulence_tau"):
        WindConfig(turbulence_tau_s=0.0)
    with pytest.raises(ConfigError, match="finite"):
        WindConfig(mean_speed_m_s=float("nan"))
