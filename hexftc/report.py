"""Plots and a self-contained ``report.html`` for circle flights with a motor failure.

The report puts flights side by side (normally the one with the companion and the baseline
without it): a headline verdict, the scenario, a scores table, and plots of the top view
against the circle, altitude, attitude, motor speeds and cross-track error with the
failure, the companion's detection and any crash marked. Plots are PNGs written next to
the HTML and embedded in it (base64), so the single file can be mailed or attached to CI.

Matplotlib is used through its object API (``Figure``) with the Agg canvas: no pyplot
state, no display needed.
"""

from __future__ import annotations

import base64
import html
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from mission.pathfollow import Circle, altitude_error_m, cross_track_m
from mission.scoring import Event, Scores, Timeline, Track

COLOURS = {"companion": "#1f77b4", "baseline": "#9467bd", "baseline_plain": "#8c564b"}
# Markers: the failure in red, the detection in cyan, a crash in black; motors avoid them.
FAULT_C, DETECT_C, CRASH_C = "#d62728", "#17becf", "black"
MOTOR_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2",
                 "#bcbd22", "#7f7f7f"]


@dataclass
class FlightData:
    """One flight as the report shows it."""

    key: str  # "companion" | "baseline" (or any label key)
    label: str  # human title, e.g. "with the companion"
    track: Track  # truth from the plant's log
    scores: Scores
    timeline: Timeline
    events: list[Event] = field(default_factory=list)
    statustexts: list[tuple[float, int, str]] = field(default_factory=list)  # (t_s, severity, text)
    telemetry: Track | None = None  # what the mission script saw


def t_ref(fl: FlightData) -> float:
    """Time origin of a flight's plots: the failure, or the start of the circle."""
    if fl.scores.fault_s is not None:
        return float(fl.scores.fault_s)
    return float(fl.timeline.circle_start_s)


def _xlabel(flights: list[FlightData]) -> str:
    s = flights[0].scores
    if s.fault_s is not None:
        return f"time since motor {s.failed_motor} failed (simulation s)"
    return "time since the circle started (simulation s)"


def _marks(ax, fl: FlightData, with_labels: bool = True, crash_label: str | None = "crash"):
    """Failure, detection and crash lines; ``with_labels`` labels the first two (set it for
    one flight per axes), ``crash_label`` the crash (None: no label)."""
    s, t0 = fl.scores, t_ref(fl)
    if s.fault_s is not None:
        ax.axvline(s.fault_s - t0, color=FAULT_C, lw=1.5, ls="-",
                   label=f"motor {s.failed_motor} fails" if with_labels else None)
    if s.detection_s is not None:
        ax.axvline(s.detection_s - t0, color=DETECT_C, lw=1.5, ls="--",
                   label=(f"companion detects (+{1000 * (s.detection_s - t0):.0f} ms)"
                          if with_labels and s.fault_s is not None else
                          "companion detects" if with_labels else None))
    if s.crash_s is not None:
        ax.axvline(s.crash_s - t0, color=CRASH_C, lw=1.5, ls=":", label=crash_label)


def _shade_circle(ax, fl: FlightData):
    tl, t0 = fl.timeline, t_ref(fl)
    if math.isfinite(tl.circle_start_s) and math.isfinite(tl.circle_end_s):
        ax.axvspan(tl.circle_start_s - t0, tl.circle_end_s - t0, color="#f0f0f0", zorder=0)


def _interp_point(track: Track, t: float | None) -> np.ndarray | None:
    if t is None or len(track) == 0 or not (track.t_s[0] <= t <= track.t_s[-1]):
        return None
    return np.array([np.interp(t, track.t_s, track.pos_N_m[:, i]) for i in range(3)])


def plot_top_view(flights: list[FlightData], circle: Circle) -> Figure:
    fig = Figure(figsize=(5.2 * len(flights), 5.2), layout="constrained")
    axes = fig.subplots(1, len(flights), squeeze=False)[0]
    ang = np.linspace(0.0, 2 * np.pi, 361)
    cN = circle.center_N_m[0] + circle.radius_m * np.cos(ang)
    cE = circle.center_N_m[1] + circle.radius_m * np.sin(ang)
    # Common limits: the circle with a margin, widened to the companion flight's path.
    lo = np.array([cE.min(), cN.min()]) - 4.0
    hi = np.array([cE.max(), cN.max()]) + 4.0
    for ax, fl in zip(axes, flights, strict=True):
        tr, s = fl.track, fl.scores
        ax.plot(cE, cN, color="0.6", ls="--", lw=1.5, label=f"circle r = {circle.radius_m:g} m")
        ax.plot([0.0], [0.0], marker="^", color="0.3", ls="none", ms=8, label="home")
        airborne = -tr.pos_N_m[:, 2] > 0.3
        t_split = s.fault_s if s.fault_s is not None else math.inf
        pre = airborne & (tr.t_s < t_split)
        post = airborne & (tr.t_s >= t_split)
        ax.plot(tr.pos_N_m[pre, 1], tr.pos_N_m[pre, 0], color=COLOURS.get(fl.key, "C0"),
                lw=1.6, label="path before the failure")
        if np.any(post):
            ax.plot(tr.pos_N_m[post, 1], tr.pos_N_m[post, 0], color="#ff7f0e", lw=1.6,
                    label="path after the failure")
        # The detection usually comes milliseconds after the fault: draw it smaller, on top.
        for t, mk, col, lab, ms, z in ((s.fault_s, "X", FAULT_C, f"motor {s.failed_motor} fails", 14, 5),
                                       (s.detection_s, "o", DETECT_C, "companion detects", 7, 6),
                                       (s.crash_s, "P", CRASH_C, "crash", 12, 5),
                                       (s.touchdown_s, "v", "0.2", "touchdown", 11, 5)):
            p = _interp_point(tr, t)
            if p is not None:
                ax.plot([p[1]], [p[0]], marker=mk, color=col, ms=ms, ls="none", label=lab,
                        markeredgecolor="white", zorder=z)
        if fl.key == flights[0].key and np.any(airborne):
            lo = np.minimum(lo, [tr.pos_N_m[airborne, 1].min() - 1, tr.pos_N_m[airborne, 0].min() - 1])
            hi = np.maximum(hi, [tr.pos_N_m[airborne, 1].max() + 1, tr.pos_N_m[airborne, 0].max() + 1])
        ax.set_title(f"{fl.label}: {'survived' if s.survived else 'CRASHED' if s.crashed else 'did not land'}")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, framealpha=0.85)
    span = float(np.max(hi - lo))
    mid = 0.5 * (hi + lo)
    for ax in axes:
        ax.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
        ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
        ax.set_aspect("equal")
    fig.suptitle("Top view: path flown against seed 004's circle (truth)")
    return fig


def plot_altitude(flights: list[FlightData], circle: Circle) -> Figure:
    fig = Figure(figsize=(10, 3.8), layout="constrained")
    ax = fig.subplots()
    _shade_circle(ax, flights[0])
    ax.axhline(circle.altitude_m, color="0.6", ls="--", lw=1, label=f"circle altitude {circle.altitude_m:g} m")
    for i, fl in enumerate(flights):
        ax.plot(fl.track.t_s - t_ref(fl), -fl.track.pos_N_m[:, 2], color=COLOURS.get(fl.key, f"C{i}"),
                lw=1.5, label=fl.label)
        _marks(ax, fl, with_labels=(i == 0), crash_label=f"crash, {fl.label}")
    ax.set_xlabel(_xlabel(flights))
    ax.set_ylabel("altitude above home (m)")
    ax.set_ylim(bottom=-1.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower center", ncol=3)
    ax.set_title(f"Altitude (grey band: {flights[0].label} on the circle)")
    return fig


def plot_attitude(flights: list[FlightData]) -> Figure:
    fig = Figure(figsize=(5.2 * len(flights), 6.2), layout="constrained")
    axes = fig.subplots(3, len(flights), squeeze=False, sharex="col")
    names = ("roll", "pitch", "yaw")
    for j, fl in enumerate(flights):
        t = fl.track.t_s - t_ref(fl)
        eul = fl.track.euler_deg.copy()
        eul[:, 2] = np.degrees(np.unwrap(np.radians(eul[:, 2])))
        for i in range(3):
            ax = axes[i, j]
            _shade_circle(ax, fl)
            ax.plot(t, eul[:, i], color=COLOURS.get(fl.key, "C0"), lw=1.2)
            _marks(ax, fl, with_labels=(i == 0))
            ax.set_ylabel(f"{names[i]} (deg)" if i < 2 else "yaw (deg, unwrapped)")
            ax.grid(True, alpha=0.3)
            if i < 2:
                lim = max(15.0, min(180.0, 1.1 * np.max(np.abs(eul[:, i]))))
                ax.set_ylim(-lim, lim)
        axes[0, j].set_title(f"Attitude, {fl.label}")
        if axes[0, j].get_legend_handles_labels()[0]:
            axes[0, j].legend(fontsize=7, loc="upper left")
        axes[2, j].set_xlabel(_xlabel([fl]))
    return fig


def plot_motors(flights: list[FlightData], omega_max_rpm: float | None = None) -> Figure:
    fig = Figure(figsize=(5.2 * len(flights), 4.0), layout="constrained")
    axes = fig.subplots(1, len(flights), squeeze=False)[0]
    for ax, fl in zip(axes, flights, strict=True):
        tr = fl.track
        t = tr.t_s - t_ref(fl)
        if tr.omega_rpm is None:
            ax.text(0.5, 0.5, "no rotor speeds in this log", ha="center", transform=ax.transAxes)
            continue
        if tr.override is not None and np.any(tr.override > 0.5):
            on = tr.override > 0.5
            ax.axvspan(t[on][0], t[on][-1], color="#e8f4e8", zorder=0, label="companion override")
        for k in range(tr.omega_rpm.shape[1]):
            ax.plot(t, tr.omega_rpm[:, k], color=MOTOR_COLOURS[k % len(MOTOR_COLOURS)], lw=1.0,
                    label=f"motor {k + 1}")
        if omega_max_rpm:
            ax.axhline(omega_max_rpm, color="0.5", ls=":", lw=1, label="top speed")
        _marks(ax, fl)
        ax.set_title(f"Rotor speeds, {fl.label}")
        ax.set_xlabel(_xlabel([fl]))
        ax.set_ylabel("rotor speed (rpm)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=3, loc="lower left")
        if fl.scores.fault_s is not None:  # zoom on the failure: 3 s before, 10 s after
            ax.set_xlim(max(t[0], -3.0), min(t[-1], 10.0))
    return fig


def plot_cross_track(flights: list[FlightData], circle: Circle) -> Figure:
    fig = Figure(figsize=(10, 3.8), layout="constrained")
    ax = fig.subplots()
    first = flights[0]
    _shade_circle(ax, first)
    top = 1.0
    for i, fl in enumerate(flights):
        tr = fl.track
        end = fl.timeline.circle_end_s if fl.scores.crash_s is None else fl.scores.crash_s
        m = tr.window(fl.timeline.circle_start_s, end) & (-tr.pos_N_m[:, 2] > 0.3)
        t = tr.t_s[m] - t_ref(fl)
        e = cross_track_m(circle, tr.pos_N_m[m])
        dz = altitude_error_m(circle, tr.pos_N_m[m])
        col = COLOURS.get(fl.key, f"C{i}")
        ax.plot(t, e, color=col, lw=1.5, label=f"cross-track, {fl.label}")
        ax.plot(t, dz, color=col, lw=1.0, ls="--", alpha=0.7, label=f"altitude error, {fl.label}")
        _marks(ax, fl, with_labels=(i == 0), crash_label=f"crash, {fl.label}")
        inside = tr.t_s[m] <= end
        if np.any(inside):
            top = max(top, 1.15 * float(np.max(np.abs(np.concatenate([e[inside], dz[inside]])))))
    top = min(top, 10.0)
    ax.set_ylim(-top, top)
    ax.axhline(0.0, color="0.5", lw=0.8)
    t0 = t_ref(first)
    ax.set_xlim(first.timeline.circle_start_s - t0 - 2.0, first.timeline.circle_end_s - t0 + 3.0)
    ax.set_xlabel(_xlabel(flights))
    ax.set_ylabel("error (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="upper left", framealpha=0.85)
    ax.set_title("Distance from the circle (+ outside) and from its altitude (+ above), "
                 "while on the circle" + (" (clipped at 10 m)" if top >= 10.0 else ""))
    return fig


PLOTS = (
    ("path_top.png", "Top view of the path against the circle"),
    ("altitude.png", "Altitude"),
    ("cross_track.png", "Cross-track and altitude error"),
    ("motors.png", "Rotor speeds around the failure"),
    ("attitude.png", "Attitude"),
)


def render_plots(flights: list[FlightData], circle: Circle, out_dir: Path,
                 omega_max_rpm: float | None = None) -> dict[str, Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figs = {
        "path_top.png": plot_top_view(flights, circle),
        "altitude.png": plot_altitude(flights, circle),
        "cross_track.png": plot_cross_track(flights, circle),
        "motors.png": plot_motors(flights, omega_max_rpm),
        "attitude.png": plot_attitude(flights),
    }
    paths = {}
    for name, fig in figs.items():
        p = out_dir / name
        fig.savefig(p, dpi=100)
        paths[name] = p
    return paths


# --------------------------------------------------------------------------- HTML
ROWS = (
    ("survived", "survived", ""),
    ("failed_motor", "failed motor", ""),
    ("detection_latency_s", "detection latency", "ms"),
    ("isolated_motors", "motors the companion isolated", ""),
    ("time_to_converge_s", "time to converge to the circle", "s"),
    ("xtrack_rms_before_m", "cross-track RMS before the failure", "m"),
    ("xtrack_max_before_m", "cross-track max before the failure", "m"),
    ("xtrack_rms_after_m", "cross-track RMS after the failure", "m"),
    ("xtrack_max_after_m", "cross-track max after the failure", "m"),
    ("speed_rms_error_before_m_s", "speed error RMS before", "m/s"),
    ("speed_rms_error_after_m_s", "speed error RMS after", "m/s"),
    ("alt_excursion_before_m", "altitude excursion before", "m"),
    ("alt_excursion_after_m", "altitude excursion after", "m"),
    ("max_tilt_deg", "max tilt", "deg"),
    ("max_tilt_after_fault_deg", "max tilt after the failure", "deg"),
    ("yaw_error_max_before_deg", "yaw-specification error max before", "deg"),
    ("yaw_error_max_after_deg", "yaw-specification error max after", "deg"),
    ("yaw_rate_max_after_deg_s", "yaw rate max after the failure", "deg/s"),
    ("time_to_recover_s", "time to recover", "s"),
    ("time_fault_to_crash_s", "time from failure to crash", "s"),
    ("touchdown_speed_m_s", "touchdown speed", "m/s"),
    ("hard_landing", "touchdown faster than 1.5 m/s", ""),
)


def _fmt(v, unit: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (list, tuple)):
        return ", ".join(str(x) for x in v) if v else "none"
    if unit == "ms":
        return f"{1000 * float(v):.0f} ms"
    if isinstance(v, int):
        return str(v)
    return f"{float(v):.2f} {unit}".strip()


def _event_text(ev: Event) -> str:
    def v(x):
        if isinstance(x, float):
            return f"{x:.4g}"
        if isinstance(x, list):
            return "[" + ", ".join(v(y) for y in x) + "]"
        return str(x)

    return " ".join([ev.kind, *(f"{k}={v(x)}" for k, x in ev.data.items())])


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return (f'<figure><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(alt)} ({html.escape(Path(path).name)})</figcaption></figure>")


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:1.5em auto;
padding:0 1em;color:#222}
h1{font-size:1.5em;margin-bottom:.2em} .verdict{font-size:1.25em;padding:.7em 1em;border-radius:6px;margin:1em 0}
.ok{background:#e6f4ea;border-left:6px solid #2ca02c}.bad{background:#fdecea;border-left:6px solid #d62728}
table{border-collapse:collapse;margin:.5em 0}td,th{border-bottom:1px solid #ddd;padding:.25em .8em;text-align:left}
th{background:#f5f5f5} td.num{text-align:right;font-variant-numeric:tabular-nums}
figure{margin:1em 0} img{max-width:100%;border:1px solid #eee} figcaption{color:#666;font-size:.85em}
code,pre{background:#f6f6f6;padding:.1em .3em;border-radius:3px} pre{padding:.6em;overflow-x:auto}
.small{color:#666;font-size:.9em}
"""


def write_report(out_dir: Path, flights: list[FlightData], circle: Circle, scenario: dict,
                 headline: str, ok: bool, files: dict[str, str] | None = None,
                 omega_max_rpm: float | None = None) -> Path:
    """Render the plots and write ``out_dir/report.html``. Returns its path."""
    out_dir = Path(out_dir)
    plots = render_plots(flights, circle, out_dir, omega_max_rpm)
    e = html.escape
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>hexftc run — {e(scenario.get('title', 'circle with a motor failure'))}</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>hexftc: seed 004's circle with a motor failure</h1>",
        f"<div class='small'>{e(scenario.get('started', ''))}</div>",
        f"<div class='verdict {'ok' if ok else 'bad'}'>{e(headline)}</div>",
        "<h2>Scenario</h2><table>",
    ]
    for k, v in scenario.items():
        if k in ("title", "started", "command"):
            continue
        parts.append(f"<tr><th>{e(str(k))}</th><td>{e(str(v))}</td></tr>")
    parts.append("</table>")
    if "command" in scenario:
        parts.append(f"<p class='small'>Reproduce with <code>{e(scenario['command'])}</code></p>")
    parts.append("<h2>Scores (from the plant's truth log)</h2><table><tr><th></th>")
    parts += [f"<th>{e(fl.label)}</th>" for fl in flights]
    parts.append("</tr>")
    for key, title, unit in ROWS:
        cells = [_fmt(getattr(fl.scores, key), unit) for fl in flights]
        bad = {"survived": "no", "hard_landing": "yes"}.get(key)
        cells = [f"<b style='color:#d62728'>{c}</b>" if c == bad else c for c in cells]
        if all(c == "—" for c in cells):
            continue
        parts.append(f"<tr><td>{e(title)}</td>" + "".join(f"<td class='num'>{c}</td>" for c in cells) + "</tr>")
    parts.append("</table>")
    parts.append("<p class='small'>Before the failure: from convergence to the circle to the fault. "
                 "After: from the fault to the end of the circle (or the crash), transient included. "
                 "Recovered: cross-track within 1 m and altitude within 0.5 m, held for 2 s.</p>")
    parts.append("<h2>Plots</h2>")
    for name, caption in PLOTS:
        parts.append(_img(plots[name], caption))
    for fl in flights:
        if not fl.statustexts and not fl.events:
            continue
        parts.append(f"<h2>Events, {e(fl.label)}</h2><table><tr><th>t (s)</th><th>source</th><th>event</th></tr>")
        rows = [(ev.t_s, "plant", _event_text(ev)) for ev in fl.events]
        rows += [(t, "status", txt) for t, _sev, txt in fl.statustexts]
        for t, src, txt in sorted(rows, key=lambda r: r[0])[:200]:
            parts.append(f"<tr><td class='num'>{t:.3f}</td><td>{e(src)}</td><td>{e(txt)}</td></tr>")
        parts.append("</table>")
    if files:
        parts.append("<h2>Files</h2><ul>")
        for name, what in files.items():
            parts.append(f"<li><a href='{e(name)}'>{e(name)}</a> — {e(what)}</li>")
        parts.append("</ul>")
    parts.append("</body></html>")
    path = out_dir / "report.html"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path
