"""Sensor faults (issue 18): each fault's effect on what the sensors deliver, hand-derived.

GPS off/nofix/stuck/glitch (+drift), baro and mag off/stuck, accel/gyro stuck and noise; the
--fail parser; the truth log's fault columns; fault noise never shifts the other streams.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.errors import ConfigError
from hexcore.sensorfaults import FAULT_CODES, TRUTH_COLUMNS
from sitl_plant.config import SensorFaultSpec
from sitl_plant.vehicle import MAV_RESULT, PlantConfig, Vehicle


def _run(v, seconds):
    return [v.tick() for _ in range(int(round(seconds / v.tick_dt_s)))]


def _quiet(hexa, *faults, **kw):
    """On the ground at rest, no sensor noise: every reading is hand-derivable."""
    return Vehicle(hexa, PlantConfig(sensor_noise=False, sensor_faults=tuple(faults), **kw))


def _ned(v, fix):
    return np.array(v.projection.to_ned(fix.lat_deg, fix.lon_deg, fix.alt_m))


@pytest.mark.parametrize("bearing", [0.0, 90.0, 225.0])
def test_gps_glitch_offsets_every_fix_by_exactly_n_metres(hexa, bearing):
    v = _quiet(hexa, SensorFaultSpec("gps", 1.0, "glitch", 50.0, bearing_deg=bearing))
    fixes = [f.gps for f in _run(v, 2.0) if f.gps is not None]
    # a fault due at 1 s acts from the tick starting at 1 s: the fix measured at exactly 1 s
    # belongs to the tick before
    before = [_ned(v, g) for g in fixes if g.time_us <= 1_000_000]
    after = [_ned(v, g) for g in fixes if g.time_us > 1_000_000]
    assert len(before) >= 9 and len(after) >= 8
    b = math.radians(bearing)
    for p in before:
        assert np.allclose(p, 0.0, atol=1e-6)
    for p in after:  # the vehicle sits at the origin: the fix is the offset
        assert np.allclose(p, [50 * math.cos(b), 50 * math.sin(b), 0.0], atol=1e-6)
    assert v.truth.gps_offset_N_m == pytest.approx((50 * math.cos(b), 50 * math.sin(b)))
    assert np.allclose(v.truth.pos_N_m, 0.0, atol=1e-9)  # the truth does not move


def test_gps_glitch_drift_grows_at_its_rate(hexa):
    v = _quiet(hexa, SensorFaultSpec("gps", 1.0, "glitch", 2.0, drift_m_s=0.5))
    fixes = [f.gps for f in _run(v, 4.0) if f.gps is not None and f.gps.time_us > 1_000_000]
    for g in fixes:  # offset = jump + rate · (time of validity − start)
        assert _ned(v, g)[0] == pytest.approx(2.0 + 0.5 * (g.time_us * 1e-6 - 1.0), abs=1e-6)
    assert len(fixes) >= 25


def test_gps_off_sends_nothing_nofix_sends_fix_type_1_and_ok_repairs(hexa):
    v = _quiet(hexa, SensorFaultSpec("gps", 1.0, "off"), SensorFaultSpec("gps", 2.0, "nofix"),
               SensorFaultSpec("gps", 3.0, "ok"))
    fixes = [f.gps for f in _run(v, 4.0) if f.gps is not None]
    t = np.array([g.time_us for g in fixes])
    # measured up to 1 s: still delivered (latency); none measured in (1, 2] s
    assert t[t <= 1_000_000].size == 10 and not np.any((t > 1_000_000) & (t <= 2_000_000))
    nofix = [g for g in fixes if 2_000_000 < g.time_us <= 3_000_000]
    assert len(nofix) == 10 and all(g.fix_type == 1 for g in nofix)
    back = [g for g in fixes if g.time_us > 3_000_000]
    assert back and all(g.fix_type == 3 for g in back)
    kinds = [(e.data["unit"], e.data["kind"]) for e in v.events if e.kind == "sensor_fault"]
    assert kinds == [("gps", "off"), ("gps", "nofix"), ("gps", "ok")]


def test_stuck_gps_baro_mag_repeat_the_last_value_with_new_times(hexa):
    v = Vehicle(hexa, PlantConfig(sensor_faults=(SensorFaultSpec("gps", 1.0, "stuck"),
                                                 SensorFaultSpec("baro", 1.0, "stuck"),
                                                 SensorFaultSpec("mag", 1.0, "stuck"))), seed=3)
    frames = _run(v, 2.0)
    late = [f for f in frames if f.time_us > 1_200_000]
    gps = [f.gps for f in late if f.gps is not None]
    baro = [f.baro for f in late if f.baro is not None]
    mag = [f.mag for f in late if f.mag is not None]
    assert len(gps) >= 7 and len(baro) >= 35 and len(mag) >= 70
    assert len({(g.lat_deg, g.lon_deg, g.alt_m) for g in gps}) == 1
    assert len({b.pressure_alt_m for b in baro}) == 1
    assert len({tuple(m.field_B_gauss) for m in mag}) == 1
    assert len({b.time_us for b in baro}) == len(baro)  # re-stamped, not resent
    early = [f.baro.pressure_alt_m for f in frames if f.baro is not None and f.time_us <= 1_000_000]
    assert len(set(early)) == len(early)  # noise on: healthy readings all differ
    assert baro[0].pressure_alt_m == early[-1]  # the last good one is what sticks


def test_baro_and_mag_off_deliver_nothing(hexa):
    v = _quiet(hexa, SensorFaultSpec("baro", 0.5, "off"), SensorFaultSpec("mag", 0.5, "off"))
    frames = _run(v, 1.0)
    assert all(f.baro is None and f.mag is None for f in frames if f.time_us > 500_000)
    assert any(f.baro is not None for f in frames if f.time_us <= 500_000)


@pytest.mark.parametrize("unit,sigma", [("accel", 0.5), ("gyro", 0.05)])
def test_imu_noise_adds_white_noise_of_the_given_sigma(hexa, unit, sigma):
    v = _quiet(hexa, SensorFaultSpec(unit, 0.0, "noise", sigma))
    frames = _run(v, 5.0)
    s = np.array([getattr(x, "accel_B_m_s2" if unit == "accel" else "gyro_B_rad_s")
                  for f in frames[10:] for x in f.imu])
    # at rest without sensor noise the reading is constant: what varies is the fault's noise
    assert np.std(s, axis=0) == pytest.approx(np.full(3, sigma), rel=0.05)
    other = np.array([getattr(x, "gyro_B_rad_s" if unit == "accel" else "accel_B_m_s2")
                      for f in frames[10:] for x in f.imu])
    assert np.std(other, axis=0).max() < 1e-9


@pytest.mark.parametrize("unit,col", [("accel", "accel_B_m_s2"), ("gyro", "gyro_B_rad_s")])
def test_imu_stuck_holds_the_last_sample(hexa, unit, col):
    v = Vehicle(hexa, PlantConfig(sensor_faults=(SensorFaultSpec(unit, 0.5, "stuck"),)), seed=2)
    frames = _run(v, 1.0)
    before = [getattr(x, col) for f in frames if f.time_us <= 500_000 for x in f.imu]
    after = np.array([getattr(x, col) for f in frames if f.time_us > 500_000 for x in f.imu])
    assert len(after) == 500
    assert np.all(after == before[-1])
    assert np.std(np.array(before), axis=0).min() > 0  # it was noisy before


def test_faults_do_not_shift_the_other_noise_streams(hexa):
    a = Vehicle(hexa, seed=5)
    b = Vehicle(hexa, PlantConfig(sensor_faults=(SensorFaultSpec("gps", 0.3, "glitch", 20.0),
                                                 SensorFaultSpec("gyro", 0.3, "noise", 0.1))),
                seed=5)
    fa, fb = _run(a, 1.0), _run(b, 1.0)
    ba = [f.baro.pressure_alt_m for f in fa if f.baro is not None]
    bb = [f.baro.pressure_alt_m for f in fb if f.baro is not None]
    assert ba == bb
    assert np.array_equal(fa[-1].imu[-1].accel_B_m_s2, fb[-1].imu[-1].accel_B_m_s2)


def test_inject_sensor_failure_now_validates_and_logs(hexa):
    v = Vehicle(hexa, seed=1)
    _run(v, 0.1)
    assert v.inject_sensor_failure("gps", "glitch", 12.0).ok
    assert v.sensor_faults == {"gps": "glitch"}
    (ev,) = [e for e in v.events if e.kind == "sensor_fault"]
    assert ev.time_us == v.time_us and ev.data["jump_m"] == 12.0
    assert v.inject_sensor_failure("gps", "glitch").ok  # param SIM_GPS_GLT_M (50 m)
    assert v.truth.gps_offset_N_m == pytest.approx((50.0, 0.0))
    r = v.inject_sensor_failure("gps", "glitch", float("nan"))
    assert r.result == MAV_RESULT.DENIED and "finite" in r.reason
    assert v.inject_sensor_failure("accel", "off").result == MAV_RESULT.UNSUPPORTED
    assert v.inject_sensor_failure("lidar", "off").result == MAV_RESULT.UNSUPPORTED
    r = v.inject_sensor_failure("gps", "off", check_enabled=True)
    assert r.result == MAV_RESULT.DENIED and "SYS_FAILURE_EN" in r.reason
    assert v.inject_sensor_failure("gps", "ok").ok and v.sensor_faults == {}


def test_truth_log_columns_carry_the_faults(hexa, tmp_path):
    from mission.logs import read_truth
    from sitl_plant.link.truthlog import TruthLogWriter

    v = _quiet(hexa, SensorFaultSpec("gps", 0.5, "glitch", 30.0, bearing_deg=90.0),
               SensorFaultSpec("baro", 0.7, "stuck"))
    w = TruthLogWriter(tmp_path, hexa.n_rotors)
    for _ in range(250):
        f = v.tick()
        w.maybe_write(v.truth, f)
    w.close()
    import csv

    rows = list(csv.DictReader(open(tmp_path / "truth.csv")))
    assert set(TRUTH_COLUMNS) <= set(rows[0])
    t = np.array([float(r["t_s"]) for r in rows])

    class _At(dict):
        def __getitem__(self, when):
            return rows[int(np.argmin(np.abs(t - when)))]

    by_t = _At()
    assert by_t[0.4]["fault_gps"] == "0" and by_t[0.6]["fault_gps"] == str(FAULT_CODES["glitch"])
    assert float(by_t[0.6]["gps_offset_e_m"]) == pytest.approx(30.0)
    assert by_t[0.6]["fault_baro"] == "0" and by_t[0.8]["fault_baro"] == str(FAULT_CODES["stuck"])
    read_truth(tmp_path)  # the reader still takes the file
    from mission.logs import read_sensor_faults

    iv = read_sensor_faults(tmp_path)
    assert set(iv) == {"gps", "baro"}
    ((a, b, k),) = iv["gps"]
    assert k == "glitch" and a == pytest.approx(0.5, abs=0.015) and b == pytest.approx(1.0, abs=0.015)
    assert iv["baro"][0][2] == "stuck" and iv["baro"][0][0] == pytest.approx(0.7, abs=0.015)


# ----------------------------------------------------------------------------- the parser
@pytest.mark.parametrize("text,want", [
    ("gps@20:off", [("gps", 20.0, "off", 0.0, 0.0, 0.0)]),
    ("gps@20", [("gps", 20.0, "off", 0.0, 0.0, 0.0)]),
    ("gps@20+30:off", [("gps", 20.0, "off", 0.0, 0.0, 0.0), ("gps", 50.0, "ok", 0.0, 0.0, 0.0)]),
    ("GPS@5:glitch:50", [("gps", 5.0, "glitch", 50.0, 0.0, 0.0)]),
    ("gps@5:glitch:0:0.5:90", [("gps", 5.0, "glitch", 0.0, 0.5, 90.0)]),
    ("baro@3:stuck", [("baro", 3.0, "stuck", 0.0, 0.0, 0.0)]),
    ("mag@3", [("mag", 3.0, "off", 0.0, 0.0, 0.0)]),
    ("accel@1:noise:0.8", [("accel", 1.0, "noise", 0.8, 0.0, 0.0)]),
    ("gyro@1:stuck", [("gyro", 1.0, "stuck", 0.0, 0.0, 0.0)]),
    ("gps@60:ok", [("gps", 60.0, "ok", 0.0, 0.0, 0.0)]),
])
def test_fail_parser_sensor_forms(hexa, text, want):
    from sitl_plant.link.cli import parse_fault

    got = [(f.unit, f.at_s, f.kind, f.magnitude, f.drift_m_s, f.bearing_deg)
           for f in parse_fault(text, hexa)]
    assert got == want


@pytest.mark.parametrize("text,msg", [
    ("gps@20:glitch", "glitch:JUMP_M"),
    ("gps@20:glitch:nan", "finite"),
    ("gps@20:glitch:0", "give a jump"),
    ("gps@20:noise:1", "unknown"),
    ("accel@20", "give the accel fault's kind"),
    ("accel@20:off", "unknown"),
    ("gyro@2:noise:0", "must be >"),
    ("gps@-1:off", "must be >="),
    ("gps@20+0:off", "duration"),
    ("gps@20+5:ok", "no duration"),
    ("lidar@3:off", "--fail motor"),
    ("baro@3:stuck:2", "expected baro@T"),
])
def test_fail_parser_rejects_with_one_line(hexa, text, msg):
    from sitl_plant.link.cli import parse_fault

    with pytest.raises(ConfigError) as e:
        parse_fault(text, hexa)
    assert msg in str(e.value) and "\n" not in str(e.value)


def test_fail_parser_still_takes_motors_and_splits(hexa):
    from sitl_plant.link.cli import parse_faults

    motors, sensors = parse_faults(["1@20", "gps@10+5:off", "2@15:partial:0.4"], hexa)
    assert [(f.motor, f.kind) for f in motors] == [(1, "off"), (2, "partial")]
    assert [(f.unit, f.kind, f.at_s) for f in sensors] == [("gps", "off", 10.0), ("gps", "ok", 15.0)]
