"""Where the wall time of a lockstep tick over UDP goes, on both ends (issue 11).

Starts ``hexftc companion`` and ``hexftc plant --lockstep --speed-factor 0`` as two processes
on loopback, as ``benchmarks/companion.py`` does, with wall-clock timers around the stages of
each end (installed by this script before the CLI starts; nothing in the product changes):

* companion: waiting in select (its peer computing, plus the wake-up), checking the
  datagram's frames and signatures, reading the payloads, building the SensorFrame,
  ``CompanionLoop.step`` (EKF, detector, controller), the answer (packing, signing, sendto);
* plant: waiting for the answer, ``Vehicle.tick``, queueing (packing and signing) the
  tick's per-tick frames (one batch) and its other messages (streams at their rates),
  flushing (sendto), the answer's datagram in (checks and override).

Each timer costs ~0.3 µs per call, so the stages add up to slightly more than the tick.
Prints one table per end in µs per tick, then the figure: wall µs per lockstep tick.

    python benchmarks/lockstep_breakdown.py [--sim-s 40]
"""

from __future__ import annotations

import argparse
import atexit
import collections
import json
import os
import re
import secrets
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]

ACC: dict = collections.defaultdict(float)
CNT: collections.Counter = collections.Counter()


def _wrap(obj, name: str, label: str) -> None:
    f = getattr(obj, name)
    clock = time.perf_counter

    def timed(*a, **k):
        t0 = clock()
        try:
            return f(*a, **k)
        finally:
            ACC[label] += clock() - t0
            CNT[label] += 1

    setattr(obj, name, timed)


def _dump(path: str, per: str) -> None:
    n = CNT[per] or 1
    rows = {k: (v / n * 1e6, CNT[k] / n) for k, v in ACC.items()}
    Path(path).write_text(json.dumps({"ticks": CNT[per], "rows": rows}))


def _timed_cli(out: str, per: str, stages, rebind, main, argv: list[str]) -> int:
    """Wrap each ``(module or class, attribute, label)`` of ``stages`` with a timer, point the
    modules of ``rebind`` (``(module, name, source module)``) at the wrapped function they
    imported by name, dump the table at exit (per call of the stage labelled ``per``), run
    the CLI."""
    for obj, name, label in stages:
        _wrap(obj, name, label)
    for mod, name, src in rebind:
        setattr(mod, name, getattr(src, name))
    atexit.register(_dump, out, per)
    return main(argv)


def _companion_side(out: str, argv: list[str]) -> int:
    import companion.link as link
    import companion.loop as loop
    import companion.mavwire as mavwire
    import hexcore.realtime as rt
    import hexcore.wire.payload as payload
    from companion.cli import main

    stages = [(link.CompanionLink, "_ingest", "datagram in, all of it"),
              (mavwire.FrameChecker, "split", "  split, CRC and signatures"),
              (payload, "decode_checked", "  payloads read"),
              (link.FrameDecoder, "frame", "  SensorFrame built"),
              (loop.CompanionLoop, "step", "  CompanionLoop.step"),
              (link.CompanionLink, "_answer_owed", "answer, all of it"),
              (link.CompanionLink, "_pack", "  pack and sign"),
              (rt, "wait_readable", "waiting for the plant")]
    rebind = [(link, "decode_checked", payload), (link, "wait_readable", rt)]
    return _timed_cli(out, "  CompanionLoop.step", stages, rebind, main, argv)


def _plant_side(out: str, argv: list[str]) -> int:
    import hexcore.realtime as rt
    import sitl_plant.link.server as server
    import sitl_plant.link.transport as transport
    import sitl_plant.vehicle as vehicle
    from sitl_plant.link.cli import main

    stages = [(server.PlantServer, "tick", "tick, all of it"),
              (vehicle.Vehicle, "tick", "  Vehicle.tick"),
              (transport.UdpLink, "queue_payloads", "  per-tick batch packed, signed"),
              (transport.UdpLink, "queue_msg", "  other msgs packed, signed"),
              (transport.UdpLink, "flush", "  flush (sendto)"),
              (server.PlantServer, "_datagram", "answer in, all of it"),
              (rt, "wait_readable", "waiting for the companion")]
    return _timed_cli(out, "  Vehicle.tick", stages, [(server, "wait_readable", rt)], main,
                      argv)


def _table(title: str, data: dict) -> None:
    print(f"{title} ({data['ticks']} ticks), µs per tick:")
    for k, (us, calls) in sorted(data["rows"].items(), key=lambda kv: -kv[1][0]):
        print(f"  {k:32s} {us:8.1f}   ({calls:.2f} calls per tick)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=40.0, help="simulated seconds (default 40)")
    ap.add_argument("--side", choices=("companion", "plant"), help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args, rest = ap.parse_known_args()
    if args.side == "companion":
        sys.exit(_companion_side(args.out, rest))
    if args.side == "plant":
        sys.exit(_plant_side(args.out, rest))
    from hexftc.run import free_udp_port

    me = [sys.executable, str(Path(__file__).resolve())]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with tempfile.TemporaryDirectory() as d:
        key = Path(d) / "k"
        key.write_text(secrets.token_hex(32))
        port = free_udp_port()
        c_out, p_out = str(Path(d) / "c.json"), str(Path(d) / "p.json")
        comp = subprocess.Popen(me + ["--side", "companion", "--out", c_out, "--connect",
                                      f"udpout:127.0.0.1:{port}", "--signing-key", str(key)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                env=env)
        first = comp.stdout.readline()
        if not first.startswith("hexftc companion:"):
            raise SystemExit(f"companion failed to start: {first}")
        plant = subprocess.run(
            me + ["--side", "plant", "--out", p_out, "--signing-key", str(key),
                  "--companion-port", str(port), "--companion-bind", "127.0.0.1",
                  "--api-port", str(free_udp_port()), "--gcs-port", str(free_udp_port()),
                  "--lockstep", "--speed-factor", "0", "--initial-altitude", "3",
                  "--fail", f"1@{args.sim_s - 10:g}", "--duration", str(args.sim_s), "-q"],
            capture_output=True, text=True, env=env, timeout=900)
        comp.terminate()
        out = first + comp.communicate(timeout=30)[0]
        if plant.returncode != 0:
            raise SystemExit(f"plant failed: {plant.stderr.strip()}")
        c = json.loads(Path(c_out).read_text())
        p = json.loads(Path(p_out).read_text())
    _table("companion", c)
    _table("plant", p)
    m = re.search(r"([0-9.]+) s of simulation in ([0-9.]+) s of wall time", out)
    if not m:
        raise SystemExit("the companion did not report its speed")
    sim_s, wall_s = float(m.group(1)), float(m.group(2))
    ticks = sim_s / 0.004
    print(f"lockstep over UDP: {wall_s / ticks * 1e6:.0f} µs of wall time per tick "
          f"({sim_s / wall_s:.1f}x real time)")


if __name__ == "__main__":
    main()
