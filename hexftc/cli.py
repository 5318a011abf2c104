"""The ``hexftc`` command: one console script, one subcommand per job.

Subcommands live next to the code they drive; each module exposes
``configure(name, parser)`` to add its options and ``run(name, args) -> int``. Only the
module of the chosen subcommand is imported, so ``hexftc --help`` stays fast.

Any :class:`hexcore.errors.HexftcError` (bad input a user can fix) becomes a one-line
message and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from hexftc import __version__

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "analyze": ("hexftc.corecli", "operating points and classes of every 1- and 2-motor failure set"),
    "gains": ("hexftc.corecli", "state-feedback gains (pole placement or LQR) for a failure set"),
    "reproduce": ("hexftc.corecli", "reproduce a seed paper's examples and plots (seed000)"),
    "sim": ("sitl_plant.simcli", "headless in-process simulation with a JSON summary"),
    "plant": ("sitl_plant.link.cli", "the SITL vehicle: physics + autopilot speaking MAVLink over UDP"),
    "companion": ("companion.cli", "the companion computer: EKF, failure detection, reconfiguration"),
    "mission": ("mission.cli", "MAVSDK mission scripts (circle path following, failures)"),
    "run": ("hexftc.run", "the main job: plant + companion + circle mission + report"),
    "campaign": ("hexftc.campaign.cli", "seeded Monte-Carlo campaign (local pool or Dask) with "
                 "seed 003's metrics, a table and report.html"),
    "stress": ("hexftc.stress", "real-time MAVSDK flights with motor failures under a CPU hog "
               "and SIGSTOP stalls, scored from the truth log (issue 10)"),
    "compare": ("hexftc.compare", "cascade vs seed 004 (FL path following) vs seed 002 "
                "(backstepping + super-twisting observer) on the same in-process flights"),
}


def _top_parser() -> argparse.ArgumentParser:
    from hexcore.errors import OneLineArgumentParser

    p = OneLineArgumentParser(
        prog="hexftc",
        description="hexftc: SITL rig for fault-tolerant multirotor flight.",
        epilog="Run 'hexftc COMMAND --help' for the options of a command.",
    )
    p.add_argument("--version", action="version", version=f"hexftc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, helptext) in COMMANDS.items():
        sub.add_parser(name, help=helptext, add_help=False)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        parser = _top_parser()
        if not argv:
            parser.print_help()
            return 2
        parser.parse_args(argv)  # prints help/version or an "invalid choice" error (exit 2)
        return 2
    name = argv[0]
    from hexcore.errors import OneLineArgumentParser, run_cli

    modname, helptext = COMMANDS[name]
    try:
        mod = importlib.import_module(modname)
    except ModuleNotFoundError as e:  # pragma: no cover - only while a command is unbuilt
        print(f"hexftc {name}: not available in this build ({e})", file=sys.stderr)
        return 2
    parser = OneLineArgumentParser(prog=f"hexftc {name}", description=helptext)
    mod.configure(name, parser)
    args = parser.parse_args(argv[1:])
    return run_cli(f"hexftc {name}", mod.run, name, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
