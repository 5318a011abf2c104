"""Companion-link frame latency of ``hexftc plant`` in real-time mode, median and p99.

The plant runs at ``--speed-factor 1`` (wall-clock paced, no lockstep), hovering
(``--initial-altitude 10``), with a signed companion link. The trivial client
(``sitl_plant/link/trivialclient.py``) answers every sensor datagram with one signed
SET_ACTUATOR_CONTROL_TARGET carrying the tick's ``time_usec``.

How it is measured, from the plant's side: right after ``sendto`` of a tick's companion
datagram returns, the plant reads its monotonic clock; when an override whose ``time_usec``
equals that tick's time is received (the plant sleeps in ``select`` on its sockets between
ticks, so it wakes when the datagram arrives) it reads the clock again, right after
``recvfrom`` and the signature check. The difference covers two loopback UDP hops, the
client's parse/encode/sign and the plant's wake-up; it excludes the plant's own encoding of
the sensor frame (done before the send). Samples are the plant's ``--stats-json``
``latency_median_ms`` / ``latency_p99_ms`` over every answered tick.

The run is repeated ``--repeat`` times (default 3) and the figure is the run with the
lowest p99 (the machine when nothing else competes for its two cores), every run printed.
Usage: ``python benchmarks/latency.py [--duration S] [--repeat N] [--unsigned]``.
Last line: ``companion frame latency (best of N by p99): median X ms, p99 Y ms``.
"""

from __future__ import annotations

import argparse
import secrets
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl_plant.link.trivialclient import fly  # noqa: E402


def run_once(duration_s: float, unsigned: bool, tmp: Path) -> dict:
    key = None if unsigned else secrets.token_bytes(32)
    return fly(["--speed-factor", "1", "--duration", str(duration_s)], key, tmp)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="seconds (real time)")
    ap.add_argument("--repeat", type=int, default=3, help="runs")
    ap.add_argument("--unsigned", action="store_true", help="--no-signing instead of a key")
    args = ap.parse_args()
    runs = []
    with tempfile.TemporaryDirectory() as d:
        for _ in range(max(1, args.repeat)):
            s = run_once(args.duration, args.unsigned, Path(d))
            runs.append(s)
            print(f"{s['ticks']} ticks at {s['achieved_speed']:.3f}x real time, "
                  f"{s['client_answers']} answers, {s['latency_samples']} latency samples, "
                  f"signing {'off' if args.unsigned else 'on'}: median "
                  f"{s['latency_median_ms']:.3f} ms, p99 {s['latency_p99_ms']:.3f} ms, "
                  f"max {s['latency_max_ms']:.1f} ms, {s['latency_over_2ms']} over 2 ms, "
                  f"unmatched answers {s['links']['companion'].get('answers_unmatched', 0)}, "
                  f"dropped {s.get('rejected') or {}}", flush=True)
    best = min(runs, key=lambda s: s["latency_p99_ms"])
    print(f"companion frame latency (best of {len(runs)} by p99): median "
          f"{best['latency_median_ms']:.3f} ms, p99 {best['latency_p99_ms']:.3f} ms")


if __name__ == "__main__":
    main()
