"""In-process closed loop: the plant's Vehicle and the CompanionLoop, tick by tick, no sockets.

``Harness`` advances :class:`sitl_plant.vehicle.Vehicle` one control tick, hands the resulting
:class:`~hexcore.messages.SensorFrame` to :class:`companion.loop.CompanionLoop`, and applies
its :class:`~hexcore.messages.OverrideCommand` exactly as the plant's MAVLink server would:
engagement first, then the command (it moves the motors from the next tick on), release,
mission actions (land / hold) and status texts. It records the truth for scoring at the tick
rate and, given ``truth_log_dir``, writes the same ``truth.csv`` / ``events.jsonl`` as
``hexftc plant --truth-log``. Faster than real time; seeded; no wall clock.

The companion never sees the truth: only the SensorFrame goes into ``loop.step``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from companion.loop import CompanionConfig, CompanionLoop
from hexcore.airframe import Airframe, load_airframe
from hexcore.frames import tilt_angle_rad
from sitl_plant.config import PlantConfig
from sitl_plant.vehicle import Vehicle

__all__ = ["Harness", "FlightRecord"]


@dataclass
class FlightRecord:
    """Truth at every tick (arrays grow as the flight goes)."""

    t_s: list = field(default_factory=list)
    pos_N_m: list = field(default_factory=list)
    vel_N_m_s: list = field(default_factory=list)
    tilt_deg: list = field(default_factory=list)
    yaw_rate_rad_s: list = field(default_factory=list)
    target_N_m: list = field(default_factory=list)
    override: list = field(default_factory=list)
    est_pos_N_m: list = field(default_factory=list)
    nees: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=float) for k, v in self.__dict__.items()}


class Harness:
    def __init__(self, airframe: Airframe | str | None = None,
                 plant: PlantConfig | None = None, companion: CompanionConfig | None = None,
                 seed: int = 0, truth_log_dir=None, with_companion: bool = True,
                 record_nees: bool = False, controller_factory=None):
        af = airframe if isinstance(airframe, Airframe) else load_airframe(airframe)
        self.af = af
        self.vehicle = Vehicle(af, plant or PlantConfig(), seed=seed)
        self.loop = (CompanionLoop(af, companion or CompanionConfig(),
                                   controller_factory=controller_factory)
                     if with_companion else None)
        self.rec = FlightRecord()
        self.record_nees = record_nees
        self.statustexts: list[tuple[float, int, str]] = []
        self.actions: list[tuple[float, str]] = []
        self._writer = None
        self._events_written = 0
        if truth_log_dir is not None:
            from sitl_plant.link.truthlog import TruthLogWriter

            self._writer = TruthLogWriter(truth_log_dir, af.n_rotors)
        self.frame = None

    # ------------------------------------------------------------------ stepping
    def tick(self):
        v = self.vehicle
        frame = v.tick()
        self.frame = frame
        if self.loop is not None:
            ans = self.loop.step(frame)
            if ans.engage:
                v.engage_override(True)
            if ans.command is not None:
                v.submit_override(ans.command)
            if ans.release:
                v.engage_override(False)
            for action in self.loop.pop_actions():
                self.actions.append((v.time_us * 1e-6, action))
                if action == "land":
                    v.land()
                elif action == "hold":
                    v.hold()
            for sev, text in self.loop.pop_statustexts():
                self.statustexts.append((v.time_us * 1e-6, sev, text))
                v.record_event("companion_status", text=text, severity=sev)
        self._record(frame)
        return frame

    def _record(self, frame) -> None:
        tr = self.vehicle.truth
        r = self.rec
        r.t_s.append(tr.time_us * 1e-6)
        r.pos_N_m.append(np.array(tr.pos_N_m, float))
        r.vel_N_m_s.append(np.array(tr.vel_N_m_s, float))
        r.tilt_deg.append(math.degrees(tilt_angle_rad(np.asarray(tr.q_NB, float))))
        r.yaw_rate_rad_s.append(float(tr.omega_B_rad_s[2]))
        tg = frame.target
        r.target_N_m.append(np.array(tg.pos_N_m, float) if tg is not None else np.full(3, np.nan))
        r.override.append(1.0 if tr.override else 0.0)
        if self.loop is not None:
            r.est_pos_N_m.append(self.loop.ekf.pos_N_m.copy())
            if self.record_nees and self.loop.ekf.initialised:
                r.nees.append(self.loop.ekf.nees(tr.pos_N_m, tr.vel_N_m_s, tr.q_NB))
        if self._writer is not None:
            self._writer.maybe_write(tr, frame)
            evs = self.vehicle.events
            for ev in evs[self._events_written:]:
                self._writer.event(ev)
            self._events_written = len(evs)

    def run(self, duration_s: float, until=None) -> None:
        """Tick for ``duration_s`` of simulation time (or until ``until(harness)`` is true)."""
        n = int(round(duration_s / self.vehicle.tick_dt_s))
        for _ in range(n):
            self.tick()
            if until is not None and until(self):
                break

    def run_until_converged(self, timeout_s: float = 20.0) -> bool:
        self.run(timeout_s, until=lambda h: h.loop is None or h.loop.converged)
        return self.loop is None or self.loop.converged

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    # ------------------------------------------------------------------ scoring helpers
    def fault_times_us(self) -> list[tuple[int, int]]:
        return [(e.time_us, e.data.get("motor")) for e in self.vehicle.events if e.kind == "fault"]

    def detection_latency_ms(self) -> float | None:
        f = self.fault_times_us()
        if not f or self.loop is None or self.loop.detection_time_us < 0:
            return None
        return (self.loop.detection_time_us - f[0][0]) / 1000.0
