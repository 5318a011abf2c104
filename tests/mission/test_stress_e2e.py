"""``hexftc stress`` end to end, short version: 3 real-time flights (plant, companion and the
MAVSDK client as processes on loopback), one with a CPU hog, one with a SIGSTOP stall.

The first test checks the instrument: every flight was flown and scored, the records are
consistent with the plan and with each other. It does not check the product's numbers;
``test_stress_short_acceptance`` does (issue 10's acceptance; the 30-flight campaign passed
30/30 on 2026-12-24, docs/stress.md).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from hexftc.stress import LIMITS, TICK_S

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

SEED = 5
ARGS = ["--flights", "3", "--seed", str(SEED), "--speed-factors", "2", "--altitude", "3,6",
        "--flight-timeout", "300", "--no-fail"]


@pytest.fixture(scope="module")
def stress_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("stress") / "run"
    r = subprocess.run([sys.executable, "-m", "hexftc.cli", "stress", "--out", str(out), *ARGS],
                       capture_output=True, text=True, timeout=1500)
    doc = json.loads((out / "stress.json").read_text()) if (out / "stress.json").exists() else None
    return r, out, doc


def test_stress_short_runs_every_flight_and_records_consistently(stress_run):
    r, out, doc = stress_run
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    lines = r.stdout.strip().splitlines()
    assert lines[-1].startswith("stress: ") and "/3 flights pass" in lines[-1]
    assert sum(line.startswith("flight ") and "/3: " in line for line in lines) == 3
    assert doc is not None and len(doc["plan"]) == 3 and len(doc["flights"]) == 3
    assert sum(p["hog"] for p in doc["plan"]) == 1
    assert sum(p["stall_target"] is not None for p in doc["plan"]) == 1
    a = doc["acceptance"]
    assert a["flights"] == 3 and a["errors"] == 0
    assert a["passed"] == sum(f["passed"] for f in doc["flights"])
    for f in doc["flights"]:
        p, m = f["plan"], f["metrics"]
        assert f["error"] == "", f["error"]
        assert f["exit_codes"]["plant"] == 0 and f["exit_codes"]["companion"] == 0
        assert f["mission_outcome"] in ("disarmed", "not_disarmed", "aborted")
        # the failure the client injected is in the plant's ground truth (a vehicle lost
        # before the failure has neither)
        assert m["client_injected"] == (m["fault_s"] is not None)
        if m["fault_s"] is not None:
            assert m["fault_motor"] == p["motor"]
        assert m["override_losses"] == len(m["losses"])
        assert m["engagements_plant"] >= m["reengagements_plant"]
        if not m["lost"] and m["fault_s"] is not None:
            assert m["max_tilt_deg"] is not None and 0 <= m["max_tilt_deg"] < 90
            assert m["alt_loss_m"] is not None and 0 <= m["alt_loss_m"] <= p["altitude_m"]
        if m["landed_disarmed_30s"]:
            assert m["land_to_disarm_s"] <= LIMITS["land_to_disarm_s"]
            assert m["disarm_s"] > m["land_cmd_s"] > m["fault_s"]
        for loss in m["losses"]:
            assert loss["ran_again_s"] >= loss["t_s"]
            if loss["reengaged_s"] is not None:
                assert loss["ticks_after_running_again"] == round(
                    (loss["reengaged_s"] - loss["ran_again_s"]) / TICK_S)
        assert (f["passed"] is True) == (f["failed"] == [])
        flight_dir = out / f"flight-{p['index']:02d}"
        for name in ("truth.csv", "events.jsonl", "flight.tlog", "plant.log", "companion.log",
                     "mission.log", "stressflight.json"):
            assert (flight_dir / name).exists(), name
        assert not (flight_dir / "signing.key").exists()  # removed after the flight
        assert f["companion_counters"] is not None  # the companion stopped cleanly
        if p["stall_target"] and m["fault_s"] is not None:
            (st,) = f["stalls"]
            assert st["error"] == "" and st["target"] == p["stall_target"]
            assert st["wall_ms"] >= p["stall_ms"]
            assert st["start_sim_s"] >= m["fault_s"] + p["stall_after_s"] - 0.1
            if p["stall_target"] == "plant":  # a stopped plant resumes where it stopped
                assert st["resume_sim_s"] == st["start_sim_s"]
            else:  # the plant ran on while the companion was stopped
                assert st["resume_sim_s"] > st["start_sim_s"]
        else:
            assert f["stalls"] == [] and (not p["stall_target"] or m.get("stall_note"))


def test_stress_short_acceptance(stress_run):
    _r, _out, doc = stress_run
    a = doc["acceptance"]
    assert a["accepted"], json.dumps(a)
    assert a["vehicles_lost"] == 0 and a["not_disarmed_on_ground_30s"] == 0
    assert a["touchdowns_not_one"] == 0 and a["override_losses_without_stall"] == 0
    assert a["stall_losses_not_reengaged_in_2_ticks"] == 0
    assert a["max_tilt_deg"] <= LIMITS["max_tilt_deg"]
    assert math.isfinite(a["max_alt_loss_without_stall_m"] or 0.0)
