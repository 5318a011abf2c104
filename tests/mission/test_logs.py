"""Readers of the plant's truth log and tlog, against files written the way the plant writes them."""

from __future__ import annotations

import json
import os
import struct
from types import SimpleNamespace

import numpy as np
import pytest

from mission.logs import (
    companion_status_from_events,
    read_companion_status,
    read_events,
    read_mission_telemetry,
    read_truth,
)

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from sitl_plant.link.truthlog import TruthLogWriter  # noqa: E402


def test_truth_log_as_the_plant_writes_it(tmp_path):
    w = TruthLogWriter(tmp_path, n_motors=6)
    for k in range(0, 300):
        t_us = k * 4000  # 250 Hz ticks → 100 Hz rows
        truth = SimpleNamespace(time_us=t_us, pos_N_m=np.array([0.01 * k, 0.0, -1.0]),
                                vel_N_m_s=np.array([2.5, 0.0, 0.0]), q_NB=np.array([1.0, 0, 0, 0]),
                                omega_B_rad_s=np.zeros(3), omega_rpm=np.full(6, 4273.4),
                                wind_N_m_s=np.zeros(3))
        frame = SimpleNamespace(motors=SimpleNamespace(command=np.full(6, 0.55),
                                                       source="override" if k > 150 else "autopilot"))
        w.maybe_write(truth, frame)
    w.event(SimpleNamespace(time_us=500_000, kind="fault", data={"motor": 1, "type": "off"}))
    w.event(SimpleNamespace(time_us=520_000, kind="companion_status",
                            data={"name": "FTC_DET_US", "value": 520000}))
    w.event(SimpleNamespace(time_us=530_000, kind="companion_status",
                            data={"name": "FTC_FAILED", "value": 1}))
    w.close()
    with open(tmp_path / "truth.csv", "a") as f:
        f.write("garbage,row\n")  # a truncated last line (crash, Ctrl-C)
    tr, skipped = read_truth(tmp_path)
    assert skipped == 1
    assert len(tr) == 300 * 4 // 10
    # 100 Hz rows on a 4 ms tick: spacings of 8 and 12 ms, 10 ms on average.
    assert np.mean(np.diff(tr.t_s)) == pytest.approx(0.01, abs=2e-4)
    assert set(np.round(np.diff(tr.t_s), 6)) <= {0.008, 0.012}
    assert tr.omega_rpm.shape == (len(tr), 6) and tr.cmd.shape == (len(tr), 6)
    assert tr.omega_rpm[0, 0] == pytest.approx(4273.4)
    assert tr.override[0] == 0 and tr.override[-1] == 1
    np.testing.assert_allclose(tr.vel_N_m_s[:, 0], 2.5)
    events, bad = read_events(tmp_path)
    assert bad == 0 and [e.kind for e in events] == ["fault", "companion_status", "companion_status"]
    assert events[0].data == {"motor": 1, "type": "off"} and events[0].t_s == pytest.approx(0.5)
    c = companion_status_from_events(events)
    assert c.detection_s == pytest.approx(0.52) and c.failed_motors == [1]


def _record(f, ts_us, msg, src_comp, mav):
    mav.srcComponent = src_comp
    buf = msg.pack(mav)
    f.write(struct.pack(">Q", ts_us) + buf)


def test_companion_status_from_a_tlog(tmp_path):
    start_us = 1_700_000_000_000_000
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    path = tmp_path / "plant.tlog"
    with open(path, "wb") as f:
        _record(f, start_us + 1_000_000, mavlink.MAVLink_system_time_message(start_us + 1_000_000, 1000), 1, mav)
        _record(f, start_us + 2_000_000, mavlink.MAVLink_heartbeat_message(13, 12, 0, 0, 4, 3), 1, mav)
        # The companion's status, as forwarded (its own ids), the text logged on two links.
        _record(f, start_us + 10_530_000, mavlink.MAVLink_named_value_int_message(10530, b"FTC_DET_US", 10_480_000), 191, mav)
        _record(f, start_us + 10_530_000, mavlink.MAVLink_named_value_int_message(10530, b"FTC_FAILED", 1), 191, mav)
        for _ in range(2):
            _record(f, start_us + 10_500_000, mavlink.MAVLink_statustext_message(2, b"motor 1 failed", 0, 0), 191, mav)
        _record(f, start_us + 11_000_000, mavlink.MAVLink_statustext_message(6, b"autopilot text", 0, 0), 1, mav)
        f.write(b"\x00\x01\x02")  # a truncated tail
    log = read_companion_status(path)
    assert log.detection_s == pytest.approx(10.48)
    assert log.failed_motors == [1]
    assert log.statustexts == [(pytest.approx(10.5), 2, "motor 1 failed")]
    assert {n for _, n, _ in log.values} == {"FTC_DET_US", "FTC_FAILED"}


def test_events_with_bad_lines_are_skipped(tmp_path):
    (tmp_path / "events.jsonl").write_text(
        json.dumps({"t_s": 2.0, "kind": "crash"}) + "\n{not json\n"
        + json.dumps({"t_s": 1.0, "kind": "fault", "motor": 2}) + "\n" + json.dumps({"kind": "x"}) + "\n"
        + json.dumps({"t_s": 3.0, "kind": "off", "motor": 1, "source": "command"}) + "\n")
    ev, bad = read_events(tmp_path)
    assert bad == 2 and [e.kind for e in ev] == ["fault", "crash", "fault"] and ev[0].data == {"motor": 2}
    assert ev[2].data == {"motor": 1, "source": "command", "type": "off"}


def test_mission_telemetry(tmp_path):
    assert read_mission_telemetry(tmp_path) is None
    rows = ["t_s,n_m,e_m,d_m,vn_m_s,ve_m_s,vd_m_s,roll_deg,pitch_deg,yaw_deg"]
    rows += [f"{0.1 * k},{k},0,-20,1,0,0,1,2,3" for k in range(5)]
    (tmp_path / "telemetry.csv").write_text("\n".join(rows) + "\n")
    tr = read_mission_telemetry(tmp_path)
    assert len(tr) == 5 and tr.euler_deg[0].tolist() == [1, 2, 3]


def test_the_mission_watch_joins_long_statustexts_per_sender():
    """VehicleWatch reassembles MAVLink 2 chunks (id/chunk_seq) as MAVSDK's own handler does."""
    import asyncio
    import json

    from hexcore.statustext import chunks
    from mission.common import VehicleWatch

    long_text = "INJECT_FAILURE: motor 9 out of range 1..6 (this airframe has six motors)"
    frames = [(1, 1, {"severity": 4, "text": c.decode(), "id": 5, "chunk_seq": i})
              for i, c in enumerate(chunks(long_text))]
    frames.insert(1, (1, 191, {"severity": 6, "text": "FTC: motor 1 failed", "id": 0,
                               "chunk_seq": 0}))

    class Direct:
        async def subscribe_message(self, name):
            assert name == "STATUSTEXT"
            for sysid, compid, f in frames:
                yield SimpleNamespace(system_id=sysid, component_id=compid,
                                      fields_json=json.dumps(f))

    w = VehicleWatch(system=None)
    w._direct = Direct()
    heard = []
    w.on_text(heard.append)
    asyncio.run(w._watch_texts())
    assert [(src, text) for _, _, src, text in w.texts] == [
        ("companion", "FTC: motor 1 failed"), ("autopilot", long_text)]
    assert heard == w.texts and w.texts[1][1] == 4


def test_the_mission_watch_decodes_the_companions_own_status_values():
    """companion/link.py encodes the FTC_* values, mission/common.py decodes them: one table."""
    import asyncio
    import json

    from companion.link import status_messages
    from hexcore.messages import CompanionStatus
    from mission.common import VehicleWatch

    st = CompanionStatus(time_us=5_000_000, state="landing", failed_motors=(2, 5),
                         detection_time_us=4_200_000, failure_class="yaw-relaxed",
                         strategy="lqr-yaw-held", saturation=0.25, nav="gps-rejected")
    msgs = status_messages(st, st.time_us, reengagements=3)
    msgs.append(msgs[0].__class__(0, b"OTHER", 7))  # not the companion's: ignored

    class Direct:
        async def subscribe_message(self, name):
            for m in msgs:
                if m.get_type() == name:
                    f = {"name": m.name.decode() if isinstance(m.name, bytes) else m.name,
                         "value": m.value}
                    yield SimpleNamespace(system_id=1, component_id=191,
                                          fields_json=json.dumps(f))

    w = VehicleWatch(system=None)
    w._direct = Direct()
    asyncio.run(w._watch_named_int())
    asyncio.run(w._watch_named_float())
    c = w.companion
    assert (c.state_name, c.class_name, c.strategy_name, c.nav_name) == (
        "landing", "yaw-relaxed", "lqr-yaw-held", "gps-rejected")
    assert c.failed_motors == [2, 5] and c.detection_us == 4_200_000
    assert c.reengagements == 3 and c.saturation == 0.25
