"""The onboard autopilot's state estimate: truth plus sensor-grade errors.

The nominal autopilot does not run its own EKF; it flies on the true state corrupted the way
a tuned EKF2 output is on a small multirotor with GPS, baro and a good IMU: slowly wandering
(first-order Gauss-Markov) position, velocity and attitude errors, and body rates equal to
the true rates plus the gyro's white noise at the control rate (PX4's rate loop runs on the
bias-corrected gyro). The sigmas and correlation times are :class:`sitl_plant.config.
EstimateNoise`. Only the autopilot sees this; the companion gets raw sensors.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.frames import quat_multiply, quat_normalize
from hexcore.jit import njit

from .config import EstimateNoise
from .controller import Estimate
from .physics import _KernelCall

__all__ = ["EstimateModel"]


class EstimateModel:
    def __init__(self, cfg: EstimateNoise, rng: np.random.Generator, dt_s: float,
                 gyro_sigma_rad_s: float):
        self.cfg = cfg
        self.rng = rng
        self.enabled = cfg.enabled
        self.dt = dt_s

        def gm(sig, tau):
            phi = math.exp(-dt_s / tau)
            return phi, sig * math.sqrt(1 - phi * phi)

        self.phi = np.empty(9)
        self.gain = np.empty(9)
        sig0 = np.empty(9)
        for i, (s, tau) in enumerate(
                [(cfg.pos_horizontal_m, cfg.pos_tau_s)] * 2 + [(cfg.pos_vertical_m, cfg.pos_tau_s)]
                + [(cfg.vel_m_s, cfg.vel_tau_s)] * 3
                + [(cfg.tilt_rad, cfg.att_tau_s)] * 2 + [(cfg.yaw_rad, cfg.att_tau_s)]):
            self.phi[i], self.gain[i] = gm(s, tau)
            sig0[i] = s
        # gyro white noise averaged over one control tick
        self.gyro_sigma = gyro_sigma_rad_s
        # start in the stationary distribution
        self.err = sig0 * rng.standard_normal(9) if self.enabled else np.zeros(9)
        self._buf = None
        self._i = 0

    def _normals(self) -> np.ndarray:
        if self._buf is None or self._i >= self._buf.shape[0]:
            self._buf = self.rng.standard_normal((512, 12))
            self._i = 0
        v = self._buf[self._i]
        self._i += 1
        return v

    def estimate(self, x: np.ndarray) -> Estimate:
        """Estimate from the true state x (see sitl_plant.physics for its layout)."""
        v = np.empty(13)
        if self.enabled:
            _perturb(x, self.err, self.phi, self.gain, self._normals(), self.gyro_sigma, v)
        else:
            v[:] = x[0:13]
        a = v.tolist()
        return Estimate(tuple(a[0:3]), tuple(a[3:6]), tuple(a[6:10]), tuple(a[10:13]), v)


@njit
def _estimate_kernel(x, err, phi, gain, z, gyro_sigma, v):
    """Advance the Gauss-Markov errors one tick and write truth + errors into v (13)."""
    for i in range(9):
        err[i] = phi[i] * err[i] + gain[i] * z[i]
    for i in range(6):
        v[i] = x[i] + err[i]
    # attitude error as a small rotation in the world frame: q_est = exp(e) ⊗ q, w >= 0
    # (not frames.quat_from_rotvec: below 1e-12 rad this keeps (1, e/2) unnormalised)
    ex, ey, ez = err[6], err[7], err[8]
    th = math.sqrt(ex * ex + ey * ey + ez * ez)
    d = np.empty(4)
    if th < 1e-12:
        d[0], d[1], d[2], d[3] = 1.0, 0.5 * ex, 0.5 * ey, 0.5 * ez
    else:
        sn = math.sin(0.5 * th) / th
        d[0], d[1], d[2], d[3] = math.cos(0.5 * th), ex * sn, ey * sn, ez * sn
    q = quat_normalize(quat_multiply(d, x[6:10]))
    for i in range(4):
        v[6 + i] = q[i]
    for i in range(3):
        v[10 + i] = x[10 + i] + gyro_sigma * z[9 + i]


_perturb = _KernelCall(_estimate_kernel)
