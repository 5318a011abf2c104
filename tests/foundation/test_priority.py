"""hexcore.realtime.raise_priority: what the plant and the companion ask of the scheduler.

Each case runs in a child process, so the test runner's own priority never changes."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from hexcore import realtime
from hexcore.realtime import HIGH_NICE, PRIORITY_MODES, RT_PRIORITY, raise_priority

CHILD = ("import os, sys; from hexcore.realtime import raise_priority; "
         "print(raise_priority(sys.argv[1])); "
         "print(os.getpriority(os.PRIO_PROCESS, 0), os.sched_getscheduler(0))")


def _child(mode: str, own_session: bool = False) -> tuple[str, int, int]:
    r = subprocess.run([sys.executable, "-c", CHILD, mode], capture_output=True, text=True,
                       timeout=60, check=True, start_new_session=own_session)
    words, nums = r.stdout.strip().splitlines()
    nice, policy = map(int, nums.split())
    return words, nice, policy


def _autogroups() -> bool:
    try:
        with open(realtime.AUTOGROUP_ENABLED) as f:
            return f.read().strip() == "1"
    except OSError:
        return False


#: what a child in the test runner's session adds to its priority line
SHARED = ", weighed within its session's autogroup only" if _autogroups() else ""


def _privileged() -> bool:
    return os.geteuid() == 0


def test_normal_leaves_the_scheduler_alone():
    words, nice, policy = _child("normal")
    assert words == "priority normal (not changed)"
    assert nice == os.getpriority(os.PRIO_PROCESS, 0) and policy == os.SCHED_OTHER


@pytest.mark.skipif(not _privileged(), reason="raising priority needs root or CAP_SYS_NICE")
@pytest.mark.parametrize("mode", ["auto", "high"])
def test_auto_and_high_run_at_nice_minus_10_under_the_fair_scheduler(mode):
    words, nice, policy = _child(mode)
    assert words == f"priority high (nice {HIGH_NICE}{SHARED})"
    assert nice == HIGH_NICE and policy == os.SCHED_OTHER


@pytest.mark.skipif(not (_privileged() and _autogroups()),
                    reason="needs root and a kernel with autogroup scheduling")
def test_a_session_leader_also_raises_its_autogroup():
    # hexftc run and stress start each process in a session of its own: there a nice value
    # weighs only inside the session's autogroup, and the companion's -10 counted for nothing
    # against a CPU hog in another session (issue 20: 20-40 ms late answers, a 21 deg tilt)
    r = subprocess.run([sys.executable, "-c",
                        "import sys; from hexcore.realtime import raise_priority; "
                        "print(raise_priority(sys.argv[1])); "
                        "print(open('/proc/self/autogroup').read().strip())", "high"],
                       capture_output=True, text=True, timeout=60, check=True,
                       start_new_session=True)
    words, group = r.stdout.strip().splitlines()
    assert words == f"priority high (nice {HIGH_NICE}, autogroup nice {HIGH_NICE})"
    assert group.endswith(f" nice {HIGH_NICE}")


def test_autogroup_off_unreadable_or_refused(monkeypatch, tmp_path):
    flag, group = tmp_path / "enabled", tmp_path / "autogroup"
    monkeypatch.setattr(realtime, "AUTOGROUP_ENABLED", str(flag))
    monkeypatch.setattr(realtime, "AUTOGROUP_SELF", str(group))
    monkeypatch.setattr(os, "getsid", lambda _pid: os.getpid())  # a session leader
    assert realtime._autogroup_nice(-10) == ""  # no such file: a kernel without autogroups
    flag.write_text("0\n")
    assert realtime._autogroup_nice(-10) == ""  # switched off
    flag.write_text("1\n")
    group.write_text("/autogroup-1 nice 0\n")
    assert realtime._autogroup_nice(-10) == ", autogroup nice -10"
    assert group.read_text() == "-10\n"
    group.unlink()
    group.mkdir()  # cannot be written: the kernel's refusal is reported, never raised
    assert realtime._autogroup_nice(-10).startswith(", autogroup nice -10 refused: ")
    monkeypatch.setattr(os, "getsid", lambda _pid: os.getpid() + 1)  # shares a session
    assert realtime._autogroup_nice(-10) == ", weighed within its session's autogroup only"


@pytest.mark.skipif(not _privileged(), reason="SCHED_FIFO needs root or CAP_SYS_NICE")
def test_realtime_is_sched_fifo_at_a_low_real_time_priority():
    words, _nice, policy = _child("realtime")
    assert words == f"priority realtime (SCHED_FIFO {RT_PRIORITY})"
    assert policy == os.SCHED_FIFO and 1 <= RT_PRIORITY < 50


def test_without_permission_it_falls_back_and_says_why(monkeypatch):
    # the kernel's answer to an unprivileged process, without changing this one's priority
    def refuse(*_a):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(os, "setpriority", refuse)
    monkeypatch.setattr(os, "getpriority", lambda *_a: 0)
    assert raise_priority("realtime") == (
        "priority normal; SCHED_FIFO refused: Operation not permitted; "
        f"nice {HIGH_NICE} refused: Operation not permitted")
    assert raise_priority("auto") == (
        f"priority normal; nice {HIGH_NICE} refused: Operation not permitted")


def test_auto_leaves_an_unpaced_process_alone():
    # a plant at --speed-factor 0 has no deadline; raised, it would starve the test's client
    assert raise_priority("auto", paced=False) == "priority normal (not changed, unpaced)"


def test_an_unknown_mode_is_an_error_that_names_the_choices():
    with pytest.raises(ValueError, match="auto, realtime, high, normal"):
        raise_priority("fast")
    assert PRIORITY_MODES == ("auto", "realtime", "high", "normal")


@pytest.mark.parametrize("cmd", ["plant", "companion"])
def test_both_processes_take_the_option_and_refuse_a_bad_value(cmd):
    r = subprocess.run([sys.executable, "-m", "hexftc.cli", cmd, "--priority", "fast"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--priority" in r.stderr and "realtime" in r.stderr
