"""Seed 004 as the companion's plug-in through a motor failure, on the EKF and the detector.

In process and seeded (hexftc.harness): the seed 000 hexarotor hovers at 20 m on the southern
point of CIRCLE_SEED004; the companion engages ``seed004-integral`` once converged and above
18 m and flies the circle; ``--fail-at`` seconds later motor ``--motor`` fails. The companion's
detector isolates it and the loop reconfigures the plug-in (``reconfigure``: the remaining
motors' allocator, seed 000 Type I for a single failure). Prints the figures quoted in
docs/seed004-002.md::

    python examples/seed004_plugin_failure.py --motors 1,2,3 --seed 3
"""

from __future__ import annotations

import argparse

import numpy as np

from companion.control.plugins import controller_factory
from companion.loop import CompanionConfig
from hexcore import scoring
from hexcore.scenarios import CIRCLE_SEED004
from hexftc.harness import Harness
from sitl_plant.config import PlantConfig


def fly(motor: int, seed: int, fail_at_s: float = 20.0, after_s: float = 15.0) -> dict:
    c = CIRCLE_SEED004
    h = Harness("hex-seed000", plant=PlantConfig(initial_altitude_m=c.altitude_m),
                companion=CompanionConfig(plugin_engage_height_m=c.altitude_m - 2.0),
                controller_factory=controller_factory("seed004-integral"), seed=seed)
    assert h.run_until_converged()
    t_fail = h.vehicle.time_s + fail_at_s
    h.vehicle.schedule_motor_failure(motor, t_fail, "off")
    h.run(fail_at_s + after_s, until=lambda hh: hh.vehicle.crashed)
    a = h.rec.arrays()
    t, p = a["t_s"], a["pos_N_m"]
    ct = np.abs(scoring.circle_cross_track_m(p, c.center_N_m, c.radius_m))
    he = np.abs(scoring.circle_height_error_m(p, c.center_N_m))
    before = (t >= t_fail - 8.0) & (t < t_fail)
    after = t >= t_fail
    late = t >= t[-1] - 5.0
    return {"motor": motor, "seed": seed, "detection_ms": h.detection_latency_ms(),
            "strategy": h.loop.strategy.name if h.loop.strategy else "",
            "isolated": list(h.loop.failed), "crashed": bool(h.vehicle.crashed),
            "ct_before_m": float(ct[before].max()), "ct_after_m": float(ct[after].max()),
            "ct_last5_m": float(ct[late].max()), "height_after_m": float(he[after].max()),
            "tilt_after_deg": float(a["tilt_deg"][after].max())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--motors", default="1", help="comma-separated motors (default 1)")
    ap.add_argument("--seed", type=int, default=3)
    a = ap.parse_args(argv)
    print("motor det ms strategy  isolated  ct before  ct after  ct last 5 s  height  tilt")
    for m in (int(x) for x in a.motors.split(",")):
        r = fly(m, a.seed)
        print(f"{m:5d} {r['detection_ms'] or -1:6.0f} {r['strategy']:9s} {str(r['isolated']):9s} "
              f"{r['ct_before_m']:9.3f} {r['ct_after_m']:9.3f} {r['ct_last5_m']:12.3f} "
              f"{r['height_after_m']:7.3f} {r['tilt_after_deg']:5.1f}"
              + ("  CRASHED" if r["crashed"] else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
