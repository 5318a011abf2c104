"""``hexftc companion`` (also ``python -m companion``): the companion computer process."""

from __future__ import annotations

import argparse
import os
import signal
import sys

from hexcore.cliargs import add_airframe_argument
from hexcore.errors import ConfigError, check_output_file


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", default="udpout:127.0.0.1:14560",
                        help="plant companion link: udpout:HOST:PORT (default %(default)s) "
                             "or udpin:HOST:PORT")
    add_airframe_argument(parser)
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--signing-key", metavar="PATH",
                   help="file with the link's 32-byte MAVLink 2 signing key as 64 hex characters")
    g.add_argument("--no-signing", action="store_true", help="unsigned companion link")
    parser.add_argument("--strategy", default="auto",
                        choices=("auto", "yaw-relaxed", "yaw-held", "paper"),
                        help="reconfiguration strategy (default auto; 'paper' flies seed 000's "
                             "eq. 4.6 gain with real limits)")
    from .control.plugins import CONTROLLER_CHOICES

    parser.add_argument("--controller", default="cascade", choices=CONTROLLER_CHOICES,
                        help="the controller that flies when the companion overrides (default "
                             "cascade; seed004/seed002: the seeds' controllers, "
                             "docs/seed004-002.md)")
    parser.add_argument("--engage-height", type=float, default=None, metavar="M",
                        help="with a seed controller: also fly the healthy vehicle, from when "
                             "the estimate has converged and the vehicle is M m above home "
                             "(default: only after a failure)")
    parser.add_argument("--on-failure", default="continue", choices=("continue", "hold", "land"),
                        help="what the mission does after a failure (default continue)")
    parser.add_argument("--land-on-gps-loss", default=None, metavar="SECONDS|off",
                        help="while the companion flies the vehicle, ask the autopilot to land "
                             "after SECONDS without a fused GPS position (default 5; off = "
                             "keep dead reckoning)")
    parser.add_argument("--ekf", default="compiled", metavar="{compiled,filterpy}",
                        help="EKF backend: compiled (default; numba kernels) or filterpy (the "
                             "readable reference implementation: the same estimates to "
                             "rounding, about 10x the cost per tick)")
    parser.add_argument("--shadow", action="store_true",
                        help="detect and report only, never override the motors")
    parser.add_argument("--ready-file", default=None, metavar="PATH",
                        help="also write the converged line to PATH (container health checks)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="exit after S seconds of wall time (default: run until stopped)")
    from hexcore.realtime import add_priority_argument

    add_priority_argument(parser)


def parse_land_on_gps_loss(text):
    """``--land-on-gps-loss``: None -> the default, ``off`` -> never, else seconds."""
    from hexcore.errors import parse_number

    from .navhealth import NavHealthConfig

    if text is None:
        return NavHealthConfig()
    if str(text).strip().lower() in ("off", "never", "none"):
        return NavHealthConfig(land_after_s=None)
    return NavHealthConfig(land_after_s=parse_number(text, "--land-on-gps-loss", 0, 3600))


def run(name: str, args: argparse.Namespace) -> int:
    from hexcore.airframe import load_airframe

    from .estimation import EkfConfig
    from .link import CompanionLink
    from .loop import CompanionConfig, CompanionLoop
    from .mavwire import load_key

    if not args.signing_key and not args.no_signing:
        raise ConfigError("give --signing-key PATH (the plant's companion-link key) or "
                          "--no-signing")
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration must be > 0 (got {args.duration})")
    if args.ready_file:
        check_output_file(args.ready_file, "--ready-file")
    key = load_key(args.signing_key) if args.signing_key else None
    af = load_airframe(args.airframe)
    cfg = CompanionConfig(strategy=args.strategy, on_failure=args.on_failure,
                          enable_override=not args.shadow, ekf=EkfConfig(backend=args.ekf),
                          nav=parse_land_on_gps_loss(args.land_on_gps_loss),
                          plugin_engage_height_m=args.engage_height)
    from .control.plugins import controller_factory

    if args.engage_height is not None and args.controller == "cascade":
        raise ConfigError("--engage-height needs a seed controller (--controller seed004|seed002)")
    loop = CompanionLoop(af, cfg, controller_factory=controller_factory(args.controller))
    def _ready(line: str) -> None:
        if args.ready_file:
            tmp = f"{args.ready_file}.tmp{os.getpid()}"
            try:
                with open(tmp, "w") as f:
                    f.write(line + "\n")
                os.replace(tmp, args.ready_file)
            except OSError as e:
                print(f"hexftc companion: cannot write --ready-file {args.ready_file}: "
                      f"{e.strerror or e}", file=sys.stderr, flush=True)

    try:
        link = CompanionLink(af, loop, args.connect, key, log=lambda s: print(s, flush=True),
                             on_converged=_ready)
    except OSError as e:  # udpin: the port is taken (another companion?) or not ours to bind
        raise ConfigError(f"--connect {args.connect}: cannot bind UDP "
                          f"({e.strerror or e}); is another companion already listening there?"
                          ) from None

    def _stop(*_):
        link.stop = True
        # further SIGTERMs are ignored to the exit (the interpreter's finalisation would put
        # SIG_DFL back under a Python handler and let a second one end a clean stop with -15)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)

    signal.signal(signal.SIGTERM, _stop)
    land = cfg.nav.land_after_s
    print(f"hexftc companion: {af.name}, {args.connect}, "
          f"{'signed' if key else 'unsigned'}, strategy {args.strategy}, "
          f"controller {args.controller}"
          f"{'' if args.engage_height is None else f' from {args.engage_height:g} m'}, "
          f"on failure {args.on_failure}, EKF {args.ekf}, "
          f"land on GPS loss {'off' if land is None else f'after {land:g} s'}", flush=True)
    from hexcore.realtime import raise_priority, settle

    print(f"hexftc companion: {raise_priority(args.priority)}", flush=True)
    settle()  # a full garbage collection of the set-up's objects took 0.1-0.5 s mid-flight
    try:
        link.run(args.duration)
    finally:
        link.close()
        c = dict(loop.counters)
        c.update({f"link_{k}": v for k, v in link.counters.items()})
        c.update({f"wire_{k}": v for k, v in link.checker.counters.items()})
        sp = link.speed()
        if sp is not None:
            print(f"hexftc companion: {sp[0]:.2f} s of simulation in {sp[1]:.2f} s of wall "
                  f"time ({sp[2]:.1f}x real time)", flush=True)
        print(f"hexftc companion: stopped; {c}", flush=True)
    return 0


def main(argv=None) -> int:
    from hexcore.errors import OneLineArgumentParser, run_cli

    p = OneLineArgumentParser(prog="python -m companion",
                                description="the companion computer: EKF, failure detection, "
                                            "reconfiguration")
    configure("companion", p)
    args = p.parse_args(argv)
    return run_cli("companion", run, "companion", args)
