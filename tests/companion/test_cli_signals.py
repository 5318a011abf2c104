"""``hexftc companion`` stops cleanly on SIGTERM however many a supervisor sends (issue 20)."""

from __future__ import annotations

import signal
import time

import pytest

from tests.companion.test_e2e import _start, _stop
from tests.conftest import free_udp_port

pytestmark = [pytest.mark.e2e]


def test_sigterms_all_through_the_shutdown_still_end_in_a_clean_exit(tmp_path):
    # Python's finalisation puts SIG_DFL back under a Python handler: a second SIGTERM in
    # that window ended a clean stop with -15. A burst until the process is gone covers
    # every moment of its shutdown
    p, lines, f = _start(["companion", "--connect", f"udpout:127.0.0.1:{free_udp_port()}",
                          "--no-signing"], tmp_path / "companion.err")
    try:
        deadline = time.monotonic() + 180  # bounds waiting only
        while not any(s.startswith("hexftc companion: hex") for s in lines):
            assert p.poll() is None and time.monotonic() < deadline, lines
            time.sleep(0.05)
        time.sleep(0.3)
        sent = 0
        while p.poll() is None and time.monotonic() < deadline:
            p.send_signal(signal.SIGTERM)
            sent += 1
            time.sleep(0.001)
        status = p.wait(timeout=30)
    finally:
        _stop(p)
        f.close()
    time.sleep(0.2)  # the pump thread's last lines
    assert sent > 0 and status == 0, (tmp_path / "companion.err").read_text()[-2000:]
    assert any(s.startswith("hexftc companion: stopped;") for s in lines), lines[-5:]
