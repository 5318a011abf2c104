"""The companion's outgoing frames carry consecutive MAVLink sequence numbers."""

from companion.link import CompanionLink
from companion.loop import CompanionConfig, CompanionLoop
from hexcore.airframe import load_airframe
from tests.conftest import free_udp_port


def test_outgoing_frames_number_themselves():
    af = load_airframe()
    loop = CompanionLoop(af, CompanionConfig())
    link = CompanionLink(af, loop, f"udpout:127.0.0.1:{free_udp_port()}", None, log=lambda s: None)
    try:
        hb = link.enc.heartbeat_encode(18, 8, 0, 0, 4)
        frames = [link._pack(hb) for _ in range(300)]
    finally:
        link.close()
    seqs = [f[4] for f in frames]  # MAVLink 2: magic, len, incompat, compat, seq
    assert all(f[0] == 0xFD for f in frames)
    assert seqs[:3] == [seqs[0], (seqs[0] + 1) % 256, (seqs[0] + 2) % 256]
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:], strict=False))
