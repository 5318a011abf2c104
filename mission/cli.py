"""``hexftc mission``: the MAVSDK mission scripts.

``hexftc mission circle`` flies seed 004's circle (see :mod:`mission.circle`). Each script
module provides ``configure(parser)`` and ``run(args) -> int``; this module maps them onto
the ``hexftc`` CLI contract (``configure(name, parser)`` / ``run(name, args)``).
"""

from __future__ import annotations

import argparse
import importlib

SCRIPTS: dict[str, tuple[str, str]] = {
    "circle": ("mission.circle", "seed 004's circle path following, with an optional motor failure"),
    "stressflight": ("mission.stressflight", "one hexftc stress flight: take off, hover or "
                     "orbit, motor failure, land, wait for the disarm"),
}


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="script", metavar="SCRIPT", required=True)
    for script, (modname, helptext) in SCRIPTS.items():
        p = sub.add_parser(script, help=helptext, description=helptext)
        importlib.import_module(modname).configure(p)


def run(name: str, args: argparse.Namespace) -> int:
    modname, _ = SCRIPTS[args.script]
    return int(importlib.import_module(modname).run(args) or 0)
