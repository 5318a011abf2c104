"""The airframe loader's physical and integrator bounds (hexcore.airframe.check_airframe).

Every unusable value is one AirframeError line naming the file and the key, in the Python API
and at every command-line entry point (exit status 2); the shipped airframes pass; the bounds
sit where docs/plant.md derives them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hexcore.airframe import (
    STEPS_PER_TIME_SCALE,
    builtin_airframe_path,
    builtin_airframes,
    check_airframe,
    load_airframe,
)
from hexcore.errors import AirframeError

HEX = builtin_airframe_path("hex-seed000").read_text()

# (text to replace, replacement, key the message must name); each is one bad value
BAD = [
    ("time_constant_s = 0.030", "time_constant_s = 0.0003", "motor.time_constant_s"),
    ("time_constant_s = 0.030", "time_constant_s = 0.0039", "motor.time_constant_s"),
    ("time_constant_s = 0.030", "time_constant_s = nan", "motor.time_constant_s"),
    ("mass_kg = 2.0", "mass_kg = 1e-9", "body.mass_kg"),
    ("mass_kg = 2.0", "mass_kg = 1e300", "body.mass_kg"),
    ("mass_kg = 2.0", "mass_kg = 60.0", "body.mass_kg"),
    ("mass_kg = 2.0", "mass_kg = inf", "body.mass_kg"),
    ("xx = 0.02973, yy = 0.02931, zz = 0.048315", "xx = 1e-12, yy = 1e-12, zz = 1e-12",
     "body.inertia_kg_m2"),
    ("xx = 0.02973, yy = 0.02931, zz = 0.048315", "xx = 300.0, yy = 300.0, zz = 500.0",
     "body.inertia_kg_m2"),
    ("zz = 0.048315", "zz = 0.5", "body.inertia_kg_m2"),
    ("drag_coefficient = [1.0, 1.0, 1.2]", "drag_coefficient = [1e300, 1.0, 1.2]",
     "aero.drag_coefficient[0]"),
    ("drag_area_m2 = [0.06, 0.06, 0.12]", "drag_area_m2 = [0.06, 0.06, 1e5]",
     "aero.drag_area_m2[2]"),
    ("air_density_kg_m3 = 1.225", "air_density_kg_m3 = 1e6", "aero.air_density_kg_m3"),
    ("drag_coefficient = [1.0, 1.0, 1.2]", "drag_coefficient = [1.0, -1.0, 1.2]",
     "aero.drag_coefficient"),
    ("yaw_damping_Nm_s_per_rad = 0.002", "yaw_damping_Nm_s_per_rad = 100.0",
     "aero.yaw_damping_Nm_s_per_rad"),
    ("rotor_drag_N_s_per_m_per_rpm = 1.5e-5", "rotor_drag_N_s_per_m_per_rpm = 0.1",
     "aero.rotor_drag_N_s_per_m_per_rpm"),
    ("rotor_inertia_kg_m2 = 6.0e-5", "rotor_inertia_kg_m2 = 0.01", "motor.rotor_inertia_kg_m2"),
    # a torqueless rotor slows with time scale J_r c/(2 kM ω_max) = 1e-8 × 0.1047/(2 × 4.38e-9
    # × 7000) = 17 µs: under the 4 ms RK4 bound (and J_r = 0 leaves the motor ODE undefined)
    ("rotor_inertia_kg_m2 = 6.0e-5", "rotor_inertia_kg_m2 = 1e-8", "motor.rotor_inertia_kg_m2"),
    ("rotor_inertia_kg_m2 = 6.0e-5", "rotor_inertia_kg_m2 = 0.0", "motor.rotor_inertia_kg_m2"),
    # the optional torque limit: a positive number above kM ω_max² = 0.2146 N m
    ("rotor_inertia_kg_m2 = 6.0e-5", "rotor_inertia_kg_m2 = 6.0e-5\ntorque_max_Nm = 0.0",
     "motor.torque_max_Nm"),
    ("rotor_inertia_kg_m2 = 6.0e-5", "rotor_inertia_kg_m2 = 6.0e-5\ntorque_max_Nm = -1.0",
     "motor.torque_max_Nm"),
    ("rotor_inertia_kg_m2 = 6.0e-5", "rotor_inertia_kg_m2 = 6.0e-5\ntorque_max_Nm = 0.2",
     "motor.torque_max_Nm"),
    ("rotor_inertia_kg_m2 = 6.0e-5", "rotor_inertia_kg_m2 = 6.0e-5\ntorque_max_Nm = nan",
     "motor.torque_max_Nm"),
    ("rotor_inertia_kg_m2 = 6.0e-5", "rotor_inertia_kg_m2 = 6.0e-5\ntorque_max_Nm = \"big\"",
     "motor.torque_max_Nm"),
    ("rotor_inertia_kg_m2 = 6.0e-5", "rotor_inertia_kg_m2 = 6.0e-5\ntorque_max_Nms = 1.0",
     "motor.torque_max_Nms"),
    ("brake_torque_max_Nm = 1.26", "brake_torque_max_Nm = -0.5", "motor.brake_torque_max_Nm"),
    ("brake_torque_max_Nm = 1.26", "brake_torque_max_Nm = inf", "motor.brake_torque_max_Nm"),
    ("omega_min_rpm = 1000.0", "omega_min_rpm = 5000.0", "motor.omega_min_rpm"),
    ("omega_max_rpm = 7000.0", "omega_max_rpm = 900.0", "motor.omega_max_rpm"),
    ("omega_max_rpm = 7000.0", "omega_max_rpm = 3000.0", "motor.omega_max_rpm"),
    ("omega_max_rpm = 7000.0", "omega_max_rpm = 1e200", "motor.omega_max_rpm"),
    ("gravity_m_s2 = 9.80665", "gravity_m_s2 = 0.0", "gravity_m_s2"),
    ("gravity_m_s2 = 9.80665", "gravity_m_s2 = 1e-6", "motor.omega_min_rpm"),
    ("km_Nm_per_rpm2 = 4.38e-9", "km_Nm_per_rpm2 = 1e-6", "rotor[1].km_Nm_per_rpm2"),
    ("kf_N_per_rpm2 = 1.79e-7", "kf_N_per_rpm2 = 0.0", "rotor[1].kf_N_per_rpm2"),
    ("position_B_m = [0.365, 0, 0.0]", "position_B_m = [1e6, 0, 0.0]", "rotor[1].position_B_m"),
    ("position_B_m = [0.365, 0, 0.0]", "position_B_m = [nan, 0, 0.0]",
     "rotor[1].position_B_m[0]"),
    ("rate_hz = 1000.0", "rate_hz = 300.0", "sensors.imu.rate_hz"),
    ("rate_hz = 100.0", "rate_hz = 500.0", "sensors.mag.rate_hz"),
    ("rate_hz = 250.0", "rate_hz = 1000.0", "sensors.rpm.rate_hz"),
    ("gyro_noise_density_rad_s_rthz = 3.394e-4", "gyro_noise_density_rad_s_rthz = 1e300",
     "sensors.imu.gyro_noise_density_rad_s_rthz"),
    ("gyro_noise_density_rad_s_rthz = 3.394e-4", "gyro_noise_density_rad_s_rthz = nan",
     "sensors.imu.gyro_noise_density_rad_s_rthz"),
    ("accel_bias_random_walk_m_s3_rthz = 6.0e-3", "accel_bias_random_walk_m_s3_rthz = 10.0",
     "sensors.imu.accel_bias_random_walk_m_s3_rthz"),
    ("noise_gauss = 0.004", "noise_gauss = -0.004", "sensors.mag.noise_gauss"),
    ("noise_m = 0.10", "noise_m = inf", "sensors.baro.noise_m"),
    ("horizontal_noise_m = 0.05", "horizontal_noise_m = 500.0", "sensors.gps.horizontal_noise_m"),
    ("velocity_noise_m_s = 0.05", "velocity_noise_m_s = 1e4", "sensors.gps.velocity_noise_m_s"),
    ("noise_fraction = 0.005", "noise_fraction = 1.5", "sensors.rpm.noise_fraction"),
    ("schema = 1", "schema = true", "schema"),
]


def _bad(tmp_path, old, new, name="bad.toml"):
    assert old in HEX, old
    p = tmp_path / name
    p.write_text(HEX.replace(old, new, 1))
    return p


@pytest.mark.parametrize("old,new,key", BAD, ids=[f"{k}={n.split('=', 1)[-1].strip()}"
                                                   for _, n, k in BAD])
def test_unusable_value_is_one_line_naming_file_and_key(tmp_path, old, new, key):
    p = _bad(tmp_path, old, new)
    with pytest.raises(AirframeError) as ei:
        load_airframe(p)
    msg = str(ei.value)
    assert msg.startswith(f"{p}: ") and "\n" not in msg
    assert key in msg.split(": ", 2)[1], msg  # the key is in the key field, not only the text


def test_torque_limit_is_optional_and_read_when_given(tmp_path):
    p = _bad(tmp_path, "rotor_inertia_kg_m2 = 6.0e-5", "rotor_inertia_kg_m2 = 6.0e-5\ntorque_max_Nm = 0.5")
    af = load_airframe(p)
    assert af.motor.torque_max_Nm == 0.5 and af.motor_torque_max_Nm == 0.5
    # just above the drag torque at top speed is allowed (it can still get there)
    p = _bad(tmp_path, "rotor_inertia_kg_m2 = 6.0e-5", "rotor_inertia_kg_m2 = 6.0e-5\ntorque_max_Nm = 0.215",
             name="b.toml")
    assert load_airframe(p).motor_torque_max_Nm == 0.215
    assert load_airframe("hex-seed000").motor.torque_max_Nm is None  # derived (docs/plant.md)
    # no braking key: seed 003's ESC (no braking torque)
    p = _bad(tmp_path, "brake_torque_max_Nm = 1.26\n", "", name="c.toml")
    assert load_airframe(p).motor.brake_torque_max_Nm == 0.0


def test_shipped_airframes_pass_every_bound():
    for name in builtin_airframes():
        af = load_airframe(name)
        check_airframe(af)  # again on the object, as the plant does


def test_non_utf8_and_unreadable_files(tmp_path):
    p = tmp_path / "latin1.toml"
    p.write_bytes(HEX.replace("Seed 000", "Seed 000 \xe9", 1).encode("latin-1"))
    with pytest.raises(AirframeError, match=r"latin1\.toml: not UTF-8 text \(byte 0x[0-9a-f]{2} at offset \d+\)"):
        load_airframe(p)
    d = tmp_path / "dir.toml"
    d.mkdir()
    with pytest.raises(AirframeError, match="no such airframe file"):
        load_airframe(d)


def test_motor_lag_bound_is_four_steps_of_the_rate_it_runs_at(tmp_path):
    assert STEPS_PER_TIME_SCALE == 4
    ok = _bad(tmp_path, "time_constant_s = 0.030", "time_constant_s = 0.004")
    assert load_airframe(ok).motor.time_constant_s == 0.004
    short = _bad(tmp_path, "time_constant_s = 0.030", "time_constant_s = 0.002", "short.toml")
    with pytest.raises(AirframeError, match=r"motor\.time_constant_s: .*1000 Hz plant"):
        load_airframe(short)
    # a plant integrating at 2 kHz takes the 2 ms lag (the bound follows the step) ...
    assert load_airframe(short, physics_rate_hz=2000.0).motor.time_constant_s == 0.002
    # ... and the plant checks the object again at the rate it is built for
    from sitl_plant.config import PlantConfig
    from sitl_plant.physics import Physics
    from sitl_plant.vehicle import Vehicle

    af = load_airframe(short, physics_rate_hz=2000.0)
    Physics(af, physics_rate_hz=2000.0)
    with pytest.raises(AirframeError, match=r"motor\.time_constant_s"):
        Physics(af)
    with pytest.raises(AirframeError, match=r"motor\.time_constant_s"):
        Vehicle(af, PlantConfig())
    Vehicle(str(short), PlantConfig(physics_rate_hz=2000.0))


def test_rk4_at_the_bound_reproduces_the_lag_and_diverges_below_its_limit(hexa):
    """The derivation: at τ = 4 steps the plant's motor step response is exact to 1.5e-5 of
    the step; RK4's amplification leaves the unit circle at dt/τ = 2.785."""
    from sitl_plant.physics import Physics

    tau = hexa.motor.time_constant_s
    rate = STEPS_PER_TIME_SCALE / tau  # 133.3 Hz: the 30 ms lag spans exactly 4 steps
    ph = Physics(hexa, physics_rate_hz=rate, imu_rate_hz=rate, imu_noise=False, aero=False,
                 gyroscopic=False)
    w0, w1 = 1000.0, 7000.0
    ph.reset(pos_N_m=(0, 0, -1e4), omega_rpm=np.full(6, w0), on_ground=False)
    ph.command_rpm(np.full(6, w1))
    out, _ = ph.advance(40)
    t = np.arange(1, 41) / rate
    exact = w1 + (w0 - w1) * np.exp(-t / tau)
    err = np.max(np.abs(out[:, 13] - exact)) / (w1 - w0)
    assert 1e-6 < err < 1.5e-5

    def amp(z):
        return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24

    assert abs(amp(-2.78)) < 1 < abs(amp(-2.79))
    assert abs(amp(-1.0) ** 1 - math.exp(-1.0)) > 7e-3  # τ = dt: 0.7 % off after one step


def test_code_built_airframe_is_checked_like_a_file(hexa):
    bad = dataclasses.replace(hexa, aero=dataclasses.replace(hexa.aero,
                                                             drag_coefficient=(1e300, 1, 1)))
    with pytest.raises(AirframeError, match=r"aero\.drag_coefficient\[0\]"):
        check_airframe(bad)
    bad = dataclasses.replace(hexa, motor=dataclasses.replace(hexa.motor,
                                                              time_constant_s=float("nan")))
    with pytest.raises(AirframeError, match=r"motor\.time_constant_s: must be finite"):
        check_airframe(bad)


# ----------------------------------------------------------------------------- the CLIs
def _main_error(capsys, argv):
    from hexftc.cli import main

    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2, (rc, err)
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


@pytest.mark.parametrize("old,new,key", BAD, ids=[f"{k}={n.split('=', 1)[-1].strip()}"
                                                   for _, n, k in BAD])
def test_cli_rejects_each_unusable_value_with_exit_2(tmp_path, capsys, old, new, key):
    p = _bad(tmp_path, old, new)
    err = _main_error(capsys, ["analyze", "--airframe", str(p)])
    assert err.startswith(f"hexftc analyze: error: {p}: ") and key in err


@pytest.mark.parametrize("argv", [
    ["sim", "--duration", "1"],
    ["plant", "--no-signing", "--duration", "0.1"],
    ["companion", "--no-signing", "--duration", "1"],
    ["mission", "circle"],
    ["run"],
    ["analyze"],
    ["gains", "--failed", "1"],
    ["reproduce", "seed000"],
], ids=lambda a: a[0])
def test_every_cli_that_takes_an_airframe_checks_it(tmp_path, capsys, argv):
    p = _bad(tmp_path, "time_constant_s = 0.030", "time_constant_s = 0.0003")
    err = _main_error(capsys, [*argv, "--airframe", str(p)])
    assert f"{p}: motor.time_constant_s: " in err


def test_harness_and_vehicle_check_the_airframe_they_are_given(tmp_path):
    from hexftc.harness import Harness
    from sitl_plant.vehicle import Vehicle

    p = _bad(tmp_path, "mass_kg = 2.0", "mass_kg = 1e-9")
    for make in (Harness, Vehicle):
        with pytest.raises(AirframeError, match=r"body\.mass_kg"):
            make(str(p))


def test_real_process_non_utf8_airframe_is_one_line(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe" + HEX.encode())
    hexftc = str(Path(sys.executable).with_name("hexftc"))
    r = subprocess.run([hexftc, "sim", "--airframe", str(p), "--duration", "1"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip() == (f"hexftc sim: error: {p}: not UTF-8 text (byte 0xff at offset "
                                f"0); an airframe file is TOML")
