"""The cascade's compiled tick (companion/control/cascade_kernel.py through
CascadeController.step): hand-derived values of each stage."""

import math

import numpy as np
import pytest

from companion.control import CascadeController, ControlInput, Strategy, plan
from companion.control import cascade_kernel as ck
from hexcore.airframe import load_airframe
from hexcore.effectiveness import hover_effectiveness
from hexcore.wire.motor_command import MOTOR_STOP

AF = load_airframe("hex-seed000")
DT = 0.004


def _nominal(yaw_mode="held", **kw):
    return CascadeController(AF, Strategy(name="nominal", failure_class="nominal",
                                          yaw_mode=yaw_mode, **kw), DT)


def _x(pos=(0.0, 0.0, -5.0), vel=(0.0, 0.0, 0.0), R=None, om=(0.0, 0.0, 0.0),
       pos_ref=(0.0, 0.0, -5.0), vel_ref=(0.0, 0.0, 0.0), yaw_ref=0.0, pred=None):
    return ControlInput(pos_N_m=np.array(pos, float), vel_N_m_s=np.array(vel, float),
                        R_NB=np.eye(3) if R is None else np.asarray(R, float),
                        omega_B_rad_s=np.array(om, float), pos_ref_N_m=np.array(pos_ref, float),
                        vel_ref_N_m_s=np.array(vel_ref, float), yaw_ref_rad=yaw_ref,
                        omega_pred_rpm=pred)


def test_level_hover_on_the_reference_asks_for_the_weight_and_nothing_else():
    c = _nominal()
    out = c.step(_x())
    assert out.wrench_req == pytest.approx([0.0, 0.0, 0.0, AF.mass_kg * AF.gravity_m_s2],
                                           abs=1e-12)
    # six healthy motors meet it exactly: achieved = requested, equal speeds
    assert out.wrench_ach == pytest.approx(out.wrench_req, abs=1e-6)
    assert np.ptp(out.u_rpm2) < 1e-6 * out.u_rpm2[0]
    assert out.saturation == 0.0 and out.tilt_err_rad == 0.0
    assert np.all((0.0 <= out.command) & (out.command <= 1.0))


def test_a_position_error_gives_the_lqr_acceleration_and_the_matching_tilt():
    c = _nominal()
    out = c.step(_x(pos_ref=(0.1, 0.0, -5.0)))
    kh = c.k_pos
    a_n = kh[0] * 0.1 * DT + kh[1] * 0.1  # integral after one tick, proportional
    assert out.info["a_N"] == pytest.approx([a_n, 0.0, 0.0], abs=1e-12)
    assert c.int_N == pytest.approx([0.1 * DT, 0.0, 0.0])
    # thrust direction tilted forward by atan(a/g): the body (level) must pitch nose down,
    # i.e. a negative y error (e3 x zd_B with zd_B leaning to +x)
    ang = math.atan2(a_n, AF.gravity_m_s2)
    assert out.tilt_err_rad == pytest.approx(ang, rel=1e-9)
    assert out.wrench_req[1] < 0.0 and abs(out.wrench_req[0]) < 1e-12


def test_horizontal_acceleration_and_tilt_are_capped():
    c = _nominal()
    out = c.step(_x(pos_ref=(100.0, 0.0, -5.0)))
    assert math.hypot(*out.info["a_N"][:2]) == pytest.approx(c.max_acc_h, rel=1e-12)
    assert out.tilt_err_rad == pytest.approx(math.atan2(c.max_acc_h, AF.gravity_m_s2), rel=1e-9)


def test_a_limit_or_state_changed_after_construction_reaches_the_next_tick():
    """The kernel's scalars live in one packed array: the attributes write through to it,
    and assigned state arrays become the ones the kernel updates."""
    c = _nominal()
    c.max_acc_h = 1.0
    assert c.max_acc_h == 1.0 and c._par[ck.P_MAX_ACC_H] == 1.0
    out = c.step(_x(pos_ref=(100.0, 0.0, -5.0)))
    assert math.hypot(*out.info["a_N"][:2]) == pytest.approx(1.0, rel=1e-12)
    c.int_N = [0.5, 0.0, 0.0]  # a list: stored as the kernel's float64 array
    assert isinstance(c.int_N, np.ndarray) and c.int_N.dtype == np.float64
    c.step(_x())
    assert c.int_N[0] == pytest.approx(0.5)  # on the reference: the integral holds


def test_held_yaw_is_a_pd_on_the_heading_error():
    c = _nominal("held")
    out = c.step(_x(yaw_ref=0.2, om=(0.0, 0.0, 0.1)))
    Jzz = AF.body.inertia_B_kg_m2[2, 2]
    assert out.wrench_req[2] == pytest.approx(Jzz * (c.k_yaw[0] * 0.2 - c.k_yaw[1] * 0.1),
                                              rel=1e-9)
    # no heading reference: no yaw moment asked for
    assert _nominal("held").step(_x(yaw_ref=float("nan"))).wrench_req[2] == 0.0


def test_relaxed_yaw_keeps_the_operating_point_and_brakes_beyond_the_rate_limit():
    c = _nominal("relaxed", yaw_rate_max_rad_s=2.0)
    Jzz = AF.body.inertia_B_kg_m2[2, 2]
    assert c.step(_x(om=(0.0, 0.0, 1.0))).wrench_req[2] == pytest.approx(c.Mz_pref, abs=1e-12)
    out = c.step(_x(om=(0.0, 0.0, 3.0)))
    assert out.wrench_req[2] == pytest.approx(c.Mz_pref - Jzz * 5.0 * 1.0, rel=1e-9)


def test_predicted_motor_speeds_feed_the_lagged_acceleration_term():
    c = _nominal()
    w = np.full(AF.n_rotors, 4000.0)
    w[0] = 4500.0  # motor 1 faster: a moment now, which the inner loop counters
    B = hover_effectiveness(AF)
    M_now = B[0:3] @ (w ** 2)
    a_now = np.linalg.solve(AF.body.inertia_B_kg_m2, M_now)
    with_pred = c.step(_x(pred=w)).wrench_req
    base = _nominal().step(_x()).wrench_req
    J = AF.body.inertia_B_kg_m2
    expect = -J[0:2, 0:2] @ (c.k_att[2] * a_now[0:2])
    assert with_pred[0:2] - base[0:2] == pytest.approx(expect, rel=1e-6, abs=1e-9)


def test_a_failed_motor_is_stopped_and_the_rest_carry_the_hover():
    s = plan(AF, (1,))
    c = CascadeController(AF, s, DT)
    out = c.step(_x())
    assert out.command[0] == MOTOR_STOP and out.u_rpm2[0] == 0.0
    assert out.wrench_ach[3] == pytest.approx(AF.mass_kg * AF.gravity_m_s2, rel=1e-3)


def test_a_descent_past_the_cutoff_tilt_stops_every_motor():
    s = Strategy(name="descent", failure_class="uncontrollable", failed=(1, 2), yaw_mode="none",
                 descend=True)
    c = CascadeController(AF, s, DT)
    tilt = s.cutoff_tilt_rad + 0.1
    R = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(tilt), -math.sin(tilt)],
                  [0.0, math.sin(tilt), math.cos(tilt)]])
    out = c.step(_x(R=R))
    assert np.all(out.command == MOTOR_STOP) and out.info.get("cutoff") is True
    assert out.tilt_err_rad == pytest.approx(tilt, rel=1e-9) and out.saturation == 1.0


def test_a_non_finite_estimate_raises_as_the_allocator_does():
    c = _nominal()
    with pytest.raises(ValueError, match="finite"):
        c.step(_x(om=(float("nan"), 0.0, 0.0)))


@pytest.mark.slow
def test_the_start_up_warm_up_covers_every_kernel_of_the_first_override_tick():
    """Each compiled signature the override path needs exists before the failure: a kernel
    loaded inside the first override tick stalled the companion 0.14 s (a stress flight at
    2x crashed). Counted per kernel: no new signature appears from the failure on."""
    from companion.control import cascade_kernel, reference
    from hexcore import jit
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    if not jit.ENABLED:
        pytest.skip("HEXFTC_NUMBA=0: nothing is compiled")
    kernels = [cascade_kernel.cascade_tick, reference._shaper_tick]
    h = Harness(plant=PlantConfig(initial_altitude_m=3.0), seed=3)
    assert h.run_until_converged()
    before = [len(k.signatures) for k in kernels]
    assert all(n >= 1 for n in before)
    h.vehicle.schedule_motor_failure(2, h.vehicle.time_s + 0.5)
    h.run(2.0)
    assert h.loop.overriding and h.loop.failed == (2,)
    assert [len(k.signatures) for k in kernels] == before
