"""A small truth-state hexarotor for detector tests (independent of the companion's model).

Rigid body at 1 kHz with per-rotor forces summed from the rotor positions and spins (not from
the effectiveness matrix), first-order motor lag, rotor spin-up reaction and gyroscopic torques, gyro/accelerometer noise, an optional random
disturbance torque, and a hover controller on the true state that commands the motors every
4 ms tick. Motor failures: ``off`` (commanded speed forced to 0, through the lag) and
``partial`` (thrust and torque scaled by the remaining effectiveness).
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.allocation import Allocator
from hexcore.frames import quat_from_rotvec, quat_multiply, quat_to_dcm
from hexcore.messages import MOTOR_STOP


class TruthHex:
    def __init__(self, af, rng: np.random.Generator, disturbance_Nm=0.0, dist_tau_s=0.2):
        self.af, self.rng = af, rng
        self.J = af.body.inertia_B_kg_m2
        self.Jinv = np.linalg.inv(self.J)
        self.m = af.mass_kg
        self.pos = np.array([0.0, 0.0, -3.0])
        self.vel = np.zeros(3)
        self.q = np.array([1.0, 0, 0, 0])
        self.omega = np.zeros(3)
        from hexcore.effectiveness import hover_rpm

        self.w = np.full(af.n_rotors, hover_rpm(af))
        self.eff = np.ones(af.n_rotors)
        self.off = np.zeros(af.n_rotors, dtype=bool)
        self.alloc = Allocator(af)
        self.cmd = np.full(af.n_rotors, (hover_rpm(af) - 1000) / 6000)
        self.t_us = 0
        imu = af.sensors.imu
        self.sg = imu.gyro_noise_density_rad_s_rthz * math.sqrt(imu.rate_hz)
        self.sa = imu.accel_noise_density_m_s2_rthz * math.sqrt(imu.rate_hz)
        self.dist_sigma = disturbance_Nm
        self.dist_tau = dist_tau_s
        self.dist = np.zeros(3)

    def fail(self, motor: int, kind="off", effectiveness=0.0):
        if kind == "off":
            self.off[motor - 1] = True
        else:
            self.eff[motor - 1] = effectiveness

    def reconfigure(self, failed):
        """Allocate on the remaining motors from now on (what a companion would do)."""
        self.alloc = Allocator(self.af, failed=sorted(failed))

    def _control(self):
        R = quat_to_dcm(self.q)
        # level attitude + altitude hold PD on the truth, allocated with limits
        z_B = R[:, 2]
        e = np.cross(z_B, [0, 0, 1.0])
        e_B = R.T @ e
        M = self.J @ (60.0 * e_B * 4 - 2 * 12.0 * self.omega)
        M[2] = self.J[2, 2] * (-3.0 * self.omega[2])
        a_z = -2.0 * (-3.0 - self.pos[2]) * 1.0 - 2.0 * (0 - self.vel[2])  # down accel desired
        T = self.m * (self.af.gravity_m_s2 - a_z) / max(z_B[2], 0.5)
        res = self.alloc.allocate(np.array([M[0], M[1], M[2], T]))
        wc = np.sqrt(np.maximum(res.u_rpm2, 0))
        self.cmd = np.clip((wc - 1000) / 6000, 0, 1)

    def tick(self):
        """Advance 4 ms: returns (gyro samples (4,3), accel samples (4,3), command applied)."""
        self._control()
        cmd = self.cmd.copy()
        gy = np.empty((4, 3))
        ac = np.empty((4, 3))
        af = self.af
        for j in range(4):
            dt = 1e-3
            wc = 1000 + cmd * 6000
            wc = np.where(cmd <= MOTOR_STOP, 0.0, wc)
            wc = np.where(self.off, 0.0, wc)
            a = math.exp(-dt / af.motor.time_constant_s)
            w0 = self.w
            self.w = wc + (self.w - wc) * a
            u = (w0 * w0 + w0 * self.w + self.w * self.w) / 3 * self.eff
            F = np.zeros(3)
            M = np.zeros(3)
            for i, r in enumerate(af.rotors):
                f = np.array([0.0, 0.0, -r.kf_N_per_rpm2 * u[i]])
                F += f
                M += np.cross(r.position_B_m, f)
                M[2] += r.yaw_sign * r.km_Nm_per_rpm2 * u[i]
            # rotor inertia: spin-up reaction yaw_sign·J_r·ω̇ and gyroscopic −ω × h
            Jr = af.motor.rotor_inertia_kg_m2
            k = 2 * math.pi / 60
            for i, r in enumerate(af.rotors):
                M[2] += r.yaw_sign * Jr * (self.w[i] - w0[i]) * k / dt
            hz = -Jr * k * sum(r.yaw_sign * 0.5 * (w0[i] + self.w[i])
                               for i, r in enumerate(af.rotors))
            M = M - np.cross(self.omega, [0.0, 0.0, hz])
            if self.dist_sigma > 0:
                b = math.exp(-dt / self.dist_tau)
                self.dist = b * self.dist + math.sqrt(1 - b * b) * self.rng.normal(
                    0, self.dist_sigma, 3)
                M = M + self.dist
            om0 = self.omega.copy()
            dom = self.Jinv @ (M - np.cross(self.omega, self.J @ self.omega))
            self.omega = self.omega + dom * dt
            self.q = quat_multiply(self.q, quat_from_rotvec(0.5 * (om0 + self.omega) * dt))
            R = quat_to_dcm(self.q)
            acc = R @ F / self.m + np.array([0, 0, af.gravity_m_s2])
            self.pos = self.pos + self.vel * dt + 0.5 * acc * dt * dt
            self.vel = self.vel + acc * dt
            gy[j] = 0.5 * (om0 + self.omega) + self.rng.normal(0, self.sg, 3)
            ac[j] = F / self.m + self.rng.normal(0, self.sa, 3)
        self.t_us += 4000
        return gy, ac, cmd

    def tilt_deg(self):
        R = quat_to_dcm(self.q)
        return math.degrees(math.acos(max(-1, min(1, R[2, 2]))))


class MiniPlant:
    """TruthHex dressed as a plant: SensorFrames out (IMU, mag, baro, delayed GPS, motor
    commands, a hover target), OverrideCommands in. For loop tests before/without sitl_plant."""

    def __init__(self, af, rng, hover_N_m=(0.0, 0.0, -3.0), disturbance_Nm=0.0):
        from hexcore.frames import LocalProjection, earth_field_N_gauss

        from .synth import HOME

        self.sim = TruthHex(af, rng, disturbance_Nm=disturbance_Nm)
        self.sim.pos = np.array(hover_N_m, float)
        self.af, self.rng = af, rng
        self.home = HOME
        self.proj = LocalProjection(HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
        s = af.sensors
        self.m_N = earth_field_N_gauss(s.mag.field_intensity_gauss, s.mag.inclination_deg,
                                       s.mag.declination_deg)
        self.target = np.array(hover_N_m, float)
        self.override = False
        self.ov_cmd = None
        self.gps_q = []
        self.k = 0
        self.fault_time_us = -1

    def fail(self, motor, kind="off", eff=0.0):
        self.sim.fail(motor, kind, eff)
        self.fault_time_us = self.sim.t_us

    def apply(self, ans):
        if ans.engage:
            self.override = True
        if ans.release:
            self.override = False
        if self.override and ans.command is not None:
            self.ov_cmd = np.asarray(ans.command, float)

    def tick(self):
        from hexcore.messages import (
            BaroSample,
            GpsFix,
            ImuSample,
            MagSample,
            MotorOutputs,
            PathTarget,
            SensorFrame,
        )

        sim = self.sim
        if self.override and self.ov_cmd is not None:
            sim._control = lambda: None
            sim.cmd = self.ov_cmd.copy()
        t0 = sim.t_us
        gy, ac, cmd = sim.tick()
        imus = [ImuSample(t0 + 1000 * (j + 1), gy[j], ac[j]) for j in range(4)]
        t = sim.t_us
        self.k += 1
        s = self.af.sensors
        R = quat_to_dcm(sim.q)
        fr = SensorFrame(time_us=t, imu=imus, home=self.home, armed=True,
                         override_engaged=self.override)
        fr.motors = MotorOutputs(t, cmd, "override" if self.override else "autopilot")
        fr.target = PathTarget(t, "hold", pos_N_m=self.target.copy(), vel_N_m_s=np.zeros(3),
                               yaw_rad=0.0)
        if self.k % 3 == 0:
            fr.mag = MagSample(t, R.T @ self.m_N + self.rng.normal(0, s.mag.noise_gauss, 3))
        if self.k % 5 == 0:
            fr.baro = BaroSample(t, self.home.alt_m - sim.pos[2] + self.rng.normal(0, 0.1),
                                 1000.0, 20.0)
        if self.k % 25 == 0:
            p = sim.pos + self.rng.normal(0, 0.05, 3)
            lat, lon, alt = self.proj.to_geodetic(*p)
            self.gps_q.append((t + 110_000, GpsFix(t, 3, lat, lon, alt,
                                                   sim.vel + self.rng.normal(0, 0.05, 3),
                                                   0.5, 0.8, 0.1, 12)))
        if self.gps_q and self.gps_q[0][0] <= t:
            fr.gps = self.gps_q.pop(0)[1]
        return fr
