"""Seed 001's spinning hover flown in process: each single failure of the quadrotor in hover at
5 m, isolated from the IMU, 20 s of spinning hover, then the autopilot's landing.

    .venv/bin/python benchmarks/seed001_spin.py [--airframe quad-seed001] [--motors 1,2,3,4]
        [--wind] [--seed 0] [--hover-s 20]

Prints one row per flight (altitude loss, horizontal drift over the hover, touchdown speed,
detection latency, steady yaw rate and tilt); the last line is the worst of each figure.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

# benchmarks/companion.py would shadow the companion package when run as a script
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]

from hexcore.airframe import load_airframe  # noqa: E402
from hexftc.seed001 import fly_spin_hover  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--airframe", default="quad-seed001")
    ap.add_argument("--motors", default="1,2,3,4")
    ap.add_argument("--wind", action="store_true", help="5 m/s mean wind + seed 003 turbulence")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hover-s", type=float, default=20.0)
    a = ap.parse_args(argv)
    af = load_airframe(a.airframe)
    rows = []
    for m in (int(x) for x in a.motors.split(",")):
        r = fly_spin_hover(af, m, a.wind, a.seed, a.hover_s)
        rows.append(r)
        print(f"motor {m} wind {a.wind}: detect {r['detect_ms']} ms, isolated {r['isolated']}, "
              f"{r['strategy']}, alt loss {r['alt_loss_m']:.3f} m, drift {r['drift_m']:.3f} m, "
              f"yaw rate {r['yaw_rate_B_rad_s']:.2f} rad/s, tilt {r['tilt_deg']:.2f} deg, "
              f"touchdown {r['touchdown_m_s']} m/s crash {r['touchdown_crash']} after "
              f"{r['landing_s']} s", flush=True)
    worst = lambda k: max((r[k] if r[k] is not None else math.inf) for r in rows)  # noqa: E731
    print(f"{a.airframe} wind={a.wind}: worst alt loss {worst('alt_loss_m'):.3f} m, drift "
          f"{worst('drift_m'):.3f} m, touchdown {worst('touchdown_m_s'):.3f} m/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
