"""The companion's MAVLink adapter: messages ↔ dataclasses around the same CompanionLoop.

Plant → companion (one datagram per control tick, docs/ARCHITECTURE.md): HIGHRES_IMU per IMU
sample (mag and baro folded in by ``fields_updated``), HIL_GPS, ACTUATOR_OUTPUT_STATUS,
POSITION_TARGET_LOCAL_NED, and at lower rates HEARTBEAT, HOME_POSITION, ORBIT_EXECUTION_STATUS.
Each datagram holding HIGHRES_IMU becomes one :class:`~hexcore.messages.SensorFrame`.

Companion → plant, one datagram per answer: ``COMMAND_LONG NAV_GUIDED_ENABLE`` (engage/release,
first), ``SET_ACTUATOR_CONTROL_TARGET`` (every tick; ``time_usec`` = the frame answered),
STATUSTEXT on events, NAMED_VALUE_INT/FLOAT status at 2 Hz, mission actions (NAV_LAND,
DO_SET_MODE AUTO_LOITER), and a 1 Hz HEARTBEAT as ``MAV_TYPE_ONBOARD_CONTROLLER``.

Only this module and the CLI do I/O. Wall-clock time is used for the heartbeat and the lost-link
watchdog only; everything the loop sees is simulation time from the plant.
"""

from __future__ import annotations

import math
import operator
import socket
import sys
import time
from collections import Counter

import numpy as np

from hexcore.errors import ConfigError
from hexcore.mavframe import pack_frame
from hexcore.messages import (
    BaroSample,
    GpsFix,
    Home,
    ImuSample,
    MagSample,
    MotorOutputs,
    OverrideCommand,
    PathTarget,
    SensorFrame,
)
from hexcore.px4 import (
    COMPANION_COMPID,
    COMPANION_SYSID,
    MODE,
    PLANT_COMPID,
    PLANT_SYSID,
    px4_mode_from_custom,
)
from hexcore.realtime import LOCKSTEP_SPIN_S, wait_readable
from hexcore.statustext import Chunker as StatusTextChunker
from hexcore.wire import engagement as wire_engagement
from hexcore.wire import ftc_status as fs
from hexcore.wire.motor_command import command_value_valid
from hexcore.wire.payload import FAST_IDS, MESSAGE_CLASSES, WireMessage, decode_checked, encode
from hexcore.wire.signing import RejectionWatch

from .mavwire import FrameChecker, Signer, make_decoder, make_encoder, mavlink

M = mavlink
_TIME_US = operator.attrgetter("time_us")
_SET_ACT = MESSAGE_CLASSES[M.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET]
SYSID, COMPID = COMPANION_SYSID, COMPANION_COMPID
#: While working through a backlog, answer (the newest frame so far) at least this often.
ANSWER_EVERY_S = 0.02
#: Datagrams waiting at once that make a backlog whose newest frame is looked at first.
BACKLOG_DATAGRAMS = 3
#: Frames arriving faster than this many times real time (an unpaced lockstep plant) are
#: waited for with a short poll before select sleeps (hexcore.realtime.wait_readable); a
#: plant paced to the wall clock (1-2x in every flight we run) never makes the companion spin
SPIN_ABOVE_SPEED = 4.0
_AHEAD_IDS = (M.MAVLINK_MSG_ID_HIGHRES_IMU, M.MAVLINK_MSG_ID_NAMED_VALUE_INT)


class _AheadFrame:
    """What answer_messages needs of the frame an engage-ahead answer is stamped with."""

    motors = None

    def __init__(self, time_us: int):
        self.time_us = time_us

# PX4 custom modes → PathTarget.kind
_KINDS = {MODE.AUTO_TAKEOFF: "takeoff", MODE.AUTO_LOITER: "hold", MODE.AUTO_MISSION: "mission",
          MODE.AUTO_RTL: "rtl", MODE.AUTO_LAND: "land", MODE.POSCTL: "position",
          MODE.OFFBOARD: "velocity", MODE.AUTO_FOLLOW_TARGET: "position"}


def parse_connect(spec: str) -> tuple[str, tuple[str, int]]:
    """``udpout:HOST:PORT`` (we send first, the plant answers) or ``udpin:HOST:PORT``."""
    try:
        kind, host, port = spec.split(":")
        port_i = int(port)
    except ValueError:
        raise ConfigError(
            f"--connect {spec!r}: expected udpout:HOST:PORT or udpin:HOST:PORT") from None
    if kind not in ("udpout", "udpin") or not 0 < port_i < 65536:
        raise ConfigError(f"--connect {spec!r}: expected udpout:HOST:PORT or udpin:HOST:PORT")
    return kind, (host, port_i)


class FrameDecoder:
    """Turns the messages of one datagram into a SensorFrame (or None without IMU data)."""

    def __init__(self, n_motors: int):
        self.n = n_motors
        self.home: Home | None = None
        self.armed = False
        self.kind = "idle"
        self.orbit: tuple | None = None
        self.ovr_since_us = -1  # the plant's engagement report (hexcore.wire.engagement)
        self.acks: list = []  # COMMAND_ACKs of the last datagram
        self.counters: Counter = Counter()

    def frame(self, msgs) -> SensorFrame | None:
        imu: list[ImuSample] = []
        mag = baro = gps = motors = target = None
        self.acks = []
        for m in msgs:
            t = m.get_type()
            if t == "HIGHRES_IMU":
                s = ImuSample(int(m.time_usec), np.array((m.xgyro, m.ygyro, m.zgyro), float),
                              np.array((m.xacc, m.yacc, m.zacc), float))
                imu.append(s)
                if m.fields_updated & 0x1C0 == 0x1C0:
                    mag = MagSample(int(m.time_usec), np.array([m.xmag, m.ymag, m.zmag], float))
                if m.fields_updated & 0x800:
                    baro = BaroSample(int(m.time_usec), float(m.pressure_alt),
                                      float(m.abs_pressure), float(m.temperature))
            elif t == "HIL_GPS":
                gps = GpsFix(int(m.time_usec), int(m.fix_type), m.lat * 1e-7, m.lon * 1e-7,
                             m.alt * 1e-3, np.array([m.vn, m.ve, m.vd], float) * 0.01,
                             m.eph * 0.01 if m.eph != 0xFFFF else float("nan"),
                             m.epv * 0.01 if m.epv != 0xFFFF else float("nan"),
                             float("nan"), int(m.satellites_visible))
            elif t == "ACTUATOR_OUTPUT_STATUS":
                cmd = np.array(m.actuator[: self.n], float)
                motors = MotorOutputs(int(m.time_usec), cmd,
                                      "override" if m.active != 0 else "autopilot")
            elif t == "POSITION_TARGET_LOCAL_NED":
                mask = m.type_mask
                target = PathTarget(0, self.kind, yaw_rad=float("nan") if mask & 0x400
                                    else float(m.yaw))
                if not mask & 0x7:  # otherwise the target's NaN default
                    target.pos_N_m = np.array((m.x, m.y, m.z), float)
                if not mask & 0x38:
                    target.vel_N_m_s = np.array((m.vx, m.vy, m.vz), float)
            elif t == "HEARTBEAT":
                if m.get_srcSystem() == PLANT_SYSID and m.get_srcComponent() == PLANT_COMPID:
                    self.armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                    main, sub = px4_mode_from_custom(m.custom_mode)
                    self.kind = _KINDS.get((main, sub), _KINDS.get((main, 0), "hold"))
            elif t == "HOME_POSITION":
                self.home = Home(m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3)
            elif t == "ORBIT_EXECUTION_STATUS":
                self.orbit = (float(m.radius), m.x * 1e-7, m.y * 1e-7, float(m.z))
            elif t == "NAMED_VALUE_INT" and _text(m.name) == wire_engagement.NAME:
                self.ovr_since_us = wire_engagement.decode_since_us(m.value)
            elif t == "COMMAND_ACK":
                self.acks.append(m)
            else:
                self.counters[f"ignored_{t}"] += 1
        if not imu:
            return None
        imu.sort(key=_TIME_US)
        t_us = imu[-1].time_us
        if motors is not None:
            motors.time_us = t_us
        if target is not None:
            target.time_us = t_us
            # the heartbeat may come after the target in a datagram; a target with neither a
            # position nor a velocity is the autopilot saying it has no setpoint (idle)
            idle = not any(map(math.isfinite, target.pos_N_m.tolist() + target.vel_N_m_s.tolist()))
            target.kind = "idle" if idle else self.kind
        return SensorFrame(time_us=t_us, imu=imu, mag=mag, baro=baro, gps=gps, motors=motors,
                           target=target, home=self.home, armed=self.armed,
                           override_engaged=self.ovr_since_us >= 0,
                           override_since_us=self.ovr_since_us)


def _text(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", "replace")
    return str(raw).split("\x00", 1)[0]


class CompanionLink:
    """Runs a CompanionLoop against the plant over UDP. ``run()`` blocks until stopped."""

    def __init__(self, af, loop, connect: str = "udpout:127.0.0.1:14560",
                 signing_key: bytes | None = None, log=print, clock=time.monotonic,
                 on_converged=None):
        self.af = af
        self.on_converged = on_converged  # called once with the converged line (ready file)
        self.loop = loop
        self.kind, self.addr = parse_connect(connect)
        self.key = signing_key
        self.log = log
        self.clock = clock
        self.checker = FrameChecker(signing_key)
        self.dec = make_decoder()
        self.enc = make_encoder(SYSID, COMPID)
        self.signer = Signer(signing_key) if signing_key is not None else None
        self.reject_watch = RejectionWatch("plant")
        self._statustext_chunker = StatusTextChunker()
        self.frames = FrameDecoder(af.n_rotors)
        self.counters: Counter = Counter()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if self.kind == "udpin":
            self.sock.bind(self.addr)
            self.peer = None
        else:
            self.peer = self.addr
        self.sock.setblocking(False)
        self._last_hb = -1e9
        self._last_rx = None
        self._converged_said = False
        self._first_rx: tuple[float, int] | None = None
        self._last_frame_us = 0
        self._spin = False  # poll before sleeping (frames faster than SPIN_ABOVE_SPEED)
        # the answer owed to the newest frame of a burst (see poll): frame, merged answer
        self._owed: tuple[SensorFrame, OverrideCommand] | None = None
        self._resets_seen = 0
        self._last_answer = clock()
        self.stop = False

    # ------------------------------------------------------------------ sending
    def _pack(self, msg) -> bytes:
        enc = self.enc
        seq = enc.seq
        # pack() uses the channel's sequence number but only send() advances it: advance it
        # here, or every frame goes out as seq 0 and MAVLink tools report packet loss
        enc.seq = (seq + 1) % 256
        if isinstance(msg, WireMessage):  # the per-tick answer: wire order, one pass
            mid, payload = encode(msg)
            if self.signer is not None:
                return self.signer.pack_signed(mid, payload, seq, SYSID, COMPID)
            return pack_frame(mid, payload, seq, SYSID, COMPID)
        frame = msg.pack(enc)
        if self.signer is not None:
            frame = self.signer.sign(frame)
        return frame

    def _send(self, msgs) -> None:
        if self.peer is None or not msgs:
            return
        data = b"".join(self._pack(m) for m in msgs)
        try:
            self.sock.sendto(data, self.peer)
            self.counters["tx_datagrams"] += 1
        except OSError:
            self.counters["tx_errors"] += 1

    def _heartbeat(self):
        st = self.loop.status.state
        sys_state = (M.MAV_STATE_CRITICAL if st in ("overriding", "landing", "engaging")
                     else M.MAV_STATE_ACTIVE)
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID,
                                           0, 0, sys_state, 3)

    def _command(self, cmd: int, *params):
        p = list(params) + [0.0] * (7 - len(params))
        return M.MAVLink_command_long_message(PLANT_SYSID, PLANT_COMPID, cmd, 0, *p)

    def answer_messages(self, frame: SensorFrame, ans) -> list:
        """Everything we send in answer to one SensorFrame (also used by tests)."""
        out = []
        if ans.release:
            out.append(self._command(M.MAV_CMD_NAV_GUIDED_ENABLE, 0.0))
        if ans.engage:
            out.append(self._command(M.MAV_CMD_NAV_GUIDED_ENABLE, 1.0))
        controls = [0.0] * 8
        src = ans.command
        if src is None and frame.motors is not None:
            src = frame.motors.command  # echo: a valid lockstep answer that moves nothing
        if src is not None:
            # plain floats: the scalar rule is cheaper on them than on numpy's
            for i, v in enumerate(np.asarray(src, float)[:8].tolist()):
                controls[i] = v if command_value_valid(v) else 0.0
        # a wire tuple (hexcore.wire.payload), packed without pymavlink's generic path
        out.append(_SET_ACT(int(frame.time_us), controls, 0, PLANT_SYSID, PLANT_COMPID,
                            (SYSID, COMPID)))
        for action in self.loop.pop_actions():
            if action == "land":
                out.append(self._command(M.MAV_CMD_NAV_LAND, 0, 0, 0, float("nan"),
                                         float("nan"), float("nan"), float("nan")))
            elif action == "hold":
                out.append(self._command(M.MAV_CMD_DO_SET_MODE,
                                         float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), 4.0, 3.0))
        for sev, text in self.loop.pop_statustexts():
            out += self._statustext_msgs(sev, text)
        if self.loop.status_due(frame.time_us):
            out += status_messages(self.loop.status, frame.time_us,
                                   self.loop.counters.get("reengagements", 0))
        return out

    # ------------------------------------------------------------------ receiving
    def handle_datagram(self, data: bytes, addr) -> None:
        """One datagram in, its answer out at once."""
        self._ingest(data, addr)
        self._answer_owed()

    def _hold_owed(self) -> None:
        """The owed answer to a frame that was not flown holds the last command (or, when
        the companion does not want the motors, echoes the frame's as usual)."""
        ans = self._owed[1]
        if ans.command is None:
            held = self.loop.held_command()
            if held is not None:
                ans.command = held
                self.counters["answers_held"] += 1

    def _answer_owed(self) -> None:
        if self._owed is not None:
            frame, ans = self._owed
            self._owed = None
            self._last_answer = self.clock()
            self._send(self.answer_messages(frame, ans))

    def _ingest(self, data: bytes, addr, control: bool = True) -> None:
        """Check, decode and step one datagram (``control``: CompanionLoop.step's); its
        answer is owed (merged with the engage/release of frames before it that were not
        answered)."""
        frames = self.checker.split(data)
        self._watch_signing()
        msgs = []
        for f in frames:
            if f[5] != PLANT_SYSID or f[6] != PLANT_COMPID:
                self.counters["wrong_source"] += 1
                continue
            try:
                if (f[7] | (f[8] << 8) | (f[9] << 16)) in FAST_IDS:
                    msgs.append(decode_checked(f))  # the per-tick stream: ~1 µs, not ~10
                else:
                    msgs.append(self.dec.decode(bytearray(f)))
            except Exception:  # pymavlink raises MAVError and struct errors
                self.counters["decode_error"] += 1
        if not msgs:
            return
        if self.kind == "udpin":
            self.peer = addr
        frame = self.frames.frame(msgs)
        for ack in self.frames.acks:
            if ack.command == M.MAV_CMD_NAV_GUIDED_ENABLE and ack.result != M.MAV_RESULT_ACCEPTED:
                self.counters["engage_refused"] += 1
                self.loop.on_engage_refused(int(ack.result))
        if frame is None:
            return
        now = self.clock()
        if self._last_rx is not None and frame.time_us > self._last_frame_us:
            # frames coming much faster than real time: an unpaced lockstep plant waiting
            # for each answer; poll for the next one before sleeping (hexcore.realtime)
            sim_s = (frame.time_us - self._last_frame_us) * 1e-6
            self._spin = now - self._last_rx < sim_s / SPIN_ABOVE_SPEED
        self._last_rx = now
        if self._first_rx is None:
            self._first_rx = (self._last_rx, frame.time_us)
        self._last_frame_us = frame.time_us
        self.counters["frames"] += 1
        ans = self.loop.step(frame, control=control)
        if self._owed is not None:  # an earlier frame of this burst was not answered
            self.counters["answers_skipped"] += 1
            prev = self._owed[1]
            if prev.engage and not ans.release:
                ans.engage = True
            if prev.release and not ans.engage:
                ans.release = True
        self._owed = (frame, ans)
        if self.loop.counters.get("time_resets", 0) != self._resets_seen:
            self._resets_seen = self.loop.counters["time_resets"]
            self._converged_said = False
            self._first_rx = (self._last_rx, frame.time_us)
            self.log(f"hexftc companion: plant time reset to t={frame.time_us * 1e-6:.3f} s "
                     "(plant restarted?): re-synchronised, estimator restarted")
        if self.loop.converged and not self._converged_said:
            self._converged_said = True
            e = self.loop.ekf
            s = e.sigma()
            line = (f"hexftc companion: estimate converged at t={frame.time_us * 1e-6:.2f} s "
                    f"(σ pos {s['pos_m']:.2f} m, yaw {math.degrees(s['yaw_rad']):.1f}°)")
            self.log(line)
            if self.on_converged is not None:
                self.on_converged(line)

    def _engage_ahead(self, data: bytes) -> None:
        """The newest datagram of a backlog, looked at (checked, not recorded) before the
        older ones are stepped: if the plant reports there that it took the motors back while
        the companion wants them, ask for them now (CompanionLoop.engage_ahead), not after
        stepping the whole backlog."""
        if not self.loop.overriding or self.peer is None or not self.frames.armed:
            return
        t_us = since_us = None
        for f in self.checker.peek(data):
            if f.sysid != PLANT_SYSID or f.compid != PLANT_COMPID or f.msgid not in _AHEAD_IDS:
                continue
            try:
                m = decode_checked(f.buf)  # both ids are per-tick messages (FAST_IDS)
            except Exception:  # struct errors
                continue
            if f.msgid == M.MAVLINK_MSG_ID_HIGHRES_IMU:
                t_us = max(t_us or 0, int(m.time_usec))
            elif _text(m.name) == wire_engagement.NAME:
                since_us = wire_engagement.decode_since_us(m.value)
        if t_us is None or since_us is None:
            return
        ans = self.loop.engage_ahead(t_us, since_us >= 0)
        if ans is None:
            return
        self.counters["engaged_ahead"] += 1
        self._last_answer = self.clock()
        self._send(self.answer_messages(_AheadFrame(t_us), ans))

    def _watch_signing(self) -> None:
        """A plant stream rejected (old, replayed, unsigned, badly signed) for more than a
        second: a warning on stderr and a STATUSTEXT (hexcore.wire.signing.RejectionWatch)."""
        ck = self.checker
        now = self.clock()
        if ck.last_accepted:
            text = self.reject_watch.accepted(now)
            sev = M.MAV_SEVERITY_NOTICE
        elif ck.last_reject is not None:
            text = self.reject_watch.rejected(ck.last_reject, now)
            sev = M.MAV_SEVERITY_WARNING
        else:
            return
        if text is None:
            return
        self.counters["signing_warnings" if sev == M.MAV_SEVERITY_WARNING else
                      "signing_recovered"] += 1
        print(f"hexftc companion: {text}", file=sys.stderr, flush=True)
        self._send(self._statustext_msgs(sev, f"companion: {text}"))

    def _statustext_msgs(self, severity: int, text: str) -> list:
        """One text as STATUSTEXT messages: chunks sharing an id when longer than 50 bytes
        (:mod:`hexcore.statustext`, the contract the plant's texts follow too)."""
        return [M.MAVLink_statustext_message(severity, c, sid, i)
                for c, sid, i in self._statustext_chunker.fields(text)]

    def poll(self, timeout_s: float = 0.02) -> None:
        now = self.clock()
        # 1 Hz while the plant talks to us; 5 Hz until then and while the link is lost, so
        # a (re)started plant, which sends nothing before it has heard us, finds us quickly
        talking = self._last_rx is not None and self.loop.state != "link-lost"
        if now - self._last_hb >= (1.0 if talking else 0.2):
            self._last_hb = now
            self._send([self._heartbeat()])
        r = wait_readable([self.sock], timeout_s, LOCKSTEP_SPIN_S if self._spin else 0.0)
        if r:
            # step every frame that is there (the estimator needs every sample) but answer
            # the newest: after a stall of this process the backlog's answers would be stale
            # commands, and one engagement request per frame a flood. A long backlog (a
            # companion slower than the plant) is still answered every ANSWER_EVERY_S, or
            # its silence would trip the plant's watchdog while it works through it. Before
            # stepping a backlog, its newest frame may ask for the override back (_engage_ahead)
            backlog = []
            for _ in range(256):
                try:
                    backlog.append(self.sock.recvfrom(65535))
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # e.g. ICMP port unreachable before the plant is up
                    self.counters["rx_errors"] += 1
                    break
            # In a backlog only its newest frame is flown: the others go to the estimator and
            # the detector. The answers every ANSWER_EVERY_S on the way keep the plant's
            # watchdog fed and hold the last command (CompanionLoop.held_command): a command
            # flown from an old frame reaches the motors hundreds of milliseconds late (stress
            # flight 22: after a 300 ms stall the answer to a frame 344 ms old, computed for
            # the vehicle before the plant's takeover had spun it up, rolled it to 22°)
            n = len(backlog)
            if n >= BACKLOG_DATAGRAMS:
                self._engage_ahead(backlog[-1][0])
            for i, (data, addr) in enumerate(backlog):
                fly = i == n - 1 or n < BACKLOG_DATAGRAMS
                answer = i == n - 1 or self.clock() - self._last_answer >= ANSWER_EVERY_S
                self._ingest(data, addr, control=fly)
                if answer and self._owed is not None:
                    if not fly:
                        self._hold_owed()
                    self._answer_owed()
            self._answer_owed()
        if (self._last_rx is not None and self.clock() - self._last_rx > self.loop.cfg.link_loss_s
                and self.loop.state != "link-lost"):
            self.loop.on_link_timeout()
            self.log("hexftc companion: no sensor frames for "
                     f"{self.loop.cfg.link_loss_s * 1000:.0f} ms: link lost, override stopped")
            self._send([m for sev, t in self.loop.pop_statustexts()
                        for m in self._statustext_msgs(sev, t)])

    def run(self, duration_s: float | None = None) -> None:
        t0 = self.clock()
        while not self.stop:
            self.poll()
            if duration_s is not None and self.clock() - t0 >= duration_s:
                break

    def close(self) -> None:
        self.sock.close()

    def speed(self) -> tuple[float, float, float] | None:
        """(simulated s, wall s, ratio) between the first and the last sensor frame."""
        if self._first_rx is None or self._last_rx is None:
            return None
        sim = (self._last_frame_us - self._first_rx[1]) * 1e-6
        wall = self._last_rx - self._first_rx[0]
        return sim, wall, (sim / wall if wall > 0 else float("nan"))


def status_messages(st, time_us: int, reengagements: int = 0) -> list:
    ms = int(time_us // 1000) & 0xFFFFFFFF
    failed = 0
    for m in st.failed_motors:
        failed |= 1 << (m - 1)
    det = st.detection_time_us
    det_i = -1 if det < 0 else int(min(det, 2**31 - 1))
    return [
        M.MAVLink_named_value_int_message(ms, fs.NAME_STATE.encode(),
                                          fs.STATE_CODES.get(st.state, -1)),
        M.MAVLink_named_value_int_message(ms, fs.NAME_FAILED.encode(), failed),
        M.MAVLink_named_value_int_message(ms, fs.NAME_DET_US.encode(), det_i),
        M.MAVLink_named_value_int_message(ms, fs.NAME_CLASS.encode(),
                                          fs.CLASS_CODES.get(st.failure_class, -1)),
        M.MAVLink_named_value_int_message(ms, fs.NAME_STRATEGY.encode(),
                                          fs.STRATEGY_CODES.get(st.strategy, -1)),
        M.MAVLink_named_value_int_message(ms, fs.NAME_NAV.encode(), fs.NAV_CODES.get(st.nav, -1)),
        M.MAVLink_named_value_float_message(ms, fs.NAME_SATURATION.encode(),
                                            float(st.saturation)),
        M.MAVLink_named_value_int_message(ms, fs.NAME_REENGAGEMENTS.encode(),
                                          int(reengagements)),
    ]
