"""An in-process PlantServer on loopback with raw UDP clients speaking pymavlink bytes.

The server is driven step by step (``tick``/``pump``), so protocol tests are deterministic
and need no threads; every byte still crosses a real UDP socket.
"""

from __future__ import annotations

import socket
import time

from hexcore.mavframe import sign_frame, split_frames
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec
from sitl_plant.link.server import PlantServer, ServerConfig
from sitl_plant.vehicle import Vehicle
from tests.conftest import free_udp_port

KEY = bytes.fromhex("5e" * 32)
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
        self.comp_port = free_udp_port()
        self.logs: list[str] = []
        cfg = ServerConfig(
            gcs_peer=self.gcs.addr, api_peer=self.api.addr,
            companion_bind=("127.0.0.1", self.comp_port), local_bind_host="127.0.0.1",
            signing_key=KEY if signing else None, lockstep=lockstep, speed_factor=0,
            tlog_path=tlog, truth_log_dir=truth_log, log=self.logs.append,
            companion_link_id=companion_link_id)
        self.vehicle = vehicle if vehicle is not None else Vehicle(seed=1)
        self.server = PlantServer(self.vehicle, self.vehicle.airframe, cfg)
        self.api.dest = ("127.0.0.1", self.server.api.local[1])
        self.gcs.dest = ("127.0.0.1", self.server.gcs.local[1])
        self.comp.dest = ("127.0.0.1", self.comp_port)
        if signing:
            self.comp.key = KEY
            self.comp.sign_ts = int((time.time() - 1420070400) * 100_000)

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
        p = list(params) + [0.0] * (7 - len(params))
        client.send(M.MAVLink_command_long_message(target[0], target[1], cmd, 0, *p))
        if pump:
            self.pump()
            self.tick()
        msgs = client.drain()
        acks = [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        return (acks[-1] if acks else None), msgs

    def counters(self, link: str):
        return getattr(self.server, link).counters

    def close(self):
        self.server.close()
        for c in (self.api, self.gcs, self.comp):
            c.close()


def texts(msgs) -> list[str]:
    """STATUSTEXT texts, chunked ones (same non-zero id) joined as MAVLink 2 receivers do."""
    out: list[str] = []
    open_id = None
    for m in msgs:
        if m.get_type() != "STATUSTEXT":
            continue
        t = m.text
        t = t.decode() if isinstance(t, bytes) else t
        if m.id and m.id == open_id:
            out[-1] += t
        else:
            out.append(t)
        open_id = m.id if m.id else None
    return out
