"""A busy neighbour on one core, for checking that real-time tests do not assume an idle machine.

Runs a command while a second process spins a busy loop pinned to one CPU, then stops the
spinner; the spinner also stops by itself after ``--max-s`` seconds whatever happens to
this process (it checks the clock every few million iterations), so it can never be left
behind. Exit status: the command's.

    python -m tests.hog [--core N] [--max-s S] -- CMD [ARGS...]
    python -m tests.hog --core 0 -- .venv/bin/python -m pytest tests/link/test_pacing.py -q

Without a command it only spins for ``--max-s`` seconds (bounded as well).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import time


def spin(core: int, max_s: float) -> None:
    """Busy loop on ``core`` until ``max_s`` seconds have passed."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {core})
    end = time.monotonic() + max_s
    x = 0
    while time.monotonic() < end:
        for _ in range(200_000):  # ~10 ms of pure Python work between clock reads
            x = (x * 1103515245 + 12345) & 0x7FFFFFFF


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--core", type=int, default=0, help="CPU the spinner is pinned to (0)")
    ap.add_argument("--max-s", type=float, default=3600.0,
                    help="the spinner stops after this many seconds at the latest (3600)")
    ap.add_argument("cmd", nargs=argparse.REMAINDER, help="command to run under the load")
    args = ap.parse_args(argv)
    cmd = args.cmd[1:] if args.cmd[:1] == ["--"] else args.cmd
    if args.core not in range(os.cpu_count() or 1):
        ap.error(f"--core {args.core}: this machine has CPUs 0..{(os.cpu_count() or 1) - 1}")
    if not args.max_s > 0:
        ap.error("--max-s must be > 0")
    # SIGTERM (kill PID) ends this process through the finally below, spinner included
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    hog = mp.get_context("spawn").Process(target=spin, args=(args.core, args.max_s),
                                          daemon=True)
    hog.start()
    try:
        if not cmd:
            hog.join()
            return 0
        return subprocess.run(cmd).returncode
    finally:
        if hog.is_alive():
            hog.terminate()
        hog.join(5)


if __name__ == "__main__":
    sys.exit(main())
