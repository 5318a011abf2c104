"""The boilerplate every MAVSDK mission script needs, written once.

- :func:`connect`: open the connection, wait for the autopilot, fail with a clear message
  (exit status 2 through the CLI) when nothing answers within the timeout.
- :func:`wait_until_ready`: wait for the health checks a takeoff needs (position, home,
  armable).
- :class:`VehicleWatch`: background tasks that keep the latest vehicle state with its
  *simulation* time stamp and collect status texts and the companion's status values, so
  the script itself reads top to bottom: connect, wait, arm, act, land.

Time: MAVSDK's own timeouts are wall-clock, but the plant may run faster than real time
(``hexftc plant --speed-factor N``). Everything a mission decides on (when to inject a
failure, how long to wait for a phase) uses the plant's simulation time, read from the
``time_boot_ms`` of ``LOCAL_POSITION_NED`` and ``ATTITUDE`` (the plant stamps them with its
simulation clock, as PX4 SITL does). MAVSDK's typed ``PositionVelocityNed`` carries no
time stamp, so those two messages are read through MAVSDK's ``mavlink_direct`` plugin;
everything else uses the typed plugins.

The plugins come from the native MAVSDK v4 binding (``mavsdk.asyncio``), never the gRPC
``mavsdk-grpc`` package.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from hexcore.errors import HexftcError
from hexcore.statustext import Assembler as StatusTextAssembler
from hexcore.wire import ftc_status as fs

DEFAULT_CONNECT = "udpin://0.0.0.0:14540"

#: MAVLink component id of the companion computer (MAV_COMP_ID_ONBOARD_COMPUTER).
COMPANION_COMPID = 191


class PlantUnreachable(HexftcError):
    """No autopilot answered on the connection within the timeout."""


class MissionAborted(HexftcError):
    """The vehicle or the link stopped doing what the mission needs (not a user error)."""


# --------------------------------------------------------------------------- logging
def quiet_mavsdk_logs(verbose: bool = False) -> None:
    """Route MAVSDK's C++ log lines: warnings and errors to stderr, the rest only if verbose."""
    from mavsdk.logging import LogLevel, log_subscribe

    def handler(level, message, _file, _line):
        if verbose or level >= LogLevel.WARN:
            print(f"mavsdk {level.name.lower()}: {message}", file=sys.stderr, flush=True)
        return True

    log_subscribe(handler)


# --------------------------------------------------------------------------- connection
async def connect(url: str = DEFAULT_CONNECT, timeout_s: float = 10.0):
    """Connect and wait for the first autopilot. Returns ``(mavsdk, system)``.

    The caller owns ``mavsdk`` and must ``destroy()`` it (or use ``async with``).
    """
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkConnectionError

    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    mavsdk = Mavsdk(config)
    try:
        await mavsdk.add_any_connection(url)
    except MavsdkConnectionError as e:
        mavsdk.destroy()
        raise PlantUnreachable(f"cannot open {url}: {e} (is the port in use?)") from None
    system = await mavsdk.first_autopilot(timeout_s=timeout_s)
    if system is None:
        mavsdk.destroy()
        raise PlantUnreachable(
            f"no autopilot heard on {url} within {timeout_s:g} s: is 'hexftc plant' running "
            "and sending its API link to this port?")
    return mavsdk, system


async def wait_until_ready(telemetry, timeout_s: float = 30.0) -> None:
    """Wait until the autopilot reports a position estimate, a home position and armable."""
    last = None

    async def _wait():
        nonlocal last
        async for health in telemetry.subscribe_health():
            last = health
            if health.is_global_position_ok and health.is_home_position_ok and health.is_armable:
                return

    try:
        async with asyncio.timeout(timeout_s):
            await _wait()
    except TimeoutError:
        missing = []
        if last is None:
            missing.append("no health report at all")
        else:
            if not last.is_global_position_ok:
                missing.append("global position")
            if not last.is_home_position_ok:
                missing.append("home position")
            if not last.is_armable:
                missing.append("armable")
        raise MissionAborted(f"vehicle not ready after {timeout_s:g} s: missing "
                             + ", ".join(missing)) from None


async def cancel_tasks(tasks, timeout_s: float = 3.0) -> None:
    """Cancel background tasks and wait (bounded) for them to finish."""
    tasks = [t for t in tasks if not t.done()]
    for t in tasks:
        t.cancel()
    if tasks:
        await asyncio.wait(tasks, timeout=timeout_s)


# --------------------------------------------------------------------------- state watch
@dataclass
class StateSample:
    t_s: float  # simulation time
    pos_N_m: np.ndarray
    vel_N_m_s: np.ndarray


@dataclass
class CompanionReport:
    """The companion's NAMED_VALUE status as last seen (forwarded by the plant)."""

    state: int | None = None
    failed_mask: int = 0
    detection_us: int | None = None
    failure_class: int | None = None
    strategy: int | None = None
    saturation: float | None = None
    nav: int | None = None
    reengagements: int = 0  # FTC_REENG: override asked for again after the plant released it
    seen: bool = False

    @property
    def failed_motors(self) -> list[int]:
        return [i + 1 for i in range(32) if self.failed_mask >> i & 1]

    @property
    def state_name(self) -> str:
        return "unknown" if self.state is None else fs.STATE_NAMES.get(self.state, str(self.state))

    @property
    def class_name(self) -> str:
        return "" if self.failure_class is None else fs.CLASS_NAMES.get(self.failure_class,
                                                                        str(self.failure_class))

    @property
    def strategy_name(self) -> str:
        return "" if self.strategy is None else fs.STRATEGY_NAMES.get(self.strategy, str(self.strategy))

    @property
    def nav_name(self) -> str:
        return "unknown" if self.nav is None else fs.NAV_NAMES.get(self.nav, str(self.nav))


@dataclass
class VehicleWatch:
    """Latest state with simulation time, fed by background tasks (``start()``).

    ``on_sample`` callbacks run for every new position sample (the offboard follower uses
    it); ``texts`` collects every STATUSTEXT as ``(t_s, severity, source, text)``.
    """

    system: object
    position_rate_hz: float = 50.0
    pos: StateSample | None = None
    euler_deg: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    t_s: float = math.nan
    wall_of_last: float = math.nan
    texts: list = field(default_factory=list)
    companion: CompanionReport = field(default_factory=CompanionReport)
    track: list = field(default_factory=list)  # (t, n, e, d, vn, ve, vd, roll, pitch, yaw)
    rejected: int = 0
    mav_type: int | None = None  # from the autopilot's HEARTBEAT
    system_status: int | None = None  # MAV_STATE (6 = EMERGENCY)
    armed: bool | None = None
    landed_state: int | None = None  # MAV_LANDED_STATE (1 on ground, 2 in air, 4 landing)

    def __post_init__(self):
        self._tasks: list[asyncio.Task] = []
        self._waiters: list[asyncio.Future] = []
        self._heartbeat = asyncio.Event()
        self._listeners = []
        self._text_listeners = []
        self._assembler = StatusTextAssembler()

    # -- lifecycle
    async def start(self) -> None:
        from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        self._direct = MavlinkDirectAsync(self.system)
        self._telemetry = TelemetryAsync(self.system)
        with contextlib.suppress(Exception):  # rates are a request, not a requirement
            await self._telemetry.set_rate_position_velocity_ned(self.position_rate_hz)
        for coro in (self._watch_position(), self._watch_attitude(), self._watch_texts(),
                     self._watch_named_int(), self._watch_named_float(),
                     self._watch_heartbeat(), self._watch_landed()):
            self._tasks.append(asyncio.create_task(coro))

    async def stop(self) -> None:
        await cancel_tasks(self._tasks)
        self._tasks.clear()

    def on_sample(self, fn) -> None:
        self._listeners.append(fn)

    def on_text(self, fn) -> None:
        self._text_listeners.append(fn)

    # -- waiting in simulation time
    async def wait_sample(self, stall_s: float = 5.0) -> StateSample:
        """The next position sample; raises MissionAborted when none comes for ``stall_s``."""
        fut = asyncio.get_running_loop().create_future()
        self._waiters.append(fut)
        try:
            # asyncio.timeout, not wait_for: in 3.11 wait_for can swallow a cancellation that
            # races with the future completing, which leaves a cancelled task running.
            async with asyncio.timeout(stall_s):
                return await fut
        except TimeoutError:
            raise MissionAborted(f"no telemetry from the vehicle for {stall_s:g} s "
                                 "(wall clock): plant stopped or link lost") from None
        finally:
            with contextlib.suppress(ValueError):
                self._waiters.remove(fut)

    async def heartbeat_type(self, timeout_s: float = 5.0) -> int | None:
        """MAV_TYPE of the autopilot's heartbeat (None if none arrives in time)."""
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(timeout_s):
                await self._heartbeat.wait()
        return self.mav_type

    async def sleep_sim(self, duration_s: float, stall_s: float = 5.0) -> None:
        """Sleep ``duration_s`` of simulation time."""
        if self.pos is None:
            await self.wait_sample(stall_s)
        end = self.t_s + duration_s
        while self.t_s < end:
            await self.wait_sample(stall_s)

    # -- readers
    @staticmethod
    def _fields(msg) -> dict | None:
        try:
            return json.loads(msg.fields_json)
        except (ValueError, TypeError):
            return None

    def _time(self, f: dict) -> float | None:
        ms = f.get("time_boot_ms")
        if not isinstance(ms, (int, float)) or not math.isfinite(ms):
            return None
        return ms / 1000.0

    async def _watch_position(self):
        async for msg in self._direct.subscribe_message("LOCAL_POSITION_NED"):
            if msg.system_id != 1 or msg.component_id != 1:
                continue
            f = self._fields(msg)
            t = self._time(f) if f else None
            try:
                p = np.array([f["x"], f["y"], f["z"]], dtype=float)
                v = np.array([f["vx"], f["vy"], f["vz"]], dtype=float)
            except (KeyError, TypeError, ValueError):
                p = v = None
            if (t is None or p is None or not np.all(np.isfinite(p))
                    or not np.all(np.isfinite(v))
                    or (self.pos is not None and t <= self.pos.t_s)):
                self.rejected += 1
                continue
            self.pos = StateSample(t, p, v)
            self.t_s = t
            self.wall_of_last = time.monotonic()
            e = self.euler_deg
            self.track.append((t, *p, *v, *e))
            for fn in self._listeners:
                fn(self.pos)
            waiters, self._waiters = self._waiters, []
            for fut in waiters:
                if not fut.done():
                    fut.set_result(self.pos)

    async def _watch_attitude(self):
        async for msg in self._direct.subscribe_message("ATTITUDE"):
            if msg.system_id != 1 or msg.component_id != 1:
                continue
            f = self._fields(msg)
            try:
                e = np.degrees([f["roll"], f["pitch"], f["yaw"]])
            except (KeyError, TypeError, ValueError):
                self.rejected += 1
                continue
            if np.all(np.isfinite(e)):
                self.euler_deg = np.asarray(e, dtype=float)

    async def _watch_texts(self):
        async for msg in self._direct.subscribe_message("STATUSTEXT"):
            f = self._fields(msg)
            if not f:
                continue
            try:
                severity, msg_id, seq = (int(f.get(k, d)) for k, d in
                                         (("severity", 6), ("id", 0), ("chunk_seq", 0)))
            except (TypeError, ValueError):
                self.rejected += 1
                continue
            # MAVLink 2 long texts arrive in chunks (same id): one text once its last came
            done = self._assembler.add((msg.system_id, msg.component_id), severity,
                                       str(f.get("text", "")), msg_id, seq)
            src = "companion" if msg.component_id == COMPANION_COMPID else "autopilot"
            for sev, text in done:
                item = (self.t_s, sev, src, text)
                self.texts.append(item)
                for fn in self._text_listeners:
                    fn(item)

    async def _watch_named_int(self):
        async for msg in self._direct.subscribe_message("NAMED_VALUE_INT"):
            f = self._fields(msg)
            name = str(f.get("name", "")).rstrip("\x00") if f else ""
            if not name.startswith(fs.PREFIX):
                continue
            value = f.get("value")
            if not isinstance(value, int):
                continue
            c = self.companion
            c.seen = True
            if name == fs.NAME_STATE:
                c.state = value
            elif name == fs.NAME_FAILED:
                c.failed_mask = value & 0xFFFFFFFF
            elif name == fs.NAME_DET_US:
                c.detection_us = value if value >= 0 else None
            elif name == fs.NAME_CLASS:
                c.failure_class = value
            elif name == fs.NAME_STRATEGY:
                c.strategy = value
            elif name == fs.NAME_NAV:
                c.nav = value
            elif name == fs.NAME_REENGAGEMENTS:
                c.reengagements = value

    async def _watch_named_float(self):
        async for msg in self._direct.subscribe_message("NAMED_VALUE_FLOAT"):
            f = self._fields(msg)
            if f and str(f.get("name", "")).rstrip("\x00") == fs.NAME_SATURATION:
                val = f.get("value")
                if isinstance(val, (int, float)) and math.isfinite(val):
                    self.companion.saturation = float(val)

    async def _watch_heartbeat(self):
        async for msg in self._direct.subscribe_message("HEARTBEAT"):
            if msg.system_id != 1 or msg.component_id != 1:
                continue
            f = self._fields(msg)
            if not f:
                continue
            with contextlib.suppress(KeyError, TypeError, ValueError):
                self.mav_type = int(f["type"])
                self.system_status = int(f["system_status"])
                self.armed = bool(int(f["base_mode"]) & 0x80)  # MAV_MODE_FLAG_SAFETY_ARMED
                self._heartbeat.set()

    async def _watch_landed(self):
        async for msg in self._direct.subscribe_message("EXTENDED_SYS_STATE"):
            if msg.system_id != 1 or msg.component_id != 1:
                continue
            f = self._fields(msg)
            with contextlib.suppress(KeyError, TypeError, ValueError):
                self.landed_state = int(f["landed_state"])
