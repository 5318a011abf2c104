"""Seed 003's wind for vehicle A: the paper's parameters, only data differs from the hexarotor's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.airframe import load_airframe
from hexcore.scenarios import SEED003_FIG10
from hexftc.seed003 import seed003_wind
from sitl_plant.config import WindConfig
from sitl_plant.physics import Physics
from sitl_plant.wind_model import gust_shape


def test_wind_config_is_the_papers():
    w = seed003_wind(SEED003_FIG10, 30.0, 135.0)
    # eq. 36-37 read as the paper's explicit Euler at dT = 10 ms: K = 100, tau = 10 s
    b, a, dt = 100.0 / 10.0, 1.0 / 10.0, 0.01
    assert w.turbulence_sigma_m_s == pytest.approx(math.sqrt((b * dt) ** 2 / (1 - (1 - a * dt) ** 2)))
    assert w.turbulence_sigma_m_s == pytest.approx(2.237, abs=1e-3)
    assert w.turbulence_tau_s == 10.0
    # the application point: K_ap = 20, tau_ap = 20 s, the same reading: 0.316 m
    assert w.application_point_sigma_m == pytest.approx(0.3163, abs=1e-4)
    assert w.application_point_tau_s == 20.0
    # eqs. 39-40, from the episode start, along the mean wind
    assert gust_shape(w) == pytest.approx((7.5, 0.71 * 7.5 + 3.51))
    assert w.gust.start_s == 0.0 and w.gust.direction_deg == 135.0
    # the hexarotor's helper gives the same turbulence: only the application point is scaled
    assert WindConfig.seed003(30.0).turbulence_sigma_m_s == pytest.approx(w.turbulence_sigma_m_s)
    assert seed003_wind(SEED003_FIG10, 0.0, 0.0).gust is None


def test_drag_is_eq35_with_table4():
    """A 20 m/s wind from the north on vehicle A at rest, level: F_x = 1/2 rho C_D A v^2 with
    Table 4's x values, towards the south; no moment while the application point is at the
    centre of mass."""
    af = load_airframe("uam-seed003-a")
    ph = Physics(af, wind=WindConfig(mean_speed_m_s=20.0, from_direction_deg=0.0),
                 imu_noise=False)
    ph.reset(pos_N_m=(0, 0, -50), omega_rpm=np.zeros(16), on_ground=False)
    xd = ph.derivative()
    F = 0.5 * 1.225 * 0.45 * 3.97 * 20.0 ** 2
    assert xd[3] == pytest.approx(-F / 489.0, rel=1e-9)
    assert xd[4] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(xd[10:13], 0.0, atol=1e-12)
    # with the application point 0.3 m to the right the same drag yaws the body
    ph.application_point_B_m[:] = (0.0, 0.3, 0.0)
    xd = ph.derivative()
    Mz = -0.3 * (-F)  # r x F, r = (0, 0.3, 0), F = (-F, 0, 0): M_z = -r_y F_x
    assert xd[12] * 653.13 == pytest.approx(Mz, rel=1e-6)
