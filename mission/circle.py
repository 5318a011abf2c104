"""Seed 004's circle with a motor failure: ``hexftc mission circle`` / ``python -m mission.circle``.

The mission reads top to bottom, as a MAVSDK example does::

    connect → wait until ready → (enable failure injection) → arm → take off →
    fly the circle (orbit or offboard follower) → inject the failure on time →
    finish the laps → land → report

``--follower orbit`` hands the circle to the autopilot (``DO_ORBIT``); ``--follower
offboard`` flies seed 004's path-following law (:mod:`mission.pathfollow`) from telemetry,
streaming velocity and yaw setpoints. Background tasks (:class:`mission.common.VehicleWatch`)
keep the state, the status texts and the companion's status; a progress line is printed
once per second and one line per event.

Times (``--fail-at``, laps, phase timeouts) are simulation time, from the plant's
``time_boot_ms``, so the mission behaves the same at any ``--speed-factor``.
``--fail-at`` counts from the start of the circle; it defaults to half a lap.

Exit status: 0 the mission was flown and the vehicle landed; 1 the vehicle was lost
(crashed) or the mission could not be completed; 2 bad input or an unreachable plant
(one line, before anything flies); 130 interrupted.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexcore.errors import ConfigError, OneLineArgumentParser, make_output_dir, run_cli
from hexcore.scoring import tilt_from_euler_deg
from mission.circle_options import (
    CircleOptions,
    add_circle_options,
    check_connect,
    options_from_args,
    validate,
)
from mission.circle_report import score_line, write_mission_report
from mission.common import (
    DEFAULT_CONNECT,
    MissionAborted,
    VehicleWatch,
    cancel_tasks,
    connect,
    quiet_mavsdk_logs,
    wait_until_ready,
)
from mission.pathfollow import (
    PathFollower,
    PathGains,
    azimuth_rad,
    cross_track_m,
    steady_tilt_deg,
    tangential_speed_m_s,
)

#: The entry points (``hexftc mission circle``, ``python -m mission.circle``) and the flight;
#: the options are :mod:`mission.circle_options`, the report :mod:`mission.circle_report`.
__all__ = ["configure", "run", "main", "CircleMission", "MissionResult", "Progress"]

#: MAV_TYPE of the heartbeat → number of motors it implies.
MAV_TYPE_MOTORS = {2: 4, 13: 6, 14: 8, 4: 1}
MAV_TYPE_NAMES = {2: "quadrotor", 13: "hexarotor", 14: "octorotor"}


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", default=DEFAULT_CONNECT, metavar="URL",
                        help=f"MAVSDK connection URL (default {DEFAULT_CONNECT})")
    add_circle_options(parser)
    from hexcore.cliargs import add_airframe_argument  # the one --airframe
    add_airframe_argument(parser, help="airframe, for checking motor numbers")
    parser.add_argument("--report", default=None, metavar="DIR",
                        help="write mission.json and the telemetry (CSV) to DIR")
    parser.add_argument("--timeout", type=float, default=10.0, metavar="S",
                        help="seconds to wait for the autopilot (default 10)")
    parser.add_argument("--verbose", action="store_true", help="show MAVSDK's own log lines")


# --------------------------------------------------------------------------- results
@dataclass
class MissionResult:
    outcome: str = "aborted"  # completed | lost | aborted
    reason: str = ""
    timeline: dict = field(default_factory=dict)  # phase -> simulation time (s)
    injected: dict | None = None
    companion: dict = field(default_factory=dict)
    texts: list = field(default_factory=list)
    laps_flown: float = 0.0
    follower_stats: dict = field(default_factory=dict)


class Progress:
    """One line per event, one status line per wall-clock second; nothing more."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stdout
        self.phase = "connect"

    def event(self, t_s: float, text: str) -> None:
        t = f"{t_s:7.2f}" if math.isfinite(t_s) else "     --"
        print(f"[{t} s] {self.phase:<8} {text}", file=self.stream, flush=True)


# --------------------------------------------------------------------------- the flight
class CircleMission:
    def __init__(self, opts: CircleOptions, progress: Progress | None = None):
        self.o = opts
        self.circle = opts.circle
        self.p = progress or Progress()
        self.result = MissionResult()
        self.watch: VehicleWatch | None = None
        self.lost = asyncio.Event()
        self.lost_reason = ""
        self._progress_rad = 0.0
        self._last_az = None
        self._circling = False
        self._done = False
        self._done_law = False

    # -- helpers
    def _t(self) -> float:
        return self.watch.t_s if self.watch is not None else math.nan

    def event(self, text: str) -> None:
        self.p.event(self._t(), text)

    def mark(self, phase: str) -> float:
        t = self._t()
        self.result.timeline[phase] = t
        return t

    def _declare_lost(self, why: str) -> None:
        if not self.lost.is_set():
            self.lost_reason = why
            self.event(f"VEHICLE LOST: {why}")
            self.result.timeline.setdefault("lost_s", self._t())
            self.lost.set()

    async def _until(self, cond, sim_timeout_s: float, what: str) -> None:
        """Wait (in simulation time) until ``cond()``; abort on loss or timeout."""
        t_end = self._t() + sim_timeout_s
        while not cond():
            if self.lost.is_set():
                raise _Lost(self.lost_reason)
            await self.watch.wait_sample()
            if self._t() > t_end:
                raise MissionAborted(f"{what}: not done after {sim_timeout_s:.0f} s (simulation time)")

    # -- background watchers
    def _on_text(self, item) -> None:
        t, sev, src, text = item
        self.p.event(t, f"{src}: {text}")
        low = text.lower()
        if src == "autopilot" and ("crash" in low or "impact" in low):
            self._declare_lost(f"autopilot reports: {text}")

    def _on_sample(self, s) -> None:
        if self._circling:
            az = float(azimuth_rad(self.circle, s.pos_N_m))
            if self._last_az is not None:
                d = math.atan2(math.sin(az - self._last_az), math.cos(az - self._last_az))
                self._progress_rad += d * self.circle.direction
            self._last_az = az
        if self.watch.system_status == 6 and self.p.phase not in ("connect", "ready"):
            self._declare_lost("the autopilot is in EMERGENCY state")
        tilt = _telemetry_tilt_deg(self.watch)
        airborne_phase = self.p.phase in ("circle", "transit")
        if airborne_phase and (-s.pos_N_m[2] < 0.3 or tilt > 80.0):
            self._declare_lost(f"altitude {-s.pos_N_m[2]:.1f} m, tilt {tilt:.0f}° while flying the circle")

    async def _status_lines(self):
        comp_seen = None
        while not self._done:
            await asyncio.sleep(1.0)
            s = self.watch.pos
            if s is None:
                continue
            alt = -s.pos_N_m[2]
            txt = f"alt {alt:5.1f} m"
            if self.p.phase in ("circle", "land"):
                xt = float(cross_track_m(self.circle, s.pos_N_m))
                sp = float(tangential_speed_m_s(self.circle, s.pos_N_m, s.vel_N_m_s))
                txt += f"  xtrack {xt:+5.2f} m  speed {sp:4.2f} m/s  lap {self._progress_rad / (2 * math.pi):4.2f}"
            tilt = _telemetry_tilt_deg(self.watch)
            if math.isfinite(tilt):
                txt += f"  tilt {tilt:4.1f}°"
            c = self.watch.companion
            if c.seen:
                state = (c.state, c.failed_mask)
                if state != comp_seen:
                    comp_seen = state
                    txt += f"  companion {c.state_name}, failed motors {c.failed_motors or '-'}"
            self.event(txt)

    # -- phases
    async def run(self) -> MissionResult:
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.param import ParamAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        o = self.o
        for w in o.warnings:
            print(f"warning: {w}", file=sys.stderr, flush=True)
        self.event(f"connecting to {o.connect}")
        mavsdk, system = await connect(o.connect, o.connect_timeout_s)
        tasks = []
        try:
            self.watch = VehicleWatch(system)
            await self.watch.start()
            self.watch.on_text(self._on_text)
            self.watch.on_sample(self._on_sample)
            telemetry = TelemetryAsync(system)
            action = ActionAsync(system)
            param = ParamAsync(system)

            self.p.phase = "ready"
            await self._check_vehicle_type()
            await wait_until_ready(telemetry)
            home = await telemetry.home()
            self.event(f"ready; home {home.latitude_deg:.6f}, {home.longitude_deg:.6f}, "
                       f"{home.absolute_altitude_m:.1f} m AMSL")
            if o.fail_motor is not None:
                await param.set_param_int("SYS_FAILURE_EN", 1)
                self.event("failure injection enabled (SYS_FAILURE_EN = 1)")
            await param.set_param_float("MIS_TAKEOFF_ALT", float(o.altitude_m))
            gains = await self._gains(param)
            tasks.append(asyncio.create_task(self._status_lines()))

            self.p.phase = "takeoff"
            await action.arm()
            self.event("armed")
            await action.takeoff()
            self.mark("takeoff_s")
            self.event(f"taking off to {o.altitude_m:g} m")
            await self._until(lambda: -self.watch.pos.pos_N_m[2] >= o.altitude_m - 0.5,
                              o.altitude_m / 0.5 + 30.0, "take-off")
            await self.watch.sleep_sim(1.0)
            self.mark("airborne_s")

            self.p.phase = "circle"
            self.event(f"circle r = {o.radius_m:g} m at {o.speed_m_s:g} m/s, "
                       f"{o.laps:g} lap(s), follower {o.follower} "
                       f"(steady tilt {steady_tilt_deg(self.circle, o.gravity_m_s2):.1f}°)")
            if o.follower == "orbit":
                await self._start_orbit(action, home)
            else:
                await self._start_offboard(system, gains, tasks)
            self._circling = True
            t0 = self.mark("circle_start_s")
            if o.fail_motor is not None:
                tasks.append(asyncio.create_task(self._inject_at(system, t0 + o.fail_at_s)))
            goal = 2.0 * math.pi * o.laps
            await self._until(lambda: self._progress_rad >= goal,
                              1.5 * o.circle_duration_s + 30.0, "circle")
            self._circling = False
            self.mark("circle_end_s")
            self.result.laps_flown = self._progress_rad / (2 * math.pi)
            self.event(f"{self.result.laps_flown:.2f} lap(s) flown")

            self.p.phase = "land"
            if o.follower == "offboard":
                await self._stop_offboard()
            else:
                await action.hold()
            self.event("braking before landing")
            await self._brake(max_s=5.0)
            await action.land()
            self.mark("land_s")
            self.event("landing")
            await self._until(self._landed, o.altitude_m / 0.5 + 60.0, "landing")
            self.mark("landed_s")
            self.event("landed")
            self.result.outcome = "completed"
        except _Lost as e:
            self.result.outcome, self.result.reason = "lost", str(e)
            await self._watch_the_fall()
        except MissionAborted as e:
            if self.lost.is_set():
                self.result.outcome, self.result.reason = "lost", self.lost_reason
            else:
                self.result.outcome, self.result.reason = "aborted", str(e)
                self.event(f"mission aborted: {e}")
        except _mavsdk_errors() as e:
            if self.lost.is_set():
                self.result.outcome, self.result.reason = "lost", self.lost_reason
            else:
                self.result.outcome, self.result.reason = "aborted", f"{type(e).__name__}: {e}"
                self.event(f"mission aborted: {type(e).__name__}: {e}")
        finally:
            self._done = True
            await cancel_tasks(tasks)
            if self.watch is not None:
                await self.watch.stop()
                self.result.texts = list(self.watch.texts)
                self.result.companion = _companion_dict(self.watch)
            mavsdk.destroy()
        return self.result

    async def _brake(self, max_s: float, slow_m_s: float = 0.5) -> None:
        """Give the vehicle up to ``max_s`` (simulation) to slow below ``slow_m_s``.

        Best effort: a vehicle that lost a motor may never hold still (it may spin), and it
        must land anyway."""
        t_end = self._t() + max_s
        while self._t() < t_end and float(np.hypot(*self.watch.pos.vel_N_m_s[:2])) >= slow_m_s:
            if self.lost.is_set():
                raise _Lost(self.lost_reason)
            await self.watch.wait_sample()

    async def _watch_the_fall(self, sim_s: float = 15.0) -> None:
        """After a loss keep listening until the vehicle is on the ground (for the logs)."""
        self.p.phase = "lost"
        t_end = self._t() + sim_s
        with contextlib.suppress(MissionAborted):
            while self._t() < t_end and -self.watch.pos.pos_N_m[2] > 0.2:
                await self.watch.wait_sample(stall_s=3.0)
        self.mark("ground_s")

    async def _check_vehicle_type(self) -> None:
        mav_type = await self.watch.heartbeat_type(timeout_s=5.0)
        n = MAV_TYPE_MOTORS.get(mav_type) if mav_type is not None else None
        if n is not None and n != self.o.n_motors:
            name = MAV_TYPE_NAMES.get(mav_type, f"MAV_TYPE {mav_type}")
            raise ConfigError(f"the plant flies a {name} ({n} motors) but --airframe "
                              f"{self.o.airframe} has {self.o.n_motors}")
        if (n is not None and self.o.fail_motor is not None
                and not 1 <= self.o.fail_motor <= n):
            raise ConfigError(f"--fail-motor {self.o.fail_motor}: the plant has motors 1..{n}")

    async def _gains(self, param) -> PathGains:
        """Path gains with the autopilot's velocity-loop lag (1/P gain) when it reports it."""
        lag_xy, lag_z = 0.3, 0.25
        with contextlib.suppress(Exception):
            kxy = await param.get_param_float("MPC_XY_VEL_P_ACC")
            if math.isfinite(kxy) and kxy > 0.1:
                lag_xy = 1.0 / kxy
        with contextlib.suppress(Exception):
            kz = await param.get_param_float("MPC_Z_VEL_P_ACC")
            if math.isfinite(kz) and kz > 0.1:
                lag_z = 1.0 / kz
        return PathGains(velocity_lag_s=lag_xy, velocity_lag_z_s=lag_z,
                         gravity_m_s2=self.o.gravity_m_s2)

    async def _start_orbit(self, action, home) -> None:
        from mavsdk.asyncio.plugins.action import OrbitYawBehavior

        from hexcore.frames import LocalProjection

        c = self.circle
        proj = LocalProjection(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
        lat, lon, alt = proj.to_geodetic(*c.center_N_m)
        if c.yaw_mode == "center":
            behaviour = OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER
        elif c.yaw_mode == "tangent":
            behaviour = OrbitYawBehavior.HOLD_FRONT_TANGENT_TO_CIRCLE
        else:
            behaviour = OrbitYawBehavior.HOLD_INITIAL_HEADING
            await self._turn_to(action, proj, c.yaw_rad)
        radius = c.radius_m if c.clockwise else -c.radius_m
        await action.do_orbit(radius, c.speed_m_s, behaviour, lat, lon, alt)
        self.event(f"orbit commanded: centre {c.center_N_m[0]:.1f} N {c.center_N_m[1]:.1f} E")

    async def _turn_to(self, action, proj, yaw_rad: float) -> None:
        """Hold position and turn to the yaw the orbit will keep (HOLD_INITIAL_HEADING)."""
        yaw_now = math.radians(self.watch.euler_deg[2])
        if math.isfinite(yaw_now) and abs(math.atan2(math.sin(yaw_rad - yaw_now),
                                                     math.cos(yaw_rad - yaw_now))) < math.radians(3):
            return
        p = self.watch.pos.pos_N_m
        lat, lon, alt = proj.to_geodetic(float(p[0]), float(p[1]), -self.o.altitude_m)
        await action.goto_location(lat, lon, alt, math.degrees(yaw_rad))

        def aligned():
            y = math.radians(self.watch.euler_deg[2])
            return abs(math.atan2(math.sin(yaw_rad - y), math.cos(yaw_rad - y))) < math.radians(3)

        await self._until(aligned, 20.0, "turn to the yaw specification")

    async def _start_offboard(self, system, gains: PathGains, tasks) -> None:
        from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw

        self._offboard = OffboardAsync(system)
        self.follower = PathFollower(self.circle, gains)
        s = self.watch.pos
        await self._offboard.set_velocity_ned(
            VelocityNedYaw(float(s.vel_N_m_s[0]), float(s.vel_N_m_s[1]), float(s.vel_N_m_s[2]),
                           float(self.watch.euler_deg[2])))
        await self._offboard.start()
        self.event(f"offboard started: seed 004 law at {self.o.law_rate_hz:g} Hz (simulation time), "
                   f"velocity-loop lag {gains.velocity_lag_s:.2f} s")
        tasks.append(asyncio.create_task(self._law_loop()))

    async def _law_loop(self) -> None:
        from mavsdk.asyncio.plugins.offboard import VelocityNedYaw

        period = 1.0 / self.o.law_rate_hz
        next_t = -math.inf
        while not (self._done or self._done_law):
            s = await self.watch.wait_sample()
            if self._done_law:
                break
            if s.t_s < next_t:
                continue
            next_t = s.t_s + period
            sp = self.follower.update(s.t_s, s.pos_N_m, s.vel_N_m_s, math.radians(self.watch.euler_deg[2]))
            if sp is None:
                continue
            v = sp.vel_N_m_s
            await self._offboard.set_velocity_ned(
                VelocityNedYaw(float(v[0]), float(v[1]), float(v[2]), math.degrees(sp.yaw_rad)))

    async def _stop_offboard(self, decel_m_s2: float = 1.5) -> None:
        """Brake to a hover in offboard (a ramp at ``decel_m_s2``), then leave offboard.

        Leaving offboard at speed would hand the autopilot a position hold at 3 m/s, which
        it brakes much harder than this ramp.
        """
        from mavsdk.asyncio.plugins.offboard import VelocityNedYaw

        self._done_law = True
        f = getattr(self, "follower", None)
        if f is not None:
            self.result.follower_stats = {"updates": f.updates, "rejected": f.rejected,
                                          "restarts": f.restarts}
        v0 = self.watch.pos.vel_N_m_s.copy()
        v0[2] = 0.0
        yaw = float(self.watch.euler_deg[2])
        ramp_s = float(np.linalg.norm(v0)) / decel_m_s2
        t0 = self._t()
        while True:
            k = max(0.0, 1.0 - (self._t() - t0) / ramp_s) if ramp_s > 0 else 0.0
            await self._offboard.set_velocity_ned(
                VelocityNedYaw(float(k * v0[0]), float(k * v0[1]), 0.0, yaw))
            if self._t() - t0 > ramp_s + 1.0:
                break
            await self.watch.wait_sample()
        with contextlib.suppress(Exception):
            await self._offboard.stop()

    async def _inject_at(self, system, t_fail_s: float) -> None:
        from mavsdk.asyncio.plugins.failure import FailureAsync, FailureType, FailureUnit

        while self._t() < t_fail_s:
            await self.watch.wait_sample()
        ftype = {"off": FailureType.OFF, "stuck": FailureType.STUCK, "slow": FailureType.SLOW}[self.o.fail_type]
        self.event(f">>> injecting failure: motor {self.o.fail_motor} {self.o.fail_type}")
        t_cmd = self._t()
        failure = FailureAsync(system)
        try:
            await failure.inject(FailureUnit.SYSTEM_MOTOR, ftype, int(self.o.fail_motor))
        except Exception as e:  # the mission flies on; the report says the failure was refused
            self.event(f"failure injection refused: {e}")
            self.result.injected = {"motor": self.o.fail_motor, "type": self.o.fail_type,
                                    "commanded_s": t_cmd, "accepted": False, "error": str(e)}
            return
        self.result.injected = {"motor": self.o.fail_motor, "type": self.o.fail_type,
                                "commanded_s": t_cmd, "acked_s": self._t(), "accepted": True}
        self.result.timeline["fail_s"] = t_cmd
        self.event(f"failure injected (acked at {self._t():.2f} s)")

    def _landed(self) -> bool:
        return self.watch.landed_state == 1 or (self.watch.armed is False
                                                and -self.watch.pos.pos_N_m[2] < 0.5)


class _Lost(Exception):
    pass


def _mavsdk_errors() -> tuple[type[BaseException], ...]:
    from mavsdk.asyncio import MavsdkError

    return (MavsdkError,)


def _telemetry_tilt_deg(watch: VehicleWatch) -> float:
    """The tilt the telemetry's roll and pitch give (hexcore.scoring); NaN before any."""
    e = watch.euler_deg
    return float(tilt_from_euler_deg(e[0], e[1]))


def _companion_dict(watch: VehicleWatch) -> dict:
    c = watch.companion
    return {"seen": c.seen, "state": c.state_name, "failed_motors": c.failed_motors,
            "detection_s": None if c.detection_us is None else c.detection_us / 1e6,
            "failure_class": c.class_name, "strategy": c.strategy_name,
            "saturation": c.saturation}


# --------------------------------------------------------------------------- entry points
def run(args: argparse.Namespace) -> int:
    opts = validate(options_from_args(args))
    check_connect(opts.connect)
    if opts.report:
        make_output_dir(opts.report, "--report")  # now, not after the flight
    quiet_mavsdk_logs(opts.verbose)
    progress = Progress()
    mission_holder: list[CircleMission] = []
    wall0 = time.monotonic()

    async def main():
        m = CircleMission(opts, progress)
        mission_holder.append(m)
        return await m.run()

    result = asyncio.run(main())
    m = mission_holder[0]
    if opts.report:
        doc = write_mission_report(Path(opts.report), opts, m, time.monotonic() - wall0)
        s = doc.get("telemetry_scores")
        if s:
            progress.phase = "report"
            progress.event(m._t(), score_line(s))
    if result.outcome == "completed":
        return 0
    print(f"hexftc mission circle: {result.outcome}: {result.reason}", file=sys.stderr)
    return 1


def main(argv: list[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog="python -m mission.circle",
                                   description=__doc__.splitlines()[0])
    configure(parser)
    args = parser.parse_args(argv)
    return run_cli("mission circle", run, args)


if __name__ == "__main__":
    sys.exit(main())
