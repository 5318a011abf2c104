"""In-process closed loop: the plant's Vehicle and the CompanionLoop, tick by tick, no sockets.

``Harness`` advances :class:`sitl_plant.vehicle.Vehicle` one control tick, hands the resulting
:class:`~hexcore.messages.SensorFrame` to :class:`companion.loop.CompanionLoop`, and applies
its :class:`~hexcore.messages.OverrideCommand` exactly as the plant's MAVLink server would:
engagement first, then the command (it moves the motors from the next tick on), release,
mission actions (land / hold) and status texts. It records the truth for scoring at the tick
rate and, given ``truth_log_dir``, writes the same ``truth.csv`` / ``events.jsonl`` as
``hexftc plant --truth-log``. Faster than real time; seeded; no wall clock.

The companion never sees the truth: only the SensorFrame goes into ``loop.step``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from companion.loop import CompanionConfig, CompanionLoop
from hexcore import scoring
from hexcore.airframe import Airframe, load_airframe
from hexcore.frames import tilt_angle_rad
from hexcore.scenarios import (
    CIRCLE_SEED004_FACING_CENTRE,
    HOVER_SEED000,
    CircleScenario,
    orbit_yaw_behaviour,
)
from sitl_plant.config import PlantConfig
from sitl_plant.vehicle import Vehicle

__all__ = ["Harness", "FlightRecord", "orbit", "fly_failure", "fly_nominal", "campaign"]


@dataclass
class FlightRecord:
    """Truth at every tick (arrays grow as the flight goes)."""

    t_s: list = field(default_factory=list)
    pos_N_m: list = field(default_factory=list)
    vel_N_m_s: list = field(default_factory=list)
    tilt_deg: list = field(default_factory=list)
    yaw_rate_rad_s: list = field(default_factory=list)
    target_N_m: list = field(default_factory=list)
    override: list = field(default_factory=list)
    est_pos_N_m: list = field(default_factory=list)
    nees: list = field(default_factory=list)
    omega_rpm: list = field(default_factory=list)
    saturation: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=float) for k, v in self.__dict__.items()}


class Harness:
    def __init__(self, airframe: Airframe | str | None = None,
                 plant: PlantConfig | None = None, companion: CompanionConfig | None = None,
                 seed: int = 0, truth_log_dir=None, with_companion: bool = True,
                 record_nees: bool = False, controller_factory=None, frame_filter=None):
        af = airframe if isinstance(airframe, Airframe) else load_airframe(airframe)
        self.af = af
        self.vehicle = Vehicle(af, plant or PlantConfig(), seed=seed)
        self.loop = (CompanionLoop(af, companion or CompanionConfig(),
                                   controller_factory=controller_factory)
                     if with_companion else None)
        self.rec = FlightRecord()
        self.record_nees = record_nees
        self.frame_filter = frame_filter
        self.statustexts: list[tuple[float, int, str]] = []
        self.actions: list[tuple[float, str]] = []
        self._writer = None
        self._events_written = 0
        if truth_log_dir is not None:
            from sitl_plant.link.truthlog import TruthLogWriter

            self._writer = TruthLogWriter(truth_log_dir, af.n_rotors)
        self.frame = None

    # ------------------------------------------------------------------ stepping
    def tick(self, deliver: bool = True):
        """One control tick. ``deliver=False`` withholds the frame from the companion (a lost
        datagram); ``frame_filter`` (constructor) may corrupt what it receives (tests)."""
        v = self.vehicle
        frame = v.tick()
        self.frame = frame
        if self.loop is not None and deliver:
            if self.frame_filter is not None:
                frame = self.frame_filter(frame)
            ans = self.loop.step(frame)
            if ans.engage:
                v.engage_override(True)
            if ans.command is not None:
                v.submit_override(ans.command)
            if ans.release:
                v.engage_override(False)
            for action in self.loop.pop_actions():
                self.actions.append((v.time_us * 1e-6, action))
                if action == "land":
                    v.land()
                elif action == "hold":
                    v.hold()
            for sev, text in self.loop.pop_statustexts():
                self.statustexts.append((v.time_us * 1e-6, sev, text))
                v.record_event("companion_status", text=text, severity=sev)
        self._record(self.frame)
        return self.frame

    def _record(self, frame) -> None:
        v = self.vehicle
        x = v.state_copy()  # one copy a tick; the record keeps views into it
        pos, vel, q = x[0:3], x[3:6], x[6:10]
        r = self.rec
        r.t_s.append(v.time_us * 1e-6)
        r.pos_N_m.append(pos)
        r.vel_N_m_s.append(vel)
        r.tilt_deg.append(math.degrees(tilt_angle_rad(q)))
        r.yaw_rate_rad_s.append(float(x[12]))
        tg = frame.target
        r.target_N_m.append(np.array(tg.pos_N_m, float) if tg is not None else np.full(3, np.nan))
        r.override.append(1.0 if v.motors_overridden else 0.0)
        r.omega_rpm.append(x[13:])
        if self.loop is not None:
            r.est_pos_N_m.append(self.loop.ekf.pos_N_m.copy())
            r.saturation.append(self.loop.saturation if self.loop.overriding else 0.0)
            if self.record_nees and self.loop.ekf.initialised:
                r.nees.append(self.loop.ekf.nees(pos, vel, q))
        if self._writer is not None:
            if self._writer.due(v.time_us):  # the truth record only when a row is due
                self._writer.maybe_write(v.truth, frame)
            evs = v.events
            for ev in evs[self._events_written:]:
                self._writer.event(ev)
            self._events_written = len(evs)

    def run(self, duration_s: float, until=None) -> None:
        """Tick for ``duration_s`` of simulation time (or until ``until(harness)`` is true)."""
        n = int(round(duration_s / self.vehicle.tick_dt_s))
        for _ in range(n):
            self.tick()
            if until is not None and until(self):
                break

    def run_until_converged(self, timeout_s: float = 20.0) -> bool:
        self.run(timeout_s, until=lambda h: h.loop is None or h.loop.converged)
        return self.loop is None or self.loop.converged

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    # ------------------------------------------------------------------ scoring helpers
    def fault_times_us(self) -> list[tuple[int, int]]:
        return [(e.time_us, e.data.get("motor")) for e in self.vehicle.events if e.kind == "fault"]

    def detection_latency_ms(self) -> float | None:
        f = self.fault_times_us()
        if not f or self.loop is None or self.loop.detection_time_us < 0:
            return None
        return scoring.detection_latency(f[0][0], self.loop.detection_time_us) / 1000.0


# --------------------------------------------------------------------------- scenarios
def orbit(vehicle: Vehicle, circle: CircleScenario = CIRCLE_SEED004_FACING_CENTRE):
    """Command the autopilot's orbit of ``circle`` (hexcore.scenarios) at once."""
    return vehicle.orbit(np.array(circle.center_N_m), circle.radius_m, circle.speed_m_s,
                         orbit_yaw_behaviour(circle))


def fly_failure(where: str = "hover", failures=((0.0, 1, "off", 0.0),), seed: int = 0,
                strategy: str = "auto", on_failure: str = "continue", wind=None,
                with_companion: bool = True, post_s: float = 6.0, settle_s: float = 1.5,
                recover_after_s: float = 3.0, land_timeout_s: float = 30.0,
                airframe=None, truth_log_dir=None) -> dict:
    """One seeded flight: hover at 3 m (seed 000) or circle at 20 m (seed 004), motor failures
    at ``t_fail + offset`` (``failures``: (offset_s, motor, kind, effectiveness)), then
    ``post_s`` of flight (or until touchdown when landing). Returns the measured figures."""
    from sitl_plant.config import WindConfig

    circle = CIRCLE_SEED004_FACING_CENTRE
    alt0 = HOVER_SEED000.altitude_m if where == "hover" else circle.altitude_m
    pc = PlantConfig(initial_altitude_m=alt0, wind=wind or WindConfig())
    h = Harness(airframe, plant=pc, companion=CompanionConfig(strategy=strategy,
                                                               on_failure=on_failure),
                seed=seed, with_companion=with_companion, truth_log_dir=truth_log_dir)
    v = h.vehicle
    if with_companion:
        h.run_until_converged()
    else:
        h.run(2.2)
    if where == "circle":
        orbit(v, circle)
        h.run(12.0)
    h.run(settle_s)
    t_fail = v.time_s
    pending = sorted((t_fail + off, m, kind, eff) for off, m, kind, eff in failures)
    for t, m, kind, eff in pending:
        v.schedule_motor_failure(m, t, kind, eff)
    landing = on_failure == "land"
    end = t_fail + max(p[0] for p in pending) - t_fail + (land_timeout_s if landing else post_s)

    def until(hh):
        # a crash in the air (tilt) is followed down to its touchdown, which is scored
        if hh.vehicle.last_touchdown is not None and (landing or hh.vehicle.crashed):
            return True
        return hh.vehicle.time_s >= end

    h.run(end - v.time_s + 1.0, until=until)
    h.close()
    a = h.rec.arrays()
    t = a["t_s"]
    p = a["pos_N_m"]
    after = t >= t_fail
    j0 = int(np.argmax(after))
    if where == "circle":
        path_err = scoring.circle_path_error_m(p, circle.center_N_m, circle.radius_m)
    else:
        path_err = scoring.distance_m(p, np.array([0.0, 0.0, -alt0]))
    faults = [e for e in v.events if e.kind == "fault"]
    lat = []
    loop = h.loop
    if loop is not None:
        for e in faults:
            m = e.data.get("motor")
            first = scoring.first_at_or_after(
                e.time_us, [d.time_us for d in loop.detections if d.motor == m and d.first])
            lat_us = scoring.detection_latency(e.time_us, first)
            lat.append(lat_us / 1000.0 if lat_us is not None else None)
    rec = (t >= t_fail + recover_after_s) & (t <= t_fail + post_s)
    # motor headroom after the transient (running motors: not failed, above 500 rpm)
    mo = h.af.motor
    steady = (t >= t_fail + 0.5) & (t <= t_fail + post_s)
    failed_now = {m for _, m, _, _ in failures}
    headroom = scoring.min_headroom_rpm(a["omega_rpm"][steady], mo.omega_min_rpm,
                                        mo.omega_max_rpm, exclude=[m - 1 for m in failed_now])
    sat = a["saturation"] if len(a["saturation"]) else np.zeros(1)
    td = v.last_touchdown
    out = {
        "where": where, "seed": seed, "strategy_asked": strategy,
        "failures": [(m, kind) for _, m, kind, _ in failures],
        "crashed": bool(v.crashed), "crash": v.crash_info,
        "detection_ms": lat,
        "isolated": list(loop.failed) if loop is not None else [],
        "effectiveness": [round(float(x), 3) for x in loop.detector.effectiveness] if loop else [],
        "class": loop.status.failure_class if loop is not None else "",
        "strategy": loop.status.strategy if loop is not None else "",
        "max_tilt_deg": float(a["tilt_deg"][after].max()),
        "alt_loss_m": scoring.altitude_loss_m(p[after, 2], p[j0, 2]),
        "path_err_after_m": float(path_err[rec].max()) if np.any(rec) else float("nan"),
        "path_err_at_fail_m": float(path_err[j0]),
        "max_yaw_rate_rad_s": scoring.max_abs(a["yaw_rate_rad_s"][after]),
        "min_headroom_rpm": headroom,
        "mean_saturation": float(np.mean(sat[after[: len(sat)]])) if len(sat) > 1 else 0.0,
        "touchdown": td,
        "statustexts": [s for _, _, s in h.statustexts],
        "false_alarms": 0,
        "sim_s": float(t[-1]),
    }
    if loop is not None:
        out["counters"] = dict(loop.counters)
    return out


def fly_nominal(duration_s: float = 600.0, seed: int = 0, wind_mean_m_s: float = 10.0,
                where: str = "circle") -> dict:
    """Nominal flight in seed 003 wind (mean + turbulence + gust): counts false alarms."""
    from sitl_plant.config import WindConfig

    circle = CIRCLE_SEED004_FACING_CENTRE
    alt0 = circle.altitude_m if where == "circle" else HOVER_SEED000.altitude_m
    wind = WindConfig.seed003(wind_mean_m_s, 30.0)
    h = Harness(plant=PlantConfig(initial_altitude_m=alt0, wind=wind), seed=seed)
    h.run_until_converged()
    if where == "circle":
        orbit(h.vehicle, circle)
    g = []

    def until(hh):
        det = hh.loop.detector
        g.append(float(np.max(det.last_g)) / det.threshold_now)
        return hh.vehicle.crashed

    h.run(duration_s, until=until)
    g = np.asarray(g)
    return {"duration_s": duration_s, "seed": seed, "wind_m_s": wind_mean_m_s,
            "false_alarms": len(h.loop.detections), "overridden": h.loop.counters["engagements"],
            "crashed": bool(h.vehicle.crashed),
            # the largest test statistic relative to the (turbulence-adapted) threshold
            "g_over_threshold_max": float(g.max()),
            "g_threshold_nominal": h.loop.detector.cfg.threshold,
            "max_tilt_deg": float(h.rec.arrays()["tilt_deg"].max())}


# --------------------------------------------------------------------------- campaign
def campaign(nominal_s: float = 600.0, out=print) -> dict:
    """Every acceptance scenario of issue 5, seeded as in tests/companion/test_closed_loop.py."""
    from hexcore.trim import analyze_failures

    res: dict = {"single": [], "pairs": [], "uncontrollable": [], "partial": []}
    out("single complete failures (seed = motor number)")
    out(f"{'where':7s} {'motor':>5s} {'strategy':12s} {'det ms':>6s} {'tilt°':>6s} "
        f"{'alt loss m':>10s} {'path err m':>10s} {'headroom rpm':>12s} {'yaw rate':>8s}")
    for strategy in ("auto", "yaw-relaxed", "paper"):
        for where in ("hover", "circle"):
            for m in range(1, 7):
                r = fly_failure(where, ((0.0, m, "off", 0.0),), seed=m, strategy=strategy)
                res["single"].append(r)
                d = r["detection_ms"][0]
                out(f"{where:7s} {m:5d} {r['strategy']:12s} {d if d is not None else -1:6.0f} "
                    f"{r['max_tilt_deg']:6.1f} {r['alt_loss_m']:10.3f} "
                    f"{r['path_err_after_m']:10.2f} {r['min_headroom_rpm']:12.0f} "
                    f"{r['max_yaw_rate_rad_s']:8.2f}" + ("  CRASHED" if r["crashed"] else ""))
    cases = analyze_failures(load_airframe())
    pairs = [c.failed for c in cases if len(c.failed) == 2]
    cls = {c.failed: c.classification for c in cases}
    out("\nsecond failure 1 s after the first, then land (hover at 3 m)")
    for a, b in pairs:
        fails = ((0.0, a, "off", 0.0), (1.0, b, "off", 0.0))
        r = fly_failure("hover", fails, seed=10 * a + b, on_failure="land")
        td = r["touchdown"] or {}
        line = (f"({a},{b}) {cls[(a, b)]:14s} {r['strategy']:12s} det {r['detection_ms']} "
                f"touchdown {td.get('v_down_m_s', float('nan')):.2f} m/s down"
                + ("  CRASHED" if r["crashed"] else ""))
        if cls[(a, b)] in ("boundary", "uncontrollable"):
            base = fly_failure("hover", fails, seed=10 * a + b, with_companion=False)
            btd = base["touchdown"] or {}
            line += f"  (baseline {btd.get('v_down_m_s', float('nan')):.2f} m/s)"
            res["uncontrollable"].append((r, base))
        else:
            res["pairs"].append(r)
        out(line)
    out("\npartial losses (50 %)")
    for m in (2, 5):
        r = fly_failure("hover", ((0.0, m, "partial", 0.5),), seed=20 + m)
        res["partial"].append(r)
        out(f"motor {m}: det {r['detection_ms']} ms, effectiveness {r['effectiveness'][m - 1]}, "
            f"tilt {r['max_tilt_deg']:.1f}°, alt loss {r['alt_loss_m']:.3f} m")
    if nominal_s > 0:
        r = fly_nominal(nominal_s, seed=3, wind_mean_m_s=10.0)
        res["nominal"] = r
        out(f"\nnominal {nominal_s:.0f} s in 10 m/s seed-003 wind: {r['false_alarms']} false "
            f"alarms, max statistic {r['g_over_threshold_max']:.2f} of the threshold")
    lat = [r["detection_ms"][0] for r in res["single"] if r["strategy_asked"] == "auto"]
    out(f"\nisolation latency over the 12 single failures: median {np.median(lat):.0f} ms, "
        f"worst {max(lat):.0f} ms")
    return res


def main(argv=None) -> int:
    import sys

    from hexcore.errors import HexftcError, OneLineArgumentParser, check_output_file
    from hexcore.jsonout import dumps

    p = OneLineArgumentParser(prog="python -m hexftc.harness",
                              description="in-process acceptance campaign of the companion")
    p.add_argument("--nominal-s", type=float, default=600.0,
                   help="length of the nominal turbulence flight (0 skips it)")
    p.add_argument("--json", default=None, help="also write every result as JSON")
    a = p.parse_args(argv)
    try:
        if a.json:
            check_output_file(a.json, "--json")  # now, not after the campaign
        res = campaign(a.nominal_s)
        if a.json:
            with open(a.json, "w") as f:
                f.write(dumps(res, indent=1))  # NaN/inf as null: valid JSON
    except HexftcError as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
