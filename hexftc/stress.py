"""``hexftc stress``: real-time flights as a user flies them, under load and stalls (issue 10).

Each flight is independent and flown in turn, with the processes a user starts:

- ``hexftc plant`` in real time (``--speed-factor`` 1 or 2, never lockstep unless asked) with
  a fresh companion-link signing key, its truth log, event log and tlogs;
- ``hexftc companion`` with the same key;
- ``python -m mission.stressflight`` (MAVSDK v4): take off to 3-20 m, hover or orbit, set
  ``SYS_FAILURE_EN``, inject a motor failure with the failure plugin, hover/orbit 15-20 s
  more, (orbit: hold,) land, wait for the disarm;
- in half of the flights a CPU hog: a bounded busy process pinned to one core
  (``os.sched_setaffinity``), killed at the end of the flight;
- in a third of them a stall: ``SIGSTOP``/``SIGCONT`` of the plant or the companion for 50,
  100 or 300 ms at a random time after the failure.

Every draw comes from one ``--seed`` (:func:`make_plan`). The tool measures, from the plant's
ground truth and logs rather than from what the processes say about themselves
(:func:`flight_metrics`): vehicle lost, override losses and re-engagements, how many ticks
after the stalled process ran again each loss was re-engaged, altitude loss and maximum tilt
after the failure, touchdowns, time from the land command to the disarm. It prints a line per
flight, a table, writes ``stress.json`` and checks issue 10's acceptance (:data:`LIMITS`);
the last line is the figure. Exit status 1 when acceptance fails (``--no-fail``: 0).

**Simulation time of a stall.** The tool listens on the plant's GCS link (as a ground
station would) and asks for ``ATTITUDE`` at every tick (``SET_MESSAGE_INTERVAL`` 4000 µs).
Right before ``SIGCONT`` it drains that socket: for a stopped plant the newest time stamp is
the tick where the plant stopped and resumes; for a stopped companion it is the plant's time
when the companion runs again. docs/stress.md explains each metric.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import json
import math
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from hexcore import scoring
from hexcore.airframe import CONTROL_RATE_HZ
from hexcore.cliargs import add_airframe_argument
from hexcore.errors import ConfigError, make_output_dir
from hexcore.jsonout import dumps
from hexcore.wire import truth_schema

TICK_S = 1.0 / CONTROL_RATE_HZ

#: issue 10's acceptance, per flight
LIMITS = {
    "land_to_disarm_s": 30.0,  # landed and disarmed within this of the land command
    "touchdowns": 1,  # exactly
    "reengage_ticks": 2,  # every loss with a stall: re-engaged within this after it ran again
    "stall_max_ms": 300,  # ... for stalls up to this long
    "alt_loss_m": 0.3,  # without stalls
    "alt_loss_stall_m": 1.0,  # with stalls
    "max_tilt_deg": 15.0,
}

#: A vehicle whose single failures are flown as a spin (seed 001's quadrotor, issue 14): its
#: steady tilt alone is 11.5° and the capture overshoots by design, so tilt is reported, not
#: judged; height is judged by issue 14's limit (1.0 m, also with stalls).
LIMITS_SPIN = {**LIMITS, "alt_loss_m": 1.0, "alt_loss_stall_m": 1.0, "max_tilt_deg": None}


def limits_for(af) -> dict:
    """The acceptance limits for airframe ``af``: :data:`LIMITS_SPIN` when every single
    failure of it is planned as a spin (companion.control.plan), else :data:`LIMITS`."""
    from companion.control import plan

    spins = all(plan(af, (m,), None, "auto").name == "spin" for m in range(1, af.n_rotors + 1))
    return LIMITS_SPIN if spins else LIMITS


#: The bounding box a flight must stay in (else: vehicle lost): horizontally within the
#: orbit's diameter plus this margin of home, vertically below the take-off altitude plus this.
BOX_MARGIN_M = 10.0

#: A loss this long (simulation s) after a stalled process ran again is not the stall's.
STALL_RELATED_S = 1.0

STALL_MS = (50, 100, 300)
STALL_TARGETS = ("plant", "companion")
PATTERNS = ("hover", "orbit")


# --------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class FlightPlan:
    index: int  # 1-based
    speed_factor: float
    altitude_m: float
    pattern: str  # hover | orbit
    orbit_radius_m: float
    orbit_speed_m_s: float
    motor: int  # 1-based
    fail_after_s: float  # simulation s after reaching the altitude (and starting the orbit)
    post_failure_s: float  # hover/orbit this long after the failure
    hog: bool
    hog_core: int | None
    stall_target: str | None  # plant | companion | None
    stall_ms: int | None
    stall_after_s: float | None  # simulation s after the failure

    @property
    def box_horizontal_m(self) -> float:
        return (2.0 * self.orbit_radius_m if self.pattern == "orbit" else 0.0) + BOX_MARGIN_M

    @property
    def box_up_m(self) -> float:
        return self.altitude_m + BOX_MARGIN_M

    def label(self) -> str:
        s = (f"{self.speed_factor:g}x {self.pattern} {self.altitude_m:.1f} m, motor {self.motor} "
             f"at +{self.fail_after_s:.1f} s")
        if self.hog:
            s += f", hog on cpu {self.hog_core}"
        if self.stall_target:
            s += (f", stall {self.stall_target} {self.stall_ms} ms at +{self.stall_after_s:.1f} s"
                  " after the failure")
        return s


def _balanced(rng: np.random.Generator, values, n: int) -> list:
    """``n`` values cycling through ``values`` from a random start (counts differ by at most
    one), shuffled."""
    k = int(rng.integers(len(values)))
    out = [values[(k + i) % len(values)] for i in range(n)]
    return [out[i] for i in rng.permutation(n)]


def make_plan(n: int, seed: int, *, speed_factors=(1.0, 2.0), altitude_m=(3.0, 20.0),
              n_motors: int = 6, cores=None, post_failure_s=(15.0, 20.0),
              fail_after_s=(3.0, 8.0)) -> list[FlightPlan]:
    """Every random choice of a campaign, drawn from ``seed``.

    Exactly ``n // 2`` flights have a CPU hog and ``round(n / 3)`` a stall (distinct random
    flights); speed factors, patterns, stall targets and stall lengths are balanced (counts
    differ by at most one); altitude, motor, failure time, time after the failure and the
    stall's time after the failure are uniform."""
    if n < 1:
        raise ConfigError(f"--flights must be >= 1 (got {n})")
    cores = sorted(cores if cores is not None else os.sched_getaffinity(0))
    rng = np.random.default_rng(seed)
    hog = set(rng.permutation(n)[: n // 2].tolist())
    n_stall = int(round(n / 3))
    stall = rng.permutation(n)[:n_stall].tolist()
    stall_ms = _balanced(rng, STALL_MS, n_stall)
    stall_target = _balanced(rng, STALL_TARGETS, n_stall)
    stall_of = {f: (stall_target[i], stall_ms[i]) for i, f in enumerate(stall)}
    speeds = _balanced(rng, [float(s) for s in speed_factors], n)
    patterns = _balanced(rng, PATTERNS, n)
    out = []
    for i in range(n):
        alt = round(float(rng.uniform(*altitude_m)), 1)
        motor = int(rng.integers(1, n_motors + 1))
        fail_after = round(float(rng.uniform(*fail_after_s)), 2)
        post = round(float(rng.uniform(*post_failure_s)), 2)
        radius = round(float(rng.uniform(3.0, 8.0)), 1)
        speed = round(float(rng.uniform(1.0, 3.0)), 1)
        core = int(rng.choice(cores))
        stall_after = round(float(rng.uniform(0.5, max(0.6, post - 3.0))), 2)
        target, ms = stall_of.get(i, (None, None))
        out.append(FlightPlan(
            index=i + 1, speed_factor=speeds[i], altitude_m=alt, pattern=patterns[i],
            orbit_radius_m=radius, orbit_speed_m_s=speed, motor=motor, fail_after_s=fail_after,
            post_failure_s=post, hog=i in hog, hog_core=core if i in hog else None,
            stall_target=target, stall_ms=ms, stall_after_s=stall_after if target else None))
    return out


# --------------------------------------------------------------------------- metrics
@dataclass
class Stall:
    """One SIGSTOP/SIGCONT as it happened; ``*_sim_s`` are the plant's simulation time."""

    target: str
    planned_ms: int
    wall_ms: float = math.nan  # measured between the two kill() calls
    start_sim_s: float = math.nan  # the plant's time when the target was stopped
    resume_sim_s: float = math.nan  # the plant's time when the target ran again
    error: str = ""


def _first(events, kind: str, after: float = -math.inf, pred=None):
    for e in events:
        if e.kind == kind and e.t_s >= after and (pred is None or pred(e)):
            return e
    return None


def tilt_deg(track) -> np.ndarray:
    """Tilt (angle between body down and world down) of every sample, from the quaternion
    when the track has one (truth), else from roll and pitch."""
    q = getattr(track, "q_NB", None)
    if q is not None:
        return scoring.tilt_deg(q)
    return track.tilt_deg


def _alt_at(track, t_s: float) -> float:
    return float(np.interp(t_s, track.t_s, -track.pos_N_m[:, 2]))


def flight_metrics(track, events, plan: FlightPlan, stalls: list[Stall] = (),
                   land_cmd_s: float | None = None) -> dict:
    """The measured outcome of one flight, from the plant's truth track and event list.

    Times are simulation seconds. ``land_cmd_s`` (the client's own record) is used only when
    the plant logged no switch to AUTO_LAND. See docs/stress.md for each definition."""
    m: dict = {}
    ev = sorted(events, key=lambda e: e.t_s)
    takeoff = _first(ev, "takeoff")
    t_to = takeoff.t_s if takeoff is not None else -math.inf
    fault = _first(ev, "fault", pred=lambda e: e.data.get("type", "off") != "ok")
    t_f = fault.t_s if fault is not None else None
    m["fault_s"] = t_f
    m["fault_motor"] = fault.data.get("motor") if fault is not None else None
    land = _first(ev, "mode", after=t_f if t_f is not None else t_to,
                  pred=lambda e: str(e.data.get("new", "")).endswith("LAND"))
    t_land = land.t_s if land is not None else land_cmd_s
    m["land_cmd_s"] = t_land
    disarm = _first(ev, "disarm", after=t_to)
    t_dis = disarm.t_s if disarm is not None else None
    m["disarm_s"] = t_dis
    m["disarm_reason"] = disarm.data.get("reason") if disarm is not None else None
    crash = _first(ev, "crash")
    touchdowns = [e for e in ev if e.kind == "touchdown" and e.t_s > t_to]
    m["touchdowns"] = len(touchdowns)
    early = [e.t_s for e in touchdowns if t_land is None or e.t_s < t_land]
    # -- vehicle lost
    after_to = track.t_s >= t_to if math.isfinite(t_to) else np.ones(len(track), bool)
    hor = np.hypot(track.pos_N_m[:, 0], track.pos_N_m[:, 1])
    up = -track.pos_N_m[:, 2]
    out_box = after_to & ((hor > plan.box_horizontal_m) | (up > plan.box_up_m))
    m["max_horizontal_m"] = float(np.max(hor[after_to])) if np.any(after_to) else math.nan
    why = []
    if crash is not None:
        why.append(f"crash ({crash.data.get('reason', '?')}) at {crash.t_s:.2f} s")
    if early:
        why.append(f"ground contact at {early[0]:.2f} s before the land command")
    if np.any(out_box):
        why.append(f"left the box at {float(track.t_s[np.argmax(out_box)]):.2f} s")
    m["lost"] = bool(why)
    m["lost_why"] = "; ".join(why)
    # -- override: engagements, losses, re-engagements (the plant's events)
    engaged = [e.t_s for e in ev if e.kind == "override_engaged"]
    m["engagements_plant"] = len(engaged)
    m["engage_after_fault_ms"] = ((engaged[0] - t_f) * 1e3 if engaged and t_f is not None
                                  and engaged[0] >= t_f else None)
    # the override taken before any motor failed (a false detection), or without one
    m["engaged_before_fault"] = bool(engaged and (t_f is None or engaged[0] < t_f))
    t_end = t_dis if t_dis is not None else math.inf
    losses = [e for e in ev if e.kind in ("override_timeout", "override_released")
              and e.data.get("reason") != "disarmed" and engaged and engaged[0] <= e.t_s <= t_end]
    m["override_losses"] = len(losses)
    m["reengagements_plant"] = sum(1 for t in engaged[1:] if t <= t_end)
    resumed = [e.t_s for e in ev if e.kind == "companion_resumed"]
    rec = []
    for e in losses:
        before = [s for s in stalls if math.isfinite(s.start_sim_s)
                  and s.start_sim_s <= e.t_s + TICK_S]
        st = before[-1] if before else None
        ref = e.t_s
        sigcont = None
        if st is not None and math.isfinite(st.resume_sim_s):
            ref = sigcont = max(ref, st.resume_sim_s)
            if e.t_s > st.resume_sim_s + STALL_RELATED_S:
                st = None  # long after the stall: not caused by it
        if st is not None and st.target == "companion":
            # a continued process runs when the kernel next schedules it: on a loaded machine
            # that was several ticks after SIGCONT. The plant's companion_resumed event is
            # when it was heard again, which is when it ran again
            heard = next((t for t in resumed if t >= st.start_sim_s), None)
            if heard is not None:
                ref = max(ref, heard)
        re = next((t for t in engaged if t >= e.t_s), None)
        ticks = None if re is None else int(round((re - ref) / TICK_S))
        rec.append({"t_s": e.t_s, "kind": e.kind, "reason": e.data.get("reason", ""),
                    "stall": st.target if st is not None else None,
                    "ran_again_s": ref, "reengaged_s": re,
                    "ticks_after_running_again": ticks,
                    "ticks_after_sigcont": (None if re is None or sigcont is None
                                            else int(round((re - sigcont) / TICK_S))),
                    "within_limit": ticks is not None and ticks <= LIMITS["reengage_ticks"]})
    m["losses"] = rec
    # time without the override after it first engaged, until the disarm (truth, 100 Hz)
    if engaged and track.override is not None and len(track) > 1:
        w = track.window(engaged[0], min(t_end, float(track.t_s[-1])))
        dt = float(np.median(np.diff(track.t_s)))
        m["unengaged_s"] = float(np.count_nonzero(track.override[w] < 0.5) * dt)
    else:
        m["unengaged_s"] = None
    # -- after the failure: altitude loss until the land command, tilt until the disarm
    if t_f is not None:
        alt0 = _alt_at(track, t_f)
        w = track.window(t_f, t_land if t_land is not None else float(track.t_s[-1]))
        m["alt_at_fault_m"] = alt0
        m["alt_loss_m"] = max(0.0, alt0 - float(np.min(up[w]))) if np.any(w) else math.nan
        wt = track.window(t_f, t_end)
        m["max_tilt_deg"] = float(np.max(tilt_deg(track)[wt])) if np.any(wt) else math.nan
    else:
        m["alt_at_fault_m"] = m["alt_loss_m"] = m["max_tilt_deg"] = math.nan
    # -- landing
    if t_land is not None and t_dis is not None and t_dis >= t_land:
        m["land_to_disarm_s"] = t_dis - t_land
    else:
        m["land_to_disarm_s"] = None
    on_ground = t_dis is not None and _alt_at(track, t_dis) < 0.3
    m["landed_disarmed_30s"] = bool(
        m["land_to_disarm_s"] is not None and m["land_to_disarm_s"] <= LIMITS["land_to_disarm_s"]
        and on_ground and crash is None and m["disarm_reason"] != "crash")
    return m


def judge(plan: FlightPlan, m: dict, limits: dict = LIMITS) -> list[str]:
    """The acceptance criteria this flight fails (empty: it passes), by ``limits``
    (:func:`limits_for` the airframe)."""
    if m.get("error"):
        return ["error"]
    bad = []
    if m.get("fault_s") is None:  # nothing after a failure to judge: lost? landed?
        bad.append("no failure")
    if m["lost"]:
        bad.append("lost")
    if not m["landed_disarmed_30s"]:
        bad.append("not disarmed on the ground in 30 s")
    if m["touchdowns"] != limits["touchdowns"]:
        bad.append(f"touchdowns {m['touchdowns']}")
    stalled = plan.stall_target is not None
    if not stalled and m["override_losses"]:
        bad.append("override lost without a stall")
    if stalled and plan.stall_ms <= limits["stall_max_ms"] and not all(
            x["within_limit"] for x in m["losses"]):
        bad.append("loss not re-engaged in 2 ticks")
    if m.get("fault_s") is None:
        return bad
    lim = limits["alt_loss_stall_m"] if stalled else limits["alt_loss_m"]
    if not (m["alt_loss_m"] <= lim):
        bad.append(f"altitude loss > {lim:g} m")
    if limits["max_tilt_deg"] is not None and not (m["max_tilt_deg"] <= limits["max_tilt_deg"]):
        bad.append(f"tilt > {limits['max_tilt_deg']:g}°")
    return bad


def companion_counters(log_path: Path) -> dict | None:
    """The counters the companion prints when it stops (its own claim), or None."""
    try:
        lines = log_path.read_text(errors="replace").splitlines()
    except OSError:
        return None
    marker = "hexftc companion: stopped; "
    for line in reversed(lines):
        if line.startswith(marker):
            with contextlib.suppress(ValueError, SyntaxError):
                d = ast.literal_eval(line[len(marker):])
                if isinstance(d, dict):
                    return {str(k): v for k, v in d.items()}
    return None


# --------------------------------------------------------------------------- live tools
class SimClock:
    """The plant's simulation time as a ground station on its GCS link sees it.

    Binds a UDP port (give it to ``hexftc plant --gcs-port``), asks the plant for ATTITUDE at
    every tick and keeps the newest ``time_boot_ms``. Not thread-safe: one thread polls it.
    """

    def __init__(self, ask: bool = True):
        from sitl_plant.link.mav import mavlink as M

        self.M = M
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.latest_s = math.nan
        self.peer = None
        self.asked = 0
        self._last_ask = -math.inf
        self.interval_acked = False
        self.ask = ask  # False: listen only (the default 20 Hz ATTITUDE), load the plant less

    def drain(self) -> None:
        M = self.M
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            self.peer = addr
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - a frame we cannot decode is just skipped
                continue
            for msg in msgs:
                t = msg.get_type()
                if t == "ATTITUDE":
                    v = msg.time_boot_ms / 1000.0
                    if not (v <= self.latest_s):
                        self.latest_s = v
                elif (t == "COMMAND_ACK" and msg.command == M.MAV_CMD_SET_MESSAGE_INTERVAL
                      and msg.result == M.MAV_RESULT_ACCEPTED):
                    self.interval_acked = True
        now = time.monotonic()
        if (self.ask and self.peer is not None and not self.interval_acked
                and now - self._last_ask > 1.0):
            self._last_ask = now
            self.asked += 1
            msg = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                 M.MAVLINK_MSG_ID_ATTITUDE,
                                                 TICK_S * 1e6, 0, 0, 0, 0, 0)
            with contextlib.suppress(OSError):
                self.sock.sendto(msg.pack(self.mav), self.peer)

    def poll(self, timeout_s: float) -> None:
        import select

        with contextlib.suppress(OSError, ValueError):
            select.select([self.sock], [], [], timeout_s)
        self.drain()

    def close(self) -> None:
        self.sock.close()


class EventTail:
    """New records of a growing ``events.jsonl`` (the plant writes it line-buffered)."""

    def __init__(self, path: Path):
        self.path = path
        self._f = None
        self._buf = ""

    def new(self) -> list[dict]:
        if self._f is None:
            try:
                self._f = open(self.path)  # noqa: SIM115
            except OSError:
                return []
        self._buf += self._f.read()
        *lines, self._buf = self._buf.split("\n")
        out = []
        for line in lines:
            with contextlib.suppress(ValueError):
                out.append(json.loads(line))
        return out

    def close(self) -> None:
        if self._f is not None:
            self._f.close()


class StallInjector(threading.Thread):
    """Polls the clock; after the plant logs the failure, stops and continues the target."""

    def __init__(self, clock: SimClock, events: Path, plan: FlightPlan, pids: dict):
        super().__init__(daemon=True, name="stall")
        self.clock = clock
        self.tail = EventTail(events)
        self.plan = plan
        self.pids = pids
        self.done = threading.Event()
        self.stalls: list[Stall] = []
        self.fault_s: float | None = None
        self._stopped_pid = None

    def run(self) -> None:
        try:
            self._run()
        finally:
            if self._stopped_pid is not None:  # never leave a process stopped
                with contextlib.suppress(ProcessLookupError):
                    os.kill(self._stopped_pid, signal.SIGCONT)
            self.tail.close()

    def _run(self) -> None:
        p = self.plan
        last_tail = 0.0
        pending = p.stall_target is not None
        while not self.done.is_set():
            self.clock.poll(0.005)
            now = time.monotonic()
            if self.fault_s is None and now - last_tail > 0.05:
                last_tail = now
                for r in self.tail.new():
                    if r.get("kind") in ("fault", "off") and "motor" in r:
                        self.fault_s = float(r["t_s"])
                        break
            if (pending and self.fault_s is not None
                    and self.clock.latest_s >= self.fault_s + p.stall_after_s):
                pending = False
                self.stalls.append(self._stall(p.stall_target, p.stall_ms))

    def _stall(self, target: str, ms: int) -> Stall:
        st = Stall(target, ms)
        pid = self.pids.get(target)
        if pid is None:
            st.error = f"no {target} process"
            return st
        self.clock.drain()
        st.start_sim_s = self.clock.latest_s
        w0 = time.monotonic()
        try:
            os.kill(pid, signal.SIGSTOP)
        except ProcessLookupError:
            st.error = f"{target} already gone"
            return st
        self._stopped_pid = pid
        end = w0 + ms / 1000.0
        while (left := end - time.monotonic()) > 0:
            self.clock.poll(min(left, 0.005))
        self.clock.drain()
        st.resume_sim_s = self.clock.latest_s
        w1 = time.monotonic()
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGCONT)
        self._stopped_pid = None
        st.wall_ms = (w1 - w0) * 1e3
        if target == "plant":  # stopped mid-tick: the newest tick it sent is where it stopped
            st.start_sim_s = st.resume_sim_s
        return st


HOG_CODE = ("import os, sys, time\n"
            "os.sched_setaffinity(0, {int(sys.argv[1])})\n"
            "end = time.monotonic() + float(sys.argv[2])\n"
            "while time.monotonic() < end:\n"
            "    pass\n")


def start_hog(core: int, limit_s: float) -> subprocess.Popen:
    """A busy process pinned to ``core`` that ends by itself after ``limit_s``."""
    return subprocess.Popen([sys.executable, "-c", HOG_CODE, str(int(core)), repr(float(limit_s))],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


# --------------------------------------------------------------------------- one flight
@dataclass
class FlightRecord:
    plan: FlightPlan
    directory: Path
    wall_s: float = 0.0
    exit_codes: dict = field(default_factory=dict)
    mission_outcome: str | None = None
    error: str = ""
    stalls: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    companion: dict | None = None
    plant: dict = field(default_factory=dict)
    failed: list = field(default_factory=list)
    loadavg: list | None = None  # os.getloadavg() at the start and the end of the flight

    @property
    def passed(self) -> bool:
        return not self.failed

    def to_dict(self) -> dict:
        return {"plan": asdict(self.plan), "directory": str(self.directory),
                "wall_s": round(self.wall_s, 2), "exit_codes": self.exit_codes,
                "mission_outcome": self.mission_outcome, "error": self.error,
                "stalls": [asdict(s) for s in self.stalls], "metrics": self.metrics,
                "companion_counters": self.companion, "plant": self.plant,
                "loadavg": self.loadavg, "passed": self.passed, "failed": self.failed}


class _Quiet:
    """A hexftc.run Display that forwards nothing unless verbose (the logs keep it all)."""

    def __init__(self, verbose: bool, tag: str):
        from hexftc.run import Display

        self.d = Display() if verbose else None
        self.tag = tag

    def say(self, prefix, text):
        if self.d is not None:
            self.d.say(prefix, text)

    def child_line(self, flight, name, line):
        if self.d is not None:
            self.d.child_line(flight, name, line)


def fly(plan: FlightPlan, d: Path, *, airframe: str, lockstep: bool, timeout_s: float,
        verbose: bool = False, ca_failure_mode: int = 1) -> FlightRecord:
    """Fly one planned flight with real processes; logs in ``d``."""
    from hexftc.run import (
        COMPANION_READY,
        PLANT_READY,
        Proc,
        StartupError,
        _wait_ready,
        _write_key,
        free_udp_port,
    )

    d.mkdir(parents=True, exist_ok=True)
    rec = FlightRecord(plan, d)
    py = sys.executable
    lines: queue.Queue = queue.Queue()
    display = _Quiet(verbose, f"flight {plan.index}")
    tag = f"#{plan.index}"
    procs: dict = {}
    hog = injector = None
    # the per-tick ATTITUDE stream costs the plant a message per tick: only where it is used
    clock = SimClock(ask=plan.stall_target is not None)
    key = _write_key(d)
    api, comp = free_udp_port(), free_udp_port()
    t0 = time.monotonic()
    load0 = os.getloadavg()  # what else the machine was doing (1, 5, 15 min)
    try:
        plant_cmd = [py, "-m", "hexftc.cli", "plant", "--airframe", airframe,
                     "--api-port", str(api), "--api-local-port", "0",
                     "--gcs-port", str(clock.port), "--gcs-local-port", "0",
                     "--companion-bind", "127.0.0.1", "--companion-port", str(comp),
                     "--signing-key", str(key), "--speed-factor", repr(plan.speed_factor),
                     "--tlog", str(d / "flight.tlog"), "--truth-log", str(d),
                     "--stats-json", str(d / "plant_stats.json")]
        if lockstep:
            plant_cmd.append("--lockstep")
        procs["plant"] = Proc("plant", plant_cmd, d / "plant.log", lines)
        _wait_ready(procs["plant"], PLANT_READY, 60.0, lines, display, tag)
        procs["companion"] = Proc("companion", [
            py, "-m", "hexftc.cli", "companion", "--airframe", airframe,
            "--connect", f"udpout:127.0.0.1:{comp}", "--signing-key", str(key)],
            d / "companion.log", lines)
        _wait_ready(procs["companion"], COMPANION_READY, 120.0, lines, display, tag)
        if plan.hog:
            hog = start_hog(plan.hog_core, timeout_s + 60.0)
        injector = StallInjector(clock, d / truth_schema.EVENTS_FILE, plan,
                                 {k: p.p.pid for k, p in procs.items()})
        injector.start()
        mission_cmd = [py, "-m", "mission.stressflight", "--connect", f"udpin://127.0.0.1:{api}",
                       "--report", str(d), "--timeout", "30",
                       "--altitude", repr(plan.altitude_m), "--pattern", plan.pattern,
                       "--orbit-radius", repr(plan.orbit_radius_m),
                       "--orbit-speed", repr(plan.orbit_speed_m_s),
                       "--fail-motor", str(plan.motor), "--fail-after", repr(plan.fail_after_s),
                       "--post-failure", repr(plan.post_failure_s),
                       "--ca-failure-mode", str(int(ca_failure_mode))]
        procs["mission"] = Proc("mission", mission_cmd, d / "mission.log", lines)
        t_end = time.monotonic() + timeout_s
        while True:
            try:
                name, line = lines.get(timeout=0.5)
            except queue.Empty:
                name, line = None, None
            if line is not None:
                display.child_line(tag, name, line)
            elif name == "mission":
                break
            gone = [k for k in ("plant", "companion") if procs[k].returncode is not None]
            if gone:
                rec.error = f"{gone[0]} exited with status {procs[gone[0]].returncode} mid-flight"
                break
            if time.monotonic() > t_end:
                rec.error = f"flight timed out after {timeout_s:g} s wall clock"
                break
    except StartupError as e:
        rec.error = str(e)
    finally:
        if injector is not None:
            injector.done.set()
            injector.join(5.0)
            rec.stalls = list(injector.stalls)
        if hog is not None:
            hog.kill()
            hog.wait(5)
        for pname in ("mission", "companion", "plant"):
            p = procs.get(pname)
            if p is not None:
                first = signal.SIGTERM if pname == "companion" else signal.SIGINT
                rec.exit_codes[pname] = p.stop(first=first)
        while True:  # what the children said last
            try:
                name, line = lines.get_nowait()
            except queue.Empty:
                break
            if line is not None:
                display.child_line(tag, name, line)
        clock.close()
        key.unlink(missing_ok=True)
        rec.wall_s = time.monotonic() - t0
    rec.plant["gcs_attitude_interval_acked"] = clock.interval_acked
    rec.loadavg = [load0, os.getloadavg()]
    return rec


def score(rec: FlightRecord, limits: dict = LIMITS) -> FlightRecord:
    """Fill ``rec.metrics`` and ``rec.failed`` (by ``limits``) from the flight's files."""
    from mission.logs import LogError, read_events, read_truth

    d = rec.directory
    try:
        client = json.loads((d / "stressflight.json").read_text())
    except (OSError, ValueError):
        client = {}
    rec.mission_outcome = client.get("outcome")
    tl = client.get("timeline_s") or {}
    rec.companion = companion_counters(d / "companion.log")
    with contextlib.suppress(OSError, ValueError):
        st = json.loads((d / "plant_stats.json").read_text())
        rec.plant.update({"achieved_speed": st.get("achieved_speed"),
                          "pacer_slips": st.get("pacer_slips"),
                          "companion_latency_median_ms": st.get("latency_median_ms"),
                          "companion_latency_p99_ms": st.get("latency_p99_ms"),
                          "companion_link_rejected": (st.get("rejected") or {}).get("companion"),
                          "vehicle": st.get("vehicle")})
    for s in rec.stalls:
        if s.error:
            rec.error = rec.error or f"stall not injected: {s.error}"
    try:
        track, skipped = read_truth(d)
        events, bad = read_events(d)
    except LogError as e:
        rec.error = rec.error or str(e)
        rec.metrics = {"error": rec.error}
        rec.failed = judge(rec.plan, rec.metrics, limits)
        return rec
    m = flight_metrics(track, events, rec.plan, rec.stalls, land_cmd_s=tl.get("land_s"))
    m["truth_rows_skipped"], m["event_lines_skipped"] = skipped, bad
    m["client_injected"] = bool((client.get("injected") or {}).get("accepted"))
    if rec.plan.stall_target is not None and not rec.stalls:
        # the flight ended (e.g. the vehicle was lost) before the failure and its stall
        m["stall_note"] = "not injected: no failure in the event log"
    c = rec.companion or {}
    m["engagements_companion"] = c.get("engagements")
    m["reengagements_companion"] = c.get("reengagements")
    m["link_lost_companion"] = c.get("link_lost")
    if rec.error:
        m["error"] = rec.error
    rec.metrics = m
    rec.failed = judge(rec.plan, m, limits)
    return rec


# --------------------------------------------------------------------------- output
def _f(v, fmt="{:.2f}", none="—"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return fmt.format(v)


def flight_line(rec: FlightRecord) -> str:
    m = rec.metrics
    if m.get("error") and "lost" not in m:
        return f"flight {rec.plan.index}: ERROR {m['error']}"
    reeng = [x["ticks_after_running_again"] for x in m.get("losses", [])]
    s = (f"flight {rec.plan.index}: {'pass' if rec.passed else 'FAIL'}; "
         f"lost {'yes' if m['lost'] else 'no'}, losses {m['override_losses']}"
         + (f" (re-engaged after {reeng} ticks)" if reeng else "")
         + f", alt loss {_f(m['alt_loss_m'])} m, tilt {_f(m['max_tilt_deg'], '{:.1f}')}°, "
         f"touchdowns {m['touchdowns']}, land→disarm {_f(m['land_to_disarm_s'], '{:.1f}')} s")
    if rec.failed:
        s += " — " + ", ".join(rec.failed)
    if m.get("error"):
        s += f" ({m['error']})"
    return s


TABLE_COLUMNS = ("#", "sf", "pattern", "alt", "mot", "hog", "stall", "load", "lat50", "lost",
                 "loss", "re-eng", "ticks", "alt-loss", "tilt", "td", "disarm", "30s", "ok")


def table(records: list[FlightRecord]) -> str:
    rows = [TABLE_COLUMNS]
    for r in records:
        p, m = r.plan, r.metrics
        stall = f"{p.stall_target[0]}{p.stall_ms}" if p.stall_target else "-"
        head = (str(p.index), f"{p.speed_factor:g}", p.pattern, f"{p.altitude_m:.1f}",
                str(p.motor), "y" if p.hog else "-", stall,
                _f(r.loadavg[0][0] if r.loadavg else None, "{:.1f}"),
                _f(r.plant.get("companion_latency_median_ms"), "{:.1f}"))
        if "lost" not in m:
            rows.append((*head, *["?"] * 9, "ERR"))
            continue
        ticks = ",".join(_f(x["ticks_after_running_again"], "{}", "never")
                         for x in m["losses"]) or "-"
        rows.append((*head, "LOST" if m["lost"] else "-",
                     str(m["override_losses"]), str(m["reengagements_plant"]), ticks,
                     _f(m["alt_loss_m"]), _f(m["max_tilt_deg"], "{:.1f}"), str(m["touchdowns"]),
                     _f(m["land_to_disarm_s"], "{:.1f}"),
                     "y" if m["landed_disarmed_30s"] else "NO", "y" if r.passed else "FAIL"))
    w = [max(len(row[i]) for row in rows) for i in range(len(TABLE_COLUMNS))]
    return "\n".join("  ".join(c.rjust(w[i]) for i, c in enumerate(row)) for row in rows)


def acceptance(records: list[FlightRecord], limits: dict = LIMITS) -> dict:
    """Issue 10's criteria over the whole campaign: counts of flights that break each."""
    ok = [r for r in records if "lost" in r.metrics]
    stall_losses = [x for r in ok if r.plan.stall_target and r.plan.stall_ms <= limits["stall_max_ms"]
                    for x in r.metrics["losses"]]

    def worst(key, sel):
        vals = [r.metrics[key] for r in ok if sel(r) and r.metrics[key] is not None
                and math.isfinite(r.metrics[key])]
        return max(vals) if vals else None

    a = {
        "flights": len(records),
        "passed": sum(r.passed for r in records),
        "errors": sum(bool(r.metrics.get("error")) or "lost" not in r.metrics for r in records),
        "vehicles_lost": sum(r.metrics["lost"] for r in ok),
        "not_disarmed_on_ground_30s": sum(not r.metrics["landed_disarmed_30s"] for r in ok),
        "touchdowns_not_one": sum(r.metrics["touchdowns"] != 1 for r in ok),
        "override_losses_without_stall": sum(r.metrics["override_losses"] for r in ok
                                             if not r.plan.stall_target),
        "override_losses_with_stall": len(stall_losses),
        "stall_losses_not_reengaged_in_2_ticks": sum(not x["within_limit"] for x in stall_losses),
        "max_alt_loss_without_stall_m": worst("alt_loss_m", lambda r: not r.plan.stall_target),
        "max_alt_loss_with_stall_m": worst("alt_loss_m", lambda r: bool(r.plan.stall_target)),
        "max_tilt_deg": worst("max_tilt_deg", lambda r: True),
        "flights_tilt_over_limit": (None if limits["max_tilt_deg"] is None else sum(
            not (r.metrics["max_tilt_deg"] <= limits["max_tilt_deg"]) for r in ok)),
    }
    a["accepted"] = a["passed"] == a["flights"]
    return a


def figure(a: dict) -> str:
    return (f"stress: {a['passed']}/{a['flights']} flights pass; lost {a['vehicles_lost']}, "
            f"not disarmed on the ground in 30 s {a['not_disarmed_on_ground_30s']}, "
            f"touchdowns != 1 {a['touchdowns_not_one']}, override losses without stall "
            f"{a['override_losses_without_stall']}, stall losses not re-engaged in 2 ticks "
            f"{a['stall_losses_not_reengaged_in_2_ticks']}/{a['override_losses_with_stall']}, "
            f"max alt loss {_f(a['max_alt_loss_without_stall_m'])} m "
            f"({_f(a['max_alt_loss_with_stall_m'])} m with stalls), max tilt "
            f"{_f(a['max_tilt_deg'], '{:.1f}')}°"
            + (" (not judged: spin)" if a.get("flights_tilt_over_limit", 0) is None else "")
            + (f", errors {a['errors']}" if a["errors"] else "")
            + (" — accepted" if a["accepted"] else " — NOT accepted"))


# --------------------------------------------------------------------------- CLI
def _pair(text: str, what: str, lo: float, hi: float) -> tuple[float, float]:
    from hexcore.errors import parse_number

    parts = str(text).split(",")
    if len(parts) != 2:
        raise ConfigError(f"{what}: expected LO,HI (got {text!r})")
    a, b = (parse_number(p, what, lo, hi) for p in parts)
    if a > b:
        raise ConfigError(f"{what}: LO must be <= HI (got {text!r})")
    return a, b


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    parser.description = __doc__.splitlines()[0].split(": ", 1)[1]
    parser.add_argument("--flights", type=int, default=30, metavar="N",
                        help="number of flights (default 30)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every draw (default 0)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output directory (default runs/stress-<timestamp>)")
    parser.add_argument("--speed-factors", default="1,2", metavar="LIST",
                        help="plant speed factors, drawn in equal shares (default 1,2)")
    parser.add_argument("--altitude", default="3,20", metavar="LO,HI",
                        help="take-off altitude range, m (default 3,20)")
    add_airframe_argument(parser)
    parser.add_argument("--ca-failure-mode", type=int, choices=(0, 1), default=1,
                        help="the plant's CA_FAILURE_MODE in every flight (default 1: after an "
                             "override timeout its mixer drops the motor the companion "
                             "reported failed; 0: it flies on counting on the dead motor)")
    parser.add_argument("--lockstep", action="store_true",
                        help="run the plant in lockstep with the companion (default: real time)")
    parser.add_argument("--flight-timeout", type=float, default=400.0, metavar="S",
                        help="wall-clock limit per flight (default 400)")
    parser.add_argument("--no-fail", action="store_true",
                        help="exit 0 even when acceptance fails")
    parser.add_argument("--verbose", action="store_true", help="show the processes' lines")
    parser.add_argument("--rescore", default=None, metavar="DIR",
                        help="fly nothing: score the flights of an earlier run in DIR again "
                             "from their logs (after a change to the metrics)")


def run(name: str, args: argparse.Namespace) -> int:
    from datetime import datetime

    from hexcore.airframe import load_airframe
    from hexcore.errors import parse_number

    if args.rescore is not None:
        return rescore(Path(args.rescore), args)
    if args.flights < 1 or args.flights > 10000:
        raise ConfigError(f"--flights must be in [1, 10000] (got {args.flights})")
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0 (got {args.seed})")
    if not (math.isfinite(args.flight_timeout) and args.flight_timeout >= 30):
        raise ConfigError(f"--flight-timeout must be >= 30 s (got {args.flight_timeout:g})")
    speeds = tuple(parse_number(s, "--speed-factors", 0.2, 20) for s in
                   str(args.speed_factors).split(","))
    alt = _pair(args.altitude, "--altitude", 2.0, 100.0)
    af = load_airframe(args.airframe)
    args.limits = limits_for(af)
    out = Path(args.out) if args.out else Path("runs") / (
        "stress-" + datetime.now().strftime("%Y%m%d-%H%M%S"))
    make_output_dir(out, "--out")
    plan = make_plan(args.flights, args.seed, speed_factors=speeds, altitude_m=alt,
                     n_motors=af.n_rotors)
    print(f"stress: {len(plan)} flights, seed {args.seed}, logs in {out}", flush=True)
    records: list[FlightRecord] = []
    t0 = time.monotonic()

    def _sigterm(_s, _f):
        # once: a second TERM (``timeout`` passes its own on, pkill hits both) raised inside
        # the flight's cleanup and left its plant and companion running
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _sigterm)
    try:
        for p in plan:
            print(f"flight {p.index}/{len(plan)}: {p.label()}", flush=True)
            rec = fly(p, out / f"flight-{p.index:02d}", airframe=args.airframe,
                      lockstep=args.lockstep, timeout_s=args.flight_timeout,
                      verbose=args.verbose, ca_failure_mode=args.ca_failure_mode)
            score(rec, args.limits)
            records.append(rec)
            print(flight_line(rec) + f" ({rec.wall_s:.0f} s wall, load average "
                  f"{rec.loadavg[0][0]:.1f})", flush=True)
            _write(out, args, plan, records, time.monotonic() - t0)
    except KeyboardInterrupt:
        print(f"stress: interrupted after {len(records)} flights; partial results in {out}",
              file=sys.stderr, flush=True)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
    return _finish(out, args, plan, records, time.monotonic() - t0)


def _finish(out: Path, args, plan, records, wall_s: float, command: str | None = None) -> int:
    a = _write(out, args, plan, records, wall_s, command)
    print(table(records), flush=True)
    print(f"stress.json: {out / 'stress.json'}", flush=True)
    print(figure(a), flush=True)
    return 0 if (a["accepted"] or args.no_fail) else 1


def rescore(out: Path, args) -> int:
    """Score the flights recorded in ``out/stress.json`` again from their logs."""
    try:
        doc = json.loads((out / "stress.json").read_text())
        plan = [FlightPlan(**p) for p in doc["plan"]]
        limits = {**LIMITS, **(doc.get("limits") or {})}  # the run's own (its airframe's)
        args.limits = limits
        records = []
        for f in doc["flights"]:
            rec = FlightRecord(FlightPlan(**f["plan"]), Path(f["directory"]),
                               wall_s=f.get("wall_s", 0.0), exit_codes=f.get("exit_codes", {}),
                               stalls=[Stall(**st) for st in f.get("stalls", [])],
                               loadavg=f.get("loadavg"), plant=dict(f.get("plant") or {}))
            if not rec.directory.is_dir():  # the run directory was moved: its flight folder
                rec.directory = out / rec.directory.name
            records.append(score(rec, limits))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(f"--rescore {out}: not a readable stress run ({e})") from None
    for rec in records:
        print(flight_line(rec), flush=True)
    args.seed, args.lockstep = doc.get("seed"), doc.get("lockstep", False)
    return _finish(out, args, plan, records, doc.get("wall_s", 0.0), doc.get("command"))


def _write(out: Path, args, plan, records, wall_s: float, command: str | None = None) -> dict:
    limits = getattr(args, "limits", LIMITS)
    a = acceptance(records, limits)
    doc = {"schema": 1, "command": command or "hexftc stress " + " ".join(sys.argv[2:]),
           "seed": args.seed, "lockstep": bool(args.lockstep), "limits": limits,
           "box_margin_m": BOX_MARGIN_M, "tick_s": TICK_S, "wall_s": round(wall_s, 1),
           "plan": [asdict(p) for p in plan], "flights": [r.to_dict() for r in records],
           "acceptance": a}
    tmp = out / "stress.json.tmp"
    tmp.write_text(dumps(doc, indent=1))
    os.replace(tmp, out / "stress.json")
    return a
