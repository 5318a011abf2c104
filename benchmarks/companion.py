"""Companion cost per control tick, in-process real-time factor, lockstep-over-UDP factor.

1. Cost per tick of ``CompanionLoop.step`` (EKF + detection + control), measured around the
   call in an in-process flight (hover at 3 m, motor 1 fails at t = 6 s): median and p99 in
   the monitoring phase and while overriding. Goal ≤ 400 µs (issue 11: ≤ 40 µs monitoring,
   ≤ 60 µs overriding, p99 ≤ 200 µs).
2. In-process closed loop (plant + companion, hexftc.harness): simulated / wall time over the
   same flight. Goal ≥ 100×.
3. Two processes over UDP in lockstep (``hexftc plant --lockstep --speed-factor 0`` and
   ``hexftc companion``): simulated / wall time between the companion's first and last frame
   over 60 s of simulation, motor 1 failing 10 s before the end. Goal ≥ 20×.

``--rounds N`` (default 3) repeats both measurements and reports each round, then every
figure as the best of the rounds with their median beside it (issue 11's acceptance form;
this 2-core VM's speed drifts by up to 2× within minutes, so one round says little). The last
line is the summary figure.
"""

from __future__ import annotations

import json
import os
import secrets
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


def over_udp(sim_s: float = 60.0):
    from hexftc.run import free_udp_port

    exe = str(Path(sys.executable).parent / "hexftc")
    with tempfile.TemporaryDirectory() as d:
        key = Path(d) / "k"
        key.write_text(secrets.token_hex(32))
        stats = Path(d) / "stats.json"
        port = free_udp_port()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        comp = subprocess.Popen([exe, "companion", "--connect", f"udpout:127.0.0.1:{port}",
                                 "--signing-key", str(key)], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, env=env)
        first = comp.stdout.readline()  # its ready line: loop built, link about to open
        if not first.startswith("hexftc companion:"):
            raise SystemExit(f"companion failed to start: {first}")
        plant = subprocess.run(
            [exe, "plant", "--signing-key", str(key), "--companion-port", str(port),
             "--companion-bind", "127.0.0.1", "--api-port", str(free_udp_port()),
             "--gcs-port", str(free_udp_port()), "--lockstep", "--speed-factor", "0",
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


def _best_median(values, best=max) -> str:
    """``best (median m)`` of per-round figures: the issue's acceptance form."""
    return f"{best(values):.1f} (median {float(np.median(values)):.1f})"


def main(argv=None) -> None:
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=3,
                   help="rounds of both measurements, each reported, then best and median "
                        "(default 3)")
    p.add_argument("--seconds", type=float, default=20.0,
                   help="simulated in-process flight per round (default 20)")
    p.add_argument("--udp-seconds", type=float, default=60.0,
                   help="simulated lockstep flight per round (default 60)")
    a = p.parse_args(argv)
    if a.rounds < 1 or not a.seconds >= 8.0 or not a.udp_seconds >= 15.0:
        p.error("--rounds must be >= 1, --seconds >= 8 (the failure is at 6 s), "
                "--udp-seconds >= 15 (the failure is 10 s before the end)")
    rounds = []
    for k in range(1, a.rounds + 1):
        cost, rtf, plant_rtf, failed = in_process(a.seconds)
        r = {"in_process": rtf, "plant_alone": plant_rtf}
        print(f"round {k}/{a.rounds}:")
        for name, v in cost.items():
            us = np.asarray(v) * 1e6
            r[name] = float(np.median(us))
            r[name + "_p99"] = float(np.percentile(us, 99))
            print(f"  companion tick, {name:11s}: median {r[name]:6.0f} µs, p99 "
                  f"{r[name + '_p99']:6.0f} µs over {len(us)} ticks")
        print(f"  in-process closed loop: {rtf:.1f}x real time (plant alone {plant_rtf:.1f}x; "
              f"isolated {list(failed)})")
        udp_rtf, stats, comp_out = over_udp(a.udp_seconds)
        r["udp"] = udp_rtf
        print(f"  lockstep over UDP: {udp_rtf:.1f}x real time "
              f"(lockstep counters {stats.get('lockstep')})")
        for line in [x for x in comp_out.splitlines() if "real time" in x][:1]:
            print("    companion:", line)
        rounds.append(r)

    def col(key):
        return [r[key] for r in rounds]

    print(f"over {len(rounds)} rounds, best (median):")
    for name in ("monitoring", "overriding"):
        print(f"  {name} tick: {_best_median(col(name), min)} µs, "
              f"p99 {_best_median(col(name + '_p99'), min)} µs")
    print(f"  in-process: {_best_median(col('in_process'))}x, plant alone "
          f"{_best_median(col('plant_alone'))}x; lockstep over UDP {_best_median(col('udp'))}x")
    print(f"companion: monitoring {_best_median(col('monitoring'), min)} µs, overriding "
          f"{_best_median(col('overriding'), min)} µs, in-process "
          f"{_best_median(col('in_process'))}x, UDP lockstep {_best_median(col('udp'))}x "
          f"real time, best of {len(rounds)}")


if __name__ == "__main__":
    main()
