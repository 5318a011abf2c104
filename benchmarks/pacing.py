"""How well ``hexftc plant`` keeps a wall-clock speed factor on this machine.

The plant runs ``--speed-factor X`` (wall-clock paced, no lockstep, no companion), hovering
(``--initial-altitude 10``: the autopilot runs every tick) for ``--duration`` simulated
seconds, once per speed factor the tests use (2x ``tests/link/test_cli.py``, 4x the mission
and RTL end-to-end tests, 8x ``tests/link/test_e2e_mavsdk.py``; 1x as the reference). The
figure is the plant's own ``--stats-json``: ``achieved_speed`` (simulated seconds per wall
second over the run) over the asked factor, and ``pacer_slips`` (times it fell more than its
lag limit behind and re-anchored instead of sprinting). Below 1.0 the machine could not keep
up; the tests judge in simulation time and do not assert it (issue 20).

Usage: ``python benchmarks/pacing.py [--duration S] [--speeds 1,2,4,8]``. Last line:
``plant pacing (achieved/asked): 1x a, 2x b, 4x c, 8x d``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl_plant.link.trivialclient import free_port  # noqa: E402

HEXFTC = str(Path(sys.executable).with_name("hexftc"))


def run_once(speed: float, duration_s: float, tmp: Path) -> dict:
    stats = tmp / f"stats-{speed:g}.json"
    cmd = [HEXFTC, "plant", "--no-signing", "--api-port", str(free_port()), "--gcs-port",
           str(free_port()), "--gcs-local-port", "0", "--api-local-port", "0",
           "--companion-bind", "127.0.0.1", "--companion-port", str(free_port()),
           "--initial-altitude", "10", "-q", "--speed-factor", f"{speed:g}",
           "--duration", f"{duration_s:g}", "--stats-json", str(stats)]
    subprocess.run(cmd, check=True, capture_output=True, text=True,
                   timeout=60 + 10 * duration_s / speed)
    return json.loads(stats.read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--speeds", default="1,2,4,8", help="speed factors, comma separated")
    args = ap.parse_args()
    speeds = [float(x) for x in args.speeds.split(",")]
    out = []
    with tempfile.TemporaryDirectory() as d:
        for sp in speeds:
            s = run_once(sp, args.duration, Path(d))
            ratio = s["achieved_speed"] / sp
            out.append(f"{sp:g}x {ratio:.3f}")
            print(f"--speed-factor {sp:g}: {s['sim_time_s']:.1f} s simulated at "
                  f"{s['achieved_speed']:.2f}x ({ratio:.3f} of asked), "
                  f"{s.get('pacer_slips', 0)} pacer slips, {s['ticks']} ticks", flush=True)
    print("plant pacing (achieved/asked): " + ", ".join(out))


if __name__ == "__main__":
    main()
