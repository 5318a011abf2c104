"""The companion's EKF alone, per tick: the compiled backend against the filterpy reference.

The plant's own frames (hexftc.harness, seed 1, hover at 3 m flown by the plant's autopilot,
20 s) are recorded once, then flown through ``ErrorStateEkf.process`` of each backend in turn,
``--rounds`` times interleaved (so a busy neighbour hurts both alike); each round times every
call after the first 4 s (start-up and convergence). Prints, per backend, the median over rounds
of the round medians and p99s, and the speed-up last.
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numpy as np

# benchmarks/companion.py sits beside this file: keep the folder off the import path so that
# ``import companion`` finds the package
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]


def record_frames(seconds: float) -> list:
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    h = Harness(plant=PlantConfig(initial_altitude_m=3.0), seed=1, with_companion=False)
    return [copy.deepcopy(h.vehicle.tick()) for _ in range(int(seconds / h.vehicle.tick_dt_s))]


def one_round(af, frames, backend: str, skip: int) -> np.ndarray:
    from companion.estimation import EkfConfig, ErrorStateEkf

    e = ErrorStateEkf(af, EkfConfig(backend=backend))
    cost = np.empty(len(frames))
    clock = time.perf_counter
    for i, fr in enumerate(frames):
        t0 = clock()
        e.process(fr)
        cost[i] = clock() - t0
    assert e.status.converged
    return cost[skip:] * 1e6


def main(argv=None) -> None:
    from hexcore.airframe import load_airframe

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0, help="simulated flight (default 20)")
    p.add_argument("--rounds", type=int, default=3, help="rounds per backend (default 3)")
    a = p.parse_args(argv)
    af = load_airframe("hex-seed000")
    frames = record_frames(a.seconds)
    skip = int(4.0 * 250)
    for be in ("compiled", "filterpy"):  # warm-up: numba compilation / caches, imports
        one_round(af, frames[: skip + 10], be, skip)
    stats = {"compiled": [], "filterpy": []}
    for _ in range(a.rounds):
        for be in stats:
            us = one_round(af, frames, be, skip)
            stats[be].append((np.median(us), np.percentile(us, 99)))
    med = {}
    for be, rows in stats.items():
        r = np.asarray(rows)
        med[be] = float(np.median(r[:, 0]))
        rounds = ", ".join(f"{m:.1f}" for m in r[:, 0])
        print(f"EKF {be:8s}: median {med[be]:6.1f} µs/tick (rounds {rounds}), "
              f"p99 {np.median(r[:, 1]):6.1f} µs over {len(frames) - skip} ticks")
    print(f"EKF per tick: compiled {med['compiled']:.1f} µs, filterpy {med['filterpy']:.1f} µs "
          f"median ({med['filterpy'] / med['compiled']:.1f}x)")


if __name__ == "__main__":
    main()
