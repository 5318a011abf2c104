"""hexcore.realtime.wait_readable: a bounded poll before select sleeps."""

import socket
import threading
import time

from hexcore.realtime import LOCKSTEP_SPIN_S, wait_readable


def _pair():
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(("127.0.0.1", 0))
    a.setblocking(False)
    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    return a, b


def test_a_datagram_already_there_is_found_at_once_with_or_without_a_spin():
    a, b = _pair()
    with a, b:
        b.sendto(b"x", a.getsockname())
        time.sleep(0.01)
        assert wait_readable([a], 1.0, 0.0) == [a]
        assert wait_readable([a], 1.0, LOCKSTEP_SPIN_S) == [a]


def test_nothing_arriving_returns_empty_after_the_timeout_not_the_spin_alone():
    a, b = _pair()
    with a, b:
        t0 = time.perf_counter()
        assert wait_readable([a], 0.03, 0.01) == []
        dt = time.perf_counter() - t0
        assert 0.028 <= dt < 0.5  # the whole timeout, the spin included in it
        t0 = time.perf_counter()
        assert wait_readable([a], 0.002, 0.05) == []  # a spin longer than the timeout
        assert time.perf_counter() - t0 < 0.04


def test_a_datagram_during_the_spin_or_during_the_sleep_is_returned():
    for delay in (0.0002, 0.02):  # inside a 5 ms spin, and after it (select sleeping)
        a, b = _pair()
        with a, b:
            t = threading.Timer(delay, b.sendto, (b"x", a.getsockname()))
            t.start()
            t0 = time.perf_counter()
            assert wait_readable([a], 1.0, 0.005) == [a]
            assert time.perf_counter() - t0 < 0.5
            t.join()
