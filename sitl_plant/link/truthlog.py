"""Truth log for scoring: ``truth.csv`` (100 Hz) and ``events.jsonl`` (docs/ARCHITECTURE.md).

Sensor faults are columns too (:data:`hexcore.sensorfaults.TRUTH_COLUMNS`: a code per unit,
the GPS glitch's offset), so a reader sees when each sensor was faulty without the events.

The columns, their units and the events' keys are :mod:`hexcore.wire.truth_schema`'s (the
readers in ``mission/logs.py`` use the same names). Ground truth goes to files for scoring
only; it is never sent on any MAVLink link.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from hexcore.errors import ConfigError
from hexcore.frames import euler_from_quat
from hexcore.sensorfaults import FAULT_CODES, SENSOR_UNITS
from hexcore.wire import truth_schema as ts

__all__ = ["TruthLogWriter"]


class TruthLogWriter:
    def __init__(self, directory: str | Path, n_motors: int, rate_hz: float = ts.RATE_HZ):
        self.dir = Path(directory)
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            self._csv = open(self.dir / ts.TRUTH_FILE, "w", buffering=1 << 16)  # noqa: SIM115
            self._ev = open(self.dir / ts.EVENTS_FILE, "w", buffering=1)  # noqa: SIM115
        except OSError as e:
            raise ConfigError(f"{self.dir}: cannot write truth log ({e.strerror or e})") from None
        self.n = int(n_motors)
        self.period_us = int(round(1e6 / rate_hz))
        self._next_us = 0
        # the columns and their order: hexcore.wire.truth_schema (the readers' names too);
        # motor torque model (docs/plant.md "Motors"): τ_m per motor, Σ τ_m ω, ∫ Σ τ_m ω dt
        self._csv.write(",".join(ts.columns(self.n)) + "\n")

    def due(self, time_us: int) -> bool:
        """Whether a row is due at ``time_us`` (lets callers skip building the truth)."""
        return int(time_us) >= self._next_us

    def maybe_write(self, truth, frame) -> None:
        """Write one row if the 100 Hz schedule says so."""
        t = int(truth.time_us)
        if t < self._next_us:
            return
        self._next_us = t - (t % self.period_us) + self.period_us
        q = np.asarray(truth.q_NB, dtype=float)
        rpy = np.degrees(euler_from_quat(q))
        cmd = (np.asarray(frame.motors.command, dtype=float)
               if frame is not None and frame.motors is not None else np.full(self.n, math.nan))
        override = int(bool(frame is not None and frame.motors is not None
                            and frame.motors.source == "override"))
        wind = getattr(truth, "wind_N_m_s", None)
        wind = np.zeros(3) if wind is None else np.asarray(wind, dtype=float)
        sf = dict(getattr(truth, "sensor_faults", ()) or ())
        codes = [FAULT_CODES[sf.get(u, "ok")] for u in SENSOR_UNITS]
        off = getattr(truth, "gps_offset_N_m", (0.0, 0.0))
        vals = [t * 1e-6, *truth.pos_N_m, *truth.vel_N_m_s, *q, *rpy, *truth.omega_B_rad_s,
                *np.asarray(truth.omega_rpm, dtype=float)[: self.n], *cmd[: self.n], override,
                *wind, *codes, float(off[0]), float(off[1])]
        tau = getattr(truth, "motor_torque_Nm", None)
        tau = np.full(self.n, math.nan) if tau is None else np.asarray(tau, dtype=float)
        vals += [*tau[: self.n], getattr(truth, "shaft_power_W", math.nan),
                 getattr(truth, "shaft_energy_J", math.nan)]
        self._csv.write(",".join(_fmt(v) for v in vals) + "\n")

    def event(self, ev) -> None:
        """One line ``{"t_s", "kind", <data>}``. A data key that would overwrite ``kind``
        (a fault's own kind: off/partial/stuck/ok) is written as ``type``."""
        rec = {ts.EVENT_TIME: int(ev.time_us) * 1e-6, ts.EVENT_KIND: ev.kind}
        for k, v in _jsonable(ev.data).items():
            if k == ts.EVENT_KIND:
                k = ts.EVENT_KIND_RENAMED
            elif k == ts.EVENT_TIME:
                k = ts.EVENT_TIME_RENAMED
            rec[k] = v
        self._ev.write(json.dumps(rec) + "\n")

    def close(self) -> None:
        for f in (self._csv, self._ev):
            if not f.closed:
                f.close()


def _fmt(v) -> str:
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{float(v):.6g}"


def _jsonable(d: dict) -> dict:
    out = {}
    for k, v in (d or {}).items():
        if isinstance(v, np.ndarray):
            v = v.tolist()
        elif isinstance(v, np.generic):
            v = v.item()
        elif isinstance(v, tuple):
            v = list(v)
        if isinstance(v, float) and not math.isfinite(v):
            v = None
        out[str(k)] = v
    return out
