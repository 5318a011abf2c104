"""The report renders every plot and states the verdict and scores (synthetic flights)."""

from __future__ import annotations

import numpy as np

from hexftc.report import FlightData, write_report
from mission.scoring import Event, Timeline, Track, score_flight, verdict
from tests.mission.test_scoring import CIRCLE, EVENTS, FAULT_S, TIMELINE, synthetic_flight


def _with_motors(tr: Track, crash_s: float | None = None) -> Track:
    n = len(tr)
    om = np.full((n, 6), 4273.4)
    after = tr.t_s >= FAULT_S
    om[after, 0] = 4273.4 * np.exp(-(tr.t_s[after] - FAULT_S) / 0.03)
    om[after, 1:] = 5233.8
    om[after, 3] = 1000.0
    tr.omega_rpm = om
    tr.override = (tr.t_s >= FAULT_S + 0.06).astype(float)
    if crash_s is not None:
        gone = tr.t_s >= crash_s
        tr.pos_N_m[gone] = tr.pos_N_m[np.argmax(gone)]
        tr.pos_N_m[gone, 2] = 0.0
        tr.override[:] = 0.0
    return tr


def test_report_has_verdict_scores_and_all_plots(tmp_path):
    comp = _with_motors(synthetic_flight())
    s_comp = score_flight(comp, CIRCLE, TIMELINE, EVENTS, detection_s=FAULT_S + 0.06, isolated_motors=[1])
    base = _with_motors(synthetic_flight(), crash_s=23.0)
    ev_base = [EVENTS[0], Event(23.0, "crash", {})]
    s_base = score_flight(base, CIRCLE, TIMELINE, ev_base)
    flights = [
        FlightData("companion", "with the companion", comp, s_comp, TIMELINE, EVENTS,
                   [(FAULT_S + 0.06, 2, "FTC: motor 1 failed")]),
        FlightData("baseline", "without the companion", base, s_base, TIMELINE, ev_base),
    ]
    head = verdict(s_comp, s_base)
    path = write_report(tmp_path, flights, CIRCLE, {"circle": "r 10 m, 3 m/s", "command": "hexftc run"},
                        head, ok=s_comp.survived, files={"summary.json": "scores"},
                        omega_max_rpm=7000.0)
    text = path.read_text()
    assert head in text and "crashed 2.5 s after the failure" in text
    assert text.count("data:image/png;base64,") == 5
    assert "60 ms" in text and "FTC: motor 1 failed" in text
    for name in ("path_top", "altitude", "cross_track", "motors", "attitude"):
        png = (tmp_path / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_report_without_a_failure_or_baseline(tmp_path):
    tr = synthetic_flight()
    s = score_flight(tr, CIRCLE, Timeline(10.0, 40.0), [Event(50.0, "touchdown", {})])
    fl = [FlightData("companion", "with the companion", tr, s, Timeline(10.0, 40.0))]
    path = write_report(tmp_path, fl, CIRCLE, {}, verdict(s, None), ok=True)
    text = path.read_text()
    assert "No failure was injected" in text and "no rotor speeds" not in text
    assert (tmp_path / "motors.png").exists()
