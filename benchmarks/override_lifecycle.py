"""The override's lifecycle with the real processes, measured (issue 10).

Plant hovering armed at 5 m (signed companion link, real time), companion overriding a
failed motor 1; then:

* ``kill -9`` of the companion: the plant's takeover, simulation ms of silence at the
  ``override_timeout`` (rule: more than COM_OVR_LOSS_T = 100 ms, at most one tick more);
* SIGSTOP/SIGCONT of the plant for 50, 100, 300 ms (3 each): override losses caused;
* SIGSTOP/SIGCONT of the companion for 50, 100, 300 ms (3 each): losses, and for each loss
  the re-engagement delay, in simulation ms from the plant's timeout and in wall ms (and
  ticks at the speed factor) from the SIGCONT to the plant's ``override_engaged`` line;
* the plant killed and restarted under the running companion: simulation time of the new
  plant when the companion is heard, wall time from the new plant's ready line.

    .venv/bin/python benchmarks/override_lifecycle.py [--speed 1]

The last line is the figure. Real time on a shared machine: load matters, so the load
average is printed with the figures.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.companion.lifecycle import Stack  # noqa: E402

TICK_MS = 4.0


def _silent(ev) -> float:
    return float(re.search(r"silent_ms=([0-9.]+)", ev[3]).group(1))


def overriding(st: Stack, fail_motor: int = 1) -> None:
    t = st.converged(timeout_s=120)
    time.sleep(1.0)
    st.gcs.fail_motor(fail_motor)
    st.plant.wait_line("override_engaged", 30, "err", after=t)
    time.sleep(1.0)


def engaged_now(st: Stack) -> bool:
    evs = st.plant.events("override_timeout") + st.plant.events("override_engaged")
    return bool(evs) and max(evs, key=lambda e: e[1])[2] == "override_engaged"


def stall(st: Stack, who: str, ms: float, speed: float) -> dict:
    proc = st.plant if who == "plant" else st.companion
    end = time.monotonic() + 5
    while not engaged_now(st) and time.monotonic() < end:
        time.sleep(0.05)
    n_to = len(st.plant.events("override_timeout"))
    proc.signal(signal.SIGSTOP)
    t_stop = time.monotonic()
    time.sleep(ms / 1000)
    proc.signal(signal.SIGCONT)
    t_cont = time.monotonic()
    time.sleep(1.0)
    tos = st.plant.events("override_timeout")[n_to:]
    row = {"who": who, "ms": ms, "losses": len(tos), "reeng_sim_ms": None, "reeng_wall_ms": None}
    if tos:
        to = tos[0]
        eng = [e for e in st.plant.events("override_engaged") if e[1] > to[1]]
        if eng:
            row["reeng_sim_ms"] = (eng[0][1] - to[1]) * 1000
            row["reeng_wall_ms"] = max(0.0, (eng[0][0] - t_cont) * 1000)
            row["reeng_ticks"] = row["reeng_wall_ms"] * speed / TICK_MS
        row["silent_ms"] = _silent(to)
        row["loss_after_stop_ms"] = (to[0] - t_stop) * 1000
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        st = Stack(Path(d), speed=a.speed)
        try:
            st.start_plant()
            st.start_companion()
            overriding(st)
            for who in ("plant", "companion"):
                for ms in (50, 100, 300):
                    for _ in range(a.repeats):
                        rows.append(stall(st, who, ms, a.speed))
            spontaneous = len(st.plant.events("override_timeout")) - sum(r["losses"]
                                                                         for r in rows)
            # kill -9 while overriding
            end = time.monotonic() + 5
            while not engaged_now(st) and time.monotonic() < end:
                time.sleep(0.05)
            n_to = len(st.plant.events("override_timeout"))
            was_engaged = engaged_now(st)
            t_kill = st.companion.kill9()
            end = time.monotonic() + 5
            while len(st.plant.events("override_timeout")) == n_to and time.monotonic() < end:
                time.sleep(0.02)
            tos = st.plant.events("override_timeout")[n_to:]
            if not was_engaged:
                print("(the plant was not engaged when the companion was killed)")
            kill_ms = _silent(tos[0]) if tos else float("nan")
            kill_wall = (tos[0][0] - t_kill) * 1000 if tos else float("nan")
            # restart the plant under a running companion
            st.start_companion()
            st.converged(after=t_kill, timeout_s=120)
            t_k = st.plant.kill9()
            time.sleep(0.5)
            p2 = st.start_plant(1)
            t_ready = p2.out[0][0]
            t_c, line = p2.wait_line("companion connected", 20, "err")
            accept_sim_s = float(re.search(r"t=([0-9.]+) s", line).group(1))
            accept_wall_ms = (t_c - t_ready) * 1000
            t_reset, _ = st.companion.wait_line("plant time reset", 20, after=t_k)
        finally:
            st.close()
    for p in st.plants:
        for ev in p.events():
            if ev[2] in ("fault", "crash", "override_engaged", "override_released",
                         "override_timeout", "disarm"):
                print(f"  plant event t={ev[1]:.3f} s {ev[2]} {ev[3][:60]}")
    print(f"load average {os.getloadavg()[0]:.1f} (2 cores), speed factor {a.speed:g}")
    print(f"{'stalled':10} {'ms':>4} {'losses':>6} {'silent ms':>9} {'re-engaged after':>17}")
    for r in rows:
        re_s = ("-" if r["reeng_sim_ms"] is None else
                f"{r['reeng_sim_ms']:.0f} ms sim / {r['reeng_wall_ms']:.0f} ms wall "
                f"({r['reeng_ticks']:.1f} ticks) after SIGCONT")
        sil = f"{r.get('silent_ms', float('nan')):.0f}" if r["losses"] else "-"
        print(f"{r['who']:10} {r['ms']:4.0f} {r['losses']:6d} {sil:>9} "
              f"{re_s if r['losses'] else ''}")
    print(f"losses outside the stalls (a companion descheduled by the machine's load): "
          f"{spontaneous}")
    plant_losses = sum(r["losses"] for r in rows if r["who"] == "plant")
    print(f"kill -9 of the companion: taken back after {kill_ms:.0f} ms of simulation "
          f"({kill_ms / TICK_MS:.0f} ticks; rule > 100, <= 104), line read {kill_wall:.0f} ms "
          "after the kill")
    print(f"plant restarted: companion heard at t={accept_sim_s:.3f} s of the new plant, "
          f"{accept_wall_ms:.0f} ms after its ready line")
    worst = max((r["reeng_wall_ms"] for r in rows if r["reeng_wall_ms"] is not None),
                default=float("nan"))
    print(f"figure: kill -9 takeover {kill_ms:.0f} ms sim; plant stalls caused "
          f"{plant_losses} losses; worst re-engagement {worst:.0f} ms wall after SIGCONT; "
          f"restarted plant accepted the companion at t={accept_sim_s:.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
