"""``hexftc sim``: headless, in-process runs of the plant with its nominal autopilot.

    hexftc sim --scenario hover|failure|circle --duration S [--fail WHAT@T[:KIND[:ARGS]]] \\
               [--wind MEAN[,DIR]] [--turbulence] [--gust] [--seed N] [--json]

Scenarios (simulation time starts on the ground, disarmed):

- ``hover``: arm, take off to 10 m, hold over home.
- ``failure``: as hover, with a complete failure of motor 1 at 15 s unless ``--fail`` says
  otherwise (the no-companion baseline).
- ``circle``: seed 004's circle: take off to 20 m, face north, orbit a centre 10 m north of
  home at radius 10 m and 3 m/s holding yaw 0.

The summary (text, or one JSON object with ``--json``) gives the final position error
(distance to the hold point; for the circle, distance to the circle at 20 m), RMS errors,
the largest tilt, whether and how it crashed, touchdown speed, wall time and real-time factor.
No companion runs here; ``hexftc run`` flies the full stack.
"""

from __future__ import annotations

import math
import sys
import time
from array import array

import numpy as np

from hexcore import scoring
from hexcore.errors import ConfigError
from hexcore.jsonout import dumps
from hexcore.scenarios import SIM_CIRCLE, SIM_FAILURE, SIM_HOVER, orbit_yaw_behaviour

#: ``--scenario`` name -> what it flies (hexcore.scenarios)
SCENARIOS = {"hover": SIM_HOVER, "failure": SIM_FAILURE, "circle": SIM_CIRCLE}
#: the circle's yaw: turn to it over this long before the orbit starts (simulation s)
ALIGN_S = 4.0


def configure(name: str, parser) -> None:
    parser.add_argument("--scenario", default="hover", metavar="NAME",
                        help=f"one of {', '.join(SCENARIOS)} (default hover)")
    parser.add_argument("--duration", type=float, default=30.0, metavar="S",
                        help="simulated seconds from the ground (default 30)")
    parser.add_argument("--fail", action="append", default=[], metavar="WHAT@T[:KIND[:ARGS]]",
                        help="motor or sensor failure at T s, as for hexftc plant (repeatable): "
                             "1@15, 2@15:partial:0.4, gps@20+30:off, gps@20:glitch:50, "
                             "baro@20:stuck")
    parser.add_argument("--fail-kind", default="off", choices=("off", "partial", "stuck"),
                        help="kind of the --fail faults that do not name one (default off)")
    parser.add_argument("--effectiveness", type=float, default=0.5,
                        help="thrust factor of a partial failure (default 0.5)")
    parser.add_argument("--wind", default=None, metavar="MEAN[,DIR]",
                        help="mean wind m/s, from DIR degrees (meteorological, default 0 = north)")
    parser.add_argument("--turbulence", action="store_true",
                        help="add seed 003 turbulence (K_t 100, tau_t 10 s) and wandering application point")
    parser.add_argument("--gust", action="store_true", help="add seed 003's extreme operating gust at 5 s")
    parser.add_argument("--disturbance", default="none",
                        choices=("none", "seed002", "seed002-paper"),
                        help="extra external disturbance profile (seed002-paper: seed 002 as its "
                             "eq. 4 writes it, docs/seed004-002.md)")
    parser.add_argument("--mixer", default="desat", choices=("desat", "clip"),
                        help="nominal mixer: bounded allocation with desaturation (default) or "
                             "pseudo-inverse with clipping")
    parser.add_argument("--no-noise", action="store_true", help="sensors and estimate without noise")
    from hexcore.cliargs import add_airframe_argument  # the one --airframe
    add_airframe_argument(parser)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--truth-log", default=None, metavar="DIR",
                        help="write DIR/truth.csv and DIR/events.jsonl")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _parse_fail(specs, af, kind: str, eff: float, scenario: str):
    """(motor faults, sensor faults) of the --fail values (the one parser of hexftc plant)."""
    from sitl_plant.config import FaultSpec
    from sitl_plant.link.cli import parse_faults

    motors, sensors = parse_faults(specs, af, kind, eff)
    if scenario == "failure" and not motors:
        motors = (FaultSpec(motor=SIM_FAILURE.fail_motor, at_s=SIM_FAILURE.fail_at_s, kind=kind,
                            effectiveness=eff),)
    return motors, sensors


def _parse_wind(spec, turbulence: bool, gust: bool):
    from sitl_plant.config import GustConfig, WindConfig

    mean, direction = 0.0, 0.0
    if spec is not None:
        parts = spec.split(",")
        if len(parts) > 2:
            raise ConfigError(f"--wind {spec!r}: expected MEAN[,DIR]")
        try:
            mean = float(parts[0])
            direction = float(parts[1]) if len(parts) == 2 else 0.0
        except ValueError:
            raise ConfigError(f"--wind {spec!r}: MEAN and DIR must be numbers") from None
    if turbulence:
        return WindConfig.seed003(mean, direction, gust=GustConfig() if gust else False)
    return WindConfig(mean_speed_m_s=mean, from_direction_deg=direction,
                      gust=GustConfig() if gust else None)


def build(args):
    """Vehicle, target description and schedule for the arguments (raises ConfigError)."""
    from hexcore.airframe import load_airframe
    from sitl_plant.config import EstimateNoise, PlantConfig
    from sitl_plant.vehicle import Vehicle

    if args.scenario not in SCENARIOS:
        raise ConfigError(f"unknown scenario {args.scenario!r} (known: {', '.join(SCENARIOS)})")
    if not (math.isfinite(args.duration) and 0 < args.duration <= 36000):
        raise ConfigError(f"--duration must be in (0, 36000] s (got {args.duration})")
    af = load_airframe(args.airframe)
    faults, sensor_faults = _parse_fail(args.fail, af, args.fail_kind, args.effectiveness,
                                        args.scenario)
    cfg = PlantConfig(wind=_parse_wind(args.wind, args.turbulence, args.gust),
                      disturbance=args.disturbance, faults=faults, sensor_faults=sensor_faults,
                      sensor_noise=not args.no_noise,
                      estimate=EstimateNoise(enabled=not args.no_noise))
    v = Vehicle(af, cfg, seed=args.seed)
    v.params.set("MC_MIXER_MODE", 1 if args.mixer == "clip" else 0)
    return v, faults


class _Flight:
    """Scenario script: commands at phase changes; truth recorded every tick for scoring."""

    def __init__(self, v, scenario: str):
        self.v = v
        self.scenario = scenario
        self.scn = SCENARIOS[scenario]
        self.phase = "takeoff"
        self.alt = self.scn.altitude_m
        v.arm()
        v.takeoff(self.alt)
        # (t, position) once the vehicle is where it should be: holding, or on the circle
        # after the orbit's speed ramp (flat float arrays: a 10-hour run stays small)
        self.on_task_t_s = array("d")
        self.on_task_pos_N_m = array("d")
        self.orbit_ramp_end = None
        self.tilt_rad = array("d")
        self.yaw_rate_rad_s = array("d")

    def step(self) -> None:
        v = self.v
        v.tick()
        tr = v.truth
        t = v.time_s
        self.tilt_rad.append(v.physics.tilt_rad)
        self.yaw_rate_rad_s.append(float(tr.omega_B_rad_s[2]))
        if self.phase == "takeoff" and v.mode == (4, 3):
            if self.scenario == "circle":
                v.goto((0.0, 0.0, -self.alt), math.radians(float(self.scn.yaw)))
                self.phase = "align"
                self._t_align = t
            else:
                self.phase = "hold"
        elif self.phase == "align" and t - self._t_align >= ALIGN_S:
            c = self.scn
            v.orbit(c.center_N_m, c.radius_m, c.speed_m_s, orbit_yaw_behaviour(c))
            self.phase = "orbit"
            self.orbit_ramp_end = t + c.speed_m_s / (0.5 * v.params.get("MPC_ACC_HOR")) + 0.5
        if self.phase == "hold" or (self.phase == "orbit" and t >= self.orbit_ramp_end):
            self.on_task_t_s.append(t)
            self.on_task_pos_N_m.extend(float(x) for x in tr.pos_N_m)

    def errors(self):
        """(t_s, position error, cross-track, height error) of the on-task samples; the last
        two only on the circle (None)."""
        t = np.frombuffer(self.on_task_t_s, dtype=float)
        p = np.frombuffer(self.on_task_pos_N_m, dtype=float).reshape(-1, 3)
        if self.scenario != "circle":
            return t, scoring.distance_m(p, (0.0, 0.0, -self.alt)), None, None
        c = self.scn
        return (t, scoring.circle_path_error_m(p, c.center_N_m, c.radius_m),
                scoring.circle_cross_track_m(p, c.center_N_m, c.radius_m),
                scoring.circle_height_error_m(p, c.center_N_m))


def _rms(vals) -> float | None:
    return scoring.rms(vals) if len(vals) else None


def simulate(args) -> dict:
    v, faults = build(args)
    writer = None
    if args.truth_log:
        from sitl_plant.link.truthlog import TruthLogWriter

        writer = TruthLogWriter(args.truth_log, v.airframe.n_rotors)
    fl = _Flight(v, args.scenario)
    n = int(round(args.duration / v.tick_dt_s))
    progress = sys.stderr.isatty() and not args.json and args.duration >= 120
    written = 0
    wall0 = time.perf_counter()
    frame = None
    try:  # a diverged integration (SimulationError) ends the run; the truth log is kept
        for k in range(n):
            fl.step()
            if writer is not None:
                frame = v._last_frame
                writer.maybe_write(v.truth, frame)
                evs = v.events
                for ev in evs[written:]:
                    writer.event(ev)
                written = len(evs)
            if progress and k % int(round(60 / v.tick_dt_s)) == 0 and k:
                print(f"  t = {v.time_s:6.0f} s / {args.duration:.0f} s", file=sys.stderr)
    finally:
        if writer is not None:
            writer.close()
    wall = time.perf_counter() - wall0
    t_fail = min((f.at_s for f in faults), default=math.inf)
    t_on, errs, xt, dz = fl.errors()
    pre, post = errs[t_on < t_fail], errs[t_on >= t_fail]
    tds = [e for e in v.events if e.kind == "touchdown"]
    out = {
        "scenario": args.scenario,
        "airframe": v.airframe.name,
        "seed": args.seed,
        "sim_time_s": round(v.time_s, 6),
        "phase": fl.phase,
        "wind": {"mean_m_s": v.config.wind.mean_speed_m_s,
                 "from_deg": v.config.wind.from_direction_deg,
                 "turbulence_sigma_m_s": round(v.config.wind.turbulence_sigma_m_s, 4),
                 "gust": v.config.wind.gust is not None},
        "faults": [{"motor": f.motor, "at_s": f.at_s, "kind": f.kind} for f in faults],
        # sensor faults change what the sensors deliver (truth log, a companion); the
        # nominal autopilot flies on its own estimate model (docs/plant.md)
        "sensor_faults": [{"unit": e.data["unit"], "at_s": round(e.t_s, 6), "kind": e.data["kind"]}
                          for e in v.events if e.kind == "sensor_fault"],
        "mixer": args.mixer,
        "final_position_error_m": round(float(errs[-1]), 4) if len(errs) else None,
        "position_error_rms_m": _round(_rms(errs)),
        "position_error_rms_before_failure_m": _round(_rms(pre)) if faults else None,
        "position_error_rms_after_failure_m": _round(_rms(post)) if faults else None,
        "max_tilt_deg": round(_max_deg(np.frombuffer(fl.tilt_rad, dtype=float)), 2),
        "max_yaw_rate_deg_s": round(_max_deg(np.abs(np.frombuffer(fl.yaw_rate_rad_s,
                                                                  dtype=float))), 1),
        "crashed": v.crashed,
        "crash": _clean(v.crash_info),
        "touchdown_speed_m_s": round(tds[-1].data["speed_m_s"], 3) if tds else None,
        "wall_time_s": round(wall, 3),
        "real_time_factor": round(v.time_s / wall, 1) if wall > 0 else None,
    }
    if args.scenario == "circle":
        out["cross_track_rms_m"] = _round(_rms(xt))
        out["cross_track_rms_before_failure_m"] = (
            _round(_rms(xt[t_on < t_fail])) if faults else None)
        out["altitude_error_rms_m"] = _round(_rms(dz))
    return out


def _max_deg(x_rad) -> float:
    """Largest value in degrees, 0 for no samples (the flight had not ticked)."""
    return math.degrees(max(0.0, scoring.finite_max(x_rad))) if len(x_rad) else 0.0


def _round(x, nd=4):
    return None if x is None else round(x, nd)


def _clean(d):
    if d is None:
        return None
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


def run(name: str, args) -> int:
    out = simulate(args)
    if args.json:
        print(dumps(out))  # NaN/inf as null: always valid JSON
        return 0
    f = out
    print(f"hexftc sim: {f['scenario']} on {f['airframe']}, seed {f['seed']}, {f['sim_time_s']:.1f} s simulated")
    if f["faults"]:
        print("  faults: " + ", ".join(f"motor {x['motor']} {x['kind']} at {x['at_s']:g} s" for x in f["faults"]))
    w = f["wind"]
    if w["mean_m_s"] or w["turbulence_sigma_m_s"] or w["gust"]:
        print(f"  wind: {w['mean_m_s']:g} m/s from {w['from_deg']:g} deg, turbulence sigma "
              f"{w['turbulence_sigma_m_s']:g} m/s, gust {'yes' if w['gust'] else 'no'}")
    for key, label in (("final_position_error_m", "final position error"),
                       ("position_error_rms_m", "position error RMS"),
                       ("position_error_rms_before_failure_m", "  before failure"),
                       ("position_error_rms_after_failure_m", "  after failure"),
                       ("cross_track_rms_m", "cross-track RMS"),
                       ("cross_track_rms_before_failure_m", "  before failure")):
        if f.get(key) is not None:
            print(f"  {label}: {f[key]:.3f} m")
    print(f"  max tilt: {f['max_tilt_deg']:.1f} deg, max yaw rate {f['max_yaw_rate_deg_s']:.0f} deg/s")
    if f["crashed"]:
        c = f["crash"]
        print(f"  CRASH at {c['t_s']:.2f} s ({c['reason']}): speed {c['speed_m_s']:.2f} m/s, "
              f"tilt {c['tilt_deg']:.0f} deg")
    else:
        print("  no crash")
    if f["touchdown_speed_m_s"] is not None:
        print(f"  touchdown speed: {f['touchdown_speed_m_s']:.2f} m/s")
    print(f"  wall time {f['wall_time_s']:.2f} s, real-time factor {f['real_time_factor']:.0f}x")
    return 0
