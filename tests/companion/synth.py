"""Synthetic sensor data from simple kinematics (no plant): for estimator and detector tests.

A smooth analytic trajectory (position, Euler angles) is sampled at 1 kHz; the IMU reads the
exact mean body rate and specific force plus Gaussian noise and constant biases, the
magnetometer the earth field in body axes, the barometer the altitude, the GPS position and
velocity 110 ms late — all with the airframe's noise figures and a seeded Generator.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.frames import (
    LocalProjection,
    earth_field_N_gauss,
    quat_conjugate,
    quat_from_euler,
    quat_multiply,
    quat_to_dcm,
    quat_to_rotvec,
)
from hexcore.messages import BaroSample, GpsFix, Home, ImuSample, MagSample, SensorFrame

HOME = Home(47.397742, 8.545594, 488.0)


def trajectory(t: float):
    """pos_N, vel_N, acc_N, q_NB of a gently manoeuvring vehicle (t in s)."""
    w = 0.3
    pos = np.array([4 * math.sin(w * t), 4 * (1 - math.cos(w * t)), -5 - 0.5 * math.sin(0.2 * t)])
    vel = np.array([4 * w * math.cos(w * t), 4 * w * math.sin(w * t), -0.1 * math.cos(0.2 * t)])
    acc = np.array([-4 * w * w * math.sin(w * t), 4 * w * w * math.cos(w * t),
                    0.02 * math.sin(0.2 * t)])
    q = quat_from_euler(0.15 * math.sin(1.1 * t), 0.1 * math.cos(0.7 * t), 0.2 * t + 0.5)
    return pos, vel, acc, q


class SynthSensors:
    def __init__(self, af, rng: np.random.Generator, traj=trajectory, gyro_bias=None,
                 accel_bias=None):
        self.af, self.rng, self.traj = af, rng, traj
        s = af.sensors
        self.dt = 1.0 / s.imu.rate_hz
        self.sg = s.imu.gyro_noise_density_rad_s_rthz * math.sqrt(s.imu.rate_hz)
        self.sa = s.imu.accel_noise_density_m_s2_rthz * math.sqrt(s.imu.rate_hz)
        self.bg = (rng.normal(0, s.imu.gyro_bias_initial_rad_s, 3) if gyro_bias is None
                   else np.asarray(gyro_bias, float))
        self.ba = (rng.normal(0, s.imu.accel_bias_initial_m_s2, 3) if accel_bias is None
                   else np.asarray(accel_bias, float))
        self.m_N = earth_field_N_gauss(s.mag.field_intensity_gauss, s.mag.inclination_deg,
                                       s.mag.declination_deg)
        self.proj = LocalProjection(HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
        self.k = 0  # IMU sample index
        self.gps_queue: list[tuple[int, GpsFix]] = []
        self.gps_enabled = True

    def truth(self, t_s):
        return self.traj(t_s)

    def frame(self, n_imu: int = 4) -> SensorFrame:
        imus = []
        g = self.af.gravity_m_s2
        for _ in range(n_imu):
            t0 = self.k * self.dt
            t1 = t0 + self.dt
            self.k += 1
            _, _, _, q0 = self.traj(t0)
            _, _, acc_m, qm = self.traj(0.5 * (t0 + t1))
            _, _, _, q1 = self.traj(t1)
            omega = quat_to_rotvec(quat_multiply(quat_conjugate(q0), q1)) / self.dt
            f_B = quat_to_dcm(qm).T @ (acc_m - np.array([0, 0, g]))
            imus.append(ImuSample(int(round(t1 * 1e6)),
                                  omega + self.bg + self.rng.normal(0, self.sg, 3),
                                  f_B + self.ba + self.rng.normal(0, self.sa, 3)))
        t_us = imus[-1].time_us
        t = t_us * 1e-6
        pos, vel, _, q = self.traj(t)
        s = self.af.sensors
        fr = SensorFrame(time_us=t_us, imu=imus, home=HOME, armed=True)
        if self.k % int(s.imu.rate_hz / s.mag.rate_hz) < n_imu:
            fr.mag = MagSample(t_us, quat_to_dcm(q).T @ self.m_N
                               + self.rng.normal(0, s.mag.noise_gauss, 3))
        if self.k % int(s.imu.rate_hz / s.baro.rate_hz) < n_imu:
            alt = HOME.alt_m - pos[2] + self.rng.normal(0, s.baro.noise_m)
            fr.baro = BaroSample(t_us, alt, 1013.25, 20.0)
        if self.k % int(s.imu.rate_hz / s.gps.rate_hz) < n_imu and self.gps_enabled:
            pn = pos + self.rng.normal(0, [s.gps.horizontal_noise_m] * 2 + [s.gps.vertical_noise_m])
            lat, lon, alt = self.proj.to_geodetic(*pn)
            fix = GpsFix(t_us, 3, lat, lon, alt,
                         vel + self.rng.normal(0, s.gps.velocity_noise_m_s, 3),
                         s.gps.horizontal_noise_m, s.gps.vertical_noise_m,
                         s.gps.velocity_noise_m_s, 12)
            self.gps_queue.append((t_us + int(s.gps.latency_s * 1e6), fix))
        if self.gps_queue and self.gps_queue[0][0] <= t_us:
            fr.gps = self.gps_queue.pop(0)[1]
        return fr
