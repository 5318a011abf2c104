"""``hexftc plant`` (also ``python -m sitl_plant``): the simulated vehicle speaking MAVLink.

Starts one process holding the plant's physics and autopilot and serves three UDP links:
GCS (sends to 127.0.0.1:14550), API (sends to 127.0.0.1:14540, where MAVSDK listens with
``udpin://0.0.0.0:14540``) and companion (listens on 0.0.0.0:14560, MAVLink 2 signed). When
it is ready it prints one line starting ``hexftc plant ready:`` to stdout. SIGINT/SIGTERM stop
it cleanly: logs are flushed and a summary of what was dropped goes to stderr.

Values a user can get wrong are parsed here (not by argparse types) so every mistake is a
one-line :class:`hexcore.errors.ConfigError` and exit status 2.
"""

from __future__ import annotations

import signal
import sys

from hexcore.cliargs import add_airframe_argument
from hexcore.errors import ConfigError, check_output_file, parse_number
from hexcore.jsonout import dumps

__all__ = ["configure", "run", "main", "parse_wind", "parse_fail", "parse_fault", "parse_faults",
           "parse_home", "local_port", "FAIL_SYNTAX"]


def configure(name: str, parser) -> None:
    parser.description = (
        "The SITL vehicle: truth physics, sensors and a PX4-like autopilot, speaking MAVLink "
        "on a GCS, an API (MAVSDK) and a signed companion link.")
    g = parser.add_argument_group("vehicle")
    add_airframe_argument(g)
    g.add_argument("--seed", default="0", metavar="N", help="random seed (default 0)")
    g.add_argument("--home", default=None, metavar="LAT,LON,ALT",
                   help="home position, degrees and metres AMSL (default PX4 SITL's Zurich)")
    g.add_argument("--wind", default=None, metavar="SPEC",
                   help="wind: SPEED[,FROM_DEG[,TURB_SIGMA[,TAU_S]]] (m/s, meteorological "
                        "direction), or seed003:SPEED[,FROM_DEG] for seed 003's full model")
    g.add_argument("--fail", action="append", default=[], metavar="WHAT@T[:KIND[:ARGS]]",
                   help="schedule a motor or sensor failure at simulation time T s "
                        "(repeatable): " + FAIL_SYNTAX + "; e.g. 1@20, 2@15:partial:0.4, "
                        "gps@20+30:off, gps@20:glitch:50")
    g.add_argument("--initial-altitude", default=None, metavar="M",
                   help="start in the air at M metres above home, level, hovering and armed")
    g.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter before start, e.g. SYS_FAILURE_EN=1 (repeatable)")
    lk = parser.add_argument_group("links")
    lk.add_argument("--gcs-host", metavar="HOST", default="127.0.0.1", help="GCS address (default 127.0.0.1)")
    lk.add_argument("--gcs-port", metavar="PORT", default="14550", help="GCS port the plant sends to (14550)")
    lk.add_argument("--api-host", metavar="HOST", default="127.0.0.1", help="API address (default 127.0.0.1)")
    lk.add_argument("--api-port", metavar="PORT", default="14540",
                    help="API port the plant sends to (14540; MAVSDK: udpin://0.0.0.0:14540)")
    lk.add_argument("--gcs-local-port", metavar="PORT", default=None,
                    help="local UDP port of the GCS link (default --gcs-port + 4020: 18570 for "
                         "14550, as PX4 SITL; 0 = any free port)")
    lk.add_argument("--api-local-port", metavar="PORT", default=None,
                    help="local UDP port of the API link (default --api-port + 40: 14580 for "
                         "14540, as PX4 SITL; 0 = any free port)")
    lk.add_argument("--companion-bind", metavar="ADDR", default="0.0.0.0",
                    help="address the companion link listens on (default 0.0.0.0)")
    lk.add_argument("--companion-port", metavar="PORT", default="14560",
                    help="port the companion link listens on (default 14560)")
    sg = lk.add_mutually_exclusive_group()
    sg.add_argument("--signing-key", default=None, metavar="PATH",
                    help="companion link key file: 64 hex characters (openssl rand -hex 32)")
    sg.add_argument("--no-signing", action="store_true",
                    help="accept unsigned companion frames (loopback experiments only)")
    lk.add_argument("--companion-link-id", default="0", metavar="N",
                    help="MAVLink signing link id of the plant's companion frames (default 0)")
    lk.add_argument("--companion-timeout", default=None, metavar="S",
                    help="override loss timeout in seconds (sets COM_OVR_LOSS_T)")
    tm = parser.add_argument_group("time")
    tm.add_argument("--speed-factor", default="1", metavar="N",
                    help="pace simulation at N x wall clock (default 1; 0 = as fast as possible)")
    tm.add_argument("--lockstep", action="store_true",
                    help="advance a tick only when the companion answered the last sensor frame")
    tm.add_argument("--lockstep-timeout", default="0.5", metavar="S",
                    help="wall seconds to wait for a lockstep answer before going on (0.5)")
    tm.add_argument("--lockstep-wait", default="60", metavar="S",
                    help="lockstep: hold simulation time at 0 until the companion is heard, at "
                         "most S wall seconds, then run free until it is (60; 0 = no hold)")
    tm.add_argument("--duration", default=None, metavar="S",
                    help="stop after S seconds of simulation time (default: run until stopped)")
    from hexcore.realtime import add_priority_argument

    add_priority_argument(tm)
    lg = parser.add_argument_group("logs")
    lg.add_argument("--tlog", default=None, metavar="PATH",
                    help="write every MAVLink frame to one .tlog per link (signatures "
                         "stripped): PATH for the GCS link, PATH's stem + .api.tlog and "
                         ".companion.tlog for the others")
    lg.add_argument("--truth-log", default=None, metavar="DIR",
                    help="write DIR/truth.csv (100 Hz) and DIR/events.jsonl for scoring")
    lg.add_argument("--stats-json", default=None, metavar="PATH",
                    help="write the final summary (counters, latency) as JSON")
    lg.add_argument("--ready-file", default=None, metavar="PATH",
                    help="also write the ready line to PATH when ready (container health checks)")
    lg.add_argument("-q", "--quiet", action="store_true", help="no event lines on stderr")


# --------------------------------------------------------------------------- parsing
def _port(text, what: str, lo: int = 0) -> int:
    return int(parse_number(text, what, lo, 65535, integer=True))


#: PX4 SITL binds each link to a fixed local port (ROMFS init.d-posix/px4-rc.mavlink): the GCS
#: link 18570 + instance (sending to 14550), the API/offboard link 14580 + instance (sending to
#: 14540 + instance). hexftc derives its local ports the same way from the peer ports, so each
#: peer port has one plant: a second plant on it fails at start (port in use, exit 2).
LOCAL_PORT_OFFSET = {"gcs": 18570 - 14550, "api": 14580 - 14540}


def local_port(text, remote_port: int, link: str) -> int:
    """The local port of a ground link: ``text`` if given (0 = any), else PX4's scheme."""
    opt = f"--{link}-local-port"
    if text is not None:
        return _port(text, opt)
    port = remote_port + LOCAL_PORT_OFFSET[link]
    if not 0 < port <= 65535:
        raise ConfigError(f"--{link}-port {remote_port}: the {link} link's local port would be "
                          f"{port} (--{link}-port + {LOCAL_PORT_OFFSET[link]}, as PX4 SITL); "
                          f"give {opt} PORT, or 0 for any free port")
    return port


def parse_home(text: str):
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 3:
        raise ConfigError(f"--home: expected LAT,LON,ALT (got {text!r})")
    lat = parse_number(parts[0], "--home latitude", -90, 90)
    lon = parse_number(parts[1], "--home longitude", -180, 180)
    alt = parse_number(parts[2], "--home altitude", -500, 9000)
    return lat, lon, alt


def parse_wind(text: str):
    from sitl_plant.config import WindConfig

    s = str(text).strip()
    if s.lower().startswith("seed003:"):
        parts = [p.strip() for p in s.split(":", 1)[1].split(",")]
        if not 1 <= len(parts) <= 2:
            raise ConfigError(f"--wind: expected seed003:SPEED[,FROM_DEG] (got {text!r})")
        speed = parse_number(parts[0], "--wind speed", 0, 60)
        frm = parse_number(parts[1], "--wind direction", -360, 360) if len(parts) > 1 else 0.0
        return WindConfig.seed003(speed, frm)
    parts = [p.strip() for p in s.split(",")]
    if not 1 <= len(parts) <= 4:
        raise ConfigError(f"--wind: expected SPEED[,FROM_DEG[,TURB_SIGMA[,TAU_S]]] (got {text!r})")
    kw = {"mean_speed_m_s": parse_number(parts[0], "--wind speed", 0, 60)}
    if len(parts) > 1:
        kw["from_direction_deg"] = parse_number(parts[1], "--wind direction", -360, 360)
    if len(parts) > 2:
        kw["turbulence_sigma_m_s"] = parse_number(parts[2], "--wind turbulence sigma", 0, 30)
    if len(parts) > 3:
        kw["turbulence_tau_s"] = parse_number(parts[3], "--wind turbulence tau", 1e-3, 3600)
    return WindConfig(**kw)


#: The --fail syntax, for help texts and error messages.
FAIL_SYNTAX = ("MOTOR@T[:KIND[:EFF]] (KIND off|partial|stuck) or SENSOR@T[+DUR][:KIND[:ARGS]] "
               "(gps: off|nofix|stuck|glitch:JUMP_M[:DRIFT_M_S[:BEARING_DEG]]; baro, mag: "
               "off|stuck; accel, gyro: stuck|noise:SIGMA; ok repairs)")


def parse_fault(text: str, af, kind: str = "off", effectiveness: float = 0.5) -> list:
    """One ``--fail`` value for airframe ``af``: a list of FaultSpec / SensorFaultSpec.

    ``MOTOR@T[:KIND[:EFF]]``: a motor fault (KIND and EFF default to the arguments).
    ``SENSOR@T[+DUR][:KIND[:ARGS]]``: a sensor fault (units and kinds in
    :mod:`hexcore.sensorfaults`; KIND defaults to off where the sensor has it); ``+DUR``
    repairs it DUR seconds later (``gps@20+30:off``: 30 s without GPS from t = 20 s).
    ``glitch:JUMP[:DRIFT[:BEARING]]`` is a GPS jump of JUMP m along BEARING° (default 0,
    north) growing at DRIFT m/s; ``noise:SIGMA`` adds SIGMA (m/s², rad/s) of IMU noise.
    """
    from sitl_plant.config import (
        FAULT_KINDS,
        SENSOR_FAULT_KINDS,
        SENSOR_UNITS,
        FaultSpec,
        SensorFaultSpec,
    )

    s = str(text).strip()
    if "@" not in s:
        raise ConfigError(f"--fail: expected {FAIL_SYNTAX}, e.g. 1@20 or gps@20:off (got {text!r})")
    who, rest = (x.strip() for x in s.split("@", 1))
    parts = [p.strip() for p in rest.split(":")]
    if who.lower() in SENSOR_UNITS:
        unit = who.lower()
        when = parts[0]
        dur = None
        if "+" in when:
            when, dur_s = when.split("+", 1)
            dur = parse_number(dur_s, f"--fail {unit} duration", 0, lo_open=True)
        at = parse_number(when, f"--fail {unit} time", 0)
        kinds = SENSOR_FAULT_KINDS[unit]
        if len(parts) > 1:
            k = parts[1].lower()
        elif "off" in kinds:
            k = "off"
        else:
            raise ConfigError(f"--fail {text!r}: give the {unit} fault's kind "
                              f"({', '.join(kinds)})")
        if k not in (*kinds, "ok"):
            raise ConfigError(f"--fail {text!r}: {unit} fault {k!r} unknown "
                              f"(known: {', '.join(kinds)}, ok)")
        args = parts[2:]
        nmax = {"glitch": 3, "noise": 1}.get(k, 0)
        if len(args) > nmax or (k in ("glitch", "noise") and not args):
            need = {"glitch": "glitch:JUMP_M[:DRIFT_M_S[:BEARING_DEG]]", "noise": "noise:SIGMA"}
            raise ConfigError(f"--fail {text!r}: expected {unit}@T[+DUR]:"
                              f"{need.get(k, k)}")
        kw = {}
        if k == "glitch":
            kw["magnitude"] = parse_number(args[0], "--fail gps glitch jump (m)", 0, 1e4)
            if len(args) > 1:
                kw["drift_m_s"] = parse_number(args[1], "--fail gps glitch drift (m/s)", 0, 100)
            if len(args) > 2:
                kw["bearing_deg"] = parse_number(args[2], "--fail gps glitch bearing (deg)",
                                                 -360, 360)
        elif k == "noise":
            hi = 100.0 if unit == "accel" else 10.0
            kw["magnitude"] = parse_number(args[0], f"--fail {unit} noise sigma", 0, hi,
                                           lo_open=True)
        out = [SensorFaultSpec(unit, at, k, **kw)]
        if dur is not None:
            if k == "ok":
                raise ConfigError(f"--fail {text!r}: a repair (ok) has no duration")
            out.append(SensorFaultSpec(unit, at + dur, "ok"))
        return out
    motor = int(parse_number(who, "--fail motor (or a sensor: " + ", ".join(SENSOR_UNITS) + ")",
                             1, integer=True))
    af.check_motor_numbers([motor], "--fail motor")
    if not 1 <= len(parts) <= 3:
        raise ConfigError(f"--fail: expected MOTOR@T[:KIND[:EFF]] (got {text!r})")
    at = parse_number(parts[0], "--fail time", 0)
    kind = parts[1] if len(parts) > 1 else kind
    if kind not in FAULT_KINDS:
        raise ConfigError(f"--fail: kind {kind!r} unknown (known: {', '.join(FAULT_KINDS)})")
    eff = parse_number(parts[2], "--fail effectiveness", 0, 1) if len(parts) > 2 else effectiveness
    return [FaultSpec(motor=motor, at_s=at, kind=kind, effectiveness=eff)]


def parse_faults(texts, af, kind: str = "off", effectiveness: float = 0.5):
    """Every ``--fail`` value: (motor FaultSpecs, SensorFaultSpecs), each tuple in order."""
    from sitl_plant.config import FaultSpec

    specs = [f for t in texts for f in parse_fault(t, af, kind, effectiveness)]
    return (tuple(f for f in specs if isinstance(f, FaultSpec)),
            tuple(f for f in specs if not isinstance(f, FaultSpec)))


def parse_fail(text: str, af, kind: str = "off", effectiveness: float = 0.5):
    """``MOTOR@T[:KIND[:EFF]]`` for airframe ``af`` (a motor fault only; see parse_fault)."""
    from sitl_plant.config import FaultSpec

    specs = parse_fault(text, af, kind, effectiveness)
    if len(specs) != 1 or not isinstance(specs[0], FaultSpec):
        raise ConfigError(f"--fail {text!r}: a motor fault was expected here")
    return specs[0]


def _apply_params(store, items: list[str]) -> None:
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--param: expected NAME=VALUE (got {item!r})")
        name, val = (x.strip() for x in item.split("=", 1))
        if name not in store:
            raise ConfigError(f"--param: unknown parameter {name!r}")
        v = parse_number(val, f"--param {name}")
        try:
            store.set(name, int(v) if store.type_of(name) == "INT32" and v == int(v) else v)
        except ValueError as e:
            raise ConfigError(f"--param {e}") from None


# --------------------------------------------------------------------------- run
def build(args):
    """(vehicle, airframe, ServerConfig) from parsed arguments; raises ConfigError."""
    from hexcore.airframe import load_airframe
    from sitl_plant.config import PlantConfig
    from sitl_plant.link.server import ServerConfig
    from sitl_plant.link.signing import load_key
    from sitl_plant.link.transport import resolve, try_resolve
    from sitl_plant.vehicle import Vehicle

    af = load_airframe(args.airframe)
    seed = int(parse_number(args.seed, "--seed", 0, 2**63 - 1, integer=True))
    kw = {}
    if args.home is not None:
        kw["home_lat_deg"], kw["home_lon_deg"], kw["home_alt_m"] = parse_home(args.home)
    if args.wind is not None:
        kw["wind"] = parse_wind(args.wind)
    if args.fail:
        kw["faults"], kw["sensor_faults"] = parse_faults(args.fail, af)
    if args.initial_altitude is not None:
        kw["initial_altitude_m"] = parse_number(args.initial_altitude, "--initial-altitude", 0, 10000)
    pcfg = PlantConfig(**kw)
    speed = parse_number(args.speed_factor, "--speed-factor", 0, 1000)
    lockstep_timeout = parse_number(args.lockstep_timeout, "--lockstep-timeout", 0.001, 60)
    lockstep_wait = parse_number(args.lockstep_wait, "--lockstep-wait", 0, 3600)
    duration = parse_number(args.duration, "--duration", 0) if args.duration is not None else None
    link_id = int(parse_number(args.companion_link_id, "--companion-link-id", 0, 255, integer=True))
    key = load_key(args.signing_key) if args.signing_key is not None else None
    # no key and no --no-signing: no companion link at all (never accept unsigned overrides
    # by default); the ready line says how to turn it on
    companion = key is not None or bool(args.no_signing)
    # the ground links' peer ports are destinations: port 0 cannot be sent to (the kernel
    # refuses every datagram); 0 = "any" exists only for the local ports
    gcs_port = _port(args.gcs_port, "--gcs-port", 1)
    api_port = _port(args.api_port, "--api-port", 1)
    gcs_peer = try_resolve(args.gcs_host, gcs_port)
    api_peer = try_resolve(args.api_host, api_port)
    gcs_local = local_port(args.gcs_local_port, gcs_port, "gcs")
    api_local = local_port(args.api_local_port, api_port, "api")
    comp_port = _port(args.companion_port, "--companion-port")
    taken = {"GCS link": gcs_local, "API link": api_local}
    if companion:
        taken["companion link"] = comp_port
    used = [p for p in taken.values() if p]
    if len(used) != len(set(used)):
        raise ConfigError("the plant's local ports must differ: " + ", ".join(
            f"{k} {v}" for k, v in taken.items()) + " (--gcs-local-port, --api-local-port, "
            "--companion-port)")
    cfg = ServerConfig(
        gcs_peer=gcs_peer, gcs_peer_name=None if gcs_peer else (args.gcs_host, gcs_port),
        api_peer=api_peer, api_peer_name=None if api_peer else (args.api_host, api_port),
        companion_bind=resolve(args.companion_bind, comp_port, "--companion-bind"),
        gcs_local_port=gcs_local, api_local_port=api_local,
        companion=companion, signing_key=key, companion_link_id=link_id, lockstep=bool(args.lockstep),
        speed_factor=speed, lockstep_timeout_s=lockstep_timeout,
        lockstep_wait_s=lockstep_wait, tlog_path=args.tlog,
        truth_log_dir=args.truth_log, stop_at_s=duration,
    )
    if args.quiet:
        cfg.log = lambda s: None
    # files written at the end or when ready: checked now, not after the flight
    for opt, path in (("--stats-json", args.stats_json), ("--ready-file", args.ready_file)):
        if path is not None:
            check_output_file(path, opt)
    vehicle = Vehicle(af, pcfg, seed=seed)
    _apply_params(vehicle.params, args.param)
    if args.companion_timeout is not None:
        t = parse_number(args.companion_timeout, "--companion-timeout", 0)
        _apply_params(vehicle.params, [f"COM_OVR_LOSS_T={t}"])
    return vehicle, af, cfg


def run(name: str, args) -> int:
    from sitl_plant.link.server import PlantServer

    vehicle, af, cfg = build(args)
    server = PlantServer(vehicle, af, cfg)

    signalled = []

    def _stop(signum, _frame):
        signalled.append(signum)
        server.stop()

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    # the handlers stay ours until the summary and the stats are written: a second Ctrl-C or a
    # SIGTERM followed by SIGINT (as supervisors send) must not turn a clean stop into exit 130
    try:
        line = server.ready_line()
        print(line, flush=True)
        if args.ready_file:
            _write_ready_file(args.ready_file, line)
        from hexcore.realtime import raise_priority, settle

        print(f"hexftc plant: {raise_priority(args.priority, paced=cfg.speed_factor > 0)}",
              flush=True)
        settle()  # no full garbage collection of the set-up's objects mid-flight
        summary = server.run()
        _print_summary(summary, cfg)
        if args.stats_json:
            try:
                with open(args.stats_json, "w") as f:
                    f.write(dumps(summary, indent=1))  # NaN/inf as null: valid JSON
            except OSError as e:
                raise ConfigError(f"--stats-json {args.stats_json}: {e.strerror or e}") from None
    finally:
        # a process stopped by a signal ignores further ones to its exit: a supervisor's
        # SIGINT just after its SIGTERM once arrived after the handlers were put back and
        # ended a clean stop with -SIGINT after its summary (seen under load, issue 20). Not
        # our Python handler: the interpreter's finalisation resets those to SIG_DFL, but
        # leaves SIG_IGN alone
        for s, h in old.items():
            signal.signal(s, signal.SIG_IGN if signalled else h)
    return 0


def main(argv=None) -> int:
    """``python -m sitl_plant``: ``hexftc plant`` without the ``hexftc`` dispatcher (same
    prog, options, one-line errors and exit statuses as ``hexftc plant``), so the plant
    package never imports ``hexftc``."""
    from hexcore.errors import OneLineArgumentParser, run_cli

    p = OneLineArgumentParser(prog="hexftc plant")
    configure("plant", p)
    args = p.parse_args(argv)
    return run_cli("hexftc plant", run, "plant", args)


def _write_ready_file(path: str, line: str) -> None:
    """Write the ready line atomically, so a health check never reads half of it."""
    import os

    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "w") as f:
            f.write(line + "\n")
        os.replace(tmp, path)
    except OSError as e:
        raise ConfigError(f"--ready-file {path}: {e.strerror or e}") from None


def _print_summary(s: dict, cfg) -> None:
    lines = [f"hexftc plant: stopped at t={s['sim_time_s']:.2f} s after {s['ticks']} ticks, "
             f"{s['achieved_speed']:.2f}x real time"]
    rej = s.get("rejected") or {}
    if rej:
        for link, c in rej.items():
            parts = ", ".join(f"{k} {n}" for k, n in sorted(c.items()))
            lines.append(f"hexftc plant: {link} link dropped {sum(c.values())}: {parts}")
    else:
        lines.append("hexftc plant: no frames dropped")
    if s.get("lockstep"):
        lines.append("hexftc plant: lockstep " + ", ".join(
            f"{k} {v}" for k, v in sorted(s["lockstep"].items())))
    if s.get("latency_samples"):
        lines.append(f"hexftc plant: companion answer latency median "
                     f"{s['latency_median_ms']:.3f} ms, p99 {s['latency_p99_ms']:.3f} ms "
                     f"({s['latency_samples']} ticks)")
    for line in lines:
        print(line, file=sys.stderr, flush=True)
