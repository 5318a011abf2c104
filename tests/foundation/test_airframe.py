import re
from pathlib import Path

import numpy as np
import pytest

from hexcore.airframe import builtin_airframe_path, builtin_airframes, load_airframe
from hexcore.errors import AirframeError

HEX = builtin_airframe_path("hex-seed000").read_text()


def write(tmp_path, text, name="af.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_builtin_airframes_load():
    assert {"hex-seed000", "quad-seed000", "octo-seed000"} <= set(builtin_airframes())
    for name in builtin_airframes():
        af = load_airframe(name)
        assert af.n_rotors in (4, 6, 8, 16)  # 16: seed 003 vehicle A
        assert af.thrust_to_weight > 1.5


def test_seed000_table4_values(hexa):
    assert hexa.mass_kg == 2.0
    assert np.allclose(np.diag(hexa.body.inertia_B_kg_m2), [0.02973, 0.02931, 0.048315])
    assert hexa.gravity_m_s2 == 9.80665
    assert np.allclose(hexa.kf_N_per_rpm2, 1.79e-7)
    assert np.allclose(hexa.km_Nm_per_rpm2, 4.38e-9)
    assert np.allclose(np.hypot(*hexa.positions_B_m[:, :2].T), 0.365)
    # rotor i at azimuth (i-1)*60 deg clockwise from the nose seen from above: from +x to +y
    az = np.degrees(np.arctan2(hexa.positions_B_m[:, 1], hexa.positions_B_m[:, 0])) % 360
    assert np.allclose(az, [0, 60, 120, 180, 240, 300])
    assert [r.spin for r in hexa.rotors] == ["cw", "ccw"] * 3
    assert 2.0 <= hexa.thrust_to_weight <= 3.0


def test_loads_from_path_and_any_directory(tmp_path, monkeypatch):
    p = write(tmp_path, HEX)
    monkeypatch.chdir(tmp_path)
    assert load_airframe(str(p)).n_rotors == 6
    assert load_airframe("hex-seed000").n_rotors == 6


@pytest.mark.parametrize(
    "old,new,pattern",
    [
        ("mass_kg = 2.0", "mass_kg = -2.0", r"body\.mass_kg: must be > 0 \(got -2\.0\)"),
        ("mass_kg = 2.0", "mass_kg = 2.0\nwingspan_m = 3", r"body\.wingspan_m: unknown key"),
        ("time_constant_s = 0.030", "time_constant_s = 0.0", r"motor\.time_constant_s: must be > 0"),
        ("omega_max_rpm = 7000.0", "omega_max_rpm = 900.0", r"motor\.omega_max_rpm: must exceed"),
        ("xx = 0.02973", "xx = -0.02973", r"inertia_kg_m2\.xx: must be > 0"),
        ('spin = "ccw"', 'spin = "left"', r'rotor\[2\]\.spin: must be "cw" or "ccw"'),
        ("mass_kg = 2.0", 'mass_kg = "two"', r"body\.mass_kg: must be a number"),
        ("rate_hz = 1000.0", "rate_hz = 1000.0\nfoo = 1", r"sensors\.imu\.foo: unknown key"),
        ("omega_max_rpm = 7000.0", "omega_max_rpm = 3000.0", r"cannot hover"),
        ("schema = 1", "schema = 7", r"schema: unsupported schema version"),
    ],
)
def test_validation_errors_name_file_key_and_problem(tmp_path, old, new, pattern):
    assert old in HEX
    p = write(tmp_path, HEX.replace(old, new, 1))
    with pytest.raises(AirframeError, match=pattern) as ei:
        load_airframe(p)
    assert str(p) in str(ei.value)


def test_duplicate_rotor_position_rejected(tmp_path):
    text = HEX.replace("position_B_m = [-0.365, 0, 0.0]", "position_B_m = [0.365, 0, 0.0]")
    assert text != HEX
    with pytest.raises(AirframeError, match=r"rotor\[4\]\.position_B_m: duplicates the position of rotor\[1\]"):
        load_airframe(write(tmp_path, text))


def test_missing_key_and_bad_toml(tmp_path):
    with pytest.raises(AirframeError, match=r"motor\.omega_min_rpm: missing"):
        load_airframe(write(tmp_path, re.sub(r"omega_min_rpm = .*\n", "", HEX)))
    with pytest.raises(AirframeError, match="not valid TOML"):
        load_airframe(write(tmp_path, "name = [", "bad.toml"))
    with pytest.raises(AirframeError, match="no such airframe"):
        load_airframe("no-such-frame")
    with pytest.raises(AirframeError, match="no such airframe file"):
        load_airframe(Path(tmp_path) / "missing.toml")


def test_check_motor_numbers(hexa):
    assert hexa.check_motor_numbers([4, 1]) == (1, 4)
    with pytest.raises(AirframeError, match="out of range"):
        hexa.check_motor_numbers([7])
    with pytest.raises(AirframeError, match="given twice"):
        hexa.check_motor_numbers([2, 2])
    with pytest.raises(AirframeError, match="not an integer"):
        hexa.check_motor_numbers([1.5])
