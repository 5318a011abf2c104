"""Telemetry logs (.tlog) as MAVProxy and QGroundControl write them.

A .tlog is a plain sequence of records: an 8-byte big-endian timestamp in microseconds since
the Unix epoch, followed by one MAVLink frame. pymavlink's ``mavlogdump.py`` and
``mavutil.mavlink_connection("file.tlog")`` read it.

The plant logs every frame it sends and every frame it accepts, on every link, with MAVLink 2
signatures stripped (flag cleared, CRC recomputed) so the log carries no signing material and
opens with any reader. The record timestamp is ``start_unix_us + sim_time_us``: the wall-clock
time the plant started plus simulation time, so a lockstep run's log has simulation timing
while still looking like an ordinary dated log.
"""

from __future__ import annotations

import struct
from pathlib import Path

from hexcore.errors import ConfigError
from hexcore.mavframe import strip_signature

__all__ = ["TlogWriter"]

_TS = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: str | Path, start_unix_us: int, buffer_bytes: int = 1 << 16):
        self.path = Path(path)
        try:
            if self.path.parent and not self.path.parent.exists():
                self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "wb", buffering=buffer_bytes)  # noqa: SIM115
        except OSError as e:
            raise ConfigError(f"{self.path}: cannot write tlog ({e.strerror or e})") from None
        self.start_unix_us = int(start_unix_us)
        self.frames = 0

    def write(self, sim_time_us: int, frame: bytes) -> None:
        """Log one frame (signed frames are stripped first)."""
        if frame[0] == 0xFD and frame[2] & 0x01:
            frame = strip_signature(frame)
        self._f.write(_TS.pack(self.start_unix_us + int(sim_time_us)))
        self._f.write(frame)
        self.frames += 1

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
