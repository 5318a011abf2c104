import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hexcore import frames as F


def rand_quat(rng):
    q = rng.normal(size=4)
    return F.quat_normalize(q / np.linalg.norm(q))


def test_dcm_matches_scipy_and_euler_zyx():
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rand_quat(rng)
        R = F.quat_to_dcm(q)
        assert np.allclose(R, Rotation.from_quat(F.quat_to_scipy(q)).as_matrix())
        assert np.allclose(F.dcm_to_quat(R), q)
        roll, pitch, yaw = F.euler_from_quat(q)
        ref = Rotation.from_quat(F.quat_to_scipy(q)).as_euler("ZYX")  # yaw, pitch, roll
        assert np.allclose([yaw, pitch, roll], ref)
        assert np.allclose(F.quat_from_euler(roll, pitch, yaw), q)


def test_yaw_90_points_nose_east():
    q = F.quat_from_euler(0.0, 0.0, math.pi / 2)
    assert np.allclose(F.quat_rotate(q, np.array([1.0, 0, 0])), [0, 1, 0])
    assert np.allclose(F.quat_rotate_inverse(q, np.array([0, 1.0, 0])), [1, 0, 0])


def test_multiply_rotvec_roundtrip():
    rng = np.random.default_rng(2)
    p, q = rand_quat(rng), rand_quat(rng)
    Rpq = F.quat_to_dcm(F.quat_multiply(p, q))
    assert np.allclose(Rpq, F.quat_to_dcm(p) @ F.quat_to_dcm(q))
    rv = np.array([0.3, -0.2, 0.9])
    assert np.allclose(F.quat_to_rotvec(F.quat_from_rotvec(rv)), rv)
    assert np.allclose(F.quat_multiply(q, F.quat_conjugate(q)), [1, 0, 0, 0])


def test_tilt():
    assert F.tilt_angle_rad(F.quat_from_euler(0.3, 0.0, 1.0)) == pytest.approx(0.3)
    assert F.tilt_angle_rad(F.quat_from_euler(math.pi, 0.0, 0.0)) == pytest.approx(math.pi)


def test_projection_roundtrip_and_scale():
    proj = F.LocalProjection(47.397742, 8.545594, 488.0)
    ned = proj.to_ned(*proj.to_geodetic(120.0, -35.0, -20.0))
    assert np.allclose(ned, [120.0, -35.0, -20.0], atol=1e-6)
    # one degree of latitude is ~111.2 km on PX4's sphere
    assert proj.to_ned(48.397742, 8.545594, 488.0)[0] == pytest.approx(111194.9, rel=1e-4)


def test_earth_field():
    b = F.earth_field_N_gauss(0.5, 60.0, 10.0)
    assert np.linalg.norm(b) == pytest.approx(0.5)
    assert b[2] > 0 and math.degrees(math.atan2(b[1], b[0])) == pytest.approx(10.0)
