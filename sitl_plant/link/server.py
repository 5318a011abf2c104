"""The plant's MAVLink server: one single-threaded loop around a Vehicle.

Each turn of the loop either advances the vehicle one control tick (when the pacer says the
tick is due and the lockstep gate is open) or waits in ``select`` on the three non-blocking
sockets until the next deadline. A tick:

1. ``vehicle.tick()`` -> SensorFrame;
2. the companion gets the tick's frames in one datagram (signed when signing is on), and the
   lockstep gate starts waiting for its answer;
3. GCS and API links get whatever telemetry streams are due, MISSION_ITEM_REACHED /
   MISSION_CURRENT changes, the vehicle's STATUSTEXTs, and a HEARTBEAT on any mode or arming
   change; parameter lists and mission retries make progress;
4. the truth log and the tlog are written.

Incoming datagrams are split into checked frames (:mod:`hexcore.mavframe`), the companion
link's frames are authenticated (:mod:`sitl_plant.link.signing`), then decoded with
pymavlink and dispatched. Bad input is counted by link and reason, never raised.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hexcore.errors import SimulationError
from hexcore.frames import euler_from_quat
from hexcore.mavframe import split_frames
from hexcore.realtime import LOCKSTEP_SPIN_S, wait_readable
from hexcore.statustext import Chunker as StatusTextChunker
from hexcore.wire import ftc_status
from hexcore.wire.engagement import NAME as _OVR_NAME
from hexcore.wire.engagement import encode_since
from hexcore.wire.payload import decode_checked, layout
from hexcore.wire.signing import RejectionWatch
from sitl_plant.geofence import Geofence, Zone
from sitl_plant.link.commands import CommandArgs, CommandDispatcher, result_name
from sitl_plant.link.companion import (
    OverrideGuard,
    decode_controls,
    encode_sensor_frame,
)
from sitl_plant.link.mav import (
    COMPANION_COMPID,
    COMPANION_SYSID,
    PLANT_COMPID,
    PLANT_SYSID,
    mavlink,
    new_codec,
)
from sitl_plant.link.mission import GLOBAL_FRAMES, MissionProtocol, WireItem, height_above_home
from sitl_plant.link.pacing import LockstepGate, Pacer
from sitl_plant.link.params import ParamProtocol
from sitl_plant.link.signing import SigningGuard
from sitl_plant.link.telemetry import (
    STREAMABLE,
    StreamSchedule,
    TelemetryBuilder,
    actuator_output_status,
    position_target_local_ned,
)
from sitl_plant.link.tlog import TlogWriter
from sitl_plant.link.transport import Addr, UdpLink
from sitl_plant.link.truthlog import TruthLogWriter

__all__ = ["ServerConfig", "PlantServer", "COMPANION_RATES_HZ"]

M = mavlink
ID_SACT = M.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET
ID_NVI = M.MAVLINK_MSG_ID_NAMED_VALUE_INT
_NVI = layout(ID_NVI)  # time_boot_ms, value, name[10] (wire order)
FAILED_RESULT = M.MAV_RESULT_FAILED

#: Low-rate messages on the companion link (Hz, simulation time), besides the per-tick ones.
COMPANION_RATES_HZ = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: 5.0,
}
OVR_SINCE_NAME = _OVR_NAME.encode()
#: simulation time without an authenticated companion frame after which the next one is
#: logged as ``companion_resumed`` (12 ticks: the companion answers every tick)
COMPANION_SILENCE_EVENT_US = 50_000
#: Companion messages the plant forwards to the GCS and API links (signature stripped).
FORWARDED = {"STATUSTEXT", "NAMED_VALUE_INT", "NAMED_VALUE_FLOAT"}
_REJECT_KEYS = ("garbage", "truncated", "unknown_id", "bad_crc", "bad_flags", "unsigned",
                "bad_signature", "replayed", "old_timestamp", "wrong_source", "wrong_target",
                "wrong_group", "bad_values", "own_id", "bad_setpoint", "not_for_us",
                "override_wrong_link", "decode_error", "handler_error")
_EVENT_ECHO = {"fault", "sensor_fault", "crash", "touchdown", "takeoff", "override_engaged",
               "override_released", "override_timeout"}


@dataclass
class ServerConfig:
    gcs_peer: Addr | None = ("127.0.0.1", 14550)
    api_peer: Addr | None = ("127.0.0.1", 14540)
    # (host, port) of a peer whose name does not resolve yet (a container not started yet):
    # the link retries once a second, as PX4 keeps sending to an absent partner
    gcs_peer_name: tuple[str, int] | None = None
    api_peer_name: tuple[str, int] | None = None
    companion_bind: Addr = ("0.0.0.0", 14560)
    local_bind_host: str = "0.0.0.0"
    # local UDP ports of the GCS and API links (0 = any free port); hexftc plant binds fixed
    # ones, as PX4 SITL does (18570 and 14580 for instance 0), so a second plant on the same
    # links fails at start instead of talking to the same GCS and MAVSDK client
    gcs_local_port: int = 0
    api_local_port: int = 0
    companion: bool = True  # False: no companion link at all (no key and no --no-signing)
    signing_key: bytes | None = None  # None: companion link unsigned (--no-signing)
    companion_link_id: int = 0  # link id of the plant's outgoing signed frames
    lockstep: bool = False
    speed_factor: float = 1.0  # 0 = unpaced
    lockstep_timeout_s: float = 0.5
    # lockstep: wall seconds simulation time is held at its start until the companion is
    # heard (0 = start at once and run free until it is); then it runs free, as before
    lockstep_wait_s: float = 60.0
    companion_alive_s: float = 1.0
    tlog_path: str | None = None
    truth_log_dir: str | None = None
    max_datagram: int = 1400
    report_period_s: float = 10.0  # simulation time between rejection reports on GCS
    stop_at_s: float | None = None  # stop when simulation time reaches this
    # re-raise an exception caught at the per-frame boundary instead of only counting it
    # (the test suite sets HEXFTC_STRICT=1: a caught exception is a bug, never hidden)
    strict: bool = field(default_factory=lambda: os.environ.get("HEXFTC_STRICT") == "1")
    log: Callable[[str], None] = field(default=lambda s: print(s, file=sys.stderr, flush=True))
    # warnings that must reach a user even with -q (a companion stream rejected for > 1 s)
    warn: Callable[[str], None] = field(default=lambda s: print(s, file=sys.stderr, flush=True))


class PlantServer:
    def __init__(self, vehicle, airframe, cfg: ServerConfig, *,
                 clock: Callable[[], float] = time.monotonic,
                 unix_clock: Callable[[], float] = time.time):
        self.vehicle = vehicle
        self.airframe = airframe
        self.cfg = cfg
        self.clock = clock
        self.start_unix_us = int(unix_clock() * 1e6) - int(vehicle.time_us)
        self.log = cfg.log
        self.counters: Counter = Counter()
        self._stop = False

        tlog_links = ("gcs", "api", "companion") if cfg.companion else ("gcs", "api")
        self.tlog = (TlogWriter(cfg.tlog_path, self.start_unix_us, links=tlog_links)
                     if cfg.tlog_path else None)
        self.truthlog = (TruthLogWriter(cfg.truth_log_dir, airframe.n_rotors)
                         if cfg.truth_log_dir else None)
        now_us = lambda: int(self.vehicle.time_us)  # noqa: E731
        self.signer = (SigningGuard(cfg.signing_key, cfg.companion_link_id)
                       if cfg.signing_key is not None else None)
        self.reject_watch = RejectionWatch("companion")
        mk = dict(tlog=self.tlog, now_us=now_us, max_datagram=cfg.max_datagram)
        links = []
        try:
            self.gcs = UdpLink("gcs", (cfg.local_bind_host, cfg.gcs_local_port), cfg.gcs_peer,
                               peer_name=cfg.gcs_peer_name, **mk)
            links.append(self.gcs)
            self.api = UdpLink("api", (cfg.local_bind_host, cfg.api_local_port), cfg.api_peer,
                               peer_name=cfg.api_peer_name, **mk)
            links.append(self.api)
            self.companion = None
            if cfg.companion:
                self.companion = UdpLink("companion", cfg.companion_bind, None,
                                         signer=self.signer, **mk)
                links.append(self.companion)
        except Exception:
            for link in links:
                link.close()
            self._close_logs()
            raise
        self.links = links
        self.ground_links = [self.gcs, self.api]
        self._by_fd = {link.fileno(): link for link in self.links}
        self._decoders = {link.name: new_codec() for link in self.links}

        mav_type = {4: M.MAV_TYPE_QUADROTOR, 6: M.MAV_TYPE_HEXAROTOR,
                    8: M.MAV_TYPE_OCTOROTOR}.get(airframe.n_rotors, M.MAV_TYPE_GENERIC)
        self.telemetry = TelemetryBuilder(vehicle, airframe, self.start_unix_us, mav_type)
        self.streams = {self.gcs.name: StreamSchedule(), self.api.name: StreamSchedule()}
        if self.companion is not None:
            self.streams[self.companion.name] = StreamSchedule(COMPANION_RATES_HZ)
        self.params = ParamProtocol(vehicle.params, self._send, self._broadcast,
                                    self._statustext_to)
        self.mission = MissionProtocol(self._commit_mission, self._send, self._statustext_to,
                                       altitudes=self._mission_altitudes)
        self.commands = CommandDispatcher(self)
        self.override_guard = OverrideGuard(airframe.n_rotors)
        self.pacer = Pacer(cfg.speed_factor, clock)
        self.gate = LockstepGate(cfg.lockstep, clock, cfg.companion_alive_s,
                                 cfg.lockstep_timeout_s)

        self.frame = None
        self._companion_rx_us = -1  # simulation time of the last authenticated companion frame
        self._mode_key = None
        self._mission_seq = None
        self._events_seen = 0
        self._home_key = None
        # wall time each recent tick's datagram went out (10 s of ticks), for the latency of
        # the companion's first answer to it; answers to older or unknown ticks are counted
        self._sent_at: dict[int, float] = {}
        self._sent_order: deque[int] = deque()
        self.latencies_s: list[float] = []
        self._last_report_us = 0
        self._reported_rejects: Counter = Counter()
        self._statustext_chunker = StatusTextChunker()
        self._warned: dict[tuple[str, str], int] = {}
        self._cpu0 = time.process_time()
        self.ticks = 0

    # ------------------------------------------------------------------ public
    def stop(self) -> None:
        self._stop = True

    @property
    def stopping(self) -> bool:
        return self._stop

    def is_companion_link(self, link) -> bool:
        return link is self.companion

    def projection(self):
        return self.telemetry.proj

    def ready_line(self) -> str:
        if self.companion is None:
            comp = "companion off (give --signing-key PATH, or --no-signing)"
        else:
            c = self.companion.local
            sign = (f"signed, link_id {self.cfg.companion_link_id}" if self.signer is not None
                    else "UNSIGNED (--no-signing)")
            comp = f"companion udp {c[0]}:{c[1]} ({sign})"
        speed = "unpaced" if self.cfg.speed_factor == 0 else f"{self.cfg.speed_factor:g}x"

        def peer(addr, name):
            if addr is not None:
                return f"{addr[0]}:{addr[1]}"
            return f"{name[0]}:{name[1]} (not resolvable yet, retrying)"

        return (f"hexftc plant ready: sysid {PLANT_SYSID}, "
                f"api udp {peer(self.cfg.api_peer, self.cfg.api_peer_name)}, "
                f"gcs udp {peer(self.cfg.gcs_peer, self.cfg.gcs_peer_name)}, "
                f"{comp}, "
                f"lockstep {'on' if self.cfg.lockstep else 'off'}, speed {speed}, "
                f"airframe {self.airframe.name}")

    def run(self) -> dict:
        """Serve until :meth:`stop` (or ``stop_at_s``). Returns the summary."""
        v = self.vehicle
        tick_us = int(round(v.tick_dt_s * 1e6))
        stop_at_us = (int(self.cfg.stop_at_s * 1e6) if self.cfg.stop_at_s is not None
                      else None)
        fds = list(self._by_fd)
        try:
            self._await_companion(fds)
            self.pacer.start(v.time_us)
            next_us = int(v.time_us) + tick_us
            self._cpu0 = time.process_time()
            while not self._stop:
                if stop_at_us is not None and v.time_us >= stop_at_us:
                    break
                now = self.clock()
                if self.gate.is_open(now):
                    due = self.pacer.due_at(next_us)
                    if now >= due:
                        if v.override_engaged or not self.pacer.unpaced:
                            # hear the links before every tick, also between the ticks of
                            # a catch-up burst: while the companion flies (and never sprint
                            # far, catch_up_limit_s), and paced whatever the engagement. A
                            # burst after the override timed out once ran 12 ticks without
                            # reading the companion's engagement request (stress flight 12)
                            self._service(fds, 0.0)
                        self.pacer.check_lag(next_us, now, self.catch_up_limit_s())
                        try:
                            self.tick()
                        except SimulationError:  # say it on every link, then stop (the
                            # CLI prints the reason as its one error line)
                            self._statustext(M.MAV_SEVERITY_EMERGENCY,
                                             "Simulation diverged: plant stopped", self.links)
                            raise
                        next_us = int(v.time_us) + tick_us
                        if self.pacer.unpaced and self.gate.awaiting_us is None:
                            self._service(fds, 0.0)  # free-running: still hear the links
                        continue
                    timeout = due - now
                    spin = 0.0
                else:
                    timeout = self.gate.wait_deadline() - now
                    # awaiting the companion's answer in an unpaced lockstep: it comes in
                    # well under a millisecond, poll for it before sleeping (hexcore.realtime)
                    spin = LOCKSTEP_SPIN_S if self.pacer.unpaced else 0.0
                self._service(fds, min(max(timeout, 0.0), 0.05), spin)
        finally:
            summary = self.summary()
            self.close()
        return summary

    def _await_companion(self, fds) -> None:
        """In lockstep, hold simulation time at its start until the companion is heard.

        Lockstep paces the plant to the companion's answers, but only once there is a
        companion: until its first heartbeat arrives the gate is open. Unheld, an unpaced
        plant (``--speed-factor 0``) ran seconds of simulation before a companion started
        just before it was heard (its heartbeat every 0.2 s, later on a loaded machine), so a
        fault at a fixed simulation time could come before its EKF had converged. PX4's
        Gazebo plugin holds the world the same way until PX4 has connected. After
        ``lockstep_wait_s`` of wall time without a companion the plant runs free (counted as
        ``start_wait_timeouts``), and a companion heard later is paced to as before."""
        cfg = self.cfg
        if not (cfg.lockstep and self.companion is not None and cfg.lockstep_wait_s > 0):
            return
        t0 = self.clock()
        self.log(f"hexftc plant: lockstep: simulation time starts when the companion is "
                 f"heard (waiting up to {cfg.lockstep_wait_s:g} s)")
        note_at = t0 + 10.0
        while not self._stop and not self.gate.companion_alive():
            now = self.clock()
            if now - t0 >= cfg.lockstep_wait_s:
                self.gate.counters["start_wait_timeouts"] += 1
                cfg.warn(f"hexftc plant: lockstep: no companion heard in "
                         f"{cfg.lockstep_wait_s:g} s; simulation time runs free until one is")
                return
            if now >= note_at:
                note_at += 10.0
                self.log(f"hexftc plant: lockstep: still waiting for the companion "
                         f"({now - t0:.0f} s)")
            self._service(fds, 0.05)
        if not self._stop:
            self.gate.counters["start_wait_ms"] = int(round((self.clock() - t0) * 1e3))

    def catch_up_limit_s(self) -> float | None:
        """How far (wall s) the pacer may catch up after a stall: its own bound (0.2 s)
        unless the override is engaged, then a quarter of ``COM_OVR_LOSS_T`` of simulation
        time. The watchdog counts simulation time without a valid answer; ticks in a burst
        come faster than any companion answers, so a longer burst after the plant was
        descheduled would look like a silent companion (issue 10). Re-anchoring instead
        counts a pacer slip: simulation time then runs slower than asked, as reported."""
        v = self.vehicle
        if not v.override_engaged or self.pacer.unpaced:
            return None
        return 0.25 * float(v.params.get("COM_OVR_LOSS_T")) / self.pacer.speed

    def close(self) -> None:
        for link in self.links:
            try:
                link.flush()
            except OSError:
                pass
            link.close()
        self._close_logs()

    def _close_logs(self) -> None:
        if self.tlog is not None:
            self.tlog.close()
        if self.truthlog is not None:
            self.truthlog.close()

    # ------------------------------------------------------------------ the tick
    def tick(self) -> None:
        """Advance the vehicle one control tick and send what that tick produces."""
        v = self.vehicle
        frame = v.tick()
        self.frame = frame
        self.ticks += 1
        tb = self.telemetry
        tb.update(frame)
        now_us = int(v.time_us)

        # mode/arming change -> HEARTBEAT now on every link (MAVSDK watches it for OFFBOARD)
        key = (tuple(v.mode), bool(v.armed))
        if key != self._mode_key:
            self._mode_key = key
            for s in self.streams.values():
                s.trigger(M.MAVLINK_MSG_ID_HEARTBEAT, now_us)
        h = v.home
        hkey = (h.lat_deg, h.lon_deg, h.alt_m)
        if hkey != self._home_key:
            self._home_key = hkey
            for s in self.streams.values():
                s.trigger(M.MAVLINK_MSG_ID_HOME_POSITION, now_us)

        # companion: the whole tick in one datagram
        comp = self.companion
        if comp is not None and comp.peer is not None:
            per_tick = encode_sensor_frame(frame)
            per_tick.append(actuator_output_status(frame, now_us))
            # engagement as explicit state, every tick (hexcore.wire.engagement)
            per_tick.append((ID_NVI, _NVI.pack(
                tb.time_boot_ms, encode_since(frame.override_engaged, frame.override_since_us),
                OVR_SINCE_NAME)))
            per_tick.append(position_target_local_ned(frame, tb.time_boot_ms))
            comp.queue_payloads(per_tick)  # signed in one batch
            for mid in self.streams[comp.name].due(now_us):
                # the companion's HOME_POSITION is the local frame's origin (never moves)
                m = (tb.origin_position() if mid == M.MAVLINK_MSG_ID_HOME_POSITION
                     else tb.build(mid))
                if m is not None:
                    comp.queue_msg(m)
            comp.flush()
            t_sent = self.clock()
            tk = int(frame.time_us)
            self._sent_at[tk] = t_sent
            self._sent_order.append(tk)
            if len(self._sent_order) > 2500:
                self._sent_at.pop(self._sent_order.popleft(), None)
            self.gate.sent(int(frame.time_us), t_sent)

        # GCS / API telemetry
        for link in self.ground_links:
            for mid in self.streams[link.name].due(now_us):
                if mid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
                    m = tb.mission_current(len(self.mission.items))
                else:
                    m = tb.build(mid)
                if m is not None:
                    link.queue_msg(m)

        # mission progress
        reached = v.mission_reached
        for seq in reached:
            self._broadcast_ground(M.MAVLink_mission_item_reached_message(int(seq)))
        cur = (int(getattr(v, "mission_current", 0) or 0),
               bool(getattr(v, "mission_finished", False)), tuple(v.mode))
        if cur != self._mission_seq or reached:
            self._mission_seq = cur
            self._broadcast_ground(tb.mission_current(len(self.mission.items)))

        # status texts and events
        for sev, text in v.pop_statustexts():
            self._statustext(int(sev), str(text), self.links)
        events = v.events
        for ev in events[self._events_seen:]:
            if self.truthlog is not None:
                self.truthlog.event(ev)
            if ev.kind in _EVENT_ECHO:
                self.log(f"hexftc plant: t={ev.time_us * 1e-6:.3f} s {ev.kind} "
                         f"{_fmt_data(ev.data)}".rstrip())
        self._events_seen = len(events)
        if now_us - self._last_report_us >= self.cfg.report_period_s * 1e6:
            self._last_report_us = now_us
            self._report_rejections()

        self.params.poll()
        self.mission.poll(self.clock())
        for link in self.ground_links:
            link.flush()
        if comp is not None and comp.pending:
            comp.flush()
        if self.truthlog is not None and self.truthlog.due(now_us):
            self.truthlog.maybe_write(v.truth, frame)

    # ------------------------------------------------------------------ input
    def service(self, timeout: float = 0.0) -> None:
        """Handle whatever arrives within ``timeout`` seconds (used by run() and tests)."""
        self._service(list(self._by_fd), timeout)

    def _service(self, fds, timeout: float, spin_s: float = 0.0) -> None:
        try:
            r = wait_readable(fds, timeout, spin_s)
        except InterruptedError:
            return
        if not r:
            return
        for fd in r:
            link = self._by_fd[fd]
            for data, addr in link.recv_all():
                self._datagram(link, data, addr)
        for link in self.links:
            if link.pending:
                link.flush()

    def _datagram(self, link: UdpLink, data: bytes, addr) -> None:
        frames = split_frames(data, link.counters)
        is_comp = link is self.companion and link is not None
        dec = self._decoders[link.name]
        for f in frames:
            if is_comp:
                if self.signer is not None:
                    reason = self.signer.check(f)
                    if reason is not None:
                        link.counters[reason] += 1
                        self._signing_report(self.reject_watch.rejected(reason, self.clock()),
                                             M.MAV_SEVERITY_WARNING)
                        continue
                    self._signing_report(self.reject_watch.accepted(self.clock()),
                                         M.MAV_SEVERITY_NOTICE)
                if f.sysid != COMPANION_SYSID or f.compid != COMPANION_COMPID:
                    link.counters["wrong_source"] += 1
                    continue
                # only an authenticated frame may (re)direct where sensor data goes
                if link.peer != addr:
                    self.counters["companion_connects"] += 1
                    self.log(f"hexftc plant: t={self.vehicle.time_us * 1e-6:.3f} s companion "
                             f"connected from {addr[0]}:{addr[1]}")
                link.peer = addr
                self.gate.companion_seen()
                t_us = int(self.vehicle.time_us)
                if (self._companion_rx_us >= 0
                        and t_us - self._companion_rx_us >= COMPANION_SILENCE_EVENT_US):
                    # heard again after a silence (a stalled or restarted companion): when it
                    # really ran again, which the watchdog's own events do not say
                    self.vehicle.record_event("companion_resumed",
                                              silent_s=(t_us - self._companion_rx_us) * 1e-6)
                self._companion_rx_us = t_us
            elif f.sysid == PLANT_SYSID and f.compid == PLANT_COMPID:
                link.counters["own_id"] += 1
                continue
            try:
                if f.msgid == ID_SACT and f.v2:
                    msg = decode_checked(f.buf)  # the per-tick answer: no pymavlink decode
                else:
                    msg = dec.decode(bytearray(f.buf))
            except Exception:  # pymavlink raises its own MAVError and struct errors
                link.counters["decode_error"] += 1
                continue
            if self.tlog is not None:
                self.tlog.write(int(self.vehicle.time_us), f.buf, link.name)
            link.counters["rx_frames"] += 1
            try:
                self._handle(msg, link, f)
            except Exception as e:
                # the one exception boundary per incoming frame: log, count, keep flying.
                # A caught exception is a bug (every handler validates before it acts):
                # under HEXFTC_STRICT=1 (the test suite) it is raised, never hidden.
                self._handler_error(link, msg.get_type(), e)

    def _signing_report(self, text: str | None, severity: int) -> None:
        """A companion stream rejected by the signature check for more than a second (or
        accepted again after that): STATUSTEXT on every link and a line on stderr."""
        if text is None:
            return
        self.counters["signing_warnings" if severity == M.MAV_SEVERITY_WARNING
                      else "signing_recovered"] += 1
        self.cfg.warn(f"hexftc plant: {text}")
        self._statustext(severity, text, self.links)

    def _handler_error(self, link, what: str, e: BaseException) -> None:
        link.counters["handler_error"] += 1
        self.counters["handler_errors"] += 1
        self.log(f"hexftc plant: {link.name}: internal error handling {what}: "
                 f"{type(e).__name__}: {e} (please report; the frame was dropped)")
        if self.cfg.strict:
            raise

    def _for_us(self, msg, link) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if ts not in (0, PLANT_SYSID) or tc not in (0, PLANT_COMPID):
            link.counters["not_for_us"] += 1
            return False
        return True

    def _handle(self, msg, link: UdpLink, frame) -> None:
        t = msg.get_type()
        if t == "HEARTBEAT":
            link.counters["heartbeats"] += 1
            return
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_us(msg, link):
                self._command(msg, link)
            return
        if t == "SET_ACTUATOR_CONTROL_TARGET":
            self._override(msg, link)
            return
        if t.startswith("PARAM_"):
            if self._for_us(msg, link):
                self.params.handle(msg, link)
            return
        if t.startswith("MISSION_"):
            if t == "MISSION_SET_CURRENT":
                if self._for_us(msg, link):
                    result, reason = self.set_mission_current(int(msg.seq))
                    if result != M.MAV_RESULT_ACCEPTED and reason:
                        link.counters["mission_refused"] += 1
                        self._statustext_to(M.MAV_SEVERITY_WARNING, reason, link)
                return
            if self._for_us(msg, link):
                self.mission.handle(msg, link, self.clock())
            return
        if t in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            if self._for_us(msg, link):
                self._offboard(msg, link)
            return
        if t == "SET_ATTITUDE_TARGET":
            if self._for_us(msg, link):
                self._attitude_target(msg, link)
            return
        if t == "FOLLOW_TARGET":
            if not is_companion(link, self.companion):
                self._follow_target(msg, link)
            return
        if t == "FILE_TRANSFER_PROTOCOL":
            if msg.target_system in (0, PLANT_SYSID) and msg.target_component in (0, PLANT_COMPID):
                self._ftp_nak(msg, link)
            return
        if t == "TIMESYNC":
            if msg.tc1 == 0:
                self._send(link, M.MAVLink_timesync_message(int(self.vehicle.time_us) * 1000,
                                                            msg.ts1))
            return
        if t == "PING":
            if msg.target_system == 0 and msg.target_component == 0:
                self._send(link, M.MAVLink_ping_message(msg.time_usec, msg.seq,
                                                        msg.get_srcSystem(),
                                                        msg.get_srcComponent()))
            return
        if t in FORWARDED and is_companion(link, self.companion):
            raw = frame.unsigned()
            for g in self.ground_links:
                g.queue_forwarded(raw)
            self._companion_status(msg)
            return
        link.counters[f"ignored_{t}"] += 1

    def _ftp_nak(self, msg, link) -> None:
        """MAVLink FTP is not implemented (and AUTOPILOT_VERSION does not advertise it): every
        request is answered at once with NAK UnknownCommand, so a client that tries anyway
        (MAVProxy's ftp module) gives up immediately instead of timing out."""
        req = bytes(msg.payload)
        if len(req) < 12:
            return
        seq = int.from_bytes(req[0:2], "little")
        opcode = req[3]
        if opcode in (128, 129):  # an ACK/NAK, not a request
            return
        link.counters["ftp_refused"] += 1
        payload = bytearray(251)
        payload[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        payload[2] = req[2]  # session
        payload[3] = 129  # NAK
        payload[4] = 1  # size
        payload[5] = opcode  # req_opcode
        payload[12] = 7  # MAV_FTP_ERR_UNKNOWNCOMMAND
        self._send(link, M.MAVLink_file_transfer_protocol_message(
            0, msg.get_srcSystem(), msg.get_srcComponent(), bytes(payload)))

    # ------------------------------------------------------------------ commands
    def _command(self, msg, link: UdpLink) -> None:
        args = CommandArgs.from_msg(msg)
        try:
            result, reason = self.commands.dispatch(args, link)
        except Exception as e:
            # a bug, not bad input (dispatch answers bad input itself): still exactly one
            # ACK, with no Python text in it
            result, reason = FAILED_RESULT, f"command {args.command}: internal error"
            try:
                self._handler_error(link, f"command {args.command}", e)
            finally:
                self._send(link, M.MAVLink_command_ack_message(
                    args.command, int(result), 0, 0, args.src_system, args.src_component))
            return
        self.counters[f"cmd_{args.command}_{result_name(result)}"] += 1
        self._send(link, M.MAVLink_command_ack_message(
            args.command, int(result), 0, 0, args.src_system, args.src_component))
        if result not in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_IN_PROGRESS):
            link.counters["command_refused"] += 1
            if not (args.command == M.MAV_CMD_REQUEST_MESSAGE and result == M.MAV_RESULT_DENIED):
                # (clients probe for optional messages, e.g. MAVSDK for
                # GIMBAL_MANAGER_INFORMATION: the DENIED ack is the answer, a STATUSTEXT
                # would only be noise on the GCS)
                text = reason or f"command {args.command}: {result_name(result)}"
                self._statustext_to(M.MAV_SEVERITY_WARNING, text, link)
        elif args.command == M.MAV_CMD_INJECT_FAILURE and reason:
            # the dispatcher's reason says what was injected ("Failure injected: gps off")
            self._statustext_to(M.MAV_SEVERITY_CRITICAL, reason, link)

    def set_message_interval(self, link, msgid: int, interval_us: float):
        sched = self.streams.get(link.name)
        if link is self.companion:
            return M.MAV_RESULT_DENIED, "companion link rates are fixed by the contract"
        if sched is None or not sched.set_interval(msgid, interval_us, int(self.vehicle.time_us)):
            return M.MAV_RESULT_DENIED, f"message {msgid} cannot be streamed"
        return M.MAV_RESULT_ACCEPTED, ""

    def get_message_interval(self, link, msgid: int):
        """MESSAGE_INTERVAL: the interval in µs, -1 off, 0 for a message not available."""
        sched = self.streams.get(link.name)
        iv = sched.get_interval(msgid) if sched is not None else 0
        self._send(link, M.MAVLink_message_interval_message(msgid, iv))
        return M.MAV_RESULT_ACCEPTED, ""

    def request_message(self, link, msgid: int, args: CommandArgs):
        if msgid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            m = self.telemetry.mission_current(len(self.mission.items))
        elif msgid in STREAMABLE:
            m = self.telemetry.build(msgid)
        else:
            return M.MAV_RESULT_DENIED, f"message {msgid} not available"
        if m is None:
            return M.MAV_RESULT_DENIED, f"message {msgid} not available now"
        self._send(link, m)
        return M.MAV_RESULT_ACCEPTED, ""

    def start_mission(self, first: int, last: float):
        if not self.mission.items:
            return M.MAV_RESULT_DENIED, "no mission uploaded"
        if first > 0:
            r = self.set_mission_current(first)
            if r[0] != M.MAV_RESULT_ACCEPTED:
                return r
        cr = self.vehicle.start_mission()
        return int(cr.result), str(getattr(cr, "reason", "") or "")

    def set_mission_current(self, seq: int):
        if not 0 <= seq < len(self.mission.items):
            return M.MAV_RESULT_DENIED, f"mission item {seq} does not exist"
        fn = getattr(self.vehicle, "set_mission_current", None)
        if fn is None:
            return M.MAV_RESULT_UNSUPPORTED, "setting the current mission item not supported"
        cr = fn(seq)
        return int(cr.result), str(getattr(cr, "reason", "") or "")

    def _mission_altitudes(self) -> tuple[float, float]:
        """(home AMSL, ground AMSL) for the mission checks."""
        return float(self.vehicle.home.alt_m), float(self.telemetry.proj.alt0_m)

    def _commit_mission(self, mtype: int, items: list[WireItem]):
        v = self.vehicle
        if mtype == M.MAV_MISSION_TYPE_FENCE:
            cr = v.set_geofence(_geofence(items, self.telemetry.proj))
        elif mtype == M.MAV_MISSION_TYPE_RALLY:
            proj = self.telemetry.proj
            pts = []
            for it in items:
                ned = proj.to_ned(it.lat_deg, it.lon_deg, proj.alt0_m)
                h = height_above_home(it, v.home.alt_m, proj.alt0_m)
                pts.append((float(ned[0]), float(ned[1]), float(v.home_N_m[2]) - h))
            cr = v.set_rally_points(pts)
        else:
            cr = v.set_mission([_vehicle_item(it) for it in items])
        if int(cr.result) != M.MAV_RESULT_ACCEPTED:
            code = (M.MAV_MISSION_UNSUPPORTED if int(cr.result) == M.MAV_RESULT_UNSUPPORTED
                    else M.MAV_MISSION_DENIED)
            return code, str(getattr(cr, "reason", "") or "")
        return M.MAV_MISSION_ACCEPTED, ""

    # ------------------------------------------------------------------ offboard
    def _offboard(self, msg, link) -> None:
        """SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT -> the autopilot's offboard setpoint.

        PX4's type-mask rules (mavlink_receiver): each position, velocity and acceleration
        component is used unless its ignore bit is set; an axis needs at least one of them
        (an axis with only an acceleration flies it open-loop in velocity), north and east go
        together; force setpoints (bit 9) are refused. MAV_FRAME_BODY_NED rotates velocity
        and acceleration by the estimated yaw (positions in BODY_NED are local NED, as
        MAVLink says). NaN or infinite values in a used field refuse the whole setpoint.
        """
        m = int(msg.type_mask)
        rot = None
        if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            if msg.coordinate_frame not in (M.MAV_FRAME_GLOBAL_INT,
                                            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
                self._bad_setpoint(link, f"global frame {msg.coordinate_frame} not supported")
                return
            x = y = z = math.nan
            if (m & 0x7) != 0x7:
                lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
                if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                    self._bad_setpoint(link, "latitude/longitude out of range")
                    return
                proj = self.telemetry.proj
                ned = proj.to_ned(lat, lon, proj.alt0_m)
                x, y = float(ned[0]), float(ned[1])
                z = (-msg.alt + float(self.vehicle.home_N_m[2])
                     if msg.coordinate_frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
                     else -(msg.alt - proj.alt0_m))
        else:
            if msg.coordinate_frame == M.MAV_FRAME_BODY_NED:
                yaw = float(euler_from_quat(np.asarray(self.telemetry.state()[2], float))[2])
                rot = (math.cos(yaw), math.sin(yaw))
            elif msg.coordinate_frame != M.MAV_FRAME_LOCAL_NED:
                self._bad_setpoint(link, f"frame {msg.coordinate_frame} not supported "
                                         "(LOCAL_NED, BODY_NED)")
                return
            x, y, z = msg.x, msg.y, msg.z
        if m & 0x200:
            self._bad_setpoint(link, "force setpoints not supported")
            return

        def pick(vals, bit0):
            out = []
            for i, v in enumerate(vals):
                if m & (bit0 << i):
                    out.append(math.nan)
                elif not math.isfinite(v):
                    return None
                else:
                    out.append(float(v))
            return out

        pos = pick((x, y, z), 0x1)
        vel = pick((msg.vx, msg.vy, msg.vz), 0x8)
        acc = pick((msg.afx, msg.afy, msg.afz), 0x40)
        yaw = math.nan if m & 0x400 else float(msg.yaw)
        yaw_rate = math.nan if m & 0x800 else float(msg.yaw_rate)
        if pos is None or vel is None or acc is None or (
                not m & 0x400 and not math.isfinite(yaw)) or (
                not m & 0x800 and not math.isfinite(yaw_rate)):
            self._bad_setpoint(link, "NaN or infinite value in a used field")
            return
        if rot is not None:
            c, s_ = rot
            for vec in (vel, acc):
                vec[0], vec[1] = c * vec[0] - s_ * vec[1], s_ * vec[0] + c * vec[1]
        if all(math.isnan(v) for v in pos + vel + acc):
            self._bad_setpoint(link, "setpoint has neither position, velocity nor acceleration")
            return
        if any(abs(v) > 1e6 for v in pos if v == v) or any(
                abs(v) > 1e3 for v in vel + acc if v == v):
            self._bad_setpoint(link, "position beyond 1000 km or speed/acceleration beyond 1000")
            return
        ok = self.vehicle.set_offboard_setpoint(pos_N_m=pos, vel_N_m_s=vel, yaw_rad=yaw,
                                                yaw_rate_rad_s=yaw_rate, acc_N_m_s2=acc)
        if ok is False:
            self._bad_setpoint(link, "every axis needs a position, velocity or acceleration, "
                                     "north and east together")
        else:
            link.counters["setpoints"] += 1

    def _attitude_target(self, msg, link) -> None:
        """SET_ATTITUDE_TARGET -> offboard attitude (q + thrust) or body rates (+ thrust).

        PX4's rules: attitude used unless ATTITUDE_IGNORE (bit 7); with the attitude ignored,
        the body rates are the setpoint and must all be given; thrust (bit 6 ignores it)
        is normalised [0, 1]; a thrust-vector setpoint (bit 5) is for fixed wings and
        refused here. The yaw body rate rides along with an attitude as feed-forward.
        """
        m = int(msg.type_mask)
        if m & 0x20:
            self._bad_setpoint(link, "attitude: thrust_body (type_mask bit 5) not supported")
            return
        if m & 0x40:
            self._bad_setpoint(link, "attitude: a multicopter needs a thrust (bit 6 set)")
            return
        rates_ign = m & 0x7
        if not m & 0x80:
            yr = math.nan if m & 0x4 else float(msg.body_yaw_rate)
            ok = self.vehicle.set_offboard_attitude(tuple(float(v) for v in msg.q),
                                                    float(msg.thrust), yr)
            why = "quaternion must be finite and of unit norm, thrust in [0, 1]"
        elif rates_ign == 0:
            ok = self.vehicle.set_offboard_rates(
                (float(msg.body_roll_rate), float(msg.body_pitch_rate),
                 float(msg.body_yaw_rate)), float(msg.thrust))
            why = "body rates must be finite (|rate| <= 1800 deg/s), thrust in [0, 1]"
        else:
            self._bad_setpoint(link, "attitude ignored and body rates incomplete")
            return
        if ok is False:
            self._bad_setpoint(link, f"attitude: {why}")
        else:
            link.counters["setpoints"] += 1

    def _follow_target(self, msg, link) -> None:
        """FOLLOW_TARGET (MAVSDK follow_me, QGC) -> the follow-target mode's target estimate.

        The position is used (est_capabilities bit 0 is not required: MAVSDK and QGC always
        send one); the velocity only with bit 1 and finite components. Refused and counted:
        latitude/longitude out of range or not finite altitude, a target more than 100 km
        from the local origin, speeds beyond 100 m/s.
        """
        lat, lon, alt = msg.lat * 1e-7, msg.lon * 1e-7, float(msg.alt)
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)
                and abs(alt) < 1e5):
            self._bad_follow(link, "latitude/longitude/altitude out of range")
            return
        ned = self.telemetry.proj.to_ned(lat, lon, alt)
        if not np.all(np.isfinite(ned)) or math.hypot(ned[0], ned[1]) > 1e5:
            self._bad_follow(link, "target more than 100 km away")
            return
        vel = None
        if msg.est_capabilities & 0x2:
            v = [float(x) for x in msg.vel]
            if all(math.isfinite(x) for x in v):
                if max(abs(x) for x in v) > 100.0:
                    self._bad_follow(link, "target speed beyond 100 m/s")
                    return
                vel = v
        self.vehicle.follow_target_update(tuple(float(x) for x in ned), vel)
        link.counters["follow_target"] += 1

    def _bad_follow(self, link, why: str) -> None:
        link.counters["bad_follow_target"] += 1
        key = (link.name, "follow " + why)
        t = int(self.vehicle.time_us)
        if t - self._warned.get(key, -10**12) >= 5_000_000:
            self._warned[key] = t
            self._statustext_to(M.MAV_SEVERITY_WARNING, f"FOLLOW_TARGET rejected: {why}", link)

    def _bad_setpoint(self, link, why: str) -> None:
        """Count a refused setpoint; say why at most every 5 s (simulation) per link."""
        link.counters["bad_setpoint"] += 1
        key = (link.name, why)
        t = int(self.vehicle.time_us)
        if t - self._warned.get(key, -10**12) >= 5_000_000:
            self._warned[key] = t
            self._statustext_to(M.MAV_SEVERITY_WARNING, f"offboard setpoint rejected: {why}",
                                link)

    # ------------------------------------------------------------------ override
    def _override(self, msg, link) -> None:
        if link is not self.companion:
            link.counters["override_wrong_link"] += 1
            return
        reason = self.override_guard.check(msg)
        if reason is not None:
            link.counters[reason] += 1
            return
        t_rx = self.clock()
        tu = int(msg.time_usec)
        t_sent = self._sent_at.pop(tu, None)
        if t_sent is not None:
            self.latencies_s.append(t_rx - t_sent)
        else:
            link.counters["answers_unmatched"] += 1  # repeated, or for no tick sent lately
        self.gate.answered(tu)
        v = self.vehicle
        # the vehicle checks the values (finite, [0, 1] or -1, right length) and counts;
        # a valid frame moves the motors only while the override is engaged
        if not v.submit_override(decode_controls(msg, self.airframe.n_rotors)):
            link.counters["bad_values"] += 1
            return
        link.counters["override_accepted" if v.override_engaged else "override_not_engaged"] += 1

    def _companion_status(self, msg) -> None:
        """Log the companion's status messages as plant events (kind companion_status)."""
        if msg.get_type() == "STATUSTEXT":
            data = {"text": _text(msg.text), "severity": int(msg.severity)}
        else:
            data = {"name": _text(msg.name), "value": msg.value}
        self.vehicle.record_event("companion_status", **data)
        if data.get("name") == ftc_status.NAME_FAILED and msg.get_type() == "NAMED_VALUE_INT":
            # the companion is the vehicle's motor failure detector (CA_FAILURE_MODE)
            mask = int(msg.value)
            self.vehicle.report_motor_failures(
                [m for m in range(1, self.vehicle.n + 1) if mask >= 0 and mask >> (m - 1) & 1])

    # ------------------------------------------------------------------ output helpers
    def _send(self, link, msg) -> None:
        link.queue_msg(msg)

    def _broadcast(self, msg) -> None:
        for link in self.links:
            if link is self.companion and link.peer is None:
                continue
            link.queue_msg(msg)

    def _broadcast_ground(self, msg) -> None:
        for link in self.ground_links:
            link.queue_msg(msg)

    def _statustext_to(self, severity: int, text: str, link) -> None:
        links = [link] if link is self.gcs else [link, self.gcs]
        self._statustext(severity, text, links)

    def _statustext(self, severity: int, text: str, links) -> None:
        """STATUSTEXT, in MAVLink 2 chunks with a shared id when longer than 50 bytes
        (:mod:`hexcore.statustext`: full chunks, the last one shorter, as receivers expect)."""
        msgs = [M.MAVLink_statustext_message(severity, c, sid, i)
                for c, sid, i in self._statustext_chunker.fields(text)]
        for link in links:
            if link is self.companion and link.peer is None:
                continue
            for msg in msgs:
                link.queue_msg(msg)

    def rejections(self) -> dict[str, dict[str, int]]:
        out = {}
        for link in self.links:
            c = {k: int(link.counters[k]) for k in _REJECT_KEYS if link.counters[k]}
            if c:
                out[link.name] = c
        return out

    def _report_rejections(self) -> None:
        for name, c in self.rejections().items():
            total = sum(c.values())
            key = name
            if total == self._reported_rejects[key]:
                continue
            new = total - self._reported_rejects[key]
            self._reported_rejects[key] = total
            parts = ", ".join(f"{k} {n}" for k, n in sorted(c.items()))
            self._statustext(M.MAV_SEVERITY_NOTICE,
                             f"{name} link dropped {new} new, {total} total: {parts}", [self.gcs])

    def summary(self) -> dict:
        v = self.vehicle
        lat = np.asarray(self.latencies_s, dtype=float)
        out = {
            "sim_time_s": int(v.time_us) * 1e-6,
            "ticks": self.ticks,
            "achieved_speed": self.pacer.achieved_speed(int(v.time_us)),
            "pacer_slips": self.pacer.slips,
            "lockstep": dict(self.gate.counters),
            "links": {link.name: dict(link.counters) for link in self.links},
            "rejected": self.rejections(),
            "signing": dict(self.signer.counters) if self.signer is not None else None,
            "params": dict(self.params.counters),
            "mission": dict(self.mission.counters),
            "commands": dict(self.counters),
            "vehicle": dict(getattr(v, "counters", {}) or {}),
            "latency_samples": int(lat.size),
            # CPU time of this process per tick (robust to other load on the machine)
            "cpu_per_tick_us": ((time.process_time() - self._cpu0) / self.ticks * 1e6
                                if self.ticks else 0.0),
        }
        if lat.size:
            out["latency_median_ms"] = float(np.median(lat) * 1e3)
            out["latency_p99_ms"] = float(np.percentile(lat, 99) * 1e3)
            out["latency_max_ms"] = float(lat.max() * 1e3)
            out["latency_over_2ms"] = int(np.count_nonzero(lat > 2e-3))
        if self.tlog is not None:
            out["tlog_frames"] = self.tlog.frames
            out["tlog_frames_by_link"] = dict(self.tlog.frames_by_link)
        return out


def _vehicle_item(it: WireItem):
    """A checked wire item as the autopilot's MissionItem (x/y in degrees).

    Fields a command does not use may arrive as NaN (MAVSDK sends NaN for "unset"); they
    become 0, which the autopilot reads as "no value". Used fields were checked finite by
    :func:`sitl_plant.link.mission.check_item` before this is called.
    """
    from sitl_plant.autopilot import MissionItem

    def f(v: float) -> float:
        return float(v) if math.isfinite(v) else 0.0

    positional = it.frame in GLOBAL_FRAMES
    return MissionItem(
        seq=it.seq, command=it.command, frame=it.frame, param1=f(it.param1), param2=f(it.param2),
        param3=f(it.param3), param4=float(it.param4), x=it.lat_deg if positional else 0.0,
        y=it.lon_deg if positional else 0.0, z=f(it.z), autocontinue=bool(it.autocontinue),
        current=bool(it.current))


def _geofence(items: list[WireItem], proj) -> Geofence:
    """Fence items (checked by sitl_plant.link.mission) as zones in local NED metres."""
    zones = []
    ret = None
    i = 0
    while i < len(items):
        it = items[i]
        ned = proj.to_ned(it.lat_deg, it.lon_deg, proj.alt0_m)
        c = it.command
        if c in (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                 M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
            k = int(it.param1)
            verts = []
            for v in items[i:i + k]:
                p = proj.to_ned(v.lat_deg, v.lon_deg, proj.alt0_m)
                verts.append((float(p[0]), float(p[1])))
            zones.append(Zone(c == M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, tuple(verts)))
            i += k
            continue
        if c in (M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            zones.append(Zone(c == M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                              centre=(float(ned[0]), float(ned[1])),
                              radius_m=float(it.param1)))
        elif c == M.MAV_CMD_NAV_FENCE_RETURN_POINT:
            ret = (float(ned[0]), float(ned[1]), float(ned[2]))
        i += 1
    return Geofence(zones, ret)


def is_companion(link, companion) -> bool:
    return companion is not None and link is companion


def _text(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", "replace")
    return str(raw).split("\x00", 1)[0]


def _fmt_data(d) -> str:
    if not d:
        return ""
    return " ".join(f"{k}={v}" for k, v in d.items())
