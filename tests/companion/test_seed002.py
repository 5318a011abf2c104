"""Seed 002: the disturbance as the paper writes it, the payload step, the super-twisting
observer and the backstepping flight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control.seed002 import SuperTwistingObserver, to_paper_frame
from hexcore.airframe import load_airframe
from hexcore.frames import quat_from_euler, quat_to_dcm
from sitl_plant.physics import Physics
from sitl_plant.wind_model import seed002_paper_accelerations


def _free_body(af, t_s):
    """The plant's derivative for a body in the air with its rotors stopped: only gravity
    and the disturbance act (aero and gyroscopic terms off)."""
    ph = Physics(af, imu_noise=False, aero=False, gyroscopic=False, disturbance="seed002-paper")
    ph.reset(pos_N_m=(0.0, 0.0, -10.0), on_ground=False)
    return ph.derivative(t=t_s)


@pytest.mark.parametrize("t_s", [0.0, 3.0, 7.85])
def test_the_papers_profile_is_accelerations_on_any_airframe(t_s):
    """Eq. 4 defines A_x,y,z = (1/m) R F_aero and A_φ,θ = J⁻¹ M_aero: accelerations. So the
    plant's disturbance must give every airframe the same printed accelerations (1 +
    0.5 sin 0.2t m/s² …, 2 rad/s² of roll), whatever its mass and inertia, in the paper's
    (N, W, Up) frame. A force reading (N) would give the 2 kg and the 1.83 kg vehicles
    different accelerations, and the old ÷100 moments 0.9 rad/s² instead of 2."""
    want = np.empty(6)
    seed002_paper_accelerations(t_s, want)
    assert want[0] == pytest.approx(1.0 + 0.5 * math.sin(0.2 * t_s))
    assert want[1] == pytest.approx(0.2 + 0.1 * math.sin(0.2 * t_s))
    assert want[2] == pytest.approx(0.4 + 0.2 * math.sin(0.2 * t_s))
    assert want[3] == pytest.approx(2.0)
    assert want[4] == pytest.approx(0.5 * math.cos(0.3 * t_s))
    for name in ("hex-seed002", "hex-seed000"):
        af = load_airframe(name)
        d = _free_body(af, t_s)
        g = af.gravity_m_s2
        acc_paper = np.array([d[3], -d[4], -(d[5] - g)])  # NED -> (N, W, Up)
        assert np.allclose(acc_paper, want[0:3], atol=1e-9), name
        alpha_paper = d[10:13] * np.array([1.0, -1.0, -1.0])  # FRD -> (F, L, U)
        assert np.allclose(alpha_paper, want[3:6], atol=1e-9), name


def test_payload_step_is_ground_truth_and_changes_the_dynamics():
    from sitl_plant.config import PlantConfig
    from sitl_plant.vehicle import Vehicle

    af = load_airframe("hex-seed002")
    v = Vehicle(af, PlantConfig(initial_altitude_m=5.0, sensor_noise=False), seed=0)
    a0 = v.physics.derivative()[5]
    v.schedule_payload(0.02, 1.0)
    v.run(0.04)
    ev = [e for e in v.events if e.kind == "mass_change"]
    assert len(ev) == 1 and ev[0].time_us == 20_000
    assert ev[0].data["mass_kg"] == pytest.approx(2.83)
    assert v.physics.mass_kg == pytest.approx(2.83)
    # "proportional mass and inertia": the inertia grows with the mass
    assert v.physics.inertia_B_kg_m2[0, 0] == pytest.approx(21.6e-3 * 2.83 / 1.83)
    # the same thrust now accelerates the heavier body less upwards
    a1 = v.physics.derivative()[5]
    assert a1 > a0 + 1.0
    assert v.add_payload(-10.0).result != 0  # a negative mass is refused, not applied
    assert v.physics.mass_kg == pytest.approx(2.83)


def test_super_twisting_observer_converges_to_a_sinusoid():
    """Two states ẋ = f + A(t) with A = 1 + 0.5 sin 0.2t and 2 + 0.5 cos 0.3t: the estimate
    reaches the disturbance (eq. 31) with the seed's λ = 8, α = 0.4, after a finite time."""
    dt = 0.004
    obs = SuperTwistingObserver([8.0, 8.0], [0.4, 0.4])
    x = np.zeros(2)
    err = []
    for k in range(int(12.0 / dt)):
        t = k * dt
        A = np.array([1.0 + 0.5 * math.sin(0.2 * t), 0.5 + 0.1 * math.cos(0.3 * t)])
        f = np.array([math.cos(t), -0.3])
        z = obs.update(x, f, dt)
        x = x + dt * (f + A)
        err.append(np.abs(z - A))
    err = np.asarray(err)
    assert err[int(6.0 / dt):].max() < 0.03
    assert err[0].max() > 0.4  # it starts from zero: the test sees the convergence


def test_paper_frame_conversion_is_a_proper_rotation():
    R = quat_to_dcm(quat_from_euler(0.1, 0.2, 0.3))
    p, v, ang, rates = to_paper_frame([1.0, 2.0, -3.0], [0.5, 0.0, -1.0], R, [0.0, 0.0, 0.0])
    assert np.allclose(p, [1.0, -2.0, 3.0]) and np.allclose(v, [0.5, 0.0, 1.0])
    assert np.allclose(ang, [0.1, -0.2, -0.3])
    # R_paper = T R T must be the ZYX rotation of the paper's angles
    T = np.diag([1.0, -1.0, -1.0])
    Rp = T @ R @ T
    phi, th, ps = ang
    Rz = np.array([[math.cos(ps), -math.sin(ps), 0], [math.sin(ps), math.cos(ps), 0], [0, 0, 1]])
    Ry = np.array([[math.cos(th), 0, math.sin(th)], [0, 1, 0], [-math.sin(th), 0, math.cos(th)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(phi), -math.sin(phi)], [0, math.sin(phi), math.cos(phi)]])
    assert np.allclose(Rp, Rz @ Ry @ Rx)


@pytest.mark.slow
def test_square_with_payload_in_the_papers_conditions():
    """Section V on the paper's hexacopter with its gains and observer, lag-free actuators
    (the paper's model; docs/seed004-002.md for the real motors): the square is tracked,
    the observer reaches the applied disturbance before the payload, and the position
    error comes back under 0.1 m after the +1 kg step."""
    from hexcore.scenarios import SQUARE_SEED002 as sc
    from hexftc.compare import fly_square

    r = fly_square("seed002", ideal=True, duration_s=36.0)
    assert not r["aborted"]
    assert r["max_err_before_payload_m"] < 0.05
    # observer against the applied accelerations, 8-13.5 s (paper frame, rad/s², m/s²)
    e = r["observer_err_before_payload"]
    assert e["A_phi"] < 0.15 and e["A_x"] < 0.15 and e["A_y"] < 0.1 and e["A_z"] < 0.15
    assert r["recovered_after_payload_s"] is not None
    assert r["recovered_after_payload_s"] < 36.0 - sc.payload_at_s
