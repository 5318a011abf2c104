"""End to end: real plant and companion processes on loopback, the real MAVSDK client.

``hexftc mission circle`` flies seed 004's circle with motor 1 failing half-way round, for
both followers, and is scored from the plant's truth log. ``hexftc run`` is run once with a
shortened scenario. Each flight takes 20-40 s of wall time on a 2-core machine.
"""

from __future__ import annotations

import contextlib
import json
import queue
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hexftc.run import COMPANION_READY, PLANT_READY, Display, Proc, _wait_ready, _write_key
from mission.circle_options import CircleOptions, make_circle
from mission.logs import read_companion_status, read_events, read_truth
from mission.scoring import Timeline, score_flight
from tests.conftest import free_udp_port

pytestmark = pytest.mark.e2e
PY = sys.executable
SPEED = "4"


@contextlib.contextmanager
def plant_and_companion(d: Path, companion: bool = True):
    """Start ``hexftc plant`` (lockstep with the companion) and ``hexftc companion``."""
    key = _write_key(d)
    api, comp = free_udp_port(), free_udp_port()
    lines: queue.Queue = queue.Queue()
    procs = []
    display = Display(stream=open(d / "display.log", "w"))  # noqa: SIM115
    try:
        plant = Proc("plant", [PY, "-m", "hexftc.cli", "plant", "--api-port", str(api),
                               "--gcs-port", str(free_udp_port()), "--gcs-local-port", "0",
                               "--api-local-port", "0", "--companion-bind", "127.0.0.1",
                               "--companion-port", str(comp), "--signing-key", str(key),
                               "--speed-factor", SPEED, "--truth-log", str(d),
                               "--tlog", str(d / "flight.tlog")]
                     + (["--lockstep"] if companion else []), d / "plant.log", lines)
        procs.append(plant)
        _wait_ready(plant, PLANT_READY, 60, lines, display, "test")
        if companion:
            c = Proc("companion", [PY, "-m", "hexftc.cli", "companion", "--connect",
                                   f"udpout:127.0.0.1:{comp}", "--signing-key", str(key)],
                     d / "companion.log", lines)
            procs.append(c)
            _wait_ready(c, COMPANION_READY, 120, lines, display, "test")
        yield api
    finally:
        for p in reversed(procs):
            p.stop()
        display.stream.close()


def fly_circle(d: Path, api: int, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "mission.circle", "--connect", f"udpin://127.0.0.1:{api}",
                           "--report", str(d), "--timeout", "20", *args],
                          capture_output=True, text=True, timeout=240)


def truth_scores(d: Path, opts: CircleOptions):
    mission = json.loads((d / "mission.json").read_text())
    tl = mission["timeline_s"]
    track, _ = read_truth(d)
    events, _ = read_events(d)
    comp = read_companion_status(d / "flight.tlog")
    s = score_flight(track, make_circle(opts), Timeline(tl["circle_start_s"], tl["circle_end_s"]),
                     events, detection_s=comp.detection_s, isolated_motors=comp.failed_motors)
    return s, mission, track


def test_orbit_follower_survives_motor_1_with_the_companion(tmp_path):
    with plant_and_companion(tmp_path) as api:
        r = fly_circle(tmp_path, api, "--follower", "orbit", "--fail-motor", "1")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    s, mission, _ = truth_scores(tmp_path, CircleOptions(follower="orbit"))
    assert mission["outcome"] == "completed" and mission["injected"]["accepted"]
    assert s.survived and s.failed_motor == 1
    assert s.isolated_motors == [1]
    # the companion's own FTC_DET_US (simulation time, as the fault in the truth log, and the
    # flight is in lockstep): within the 60 ms isolation requirement whatever the machine's load
    assert 0.0 < s.detection_latency_s <= 0.060, s.detection_latency_s
    # Acceptance: cross-track RMS ≤ 0.3 m before the failure, ≤ 1.0 m after; altitude ≤ 0.5 m.
    assert s.xtrack_rms_before_m <= 0.3
    assert s.xtrack_rms_after_m <= 1.0
    assert s.alt_excursion_before_m <= 0.5 and s.alt_excursion_after_m <= 0.5
    assert s.touchdown_speed_m_s < 1.5


def test_offboard_follower_converges_from_3m_off_and_survives(tmp_path):
    opts = CircleOptions(follower="offboard", start_offset_m=3.0)
    with plant_and_companion(tmp_path) as api:
        r = fly_circle(tmp_path, api, "--follower", "offboard", "--start-offset", "3",
                       "--fail-motor", "1")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    s, mission, track = truth_scores(tmp_path, opts)
    circle = make_circle(opts)
    # It starts 3 m outside the circle (home is 3 m outside, the take-off is vertical) ...
    from mission.pathfollow import cross_track_m

    at_start = track.window(s.circle_start_s - 0.05, s.circle_start_s + 0.05)
    assert cross_track_m(circle, track.pos_N_m[at_start]).mean() == pytest.approx(3.0, abs=0.5)
    # ... converges to the path-following manifold before the failure and stays there ...
    assert s.time_to_converge_s is not None and s.time_to_converge_s < 8.0
    assert s.xtrack_rms_before_m <= 0.3 and s.alt_excursion_before_m <= 0.5
    assert s.speed_rms_error_before_m_s <= 0.3
    # ... and survives the failure with the companion.
    assert s.survived and s.xtrack_rms_after_m <= 1.0
    assert mission["follower"]["updates"] > 100 and mission["follower"]["rejected"] == 0


def test_hexftc_run_short_scenario(tmp_path):
    r = subprocess.run([PY, "-m", "hexftc.cli", "run", "--runs-dir", str(tmp_path), "--laps", "0.6",
                        "--fail-at", "4", "--baseline", "plain", "--speed-factor", "5",
                        "--gcs-port", str(free_udp_port())],
                       capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    (run_dir,) = list(tmp_path.iterdir())
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["ok"] is True
    assert summary["flights"]["companion"]["survived"] is True
    assert summary["flights"]["baseline_plain"]["crashed"] is True
    assert "crashed" in summary["verdict"]
    html = (run_dir / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 5
    for k in ("companion", "baseline_plain"):
        assert (run_dir / k / "flight.tlog").stat().st_size > 10_000
        assert (run_dir / k / "truth.csv").exists()
    assert not (run_dir / "signing.key").exists()  # the per-run key is removed at the end
    assert "[companion     ]" in r.stdout and "report:" in r.stdout


def test_the_example_template_flies(tmp_path):
    """examples/square.py, the template users copy, flies against a plant without companion."""
    root = Path(__file__).resolve().parents[2]
    with plant_and_companion(tmp_path, companion=False) as api:
        r = subprocess.run([PY, str(root / "examples" / "square.py"), "--connect",
                            f"udpin://127.0.0.1:{api}", "--side", "6"],
                           capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "landed" in r.stdout
    track, _ = read_truth(tmp_path)
    # It flew the square's far corner (6 N, 6 E) at 10 m.
    d = np.hypot(track.pos_N_m[:, 0] - 6.0, track.pos_N_m[:, 1] - 6.0)
    assert d.min() < 0.6 and abs(track.pos_N_m[np.argmin(d), 2] + 10.0) < 0.5
