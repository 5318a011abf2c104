"""The same rows whichever executor ran them, and a campaign that survives being killed.

All on the small campaign of conftest.py (12 episodes), flown once on the local process pool
as the reference. Costs on the 2-core machine: reference ≈ 8 s, Dask LocalCluster ≈ 10 s,
separate scheduler + worker processes ≈ 15 s, interrupt/kill/resume ≈ 15 s.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pandas.testing as pdt
import pytest

from hexftc.campaign import load_campaign
from hexftc.campaign.episode import COLUMNS, NONDETERMINISTIC
from hexftc.campaign.runner import comparable, run_campaign


def _quiet(*a):
    pass


@pytest.mark.slow
def test_reference_rows_are_real_flights(small_reference):
    """What the other tests compare against is worth comparing: every strategy flew, the
    companion isolated motor 1 and flew on, the plain mixer lost the vehicle (it flips within
    ~1-10 s of the failure, so not always inside these short episodes), the table has the
    schema."""
    df, out = small_reference
    assert list(df.columns) == list(COLUMNS) and len(df) == 12
    assert (df["error"] == "").all()
    auto = df[df["strategy"] == "auto"]
    assert auto["isolated"].all() and (auto["isolation_ms"] < 100).all()
    assert auto["survived"].all() and (auto["strategy_flown"] != "").all()
    plain = df[df["strategy"] == "plain"]
    lost = plain[~plain["survived"]]
    assert len(lost) >= 1 and (lost["unstable_reason"] == "attitude").all()  # it flips
    # hover ≈ 215 W (6 × 0.080 N m × 447.5 rad/s); more in wind and with five or four rotors
    assert (df["power_W"] > 150).all() and (df["power_W"] < 400).all()
    # common random numbers: the three strategies of an episode share its draws
    g = df.groupby(["wind_m_s", "episode"])
    assert (g["seed"].nunique() == 1).all() and (g["fail_at_s"].nunique() == 1).all()
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "Survived by failure set" in html


@pytest.mark.slow
def test_dask_localcluster_gives_the_same_rows(small_file, small_reference, tmp_path):
    ref, _ = small_reference
    res = run_campaign(load_campaign(small_file), tmp_path, jobs=2, dask="local",
                       progress=False, report=False, out=_quiet)
    assert res.complete and res.ran == 12 and "LocalCluster" in res.executor
    got = pd.read_parquet(tmp_path / "episodes.parquet")
    pdt.assert_frame_equal(comparable(got), comparable(ref), check_exact=True)
    assert set(NONDETERMINISTIC) < set(got.columns)


def _wait_for(pred, timeout_s: float, what: str, procs=()):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return
        for p in procs:
            if p.poll() is not None:
                raise AssertionError(f"{what}: process {p.args} exited with {p.returncode}")
        time.sleep(0.1)
    raise AssertionError(f"{what}: not within {timeout_s} s")


@pytest.mark.e2e
def test_dask_scheduler_and_worker_processes_on_loopback(small_file, small_reference, tmp_path):
    """A real dask.distributed scheduler and worker as separate processes on loopback (ports
    chosen by the OS, read from the scheduler file), the campaign through --dask tcp://."""
    ref, _ = small_reference
    sched_file = tmp_path / "scheduler.json"
    logs = [open(tmp_path / n, "w") for n in ("scheduler.log", "worker.log")]
    procs = []
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
             "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
            stdout=logs[0], stderr=subprocess.STDOUT))

        def address():
            try:
                return json.loads(sched_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                return None

        _wait_for(lambda: address() is not None, 60, "scheduler file", procs)
        addr = address()
        assert addr.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nworkers", "2",
             "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1",
             "--death-timeout", "60"], stdout=logs[1], stderr=subprocess.STDOUT))
        out = tmp_path / "out"
        r = subprocess.run([sys.executable, "-m", "hexftc.cli", "campaign", str(small_file),
                            "--out", str(out), "--dask", addr, "--quiet", "--no-report"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stdout + r.stderr
        assert f"Dask scheduler {addr}" in r.stdout
        got = pd.read_parquet(out / "episodes.parquet")
        pdt.assert_frame_equal(comparable(got), comparable(ref), check_exact=True)
        # the episodes ran in the worker processes started above (the nannies' children)
        import psutil  # a dependency of distributed

        kids = {c.pid for c in psutil.Process(procs[1].pid).children(recursive=True)}
        ran_in = {int(w.rsplit(":", 1)[1]) for w in got["worker"]}
        assert ran_in and ran_in <= kids, (ran_in, kids)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(10)
        for f in logs:
            f.close()


def _lines(p: Path) -> int:
    try:
        return p.read_bytes().count(b"\n")
    except OSError:
        return 0


@pytest.mark.slow
def test_interrupted_and_killed_campaign_resumes_without_repeating(small_file, small_reference,
                                                                    tmp_path):
    """Ctrl-C mid-run (exit 130, partial table written), then SIGKILL mid-run, then a run to
    the end: every episode flown exactly once (12 journal lines), the rows those of an
    uninterrupted run on another executor."""
    ref, _ = small_reference
    out = tmp_path / "out"
    journal = out / "journal.jsonl"
    cmd = [sys.executable, "-m", "hexftc.cli", "campaign", str(small_file), "--out", str(out),
           "--jobs", "1", "--quiet", "--no-report"]
    # a suite started in the background (``make test &``) runs with SIGINT ignored, which
    # children inherit and Python then never turns into KeyboardInterrupt: give the campaign
    # the default disposition a terminal's Ctrl-C would meet
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    _wait_for(lambda: _lines(journal) >= 2, 120, "first episodes", [p])
    p.send_signal(signal.SIGINT)
    so, se = p.communicate(timeout=60)
    assert p.returncode == 130, so + se
    assert "interrupted; run the same command again to resume" in se
    n1 = _lines(journal)
    assert 2 <= n1 < 12
    assert len(pd.read_parquet(out / "episodes.parquet")) == n1  # what was done is in the table

    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: _lines(journal) >= n1 + 2, 120, "more episodes", [p])
    p.kill()  # SIGKILL: no handler, no table written, maybe a cut line
    p.communicate(timeout=30)
    n2 = _lines(journal)
    assert n1 + 2 <= n2 < 12

    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"12 episodes in 6 cells, {n2} already in journal.jsonl; flying {12 - n2}" in r.stdout
    lines = journal.read_text().splitlines()
    ids = [json.loads(x)["id"] for x in lines]
    assert len(ids) == 12 and len(set(ids)) == 12  # nothing flown twice
    got = pd.read_parquet(out / "episodes.parquet")
    pdt.assert_frame_equal(comparable(got), comparable(ref), check_exact=True)
    # and again: nothing left to fly
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "12 already in journal.jsonl; all done" in r.stdout
    assert _lines(journal) == 12
