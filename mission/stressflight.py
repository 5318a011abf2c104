"""One stress flight as a user flies it: ``python -m mission.stressflight`` (``hexftc stress``).

    connect → wait until ready → SYS_FAILURE_EN = 1, CA_FAILURE_MODE → arm → take off to ``--altitude`` →
    hover, or orbit around a centre ``--orbit-radius`` north of home →
    ``--fail-after`` s later inject a motor failure (MAVSDK failure plugin) →
    hover/orbit ``--post-failure`` s more → (orbit: hold ``--hold-before-land`` s) → land →
    wait until the autopilot reports disarmed

The script only flies and records what it did and when (simulation time from the plant's
``time_boot_ms``, see :mod:`mission.common`): ``stressflight.json`` in ``--report DIR``. It
does not judge the flight: ``hexftc stress`` scores it from the plant's truth log.

Exit status: 0 flown and disarmed; 1 the flight did not end disarmed (or was cut short);
2 bad input or no plant; 130 interrupted.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from hexcore.errors import ConfigError, OneLineArgumentParser, make_output_dir, run_cli
from hexcore.jsonout import dumps
from mission.common import (
    DEFAULT_CONNECT,
    MissionAborted,
    VehicleWatch,
    cancel_tasks,
    connect,
    quiet_mavsdk_logs,
    wait_until_ready,
)

PATTERNS = ("hover", "orbit")
REPORT_NAME = "stressflight.json"


@dataclass(frozen=True)
class StressFlightOptions:
    connect: str = DEFAULT_CONNECT
    altitude_m: float = 10.0
    #: PX4's CA_FAILURE_MODE for the flight: 1, the autopilot's mixer drops the motor the
    #: companion reports failed when it flies (after an override timeout)
    ca_failure_mode: int = 1
    pattern: str = "hover"
    orbit_radius_m: float = 5.0
    orbit_speed_m_s: float = 2.0
    fail_motor: int = 1
    fail_after_s: float = 5.0
    post_failure_s: float = 15.0
    hold_before_land_s: float = 2.0
    disarm_timeout_s: float = 60.0
    report: str | None = None
    connect_timeout_s: float = 20.0
    verbose: bool = False


def validate(o: StressFlightOptions) -> StressFlightOptions:
    def rng(name, v, lo, hi):
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ConfigError(f"{name} must be in [{lo:g}, {hi:g}] (got {v:g})")

    if o.pattern not in PATTERNS:
        raise ConfigError(f"--pattern must be one of {', '.join(PATTERNS)} (got {o.pattern!r})")
    rng("--altitude", o.altitude_m, 1.0, 200.0)
    rng("--orbit-radius", o.orbit_radius_m, 1.0, 100.0)
    rng("--orbit-speed", o.orbit_speed_m_s, 0.1, 10.0)
    rng("--fail-after", o.fail_after_s, 0.0, 600.0)
    rng("--post-failure", o.post_failure_s, 0.0, 600.0)
    rng("--hold-before-land", o.hold_before_land_s, 0.0, 60.0)
    rng("--disarm-timeout", o.disarm_timeout_s, 1.0, 3600.0)
    rng("--timeout", o.connect_timeout_s, 0.1, 3600.0)
    if o.fail_motor < 1:
        raise ConfigError(f"--fail-motor must be >= 1 (got {o.fail_motor})")
    return o


def configure(parser: argparse.ArgumentParser) -> None:
    d = StressFlightOptions()
    parser.add_argument("--connect", default=d.connect, metavar="URL",
                        help=f"MAVSDK connection URL (default {d.connect})")
    parser.add_argument("--altitude", type=float, default=d.altitude_m, metavar="M",
                        help="take-off altitude above home (default 10)")
    parser.add_argument("--pattern", choices=PATTERNS, default=d.pattern,
                        help="hover in place or orbit (default hover)")
    parser.add_argument("--orbit-radius", type=float, default=d.orbit_radius_m, metavar="M",
                        help="orbit radius; the centre is this far north of home (default 5)")
    parser.add_argument("--orbit-speed", type=float, default=d.orbit_speed_m_s, metavar="M_S",
                        help="orbit speed (default 2)")
    parser.add_argument("--fail-motor", type=int, default=d.fail_motor, metavar="N",
                        help="motor to fail, 1-based (default 1)")
    parser.add_argument("--fail-after", type=float, default=d.fail_after_s, metavar="S",
                        help="failure this long (simulation s) after reaching the altitude "
                             "(and starting the orbit) (default 5)")
    parser.add_argument("--post-failure", type=float, default=d.post_failure_s, metavar="S",
                        help="keep hovering/orbiting this long after the failure (default 15)")
    parser.add_argument("--hold-before-land", type=float, default=d.hold_before_land_s,
                        metavar="S", help="orbit only: hold this long before landing (default 2)")
    parser.add_argument("--disarm-timeout", type=float, default=d.disarm_timeout_s, metavar="S",
                        help="give up waiting for the disarm after this long (simulation s) "
                             "from the land command (default 60)")
    parser.add_argument("--ca-failure-mode", type=int, choices=(0, 1),
                        default=d.ca_failure_mode,
                        help="CA_FAILURE_MODE set before arming: 1 (default) the autopilot's "
                             "mixer drops the motor the companion reports failed, 0 ignores it")
    parser.add_argument("--report", default=None, metavar="DIR",
                        help=f"write {REPORT_NAME} to DIR")
    parser.add_argument("--timeout", type=float, default=d.connect_timeout_s, metavar="S",
                        help="seconds to wait for the autopilot (default 20)")
    parser.add_argument("--verbose", action="store_true", help="show MAVSDK's own log lines")


def options_from_args(a: argparse.Namespace) -> StressFlightOptions:
    return StressFlightOptions(
        connect=a.connect, altitude_m=a.altitude, pattern=a.pattern,
        orbit_radius_m=a.orbit_radius, orbit_speed_m_s=a.orbit_speed, fail_motor=a.fail_motor,
        fail_after_s=a.fail_after, post_failure_s=a.post_failure,
        hold_before_land_s=a.hold_before_land, disarm_timeout_s=a.disarm_timeout,
        report=a.report, connect_timeout_s=a.timeout, verbose=a.verbose,
        ca_failure_mode=a.ca_failure_mode)


@dataclass
class StressFlightResult:
    outcome: str = "aborted"  # disarmed | not_disarmed | aborted
    reason: str = ""
    timeline_s: dict = field(default_factory=dict)  # phase -> simulation time
    injected: dict | None = None
    texts: list = field(default_factory=list)
    companion: dict = field(default_factory=dict)


class StressFlight:
    def __init__(self, o: StressFlightOptions, stream=None):
        self.o = o
        self.stream = stream or sys.stdout
        self.r = StressFlightResult()
        self.watch: VehicleWatch | None = None

    def _t(self) -> float:
        return self.watch.t_s if self.watch is not None else math.nan

    def say(self, text: str) -> None:
        t = self._t()
        ts = f"{t:7.2f}" if math.isfinite(t) else "     --"
        print(f"[{ts} s] {text}", file=self.stream, flush=True)

    def mark(self, phase: str) -> float:
        t = self._t()
        self.r.timeline_s[phase] = t
        return t

    async def _fly_for(self, duration_s: float) -> None:
        """Hover/orbit ``duration_s`` of simulation time; stop early if the plant disarmed
        (it does on a crash): there is nothing left to fly."""
        end = self._t() + duration_s
        while self._t() < end:
            if self.watch.armed is False:
                raise MissionAborted("disarmed in flight (the plant disarms on a crash)")
            await self.watch.wait_sample()

    async def _until(self, cond, sim_timeout_s: float, what: str) -> bool:
        t_end = self._t() + sim_timeout_s
        while not cond():
            await self.watch.wait_sample()
            if self._t() > t_end:
                raise MissionAborted(f"{what}: not done after {sim_timeout_s:.0f} s "
                                     "(simulation time)")
        return True

    async def run(self) -> StressFlightResult:
        from mavsdk.asyncio import MavsdkError
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.param import ParamAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        o = self.o
        mavsdk, system = await connect(o.connect, o.connect_timeout_s)
        tasks: list = []
        try:
            self.watch = VehicleWatch(system)
            await self.watch.start()
            self.watch.on_text(lambda it: self.say(f"{it[2]}: {it[3]}"))
            telemetry, action, param = (TelemetryAsync(system), ActionAsync(system),
                                        ParamAsync(system))
            await wait_until_ready(telemetry)
            home = await telemetry.home()
            await param.set_param_int("SYS_FAILURE_EN", 1)
            await param.set_param_int("CA_FAILURE_MODE", int(o.ca_failure_mode))
            await param.set_param_float("MIS_TAKEOFF_ALT", float(o.altitude_m))
            self.say(f"ready; SYS_FAILURE_EN 1; CA_FAILURE_MODE {o.ca_failure_mode}; "
                     f"take-off altitude {o.altitude_m:.1f} m")
            await action.arm()
            self.mark("arm_s")
            await action.takeoff()
            self.mark("takeoff_s")
            await self._until(lambda: -self.watch.pos.pos_N_m[2] >= o.altitude_m - 0.3,
                              o.altitude_m / 0.5 + 30.0, "take-off")
            await self.watch.sleep_sim(1.0)
            self.mark("airborne_s")
            if o.pattern == "orbit":
                await self._orbit(action, home)
            self.say(f"{o.pattern}: motor {o.fail_motor} fails in {o.fail_after_s:.1f} s")
            await self._fly_for(o.fail_after_s)
            await self._inject(system)
            await self._fly_for(o.post_failure_s)
            if o.pattern == "orbit" and o.hold_before_land_s > 0:
                await action.hold()
                self.mark("hold_s")
                self.say("hold")
                await self.watch.sleep_sim(o.hold_before_land_s)
            await action.land()
            t_land = self.mark("land_s")
            self.say("landing")
            try:
                await self._until(lambda: self.watch.armed is False, o.disarm_timeout_s,
                                  "disarm after the land command")
                self.mark("disarmed_s")
                self.r.outcome = "disarmed"
                self.say(f"disarmed {self._t() - t_land:.1f} s after the land command")
            except MissionAborted as e:
                self.r.outcome, self.r.reason = "not_disarmed", str(e)
                self.say(f"not disarmed: {e}")
        except (MissionAborted, MavsdkError) as e:
            self.r.outcome, self.r.reason = "aborted", f"{type(e).__name__}: {e}"
            self.say(f"aborted: {self.r.reason}")
        finally:
            await cancel_tasks(tasks)
            if self.watch is not None:
                await self.watch.stop()
                self.r.texts = [{"t_s": t, "severity": s, "source": src, "text": x}
                                for t, s, src, x in self.watch.texts]
                c = self.watch.companion
                self.r.companion = {"seen": c.seen, "state": c.state_name,
                                    "failed_motors": c.failed_motors}
            mavsdk.destroy()
        return self.r

    async def _orbit(self, action, home) -> None:
        from mavsdk.asyncio.plugins.action import OrbitYawBehavior

        from hexcore.frames import LocalProjection

        o = self.o
        proj = LocalProjection(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        lat, lon, alt = proj.to_geodetic(o.orbit_radius_m, 0.0, -o.altitude_m)
        await action.do_orbit(o.orbit_radius_m, o.orbit_speed_m_s,
                              OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, lat, lon, alt)
        self.mark("orbit_s")
        self.say(f"orbit r {o.orbit_radius_m:.1f} m at {o.orbit_speed_m_s:.1f} m/s")

    async def _inject(self, system) -> None:
        from mavsdk.asyncio.plugins.failure import FailureAsync, FailureType, FailureUnit

        t_cmd = self.mark("fail_cmd_s")
        self.say(f">>> injecting failure: motor {self.o.fail_motor} off")
        try:
            await FailureAsync(system).inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF,
                                              int(self.o.fail_motor))
        except Exception as e:  # the plant refused: recorded, the flight goes on
            self.r.injected = {"motor": self.o.fail_motor, "commanded_s": t_cmd,
                               "accepted": False, "error": str(e)}
            self.say(f"failure injection refused: {e}")
            return
        self.r.injected = {"motor": self.o.fail_motor, "commanded_s": t_cmd,
                           "acked_s": self._t(), "accepted": True}


def run(args: argparse.Namespace) -> int:
    o = validate(options_from_args(args))
    if o.report:
        make_output_dir(o.report, "--report")
    quiet_mavsdk_logs(o.verbose)
    wall0 = time.monotonic()
    flight = StressFlight(o)
    r = asyncio.run(flight.run())
    if o.report:
        doc = {"schema": 1, "options": asdict(o), **asdict(r),
               "wall_s": time.monotonic() - wall0}
        (Path(o.report) / REPORT_NAME).write_text(dumps(doc, indent=1))
    return 0 if r.outcome == "disarmed" else 1


def main(argv: list[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog="python -m mission.stressflight",
                                   description=__doc__.splitlines()[0])
    configure(parser)
    args = parser.parse_args(argv)
    return run_cli("mission stressflight", run, args)


if __name__ == "__main__":
    sys.exit(main())
