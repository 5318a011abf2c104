"""Seeds 004 and 002 as companion plug-ins over MAVLink, with the real processes.

``hexftc plant`` starts hovering (``--initial-altitude``) in lockstep with ``hexftc companion
--controller … --engage-height …``, as fast as the pair can go (``--speed-factor 0``: in
lockstep the plant waits for every answer, so pacing to the wall clock adds only wall time).
Once its EKF has converged the companion takes the healthy vehicle over with the seed's
controller through the signed actuator override; the plant's truth log says what was flown. Seed 004 flies the circle itself (CIRCLE_SEED004: home
on its southern point, 20 m up); seed 002 follows the autopilot's hold setpoint at 2 m.
"""

from __future__ import annotations

import csv
import json
import math
import secrets
import time

import numpy as np
import pytest

from hexcore import scoring
from hexcore.scenarios import CIRCLE_SEED004
from hexcore.wire import truth_schema as ts
from tests.companion.test_e2e import _start, _stop
from tests.conftest import free_udp_port

pytestmark = pytest.mark.e2e


def _truth(directory):
    with open(directory / ts.TRUTH_FILE, newline="") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r[ts.TIME]) for r in rows])
    p = np.array([[float(r[c]) for c in ts.POS] for r in rows])
    return t, p


def _sim_time(directory) -> float:
    path = directory / ts.TRUTH_FILE
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            f.seek(max(0, f.tell() - 4000))
            last = f.read().decode(errors="replace").strip().splitlines()[-1]
        return float(last.split(",")[0])
    except (OSError, IndexError, ValueError):
        return 0.0


def _fly(tmp_path, airframe, altitude_m, controller, engage_m, sim_s):
    key = tmp_path / "link.key"
    key.write_text(secrets.token_hex(32) + "\n")
    comp_port, api_port, gcs_port = free_udp_port(), free_udp_port(), free_udp_port()
    truth = tmp_path / "truth"
    plant, _, pf = _start(
        ["plant", "--airframe", airframe, "--signing-key", str(key), "--companion-port",
         str(comp_port), "--companion-bind", "127.0.0.1", "--api-port", str(api_port),
         "--gcs-port", str(gcs_port), "--gcs-local-port", "0", "--api-local-port", "0",
         "--lockstep", "--speed-factor", "0", "--truth-log", str(truth), "--seed", "3",
         "--initial-altitude", str(altitude_m)], tmp_path / "plant.err")
    comp, comp_lines, cf = _start(
        ["companion", "--airframe", airframe, "--connect", f"udpout:127.0.0.1:{comp_port}",
         "--signing-key", str(key), "--controller", controller, "--engage-height",
         str(engage_m)], tmp_path / "companion.err")
    try:
        deadline = time.monotonic() + 400.0  # bounds waiting only; judged in simulation time
        while _sim_time(truth) < sim_s and time.monotonic() < deadline:
            if plant.poll() is not None or comp.poll() is not None:
                break
            time.sleep(0.5)
    finally:
        _stop(comp)
        _stop(plant)
        pf.close()
        cf.close()
    events = [json.loads(s) for s in (truth / ts.EVENTS_FILE).read_text().splitlines()]
    t, p = _truth(truth)
    return events, t, p, comp_lines


def test_seed004_plugin_flies_the_circle_over_mavlink(tmp_path):
    c = CIRCLE_SEED004
    events, t, p, lines = _fly(tmp_path, "hex-seed000", c.altitude_m, "seed004-integral",
                               c.altitude_m - 2.0, 32.0)
    kinds = [e["kind"] for e in events]
    assert "override_engaged" in kinds and "crash" not in kinds, kinds
    assert "override_timeout" not in kinds
    t_eng = next(e["t_s"] for e in events if e["kind"] == "override_engaged")
    texts = [e.get("text", "") for e in events if e["kind"] == "companion_status"]
    assert any("plug-in controller engaged" in s for s in texts), texts
    assert t[-1] >= t_eng + 18.0, (t[-1], t_eng)
    late = t >= t[-1] - 8.0
    ct = np.abs(scoring.circle_cross_track_m(p[late], c.center_N_m, c.radius_m))
    he = np.abs(scoring.circle_height_error_m(p[late], c.center_N_m))
    dt = np.diff(t[late])
    speed = np.linalg.norm(np.diff(p[late, :2], axis=0), axis=1) / np.maximum(dt, 1e-9)
    print(f"e2e seed004: engaged at {t_eng:.1f} s; last 8 s cross-track max {ct.max():.3f} m, "
          f"height {he.max():.3f} m, speed {np.median(speed):.2f} m/s")
    assert ct.max() < 0.5 and he.max() < 0.5
    assert abs(np.median(speed) - c.speed_m_s) < 0.5
    # it went round: the azimuth about the centre moved by more than a quarter lap
    az = np.unwrap(np.arctan2(p[:, 1] - c.center_N_m[1], p[:, 0] - c.center_N_m[0]))
    assert abs(az[-1] - az[t >= t_eng][0]) > math.pi / 2


def test_seed002_plugin_holds_over_mavlink(tmp_path):
    events, t, p, lines = _fly(tmp_path, "hex-seed002", 2.0, "seed002-retuned", 1.0, 20.0)
    kinds = [e["kind"] for e in events]
    assert "override_engaged" in kinds and "crash" not in kinds, kinds
    assert "override_timeout" not in kinds
    t_eng = next(e["t_s"] for e in events if e["kind"] == "override_engaged")
    assert t[-1] >= t_eng + 8.0
    late = t >= t[-1] - 5.0
    err = np.linalg.norm(p[late] - np.array([0.0, 0.0, -2.0]), axis=1)
    print(f"e2e seed002: engaged at {t_eng:.1f} s; last 5 s position error max {err.max():.3f} m")
    assert err.max() < 0.5  # truth: the EKF's GPS drift (σ 0.15 m) is in it
