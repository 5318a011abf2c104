"""A MAVProxy session under tmux, as a PX4 SITL user runs one, and pymavlink's log tools.

MAVProxy (1.8.75, ``pip install '.[gcs]'``) connects to the plant's GCS link and is typed at
through tmux: connect (parameters downloaded, no FTP timeout, no spurious fence breach), param
set, arm, take-off by ``long`` command, mission upload from a QGC WPL file, ``land`` (MAVProxy
sends DO_LAND_START: the mission's landing sequence is flown), landed and auto-disarmed. The
session is skipped, saying why, where MAVProxy or tmux is not installed.

The plant's tlog of that session (and of an in-process run) must read cleanly with
``mavloss`` (0 % loss), ``mavflightmodes`` and ``mavlogdump``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.link.plantproc import PlantProcess

BIN = Path(sys.executable).parent
MAVPROXY = shutil.which("mavproxy.py", path=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
TMUX = shutil.which("tmux")
ENV = {**os.environ, "MAVLINK20": "1"}

WPL = """QGC WPL 110
0\t1\t3\t22\t0\t0\t0\t0\t0\t0\t5\t1
1\t0\t3\t16\t0\t0\t0\t0\t47.397832\t8.545594\t5\t1
2\t0\t2\t189\t0\t0\t0\t0\t0\t0\t0\t1
3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1
"""


def _tool(name: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BIN / name), *args], capture_output=True,
                          text=True, env=ENV, timeout=120)


def check_tlog_tools(tlog: Path) -> dict:
    """mavloss, mavflightmodes and mavlogdump on one plant tlog."""
    loss = _tool("mavloss.py", str(tlog))
    assert loss.returncode == 0, loss.stderr
    m = re.search(r"Total: (\d+) packets, (\d+) lost ([\d.]+)%", loss.stdout)
    assert m, loss.stdout
    modes = _tool("mavflightmodes.py", str(tlog))
    assert modes.returncode == 0, modes.stderr
    dump = _tool("mavlogdump.py", "--types", "HEARTBEAT,COMMAND_ACK,STATUSTEXT", str(tlog))
    assert dump.returncode == 0, dump.stderr
    return {"packets": int(m.group(1)), "lost": int(m.group(2)), "modes": modes.stdout,
            "dump": dump.stdout}


def test_plant_tlogs_read_cleanly_with_mavloss_mavflightmodes_mavlogdump(tmp_path):
    """In process: every link's tlog has each frame once, in sequence (0 % loss)."""
    import math

    from sitl_plant.config import PlantConfig
    from sitl_plant.link.mav import mavlink as M
    from sitl_plant.link.tlog import link_tlog_path
    from sitl_plant.vehicle import Vehicle
    from tests.link.rig import Rig

    path = tmp_path / "flight.tlog"
    r = Rig(vehicle=Vehicle(config=PlantConfig(initial_altitude_m=5.0), seed=4), tlog=str(path))
    try:
        r.run_s(2.0)
        r.command(r.gcs, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        r.run_s(3.0)
        r.command(r.api, M.MAV_CMD_NAV_LAND, *[math.nan] * 7)
        r.run_s(3.0)
        r.gcs.drain()
        r.api.drain()
    finally:
        r.close()
    for link in ("gcs", "api", "companion"):
        p = link_tlog_path(path, link)
        assert p.exists(), p
        if link == "companion":
            continue  # the companion never connected: an empty file
        out = check_tlog_tools(p)
        assert out["packets"] > 500 and out["lost"] == 0, (link, out)
        assert "RTL" in out["modes"] and "LAND" in out["modes"], out["modes"]
        assert "COMMAND_ACK" in out["dump"]


@pytest.mark.e2e
@pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy not installed (make mavproxy: the "
                                             "console alone, seconds; or pip install '.[gcs]')")
@pytest.mark.skipif(TMUX is None, reason="tmux not installed (apt-get install tmux)")
def test_mavproxy_session_under_tmux(tmp_path):
    wpl = tmp_path / "mission.txt"
    wpl.write_text(WPL)
    tlog = tmp_path / "plant.tlog"
    plant = PlantProcess("--no-signing", "--speed-factor", "2", "--tlog", str(tlog))
    session = f"hexftc-mavproxy-{os.getpid()}"
    log = tmp_path / "mavproxy.log"
    cmd = (f"cd {tmp_path} && {sys.executable} {MAVPROXY} "
           f"--master=udpin:127.0.0.1:{plant.gcs_port} --state-basedir={tmp_path} "
           f"--nodtr 2>&1 | tee {log}")
    subprocess.run([TMUX, "new-session", "-d", "-s", session, "-x", "200", "-y", "50", cmd],
                   check=True, env=ENV)

    def text() -> str:
        return log.read_text(errors="replace") if log.exists() else ""

    def wait_for(pattern: str, timeout_s: float = 60.0) -> str:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            t = text()
            if re.search(pattern, t):
                return t
            time.sleep(0.2)
        raise AssertionError(f"MAVProxy never printed {pattern!r}:\n{text()[-3000:]}")

    def type_(line: str) -> None:
        subprocess.run([TMUX, "send-keys", "-t", session, line, "Enter"], check=True)

    try:
        wait_for(r"Received \d+ parameters", 90)  # connected; no FTP timeout on the way
        type_("param set MIS_TAKEOFF_ALT 6")
        # MAVProxy's "param show" prints its cache, updated when the plant's PARAM_VALUE
        # echo arrives: ask again until it has (as a user at the prompt would)
        for _ in range(30):
            type_("param show MIS_TAKEOFF_ALT")
            try:
                wait_for(r"MIS_TAKEOFF_ALT\s+6\.0", 1.0)
                break
            except AssertionError:
                continue
        wait_for(r"MIS_TAKEOFF_ALT\s+6\.0", 1.0)
        type_(f"wp load {wpl}")
        wait_for(r"MISSION_ACK: TYPE_MISSION: ACCEPTED")
        type_("arm throttle")
        wait_for(r"COMPONENT_ARM_DISARM: ACCEPTED")
        type_("long MAV_CMD_NAV_TAKEOFF nan 0 0 nan nan nan nan")
        wait_for(r"NAV_TAKEOFF: ACCEPTED")
        wait_for(r"mode AUTO_LOITER", 60)  # take-off complete
        type_("land")
        wait_for(r"DO_LAND_START: ACCEPTED")
        wait_for(r"Landing detected", 90)
        t = wait_for(r"DISARMED", 60)
    finally:
        subprocess.run([TMUX, "kill-session", "-t", session], check=False)
        status, err = plant.stop()
    assert status == 0, err
    assert "breach" not in t.lower(), t  # the geofence bit is in SYS_STATUS
    out = check_tlog_tools(tlog)
    assert out["lost"] == 0 and out["packets"] > 100, out
    assert "MISSION" in out["modes"]
