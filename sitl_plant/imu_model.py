"""The truth plant's IMU: step averages accumulated into samples, plus bias and white noise.

Pure numba-compiled functions (no parameter-array offsets, no RNG, no I/O) that
:func:`sitl_plant.physics.tick_kernel` calls every physics step with pre-drawn unit normals.
A sample is the mean of the step-averaged true rate and specific force over the IMU
interval, plus the bias and white noise ``N/√Δt``; the bias random-walks by ``K √Δt`` per
sample (docs/plant.md, "Sensors").

Array conventions (the kernel passes views of its auxiliary state):

- ``acc`` (7): ``[steps accumulated, Σ gyro_B (3), Σ specific force_B (3)]``
- ``bias`` (6): ``[gyro bias_B rad/s (3), accel bias_B m/s² (3)]``
- ``sigma`` (4): per-sample ``[gyro white, gyro bias step, accel white, accel bias step]``
- ``normals`` (12): unit normals in the same order, 3 each
"""

from __future__ import annotations

import math

from hexcore.airframe import ImuSpec
from hexcore.jit import njit

__all__ = ["imu_sigmas_per_sample", "imu_accumulate", "imu_emit"]


def imu_sigmas_per_sample(imu: ImuSpec, dt_imu_s: float) -> tuple[float, float, float, float]:
    """(gyro white, gyro bias step, accel white, accel bias step) 1-sigma per sample of
    interval ``dt_imu_s`` from the airframe's densities: ``N/√Δt`` and ``K √Δt``."""
    return (imu.gyro_noise_density_rad_s_rthz / math.sqrt(dt_imu_s),
            imu.gyro_bias_random_walk_rad_s2_rthz * math.sqrt(dt_imu_s),
            imu.accel_noise_density_m_s2_rthz / math.sqrt(dt_imu_s),
            imu.accel_bias_random_walk_m_s3_rthz * math.sqrt(dt_imu_s))


@njit
def imu_accumulate(acc, g0, g1, g2, f0, f1, f2, decimation):
    """Add one physics step's mean rate (rad/s) and specific force (m/s², body) to ``acc``;
    True when ``decimation`` steps are in, i.e. a sample is due (:func:`imu_emit`)."""
    acc[1] += g0
    acc[2] += g1
    acc[3] += g2
    acc[4] += f0
    acc[5] += f1
    acc[6] += f2
    acc[0] += 1.0
    return acc[0] >= decimation - 0.5


@njit
def imu_emit(acc, bias, sigma, normals, sample):
    """Write the measured sample ``[gyro (3), accel (3)]`` into ``sample`` (mean + bias +
    white noise), random-walk the biases, and empty ``acc``."""
    nn = acc[0]
    for j in range(3):
        sample[j] = acc[1 + j] / nn + bias[j] + sigma[0] * normals[j]
        bias[j] += sigma[1] * normals[3 + j]
        sample[3 + j] = acc[4 + j] / nn + bias[3 + j] + sigma[2] * normals[6 + j]
        bias[3 + j] += sigma[3] * normals[9 + j]
    for j in range(7):
        acc[j] = 0.0
