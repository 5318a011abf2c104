"""One episode as a pure function: :func:`run_episode` (spec) → one row of the results table.

This is what every executor runs (the local pool's workers, Dask workers, or the main process
with ``--jobs 1``): same spec, same row, bit for bit, wherever it runs — only ``wall_s`` and
``worker`` say where and how long. :data:`COLUMNS` is the table's schema (name, type,
meaning); docs/campaign.md lists the same columns (a test checks it).
"""

from __future__ import annotations

import math
import os
import socket
import time

from hexcore.errors import HexftcError

from . import adapter
from .metrics import episode_metrics, position_unstable
from .spec import EpisodeSpec

__all__ = ["COLUMNS", "NONDETERMINISTIC", "run_episode", "worker_init"]

# name -> (type, meaning). Types: str, int, float, bool.
COLUMNS: dict[str, tuple[str, str]] = {
    # identity and grid
    "id": ("str", "episode id: digest of everything the episode depends on"),
    "campaign": ("str", "campaign name"),
    "cell": ("int", "position of the episode's cell in the campaign's grid order"),
    "episode": ("int", "episode number within its cell, from 0"),
    "airframe": ("str", "airframe (built-in name, or the file's name)"),
    "phase": ("str", "hover or circle"),
    "wind_m_s": ("float", "mean wind speed (m/s)"),
    "failure_set": ("str", "failed motors: 1, 2+5, ... or none"),
    "failure_kind": ("str", "off, partial, stuck, or none (no failure)"),
    "strategy": ("str", "auto, yaw-relaxed, yaw-held, paper (companion); none, plain (baselines)"),
    # the random draws of this episode
    "seed": ("int", "the plant's seed (sensor noise, turbulence, application point)"),
    "wind_from_deg": ("float", "direction the mean wind and the gust blow from (deg, cw from north)"),
    "fail_at_s": ("float", "failure time after the episode start (s)"),
    "effectiveness": ("float", "thrust fraction a partial failure leaves (0 off, 1 none or stuck)"),
    # outcome (seed 003's rule and the plant's judgement)
    "survived": ("bool", "stable by seed 003's rule, no ground impact, no crash"),
    "unstable": ("bool", "position error reached instability_position_m or tilt passed instability_tilt_deg"),
    "unstable_reason": ("str", "position or attitude (empty when stable)"),
    "unstable_t_s": ("float", "first violation, after the episode start (s; negative: in the pre-roll)"),
    "ground_impact": ("bool", "the vehicle touched the ground"),
    "crashed": ("bool", "the plant judged a crash (tilt past 90° in the air or a hard/tilted touchdown)"),
    "touchdown_speed_m_s": ("float", "speed at the first touchdown (m/s)"),
    "touchdown_t_s": ("float", "first touchdown, after the episode start (s)"),
    # seed 003 maxima (to the end of the episode or its first violation)
    "max_err_horizontal_m": ("float", "max horizontal error from the hover point / off the circle (m)"),
    "max_err_vertical_m": ("float", "max height error (m)"),
    "max_roll_deg": ("float", "max absolute roll (deg)"),
    "max_pitch_deg": ("float", "max absolute pitch (deg)"),
    "max_tilt_deg": ("float", "max tilt arccos(cos roll cos pitch), seed 003 eq. 72 (deg)"),
    "max_heading_err_deg": ("float", "max heading change from the start, wrapped to 180, seed 003 eq. 71 (deg)"),
    "power_W": ("float", "mean motor shaft power (1/t_e) int sum tau_m w dt, seed 003 eq. 64 (W)"),
    "episode_s": ("float", "simulated episode length scored (s)"),
    # companion
    "isolated": ("bool", "the companion isolated every failed motor"),
    "isolation_ms": ("float", "fault to isolation, slowest motor of the set (ms)"),
    "false_alarms": ("int", "isolations of motors that had not failed"),
    "strategy_flown": ("str", "what the companion flew after isolating (e.g. yaw-held)"),
    "failure_class": ("str", "the companion's class of the isolated set (full, yaw-relaxed, ...)"),
    "converged_t_s": ("float", "the companion's EKF converged, after the episode start (s)"),
    # run
    "sim_s": ("float", "simulated seconds, pre-roll included"),
    "error": ("str", "why the episode could not be flown (empty when it was)"),
    "wall_s": ("float", "compute time of the episode (s): depends on the machine"),
    "worker": ("str", "host:pid that ran it: depends on the executor"),
}
#: Columns that say where and how fast an episode ran, not what happened in it.
NONDETERMINISTIC = ("wall_s", "worker")

_DEFAULTS = {"str": "", "int": 0, "float": math.nan, "bool": False}


def _base_row(spec: EpisodeSpec) -> dict:
    row = {k: _DEFAULTS[t] for k, (t, _) in COLUMNS.items()}
    row.update(
        id=spec.id, campaign=spec.campaign, cell=spec.cell, episode=spec.index,
        airframe=spec.airframe.rsplit("/", 1)[-1].removesuffix(".toml"),
        phase=spec.phase, wind_m_s=spec.wind_mean_m_s, failure_set=spec.failure_label,
        failure_kind=spec.failure_kind, strategy=spec.strategy, seed=spec.seed,
        wind_from_deg=spec.wind_from_deg, fail_at_s=spec.fail_at_s,
        effectiveness=spec.effectiveness)
    return row


def run_episode(spec: EpisodeSpec) -> dict:
    """Fly ``spec`` and score it. Never raises for a problem of the episode: a user error
    (:class:`HexftcError`, e.g. the plant's SimulationError when an integration diverges) is
    the row's ``error``; a bug is too (with its type), so one bad episode does not lose a
    campaign — the CLI reports every errored row and exits non-zero."""
    t_wall = time.perf_counter()
    row = _base_row(spec)
    try:
        thr = spec.instability_position_m
        flight = adapter.fly(spec, stop=lambda t, eh, ev: position_unstable(eh, ev, thr))
        m = episode_metrics(flight, spec.failed_motors, spec.instability_position_m,
                            spec.instability_tilt_deg)
        row.update(m)
        row.update(strategy_flown=flight.strategy_flown, failure_class=flight.failure_class,
                   converged_t_s=flight.converged_t_s, sim_s=flight.sim_s)
    except HexftcError as e:
        row["error"] = f"{type(e).__name__}: {e}"
    except Exception as e:  # a bug must not lose the campaign: it is reported
        row["error"] = f"{type(e).__name__}: {e}"
    row["wall_s"] = time.perf_counter() - t_wall
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return {k: row[k] for k in COLUMNS}


def worker_init(airframes=(), ignore_sigint: bool = True) -> None:
    """Start-up of a worker process: Ctrl-C is the main process's to handle (it stops the
    pool), and the airframes and companion are loaded once (caches only)."""
    if ignore_sigint:
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)
    adapter.warm_up(airframes)
