"""A trivial companion for benchmarks and experiments: answers every sensor datagram.

It sends a HEARTBEAT as system 1 / component 191, then for every datagram that holds a
tick's HIGHRES_IMU frames replies with one SET_ACTUATOR_CONTROL_TARGET whose ``time_usec``
is the tick's time (the last HIGHRES_IMU's), signed when a key is given. It does no
estimation and no control: it measures the plant's link and pacing, not a controller.
:func:`start_plant` starts ``hexftc plant`` on free ports with ``--initial-altitude 10`` so
that the vehicle is flying and its controller runs every tick. Used by
``benchmarks/lockstep.py`` and ``benchmarks/latency.py``; also the smallest example of the
companion side of the link (docs/mavlink.md).
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

from hexcore.mavframe import sign_frame, split_frames
from hexcore.wire.signing import TimestampClock
from sitl_plant.link.mav import mavlink as M

HEXFTC = str(Path(sys.executable).with_name("hexftc"))
HIGHRES_IMU = M.MAVLINK_MSG_ID_HIGHRES_IMU


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fly(extra: list[str], key: bytes | None, tmp: Path, same_core: bool = False) -> dict:
    """Run ``hexftc plant`` (with ``extra`` options and a companion link signed with ``key``,
    or unsigned) against :func:`serve` until it stops; return the plant's ``--stats-json``
    summary plus ``client_answers``. ``same_core`` pins both processes to CPU 0."""
    import json
    import os

    stats = tmp / "stats.json"
    extra = [*extra, "--stats-json", str(stats)]
    if key is not None:
        kf = tmp / "link.key"
        kf.write_text(key.hex() + "\n")
        extra += ["--signing-key", str(kf)]
    else:
        extra += ["--no-signing"]
    if same_core:
        os.sched_setaffinity(0, {0})
    port = free_port()
    plant = start_plant(*extra, companion_port=port)
    if same_core:
        os.sched_setaffinity(plant.pid, {0})
    try:
        answers = serve(port, key)
        plant.wait(timeout=60)
    finally:
        if plant.poll() is None:
            plant.kill()
    s = json.loads(stats.read_text())
    s["client_answers"] = answers
    return s


def start_plant(*extra: str, companion_port: int) -> subprocess.Popen:
    cmd = [HEXFTC, "plant", "--api-port", str(free_port()), "--gcs-port", str(free_port()),
           "--companion-bind", "127.0.0.1", "--companion-port", str(companion_port),
           "--gcs-local-port", "0", "--api-local-port", "0",  # never a fixed derived port
           "--initial-altitude", "10", "-q", *extra]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    if not line.startswith("hexftc plant ready:"):
        p.kill()
        raise RuntimeError(f"plant did not start: {line}{p.stderr.read()}")
    return p


def serve(companion_port: int, key: bytes | None, stop_after_idle_s: float = 2.0) -> int:
    """Answer every tick until the plant goes quiet. Returns the number of answers."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    plant = ("127.0.0.1", companion_port)
    mav = M.MAVLink(None, srcSystem=1, srcComponent=191)
    clock = TimestampClock()  # the outgoing rule both ends use: max(now, last + 1)

    def out(msg) -> bytes:
        raw = msg.pack(mav)
        if key is not None:
            raw = sign_frame(raw, key, 0, clock.next())
        return raw

    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0,
                                     0, M.MAV_STATE_ACTIVE, 3)
    sock.sendto(out(hb), plant)
    sock.settimeout(stop_after_idle_s)
    answers = 0
    controls = [0.0] * 8
    last_hb = time.monotonic()
    while True:
        try:
            data = sock.recv(65535)
        except TimeoutError:
            break
        t_us = None
        for f in split_frames(data):
            if f.msgid == HIGHRES_IMU:
                t_us = int.from_bytes(f.buf[10:18], "little")
        if t_us is None:
            continue
        reply = out(M.MAVLink_set_actuator_control_target_message(t_us, 0, 1, 1, controls))
        now = time.monotonic()
        if now - last_hb > 0.5:
            reply += out(hb)
            last_hb = now
        sock.sendto(reply, plant)
        answers += 1
    sock.close()
    return answers
