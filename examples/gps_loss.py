"""GPS lost while the companion flies on five motors: the figures of docs/companion.md.

In process and seeded (hexftc.harness): hover at 3 m, motor 1 fails, 2 s later the GPS
receiver goes off. Prints, per seed, when the companion warned, and either the drift after
``--gps-off`` seconds without GPS (``--land-on-gps-loss off``) or how far from where GPS was
lost it touched down (``--land-on-gps-loss S``)::

    python examples/gps_loss.py --seeds 1,2,3,7 --land-on-gps-loss off    # drift over 30 s
    python examples/gps_loss.py --seeds 1,2,3,7                           # default: land after 5 s
    python examples/gps_loss.py --seeds 7 --glitch 50                     # a 50 m glitch for 10 s
"""

from __future__ import annotations

import argparse

import numpy as np

from companion.cli import parse_land_on_gps_loss
from companion.loop import CompanionConfig
from hexftc.harness import Harness
from sitl_plant.config import PlantConfig


def fly(seed: int, nav, gps_off_s: float = 30.0, glitch_m: float = 0.0) -> dict:
    h = Harness(plant=PlantConfig(initial_altitude_m=3.0), companion=CompanionConfig(nav=nav),
                seed=seed)
    assert h.run_until_converged()
    h.run(1.0)
    v = h.vehicle
    v.inject_motor_failure(1, "off")
    h.run(2.0)
    t0, p0 = v.time_s, v.truth.pos_N_m.copy()
    if glitch_m > 0:
        v.inject_sensor_failure("gps", "glitch", glitch_m)
    else:
        v.inject_sensor_failure("gps", "off")
    n0 = len(h.statustexts)
    if nav.land_after_s is None:
        h.run(gps_off_s)
    else:
        h.run(gps_off_s + 30.0, until=lambda hh: hh.vehicle.last_touchdown is not None)
    texts = [(t - t0, s) for t, _, s in h.statustexts[n0:] if s.startswith("nav:")]
    return {"seed": seed, "warned_s": round(texts[0][0], 3) if texts else None,
            "distance_m": round(float(np.hypot(*(v.truth.pos_N_m - p0)[:2])), 2),
            "landed": v.last_touchdown is not None, "crashed": v.crashed,
            "texts": [s for _, s in texts]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="7")
    p.add_argument("--land-on-gps-loss", default=None, metavar="S|off")
    p.add_argument("--gps-off", type=float, default=30.0, metavar="S")
    p.add_argument("--glitch", type=float, default=0.0, metavar="M")
    a = p.parse_args()
    nav = parse_land_on_gps_loss(a.land_on_gps_loss)
    dur = 10.0 if a.glitch > 0 else a.gps_off
    for s in (int(x) for x in a.seeds.split(",")):
        print(fly(s, nav, dur, a.glitch), flush=True)


if __name__ == "__main__":
    main()
