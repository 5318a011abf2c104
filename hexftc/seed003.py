"""Seed 003 reproduced: vehicle A (``uam-seed003-a``), its LQR, Fig. 10's wind campaign and
the rotor failure of Section IV-B (``hexftc reproduce seed003``; docs/seed003.md).

An episode (:func:`fly_episode`) is a pure function of its :class:`Seed003Episode`: the
truth plant (:class:`sitl_plant.physics.Physics`, RK4 at 1 kHz, motors with their 40 ms lag,
66 N m torque limit and no braking) hovering vehicle A at the linearisation point under the
paper's LQR (:class:`companion.control.seed003_lqr.Seed003LqrController`, full state feedback
from the truth state, as the paper's Drake simulation does), in seed 003's wind
(:data:`hexcore.scenarios.SEED003_FIG10`). Its random draws come from
``SeedSequence([base_seed, wind cell, index])`` and do not depend on the cost set or the
controller, so the three cost sets (and the two failure controllers) meet the same winds
(common random numbers). The metrics are :mod:`hexcore.scoring`'s ``seed003_*`` (eqs. 63-73).

Episodes run in this process, on a local process pool (``--jobs``) or on Dask (``--dask
local|ADDRESS``), the executors of ``hexftc campaign``'s pattern; the rows are the same
whichever ran them.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from hexcore.errors import ConfigError
from hexcore.scenarios import SEED003_FIG10, WindCampaignScenario

__all__ = ["Seed003Episode", "seed003_wind", "fly_episode", "campaign_specs", "failure_specs",
           "run_specs", "summarise", "gains_report", "PAPER_VEHICLE_A", "DEFAULT_EPISODES",
           "DEFAULT_AIRFRAME"]

DEFAULT_AIRFRAME = "uam-seed003-a"
#: Episodes per (cost set, wind speed) point by default (a tenth of the paper's 500):
#: 3 x 7 x 50 = 1050 episodes of 15 s, about 8 CPU-minutes at ~0.5 s each (unstable ones stop
#: early), so about 4 minutes on 2 free cores and inside 20 on 2 shared ones (docs/seed003.md).
DEFAULT_EPISODES = 50
#: Rotor-failure episodes per wind with the whole companion in the loop by default: each
#: flies the plant's sensors, the EKF and the detector at the tick rate (about 30 s of CPU
#: for 18 s of simulation), so a few, not the oracle rows' ten.
DEFAULT_COMPANION_EPISODES = 3
#: The paper's quoted figures for vehicle A (Section IV-A, Fig. 10), for the table.
PAPER_VEHICLE_A = {
    "nominal_stability_pct_above_10_m_s": 92.36,
    "nominal_stability_pct_at_30_m_s": 26.2,
    "nominal_r_xy_m_at_30_m_s": 4.0,
    "nominal_r_z_m_at_30_m_s": 1.2,
    "loose": "slightly more stable, less power, much larger translation and yaw error",
    "tight": "less stable, much smaller position error",
}


#: Mean winds of the rotor-failure comparison: still air (the paper's Fig. 12 shows no wind)
#: and a moderate 10 m/s.
FAILURE_WINDS_M_S = (0.0, 10.0)


@dataclass(frozen=True)
class Seed003Episode:
    cost_set: str
    wind_mean_m_s: float
    index: int
    base_seed: int = 0
    airframe: str = DEFAULT_AIRFRAME
    duration_s: float = SEED003_FIG10.duration_s
    control_rate_hz: float = 1000.0
    fail_motor: int = 0  # 0: no failure
    fail_at_s: float = SEED003_FIG10.fail_at_s
    #: after a failure: "unchanged" (the paper) | "reconfigured" (the LQR rebuilt by an oracle
    #: ``reconfigure_delay_s`` after it) | "companion" (the whole companion in the loop:
    #: :func:`fly_companion_episode`)
    controller: str = "unchanged"
    reconfigure_delay_s: float = 0.0  # isolation latency assumed for "reconfigured"

    @property
    def id(self) -> str:
        return (f"{self.cost_set}-w{self.wind_mean_m_s:g}-f{self.fail_motor}-{self.controller}"
                f"-s{self.base_seed}-i{self.index}")


def seed003_wind(scenario: WindCampaignScenario, mean_m_s: float, from_deg: float):
    """Seed 003's wind (eqs. 35-41) as the plant's :class:`WindConfig`: the paper's K, τ for
    the turbulence and the application point read as its explicit-Euler processes
    (:func:`sitl_plant.config.seed003_turbulence_sigma`: 2.24 m/s and 0.32 m), the gust of
    eqs. 38-40 from ``gust_start_s`` along the mean wind. Only data differs from the
    hexarotor's seed 003 wind."""
    from sitl_plant.config import GustConfig, WindConfig, seed003_turbulence_sigma

    dt = scenario.gauss_markov_dt_s
    gust = (GustConfig(start_s=scenario.gust_start_s, direction_deg=from_deg)
            if mean_m_s > 0 else None)
    return WindConfig(
        mean_speed_m_s=mean_m_s, from_direction_deg=from_deg,
        turbulence_sigma_m_s=seed003_turbulence_sigma(scenario.turbulence_K,
                                                      scenario.turbulence_tau_s, dt),
        turbulence_tau_s=scenario.turbulence_tau_s, gust=gust,
        application_point_sigma_m=seed003_turbulence_sigma(
            scenario.application_point_K, scenario.application_point_tau_s, dt),
        application_point_tau_s=scenario.application_point_tau_s)


def _rng(spec: Seed003Episode) -> np.random.Generator:
    # the cell is the wind speed (and failed motor); not the cost set nor the controller
    cell = int(round(spec.wind_mean_m_s * 1000)) * 100 + spec.fail_motor
    return np.random.default_rng(np.random.SeedSequence([spec.base_seed, cell, spec.index]))


def fly_episode(spec: Seed003Episode, scenario: WindCampaignScenario = SEED003_FIG10,
                record: bool = False) -> dict:
    """Fly one episode; returns its row: the spec, the metrics of
    :func:`hexcore.scoring.seed003_episode`, the wind direction and the wall time."""
    from companion.control.controller import ControlInput, Strategy
    from companion.control.seed003_lqr import Seed003LqrController
    from hexcore.frames import quat_to_dcm, tilt_from_dcm_rad
    from hexcore.gains import SEED003_BRYSON
    from hexcore.scoring import seed003_episode, seed003_first_unstable
    from sitl_plant.physics import NOISE_COLS, Physics

    if spec.controller == "companion":
        return fly_companion_episode(spec, scenario, record)
    t_wall = time.perf_counter()
    af = _airframe(spec.airframe)
    rng = _rng(spec)
    from_deg = float(rng.uniform(0.0, 360.0))
    ph = Physics(af, wind=seed003_wind(scenario, spec.wind_mean_m_s, from_deg), imu_noise=False)
    ctrl = Seed003LqrController(af, None, 1.0 / spec.control_rate_hz, cost_set=spec.cost_set,
                                reconfigure=False)
    threshold = SEED003_BRYSON[spec.cost_set]["instability_m"]
    pos0 = np.array([0.0, 0.0, -100.0])  # high enough that the ground is never in play
    w_op = np.sqrt(ctrl.u_op)
    ph.reset(pos_N_m=pos0, omega_rpm=w_op, on_ground=False)
    steps = int(round(1000.0 / spec.control_rate_hz))
    if abs(steps * spec.control_rate_hz - 1000.0) > 1e-6:
        raise ConfigError(f"control rate {spec.control_rate_hz} Hz must divide the 1 kHz plant")
    n_ticks = int(round(spec.duration_s * spec.control_rate_hz))
    noise = rng.standard_normal((n_ticks * steps, NOISE_COLS))
    lo, hi = af.motor.omega_min_rpm, af.motor.omega_max_rpm
    t = np.empty(n_ticks + 1)
    err = np.empty((n_ticks + 1, 3))
    tilt = np.empty(n_ticks + 1)
    yaw_err = np.empty(n_ticks + 1)
    energy = np.empty(n_ticks + 1)
    zero3 = np.zeros(3)
    yaw0 = None
    fail_tick = (int(round(spec.fail_at_s * spec.control_rate_hz)) if spec.fail_motor else -1)
    reconf_tick = (fail_tick + int(round(spec.reconfigure_delay_s * spec.control_rate_hz))
                   if spec.fail_motor and spec.controller == "reconfigured" else -1)
    x = ph.x
    end = n_ticks
    for k in range(n_ticks + 1):
        q = x[6:10]
        R = quat_to_dcm(q)
        yaw = math.atan2(R[1, 0], R[0, 0])
        if yaw0 is None:
            yaw0 = yaw
        t[k] = ph.time_s
        err[k] = x[0:3] - pos0
        tilt[k] = tilt_from_dcm_rad(R)
        yaw_err[k] = math.atan2(math.sin(yaw - yaw0), math.cos(yaw - yaw0))
        energy[k] = ph.shaft_energy_J
        if k % 100 == 0 and seed003_first_unstable(err[k:k + 1], tilt[k:k + 1],
                                                   threshold) is not None:
            end = k  # seed 003 stops an unstable episode: nothing after it counts
            break
        if k == n_ticks:
            break
        if k == fail_tick:
            ph.set_fault(spec.fail_motor, "off")
        if k == reconf_tick:
            s = Strategy(name="seed003-lqr", failure_class="full", failed=(spec.fail_motor,))
            ctrl = Seed003LqrController(af, s, 1.0 / spec.control_rate_hz,
                                        cost_set=spec.cost_set, reconfigure=True)
            ctrl.yaw0 = yaw0
        out = ctrl.step(ControlInput(pos_N_m=x[0:3], vel_N_m_s=x[3:6], R_NB=R,
                                     omega_B_rad_s=x[10:13], pos_ref_N_m=pos0,
                                     vel_ref_N_m_s=zero3, yaw_ref_rad=yaw0))
        ph.command_normalised(out.command, lo, hi)  # the plant's own per-tick path
        ph.advance(steps, noise[k * steps:(k + 1) * steps])
    n = end + 1
    m = seed003_episode(t[:n], err[:n], tilt[:n], yaw_err[:n], energy[:n], threshold)
    row = {**asdict(spec), "id": spec.id, "wind_from_deg": from_deg, **m,
           "t_end_s": float(t[n - 1]), "wall_s": time.perf_counter() - t_wall}
    if record:
        row["trace"] = {"t_s": t[:n], "pos_err_N_m": err[:n], "tilt_rad": tilt[:n],
                        "yaw_err_rad": yaw_err[:n]}
    return row


#: Simulation time the companion episode's plant runs before the episode's clock starts: the
#: EKF converges (2.2 s in still air) and the plug-in LQR engages first.
COMPANION_START_S = 3.0


def fly_companion_episode(spec: Seed003Episode, scenario: WindCampaignScenario = SEED003_FIG10,
                          record: bool = False) -> dict:
    """One failure episode with the companion in the loop instead of an oracle: the plant
    (:class:`sitl_plant.vehicle.Vehicle`: sensors with their noise, ESC speed telemetry, the
    same RK4 physics) flies vehicle A at 100 m in the episode's wind; the companion
    (:class:`companion.loop.CompanionLoop`, in process) estimates the state with its EKF, flies
    seed 003's LQR as its plug-in controller from the start (engaged at 1 m, once converged),
    isolates the failed rotor from the sensor stream and rebuilds the LQR for the rotors left
    (``Seed003LqrController.factory(cost_set, reconfigure=True)``) when it does.

    The episode's clock starts :data:`COMPANION_START_S` after the plant's (wind, gust and the
    failure shifted by as much; the turbulence is stationary). Position, tilt, yaw and shaft
    energy are the plant's truth, scored by eqs. 63-73 as the other episodes; the row adds the
    isolation (``detected_motor``, ``detection_ms`` after the failure, ``detection_source``,
    ``other_declared``: motors declared that did not fail, ``controller_without``: the rotors
    the companion's last LQR was built without)."""
    from companion.control.seed003_lqr import Seed003LqrController
    from companion.loop import CompanionConfig
    from hexcore.frames import quat_to_dcm, tilt_from_dcm_rad
    from hexcore.gains import SEED003_BRYSON
    from hexcore.scoring import seed003_episode, seed003_first_unstable
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    t_wall = time.perf_counter()
    af = _airframe(spec.airframe)
    rng = _rng(spec)
    from_deg = float(rng.uniform(0.0, 360.0))
    wind = seed003_wind(scenario, spec.wind_mean_m_s, from_deg)
    if wind.gust is not None:
        wind = replace(wind, gust=replace(wind.gust,
                                          start_s=wind.gust.start_s + COMPANION_START_S))
    seed = int(rng.integers(0, 2**31 - 1))
    h = Harness(af, plant=PlantConfig(initial_altitude_m=100.0, wind=wind),
                companion=CompanionConfig(plugin_engage_height_m=1.0),
                controller_factory=Seed003LqrController.factory(spec.cost_set), seed=seed)
    v = h.vehicle
    h.run(COMPANION_START_S)
    if not v.override_engaged:
        raise RuntimeError(f"{spec.id}: the companion's LQR did not engage within "
                           f"{COMPANION_START_S:g} s (state {h.loop.status.state})")
    t0 = v.time_s
    pos0 = np.array(v.truth.pos_N_m, float)
    yaw0 = None
    if spec.fail_motor:
        v.schedule_motor_failure(spec.fail_motor, t0 + spec.fail_at_s, "off", 0.0)
    threshold = SEED003_BRYSON[spec.cost_set]["instability_m"]
    n_ticks = int(round(spec.duration_s / v.tick_dt_s))
    t = np.empty(n_ticks + 1)
    err = np.empty((n_ticks + 1, 3))
    tilt = np.empty(n_ticks + 1)
    yaw_err = np.empty(n_ticks + 1)
    energy = np.empty(n_ticks + 1)
    end = n_ticks + 1
    for k in range(n_ticks + 1):
        tr = v.truth
        R = quat_to_dcm(np.asarray(tr.q_NB, float))
        yaw = math.atan2(R[1, 0], R[0, 0])
        yaw0 = yaw if yaw0 is None else yaw0
        t[k] = tr.time_us * 1e-6 - t0
        err[k] = np.asarray(tr.pos_N_m, float) - pos0
        tilt[k] = tilt_from_dcm_rad(R)
        yaw_err[k] = math.atan2(math.sin(yaw - yaw0), math.cos(yaw - yaw0))
        energy[k] = tr.shaft_energy_J
        if v.crashed or seed003_first_unstable(err[k:k + 1], tilt[k:k + 1],
                                               threshold) is not None:
            end = k + 1  # unstable: nothing after it counts (as fly_episode)
            break
        if k < n_ticks:
            h.tick()
    h.close()
    m = seed003_episode(t[:end], err[:end], tilt[:end], yaw_err[:end], energy[:end], threshold)
    t_fail_us = int(round((t0 + spec.fail_at_s) * 1e6))
    dets = [d for d in h.loop.detector.detections if d.kind != "restored"]
    first = next((d for d in dets if d.time_us >= t_fail_us), None) if spec.fail_motor else None
    row = {**asdict(spec), "id": spec.id, "wind_from_deg": from_deg, **m,
           "t_end_s": float(t[end - 1]), "wall_s": time.perf_counter() - t_wall,
           "detected_motor": first.motor if first else 0,
           "detection_ms": ((first.time_us - t_fail_us) / 1000.0) if first else math.nan,
           "detection_source": first.source if first else "",
           "other_declared": sorted({d.motor for d in dets if d.motor != spec.fail_motor}),
           # the rotors the companion's controller was last built without (its LQR's "out")
           "controller_without": list(getattr(h.loop.controller, "out", ()))}
    if record:
        row["trace"] = {"t_s": t[:end], "pos_err_N_m": err[:end], "tilt_rad": tilt[:end],
                        "yaw_err_rad": yaw_err[:end]}
    return row


_AIRFRAMES: dict = {}


def _airframe(ref: str):
    from hexcore.airframe import load_airframe

    if ref not in _AIRFRAMES:
        _AIRFRAMES[ref] = load_airframe(ref)
    return _AIRFRAMES[ref]


# --------------------------------------------------------------------------- campaigns
def campaign_specs(episodes: int, cost_sets=("loose", "nominal", "tight"), winds=None,
                   base_seed: int = 0, airframe: str = DEFAULT_AIRFRAME,
                   scenario: WindCampaignScenario = SEED003_FIG10) -> list[Seed003Episode]:
    """Fig. 10's grid: every cost set x mean wind speed x ``episodes`` indices."""
    winds = scenario.wind_speeds_m_s if winds is None else winds
    return [Seed003Episode(cost_set=c, wind_mean_m_s=float(w), index=i, base_seed=base_seed,
                           airframe=airframe, duration_s=scenario.duration_s)
            for c in cost_sets for w in winds for i in range(episodes)]


def failure_specs(episodes: int, motors=(1,), wind_m_s: float = 0.0, base_seed: int = 0,
                  airframe: str = DEFAULT_AIRFRAME, reconfigure_delay_s: float = 0.1,
                  scenario: WindCampaignScenario = SEED003_FIG10,
                  companion_episodes: int = 0) -> list[Seed003Episode]:
    """Section IV-B: one rotor off at t_f = 2 s, nominal set, the unchanged LQR beside the
    reconfigured one (same draws), and ``companion_episodes`` with the companion isolating
    the failure itself (:func:`fly_companion_episode`; the first draws of the same cells)."""
    count = {"unchanged": episodes, "reconfigured": episodes, "companion": companion_episodes}
    return [Seed003Episode(cost_set="nominal", wind_mean_m_s=float(wind_m_s), index=i,
                           base_seed=base_seed, airframe=airframe, fail_motor=int(m),
                           fail_at_s=scenario.fail_at_s, controller=c,
                           reconfigure_delay_s=reconfigure_delay_s if c == "reconfigured" else 0.0,
                           duration_s=scenario.duration_s)
            for m in motors for c, k in count.items() for i in range(k)]


def run_specs(specs, jobs: int = 1, dask: str | None = None, progress=None) -> list[dict]:
    """Fly every spec in this process (``jobs`` 1), a spawn pool, or on Dask — the campaign's
    executors (:func:`hexftc.campaign.executors.make_executor`) with :func:`fly_episode` as
    the task; rows in spec order."""
    from hexftc.campaign.executors import make_executor

    specs = list(specs)
    rows: dict[str, dict] = {}
    ex = make_executor(jobs, dask, n_tasks=len(specs), task=fly_episode)
    try:
        for row in ex.run(specs):
            rows[row["id"]] = row
            if progress is not None:
                progress(len(rows), len(specs))
    except BaseException:
        ex.terminate()
        raise
    ex.close()
    return [rows[s.id] for s in specs]


def summarise(rows) -> list[dict]:
    """One line per (cost set, wind speed, failed motor, controller): eqs. 63-73."""
    from hexcore.scoring import seed003_aggregate

    groups: dict = {}
    for r in rows:
        key = (r["cost_set"], r["wind_mean_m_s"], r["fail_motor"], r["controller"])
        groups.setdefault(key, []).append(r)
    out = []
    for (c, w, f, ctl), rs in groups.items():
        line = {"cost_set": c, "wind_mean_m_s": w, "fail_motor": f, "controller": ctl,
                **seed003_aggregate(rs)}
        if ctl == "companion" and f:
            lat = [r["detection_ms"] for r in rs if r["detected_motor"] == f]
            line.update(isolated_right=len(lat), n_other_declared=sum(
                        bool(r["other_declared"]) for r in rs),
                        detection_ms_median=float(np.median(lat)) if lat else math.nan,
                        detection_ms_max=float(max(lat)) if lat else math.nan)
        out.append(line)
    return out


# --------------------------------------------------------------------------- gains
def gains_report(af, cost_set: str, failed=()) -> dict:
    """``hexftc gains --lqr --bryson SET``: seed 003's K and the closed-loop eigenvalues."""
    from hexcore.gains import SEED003_BRYSON, seed003_lqr
    from hexcore.linearize import FULL_STATE_ORDER, controllability_rank

    d = seed003_lqr(af, cost_set, failed)
    ev = d.closed_loop_eigenvalues
    n_op = np.sqrt(d.u_op_rpm2)
    return {
        "airframe": af.name, "failed": list(d.failed), "model": "seed003-reduced-12",
        "method": "lqr", "cost_set": cost_set, "bryson_table6": SEED003_BRYSON[cost_set],
        "bryson": {"max_state": (1.0 / np.sqrt(np.diag(d.Q))).tolist(),
                   "max_du_rpm2": d.u_max_rpm2,
                   "reference": "seed 003 Table 6, eqs. 51-53; u_bar 50 rad/s on n is "
                                "2 n_op u_bar on u = n^2"},
        "state_order": list(FULL_STATE_ORDER), "motor_order": list(d.remaining),
        "operating_point": {"source": "least-norm level hover",
                            "rpm": n_op.tolist(), "rad_s": (n_op * math.pi / 30).tolist()},
        "controllability_rank": controllability_rank(d.A, d.B), "n_states": 12,
        "K": d.K.tolist(), "K_units": "rpm^2 per state unit (m, m/s, rad, rad/s)",
        "closed_loop_eigenvalues": [float(e.real) for e in ev],
        "closed_loop_eigenvalues_imag": [float(e.imag) for e in ev],
        "stable": bool(np.all(ev.real < 0)),
    }


# --------------------------------------------------------------------------- reproduce
def _fmt(v, nd=2):
    return "   nan" if v is None or not math.isfinite(v) else f"{v:6.{nd}f}"


def table_lines(summary) -> list[str]:
    lines = [f"{'set':<8}{'wind':>5}{'fail':>5} {'controller':<13}{'N':>4}{'stable%':>8}"
             f"{'P_m kW':>8}{'r_xy m':>8}{'r_z m':>8}{'eta_xy':>8}{'eta_z':>8}"]
    for s in summary:
        lines.append(f"{s['cost_set']:<8}{s['wind_mean_m_s']:>5g}{s['fail_motor']:>5} "
                     f"{s['controller']:<13}{s['n_episodes']:>4}{s['stability_pct']:>8.1f}"
                     f"{_fmt(s['power_W'] / 1000.0 if math.isfinite(s['power_W']) else math.nan):>8}"
                     f"{_fmt(s['r_xy_m']):>8}{_fmt(s['r_z_m'], 3):>8}"
                     f"{_fmt(s['eta_xy_deg'], 1):>8}{_fmt(s['eta_z_deg'], 1):>8}")
    return lines


def paper_comparison(summary) -> dict:
    """The reproduction's figures the paper quotes, beside the paper's."""
    nom = [s for s in summary if s["cost_set"] == "nominal" and s["fail_motor"] == 0]
    above = [s for s in nom if s["wind_mean_m_s"] > 10]
    n_above = sum(s["n_episodes"] for s in above)
    st_above = (100.0 * sum(s["n_stable"] for s in above) / n_above) if n_above else math.nan
    at30 = [s for s in nom if s["wind_mean_m_s"] == 30.0]
    a30 = at30[0] if at30 else None
    by_set = {}
    for c in ("loose", "nominal", "tight"):
        ss = [s for s in summary if s["cost_set"] == c and s["fail_motor"] == 0]
        n = sum(s["n_episodes"] for s in ss)
        by_set[c] = {"stability_pct_all_winds": 100.0 * sum(s["n_stable"] for s in ss) / n
                     if n else math.nan,
                     "r_xy_m_at_30": next((s["r_xy_m"] for s in ss if s["wind_mean_m_s"] == 30),
                                          math.nan)}
    return {
        "nominal_stability_pct_above_10_m_s": {"paper": 92.36, "here": st_above},
        "nominal_stability_pct_at_30_m_s": {"paper": 26.2,
                                            "here": a30["stability_pct"] if a30 else math.nan},
        "nominal_r_xy_m_at_30_m_s": {"paper": 4.0, "here": a30["r_xy_m"] if a30 else math.nan},
        "nominal_r_z_m_at_30_m_s": {"paper": 1.2, "here": a30["r_z_m"] if a30 else math.nan},
        "by_cost_set": by_set,
        "rotor_failure": [
            {k: s[k] for k in ("wind_mean_m_s", "fail_motor", "controller", "n_episodes",
                               "stability_pct", "r_xy_m", "r_z_m", "eta_xy_deg", "eta_z_deg",
                               "power_W", "isolated_right", "n_other_declared",
                               "detection_ms_median", "detection_ms_max") if k in s}
            for s in summary if s["fail_motor"] != 0],
    }


def plot(summary, out_dir: Path) -> Path:
    """Fig. 10's layout for vehicle A: one column per cost set, rows stability %, mean power,
    r_xy, r_z, eta_xy, eta_z against the mean wind speed; the paper's quoted points marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [("stability_pct", "stability (%)"), ("power_W", "mean power (kW)"),
            ("r_xy_m", r"$\hat r_{xy}$ (m)"), ("r_z_m", r"$\hat r_z$ (m)"),
            ("eta_xy_deg", r"$\hat\eta_{xy}$ (deg)"), ("eta_z_deg", r"$\hat\eta_z$ (deg)")]
    sets = ("loose", "nominal", "tight")
    fig, axes = plt.subplots(len(rows), 3, figsize=(11, 14), sharex=True)
    for j, c in enumerate(sets):
        ss = sorted((s for s in summary if s["cost_set"] == c and s["fail_motor"] == 0),
                    key=lambda s: s["wind_mean_m_s"])
        w = [s["wind_mean_m_s"] for s in ss]
        for i, (key, label) in enumerate(rows):
            ax = axes[i, j]
            y = [s[key] / (1000.0 if key == "power_W" else 1.0) for s in ss]
            ax.plot(w, y, "o-", color="C0", label="vehicle A (hexftc)")
            if c == "nominal":
                paper = {"stability_pct": (30, 26.2), "r_xy_m": (30, 4.0), "r_z_m": (30, 1.2)}
                if key in paper:
                    ax.plot(*paper[key], "s", color="C3", label="paper (quoted)")
                if key == "stability_pct":
                    ax.axhline(92.36, color="C3", ls=":", lw=1, label="paper: 92.36 % > 10 m/s")
            if i == 0:
                ax.set_title(f"{c} (N = {ss[0]['n_episodes'] if ss else 0} per point)")
            if j == 0:
                ax.set_ylabel(label)
            if i == len(rows) - 1:
                ax.set_xlabel("mean wind speed (m/s)")
            ax.grid(alpha=0.3)
    axes[0, 1].legend(fontsize=7, loc="lower left")
    fig.suptitle("Seed 003 Fig. 10, vehicle A: wind rejection (averaged over stable episodes)")
    fig.tight_layout()
    p = out_dir / "fig10_vehicle_a.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p


def _number(text, flag: str, kind=int, lo=1, hi=100000):
    try:
        v = kind(text)
    except (TypeError, ValueError):
        raise ConfigError(f"{flag}: must be a number (got {text!r})") from None
    if not lo <= v <= hi:
        raise ConfigError(f"{flag}: must be in [{lo:g}, {hi:g}] (got {text})")
    return v


def run_reproduce(args) -> int:
    from hexcore.errors import make_output_dir
    from hexcore.jsonout import dumps

    episodes = (_number(args.episodes, "--episodes") if args.episodes is not None
                else DEFAULT_EPISODES)
    fail_eps = (_number(args.failure_episodes, "--failure-episodes")
                if args.failure_episodes is not None else max(1, min(episodes, 10)))
    comp_eps = (_number(args.companion_episodes, "--companion-episodes", lo=0)
                if getattr(args, "companion_episodes", None) is not None
                else min(fail_eps, DEFAULT_COMPANION_EPISODES))
    jobs = _number(args.jobs, "--jobs", hi=256) if args.jobs is not None else 2
    out = Path(args.out if args.out is not None else "runs/seed003")
    make_output_dir(str(out), "--out")
    af_ref = DEFAULT_AIRFRAME if args.airframe in (None, "hex-seed000") else args.airframe
    af = _airframe(af_ref)
    winds = SEED003_FIG10.wind_speeds_m_s
    if args.wind is not None:
        try:
            winds = tuple(float(w) for w in str(args.wind).split(","))
        except ValueError:
            raise ConfigError(f"--wind: comma-separated speeds in m/s (got {args.wind!r})") from None
    scenario = SEED003_FIG10
    if args.duration is not None:
        from dataclasses import replace

        d = _number(args.duration, "--duration", float, 2.5, 600.0)
        scenario = replace(scenario, duration_s=d)
    specs = campaign_specs(episodes, winds=winds, airframe=af_ref, scenario=scenario)
    fspecs = [f for w in FAILURE_WINDS_M_S
              for f in failure_specs(fail_eps, motors=(scenario.fail_motor,), wind_m_s=w,
                                     airframe=af_ref, scenario=scenario,
                                     companion_episodes=comp_eps)]
    where = (f"Dask {args.dask}" if args.dask else
             ("this process" if jobs == 1 else f"a local pool of {jobs} workers"))
    print(f"hexftc reproduce seed003: vehicle A ({af.name}, {af.n_rotors} rotors, "
          f"{af.mass_kg:g} kg): {len(specs)} wind episodes ({episodes} per point: 3 cost sets x "
          f"{len(winds)} mean winds {', '.join(f'{w:g}' for w in winds)} m/s, "
          f"{scenario.duration_s:g} s each; the paper flew 500) + {len(fspecs)} rotor-"
          f"failure episodes (motor {scenario.fail_motor} off at {scenario.fail_at_s:g} s, "
          f"{fail_eps} per controller and wind; {comp_eps} with the companion isolating it), "
          f"on {where}", flush=True)
    t0 = time.perf_counter()
    last = [0.0]

    def progress(done, n):
        now = time.perf_counter()
        if now - last[0] > 30 or done == n:
            last[0] = now
            print(f"  {done}/{n} episodes, {now - t0:.0f} s", flush=True)

    rows = run_specs(specs + fspecs, jobs=jobs, dask=args.dask, progress=progress)
    wall = time.perf_counter() - t0
    summary = summarise(rows)
    comp = paper_comparison(summary)
    for r in rows:
        r.pop("trace", None)
    (out / "episodes.jsonl").write_text("".join(dumps(r) + "\n" for r in rows))
    doc = {"airframe": af.name, "episodes_per_point": episodes, "episodes_total": len(rows),
           "failure_episodes_per_controller": fail_eps,
           "companion_failure_episodes_per_wind": comp_eps, "wall_s": wall,
           "cpu_s": float(sum(r["wall_s"] for r in rows)), "summary": summary,
           "paper_comparison": comp, "paper_quoted": PAPER_VEHICLE_A}
    (out / "summary.json").write_text(dumps(doc, indent=2))
    png = plot(summary, out)
    for line in table_lines(summary):
        print("  " + line)
    print("  against the paper (vehicle A, nominal set):")
    for k in ("nominal_stability_pct_above_10_m_s", "nominal_stability_pct_at_30_m_s",
              "nominal_r_xy_m_at_30_m_s", "nominal_r_z_m_at_30_m_s"):
        print(f"    {k}: paper {comp[k]['paper']:g}, here {_fmt(comp[k]['here'])}")
    for s_ in summary:
        if s_["controller"] == "companion" and s_["fail_motor"]:
            print(f"    companion at {s_['wind_mean_m_s']:g} m/s: motor {s_['fail_motor']} "
                  f"isolated in {s_['isolated_right']}/{s_['n_episodes']} episodes (median "
                  f"{_fmt(s_['detection_ms_median'], 0)} ms, max "
                  f"{_fmt(s_['detection_ms_max'], 0)} ms after the failure), other motors "
                  f"declared in {s_['n_other_declared']}")
    for c, v in comp["by_cost_set"].items():
        print(f"    {c}: stability over all winds {_fmt(v['stability_pct_all_winds'], 1)} %, "
              f"r_xy at 30 m/s {_fmt(v['r_xy_m_at_30'])} m")
    print(f"  ran {len(rows)} episodes in {wall:.0f} s; wrote {out / 'summary.json'}, "
          f"{out / 'episodes.jsonl'}, {png}")
    return 0
