"""The circle mission's options: what ``hexftc mission circle`` and ``hexftc run`` fly.

:class:`CircleOptions` (defaults: seed 004's circle, :mod:`hexcore.scenarios`), their
checks (:func:`validate`, :func:`check_connect`, all before anything connects), the circle
they describe (:func:`make_circle`), and the command-line options both commands share:
:func:`add_circle_options` adds them to a parser, :func:`circle_options_from_args` reads
them back, :func:`circle_argv` writes them out again (``hexftc run`` starts the mission
with it).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict, dataclass

from hexcore.errors import ConfigError
from hexcore.scenarios import CIRCLE_SEED004, circle_center_N_m
from mission.common import DEFAULT_CONNECT
from mission.pathfollow import STANDARD_GRAVITY_M_S2, Circle, check_speed_bound

__all__ = ["FOLLOWERS", "FAIL_TYPES", "CONNECT_SCHEMES", "CircleOptions", "check_connect",
           "make_circle", "validate", "add_circle_options", "circle_options_from_args",
           "options_from_args", "circle_argv"]

FOLLOWERS = ("orbit", "offboard")
FAIL_TYPES = ("off", "stuck", "slow")

@dataclass(frozen=True)
class CircleOptions:
    """What the mission flies; the circle's defaults are seed 004's (hexcore.scenarios),
    without a failure unless one is asked for."""

    connect: str = DEFAULT_CONNECT
    radius_m: float = CIRCLE_SEED004.radius_m
    speed_m_s: float = CIRCLE_SEED004.speed_m_s
    altitude_m: float = CIRCLE_SEED004.altitude_m
    yaw: str = CIRCLE_SEED004.yaw
    clockwise: bool = CIRCLE_SEED004.clockwise
    follower: str = "orbit"
    fail_motor: int | None = None
    fail_at_s: float | None = None
    fail_type: str = "off"
    laps: float = CIRCLE_SEED004.laps
    start_offset_m: float = CIRCLE_SEED004.start_offset_m
    airframe: str = "hex-seed000"
    report: str | None = None
    connect_timeout_s: float = 10.0
    force: bool = False
    verbose: bool = False
    law_rate_hz: float = 25.0
    n_motors: int = 6
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    warnings: tuple[str, ...] = ()

    @property
    def circle(self) -> Circle:
        return make_circle(self)

    @property
    def circle_duration_s(self) -> float:
        return self.laps * 2.0 * math.pi * self.radius_m / self.speed_m_s


def _parse_yaw(text: str) -> tuple[str, float]:
    t = str(text).strip().lower()
    if t in ("center", "centre"):
        return "center", 0.0
    if t == "tangent":
        return "tangent", 0.0
    try:
        deg = float(t)
    except ValueError:
        raise ConfigError(f"--yaw must be degrees, 'center' or 'tangent' (got {text!r})") from None
    if not math.isfinite(deg):
        raise ConfigError(f"--yaw must be finite (got {text!r})")
    return "fixed", math.radians(deg)


#: MAVSDK v4 connection URL schemes (``udp://`` and ``tcp://`` are its deprecated spellings).
CONNECT_SCHEMES = ("udpin", "udpout", "tcpin", "tcpout", "serial", "udp", "tcp")


def check_connect(url: str) -> None:
    """A one-line ConfigError for a ``--connect`` URL MAVSDK would refuse: unknown scheme, or
    a UDP port to listen on that something else holds (MAVSDK would only log "Bind error")."""
    import errno
    import socket

    scheme, sep, rest = str(url).partition("://")
    if not sep or scheme not in CONNECT_SCHEMES:
        raise ConfigError(f"--connect {url!r}: not a MAVSDK connection URL (e.g. "
                          f"udpin://0.0.0.0:14540; schemes {', '.join(CONNECT_SCHEMES)})")
    if scheme not in ("udpin", "udp"):
        return
    host, _, port = rest.rpartition(":")
    try:
        port_n = int(port)
    except ValueError:
        raise ConfigError(f"--connect {url!r}: expected {scheme}://HOST:PORT") from None
    if not 0 < port_n <= 65535:
        raise ConfigError(f"--connect {url!r}: port {port_n} out of range 1..65535")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((host or "0.0.0.0", port_n))
        except OSError as e:
            hint = ("; is another MAVSDK client using it?" if e.errno == errno.EADDRINUSE
                    else "")
            raise ConfigError(f"--connect {url}: cannot listen on UDP {host}:{port_n} "
                              f"({e.strerror or e}){hint}") from None


def make_circle(o: CircleOptions) -> Circle:
    """The circle in local NED around home: home lies ``start_offset_m`` outside it, on the
    circle's southern side, so the vehicle takes off from (or next to) the path."""
    mode, yaw = _parse_yaw(o.yaw)
    return Circle(center_N_m=circle_center_N_m(o.radius_m, o.altitude_m, o.start_offset_m),
                  radius_m=o.radius_m, speed_m_s=o.speed_m_s, clockwise=o.clockwise,
                  yaw_mode=mode, yaw_rad=yaw)


def _finite(name: str, v: float, lo: float, hi: float, lo_open: bool = False) -> None:
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        raise ConfigError(f"{name} must be in {'(' if lo_open else '['}{lo:g}, {hi:g}] (got {v:g})")


def validate(o: CircleOptions) -> CircleOptions:
    """Check everything that can be checked before connecting. Returns the options with
    the failure time defaulted and the airframe's motor count and gravity filled in."""
    from hexcore.airframe import load_airframe

    if o.follower not in FOLLOWERS:
        raise ConfigError(f"--follower must be one of {', '.join(FOLLOWERS)} (got {o.follower!r})")
    if o.fail_type not in FAIL_TYPES:
        raise ConfigError(f"--fail-type must be one of {', '.join(FAIL_TYPES)} (got {o.fail_type!r})")
    _finite("--radius", o.radius_m, 1.0, 500.0)
    _finite("--speed", o.speed_m_s, 0.0, 30.0, lo_open=True)
    _finite("--altitude", o.altitude_m, 2.0, 500.0)
    _finite("--laps", o.laps, 0.0, 100.0, lo_open=True)
    _finite("--law-rate", o.law_rate_hz, 2.0, 250.0)
    _finite("--timeout", o.connect_timeout_s, 0.0, 3600.0, lo_open=True)
    if not math.isfinite(o.start_offset_m) or not -0.9 * o.radius_m <= o.start_offset_m <= 100.0:
        raise ConfigError(f"--start-offset must be in [-0.9 r, 100] m (got {o.start_offset_m:g})")
    airframe = load_airframe(o.airframe)
    circle = make_circle(o)
    warnings = list(o.warnings)
    w = check_speed_bound(circle, airframe.gravity_m_s2, force=o.force)
    if w:
        warnings.append(w + "; flying anyway (--force)")
    fail_at = o.fail_at_s
    if o.fail_motor is not None:
        airframe.check_motor_numbers([o.fail_motor], what="--fail-motor")
        if fail_at is None:
            fail_at = CIRCLE_SEED004.fail_at_lap_fraction * circle.lap_time_s
        _finite("--fail-at", fail_at, 0.0, 1e6)
        if fail_at >= o.circle_duration_s:
            raise ConfigError(
                f"--fail-at {fail_at:g} s is after the mission ends: {o.laps:g} lap(s) of "
                f"{circle.lap_time_s:.1f} s take {o.circle_duration_s:.1f} s (fail-at counts "
                "from the start of the circle)")
    elif fail_at is not None:
        raise ConfigError("--fail-at needs --fail-motor")
    return CircleOptions(**{**asdict(o), "fail_at_s": fail_at, "n_motors": airframe.n_rotors,
                            "gravity_m_s2": airframe.gravity_m_s2, "warnings": tuple(warnings)})


def add_circle_options(parser, *, fail_motor_default: int | None = None) -> None:
    """The options that say what is flown (the circle, the follower, the failure), on
    ``parser`` (a parser or an argument group). ``hexftc mission circle`` and ``hexftc run``
    both use them; :func:`circle_options_from_args` reads them back and :func:`circle_argv`
    writes them out again. With ``fail_motor_default`` (``hexftc run``: seed 004's motor)
    a motor fails unless ``--fail-motor 0``."""
    d = CircleOptions()
    parser.add_argument("--radius", type=float, default=d.radius_m,
                        help=f"circle radius, m (default {d.radius_m:g})")
    parser.add_argument("--speed", type=float, default=d.speed_m_s,
                        help=f"tangential speed, m/s (default {d.speed_m_s:g}; seed 004's bound: "
                             "speed²/radius < g)")
    parser.add_argument("--altitude", type=float, default=d.altitude_m,
                        help=f"circle height above home, m (default {d.altitude_m:g})")
    parser.add_argument("--yaw", default=d.yaw,
                        help=f"yaw specification: degrees from north, 'center' or 'tangent' "
                             f"(default {d.yaw})")
    parser.add_argument("--direction", choices=("cw", "ccw"),
                        default="cw" if d.clockwise else "ccw",
                        help="direction of travel seen from above (default "
                             f"{'cw' if d.clockwise else 'ccw'})")
    parser.add_argument("--follower", choices=FOLLOWERS, default=d.follower,
                        help="orbit: the autopilot's DO_ORBIT; offboard: seed 004's path-following "
                             f"law streamed as setpoints (default {d.follower})")
    if fail_motor_default is None:
        parser.add_argument("--fail-motor", type=int, default=None, metavar="N",
                            help="motor to fail (1-based); none by default")
    else:
        parser.add_argument("--fail-motor", type=int, default=fail_motor_default, metavar="N",
                            help=f"motor to fail (1-based; default {fail_motor_default}; "
                                 "0 for no failure)")
    parser.add_argument("--fail-at", type=float, default=None, metavar="SECONDS",
                        help="failure time, simulation seconds after the circle starts "
                             "(default: half a lap)")
    parser.add_argument("--fail-type", choices=FAIL_TYPES, default=d.fail_type,
                        help="off: motor dead; stuck: held at its speed; slow: partial "
                             f"(default {d.fail_type})")
    parser.add_argument("--laps", type=float, default=d.laps,
                        help=f"laps of the circle (default {d.laps:g})")
    parser.add_argument("--start-offset", type=float, default=d.start_offset_m, metavar="M",
                        help="place home this far outside the circle (default 0: on it)")
    parser.add_argument("--force", action="store_true",
                        help="fly a circle that violates the speed bound (with a warning)")


def circle_options_from_args(args: argparse.Namespace, **fields) -> CircleOptions:
    """The :func:`add_circle_options` options (and ``--airframe``) as CircleOptions;
    ``fields`` sets the others (connection, report)."""
    return CircleOptions(
        radius_m=args.radius, speed_m_s=args.speed, altitude_m=args.altitude, yaw=args.yaw,
        clockwise=(args.direction == "cw"), follower=args.follower, fail_motor=args.fail_motor,
        fail_at_s=args.fail_at, fail_type=args.fail_type, laps=args.laps,
        start_offset_m=args.start_offset, airframe=args.airframe, force=args.force, **fields)


def options_from_args(args: argparse.Namespace) -> CircleOptions:
    return circle_options_from_args(args, connect=args.connect, report=args.report,
                                    connect_timeout_s=args.timeout, verbose=args.verbose)


def circle_argv(o: CircleOptions) -> list[str]:
    """The command line that gives :func:`circle_options_from_args` these options again
    (``hexftc run`` starts the mission with it)."""
    argv = ["--radius", repr(o.radius_m), "--speed", repr(o.speed_m_s),
            "--altitude", repr(o.altitude_m), "--yaw", o.yaw,
            "--direction", "cw" if o.clockwise else "ccw", "--follower", o.follower,
            "--laps", repr(o.laps), "--start-offset", repr(o.start_offset_m),
            "--airframe", o.airframe]
    if o.fail_motor is not None:
        argv += ["--fail-motor", str(o.fail_motor)]
        if o.fail_at_s is not None:
            argv += ["--fail-at", repr(o.fail_at_s)]
        argv += ["--fail-type", o.fail_type]
    if o.force:
        argv.append("--force")
    return argv
