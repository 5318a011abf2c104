"""Lockstep real-time factor of ``hexftc plant`` with a trivial override client over UDP.

The plant runs ``--lockstep --speed-factor 0`` (each control tick waits for the companion's
answer to the previous sensor datagram, no wall-clock pacing), hovering
(``--initial-altitude 10``: the autopilot's controller runs every tick). The client
(``sitl_plant/link/trivialclient.py``) answers each tick with one SET_ACTUATOR_CONTROL_TARGET. The figure
is the plant's own measurement, simulated seconds per wall second over the run, once with
``--no-signing`` and once with a signed companion link (the plant verifies every answer and
signs every frame it sends; the client signs its answers).

Each configuration runs ``--repeat`` times (default 3); the figure is the best run (the
machine's capability when nothing else competes for its two cores) with the median next to
it. Usage: ``python benchmarks/lockstep.py [--duration S] [--repeat N] [--same-core]``.
``--same-core`` pins plant and client to one CPU (cross-core wake-ups cost ~90 µs per hop
on these VMs). Last line:
``lockstep real-time factor (best of N): unsigned X (median x), signed Y (median y)``.
"""

from __future__ import annotations

import argparse
import secrets
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl_plant.link.trivialclient import fly  # noqa: E402


def run_once(duration_s: float, key: bytes | None, tmp: Path, same_core: bool) -> dict:
    extra = ["--lockstep", "--speed-factor", "0", "--duration", str(duration_s)]
    return fly(extra, key, tmp, same_core)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3, help="runs per configuration")
    ap.add_argument("--same-core", action="store_true", help="pin plant and client to CPU 0")
    args = ap.parse_args()
    out: dict[str, list[float]] = {"unsigned": [], "signed": []}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for _ in range(max(1, args.repeat)):
            for name, key in (("unsigned", None), ("signed", secrets.token_bytes(32))):
                s = run_once(args.duration, key, tmp, args.same_core)
                ls = s.get("lockstep", {})
                print(f"{name:8s}: {s['sim_time_s']:.1f} s simulated, {s['ticks']} ticks, "
                      f"real-time factor {s['achieved_speed']:.2f}, answered "
                      f"{ls.get('answered', 0)}, answer timeouts {ls.get('answer_timeouts', 0)}, "
                      f"plant CPU {s.get('cpu_per_tick_us', 0):.0f} us/tick, "
                      f"dropped {s.get('rejected') or {}}", flush=True)
                out[name].append(s["achieved_speed"])
    med = {k: statistics.median(v) for k, v in out.items()}
    print(f"lockstep real-time factor (best of {len(out['signed'])}): "
          f"unsigned {max(out['unsigned']):.1f} (median {med['unsigned']:.1f}), "
          f"signed {max(out['signed']):.1f} (median {med['signed']:.1f})")


if __name__ == "__main__":
    main()
