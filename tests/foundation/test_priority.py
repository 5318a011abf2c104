"""hexcore.realtime.raise_priority: what the plant and the companion ask of the scheduler.

Each case runs in a child process, so the test runner's own priority never changes."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from hexcore.realtime import HIGH_NICE, PRIORITY_MODES, RT_PRIORITY, raise_priority

CHILD = ("import os, sys; from hexcore.realtime import raise_priority; "
         "print(raise_priority(sys.argv[1])); "
         "print(os.getpriority(os.PRIO_PROCESS, 0), os.sched_getscheduler(0))")


def _child(mode: str) -> tuple[str, int, int]:
    r = subprocess.run([sys.executable, "-c", CHILD, mode], capture_output=True, text=True,
                       timeout=60, check=True)
    words, nums = r.stdout.strip().splitlines()
    nice, policy = map(int, nums.split())
    return words, nice, policy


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
    assert words == f"priority high (nice {HIGH_NICE})"
    assert nice == HIGH_NICE and policy == os.SCHED_OTHER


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
