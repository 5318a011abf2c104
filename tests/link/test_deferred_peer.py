"""A peer whose host name does not resolve yet (a container that has not started) is retried."""

import socket

from sitl_plant.link.transport import UdpLink, try_resolve


def test_unresolvable_peer_is_counted_not_fatal_and_resolves_later():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    port = rx.getsockname()[1]
    link = UdpLink("api", ("127.0.0.1", 0), None, peer_name=("no-such-host.invalid", port))
    try:
        assert try_resolve("no-such-host.invalid", port) is None
        link.queue_frame(b"\xfd" + b"\x00" * 11)
        assert link.flush() == 0
        assert link.counters["tx_no_peer"] == 1
        # the container appears: the name now resolves (simulated by renaming the peer)
        link.peer_name = ("localhost", port)
        link._next_resolve = 0.0
        link.queue_frame(b"\xfd" + b"\x00" * 11)
        assert link.flush() == 1
        assert link.peer == ("127.0.0.1", port)
        assert rx.recvfrom(100)[0].startswith(b"\xfd")
    finally:
        link.close()
        rx.close()
