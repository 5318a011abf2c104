"""``hexftc run``: the main job, what ``make run`` calls.

Flies seed 004's circle with the plant, the companion and the mission as separate
processes on loopback, then the same scenario without the companion:

1. **with the companion**: ``hexftc plant --lockstep`` + ``hexftc companion`` +
   ``python -m mission.circle`` (motor 1 fails half-way round by default);
2. **without the companion** (``--baseline``): the plant's own PX4-like autopilot, whose
   desaturating mixer keeps roll and pitch by idling the opposite motor and lets yaw go
   (the vehicle spins and leaves the circle); and the same autopilot with a plain
   pseudo-inverse mixer (``MC_MIXER_MODE`` 1), which loses the vehicle.

It shows progress while they fly (one line per second and per event), stops every process
cleanly (also on Ctrl-C), and writes ``runs/<timestamp>/``: ``report.html`` with both
flights side by side, ``summary.json`` with their scores, and per flight the plant's
``flight.tlog``, ``truth.csv``/``events.jsonl``, the mission's ``mission.json`` /
``telemetry.csv`` and each process's log. A fresh companion-link signing key is made for
every run (0600 file in the run directory, removed at the end, never printed).

Exit status: 0 only if the flight with the companion survived; 1 otherwise; 2 bad input or
a process that would not start; 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import queue
import secrets
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from datetime import datetime
from pathlib import Path

from hexcore import jsonout
from hexcore.errors import ConfigError, HexftcError
from hexcore.wire import truth_schema

PLANT_READY = "hexftc plant ready"
COMPANION_READY = "hexftc companion: estimate converged"


class StartupError(HexftcError):
    """A process of the run did not start or did not become ready."""


# --------------------------------------------------------------------------- options
def configure(name: str, parser: argparse.ArgumentParser) -> None:
    from hexcore.scenarios import CIRCLE_SEED004
    from mission.circle_options import add_circle_options

    m = parser.add_argument_group("scenario (seed 004's circle; defaults are its case)")
    add_circle_options(m, fail_motor_default=CIRCLE_SEED004.fail_motor)
    p = parser.add_argument_group("plant and run")
    from hexcore.cliargs import add_airframe_argument  # the one --airframe
    add_airframe_argument(p)
    p.add_argument("--seed", type=int, default=0, help="plant random seed (default 0)")
    p.add_argument("--wind", default=None, metavar="SPEC", help="wind, as hexftc plant --wind")
    p.add_argument("--speed-factor", type=float, default=4.0,
                   help="simulation speed over wall clock (default 4)")
    p.add_argument("--baseline", choices=("both", "desaturating", "plain", "none"), default="both",
                   help="flights without the companion: 'desaturating' is the plant's PX4-like "
                        "mixer (it keeps roll/pitch by idling the opposite motor and lets yaw "
                        "go), 'plain' a pseudo-inverse mixer with clipping (MC_MIXER_MODE 1); "
                        "default both")
    p.add_argument("--runs-dir", default="runs", help="where run directories go (default runs)")
    p.add_argument("--gcs-port", type=int, default=14550,
                   help="the plant's GCS link sends here, for QGroundControl/MAVProxy (default 14550)")
    p.add_argument("--flight-timeout", type=float, default=300.0, metavar="S",
                   help="wall-clock limit per flight (default 300)")


@dataclass
class RunOptions:
    mission_argv: list[str]
    circle: object
    fail_motor: int | None
    speed_factor: float
    baselines: list[str]
    runs_dir: Path
    airframe: str
    seed: int
    wind: str | None
    gcs_port: int
    flight_timeout_s: float
    mission_opts: object = None


def _options(args: argparse.Namespace) -> RunOptions:
    from mission.circle_options import circle_argv, circle_options_from_args, validate

    if not (math.isfinite(args.speed_factor) and 0.2 <= args.speed_factor <= 20):
        raise ConfigError(f"--speed-factor must be in [0.2, 20] (got {args.speed_factor:g})")
    if not 1 <= args.gcs_port <= 65535:
        raise ConfigError(f"--gcs-port must be a UDP port (got {args.gcs_port})")
    if not (math.isfinite(args.flight_timeout) and args.flight_timeout > 10):
        raise ConfigError(f"--flight-timeout must be a finite number > 10 s "
                          f"(got {args.flight_timeout:g})")
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0 (got {args.seed})")
    if args.wind is not None:  # the plant's own parser, now rather than in each flight's plant
        from sitl_plant.link.cli import parse_wind

        parse_wind(args.wind)
    fail = None if args.fail_motor == 0 else args.fail_motor
    if fail is None and args.fail_at is not None:
        raise ConfigError("--fail-at needs a failing motor (--fail-motor N, N > 0)")
    # the mission's own options (mission.circle_options.add_circle_options), read and written back
    # by the mission's functions: the mission flies exactly what was validated here
    mo = validate(replace(circle_options_from_args(args), fail_motor=fail))
    argv = circle_argv(mo)
    baselines = {"both": ["baseline", "baseline_plain"], "desaturating": ["baseline"],
                 "plain": ["baseline_plain"], "none": []}[args.baseline]
    return RunOptions(argv, mo.circle, fail, args.speed_factor, baselines,
                      Path(args.runs_dir), args.airframe, args.seed, args.wind, args.gcs_port,
                      args.flight_timeout, mo)


# --------------------------------------------------------------------------- processes
def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Proc:
    """A child process whose merged output goes to a log file and a line queue."""

    def __init__(self, name: str, cmd: list[str], log_path: Path, lines: queue.Queue):
        self.name = name
        self.cmd = cmd
        self.log_path = log_path
        self._lines = lines
        self._log = open(log_path, "w", buffering=1)  # noqa: SIM115
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        try:
            self.p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, text=True, bufsize=1, env=env,
                                      start_new_session=True)
        except OSError as e:
            self._log.close()
            raise StartupError(f"cannot start {name}: {e}") from None
        self.ready = threading.Event()
        self._t = threading.Thread(target=self._pump, daemon=True)
        self._t.start()

    def _pump(self):
        for line in self.p.stdout:
            line = line.rstrip("\n")
            self._log.write(line + "\n")
            self._lines.put((self.name, line))
        self._lines.put((self.name, None))

    @property
    def returncode(self) -> int | None:
        return self.p.poll()

    def stop(self, grace_s: float = 8.0, first=signal.SIGINT) -> int | None:
        """``first`` (SIGINT), then SIGTERM, then SIGKILL; returns the exit status."""
        for sig, wait in ((first, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.p.poll() is not None:
                break
            try:
                self.p.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                self.p.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        self._t.join(timeout=2.0)
        if not self._log.closed:
            self._log.close()
        return self.p.poll()


#: key -> (label, who-sentence for the verdict, extra plant arguments)
FLIGHTS = {
    "companion": ("with the companion", "", []),
    "baseline": ("without the companion", "Without it the vehicle", []),
    "baseline_plain": ("without the companion, plain mixer",
                       "Without it, with a plain (pseudo-inverse) mixer, the vehicle",
                       ["--param", "MC_MIXER_MODE=1"]),
}


@dataclass
class Flight:
    key: str  # a key of FLIGHTS
    label: str
    directory: Path
    mission_rc: int | None = None
    wall_s: float = 0.0
    procs: dict = field(default_factory=dict)
    exit_codes: dict = field(default_factory=dict)
    error: str = ""


class Display:
    """Forwards the children's lines worth seeing; everything goes to the logs anyway."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stdout
        self.lock = threading.Lock()

    def say(self, prefix: str, text: str) -> None:
        with self.lock:
            print(f"[{prefix:<14}] {text}", file=self.stream, flush=True)

    def child_line(self, flight: str, name: str, line: str) -> None:
        if name == "mission":
            if line.startswith("mavsdk debug") or line.startswith("mavsdk info"):
                return
            self.say(flight, line)
        elif name == "plant":
            low = line.lower()
            if line.startswith(PLANT_READY):
                self.say(flight, "plant ready: " + line.split(":", 1)[1].strip())
            elif any(k in low for k in ("fault", "crash", "touchdown", "override", "error",
                                        "traceback", "stopped at", "dropped")):
                self.say(flight, "plant: " + line.removeprefix("hexftc plant: "))
        elif name == "companion":
            low = line.lower()
            if line.startswith(COMPANION_READY):
                self.say(flight, "companion ready: " + line.removeprefix("hexftc companion: "))
            elif any(k in low for k in ("error", "traceback", "failed", "detect")):
                self.say(flight, "companion: " + line.removeprefix("hexftc companion: "))


def _write_key(run_dir: Path) -> Path:
    path = run_dir / "signing.key"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(32) + "\n")
    return path


def _run_dir(base: Path) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    try:
        base.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"--runs-dir {base}: {e.strerror or e}") from None
    for i in range(100):
        d = base / (stamp if i == 0 else f"{stamp}-{i + 1}")
        try:
            d.mkdir()
            return d
        except FileExistsError:
            continue
        except OSError as e:  # e.g. a read-only or full file system
            raise ConfigError(f"--runs-dir {base}: {e.strerror or e}") from None
    raise ConfigError(f"{base}: cannot make a run directory")


def _wait_ready(proc: Proc, marker: str, timeout_s: float, lines: queue.Queue,
                display: Display, flight: str) -> None:
    """Drain lines until ``marker`` appears from ``proc``; StartupError on exit or timeout."""
    t_end = time.monotonic() + timeout_s
    while True:
        left = t_end - time.monotonic()
        if left <= 0:
            raise StartupError(f"{proc.name} not ready after {timeout_s:g} s "
                               f"(see {proc.log_path})")
        try:
            name, line = lines.get(timeout=min(left, 0.5))
        except queue.Empty:
            if proc.returncode is not None:
                raise StartupError(f"{proc.name} exited with status {proc.returncode} before "
                                   f"it was ready (see {proc.log_path})") from None
            continue
        if line is None:
            if name == proc.name:
                proc.p.wait(5)
                raise StartupError(f"{proc.name} exited with status {proc.returncode} before "
                                   f"it was ready (see {proc.log_path})")
            continue
        display.child_line(flight, name, line)
        if name == proc.name and line.startswith(marker):
            return


def fly(flight: Flight, o: RunOptions, key: Path, display: Display) -> Flight:
    """Start plant (+ companion) + mission for one flight, wait for the mission, stop all."""
    py = sys.executable
    d = flight.directory
    d.mkdir(parents=True, exist_ok=True)
    api, comp = free_udp_port(), free_udp_port()
    lines: queue.Queue = queue.Queue()
    with_companion = flight.key == "companion"
    plant_cmd = [py, "-m", "hexftc.cli", "plant", "--airframe", o.airframe, "--seed", str(o.seed),
                 "--api-port", str(api), "--gcs-port", str(o.gcs_port),
                 "--gcs-local-port", "0", "--api-local-port", "0",
                 "--companion-bind", "127.0.0.1", "--companion-port", str(comp),
                 "--signing-key", str(key), "--speed-factor", repr(o.speed_factor),
                 "--tlog", str(d / "flight.tlog"), "--truth-log", str(d),
                 "--stats-json", str(d / "plant_stats.json")]
    if with_companion:
        plant_cmd.append("--lockstep")
    plant_cmd += FLIGHTS[flight.key][2]
    if o.wind:
        plant_cmd += ["--wind", o.wind]
    t0 = time.monotonic()
    try:
        flight.procs["plant"] = Proc("plant", plant_cmd, d / "plant.log", lines)
        _wait_ready(flight.procs["plant"], PLANT_READY, 60.0, lines, display, flight.key)
        if with_companion:
            comp_cmd = [py, "-m", "hexftc.cli", "companion", "--airframe", o.airframe,
                        "--connect", f"udpout:127.0.0.1:{comp}", "--signing-key", str(key)]
            flight.procs["companion"] = Proc("companion", comp_cmd, d / "companion.log", lines)
            _wait_ready(flight.procs["companion"], COMPANION_READY, 120.0, lines, display,
                        flight.key)
        mission_cmd = [py, "-m", "mission.circle", "--connect", f"udpin://127.0.0.1:{api}",
                       "--report", str(d), "--timeout", "20", *o.mission_argv]
        flight.procs["mission"] = m = Proc("mission", mission_cmd, d / "mission.log", lines)
        t_end = time.monotonic() + o.flight_timeout_s
        mission_done = False
        while not mission_done:
            try:
                name, line = lines.get(timeout=0.5)
            except queue.Empty:
                name, line = None, None
            if line is not None:
                display.child_line(flight.key, name, line)
            elif name == "mission":
                mission_done = True
            for pname in ("plant", "companion"):
                p = flight.procs.get(pname)
                if p is not None and p.returncode is not None and not mission_done:
                    flight.error = f"{pname} exited with status {p.returncode} mid-flight"
                    display.say(flight.key, flight.error + f" (see {p.log_path})")
                    mission_done = True
            if time.monotonic() > t_end:
                flight.error = f"flight timed out after {o.flight_timeout_s:g} s wall clock"
                display.say(flight.key, flight.error)
                break
        if not mission_done:
            m.stop()
        else:
            m.p.wait(10)
        flight.mission_rc = m.returncode
    finally:
        for pname in ("mission", "companion", "plant"):
            p = flight.procs.get(pname)
            if p is not None:  # the companion stops cleanly on SIGTERM, the others on SIGINT
                first = signal.SIGTERM if pname == "companion" else signal.SIGINT
                flight.exit_codes[pname] = p.stop(first=first)
        # Drain what the children said last (the plant's summary).
        while True:
            try:
                name, line = lines.get_nowait()
            except queue.Empty:
                break
            if line is not None:
                display.child_line(flight.key, name, line)
        flight.wall_s = time.monotonic() - t0
    return flight


# --------------------------------------------------------------------------- scoring
def score(flight: Flight, o: RunOptions):
    """(FlightData, extra dict) for one flown flight, from its logs."""
    from hexftc.report import FlightData
    from mission.logs import (
        LogError,
        companion_status_from_events,
        read_companion_status,
        read_events,
        read_mission_telemetry,
        read_truth,
    )
    from mission.scoring import Timeline, score_flight

    d = flight.directory
    extra: dict = {"wall_s": round(flight.wall_s, 2), "mission_exit": flight.mission_rc,
                   "exit_codes": flight.exit_codes, "error": flight.error}
    try:
        mission = json.loads((d / "mission.json").read_text())
    except (OSError, ValueError):
        mission = {}
    extra["mission_outcome"] = mission.get("outcome")
    extra["mission_reason"] = mission.get("reason")
    # mission.json writes a time it does not have (NaN) as null: read it back as NaN, and a
    # phase never reached as absent
    tl = {k: (math.nan if v is None else v) for k, v in (mission.get("timeline_s") or {}).items()}
    if not math.isfinite(tl.get("circle_start_s", math.nan)):
        tl.pop("circle_start_s", None)
    track, skipped = read_truth(d)
    events, bad = read_events(d)
    extra["truth_rows_skipped"] = skipped
    extra["event_lines_skipped"] = bad
    if "circle_start_s" not in tl:
        raise LogError(f"{flight.label}: the mission never reached the circle "
                       f"({mission.get('outcome', 'no mission.json')}: {mission.get('reason', '')})")
    end = tl.get("circle_end_s") or tl.get("lost_s") or float(track.t_s[-1])
    timeline = Timeline(circle_start_s=tl["circle_start_s"], circle_end_s=end,
                        takeoff_s=tl.get("takeoff_s", math.nan), land_s=tl.get("land_s", math.nan))
    comp = None
    tlog = d / "flight.tlog"
    if tlog.exists():
        try:
            comp = read_companion_status(tlog)
        except LogError:
            comp = None
    if comp is None or (not comp.values and not comp.statustexts):
        comp = companion_status_from_events(events)
    det = comp.detection_s if flight.key == "companion" else None
    s = score_flight(track, o.circle, timeline, events, detection_s=det,
                     isolated_motors=comp.failed_motors if flight.key == "companion" else [])
    extra["companion_status_source"] = comp.source
    fd = FlightData(flight.key, flight.label, track, s, timeline, events=[
        e for e in events if e.kind != "companion_status"], statustexts=comp.statustexts,
        telemetry=read_mission_telemetry(d))
    return fd, extra


def _scenario(o: RunOptions, run_dir: Path, argv: list[str]) -> dict:
    c = o.circle
    fail = (f"motor {o.fail_motor} {o.mission_opts.fail_type}, {o.mission_opts.fail_at_s:.1f} s "
            "after the circle starts") if o.fail_motor else "none"
    return {
        "title": "seed 004's circle with a motor failure",
        "started": run_dir.name,
        "circle": f"radius {c.radius_m:g} m, {c.speed_m_s:g} m/s "
                  f"({'clockwise' if c.clockwise else 'counter-clockwise'}), {c.altitude_m:g} m "
                  f"above home, yaw {o.mission_opts.yaw}, {o.mission_opts.laps:g} lap(s)",
        "follower": o.mission_opts.follower,
        "failure": fail,
        "airframe": o.airframe,
        "plant": f"seed {o.seed}, {o.speed_factor:g}x real time"
                 + (f", wind {o.wind}" if o.wind else ", no wind")
                 + "; autopilot mixer: PX4-like desaturation (MC_MIXER_MODE 0) unless noted",
        "flights": "; ".join(f"{k}: {FLIGHTS[k][0]}" + (" (MC_MIXER_MODE 1)" if k == "baseline_plain" else "")
                             for k in ["companion", *o.baselines]),
        "command": "hexftc run " + " ".join(argv),
    }


# --------------------------------------------------------------------------- main
def run(name: str, args: argparse.Namespace) -> int:
    o = _options(args)
    display = Display()
    run_dir = _run_dir(o.runs_dir)
    key = _write_key(run_dir)
    argv = sys.argv[2:] if len(sys.argv) > 2 and sys.argv[1] == "run" else []
    flights = [Flight(k, FLIGHTS[k][0], run_dir / k) for k in ["companion", *o.baselines]]
    c = o.circle
    display.say("run", f"{run_dir}: circle r {c.radius_m:g} m at {c.speed_m_s:g} m/s, follower "
                       f"{o.mission_opts.follower}, "
                       + (f"motor {o.fail_motor} fails {o.mission_opts.fail_at_s:.1f} s into the circle"
                          if o.fail_motor else "no failure")
                       + f"; plant at {o.speed_factor:g}x; GCS link on udp {o.gcs_port}")

    def _sigterm(_s, _f):
        raise KeyboardInterrupt

    # SIGTERM stops the run as Ctrl-C does, through scoring and the report too: a stop while
    # the report is written says so (exit 130) instead of a traceback or a bare -SIGTERM
    old = signal.signal(signal.SIGTERM, _sigterm)
    t0 = time.monotonic()
    flown = False
    try:
        try:
            for fl in flights:
                display.say(fl.key, f"--- flight {fl.label} ---")
                fly(fl, o, key, display)
        finally:
            key.unlink(missing_ok=True)
        flown = True
        wall = time.monotonic() - t0
        return _finish(run_dir, flights, o, display, argv, wall)
    except KeyboardInterrupt:
        display.say("run", f"interrupted while scoring: the flights' logs are complete in "
                           f"{run_dir}, the report may not be" if flown else
                           f"interrupted: every process stopped; partial logs in {run_dir}")
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)


def _finish(run_dir: Path, flights: list[Flight], o: RunOptions, display: Display,
            argv: list[str], wall_s: float) -> int:
    from hexftc.report import write_report
    from mission.logs import LogError
    from mission.scoring import verdict

    data, extras = [], {}
    for fl in flights:
        try:
            fd, extra = score(fl, o)
        except (LogError, OSError) as e:
            display.say(fl.key, f"cannot score: {e}")
            extras[fl.key] = {"error": str(e), "wall_s": round(fl.wall_s, 2)}
            continue
        data.append(fd)
        extras[fl.key] = extra
    comp = next((d for d in data if d.key == "companion"), None)
    bases = [(FLIGHTS[d.key][1], d.scores) for d in data if d.key != "companion"]
    ok = comp is not None and comp.scores.survived
    if comp is not None:
        headline = verdict(comp.scores, bases)
    else:
        headline = "The flight with the companion could not be scored: " + extras.get(
            "companion", {}).get("error", "unknown error")
    summary = {
        "schema": 1,
        "run": run_dir.name,
        "ok": ok,
        "verdict": headline,
        "scenario": _scenario(o, run_dir, argv),
        "wall_s": round(wall_s, 2),
        "flights": {fl.key: {**({} if not any(d.key == fl.key for d in data) else
                                next(d for d in data if d.key == fl.key).scores.to_dict()),
                             **extras.get(fl.key, {})} for fl in flights},
    }
    (run_dir / "summary.json").write_text(jsonout.dumps(summary, indent=2))  # NaN -> null
    if data:
        af_max = None
        try:
            from hexcore.airframe import load_airframe

            af_max = load_airframe(o.airframe).motor.omega_max_rpm
        except HexftcError:
            pass
        files = {"summary.json": "scores of both flights"}
        for fl in flights:
            for fname, what in (("flight.tlog", "MAVLink log of the GCS link (signatures "
                                 "stripped)"),
                                ("flight.api.tlog", "MAVLink log of the API link (the mission's "
                                 "MAVSDK)"),
                                ("flight.companion.tlog", "MAVLink log of the companion link "
                                 "(signatures stripped)"),
                                (truth_schema.TRUTH_FILE, "plant truth at 100 Hz"),
                                (truth_schema.EVENTS_FILE, "plant events"),
                                ("mission.json", "mission timeline and telemetry scores"),
                                ("telemetry.csv", "what the mission saw"),
                                ("plant.log", "plant output"), ("companion.log", "companion output"),
                                ("mission.log", "mission output")):
                if (fl.directory / fname).exists():
                    files[f"{fl.key}/{fname}"] = what
        write_report(run_dir, data, o.circle, _scenario(o, run_dir, argv), headline, ok,
                     files=files, omega_max_rpm=af_max)
    display.say("run", headline)
    display.say("run", f"report: {run_dir / 'report.html'}  ({wall_s:.0f} s wall clock)")
    return 0 if ok else 1
