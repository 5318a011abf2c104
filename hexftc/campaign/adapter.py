"""The campaign's one door to the rest of hexftc: harness, plant, companion, scenario constants.

Every import the campaign makes from ``hexftc.harness``, ``sitl_plant``, ``companion`` and the
scenario definitions (seed 004's circle, :mod:`hexcore.scenarios`) is in this module.
The rest of ``hexftc.campaign`` sees plain data: names of strategies, phases and fault kinds,
a cached airframe, and :func:`fly`, which flies one episode in process (plant + companion
through :class:`hexftc.harness.Harness`, no sockets) and returns its truth as arrays
(:class:`Flight`).

Episode timeline (simulation seconds since the plant started; docs/campaign.md):

- the vehicle starts in the air, level, at hover speed, holding its start point, in the
  episode's wind (mean wind and turbulence from t = 0, as seed 003's episodes start);
- hover: the episode starts at :data:`HOVER_PREROLL_S` (the companion's EKF converges at
  ≈ 2.2 s); circle: the autopilot's orbit (seed 004: 10 m radius, 3 m/s, 20 m up) is
  commanded at :data:`ORBIT_AT_S` and the episode starts at :data:`CIRCLE_PREROLL_S`, when
  the vehicle is on the circle at speed;
- seed 003's gust starts with the episode (eq. 38 is written for 0 < t < t_g);
- the failure comes ``fail_at_s`` after the start; the episode lasts ``duration_s``.

The pre-roll is the same for every strategy, so the plant's random streams (one seed) give the
companion and the baselines the same wind, turbulence and noise (common random numbers).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from companion.control.strategies import STRATEGY_CHOICES
from companion.loop import CompanionConfig
from hexcore.airframe import WIND_MAX_M_S, Airframe, builtin_airframe_path, load_airframe
from hexcore.errors import AirframeError
from hexcore.scenarios import CIRCLE_SEED004_FACING_CENTRE
from hexcore.scoring import circle_cross_track_m
from hexftc.harness import Harness, orbit
from sitl_plant.config import FAULT_KINDS, GustConfig, PlantConfig, WindConfig
from sitl_plant.config import seed003_turbulence_sigma as _seed003_sigma

__all__ = ["COMPANION_STRATEGIES", "BASELINES", "PHASES", "FAULT_KINDS", "WIND_MAX_M_S",
           "AirframeError", "airframe", "airframe_digest", "circle_altitude_m",
           "seed003_turbulence_sigma", "Flight", "fly", "warm_up", "preroll_s",
           "HOVER_PREROLL_S", "ORBIT_AT_S", "CIRCLE_PREROLL_S"]

#: The companion's strategies (``hexftc companion --strategy``).
COMPANION_STRATEGIES: tuple[str, ...] = tuple(STRATEGY_CHOICES)
#: Flights without the companion: the plant's own autopilot with its mixer mode.
BASELINES: dict[str, str] = {
    "none": "no companion: the plant's PX4-like desaturating mixer (MC_MIXER_MODE 0)",
    "plain": "no companion: plain pseudo-inverse mixer with clipping (MC_MIXER_MODE 1)",
}
_MIXER_MODE = {"none": 0, "plain": 1}
PHASES: tuple[str, ...] = ("hover", "circle")
#: The circle phase's circle (the harness's: seed 004's, nose to the centre).
CIRCLE = CIRCLE_SEED004_FACING_CENTRE

HOVER_PREROLL_S = 4.0
ORBIT_AT_S = 3.0
CIRCLE_PREROLL_S = 8.0


def preroll_s(phase: str) -> float:
    return HOVER_PREROLL_S if phase == "hover" else CIRCLE_PREROLL_S


def circle_altitude_m() -> float:
    """Seed 004's circle height (m above the start)."""
    return float(CIRCLE.altitude_m)


def seed003_turbulence_sigma(K: float, tau_s: float) -> float:
    """Seed 003's turbulence 1-sigma for its K_t, tau_t (the plant's reading of eq. 36)."""
    return float(_seed003_sigma(K, tau_s))


# --------------------------------------------------------------------------- airframes
def _airframe_path(ref: str) -> Path:
    p = Path(ref)
    return p if p.is_file() else builtin_airframe_path(ref)


def airframe_digest(ref: str) -> str:
    """sha256 of the airframe file's bytes (a built-in name or a path)."""
    return hashlib.sha256(_airframe_path(ref).read_bytes()).hexdigest()


@lru_cache(maxsize=16)
def _load(ref: str, digest: str) -> Airframe:
    return load_airframe(ref)


def airframe(ref: str, digest: str | None = None) -> Airframe:
    """The airframe ``ref`` (built-in name or path), loaded once per process and file
    content. With ``digest`` the file must be the one the campaign was made with (a worker
    of a Dask cluster with another hexftc version, or another file at that path, fails)."""
    try:
        d = airframe_digest(ref)
    except OSError as e:
        raise AirframeError(f"{ref}: cannot read: {e.strerror or e}") from None
    if digest is not None and d != digest:
        raise AirframeError(f"{ref}: the airframe file here differs from the campaign's "
                            f"(sha256 {d[:12]} vs {digest[:12]}): same hexftc and airframe "
                            f"file needed wherever episodes run")
    return _load(ref, d)


def warm_up(refs) -> None:
    """Load each airframe and build a companion once (its LP analyses of every 1- and 2-motor
    set and its numba kernels are cached per process), so a worker's first episode costs what
    the others do. Pure caching: no episode's result depends on it."""
    from companion.loop import CompanionLoop

    for ref in refs:
        CompanionLoop(airframe(ref), CompanionConfig())


# --------------------------------------------------------------------------- one flight
@dataclass
class Flight:
    """Truth of one episode, times relative to the episode start (negative: pre-roll)."""

    t_s: np.ndarray  # (N,) at the control rate
    err_horizontal_m: np.ndarray  # (N,) from the hover point / off the circle (radially)
    err_vertical_m: np.ndarray  # (N,) |altitude - reference|
    q_NB: np.ndarray  # (N, 4) w, x, y, z
    omega_rpm: np.ndarray  # (N, n)
    motor_torque_Nm: np.ndarray  # (N, n) τ_m per motor (the plant's motor torque model)
    shaft_energy_J: np.ndarray  # (N,) ∫ Σ τ_m ω dt since the plant started (J)
    faults: list[tuple[float, int]]  # (t_s, motor) as the plant applied them
    detections: list[tuple[float, int, bool]] = field(default_factory=list)  # (t_s, motor, first)
    touchdown: dict | None = None  # first touchdown: t_s, speed_m_s, v_down_m_s, crash
    crashed: bool = False  # the plant's judgement (tilt past 90° in the air, hard touchdown)
    crash_t_s: float = math.nan
    companion: bool = False
    converged_t_s: float = math.nan  # the companion's EKF converged
    strategy_flown: str = ""  # what the companion chose after isolating (e.g. yaw-held)
    failure_class: str = ""
    stopped_early: bool = False  # ``stop`` ended it before the episode's end
    sim_s: float = 0.0  # simulated seconds in all (pre-roll included)


def _wind(spec, start_s: float) -> WindConfig:
    gust = (GustConfig(start_s=start_s, direction_deg=spec.wind_from_deg)
            if spec.gust and spec.wind_mean_m_s > 0 else None)
    return WindConfig(mean_speed_m_s=spec.wind_mean_m_s, from_direction_deg=spec.wind_from_deg,
                      turbulence_sigma_m_s=spec.turbulence_sigma_m_s,
                      turbulence_tau_s=spec.turbulence_tau_s, gust=gust,
                      application_point_sigma_m=spec.application_point_sigma_m)


def fly(spec, stop=None) -> Flight:
    """Fly the episode ``spec`` (:class:`hexftc.campaign.spec.EpisodeSpec`) in process.

    ``stop(t_s, err_horizontal_m, err_vertical_m)`` is asked after every tick of the episode
    (t_s ≥ 0): True ends the flight there (seed 003 ends an episode at the first violation of
    its position rule). A vehicle the plant judges crashed in the air is followed down to
    its touchdown (at most ``fall_timeout_s`` past the episode's end) to score the impact.
    """
    af = airframe(spec.airframe, spec.airframe_digest)
    t0 = preroll_s(spec.phase)
    circle = spec.phase == "circle"
    alt = circle_altitude_m() if circle else spec.altitude_m
    pc = PlantConfig(initial_altitude_m=alt, wind=_wind(spec, t0))
    with_companion = spec.strategy in COMPANION_STRATEGIES
    h = Harness(af, plant=pc, companion=CompanionConfig(strategy=spec.strategy)
                if with_companion else None, seed=int(spec.seed), with_companion=with_companion)
    v = h.vehicle
    if not with_companion:
        v.params.set("MC_MIXER_MODE", _MIXER_MODE[spec.strategy])
    for j, m in enumerate(spec.failed_motors):
        v.schedule_motor_failure(int(m), t0 + spec.fail_at_s + j * spec.stagger_s,
                                 spec.failure_kind, spec.effectiveness)
    c = np.asarray(CIRCLE.center_N_m, float)
    ref = c if circle else np.array([0.0, 0.0, -alt])
    t_end = t0 + spec.duration_s
    ts, pos, qs, ws, taus, es = [], [], [], [], [], []
    orbit_sent = False
    crash_t = math.nan
    stopped = False
    while True:
        h.tick()
        tr = v.truth
        t = tr.time_us * 1e-6
        p = tr.pos_N_m
        ts.append(t)
        pos.append(p)
        qs.append(tr.q_NB)
        ws.append(tr.omega_rpm)
        taus.append(tr.motor_torque_Nm)
        es.append(tr.shaft_energy_J)
        if circle and not orbit_sent and t >= ORBIT_AT_S - 1e-9:
            orbit(v, CIRCLE)
            orbit_sent = True
        if v.last_touchdown is not None:
            break  # started in the air: any touchdown is a ground impact and ends it
        if v.crashed:
            if math.isnan(crash_t):
                crash_t = t
            if t >= max(t_end, crash_t + spec.fall_timeout_s) - 1e-9:
                break
            continue
        if t >= t_end - 1e-9:
            break
        if stop is not None and t >= t0:
            eh, ev = _errors(np.asarray(p)[None, :], ref, circle)
            if stop(t - t0, float(eh[0]), float(ev[0])):
                stopped = True
                break
    h.close()
    t_s = np.asarray(ts) - t0
    pos_a = np.asarray(pos, float)
    eh, ev = _errors(pos_a, ref, circle)
    f = Flight(t_s=t_s, err_horizontal_m=eh, err_vertical_m=ev, q_NB=np.asarray(qs, float),
               omega_rpm=np.asarray(ws, float), motor_torque_Nm=np.asarray(taus, float),
               shaft_energy_J=np.asarray(es, float),
               faults=[(e.time_us * 1e-6 - t0, int(e.data.get("motor")))
                       for e in v.events if e.kind == "fault"],
               crashed=bool(v.crashed), crash_t_s=(v.crash_info["t_s"] - t0) if v.crash_info
               else math.nan, companion=with_companion, stopped_early=stopped,
               sim_s=float(ts[-1]) if ts else 0.0)
    td = v.last_touchdown
    if td is not None:
        f.touchdown = {"t_s": td["t_s"] - t0, "speed_m_s": td["speed_m_s"],
                       "v_down_m_s": td["v_down_m_s"], "crash": td["crash"]}
    loop = h.loop
    if loop is not None:
        f.detections = [(d.time_us * 1e-6 - t0, int(d.motor), bool(d.first))
                        for d in loop.detections]
        f.converged_t_s = loop.converged_at_us * 1e-6 - t0 if loop.converged_at_us >= 0 else math.nan
        st = loop.status
        f.strategy_flown = st.strategy
        f.failure_class = st.failure_class
    return f


def _errors(p: np.ndarray, ref: np.ndarray, circle: bool) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal and vertical distance from the phase's reference (hover point, or the
    circle: radial distance off it and height error)."""
    dv = np.abs(p[:, 2] - ref[2])
    if circle:
        dh = np.abs(circle_cross_track_m(p, ref, CIRCLE.radius_m))
    else:
        dh = np.hypot(p[:, 0] - ref[0], p[:, 1] - ref[1])
    return dh, dv
