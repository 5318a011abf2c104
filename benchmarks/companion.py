"""Companion cost per control tick, in-process real-time factor, lockstep-over-UDP factor.

1. Cost per tick of ``CompanionLoop.step`` (EKF + detection + control), measured around the
   call in an in-process flight (hover at 3 m, motor 1 fails at t = 6 s): median and p99 in
   the monitoring phase and while overriding. Goal ≤ 400 µs.
2. In-process closed loop (plant + companion, hexftc.harness): simulated / wall time over the
   same flight. Goal ≥ 100×.
3. Two processes over UDP in lockstep (``hexftc plant --lockstep --speed-factor 0`` and
   ``hexftc companion``): simulated / wall time between the companion's first and last frame
   over 60 s of simulation, motor 1 failing 10 s before the end. Goal ≥ 20×.

The last line is the summary figure.
"""

from __future__ import annotations

import json
import os
import secrets
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# this file is called companion.py: keep its folder off the import path so that
# ``import companion`` finds the package, not this script
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]


def in_process(seconds: float = 20.0):
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    h = Harness(plant=PlantConfig(initial_altitude_m=3.0), seed=1)
    h.run(1.0)  # warm-up (numba caches, first allocations)
    h.vehicle.schedule_motor_failure(1, 6.0)
    loop = h.loop
    step = loop.step
    cost = {"monitoring": [], "overriding": []}

    def timed(frame):
        t0 = time.perf_counter()
        out = step(frame)
        dt = time.perf_counter() - t0
        cost["overriding" if loop.overriding else "monitoring"].append(dt)
        return out

    loop.step = timed
    n = int(seconds / h.vehicle.tick_dt_s)
    t0 = time.perf_counter()
    t_sim0 = h.vehicle.time_s
    for _ in range(n):
        h.tick()
    wall = time.perf_counter() - t0
    rtf = (h.vehicle.time_s - t_sim0) / wall
    loop.step = step
    # the plant alone, for the share of the budget it takes
    p = Harness(plant=PlantConfig(initial_altitude_m=3.0), seed=1, with_companion=False)
    p.run(1.0)
    t0 = time.perf_counter()
    p.run(seconds)
    plant_rtf = seconds / (time.perf_counter() - t0)
    return cost, rtf, plant_rtf, h.loop.failed


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def over_udp(sim_s: float = 60.0):
    exe = str(Path(sys.executable).parent / "hexftc")
    with tempfile.TemporaryDirectory() as d:
        key = Path(d) / "k"
        key.write_text(secrets.token_hex(32))
        stats = Path(d) / "stats.json"
        port = _free_port()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        comp = subprocess.Popen([exe, "companion", "--connect", f"udpout:127.0.0.1:{port}",
                                 "--signing-key", str(key)], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, env=env)
        first = comp.stdout.readline()  # its ready line: loop built, link about to open
        if not first.startswith("hexftc companion:"):
            raise SystemExit(f"companion failed to start: {first}")
        plant = subprocess.run(
            [exe, "plant", "--signing-key", str(key), "--companion-port", str(port),
             "--companion-bind", "127.0.0.1", "--api-port", str(_free_port()),
             "--gcs-port", str(_free_port()), "--lockstep", "--speed-factor", "0",
             "--initial-altitude", "3", "--fail", f"1@{sim_s - 10:g}", "--duration", str(sim_s),
             "--stats-json", str(stats), "-q"],
            capture_output=True, text=True, env=env, timeout=600)
        comp.terminate()
        out = first + comp.communicate(timeout=20)[0]
        if plant.returncode != 0:
            raise SystemExit(f"plant failed: {plant.stderr.strip()}")
        s = json.loads(stats.read_text())
        # the plant runs free until it first hears the companion: take the companion's own
        # measurement over the frames it answered (lockstep from the first one on)
        import re

        m = re.search(r"([0-9.]+)x real time", out)
        rtf = float(m.group(1)) if m else float("nan")
        return rtf, s, out


def main() -> None:
    cost, rtf, plant_rtf, failed = in_process()
    for k, v in cost.items():
        us = np.asarray(v) * 1e6
        print(f"companion tick, {k:11s}: median {np.median(us):6.0f} µs, p99 "
              f"{np.percentile(us, 99):6.0f} µs over {len(us)} ticks")
    print(f"in-process closed loop: {rtf:.1f}x real time (plant alone {plant_rtf:.1f}x; "
          f"isolated {list(failed)})")
    udp_rtf, stats, comp_out = over_udp()
    lines = [s for s in comp_out.splitlines() if "real time" in s or "converged" in s]
    print(f"lockstep over UDP: {udp_rtf:.1f}x real time "
          f"(lockstep counters {stats.get('lockstep')})")
    for s in lines[:3]:
        print("  companion:", s)
    all_us = np.concatenate([np.asarray(v) for v in cost.values()]) * 1e6
    print(f"companion: {np.median(all_us):.0f} µs/tick median "
          f"(overriding {np.median(np.asarray(cost['overriding']) * 1e6):.0f} µs), "
          f"in-process {rtf:.1f}x, UDP lockstep {udp_rtf:.1f}x real time")


if __name__ == "__main__":
    main()
