"""End to end over MAVLink: seed 001's spin. hexftc plant and hexftc companion with the
quadrotor that can spin (quad-seed001) as real processes, MAVSDK takes off to 5 m, injects
motor 1 off, watches it hold, lands it; the plant's truth log says what really happened."""

from __future__ import annotations

import asyncio
import json
import secrets

import pytest

from tests.companion.test_e2e import _start, _stop, airborne, isolations
from tests.conftest import free_udp_port

pytestmark = pytest.mark.e2e

AIRFRAME = "quad-seed001"


async def _fly(api_port: int, companion_lines: list[str], result: dict) -> None:
    from mavsdk.asyncio.plugins.failure import FailureAsync, FailureType, FailureUnit

    async with airborne(api_port, companion_lines) as (system, action, track):
        result["before"] = track.pos.copy()
        await FailureAsync(system).inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
        t_inj = track.t
        await track.sleep_sim(10.0)
        after = [p for t, p in track.samples if t > t_inj]
        result["alt_min"] = float(min(-p[2] for p in after))
        result["drift_max"] = float(max(((p[0] - result["before"][0]) ** 2
                                         + (p[1] - result["before"][1]) ** 2) ** 0.5
                                        for p in after))
        await action.land()
        await track.until(lambda t, p: -p[2] < 0.1, 40.0, "landing")
        await track.sleep_sim(2.0)
        await track.stop()


def test_quadrotor_loses_a_rotor_spins_over_mavlink_and_lands(tmp_path):
    key = tmp_path / "link.key"
    key.write_text(secrets.token_hex(32) + "\n")
    comp_port, api_port, gcs_port = free_udp_port(), free_udp_port(), free_udp_port()
    truth = tmp_path / "truth"
    plant, _, pf = _start(
        ["plant", "--airframe", AIRFRAME, "--signing-key", str(key),
         "--companion-port", str(comp_port), "--companion-bind", "127.0.0.1",
         "--api-port", str(api_port), "--gcs-port", str(gcs_port), "--gcs-local-port", "0",
         "--api-local-port", "0", "--lockstep", "--truth-log", str(truth), "--seed", "5"],
        tmp_path / "plant.err")
    companion, comp_lines, cf = _start(
        ["companion", "--airframe", AIRFRAME, "--connect", f"udpout:127.0.0.1:{comp_port}",
         "--signing-key", str(key)], tmp_path / "companion.err")
    result: dict = {}
    try:
        asyncio.run(asyncio.wait_for(_fly(api_port, comp_lines, result), timeout=600))
    finally:
        _stop(companion)
        _stop(plant)
        pf.close()
        cf.close()
    alt0 = -float(result["before"][2])
    assert alt0 - result["alt_min"] <= 1.0, result
    assert result["drift_max"] <= 2.0, result
    events = [json.loads(s) for s in (truth / "events.jsonl").read_text().splitlines()]
    kinds = [e["kind"] for e in events]
    assert "fault" in kinds and "override_engaged" in kinds and "crash" not in kinds, kinds
    t_fault = next(e["t_s"] for e in events if e["kind"] == "fault")
    texts = [e["text"] for e in events if e["kind"] == "companion_status" and "text" in e]
    assert isolations(events)[:1] == [(1, "spin")], texts
    tds = [e for e in events if e["kind"] == "touchdown" and e["t_s"] > t_fault]
    assert tds and not tds[-1]["crash"] and tds[-1]["speed_m_s"] <= 1.5, tds
    print(f"e2e spin: {alt0:.2f} m before, lowest {result['alt_min']:.2f} m, drift "
          f"{result['drift_max']:.2f} m over 10 s, touchdown {tds[-1]['speed_m_s']:.2f} m/s")
