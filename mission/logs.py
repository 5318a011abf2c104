"""Readers for what a flight leaves behind: the plant's truth log, its .tlog, the mission's
telemetry. They turn files into the plain data :mod:`mission.scoring` scores.

- ``truth.csv`` / ``events.jsonl`` (``hexftc plant --truth-log DIR``, docs/ARCHITECTURE.md):
  :func:`read_truth`, :func:`read_events`.
- the plant's ``.tlog`` (``--tlog``): :func:`read_companion_status` collects what the
  companion reported (STATUSTEXT, ``NAMED_VALUE_INT`` ``FTC_*``), forwarded by the plant
  and logged with simulation-time stamps. pymavlink reads the file.
- the mission's ``telemetry.csv``: :func:`read_mission_telemetry`.

Malformed rows are skipped and counted, never raised: a truncated log (a crash, a Ctrl-C)
still scores.
"""

from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexcore.errors import HexftcError
from hexcore.statustext import Assembler as StatusTextAssembler
from hexcore.wire import ftc_status as fs
from hexcore.wire import truth_schema as ts
from mission.scoring import Event, Track

COMPANION_COMPID = 191

#: Fault kinds the plant logs; a record whose ``kind`` is one of these (with a motor) is a
#: fault whose own ``kind`` field overwrote the event kind when the data was flattened.
_FAULT_KINDS = ("off", "partial", "stuck", "slow")


class LogError(HexftcError):
    """A log file is missing or unreadable."""


def _open(path: Path):
    try:
        return open(path, newline="")  # noqa: SIM115
    except OSError as e:
        raise LogError(f"{path}: cannot read ({e.strerror or e})") from None


def read_truth(directory: str | Path) -> tuple[Track, int]:
    """``truth.csv`` → (Track with rotor speeds, commands, override flag and quaternion, rows
    skipped)."""
    path = Path(directory) / ts.TRUTH_FILE
    with _open(path) as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise LogError(f"{path}: empty") from None
        col = {name: i for i, name in enumerate(header)}
        need = [ts.TIME, *ts.POS, *ts.VEL, *ts.EULER_DEG]
        missing = [c for c in need if c not in col]
        if missing:
            raise LogError(f"{path}: missing columns {', '.join(missing)}")
        n = 0
        while ts.omega_column(n + 1) in col:
            n += 1
        idx = [col[c] for c in need]
        idx_om = [col[ts.omega_column(i + 1)] for i in range(n)]
        idx_cmd = [col[ts.cmd_column(i + 1)] for i in range(n) if ts.cmd_column(i + 1) in col]
        i_ovr = col.get(ts.OVERRIDE)
        idx_q = [col[c] for c in ts.QUAT] if ts.QUAT[0] in col else []
        rows, skipped, last_t = [], 0, -math.inf
        for r in reader:
            try:
                vals = [float(r[i]) for i in idx]
                om = [float(r[i]) for i in idx_om]
                cm = [float(r[i]) for i in idx_cmd]
                ov = float(r[i_ovr]) if i_ovr is not None else 0.0
                qq = [float(r[i]) for i in idx_q]
            except (ValueError, IndexError):
                skipped += 1
                continue
            if not math.isfinite(vals[0]) or vals[0] <= last_t:
                skipped += 1
                continue
            last_t = vals[0]
            rows.append(vals + om + cm + qq + [ov])
    if not rows:
        raise LogError(f"{path}: no data rows")
    a = np.array(rows, dtype=float)
    k = 10
    om = a[:, k:k + n] if n else None
    nc = len(idx_cmd)
    cm = a[:, k + n:k + n + nc] if idx_cmd else None
    q = a[:, k + n + nc:k + n + nc + 4] if idx_q else None
    return Track(a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7:10], omega_rpm=om, cmd=cm,
                 override=a[:, -1], q_NB=q), skipped


def read_sensor_faults(directory: str | Path) -> dict[str, list[tuple[float, float, str]]]:
    """``truth.csv``'s sensor-fault columns (``hexcore.sensorfaults.TRUTH_COLUMNS``) as
    intervals: ``{unit: [(t_start_s, t_end_s, kind), ...]}`` (``t_end_s`` is the last row
    of the fault; a fault still active at the end of the log ends there). Logs written
    before the columns existed give ``{}``."""
    from hexcore.sensorfaults import SENSOR_UNITS, kind_from_code, truth_column

    path = Path(directory) / ts.TRUTH_FILE
    with _open(path) as f:
        reader = csv.reader(f)
        header = next(reader, None) or []
        col = {name: i for i, name in enumerate(header)}
        units = [u for u in SENSOR_UNITS if truth_column(u) in col]
        out: dict[str, list[tuple[float, float, str]]] = {u: [] for u in units}
        open_: dict[str, list] = {}
        for r in reader:
            try:
                t = float(r[col[ts.TIME]])
                codes = [int(float(r[col[truth_column(u)]])) for u in units]
            except (ValueError, IndexError, KeyError):
                continue
            for u, c in zip(units, codes, strict=True):
                cur = open_.get(u)
                if cur is not None and (c == 0 or cur[2] != kind_from_code(c)):
                    out[u].append(tuple(cur))
                    open_.pop(u)
                    cur = None
                if c != 0:
                    if cur is None:
                        open_[u] = [t, t, kind_from_code(c)]
                    else:
                        cur[1] = t
        for u, cur in open_.items():
            out[u].append(tuple(cur))
    return {u: v for u, v in out.items() if v}


def read_events(directory: str | Path) -> tuple[list[Event], int]:
    """``events.jsonl`` → (events sorted by time, lines skipped).

    Each line is ``{"t_s": …, "kind": …, <data>}``; the data keys become ``Event.data``.
    A fault record flattened as ``{"kind": "off", "motor": 1, …}`` (its data's ``kind``
    replacing the event's) is read back as kind ``fault`` with ``type`` ``off``.
    """
    path = Path(directory) / ts.EVENTS_FILE
    out, skipped = [], 0
    with _open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                d = json.loads(line)
                t = float(d.pop(ts.EVENT_TIME))
                kind = str(d.pop(ts.EVENT_KIND))
            except (ValueError, KeyError, TypeError):
                skipped += 1
                continue
            if not math.isfinite(t):
                skipped += 1
                continue
            if kind in _FAULT_KINDS and "motor" in d:
                d[ts.EVENT_KIND_RENAMED] = kind
                kind = "fault"
            out.append(Event(t, kind, d))
    out.sort(key=lambda e: e.t_s)
    return out, skipped


@dataclass
class CompanionLog:
    """What the companion said during a flight (simulation seconds)."""

    statustexts: list[tuple[float, int, str]] = field(default_factory=list)
    values: list[tuple[float, str, float]] = field(default_factory=list)  # (t_s, name, value)
    detection_s: float | None = None
    failed_motors: list[int] = field(default_factory=list)
    source: str = ""

    def first_value_time(self, name: str, pred) -> float | None:
        for t, n, v in self.values:
            if n == name and pred(v):
                return t
        return None


def _finish(log: CompanionLog) -> CompanionLog:
    for _t, name, v in log.values:
        if name == fs.NAME_DET_US and v >= 0 and log.detection_s is None:
            log.detection_s = v / 1e6
        if name == fs.NAME_FAILED and int(v):
            log.failed_motors = [i + 1 for i in range(32) if int(v) >> i & 1]
    if log.detection_s is None:  # no detection time reported: first non-zero FTC_FAILED
        log.detection_s = log.first_value_time(fs.NAME_FAILED, lambda v: int(v) != 0)
    return log


def companion_status_from_events(events: list[Event]) -> CompanionLog:
    """The companion's status as the plant logged it in ``events.jsonl``."""
    log = CompanionLog(source=ts.EVENTS_FILE)
    for e in events:
        if e.kind != "companion_status":
            continue
        if "text" in e.data:
            log.statustexts.append((e.t_s, int(e.data.get("severity", 6)), str(e.data["text"])))
        elif "name" in e.data:
            try:
                log.values.append((e.t_s, str(e.data["name"]), float(e.data["value"])))
            except (TypeError, ValueError):
                continue
    return _finish(log)


def read_companion_status(tlog: str | Path) -> CompanionLog:
    """The companion's STATUSTEXT and ``FTC_*`` values from a plant ``.tlog``.

    The plant stamps each record with ``start_unix + simulation time``; the start is
    recovered from its SYSTEM_TIME (``time_unix_usec − time_boot_ms``), so the times
    returned are simulation seconds.
    """
    path = Path(tlog)
    if not path.exists():
        raise LogError(f"{path}: no such tlog")
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(path), robust_parsing=True)
    start_s = None
    raw: list[tuple[float, object]] = []
    try:
        while True:
            msg = m.recv_match(type=["SYSTEM_TIME", "STATUSTEXT", "NAMED_VALUE_INT",
                                     "NAMED_VALUE_FLOAT"], blocking=False)
            if msg is None:
                break
            t = getattr(msg, "_timestamp", None)
            if t is None:
                continue
            if msg.get_type() == "SYSTEM_TIME":
                if start_s is None and msg.get_srcComponent() == 1 and msg.time_unix_usec > 0:
                    start_s = msg.time_unix_usec / 1e6 - msg.time_boot_ms / 1e3
                continue
            if msg.get_srcComponent() == COMPANION_COMPID:
                raw.append((t, msg))
    finally:
        m.close()
    log = CompanionLog(source=path.name)
    if start_s is None:
        start_s = raw[0][0] if raw else 0.0
        log.source += " (no SYSTEM_TIME: times relative to the first companion message)"
    seen_text = set()
    asm = StatusTextAssembler()  # MAVLink 2 long texts: chunks joined, as receivers do
    for t, msg in raw:
        ts = t - start_s
        if msg.get_type() == "STATUSTEXT":
            text = msg.text.rstrip("\x00") if isinstance(msg.text, str) else str(msg.text)
            msg_id, seq = int(getattr(msg, "id", 0) or 0), int(getattr(msg, "chunk_seq", 0) or 0)
            key = (round(ts, 3), msg_id, seq, text)
            if key in seen_text:  # the same frame logged once per link
                continue
            seen_text.add(key)
            for sev, whole in asm.add(msg.get_srcSystem(), int(msg.severity), text, msg_id, seq):
                log.statustexts.append((ts, sev, whole))
        else:
            name = msg.name.rstrip("\x00") if isinstance(msg.name, str) else str(msg.name)
            log.values.append((ts, name, float(msg.value)))
    if raw:  # a long text cut short by the end of the log
        log.statustexts += [(raw[-1][0] - start_s, sev, text) for sev, text in asm.flush()]
    return _finish(log)


def read_mission_telemetry(directory: str | Path) -> Track | None:
    """The mission's ``telemetry.csv`` (what the script saw), or None if absent/empty."""
    path = Path(directory) / "telemetry.csv"
    if not path.exists():
        return None
    try:
        a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError:
        return None
    if a.size == 0 or a.shape[1] < 10:
        return None
    keep = np.concatenate([[True], np.diff(a[:, 0]) > 0])
    a = a[keep]
    return Track(a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7:10])
