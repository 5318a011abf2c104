"""Real processes for the override lifecycle tests and benchmark: a plant hovering armed
(``--initial-altitude``), a signed companion, a GCS socket that injects failures and hears
STATUSTEXT; kill -9, SIGSTOP/SIGCONT and restarts of either process. Every line either
process prints is kept with the wall time it was read."""

from __future__ import annotations

import math
import os
import re
import secrets
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from hexcore.mavframe import split_frames
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec
from tests.conftest import free_udp_port

BIN = str(Path(sys.executable).with_name("hexftc"))
EVENT = re.compile(r"hexftc plant: t=([0-9.]+) s (\S+)(.*)")


class Proc:
    """A subprocess whose stdout and stderr lines are collected as (wall time, line)."""

    def __init__(self, args: list[str]):
        self.args = args
        # SIGINT back to its default: a suite started in the background runs with it ignored,
        # which children inherit, and stop()'s Ctrl-C would then never reach the companion
        self.p = subprocess.Popen([BIN, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                                  preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        self.out: list[tuple[float, str]] = []
        self.err: list[tuple[float, str]] = []
        self._pumps = [threading.Thread(target=self._pump, args=(stream, sink), daemon=True)
                       for stream, sink in ((self.p.stdout, self.out), (self.p.stderr, self.err))]
        for t in self._pumps:
            t.start()

    @staticmethod
    def _pump(stream, sink):
        for line in stream:
            sink.append((time.monotonic(), line.rstrip()))

    def wait_line(self, needle: str, timeout_s: float, stream: str = "out", after: float = 0.0):
        """(wall time, line) of the first line containing needle read after ``after``."""
        sink = self.out if stream == "out" else self.err
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for t, line in list(sink):
                if t >= after and needle in line:
                    return t, line
            if self.p.poll() is not None and not any(needle in x for _, x in sink):
                break
            time.sleep(0.02)
        raise AssertionError(f"{self.args[0]}: no line with {needle!r} in {timeout_s} s; "
                             f"stdout {self.out[-5:]}, stderr {self.err[-8:]}")

    def events(self, kind: str | None = None) -> list[tuple[float, float, str, str]]:
        """Plant event lines: (wall time read, sim time s, kind, rest)."""
        out = []
        for t, line in list(self.err):
            m = EVENT.match(line)
            if m and (kind is None or m.group(2) == kind):
                out.append((t, float(m.group(1)), m.group(2), m.group(3).strip()))
        return out

    def signal(self, sig) -> None:
        if self.p.poll() is None:
            os.kill(self.p.pid, sig)

    def stop(self) -> int:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
            try:
                self.p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(timeout=5)
        # the pumps end at the pipes' EOF: wait for them, so the last lines (the stop summary)
        # are read however busy the machine is (a fixed 0.1 s lost them under load)
        for t in self._pumps:
            t.join(timeout=10)
        return self.p.returncode

    def kill9(self) -> float:
        t = time.monotonic()
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGKILL)
            self.p.wait(timeout=5)
        return t


class Gcs:
    """A ground station socket on the plant's GCS port: commands and STATUSTEXT."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.sock.settimeout(0.05)
        self.codec = new_codec(255, 190)
        self.dec = new_codec(250, 0)
        self.plant = None
        self.texts: list[tuple[float, str]] = []
        self._stop = False
        self._t = threading.Thread(target=self._rx, daemon=True)
        self._t.start()

    def _rx(self):
        while not self._stop:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            self.plant = addr
            for f in split_frames(data):
                if f.msgid == M.MAVLINK_MSG_ID_STATUSTEXT:
                    try:
                        m = self.dec.decode(bytearray(f.buf))
                    except Exception:  # noqa: BLE001 - a test helper: ignore what it can't read
                        continue
                    self.texts.append((time.monotonic(), str(m.text)))

    def command(self, cmd: int, *params) -> None:
        p = list(params) + [math.nan] * (7 - len(params))
        raw = M.MAVLink_command_long_message(1, 1, cmd, 0, *p).pack(self.codec)
        self.codec.seq = (self.codec.seq + 1) & 0xFF
        end = time.monotonic() + 10
        while self.plant is None and time.monotonic() < end:
            time.sleep(0.05)
        self.sock.sendto(raw, self.plant)

    def fail_motor(self, motor: int, kind: int = 1) -> None:
        """MAV_CMD_INJECT_FAILURE: unit motor (101), type (1 off, 0 ok), instance."""
        self.command(M.MAV_CMD_INJECT_FAILURE, 101, kind, motor)

    def close(self):
        self._stop = True
        self._t.join(timeout=1)
        self.sock.close()


class Stack:
    """Plant (hovering armed at 5 m, signed companion link) + companion + GCS socket."""

    def __init__(self, tmp: Path, speed: float = 1.0, altitude: float = 5.0):
        self.tmp = Path(tmp)
        self.key = self.tmp / "link.key"
        self.key.write_text(secrets.token_hex(32) + "\n")
        self.speed = speed
        self.altitude = altitude
        self.gcs = Gcs()
        self.api_port = free_udp_port()
        self.comp_port = free_udp_port()
        self.plant: Proc | None = None
        self.companion: Proc | None = None
        self.plants: list[Proc] = []
        self.companions: list[Proc] = []

    def start_plant(self, n: int = 0) -> Proc:
        args = ["plant", "--signing-key", str(self.key), "--initial-altitude",
                str(self.altitude), "--speed-factor", str(self.speed), "--param",
                "SYS_FAILURE_EN=1", "--gcs-port", str(self.gcs.port), "--api-port",
                str(self.api_port), "--gcs-local-port", "0", "--api-local-port", "0",
                "--companion-port", str(self.comp_port), "--companion-bind", "127.0.0.1",
                "--stats-json", str(self.tmp / f"plant{n}.json"),
                "--truth-log", str(self.tmp / f"truth{n}")]
        self.plant = Proc(args)
        self.plants.append(self.plant)
        self.plant.wait_line("hexftc plant ready:", 60)
        return self.plant

    def start_companion(self) -> Proc:
        self.companion = Proc(["companion", "--connect", f"udpout:127.0.0.1:{self.comp_port}",
                               "--signing-key", str(self.key)])
        self.companions.append(self.companion)
        return self.companion

    def converged(self, after: float = 0.0, timeout_s: float = 60.0) -> float:
        return self.companion.wait_line("estimate converged", timeout_s, after=after)[0]

    def close(self):
        for p in self.companions + self.plants:
            try:
                p.stop()
            except Exception:  # noqa: BLE001
                p.p.kill()
        self.gcs.close()
