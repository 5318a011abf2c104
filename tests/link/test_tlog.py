"""The .tlog writer: readable by pymavlink's tlog reader, signatures and keys stripped."""

from __future__ import annotations

import os
import subprocess
import sys

from hexcore.mavframe import sign_frame
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec
from sitl_plant.link.tlog import TlogWriter

KEY = b"\xa5" * 32


def test_tlog_round_trip_with_pymavlink_reader(tmp_path):
    path = tmp_path / "run.tlog"
    start = 1_700_000_000_000_000
    mav = new_codec(1, 1)
    hb = M.MAVLink_heartbeat_message(13, 12, 0, 0, 4, 3).pack(mav)
    imu = M.MAVLink_highres_imu_message(4000, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0, 0, 0, 0, 0,
                                        0, 0, 0x3F, 0).pack(mav)
    signed = sign_frame(
        M.MAVLink_set_actuator_control_target_message(4000, 0, 1, 1, [0.25] * 8).pack(
            new_codec(1, 191)), KEY, 0, 42)
    with TlogWriter(path, start) as t:
        t.write(0, hb)
        t.write(4000, imu)
        t.write(8000, signed)
    data = path.read_bytes()
    assert KEY not in data and signed[-6:] not in data

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="common")
    msgs = []
    while True:
        m = log.recv_match()
        if m is None:
            break
        msgs.append(m)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "HIGHRES_IMU",
                                            "SET_ACTUATOR_CONTROL_TARGET"]
    assert [round(m._timestamp * 1e6) for m in msgs] == [start, start + 4000, start + 8000]
    assert msgs[1].zacc == -9.8 or abs(msgs[1].zacc + 9.8) < 1e-6
    assert msgs[2].controls[0] == 0.25
    assert not msgs[2]._signed


def test_mavlogdump_reads_it(tmp_path):
    path = tmp_path / "x.tlog"
    mav = new_codec(1, 1)
    with TlogWriter(path, 1_700_000_000_000_000) as t:
        for i in range(3):
            t.write(i * 1000, M.MAVLink_system_time_message(0, i).pack(mav))
    tool = os.path.join(os.path.dirname(sys.executable), "mavlogdump.py")
    r = subprocess.run([sys.executable, tool, "--types", "SYSTEM_TIME", str(path)],
                       capture_output=True, text=True, env={**os.environ, "MAVLINK20": "1"},
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("SYSTEM_TIME") == 3
