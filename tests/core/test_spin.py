"""Spinning-hover equilibria (hexcore.spin): force/moment balance checked by hand."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hexcore.airframe import load_airframe
from hexcore.spin import SpinModel, SpinRegulator, spin_equilibrium
from hexcore.trim import analyze_failure


def quad(omega_max_rpm=None, aero=True, gyro=True):
    af = load_airframe("quad-seed000")
    mo = af.motor
    if omega_max_rpm is not None:
        mo = dataclasses.replace(mo, omega_max_rpm=float(omega_max_rpm), brake_torque_max_Nm=1.4)
    if not gyro:
        mo = dataclasses.replace(mo, rotor_inertia_kg_m2=0.0)
    ae = af.aero
    if not aero:
        ae = dataclasses.replace(ae, rotor_drag_N_s_per_m_per_rpm=0.0,
                                 drag_coefficient=(0.0, 0.0, 0.0))
    return dataclasses.replace(af, motor=mo, aero=ae)


@pytest.fixture(scope="module")
def quad_m1():
    return spin_equilibrium(load_airframe("quad-seed000"), [1])


def test_quad_single_needs_more_than_top_speed(quad_m1):
    """The seed-000 quadrotor (7000 rpm) has a spinning equilibrium but not inside its range:
    the rotors beside the failed one need 7284 rpm."""
    s = quad_m1
    assert s.exists and not s.feasible
    assert s.residual < 1e-6
    assert 7200 < s.omega_needed_rpm < 7400
    assert s.margin_rpm == pytest.approx(7000 - s.omega_needed_rpm, abs=1.0)
    assert "above the top speed" in s.reason
    # motors 2 and 4 (beside the failed one) equal, motor 3 (opposite) much slower
    w = s.omega_rpm
    assert w[0] == 0 and w[1] == pytest.approx(w[3], rel=1e-6) and w[2] < 0.5 * w[1]


def test_hand_balance_without_aero_or_gyro():
    """No drag but the body's yaw damping c, no rotor inertia: with motor 1 gone the pitch moment
    of motor 3 alone is held by the spin's inertial moment, −L kF u3 = p r (Ixx − Izz); yaw
    needs kM(u2 + u4 − u3) = c r; the thrust's vertical part carries the weight,
    T cos(tilt) = m g. (Without c the yaw balance would put half the weight on motor 3,
    9.8 N > 8.77 N at top speed: the damping is what lets the spin exist at all.)"""
    af = quad(aero=False, gyro=False)
    s = spin_equilibrium(af, [1])
    assert s.feasible
    p, q, r = s.omega_B_rad_s
    u = s.omega_rpm**2
    L, kf, km = 0.365, 1.79e-7, 4.38e-9
    I = af.body.inertia_B_kg_m2
    assert -L * kf * u[2] == pytest.approx(p * r * (I[0, 0] - I[2, 2]), rel=1e-6)
    assert km * (u[1] + u[3] - u[2]) == pytest.approx(af.aero.yaw_damping_Nm_s_per_rad * r,
                                                      rel=1e-6)
    assert abs(q) < 1e-6
    thrust = kf * u.sum()
    assert thrust * math.cos(math.radians(s.tilt_deg)) == pytest.approx(af.weight_N, rel=1e-6)
    # the spin axis is the world vertical: tan(tilt) = p / r
    assert math.tan(math.radians(s.tilt_deg)) == pytest.approx(abs(p / r), rel=1e-6)


def test_yaw_damping_is_mostly_rotor_drag(quad_m1):
    """Yaw balance by hand: the reaction torques hold the body's damping plus the rotor drag
    of hubs moving at r·L, k_rd L² Σω r (velocity of the small circle neglected: ~1 %)."""
    s = quad_m1
    af = load_airframe("quad-seed000")
    w = s.omega_rpm
    km, L = 4.38e-9, 0.365
    yaw = km * (w[1] ** 2 + w[3] ** 2 - w[2] ** 2)
    r = s.omega_B_rad_s[2]
    damping = af.aero.yaw_damping_Nm_s_per_rad + af.aero.rotor_drag_N_s_per_m_per_rpm * L * L * w.sum()
    assert yaw == pytest.approx(damping * r, rel=0.02)
    assert af.aero.rotor_drag_N_s_per_m_per_rpm * L * L * w.sum() > 10 * af.aero.yaw_damping_Nm_s_per_rad


def test_residual_zero_and_model_balances(quad_m1):
    s = quad_m1
    m = SpinModel(load_airframe("quad-seed000"))
    res = m.residual(s.omega_rpm, s.omega_B_rad_s, s.vel_B_m_s, s.down_B)
    assert np.max(np.abs(res)) < 1e-6
    # a 1 % change of one speed breaks it
    w = s.omega_rpm.copy()
    w[2] *= 1.01
    assert np.max(np.abs(m.residual(w, s.omega_B_rad_s, s.vel_B_m_s, s.down_B))) > 1e-3


def test_faster_motors_make_it_a_spin_class():
    af = quad(8000.0)
    case = analyze_failure(af, [1], spin=True)
    assert case.classification == "spin"
    assert case.spin.feasible and case.spin.margin_rpm > 600
    assert analyze_failure(af, [1]).classification in ("boundary", "uncontrollable")  # level
    reg = SpinRegulator(af, case.spin)
    assert np.all(reg.eigenvalues.real < 0)


def test_opposite_pair_is_a_thrust_limit():
    s = spin_equilibrium(load_airframe("quad-seed000"), [1, 3])
    assert not s.feasible and "thrust limit" in s.reason


@pytest.mark.slow
def test_analyze_cli_reports_the_spin_of_each_quad_single():
    import json

    from tests.core._helpers import run_cli

    p = run_cli("analyze", "--airframe", "quad-seed000", "--json", "--max-failed", "1")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["spin_search"] == "auto" and set(d["class_counts"]) >= {"spin"}
    for c in d["cases"]:
        sp = c["spin"]
        assert c["class"] == "uncontrollable"  # honest: no spin inside 0..7000 rpm
        assert sp["exists"] and not sp["feasible"]
        assert 7200 < sp["omega_needed_rpm"] < 7400 and 10 < abs(sp["yaw_rate_rad_s"]) < 15
        assert 10 < sp["tilt_deg"] < 13 and sp["rpm"][c["failed"][0] - 1] == 0.0
    p = run_cli("analyze", "--airframe", "quad-seed000", "--max-failed", "1", "--spin", "off")
    assert p.returncode == 0 and "Spinning hover" not in p.stdout


@pytest.mark.slow  # ~2 s: five SLSQP solves and LQRs
def test_spin_up_starts_from_the_two_rotor_level_hover():
    """The quasi-steady spin-up at zero rate: motors beside the lost one carry the weight
    equally, u = m g / (2 kF), the opposite one stopped, level."""
    from hexcore.spin import spin_up_points

    af = quad(8000.0)
    s = spin_equilibrium(af, [1])
    pts = spin_up_points(af, s, (0.0, 0.5))
    r, d, om, v, w = pts[0]
    assert r == 0.0 and np.allclose(om, 0.0)
    assert w[1] == pytest.approx(math.sqrt(af.weight_N / (2 * 1.79e-7)), rel=1e-3)
    assert w[3] == pytest.approx(w[1], rel=1e-6) and w[2] < 1.0
    assert math.degrees(math.acos(d[2])) < 0.5
    assert pts[-1][0] == pytest.approx(s.yaw_rate_rad_s)
    reg = SpinRegulator(af, s, schedule=(0.25, 0.5, 0.75))
    assert len(reg.points) == 4 and all(np.all(p[6].real < 0) for p in reg.points)
