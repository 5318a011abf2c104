"""Real-time factor of the plant's physics at 1 kHz with sensors on (one core).

What is timed, per 4 ms control tick exactly as ``Vehicle.tick`` does it: motor command
mapping, one block of pre-drawn IMU normals, the numba kernel (4 RK4 steps of body + motor
states, ground contact, IMU white noise and bias random walk at 1 kHz), the ImuSample
objects, and magnetometer / barometer / GPS (latency queue) sampling. Not timed: the
autopilot, its estimate and the SensorFrame (reported separately for context, as the
whole-vehicle figure). JIT compilation is done before timing (numba cache). Medians of
5 runs of 20 simulated seconds each.

The last printed line is the figure: ``physics RTF <x>``.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from hexcore.airframe import load_airframe
from hexcore.effectiveness import hover_rpm
from hexcore.frames import LocalProjection
from hexcore.wire.motor_command import rpm_to_command
from sitl_plant.physics import IMU_COLS, NOISE_COLS, NOISE_IMU, OUT_EXTRA, Physics
from sitl_plant.sensors import NoiseBlock, SensorSuite
from sitl_plant.vehicle import PlantConfig, Vehicle

SIM_S = 20.0
RUNS = 5


def physics_with_sensors(af, seconds: float) -> float:
    """Wall time (s) of `seconds` of 1 kHz physics + sensors in 4-step ticks."""
    rng = np.random.default_rng(0)
    ph = Physics(af)
    w = hover_rpm(af)
    ph.reset(pos_N_m=(0.0, 0.0, -10.0), omega_rpm=np.full(af.n_rotors, w), on_ground=False)
    sens = SensorSuite(af, rng, LocalProjection(47.397742, 8.545594, 488.0), 1000)
    noise = NoiseBlock([(rng, NOISE_IMU), (None, NOISE_COLS - NOISE_IMU)], rows=4096)
    out = np.empty((4, ph.nx + OUT_EXTRA + IMU_COLS))
    lo, hi = af.motor.omega_min_rpm, af.motor.omega_max_rpm
    cmd = rpm_to_command(np.full(af.n_rotors, w), lo, hi)
    n = int(round(seconds / 0.004))
    t0 = time.perf_counter()
    for k in range(n):
        ph.command_normalised(cmd, lo, hi)  # as Vehicle.tick commands the rotors
        rec, samples = ph.advance(4, noise.take(4), out)
        sens.imu_samples(samples)
        sens.sample(k * 4000, rec)
    return time.perf_counter() - t0


def whole_vehicle(af, seconds: float) -> float:
    v = Vehicle(af, PlantConfig(initial_altitude_m=10.0), seed=0)
    n = int(round(seconds / v.tick_dt_s))
    t0 = time.perf_counter()
    for _ in range(n):
        v.tick()
    return time.perf_counter() - t0


def kernel_per_step_us(af) -> float:
    ph = Physics(af)
    w = hover_rpm(af)
    ph.reset(pos_N_m=(0.0, 0.0, -10.0), omega_rpm=np.full(af.n_rotors, w), on_ground=False)
    nz = np.zeros((20_000, NOISE_COLS))
    nz[:, :NOISE_IMU] = np.random.default_rng(1).standard_normal((20_000, NOISE_IMU))
    out = np.empty((20_000, ph.nx + OUT_EXTRA + IMU_COLS))
    t0 = time.perf_counter()
    ph.advance(20_000, nz, out)
    return (time.perf_counter() - t0) / 20_000 * 1e6


def main() -> None:
    af = load_airframe("hex-seed000")
    physics_with_sensors(af, 0.1)  # JIT / cache load
    whole_vehicle(af, 0.1)
    kernel = statistics.median(kernel_per_step_us(af) for _ in range(RUNS))
    phys = statistics.median(physics_with_sensors(af, SIM_S) for _ in range(RUNS))
    veh = statistics.median(whole_vehicle(af, SIM_S) for _ in range(RUNS))
    ticks = SIM_S / 0.004
    print(f"kernel alone (20 000 steps per call): {kernel:.2f} us per 1 kHz physics step")
    print(f"physics + IMU + mag/baro/GPS, 4 ms ticks: {phys / ticks * 1e6:.1f} us per tick, "
          f"{phys / ticks / 4 * 1e6:.2f} us per physics step")
    print(f"whole Vehicle.tick (physics, sensors, estimate, autopilot at 250 Hz, SensorFrame): "
          f"{veh / ticks * 1e6:.1f} us per tick, RTF {SIM_S / veh:.0f}")
    print(f"physics RTF {SIM_S / phys:.0f}")


if __name__ == "__main__":
    main()
