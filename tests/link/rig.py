"""An in-process PlantServer on loopback with raw UDP clients speaking pymavlink bytes.

The server is driven step by step (``tick``/``pump``), so protocol tests are deterministic
and need no threads; every byte still crosses a real UDP socket.
"""

from __future__ import annotations

import math
import socket

from hexcore.mavframe import sign_frame, split_frames
from hexcore.statustext import Assembler as StatusTextAssembler
from hexcore.wire.signing import signing_time_now
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec
from sitl_plant.link.server import PlantServer, ServerConfig
from sitl_plant.vehicle import Vehicle

KEY = bytes.fromhex("5e" * 32)
INT32_MAX = 0x7FFFFFFF
GCS_ID = (255, 190)
API_ID = (245, 190)
COMP_ID = (1, 191)


class Client:
    """A UDP endpoint with its own pymavlink codec (own sequence numbers)."""

    def __init__(self, sysid: int, compid: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # room for many seconds of telemetry between drains
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.addr = self.sock.getsockname()
        self.codec = new_codec(sysid, compid)
        self.sysid, self.compid = sysid, compid
        self.dest = None
        self.sign_ts = None  # signing timestamp (10 µs units) when signing
        self.key = None
        self.link_id = 0
        self.inbox: list = []

    def frame(self, msg) -> bytes:
        raw = msg.pack(self.codec)
        self.codec.seq = (self.codec.seq + 1) & 0xFF
        if self.key is not None:
            self.sign_ts += 1
            raw = sign_frame(raw, self.key, self.link_id, self.sign_ts)
        return raw

    def send(self, *msgs) -> bytes:
        data = b"".join(self.frame(m) for m in msgs)
        self.sock.sendto(data, self.dest)
        return data

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.dest)

    def drain(self) -> list:
        """Every message that arrived since the last drain (decoded with pymavlink)."""
        dec = new_codec(250, 0)
        out = []
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                break
            for f in split_frames(data):
                out.append(dec.decode(bytearray(f.buf)))
        self.inbox.extend(out)
        return out

    def of_type(self, t: str, msgs=None) -> list:
        return [m for m in (self.inbox if msgs is None else msgs) if m.get_type() == t]

    def close(self):
        self.sock.close()


class Rig:
    def __init__(self, *, signing: bool = True, lockstep: bool = False, vehicle=None,
                 tlog=None, truth_log=None, companion_link_id: int = 0):
        self.api = Client(*API_ID)
        self.gcs = Client(*GCS_ID)
        self.comp = Client(*COMP_ID)
        self.logs: list[str] = []
        cfg = ServerConfig(
            gcs_peer=self.gcs.addr, api_peer=self.api.addr,
            # the companion link binds a port of the kernel's choosing, as the GCS and API
            # links do: a port picked free beforehand and bound later could be taken in
            # between by one of those (it happened: EADDRINUSE in the hostile-input test)
            companion_bind=("127.0.0.1", 0), local_bind_host="127.0.0.1",
            signing_key=KEY if signing else None, lockstep=lockstep, speed_factor=0,
            tlog_path=tlog, truth_log_dir=truth_log, log=self.logs.append,
            companion_link_id=companion_link_id)
        self.vehicle = vehicle if vehicle is not None else Vehicle(seed=1)
        self.server = PlantServer(self.vehicle, self.vehicle.airframe, cfg)
        self.comp_port = self.server.companion.local[1]
        self.api.dest = ("127.0.0.1", self.server.api.local[1])
        self.gcs.dest = ("127.0.0.1", self.server.gcs.local[1])
        self.comp.dest = ("127.0.0.1", self.comp_port)
        if signing:
            self.comp.key = KEY
            self.comp.sign_ts = signing_time_now()

    # -- driving
    def pump(self, timeout: float = 0.02, rounds: int = 3) -> None:
        for _ in range(rounds):
            self.server.service(timeout)

    def tick(self, n: int = 1) -> None:
        for _ in range(n):
            self.server.tick()

    def run_s(self, seconds: float, answer_companion: bool = False) -> None:
        n = int(round(seconds / self.vehicle.tick_dt_s))
        for _ in range(n):
            self.server.tick()
            self.server.service(0.0)

    def command(self, client: Client, cmd: int, *params, target=(1, 1), pump=True):
        """COMMAND_LONG as MAVSDK and QGroundControl send it: unset params are NaN."""
        p = list(params) + [math.nan] * (7 - len(params))
        client.send(M.MAVLink_command_long_message(target[0], target[1], cmd, 0, *p))
        return self._answer(client, cmd, pump)

    def command_int(self, client: Client, cmd: int, *params, frame=None, x=INT32_MAX,
                    y=INT32_MAX, z=math.nan, target=(1, 1), pump=True):
        """COMMAND_INT (x/y degE7, INT32_MAX = unset; params 1-4 NaN when not given)."""
        p = list(params) + [math.nan] * (4 - len(params))
        f = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if frame is None else frame
        client.send(M.MAVLink_command_int_message(target[0], target[1], f, cmd, 0, 0, *p, x, y,
                                                  z))
        return self._answer(client, cmd, pump)

    def _answer(self, client, cmd, pump):
        if pump:
            self.pump()
            self.tick()
        msgs = client.drain()
        acks = [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        return (acks[-1] if acks else None), msgs

    def upload(self, client: Client, items, mission_type: int = 0, *, as_float=False):
        """Upload mission items (dicts of MISSION_ITEM_INT fields, or messages); returns the
        MISSION_ACK. ``as_float`` sends MISSION_ITEM (float lat/lon) as MAVProxy does."""
        msgs = [it if not isinstance(it, dict) else mission_item(i, mission_type=mission_type,
                                                                  as_float=as_float, **it)
                for i, it in enumerate(items)]
        client.send(M.MAVLink_mission_count_message(1, 1, len(msgs), mission_type))
        ack = None
        for _ in range(len(msgs) + 3):
            self.pump(0.02, 2)
            got = client.drain()
            for m in got:
                if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and \
                        m.mission_type == mission_type and m.seq < len(msgs):
                    client.send(msgs[m.seq])
                elif m.get_type() == "MISSION_ACK" and m.mission_type == mission_type:
                    ack = m
            if ack is not None:
                return ack
        return ack

    def counters(self, link: str):
        return getattr(self.server, link).counters

    def close(self):
        self.server.close()
        for c in (self.api, self.gcs, self.comp):
            c.close()


def texts(msgs) -> list[str]:
    """STATUSTEXT texts, chunked ones (same non-zero id) joined as MAVLink 2 receivers do
    (a text ends at its first chunk shorter than the field; lost chunks are marked)."""
    asm = StatusTextAssembler()
    out: list[str] = []
    for m in msgs:
        if m.get_type() != "STATUSTEXT":
            continue
        src = (m.get_srcSystem(), m.get_srcComponent())
        out += [t for _, t in asm.add(src, m.severity, m.text, m.id, m.chunk_seq)]
    return out + [t for _, t in asm.flush()]


def mission_item(seq: int, *, command=M.MAV_CMD_NAV_WAYPOINT,
                 frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, lat=47.397742, lon=8.545594,
                 alt=10.0, p1=math.nan, p2=math.nan, p3=math.nan, p4=math.nan, x=None, y=None,
                 mission_type=0, as_float=False, current=0, autocontinue=1):
    """One mission item as a real client sends it (unset params NaN), int or float form."""
    if as_float:
        fx = lat if x is None else x
        fy = lon if y is None else y
        fframe = {M.MAV_FRAME_GLOBAL_INT: M.MAV_FRAME_GLOBAL,
                  M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                  M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: M.MAV_FRAME_GLOBAL_TERRAIN_ALT}.get(frame,
                                                                                       frame)
        return M.MAVLink_mission_item_message(1, 1, seq, fframe, command, current, autocontinue,
                                              p1, p2, p3, p4, fx, fy, alt, mission_type)
    ix = int(round(lat * 1e7)) if x is None else x
    iy = int(round(lon * 1e7)) if y is None else y
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, command, current, autocontinue,
                                              p1, p2, p3, p4, ix, iy, alt, mission_type)


def vehicle_snapshot(server) -> tuple:
    """Everything input may change, for 'a rejected input changed nothing' assertions."""
    v = server.vehicle
    ap = v.autopilot
    return (
        tuple(v.mode), v.armed, id(ap.traj), ap.mission_current, ap.mission_finished,
        tuple((it.seq, it.command, it.frame, it.x, it.y, it.z) for it in ap.mission),
        tuple(ap.home_ned), tuple(ap.home_geo), len(ap.geofence.zones), tuple(ap.rally_ned),
        ap.roi_ned, ap._cruise_override, ap._mission_speed, ap.fence_enabled,
        v.params.version, v.failed_motors, v.override_engaged, ap._ob_sp,
        tuple(tuple(sorted(sch.interval_us.items())) for sch in server.streams.values()),
        tuple(len(st) for st in server.mission.stores.values()),
    )


def truth_finite(vehicle) -> bool:
    t = vehicle.truth
    import numpy as np

    return bool(all(np.all(np.isfinite(a)) for a in (t.pos_N_m, t.vel_N_m_s, t.q_NB,
                                                     t.omega_B_rad_s, t.omega_rpm)))
