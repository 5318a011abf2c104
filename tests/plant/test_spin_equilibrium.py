"""hexcore.spin's steady spin held against the plant's truth kernel (sign conventions, terms)
and flown in process with the ideal (truth-state) spin regulator."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexcore.airframe import load_airframe
from hexcore.effectiveness import hover_rpm
from hexcore.frames import quat_to_dcm
from hexcore.spin import SpinRegulator, spin_equilibrium
from sitl_plant.physics import Physics


def fast_quad():
    """quad-seed000 with 8000 rpm motors (a 5S battery instead of 4S): the spin needs 7284."""
    af = load_airframe("quad-seed000")
    return dataclasses.replace(af, motor=dataclasses.replace(
        af.motor, omega_max_rpm=8000.0, brake_torque_max_Nm=1.4))


def _q_down(d_B):
    """A quaternion q_NB with R_NB d_B = e_D."""
    ez = np.array([0.0, 0.0, 1.0])
    ax = np.cross(d_B, ez)
    s = np.linalg.norm(ax)
    ang = np.arctan2(s, float(d_B @ ez))
    return np.concatenate([[np.cos(ang / 2)], np.sin(ang / 2) * ax / s])


@pytest.mark.parametrize("failed", [1, 2])
def test_equilibrium_is_a_steady_state_of_the_truth_kernel(failed):
    af = load_airframe("quad-seed000")
    s = spin_equilibrium(af, [failed])
    ph = Physics(af, imu_noise=False, ideal_actuators=True)  # 7284 rpm: above the ESC range
    q = _q_down(s.down_B)
    R = quat_to_dcm(q)
    ph.reset(pos_N_m=(0, 0, -5.0), vel_N_m_s=R @ s.vel_B_m_s, q_NB=q,
             omega_B_rad_s=s.omega_B_rad_s, omega_rpm=s.omega_rpm, on_ground=False)
    ph.set_fault(failed, "off")
    dx = ph.derivative()
    assert np.max(np.abs(dx[10:13])) < 1e-6  # body rates constant
    om_N = R @ s.omega_B_rad_s
    assert om_N[:2] == pytest.approx([0, 0], abs=1e-9)  # spin axis vertical
    # the velocity turns with the body: v̇_N = ω_N × v_N (a horizontal circle)
    assert dx[3:6] == pytest.approx(np.cross(om_N, dx[0:3]), abs=1e-6)
    assert abs(dx[5]) < 1e-9


@pytest.mark.slow
def test_ideal_regulator_captures_the_predicted_spin_from_level_hover():
    """Motor 1 fails in level hover at 5 m; the truth-state LQR spin regulator (hexcore.spin)
    takes the vehicle to the predicted spin: yaw rate, tilt and speeds within a few per cent."""
    af = fast_quad()
    s = spin_equilibrium(af, [1])
    assert s.feasible
    reg = SpinRegulator(af, s)
    ph = Physics(af, imu_noise=False)
    ph.reset(pos_N_m=(0, 0, -5.0), omega_rpm=np.full(4, hover_rpm(af)), on_ground=False)
    ph.set_fault(1, "off")
    rows = []
    for _ in range(8 * 250):
        x = ph.x
        R = quat_to_dcm(x[6:10])
        d = R.T @ np.array([0.0, 0.0, 1.0])
        ph.command_rpm(reg.command(reg.state(x[10:13], d, R.T @ x[3:6], x[2] + 5.0, x[13:])))
        ph.advance(4)
        rows.append(np.concatenate([x[0:3], x[13:17], [np.degrees(np.arccos(d[2])),
                                                       (R @ x[10:13])[2]]]))
    a = np.array(rows)
    tail = a[-500:]  # the last 2 s
    print(f"height lost {np.max(a[:, 2] + 5.0):.4f} m, drift {np.max(np.hypot(a[:, 0], a[:, 1])):.3f}"
          f" m, yaw rate {tail[:, 8].mean():.3f} (predicted {s.yaw_rate_rad_s:.3f}) rad/s, tilt "
          f"{tail[:, 7].mean():.3f} ({s.tilt_deg:.3f}) deg, rpm {tail[:, 3:7].mean(axis=0).round(1)}"
          f" ({s.omega_rpm.round(1)})")
    assert np.max(a[:, 2] + 5.0) < 0.1  # height lost
    assert np.max(np.hypot(a[:, 0], a[:, 1])) < 1.0
    assert tail[:, 8].mean() == pytest.approx(s.yaw_rate_rad_s, rel=0.03)
    assert tail[:, 7].mean() == pytest.approx(s.tilt_deg, abs=0.5)
    assert tail[:, 3:7].mean(axis=0) == pytest.approx(s.omega_rpm, rel=0.02, abs=20.0)
