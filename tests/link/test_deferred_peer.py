"""A peer whose host name does not resolve yet (a container that has not started) is retried,
and the look-up never holds up the link's caller (the plant's tick loop)."""

import socket
import threading

import sitl_plant.link.transport as transport
from sitl_plant.link.transport import UdpLink, try_resolve

FRAME = b"\xfd" + b"\x00" * 11


def _settle(link):
    """Wait for the link's look-up in flight (bounded), so the next flush takes its answer."""
    if link._resolver is not None:
        link._resolver.join(10.0)
        assert not link._resolver.is_alive()


def test_unresolvable_peer_is_counted_not_fatal_and_resolves_later():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    port = rx.getsockname()[1]
    link = UdpLink("api", ("127.0.0.1", 0), None, peer_name=("no-such-host.invalid", port))
    try:
        assert try_resolve("no-such-host.invalid", port) is None
        link.queue_frame(FRAME)
        assert link.flush() == 0
        assert link.counters["tx_no_peer"] == 1
        _settle(link)
        link.queue_frame(FRAME)
        assert link.flush() == 0  # the answer was "no such host": still no peer
        assert link.peer is None
        # the container appears: the name now resolves (simulated by renaming the peer)
        _settle(link)
        link.peer_name = ("localhost", port)
        link._next_resolve = 0.0
        link.queue_frame(FRAME)
        assert link.flush() == 0  # the look-up has started, the frame is not held back
        _settle(link)
        link.queue_frame(FRAME)
        assert link.flush() == 1
        assert link.peer == ("127.0.0.1", port)
        assert link.counters["peer_resolved"] == 1
        assert rx.recvfrom(100)[0].startswith(b"\xfd")
    finally:
        link.close()
        rx.close()


def test_a_look_up_that_hangs_does_not_block_flush(monkeypatch):
    """Docker's DNS, unable to reach an outside server, answers an unknown name after 10 s."""
    release, started = threading.Event(), threading.Event()
    calls = []

    def hanging(host, port):
        calls.append(host)
        started.set()
        release.wait(30.0)
        return None

    monkeypatch.setattr(transport, "try_resolve", hanging)
    link = UdpLink("api", ("127.0.0.1", 0), None, peer_name=("mission", 14540))
    try:
        for _ in range(5):
            link._next_resolve = 0.0
            link.queue_frame(FRAME)
            assert link.flush() == 0  # returns while the look-up is still hanging
        assert started.wait(10.0)
        assert calls == ["mission"]  # one look-up in flight at a time
        assert link.counters["tx_no_peer"] == 5
    finally:
        release.set()
        _settle(link)
        link.close()


def test_a_refused_send_is_counted_and_said_once_never_raised(capsys):
    link = UdpLink("gcs", ("127.0.0.1", 0), ("127.0.0.1", 0))  # port 0: EINVAL on every send
    try:
        for _ in range(3):
            link.queue_frame(FRAME)
            assert link.flush() == 0
        assert link.counters["tx_error"] == 3 and link.counters["tx_error_EINVAL"] == 3
        err = capsys.readouterr().err
        assert err.count("cannot send to") == 1 and "tx_error_EINVAL" in err
    finally:
        link.close()
