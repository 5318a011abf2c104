"""Scores of a circle flight with a motor failure: pure functions of time series.

The same functions score the plant's truth log (what really happened) and the mission's
telemetry (what the script saw). Readers of the files live in :mod:`mission.logs`; nothing
here opens a file. The metric maths (RMS, maxima, tilt, yaw error and rate, hold times,
impact speed, detection latency) is :mod:`hexcore.scoring`, shared with the in-process
harness and ``hexftc sim``; this module picks the windows and names the figures.

Windows (all times are simulation seconds since the plant started):

- *before the failure*: from the moment the vehicle has converged to seed 004's
  path-following manifold (cross-track error within ``converge_tol_m`` and tangential speed
  within ``converge_speed_m_s`` of the specification, held for ``hold_s``; the circle start
  when it never did) to the fault;
- *after the failure*: from the fault to the end of the circle phase (or the crash),
  including the transient the failure causes;
- *recovered*: the first time after the fault from which cross-track and altitude errors
  stay within ``recover_xtrack_m`` / ``recover_alt_m`` for ``hold_s``.

A flight *survived* when it came down and the plant logged no crash (neither a ``crash``
event nor a touchdown it judged a crash) and it never tipped past ``crash_tilt_deg``.
Where no such judgement is logged (telemetry), a touchdown faster than
``max_touchdown_m_s`` counts as a crash; ``hard_landing`` reports that speed test always.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from hexcore import scoring
from hexcore.scoring import first_hold_time
from mission.pathfollow import (
    Circle,
    altitude_error_m,
    cross_track_m,
    tangential_speed_m_s,
    yaw_spec_rad,
)


@dataclass
class Track:
    """A vehicle's time series. ``t_s`` strictly increasing; units in the names."""

    t_s: np.ndarray  # (N,)
    pos_N_m: np.ndarray  # (N, 3) local NED relative to home
    vel_N_m_s: np.ndarray  # (N, 3)
    euler_deg: np.ndarray  # (N, 3) roll, pitch, yaw
    omega_rpm: np.ndarray | None = None  # (N, n) rotor speeds (truth only)
    cmd: np.ndarray | None = None  # (N, n) normalised motor commands (truth only)
    override: np.ndarray | None = None  # (N,) 1 while the companion drives the motors
    q_NB: np.ndarray | None = None  # (N, 4) attitude quaternion (w, x, y, z) (truth only)

    def __post_init__(self):
        self.t_s = np.asarray(self.t_s, dtype=float)
        self.pos_N_m = np.asarray(self.pos_N_m, dtype=float).reshape(-1, 3)
        self.vel_N_m_s = np.asarray(self.vel_N_m_s, dtype=float).reshape(-1, 3)
        self.euler_deg = np.asarray(self.euler_deg, dtype=float).reshape(-1, 3)
        n = self.t_s.size
        for name in ("pos_N_m", "vel_N_m_s", "euler_deg"):
            if getattr(self, name).shape[0] != n:
                raise ValueError(f"track: {name} has {getattr(self, name).shape[0]} rows, t_s has {n}")
        if n > 1 and not np.all(np.diff(self.t_s) > 0):
            raise ValueError("track: t_s must be strictly increasing")

    def __len__(self) -> int:
        return int(self.t_s.size)

    @property
    def tilt_deg(self) -> np.ndarray:
        """Angle between body down and world down (hexcore.frames): acos(cos φ cos θ)."""
        return scoring.tilt_from_euler_deg(self.euler_deg[:, 0], self.euler_deg[:, 1])

    def window(self, t0: float, t1: float) -> np.ndarray:
        """Boolean mask of samples with t0 <= t <= t1."""
        return (self.t_s >= t0) & (self.t_s <= t1)


@dataclass
class Event:
    t_s: float
    kind: str
    data: dict = field(default_factory=dict)


@dataclass
class Timeline:
    """Phase times of a flight (simulation seconds), as the mission script recorded them."""

    circle_start_s: float
    circle_end_s: float
    takeoff_s: float = math.nan
    land_s: float = math.nan


@dataclass(frozen=True)
class ScoreConfig:
    converge_tol_m: float = 0.5
    converge_speed_m_s: float = 0.3
    hold_s: float = 2.0
    recover_xtrack_m: float = 1.0
    recover_alt_m: float = 0.5
    max_touchdown_m_s: float = 1.5
    crash_tilt_deg: float = 90.0


@dataclass
class Scores:
    """Everything ``summary.json`` reports for one flight. NaN / None: not applicable."""

    survived: bool
    crashed: bool
    crash_s: float | None
    fault_s: float | None
    failed_motor: int | None
    detection_s: float | None
    detection_latency_s: float | None
    isolated_motors: list[int]
    converged_s: float | None
    time_to_converge_s: float | None
    xtrack_rms_before_m: float
    xtrack_max_before_m: float
    xtrack_rms_after_m: float
    xtrack_max_after_m: float
    speed_rms_error_before_m_s: float
    speed_rms_error_after_m_s: float
    alt_excursion_before_m: float
    alt_excursion_after_m: float
    max_tilt_deg: float
    max_tilt_after_fault_deg: float
    yaw_error_max_before_deg: float
    yaw_error_max_after_deg: float
    yaw_rate_max_after_deg_s: float
    recovered_s: float | None
    time_to_recover_s: float | None
    touchdown_s: float | None
    touchdown_speed_m_s: float | None
    hard_landing: bool
    time_fault_to_crash_s: float | None
    circle_start_s: float
    circle_end_s: float

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in d.items()}


__all__ = ["Track", "Event", "Timeline", "ScoreConfig", "Scores", "first_event",
           "touchdown_speed_m_s", "score_flight", "verdict"]

def first_event(events: list[Event], kind: str, after_s: float = -math.inf) -> Event | None:
    for e in sorted(events, key=lambda e: e.t_s):
        if e.kind == kind and e.t_s >= after_s:
            return e
    return None


def touchdown_speed_m_s(track: Track, t_touch_s: float, window_s: float = 0.3) -> float:
    """Largest speed in the ``window_s`` before the touchdown (the impact speed)."""
    return scoring.impact_speed_m_s(track.t_s, track.vel_N_m_s, t_touch_s, window_s)


def score_flight(track: Track, circle: Circle, timeline: Timeline, events: list[Event],
                 detection_s: float | None = None, isolated_motors=(),
                 config: ScoreConfig | None = None) -> Scores:
    """Score one flight.

    ``events`` are the plant's (``fault``, ``crash``, ``touchdown`` with ``t_s``);
    ``detection_s`` is when the companion reported the failure (simulation time), if it did.
    """
    cfg = config or ScoreConfig()
    t = track.t_s
    xt = cross_track_m(circle, track.pos_N_m)
    alt = altitude_error_m(circle, track.pos_N_m)
    spd = tangential_speed_m_s(circle, track.pos_N_m, track.vel_N_m_s) - circle.speed_m_s
    tilt = track.tilt_deg
    yaw = np.radians(track.euler_deg[:, 2])
    if circle.yaw_mode == "fixed":
        beta = np.full_like(yaw, circle.yaw_rad)
    else:
        beta = np.array([yaw_spec_rad(circle, p) for p in track.pos_N_m])
    yaw_err = scoring.yaw_error_deg(yaw, beta)
    yaw_rate = scoring.yaw_rate_deg_s(t, yaw)

    fault = first_event(events, "fault")
    crash = first_event(events, "crash")
    fault_s = fault.t_s if fault is not None else None
    failed_motor = None
    if fault is not None and "motor" in fault.data:
        failed_motor = int(fault.data["motor"])
    crash_s = crash.t_s if crash is not None else None

    c0, c1 = timeline.circle_start_s, timeline.circle_end_s
    end_circle = c1 if crash_s is None else min(c1, crash_s)
    t_fault = fault_s if fault_s is not None and fault_s <= end_circle else end_circle

    # Convergence to the circle, then the window before the failure.
    m_circle = track.window(c0, t_fault)
    on_manifold = ((np.abs(xt[m_circle]) <= cfg.converge_tol_m)
                   & (np.abs(spd[m_circle]) <= cfg.converge_speed_m_s))
    conv = first_hold_time(t[m_circle], on_manifold, cfg.hold_s)
    b0 = conv if conv is not None else c0
    mb = track.window(b0, t_fault)
    if fault_s is not None:
        mb &= t < fault_s
    ma = track.window(t_fault, end_circle) if fault_s is not None else np.zeros(len(track), bool)

    # Recovery after the fault.
    recovered = None
    if fault_s is not None and crash_s is None:
        mr = track.window(fault_s, c1)
        ok = (np.abs(xt[mr]) <= cfg.recover_xtrack_m) & (np.abs(alt[mr]) <= cfg.recover_alt_m)
        recovered = first_hold_time(t[mr], ok, cfg.hold_s)

    # Touchdown.
    touch = first_event(events, "touchdown", after_s=c0)
    touch_s = touch.t_s if touch is not None else None
    td_speed = None
    if touch is not None:
        if "speed_m_s" in touch.data:
            td_speed = float(touch.data["speed_m_s"])
        else:
            td_speed = touchdown_speed_m_s(track, touch.t_s)

    max_tilt = float(np.nanmax(tilt)) if np.any(np.isfinite(tilt)) else math.nan
    tipped = bool(np.any(tilt >= cfg.crash_tilt_deg))
    hard = td_speed is not None and td_speed > cfg.max_touchdown_m_s
    if touch is not None and isinstance(touch.data.get("crash"), bool):
        hard_crash = touch.data["crash"]  # the plant's ground-contact model judged it
    else:
        hard_crash = hard  # no judgement logged (e.g. telemetry): fall back on the speed
    crashed = crash_s is not None or tipped or hard_crash
    survived = (not crashed) and touch_s is not None

    mtilt_after = track.window(fault_s, math.inf) if fault_s is not None else np.zeros(len(track), bool)
    det_latency = scoring.detection_latency(fault_s, detection_s)
    if det_latency is not None:
        det_latency = float(det_latency)

    return Scores(
        survived=survived,
        crashed=crashed,
        crash_s=crash_s,
        fault_s=fault_s,
        failed_motor=failed_motor,
        detection_s=detection_s,
        detection_latency_s=det_latency,
        isolated_motors=sorted(int(m) for m in isolated_motors),
        converged_s=conv,
        time_to_converge_s=None if conv is None else float(conv - c0),
        xtrack_rms_before_m=scoring.rms(xt[mb]),
        xtrack_max_before_m=scoring.max_abs(xt[mb]),
        xtrack_rms_after_m=scoring.rms(xt[ma]),
        xtrack_max_after_m=scoring.max_abs(xt[ma]),
        speed_rms_error_before_m_s=scoring.rms(spd[mb]),
        speed_rms_error_after_m_s=scoring.rms(spd[ma]),
        alt_excursion_before_m=scoring.max_abs(alt[mb]),
        alt_excursion_after_m=scoring.max_abs(alt[ma]),
        max_tilt_deg=max_tilt,
        max_tilt_after_fault_deg=(float(np.nanmax(tilt[mtilt_after])) if np.any(np.isfinite(tilt[mtilt_after])) else math.nan),
        yaw_error_max_before_deg=scoring.finite_max(yaw_err[mb]),
        yaw_error_max_after_deg=scoring.finite_max(yaw_err[ma]),
        yaw_rate_max_after_deg_s=scoring.finite_max(np.abs(yaw_rate[ma])),
        recovered_s=recovered,
        time_to_recover_s=None if recovered is None else float(recovered - fault_s),
        touchdown_s=touch_s,
        touchdown_speed_m_s=td_speed,
        hard_landing=bool(hard),
        time_fault_to_crash_s=(None if crash_s is None or fault_s is None
                               else float(crash_s - fault_s)),
        circle_start_s=float(c0),
        circle_end_s=float(c1),
    )


def _baseline_sentence(who: str, b: Scores) -> str:
    if b.crashed:
        s = f"{who} crashed"
        if b.time_fault_to_crash_s is not None:
            s += f" {b.time_fault_to_crash_s:.1f} s after the failure"
        return s
    if not b.survived:
        return f"{who} did not land"
    s = f"{who} survived too"
    notes = []
    if math.isfinite(b.yaw_rate_max_after_deg_s) and b.yaw_rate_max_after_deg_s > 30.0:
        notes.append(f"spinning at up to {b.yaw_rate_max_after_deg_s:.0f}°/s")
    if math.isfinite(b.xtrack_max_after_m):
        notes.append(f"up to {b.xtrack_max_after_m:.1f} m off the circle")
    return s + (", " + " and ".join(notes) if notes else "")


def verdict(companion: Scores, baseline=None) -> str:
    """One headline for the report.

    ``baseline`` is None, one flight's Scores, or a list of ``(description, Scores)`` for
    several baselines (e.g. ``("without it, the plain mixer", scores)``).
    """
    parts = []
    if companion.fault_s is None:
        parts.append("No failure was injected.")
    if companion.survived:
        s = "With the companion the vehicle survived"
        if companion.fault_s is not None:
            s += f" the failure of motor {companion.failed_motor}"
        if companion.detection_latency_s is not None:
            s += f", detected {1000 * companion.detection_latency_s:.0f} ms after it"
        if math.isfinite(companion.xtrack_rms_after_m):
            s += f", kept the circle to {companion.xtrack_rms_after_m:.2f} m RMS"
        if companion.touchdown_speed_m_s is not None:
            s += f" and landed at {companion.touchdown_speed_m_s:.1f} m/s"
        parts.append(s + ".")
    else:
        s = "With the companion the vehicle was LOST"
        if companion.time_fault_to_crash_s is not None:
            s += f" {companion.time_fault_to_crash_s:.1f} s after the failure"
        parts.append(s + ".")
    if isinstance(baseline, Scores):
        baseline = [("Without it the vehicle", baseline)]
    for who, b in baseline or []:
        parts.append(_baseline_sentence(who, b) + ".")
    return " ".join(parts)
