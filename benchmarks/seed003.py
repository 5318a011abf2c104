"""Seed 003 episode cost: vehicle A, 15 s episodes (RK4 1 kHz + LQR at 1 kHz), in this process.

    .venv/bin/python benchmarks/seed003.py [--episodes N]

Flies N nominal-set episodes at 10 m/s (all stable, the full 15 s) and prints the CPU seconds
per episode and what `hexftc reproduce seed003`'s default (50 per point, 1090 episodes) would
take on 2 free cores; the last line is the figure.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# benchmarks/companion.py would shadow the companion package
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=6)
    a = ap.parse_args()
    from hexftc.seed003 import Seed003Episode, fly_episode

    fly_episode(Seed003Episode(cost_set="nominal", wind_mean_m_s=10.0, index=99,
                               duration_s=3.0))  # numba cache load, imports
    t0 = time.process_time()
    for i in range(a.episodes):
        fly_episode(Seed003Episode(cost_set="nominal", wind_mean_m_s=10.0, index=i))
    per = (time.process_time() - t0) / a.episodes
    print(f"{a.episodes} episodes of 15 s: {per:.2f} CPU s each; the default reproduction "
          f"(1090 episodes, unstable ones stop early) is at most {1090 * per / 2 / 60:.1f} min "
          f"on 2 free cores")
    print(f"seed003 episode cost: {per:.2f} CPU s per 15 s episode ({15.0 / per:.0f}x real time)")


if __name__ == "__main__":
    main()
