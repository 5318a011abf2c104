"""End to end, real processes: GPS lost while the companion flies on five motors (issue 18).

``hexftc plant`` (lockstep, seeded, starting in the air) fails motor 1 at 6 s and the GPS
receiver at 10 s for 30 s (``--fail 1@6 --fail gps@10+30:off``); ``hexftc companion`` takes
over, warns of the GPS loss within 1 s, reports ``FTC_NAV`` gps-lost and, after its default
``--land-on-gps-loss`` of 5 s, asks the autopilot to land (COMMAND_LONG NAV_LAND on the
signed companion link). The plant's truth log says where it touched down.
"""

from __future__ import annotations

import json
import secrets
import time

import numpy as np
import pytest

from mission.logs import read_truth
from tests.companion.test_e2e import _start, _stop, isolations
from tests.conftest import free_udp_port

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

T_MOTOR, T_GPS = 6.0, 10.0


def test_gps_loss_on_five_motors_warns_and_lands_near_the_loss(tmp_path):
    key = tmp_path / "link.key"
    key.write_text(secrets.token_hex(32) + "\n")
    comp_port = free_udp_port()
    truth = tmp_path / "truth"
    companion, comp_lines, cf = _start(
        ["companion", "--connect", f"udpout:127.0.0.1:{comp_port}", "--signing-key", str(key)],
        tmp_path / "companion.err")
    # the companion first, ready (plans precomputed) before the plant's clock starts: the
    # faults are at fixed simulation times and lockstep paces the plant to the companion
    deadline = time.monotonic() + 180
    while not any(s.startswith("hexftc companion: hex") for s in comp_lines):
        assert companion.poll() is None and time.monotonic() < deadline, comp_lines
        time.sleep(0.1)
    plant, _, pf = _start(
        ["plant", "--signing-key", str(key), "--companion-port", str(comp_port),
         "--companion-bind", "127.0.0.1", "--api-port", str(free_udp_port()),
         "--gcs-port", str(free_udp_port()), "--gcs-local-port", "0", "--api-local-port", "0",
         "--lockstep", "--speed-factor", "0", "--truth-log", str(truth), "--seed", "7",
         "--initial-altitude", "3", "--fail", f"1@{T_MOTOR:g}",
         "--fail", f"gps@{T_GPS:g}+30:off", "--duration", "30"],
        tmp_path / "plant.err")
    try:
        status = plant.wait(timeout=600)
    finally:
        _stop(companion)
        _stop(plant)
        pf.close()
        cf.close()
    assert status == 0, (tmp_path / "plant.err").read_text()[-2000:]
    events = [json.loads(s) for s in (truth / "events.jsonl").read_text().splitlines()]
    (gps,) = [e for e in events if e["kind"] == "sensor_fault" and e["type"] == "off"]
    assert gps["unit"] == "gps" and gps["t_s"] == pytest.approx(T_GPS)
    texts = [(e["t_s"], e["text"]) for e in events
             if e["kind"] == "companion_status" and "text" in e]
    assert [m for m, _ in isolations(events)][:1] == [1], texts
    warn = [t for t, s in texts if s.startswith("nav: GPS lost")]
    assert warn and 0 < warn[0] - T_GPS <= 1.0, texts
    nav = [(e["t_s"], e["value"]) for e in events
           if e["kind"] == "companion_status" and e.get("name") == "FTC_NAV"]
    assert any(v == 1 and t > T_GPS for t, v in nav)  # gps-lost, as the companion reports it
    landing = [t for t, s in texts if s.startswith("nav: no GPS for")]
    assert landing and 5.0 <= landing[0] - T_GPS <= 5.5
    kinds = [e["kind"] for e in events]
    assert "crash" not in kinds and "override_engaged" in kinds
    modes = [e for e in events if e["kind"] == "mode" and e["t_s"] > T_GPS]
    assert modes, "the autopilot never changed mode after the landing request"
    td = [e for e in events if e["kind"] == "touchdown" and e["t_s"] > T_GPS]
    assert td and not td[0]["crash"]
    track, _ = read_truth(truth)
    i0 = int(np.argmin(np.abs(track.t_s - T_GPS)))
    i1 = int(np.argmin(np.abs(track.t_s - td[0]["t_s"])))
    miss = float(np.hypot(*(track.pos_N_m[i1] - track.pos_N_m[i0])[:2]))
    print(f"e2e GPS loss: warned {warn[0] - T_GPS:.2f} s after the loss, landing asked after "
          f"{landing[0] - T_GPS:.2f} s, touchdown {td[0]['t_s'] - T_GPS:.1f} s after the loss "
          f"{miss:.2f} m from where GPS was lost")
    assert miss < 10.0
