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

from hexcore.frames import quat_from_rotvec, quat_multiply

from .config import EstimateNoise
from .controller import Estimate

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
        if not self.enabled:
            return Estimate(tuple(x[0:3].tolist()), tuple(x[3:6].tolist()),
                            tuple(x[6:10].tolist()), tuple(x[10:13].tolist()))
        z = self._normals()
        e = self.err
        e *= self.phi
        e += self.gain * z[:9]
        pos = x[0:3] + e[0:3]
        vel = x[3:6] + e[3:6]
        q = quat_multiply(quat_from_rotvec(e[6:9]), x[6:10])
        om = x[10:13] + self.gyro_sigma * z[9:12]
        return Estimate(tuple(pos.tolist()), tuple(vel.tolist()), tuple(q.tolist()),
                        tuple(om.tolist()))
