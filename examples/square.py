"""A minimal MAVSDK v4 mission against the hexftc plant: take off, fly a square, land.

Copy this file to start your own experiment. Start a plant first (no companion needed)::

    hexftc plant --no-signing                      # API link to udp 14540, GCS to 14550

then, in a second terminal::

    python examples/square.py                      # or: --side 15 --altitude 10

It reads like the MAVSDK examples: connect, wait until ready, arm, act, watch progress in
a background task, land. ``mission.common`` holds the connect/health boilerplate and a
state watcher that stamps every sample with the plant's *simulation* time, so the script
behaves the same when the plant runs faster than real time (``--speed-factor``).
"""

from __future__ import annotations

import argparse
import asyncio
import math
import sys

from hexcore.errors import HexftcError
from hexcore.frames import LocalProjection
from mission.common import (
    DEFAULT_CONNECT,
    VehicleWatch,
    cancel_tasks,
    connect,
    quiet_mavsdk_logs,
    wait_until_ready,
)


async def until(watch: VehicleWatch, condition, sim_timeout_s: float, what: str) -> None:
    """Wait, in simulation time, until ``condition(sample)`` holds."""
    t_end = watch.t_s + sim_timeout_s
    while not condition(watch.pos):
        sample = await watch.wait_sample()
        if sample.t_s > t_end:
            raise HexftcError(f"{what}: not done after {sim_timeout_s:g} s")


async def print_progress(watch: VehicleWatch) -> None:
    while True:
        await asyncio.sleep(1.0)
        s = watch.pos
        if s is not None:
            n, e, d = s.pos_N_m
            print(f"t={s.t_s:7.2f} s  north {n:6.1f} m  east {e:6.1f} m  alt {-d:5.1f} m", flush=True)


async def fly(args) -> None:
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    mavsdk, system = await connect(args.connect, timeout_s=10.0)
    watch = VehicleWatch(system)
    tasks = []
    try:
        telemetry = TelemetryAsync(system)
        action = ActionAsync(system)
        await watch.start()
        tasks.append(asyncio.create_task(print_progress(watch)))

        await wait_until_ready(telemetry)
        home = await telemetry.home()
        local = LocalProjection(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)

        await action.set_takeoff_altitude(args.altitude)
        await action.arm()
        await action.takeoff()
        print("taking off", flush=True)
        await until(watch, lambda s: -s.pos_N_m[2] > args.altitude - 0.5, 60.0, "take-off")

        a = args.side
        for north, east in ((a, 0.0), (a, a), (0.0, a), (0.0, 0.0)):
            lat, lon, alt = local.to_geodetic(north, east, -args.altitude)
            await action.goto_location(lat, lon, alt, 0.0)
            print(f"going to {north:g} N {east:g} E", flush=True)
            await until(watch, lambda s, n=north, e=east: math.hypot(s.pos_N_m[0] - n,
                                                                     s.pos_N_m[1] - e) < 0.5,
                        60.0, f"corner {north:g} N {east:g} E")

        await action.land()
        print("landing", flush=True)
        await until(watch, lambda s: watch.landed_state == 1, 120.0, "landing")
        print("landed", flush=True)
    finally:
        await cancel_tasks(tasks)
        await watch.stop()
        mavsdk.destroy()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="take off, fly a square, land")
    p.add_argument("--connect", default=DEFAULT_CONNECT)
    p.add_argument("--side", type=float, default=10.0, help="side of the square, m")
    p.add_argument("--altitude", type=float, default=10.0, help="m above home")
    args = p.parse_args(argv)
    if not (0 < args.side <= 200 and 2 <= args.altitude <= 200):
        print("square: --side must be in (0, 200] m and --altitude in [2, 200] m", file=sys.stderr)
        return 2
    quiet_mavsdk_logs()
    try:
        asyncio.run(fly(args))
    except HexftcError as e:
        print(f"square: error: {e}", file=sys.stderr)
        return 2 if "no autopilot" in str(e) else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
