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


def test_the_output_injection_follows_a_step_that_the_integral_only_slews_towards():
    """A step of 5 m/s² in A (a payload's lumped z term): the integral z moves at α = 0.3
    m/s³, so it needs 5/0.3 ≈ 17 s; the whole injection ν = λ|σ|^½ sign σ + z, the
    equivalent value eq. 31 reads A from, is within 0.3 m/s² of it 0.5 s later
    (σ settles at (A/λ)², time constant ≈ 2√σ/λ ≈ 0.16 s). Before the step, sliding,
    both agree with A."""
    dt = 0.004
    obs = SuperTwistingObserver([8.0], [0.3])
    x = np.zeros(1)
    A = 0.0
    nu, z = [], []
    for k in range(int(3.0 / dt)):
        t = k * dt
        A = 0.2 if t < 1.0 else 5.2
        z.append(obs.update(x, np.zeros(1), dt)[0])
        nu.append(obs.nu[0])
        x = x + dt * (A + 0.0)
    nu, z = np.asarray(nu), np.asarray(z)
    k_before, k_after = int(0.99 / dt), int(1.5 / dt)
    assert abs(nu[k_before] - 0.2) < 0.05 and abs(z[k_before] - 0.2) < 0.05
    assert abs(nu[k_after] - 5.2) < 0.3
    assert z[k_after] < 0.2 + 0.3 * 0.5 + 0.05  # the integral only slewed at α
    assert abs(nu[-1] - 5.2) < 0.2 and z[-1] < 1.0


def test_seed002_gains_refuse_an_unknown_estimate():
    from companion.control.seed002 import Seed002Gains
    from hexcore.errors import ConfigError

    with pytest.raises(ConfigError, match="integral"):
        Seed002Gains(estimate="nu")
    with pytest.raises(ConfigError, match="estimate_rotational"):
        Seed002Gains(estimate_rotational="z")
    with pytest.raises(ConfigError, match="positive"):
        Seed002Gains(estimate="injection", injection_filter_rad_s=float("nan"))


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
def test_square_with_payload_in_the_papers_conditions(monkeypatch):
    """Section V on the paper's hexacopter with its gains and observer, lag-free actuators
    (the paper's model; docs/seed004-002.md for the real motors): the square is tracked,
    the observer reaches the applied disturbance before the payload, and the position
    error comes back under 0.1 m after the +1 kg step within the paper's time frame (its
    last leg ends at 25 s). Â is the observer's output injection (eq. 31's equivalent
    value); read from the integral z alone the error is still above 0.1 m at 25 s."""
    import hexftc.compare as compare
    from companion.control.seed002 import Seed002Controller, Seed002Gains
    from hexcore.scenarios import SQUARE_SEED002 as sc

    last_leg_end_s = sc.leg_s * len(sc.waypoints_N_m)
    assert last_leg_end_s == 25.0
    r = compare.fly_square("seed002", ideal=True)
    assert not r["aborted"]
    assert r["max_err_before_payload_m"] < 0.05
    # observer against the applied accelerations, 8-13.5 s (paper frame, rad/s², m/s²)
    e = r["observer_err_before_payload"]
    assert e["A_phi"] < 0.15 and e["A_x"] < 0.15 and e["A_y"] < 0.1 and e["A_z"] < 0.15
    assert r["max_err_after_payload_m"] < 0.3
    assert r["recovered_after_payload_s"] is not None
    assert r["recovered_after_payload_s"] < last_leg_end_s - sc.payload_at_s
    # the other reading of eq. 31, on the same flight: z slews at α = 0.3 m/s³
    monkeypatch.setattr(compare, "_make", lambda c, circle=None: (
        lambda af: Seed002Controller(af, gains=Seed002Gains(estimate="integral"))))
    rz = compare.fly_square("seed002", ideal=True)
    assert rz["max_err_after_payload_m"] > 1.0
    assert rz["recovered_after_payload_s"] is None  # still above 0.1 m at the end (30 s)
