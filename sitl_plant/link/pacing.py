"""Wall-clock pacing of simulation time, and the lockstep gate.

:class:`Pacer` maps simulation time onto the wall clock at ``speed_factor``× (0 = as fast as
possible). When the loop falls more than ``max_lag_s`` behind (a slow machine, a debugger
pause), it re-anchors instead of sprinting to catch up, and counts the slip: simulation time
then runs slower than asked, which :attr:`achieved_speed` reports honestly. While the
companion's override is engaged the server passes a tighter bound (a quarter of
``COM_OVR_LOSS_T`` of simulation time, see ``PlantServer.catch_up_limit_s``): a catch-up
burst runs ticks faster than the companion can answer them, and must never by itself
look like a silent companion.

:class:`LockstepGate` holds the next tick until the companion has answered the last sensor
frame (SET_ACTUATOR_CONTROL_TARGET whose ``time_usec`` equals the frame's time). With no
companion heard for ``alive_s`` it opens, so the plant runs free at the speed factor; an
answer that never comes (a lost datagram) opens it after ``answer_timeout_s`` and is counted.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable

__all__ = ["Pacer", "LockstepGate"]


class Pacer:
    def __init__(self, speed_factor: float, clock: Callable[[], float] = time.monotonic,
                 max_lag_s: float = 0.2):
        if not speed_factor >= 0:
            raise ValueError("speed_factor must be >= 0")
        self.speed = float(speed_factor)
        self.clock = clock
        self.max_lag_s = float(max_lag_s)
        self.slips = 0
        self._wall0 = clock()
        self._sim0_us = 0
        self._start_wall = self._wall0
        self._start_sim_us = 0

    @property
    def unpaced(self) -> bool:
        return self.speed == 0

    def start(self, sim_us: int) -> None:
        self._wall0 = self._start_wall = self.clock()
        self._sim0_us = self._start_sim_us = int(sim_us)

    def due_at(self, sim_us: int) -> float:
        """Wall-clock time at which simulation time ``sim_us`` is due."""
        if self.speed == 0:
            return float("-inf")
        return self._wall0 + (sim_us - self._sim0_us) * 1e-6 / self.speed

    def check_lag(self, sim_us: int, now: float | None = None,
                  max_lag_s: float | None = None) -> None:
        """Re-anchor if the tick for ``sim_us`` is more than ``max_lag_s`` overdue (default:
        the pacer's own bound; the server passes a tighter one while the companion's
        override is engaged, so a stall of the plant is never followed by a burst of ticks
        the companion has no chance to answer)."""
        if self.speed == 0:
            return
        now = self.clock() if now is None else now
        lag = self.max_lag_s if max_lag_s is None else min(self.max_lag_s, max_lag_s)
        if now - self.due_at(sim_us) > lag:
            self._wall0 = now
            self._sim0_us = int(sim_us)
            self.slips += 1

    def achieved_speed(self, sim_us: int, now: float | None = None) -> float:
        now = self.clock() if now is None else now
        wall = now - self._start_wall
        return (sim_us - self._start_sim_us) * 1e-6 / wall if wall > 0 else 0.0


class LockstepGate:
    def __init__(self, enabled: bool, clock: Callable[[], float] = time.monotonic,
                 alive_s: float = 1.0, answer_timeout_s: float = 0.5):
        self.enabled = bool(enabled)
        self.clock = clock
        self.alive_s = float(alive_s)
        self.answer_timeout_s = float(answer_timeout_s)
        self.awaiting_us: int | None = None
        self._since = 0.0
        self._last_alive = -1e18
        self.counters: Counter = Counter()

    def companion_seen(self, now: float | None = None) -> None:
        self._last_alive = self.clock() if now is None else now

    def companion_alive(self, now: float | None = None) -> bool:
        now = self.clock() if now is None else now
        return now - self._last_alive <= self.alive_s

    def sent(self, tick_us: int, now: float | None = None) -> None:
        """A sensor frame for ``tick_us`` went out; hold the next tick if in lockstep."""
        now = self.clock() if now is None else now
        if self.enabled and self.companion_alive(now):
            self.awaiting_us = int(tick_us)
            self._since = now
        else:
            self.awaiting_us = None

    def answered(self, time_usec: int) -> bool:
        """An authenticated answer arrived; True if it was the one awaited."""
        if self.awaiting_us is None:
            return False
        if int(time_usec) == self.awaiting_us:
            self.awaiting_us = None
            self.counters["answered"] += 1
            return True
        if int(time_usec) < self.awaiting_us:
            self.counters["stale_answers"] += 1
        else:
            self.counters["future_answers"] += 1
        return False

    def is_open(self, now: float | None = None) -> bool:
        if self.awaiting_us is None:
            return True
        now = self.clock() if now is None else now
        if not self.companion_alive(now):
            self.counters["companion_lost"] += 1
            self.awaiting_us = None
            return True
        if now - self._since > self.answer_timeout_s:
            self.counters["answer_timeouts"] += 1
            self.awaiting_us = None
            return True
        return False

    def wait_deadline(self) -> float:
        """Wall time by which the gate opens on its own (timeout or companion loss)."""
        if self.awaiting_us is None:
            return float("-inf")
        return min(self._since + self.answer_timeout_s, self._last_alive + self.alive_s)
