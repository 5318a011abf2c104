"""hexftc compare: the cascade against seeds 004 and 002 on the same seeded in-process flights.

Every flight is :func:`hexftc.paperflight.fly` (truthful plant: motor lag and limits, drag,
sensor noise; controllers on the truth state, as the papers' simulations): the same plant
seed, initial state, disturbance and reference for each controller, so the numbers differ
only by the controller.

* **circle** (seed 004 §V): r = 10 m at 20 m, α = 3 m/s, from the paper's initial state, on
  the paper's quadrotor (``quad-seed004``); the cascade follows a carrot moving on the circle
  at α from the start point (what the autopilot's orbit hands it), seed 004 flies the circle
  itself. Also α = 15 m/s (beyond α²/r < g) and the seed 000 hexarotor with motor 1 failing
  at 25 s (each controller on its companion strategy's motors, isolated after 16 ms).
* **square** (seed 002 §V): the waypoint square at 2 m, 5 s legs, ψ0 = 0.5 rad, +1 kg at
  13.5 s, with seed 002's disturbance as the paper writes it, on ``hex-seed002``.
* **wind**: the circle (seed 000 hexarotor, and the paper's quadrotor) and the square
  without payload, in a steady 5 m/s wind and in seed 003's wind (8 m/s mean, its
  turbulence σ 2.24 m/s per axis with τ 10 s, and its gust).

Figures: position error (cross-track for circles), peak tilt / roll-pitch, saturation (the
mean fraction of running motors on a limit), crash. ``--out DIR`` writes ``compare.json``
and ``compare.png``. See docs/seed004-002.md.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from companion.control.controller import CascadeController, Strategy
from companion.control.plugins import SEED002_RETUNED, SEED004_INTEGRAL
from companion.control.seed002 import Seed002Controller
from companion.control.seed004 import Seed004Circle, Seed004Controller
from hexcore import scoring
from hexcore.scenarios import (
    PATH_SEED004_ALPHA3,
    SQUARE_SEED002,
    PathFollowScenario,
    WaypointScenario,
)
from hexftc.paperflight import InitialState, fly
from hexftc.references import waypoint_reference
from sitl_plant.config import PlantConfig, WindConfig

__all__ = ["fly_circle", "fly_square", "compare", "configure", "run"]

NOMINAL = Strategy(name="nominal", failure_class="full", yaw_mode="held")


class _Cascade:
    """The companion's cascade as a plug-in, reconfigured the way CompanionLoop does."""

    def __init__(self, af, tick_s=0.004):
        self.af = af
        self.tick_s = tick_s
        self.c = CascadeController(af, NOMINAL, tick_s)

    def reconfigure(self, s: Strategy) -> None:
        old = self.c
        self.c = CascadeController(self.af, s, self.tick_s)
        self.c.int_N = old.int_N.copy()

    def step(self, x):
        return self.c.step(x)


def _make(controller: str, circle: Seed004Circle | None = None):
    if controller == "cascade":
        return lambda af: _Cascade(af)
    if controller == "seed004":
        return lambda af: Seed004Controller(af, circle)
    if controller == "seed004-integral":
        return lambda af: Seed004Controller(af, circle, gains=SEED004_INTEGRAL)
    if controller == "seed002":
        return lambda af: Seed002Controller(af)
    if controller == "seed002-retuned":
        return lambda af: Seed002Controller(af, gains=SEED002_RETUNED)
    if controller == "seed002-no-observer":
        return lambda af: Seed002Controller(af, observer=False)
    from hexcore.errors import ConfigError

    raise ConfigError(f"controller {controller!r} unknown")


def _sat(f) -> dict:
    s = f.saturation if len(f.saturation) else np.zeros(1)
    return {"saturation_mean": float(np.mean(s)), "saturated_ticks": float(np.mean(s > 0))}


def with_top_speed(airframe: str, omega_max_rpm: float):
    """``airframe`` with stronger motors (its top speed raised; the torque limit derived
    again), named ``<name>@<rpm>rpm``: what α = 15 m/s would need of the motors."""
    from dataclasses import replace

    from hexcore.airframe import check_airframe, load_airframe

    af = load_airframe(airframe)
    af = replace(af, name=f"{af.name}@{omega_max_rpm:.0f}rpm",
                 motor=replace(af.motor, omega_max_rpm=float(omega_max_rpm), torque_max_Nm=None))
    check_airframe(af)
    return af


def fly_circle(controller: str, scenario: PathFollowScenario = PATH_SEED004_ALPHA3, *,
               airframe="quad-seed004", aero: bool = True, wind: WindConfig | None = None,
               failure=None, duration_s: float | None = None, seed: int = 0) -> dict:
    """Seed 004's circle with ``controller``; figures over the flight and its last 10 s."""
    s = scenario
    circ = Seed004Circle(s.center_N_m, s.radius_m, s.speed_m_s, s.clockwise,
                         math.radians(s.yaw_deg))
    c = np.asarray(s.center_N_m, float)
    p0 = np.asarray(s.initial_pos_N_m, float) - c
    th0 = math.atan2(p0[1], p0[0])
    d = 1.0 if s.clockwise else -1.0
    w = d * s.speed_m_s / s.radius_m

    def ref(t):
        th = th0 + w * t
        pos = c + s.radius_m * np.array([math.cos(th), math.sin(th), 0.0])
        vel = s.speed_m_s * d * np.array([-math.sin(th), math.cos(th), 0.0])
        return pos, vel, math.radians(s.yaw_deg)

    dur = float(duration_s or s.duration_s)
    f = fly(_make(controller, circ), airframe,
            InitialState(s.initial_pos_N_m, s.initial_vel_N_m_s, s.initial_euler_deg), dur,
            plant=PlantConfig(aero=aero, wind=wind or WindConfig()), seed=seed,
            reference=ref, failure=failure)
    ct = scoring.circle_cross_track_m(f.pos_N_m, s.center_N_m, s.radius_m)
    he = scoring.circle_height_error_m(f.pos_N_m, s.center_N_m)
    t = f.t_s
    late = t >= t[-1] - 10.0 if len(t) else np.zeros(0, bool)
    speed = np.linalg.norm(f.vel_N_m_s[:, :2], axis=1)
    out = {"flight": "circle", "scenario": s.name, "controller": controller,
           "airframe": f.airframe, "aero": aero, "wind_m_s": (wind.mean_speed_m_s if wind else 0.0),
           "turbulent": bool(wind and wind.turbulence_sigma_m_s > 0),
           "state": f.state_source, "aborted": f.aborted, "crashed": f.crashed,
           "sim_s": float(t[-1]) if len(t) else 0.0,
           "peak_roll_pitch_deg": float(np.abs(f.euler_deg[:, :2]).max()) if len(t) else math.nan,
           "peak_tilt_deg": float(f.tilt_deg.max()) if len(t) else math.nan,
           "cross_track_late_max_m": float(np.abs(ct[late]).max()) if np.any(late) else math.nan,
           "cross_track_late_rms_m": scoring.rms(ct[late]) if np.any(late) else math.nan,
           "height_err_late_max_m": float(np.abs(he[late]).max()) if np.any(late) else math.nan,
           "speed_late_mean_m_s": float(speed[late].mean()) if np.any(late) else math.nan,
           **_sat(f)}
    if failure is not None:
        after = t >= failure[0]
        out["failure"] = {"t_s": failure[0], "motor": failure[1]}
        out["peak_tilt_after_failure_deg"] = float(f.tilt_deg[after].max()) if np.any(after) \
            else math.nan
        out["cross_track_after_failure_max_m"] = float(np.abs(ct[after]).max()) \
            if np.any(after) else math.nan
    out["_series"] = {"t_s": t, "err_m": ct, "tilt_deg": f.tilt_deg}
    return out


def fly_square(controller: str, scenario: WaypointScenario = SQUARE_SEED002, *,
               airframe: str = "hex-seed002", ideal: bool = False, payload: bool = True,
               wind: WindConfig | None = None, disturbance: str = "seed002-paper",
               duration_s: float | None = None, seed: int = 0) -> dict:
    """Seed 002's square with ``controller``: errors before and after the payload, when the
    error is back under 0.1 m, the observer against the applied disturbance."""
    from sitl_plant.wind_model import seed002_paper_accelerations

    s = scenario
    ref = waypoint_reference(s)
    actions = []
    if payload and s.payload_at_s is not None:
        actions.append((s.payload_at_s, lambda v: v.add_payload(s.payload_kg)))
    dur = float(duration_s or s.duration_s)
    keep = (lambda o: o.info.get("A_hat")) if controller.startswith("seed002") else None
    f = fly(_make(controller), airframe,
            InitialState(s.start_N_m, euler_deg=(0.0, 0.0, math.degrees(s.initial_yaw_rad))),
            dur, plant=PlantConfig(disturbance=disturbance, ideal_actuators=ideal,
                                   wind=wind or WindConfig()),
            seed=seed, reference=ref, actions=actions, record_info=keep)
    t = f.t_s
    R = np.array([ref(tt)[0] for tt in t]) if len(t) else np.zeros((0, 3))
    err = np.linalg.norm(f.pos_N_m - R, axis=1) if len(t) else np.zeros(0)
    tp = s.payload_at_s if (payload and s.payload_at_s is not None) else None
    before = (t >= 5.0) & (t < (tp if tp is not None else t[-1] + 1))
    out = {"flight": "square", "scenario": s.name, "controller": controller,
           "airframe": airframe, "ideal_actuators": ideal, "payload": tp is not None,
           "wind_m_s": (wind.mean_speed_m_s if wind else 0.0), "disturbance": disturbance,
           "turbulent": bool(wind and wind.turbulence_sigma_m_s > 0),
           "state": f.state_source, "aborted": f.aborted, "crashed": f.crashed,
           "sim_s": float(t[-1]) if len(t) else 0.0,
           "max_err_before_payload_m": float(err[before].max()) if np.any(before) else math.nan,
           "rms_err_m": scoring.rms(err[t >= 5.0]) if len(t) else math.nan,
           "peak_tilt_deg": float(f.tilt_deg.max()) if len(t) else math.nan,
           **_sat(f)}
    if tp is not None:
        after = t >= tp
        out["max_err_after_payload_m"] = float(err[after].max()) if np.any(after) else math.nan
        bad = np.where(after & (err > 0.1))[0]
        if len(bad) == 0:
            out["recovered_after_payload_s"] = 0.0
        elif bad[-1] == len(t) - 1:
            out["recovered_after_payload_s"] = None  # still above 0.1 m at the end
        else:
            out["recovered_after_payload_s"] = float(t[bad[-1] + 1] - tp)
    if keep is not None and f.info and disturbance == "seed002-paper":
        A = np.asarray(f.info, float)
        applied = np.empty((len(t), 6))
        buf = np.empty(6)
        for i, tt in enumerate(t):
            seed002_paper_accelerations(float(tt), buf)
            applied[i] = buf[[3, 4, 5, 0, 1, 2]]  # the observer's order: φ, θ, ψ, x, y, z
        win = (t >= 8.0) & (t < (tp if tp is not None else t[-1] + 1))
        names = ("A_phi", "A_theta", "A_psi", "A_x", "A_y", "A_z")
        if np.any(win):
            out["observer_err_before_payload"] = {
                n: scoring.rms(A[win, k] - applied[win, k]) for k, n in enumerate(names)}
        out["_observer"] = {"t_s": t, "A_hat": A, "applied": applied}
    out["_series"] = {"t_s": t, "err_m": err, "tilt_deg": f.tilt_deg}
    return out


def compare(quick: bool = False, out=print) -> list[dict]:
    """The comparison set (see the module docstring). ``quick`` shortens every flight."""
    from dataclasses import replace

    from hexcore.scenarios import PATH_SEED004_ALPHA15

    wind = WindConfig.seed003(8.0, 30.0)
    k = 0.5 if quick else 1.0
    circ = replace(PATH_SEED004_ALPHA3, duration_s=40.0 * k)
    rows: list[dict] = []
    for c in ("cascade", "seed004", "seed004-integral"):
        rows.append(fly_circle(c, circ))
    rows.append(fly_circle("seed004", PATH_SEED004_ALPHA3, aero=False, duration_s=40.0 * k))
    rows.append(fly_circle("seed004", PATH_SEED004_ALPHA15, aero=False, duration_s=20.0 * k))
    rows.append(fly_circle("cascade", PATH_SEED004_ALPHA15, aero=False, duration_s=20.0 * k))
    # what the motors would need: 12000 rpm (thrust-to-weight 5.3 instead of 1.79)
    rows.append(fly_circle("seed004", PATH_SEED004_ALPHA15, aero=False, duration_s=20.0 * k,
                           airframe=with_top_speed("quad-seed004", 12000.0)))
    for c in ("cascade", "seed004-integral"):
        rows.append(fly_circle(c, replace(circ, duration_s=40.0 * k), airframe="hex-seed000",
                               failure=(25.0 * k, 1, 0.016)))
    steady = WindConfig(mean_speed_m_s=5.0, from_direction_deg=30.0)
    for w in (steady, wind):
        for c in ("cascade", "seed004-integral"):
            rows.append(fly_circle(c, circ, airframe="hex-seed000", wind=w))
    for c in ("cascade", "seed004-integral"):
        rows.append(fly_circle(c, circ, wind=wind))
    sq = replace(SQUARE_SEED002, duration_s=36.0 if not quick else 20.0)
    for c in ("cascade", "seed002", "seed002-retuned"):
        rows.append(fly_square(c, sq))
    rows.append(fly_square("seed002", sq, ideal=True))
    for w in (steady, wind):
        for c in ("cascade", "seed002-retuned"):
            rows.append(fly_square(c, sq, payload=False, wind=w))
    out(table(rows))
    return rows


def table(rows) -> str:
    lines = [f"{'flight':7s} {'scenario':16s} {'controller':17s} {'airframe':21s} {'cond':14s} "
             f"{'err m':>7s} {'err2 m':>7s} {'rec s':>6s} {'tilt°':>6s} {'sat':>5s} end"]
    for r in rows:
        cond = []
        if r["flight"] == "circle":
            cond.append("drag" if r["aero"] else "no-drag")
            if "failure" in r:
                cond.append(f"m{r['failure']['motor']}@{r['failure']['t_s']:g}")
            e1, e2 = r["cross_track_late_max_m"], r["height_err_late_max_m"]
            rec = ""
            tilt = r["peak_roll_pitch_deg"]
        else:
            cond.append("ideal" if r["ideal_actuators"] else "real")
            if r["payload"]:
                cond.append("+1kg")
            e1, e2 = r["max_err_before_payload_m"], r.get("max_err_after_payload_m", math.nan)
            rv = r.get("recovered_after_payload_s", "")
            rec = "never" if rv is None else (f"{rv:.1f}" if rv != "" else "")
            tilt = r["peak_tilt_deg"]
        if r["wind_m_s"]:
            cond.append(f"wind{r['wind_m_s']:g}" + ("t" if r.get("turbulent") else ""))
        end = "crash" if r["crashed"] else ("aborted" if r["aborted"] else "ok")
        lines.append(f"{r['flight']:7s} {r['scenario']:16s} {r['controller']:17s} "
                     f"{r['airframe']:21s} {','.join(cond):14s} {e1:7.3f} {e2:7.3f} {rec:>6s} "
                     f"{tilt:6.1f} {r['saturation_mean']:5.2f} {end}")
    return "\n".join(lines)


def plot(rows, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [("circle α = 3 m/s, quad-seed004 (cross-track)",
               lambda r: r["flight"] == "circle" and r["scenario"] == "seed004-alpha3"
               and r["airframe"] == "quad-seed004" and not r["wind_m_s"]),
              ("circle, hex-seed000, motor 1 fails", lambda r: "failure" in r),
              ("square, +1 kg at 13.5 s (error to reference)",
               lambda r: r["flight"] == "square" and r["payload"]),
              ("steady wind 5 m/s", lambda r: bool(r["wind_m_s"]) and not r["turbulent"]),
              ("seed 003 wind 8 m/s (turbulence, gust)", lambda r: bool(r["turbulent"]))]
    has_obs = [r for r in rows if "_observer" in r and r["payload"] and not r["ideal_actuators"]]
    n = len(groups) + (1 if has_obs else 0)
    fig, axs = plt.subplots(n, 1, figsize=(9, 2.6 * n))
    for ax, (title, sel) in zip(axs, groups, strict=False):
        for r in rows:
            if sel(r):
                s = r["_series"]
                lab = f"{r['controller']} {r['scenario']}" + (
                    "" if r.get("aero", True) else " no-drag") + (
                    " ideal" if r.get("ideal_actuators") else "")
                ax.plot(s["t_s"], np.abs(s["err_m"]), label=lab, lw=0.9)
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("m")
        ax.set_yscale("log")
        ax.axhline(0.1, color="k", lw=0.5, ls=":")
        ax.legend(fontsize=7)
    if has_obs:
        ax = axs[-1]
        o = has_obs[-1]["_observer"]
        for k, name in ((0, "A_φ rad/s²"), (3, "A_x m/s²"), (4, "A_y"), (5, "A_z")):
            ax.plot(o["t_s"], o["A_hat"][:, k], lw=0.9, label=f"estimate {name}")
            ax.plot(o["t_s"], o["applied"][:, k], lw=0.6, ls="--", color="k")
        ax.set_title(f"super-twisting estimates ({has_obs[-1]['controller']}) vs applied "
                     "(dashed); after 13.5 s they also hold the payload's model error",
                     fontsize=9)
        ax.legend(fontsize=7)
    axs[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="write compare.json and compare.png here")
    parser.add_argument("--quick", action="store_true",
                        help="shorter flights (half the circles, 20 s squares)")


def run(name: str, args: argparse.Namespace) -> int:
    from pathlib import Path

    from hexcore.errors import make_output_dir
    from hexcore.jsonout import dumps

    out = None
    if args.out is not None:
        out = make_output_dir(args.out, "--out")
    rows = compare(quick=args.quick)
    if out is not None:
        clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
        (Path(out) / "compare.json").write_text(dumps(clean, indent=1))
        plot(rows, Path(out) / "compare.png")
        print(f"wrote {out}/compare.json, {out}/compare.png")
    return 0
