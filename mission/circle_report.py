"""The circle mission's report: ``mission.json`` and ``telemetry.csv`` (``--report DIR``).

The telemetry the mission saw is scored with :func:`mission.scoring.score_flight`, the
same function that scores the plant's truth log; :func:`score_line` is its one-line
summary for the mission's output.
"""

from __future__ import annotations

import csv
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hexcore import jsonout

if TYPE_CHECKING:
    from mission.circle import CircleMission
    from mission.circle_options import CircleOptions

__all__ = ["TRACK_COLUMNS", "write_mission_report", "score_line"]

TRACK_COLUMNS = ("t_s", "n_m", "e_m", "d_m", "vn_m_s", "ve_m_s", "vd_m_s",
                 "roll_deg", "pitch_deg", "yaw_deg")


def write_mission_report(out_dir: Path, opts: CircleOptions, mission: CircleMission,
                         wall_s: float) -> dict:
    """``mission.json`` (options, timeline, events, telemetry scores) and ``telemetry.csv``."""
    from mission.scoring import Event, Timeline, Track, score_flight

    out_dir.mkdir(parents=True, exist_ok=True)
    r = mission.result
    rows = mission.watch.track if mission.watch is not None else []
    with open(out_dir / "telemetry.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TRACK_COLUMNS)
        for row in rows:
            w.writerow([f"{x:.6g}" if isinstance(x, float) else x for x in row])
    scores = None
    tl = r.timeline
    if rows and "circle_start_s" in tl:
        a = np.array(rows, dtype=float)
        track = Track(a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7:10])
        events = []
        if r.injected and r.injected.get("accepted"):
            events.append(Event(r.injected["commanded_s"], "fault", {"motor": r.injected["motor"]}))
        if "lost_s" in tl:
            events.append(Event(tl["lost_s"], "crash", {}))
        if "landed_s" in tl:
            events.append(Event(tl["landed_s"], "touchdown", {}))
        end = tl.get("circle_end_s", tl.get("lost_s", track.t_s[-1]))
        det = r.companion.get("detection_s")
        s = score_flight(track, opts.circle, Timeline(tl["circle_start_s"], end), events,
                         detection_s=det, isolated_motors=r.companion.get("failed_motors", []))
        scores = s.to_dict()
    doc = {
        "schema": 1,
        "mission": "circle",
        "options": {k: v for k, v in asdict(opts).items()},
        "circle": {"center_N_m": list(opts.circle.center_N_m), "radius_m": opts.radius_m,
                   "speed_m_s": opts.speed_m_s, "clockwise": opts.clockwise,
                   "yaw_mode": opts.circle.yaw_mode, "yaw_rad": opts.circle.yaw_rad,
                   "lap_time_s": opts.circle.lap_time_s},
        "outcome": r.outcome,
        "reason": r.reason,
        "timeline_s": tl,
        "laps_flown": r.laps_flown,
        "injected": r.injected,
        "companion": r.companion,
        "statustexts": [{"t_s": t, "severity": sev, "source": src, "text": txt}
                        for t, sev, src, txt in r.texts],
        "follower": r.follower_stats,
        "telemetry_rejected": mission.watch.rejected if mission.watch is not None else 0,
        "telemetry_scores": scores,
        "wall_s": wall_s,
    }
    # NaN scores (e.g. no convergence, no detection) as null: mission.json is JSON for every
    # reader, not Python's NaN extension
    (out_dir / "mission.json").write_text(jsonout.dumps(doc, indent=2))
    return doc


def score_line(s: dict) -> str:
    def f(k, fmt="{:.2f}"):
        v = s.get(k)
        return "—" if v is None else fmt.format(v)

    return (f"telemetry scores: xtrack RMS before {f('xtrack_rms_before_m')} m, after "
            f"{f('xtrack_rms_after_m')} m; alt excursion {f('alt_excursion_before_m')}/"
            f"{f('alt_excursion_after_m')} m; max tilt {f('max_tilt_deg', '{:.1f}')}°; "
            f"survived {s.get('survived')}")
