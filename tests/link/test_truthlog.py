"""The truth log: 100 Hz truth.csv rows and one JSON line per plant event."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from sitl_plant.link.truthlog import TruthLogWriter
from sitl_plant.vehicle import PlantEvent, Vehicle


def test_rows_at_100_hz_with_the_contract_columns(tmp_path):
    v = Vehicle(seed=3)
    w = TruthLogWriter(tmp_path, v.airframe.n_rotors)
    v.arm()
    v.takeoff(3.0)
    for _ in range(250):  # 1 s of 4 ms ticks
        f = v.tick()
        w.maybe_write(v.truth, f)
    w.close()
    rows = list(csv.DictReader(open(tmp_path / "truth.csv")))
    assert len(rows) == 101  # one per 10 ms window of (0, 1] s, the first at 4 ms
    t = np.array([float(r["t_s"]) for r in rows])
    assert np.allclose(np.diff(t), 0.01, atol=0.0041)  # one row per 10 ms, on tick times
    for c in ("pos_n_m", "vel_d_m_s", "q_w", "roll_deg", "yaw_deg", "p_rad_s", "omega1_rpm",
              "omega6_rpm", "cmd1", "cmd6", "override", "wind_n_m_s"):
        assert c in rows[0]
    last = rows[-1]
    assert float(last["pos_d_m"]) == pytest.approx(v.truth.pos_N_m[2], abs=0.05)
    assert float(last["omega3_rpm"]) == pytest.approx(v.truth.omega_rpm[2], rel=0.05)


def test_events_keep_their_kind_and_a_fault_kind_becomes_type(tmp_path):
    w = TruthLogWriter(tmp_path, 6)
    w.event(PlantEvent(1_500_000, "fault", {"motor": 2, "kind": "off", "omega_rpm": 4200.0}))
    w.event(PlantEvent(2_000_000, "crash", {"reason": "tilt", "pos_N_m": np.array([1.0, 2, 3])}))
    w.close()
    recs = [json.loads(x) for x in open(tmp_path / "events.jsonl")]
    assert recs[0] == {"t_s": 1.5, "kind": "fault", "motor": 2, "type": "off",
                       "omega_rpm": 4200.0}
    assert recs[1]["kind"] == "crash" and recs[1]["pos_N_m"] == [1.0, 2.0, 3.0]


def test_the_header_is_the_schemas_and_every_row_fills_it(tmp_path):
    from hexcore.wire import truth_schema as ts

    v = Vehicle(seed=3)
    n = v.airframe.n_rotors
    w = TruthLogWriter(tmp_path, n)
    v.arm()
    for _ in range(10):
        f = v.tick()
        if w.due(v.truth.time_us):
            w.maybe_write(v.truth, f)
            tr = v.truth  # what the last row holds
    w.close()
    lines = (tmp_path / ts.TRUTH_FILE).read_text().splitlines()
    header = lines[0].split(",")
    assert header == ts.columns(n)
    assert all(len(x.split(",")) == len(header) for x in lines[1:]) and len(lines) > 2
    assert {ts.unit(c) for c in header} >= {"s", "m", "m/s", "deg", "rpm", "1", "N m", "code"}
    row = dict(zip(header, map(float, lines[-1].split(",")), strict=True))
    # values sit under their own names (a row assembled out of the schema's order fails here)
    assert row[ts.omega_column(n)] == pytest.approx(tr.omega_rpm[n - 1], rel=1e-5)
    assert row[ts.torque_column(1)] == pytest.approx(tr.motor_torque_Nm[0], rel=1e-5, abs=1e-9)
    assert row[ts.QUAT[0]] == pytest.approx(tr.q_NB[0], rel=1e-5)
    assert row[ts.SHAFT[0]] == pytest.approx(tr.shaft_power_W, rel=1e-5, abs=1e-9)
    with pytest.raises(KeyError):
        ts.unit("no_such_column")
