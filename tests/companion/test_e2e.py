"""End to end with the real processes over UDP: hexftc plant + hexftc companion + MAVSDK.

A MAVSDK v4 client (the native binding) arms, takes off, enables and injects a motor failure
with the failure plugin, and watches the vehicle keep hovering; the plant's truth log then
says what really happened (fault time, override, no crash) and carries the companion's
STATUSTEXT.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import re
import secrets
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from tests.conftest import free_udp_port
from tests.link.test_e2e_mavsdk import Track

pytestmark = pytest.mark.e2e

BIN = Path(sys.executable).parent / "hexftc"


#: The companion's first isolation STATUSTEXT (companion.loop._on_detection): motor, how it
#: was isolated, the class of the set, the action. A rotor still spinning down may first be
#: isolated as a deep partial loss ("motor 1 at 70%, spin, continuing"), confirmed failed
#: a few ticks later ("motor 1 confirmed failed, spin").
ISOLATION_TEXT = re.compile(r"^motor (\d+) (?:failed|at \d+%), ([a-z-]+), "
                            r"(?:continuing|holding|landing)$")


def isolations(events) -> list[tuple[int, str]]:
    """(motor, class) of every isolation STATUSTEXT in a plant's events."""
    out = []
    for e in events:
        m = ISOLATION_TEXT.match(e.get("text", "")) if e["kind"] == "companion_status" else None
        if m:
            out.append((int(m.group(1)), m.group(2)))
    return out


def _start(args, log_path):
    f = open(log_path, "w")  # noqa: SIM115 - closed by the caller via the process
    p = subprocess.Popen([str(BIN), *args], stdout=subprocess.PIPE, stderr=f, text=True,
                         env=dict(os.environ, PYTHONUNBUFFERED="1"))
    lines: list[str] = []

    def pump():
        for line in p.stdout:
            lines.append(line.rstrip())

    threading.Thread(target=pump, daemon=True).start()
    return p, lines, f


def _stop(p):
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)


@contextlib.asynccontextmanager
async def airborne(api_port: int, companion_lines: list[str], altitude_m: float = 5.0):
    """A MAVSDK client on the API link, failure injection enabled, the autopilot armable and
    the companion's estimate converged, armed and taken off to ``altitude_m`` (4 s settled):
    yields (system, action, track); the client is destroyed on the way out."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mavsdk.add_any_connection(f"udpin://0.0.0.0:{api_port}")
        system = await mavsdk.first_autopilot(timeout_s=120.0)  # bounds waiting only
        assert system is not None, "no autopilot heard"
        action, telemetry = ActionAsync(system), TelemetryAsync(system)
        track = Track(system)  # LOCAL_POSITION_NED in simulation time
        await track.start()
        await ParamAsync(system).set_param_int("SYS_FAILURE_EN", 1)
        # bounds on waiting only (a loaded machine starts the companion slowly: numba's
        # cache, the EKF's warm-up); what is judged below is in simulation time
        async with asyncio.timeout(180):
            async for h in telemetry.subscribe_health():
                if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
                    break
            while not any("estimate converged" in s for s in companion_lines):
                await asyncio.sleep(0.2)
        await action.set_takeoff_altitude(altitude_m)
        await action.arm()
        await action.takeoff()
        await track.until(lambda t, p: -p[2] >= altitude_m - 0.3, 40.0,
                          f"take-off to {altitude_m:g} m")
        await track.sleep_sim(4.0)
        yield system, action, track
    finally:
        mavsdk.destroy()


async def _fly(api_port: int, companion_lines: list[str], result: dict) -> None:
    from mavsdk.asyncio.plugins.failure import FailureAsync, FailureType, FailureUnit

    async with airborne(api_port, companion_lines) as (system, _action, track):
        result["alt_before"] = float(-track.pos[2])
        await FailureAsync(system).inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
        t_inj = track.t
        await track.sleep_sim(8.0)
        after = [-p[2] for t, p in track.samples if t > t_inj]
        result["alt_min"], result["alt_max"] = float(min(after)), float(max(after))
        result["after_s"] = track.t - t_inj
        await track.stop()


def test_plant_companion_mavsdk_motor_failure_keeps_hovering(tmp_path):
    key = tmp_path / "link.key"
    key.write_text(secrets.token_hex(32) + "\n")
    comp_port, api_port, gcs_port = free_udp_port(), free_udp_port(), free_udp_port()
    truth = tmp_path / "truth"
    plant, plant_lines, pf = _start(
        ["plant", "--signing-key", str(key), "--companion-port", str(comp_port),
         "--companion-bind", "127.0.0.1", "--api-port", str(api_port),
         "--gcs-port", str(gcs_port), "--gcs-local-port", "0", "--api-local-port", "0",
         "--lockstep", "--truth-log", str(truth), "--seed", "5"],
        tmp_path / "plant.err")
    companion, comp_lines, cf = _start(
        ["companion", "--connect", f"udpout:127.0.0.1:{comp_port}", "--signing-key", str(key)],
        tmp_path / "companion.err")
    result: dict = {}
    try:
        asyncio.run(asyncio.wait_for(_fly(api_port, comp_lines, result), timeout=600))
    finally:
        _stop(companion)
        _stop(plant)
        pf.close()
        cf.close()
    # MAVSDK's view: kept hovering within a metre of where it was, 8 s of simulation on
    assert result["after_s"] >= 8.0 - 1e-6
    assert abs(result["alt_min"] - result["alt_before"]) < 1.0, result
    assert abs(result["alt_max"] - result["alt_before"]) < 1.0, result
    # the plant's truth: the fault, the override, the companion's statustext, no crash
    events = [json.loads(s) for s in (truth / "events.jsonl").read_text().splitlines()]
    kinds = [e["kind"] for e in events]
    assert "fault" in kinds and "override_engaged" in kinds and "crash" not in kinds
    t_fault = next(e["t_s"] for e in events if e["kind"] == "fault")
    t_eng = next(e["t_s"] for e in events if e["kind"] == "override_engaged")
    assert 0 < t_eng - t_fault <= 0.06
    print(f"e2e: altitude before {result['alt_before']:.2f} m, after the failure "
          f"{result['alt_min']:.2f}..{result['alt_max']:.2f} m; override engaged "
          f"{(t_eng - t_fault) * 1000:.0f} ms after the fault")
    texts = [e["text"] for e in events if e["kind"] == "companion_status" and "text" in e]
    assert [m for m, _ in isolations(events)][:1] == [1], texts
    assert any("estimate converged" in s for s in comp_lines)
    assert not math.isnan(result["alt_before"])
