"""Start ``hexftc plant`` (the real console script) as a subprocess on free ports."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

from tests.conftest import free_udp_port

HEXFTC = str(Path(sys.executable).with_name("hexftc"))
# the ground links' local ports: any free one, never the derived fixed ones (peer + 4020 /
# peer + 40, as PX4 SITL), which two plants started in parallel would both try to bind
ANY_LOCAL_PORTS = ("--gcs-local-port", "0", "--api-local-port", "0")


class PlantProcess:
    def __init__(self, *extra: str, ready_timeout_s: float = 60.0):
        self.api_port = free_udp_port()
        self.gcs_port = free_udp_port()
        self.companion_port = free_udp_port()
        cmd = [HEXFTC, "plant", "--api-port", str(self.api_port), "--gcs-port",
               str(self.gcs_port), "--companion-port", str(self.companion_port),
               "--companion-bind", "127.0.0.1", *ANY_LOCAL_PORTS, *extra]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=env)
        self.ready_line = self._wait_ready(ready_timeout_s)
        self.stderr_text = ""
        self.returncode = None

    def _wait_ready(self, timeout_s: float) -> str:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            r, _, _ = select.select([self.proc.stdout], [], [], 0.5)
            if r:
                line = self.proc.stdout.readline()
                if line.startswith("hexftc plant ready:"):
                    return line.strip()
            if self.proc.poll() is not None:
                err = self.proc.stderr.read()
                raise RuntimeError(f"plant exited ({self.proc.returncode}): {err}")
        self.kill()
        raise RuntimeError("plant did not print its ready line")

    def stop(self, timeout_s: float = 20.0) -> tuple[int, str]:
        """SIGINT, wait for the clean exit; returns (status, stderr)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            _, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        self.stderr_text = err
        self.returncode = self.proc.returncode
        return self.returncode, err

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()
