"""What a real-time loop of this project does once it is set up, before it starts.

CPython's cyclic garbage collector scans every tracked object in a full (generation 2)
collection. After the imports and set-up of the plant or the companion (numpy, scipy,
numba, pymavlink, filterpy, the pre-computed plans) that is ~150,000 objects: a full
collection took 0.1–0.5 s on the 2-core development VM, and one falls due every few
seconds of a 250 Hz loop. A companion stopped that long misses ``COM_OVR_LOSS_T`` (0.1 s)
and the plant takes the motors back (issue 10). :func:`settle` runs one collection and
freezes what survives (``gc.freeze``, as the Python docs advise for long-running servers),
so later collections only look at objects made since.

:func:`raise_priority` asks the kernel to run the process ahead of ordinary work, as PX4's
POSIX build does (its tasks are spawned ``SCHED_FIFO``; where that is not permitted it
carries on with the default scheduler). On a busy 2-core machine a plant or companion at
the default priority waits behind every other runnable process: the companion's answers
then reach the plant tens to hundreds of milliseconds late, and a vehicle flying on five
motors does not survive that delay in its inner loop (issue 10's stress flights).

On a kernel with autogroup scheduling (``/proc/sys/kernel/sched_autogroup_enabled``, on by
default in most distributions) a nice value weighs a process only against the others of its
session's autogroup (sched(7)); each session gets a fair share first. ``hexftc run`` and
``hexftc stress`` start every process in a session of its own, so the companion's nice -10
counted for nothing against a busy neighbour in another session: beside a CPU hog its
answers came 20-40 ms late around a failure and the recapture tilted 21 deg (issue 20). A
process that leads its own session therefore also sets its autogroup's nice; one that shares
its session (started from a shell) leaves the session alone and says so.
"""

from __future__ import annotations

import gc
import os
import select
import time

__all__ = ["settle", "raise_priority", "add_priority_argument", "wait_readable",
           "PRIORITY_MODES", "HIGH_NICE", "RT_PRIORITY", "LOCKSTEP_SPIN_S"]

#: ``--priority`` choices: ``auto`` (= ``high``), ``realtime`` (SCHED_FIFO), ``high`` (nice
#: :data:`HIGH_NICE`), ``normal`` (leave the scheduler alone)
PRIORITY_MODES = ("auto", "realtime", "high", "normal")
#: nice value of ``high``: a weight ~9x that of a nice-0 process, so the loop runs whenever it
#: is ready, yet it can never starve the machine (the scheduler stays fair, only weighted)
HIGH_NICE = -10
#: SCHED_FIFO priority of ``realtime``: low among real-time priorities (kernel threads that
#: must preempt it sit at 50 and above). Opt-in only: a FIFO process that cannot keep up (a
#: plant asked for a speed factor the machine cannot give) never yields its core
RT_PRIORITY = 10
#: How long a process of a lockstep pair that runs as fast as it can (unpaced) polls for its
#: peer's datagram before it sleeps in select (:func:`wait_readable`). Measured on the 2-core
#: VM: a wake-up from select costs 50-150 µs of the ~0.7 ms a lockstep tick took, and the
#: peer's answer comes within 0.1-0.4 ms of the request; docs/companion.md, "Lockstep"
LOCKSTEP_SPIN_S = 0.0005
#: the kernel's autogroup switch and this process's autogroup (sched(7) "The autogroup feature")
AUTOGROUP_ENABLED = "/proc/sys/kernel/sched_autogroup_enabled"
AUTOGROUP_SELF = "/proc/self/autogroup"


def settle() -> int:
    """Collect once and move every surviving object out of the collector's reach.

    Returns the number of objects frozen."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


def raise_priority(mode: str = "auto", *, paced: bool = True) -> str:
    """Raise this process's scheduling priority; returns what it got, in words for the
    start-up line (e.g. ``"priority high (nice -10)"``).

    ``auto`` is ``high`` for a process with a wall-clock deadline (``paced``) and ``normal``
    for one that runs as fast as it can (a plant at ``--speed-factor 0``): raised, that one
    would only take the CPU from everything else, the MAVSDK client included.

    Never raises for lack of permission (no root, no ``CAP_SYS_NICE``, a container): it then
    falls back (``realtime`` → ``high`` → ``normal``) and says why. Threads started later
    inherit the setting."""
    if mode not in PRIORITY_MODES:
        raise ValueError(f"priority must be one of {', '.join(PRIORITY_MODES)} (got {mode!r})")
    if mode == "normal" or (mode == "auto" and not paced):
        return "priority normal (not changed" + (", unpaced)" if mode == "auto" else ")")
    notes = []
    if mode == "realtime":
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))
            return f"priority realtime (SCHED_FIFO {RT_PRIORITY})"
        except (OSError, AttributeError) as e:
            notes.append(f"SCHED_FIFO refused: {getattr(e, 'strerror', None) or e}")
    try:
        current = os.getpriority(os.PRIO_PROCESS, 0)
        if current > HIGH_NICE:
            os.setpriority(os.PRIO_PROCESS, 0, HIGH_NICE)
        group = _autogroup_nice(HIGH_NICE)
        got = f"priority high (nice {min(current, HIGH_NICE)}{group})"
    except (OSError, AttributeError) as e:
        notes.append(f"nice {HIGH_NICE} refused: {getattr(e, 'strerror', None) or e}")
        got = "priority normal"
    return got + (f"; {'; '.join(notes)}" if notes else "")


def _autogroup_nice(nice: int) -> str:
    """Give this process's autogroup ``nice`` if the kernel groups by session and this process
    leads its own session; the words to add to the priority line ("" without autogroups)."""
    try:
        with open(AUTOGROUP_ENABLED) as f:
            if f.read().strip() != "1":
                return ""
    except OSError:
        return ""  # no autogroup scheduling on this kernel
    if os.getsid(0) != os.getpid():
        return ", weighed within its session's autogroup only"
    try:
        with open(AUTOGROUP_SELF, "w") as f:
            f.write(f"{nice}\n")
    except OSError as e:
        return f", autogroup nice {nice} refused: {e.strerror or e}"
    return f", autogroup nice {nice}"


def add_priority_argument(parser) -> None:
    """The ``--priority`` option of the plant and the companion (one spelling for both)."""
    parser.add_argument(
        "--priority", default="auto", choices=PRIORITY_MODES,
        help=f"scheduling priority of this process (default auto: high = nice {HIGH_NICE} "
             "while paced to the wall clock, normal when unpaced; "
             f"realtime: SCHED_FIFO {RT_PRIORITY}, as PX4 runs its tasks, for a machine that "
             "can keep up; normal: unchanged). Without the permission (root or CAP_SYS_NICE) "
             "it falls back and says so")


def wait_readable(fds, timeout_s: float, spin_s: float = 0.0) -> list:
    """``select``'s readable list of ``fds`` within ``timeout_s``, polled without sleeping for
    the first ``spin_s`` of it.

    A process woken from ``select`` by a datagram pays the kernel's wake-up and the
    scheduler's latency on every tick; a lockstep pair running unpaced waits for each
    other's datagram twice a tick. Polling for a short, bounded while first avoids the
    sleep when the answer comes quickly, and costs at most ``spin_s`` of CPU per wait when it
    does not. Only for loops that are meant to run flat out: a paced loop spins 0 s."""
    if spin_s > 0.0 and timeout_s > 0.0:
        spin = min(spin_s, timeout_s)
        end = time.perf_counter() + spin
        while True:
            r, _, _ = select.select(fds, [], [], 0.0)
            if r:
                return r
            if time.perf_counter() >= end:
                break
        timeout_s -= spin
    r, _, _ = select.select(fds, [], [], max(timeout_s, 0.0))
    return r
