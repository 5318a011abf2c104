"""Non-blocking UDP links that pack a tick's frames into as few datagrams as possible.

A :class:`UdpLink` owns one socket, its own pymavlink codec (so each link has its own sequence
numbers, as MAVLink expects per channel), an output queue and optional signing and tlog hooks.
Frames queued during a tick go out together on :meth:`flush`: one datagram per tick unless
they exceed ``max_datagram`` bytes (1400 by default, below a 1500-byte Ethernet MTU so
container networks never fragment). Receivers parse a buffer of frames per datagram, as
MAVSDK, QGroundControl, MAVProxy and PX4 all do.
"""

from __future__ import annotations

import errno
import socket
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable

from hexcore.errors import ConfigError
from hexcore.mavframe import pack_frame, reseq_frame
from sitl_plant.link.mav import new_codec
from sitl_plant.link.signing import SigningGuard
from sitl_plant.link.tlog import TlogWriter

__all__ = ["UdpLink", "resolve", "try_resolve"]

Addr = tuple[str, int]


def resolve(host: str, port: int, what: str) -> Addr:
    """An IPv4 (host, port), with a one-line ConfigError for bad input."""
    if not (0 <= int(port) <= 65535):
        raise ConfigError(f"{what}: port {port} out of range 0..65535")
    try:
        infos = socket.getaddrinfo(host, int(port), socket.AF_INET, socket.SOCK_DGRAM)
    except socket.gaierror as e:
        raise ConfigError(f"{what}: cannot resolve host {host!r} ({e.strerror})") from None
    return infos[0][4][0], int(port)


def try_resolve(host: str, port: int) -> Addr | None:
    """Like :func:`resolve` but ``None`` while the host name does not resolve (yet)."""
    try:
        infos = socket.getaddrinfo(host, int(port), socket.AF_INET, socket.SOCK_DGRAM)
    except socket.gaierror:
        return None
    return infos[0][4][0], int(port)


class UdpLink:
    """One MAVLink channel over UDP.

    ``bind`` is the local address (port 0 = ephemeral); ``peer`` where datagrams go (``None``
    until learned, for the companion link). ``peer_name`` is a (host, port) still to be
    resolved: in a container network a peer's name appears only when its container starts,
    so the link retries once a second until it resolves, as PX4 keeps sending to a partner
    that is not there yet. The look-up runs in a thread: ``getaddrinfo`` blocks (Docker's
    DNS takes 10 s to say that a container not started yet does not exist when it cannot
    reach an outside server), and the tick loop must never wait for it. ``now_us`` returns
    the simulation time used to stamp tlog records.
    """

    def __init__(
        self,
        name: str,
        bind: Addr,
        peer: Addr | None = None,
        *,
        signer: SigningGuard | None = None,
        tlog: TlogWriter | None = None,
        now_us: Callable[[], int] = lambda: 0,
        max_datagram: int = 1400,
        peer_name: tuple[str, int] | None = None,
    ):
        self.name = name
        self.peer = peer
        self.peer_name = peer_name if peer is None else None
        self._next_resolve = 0.0
        self._resolver: threading.Thread | None = None
        self._resolved: Addr | None = None
        self.signer = signer
        self.tlog = tlog
        self.now_us = now_us
        self.max_datagram = int(max_datagram)
        self.codec = new_codec()
        self.counters: Counter = Counter()
        self._out: list[bytes] = []
        self._out_bytes = 0
        self._fwd_seq: dict[tuple[int, int], int] = {}
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            s.bind(bind)
        except OSError as e:
            s.close()
            # a fixed local port per link, as PX4 SITL binds: taken means another plant (or a
            # PX4 SITL) already serves this link, and both would talk to the same peer
            hint = (": another plant (or PX4 SITL) already serves this link; give each plant "
                    "its own ports (hexftc plant --help, 'links')"
                    if e.errno == errno.EADDRINUSE else "")
            raise ConfigError(
                f"{name} link: cannot bind UDP {bind[0]}:{bind[1]} ({e.strerror or e}){hint}"
            ) from None
        s.setblocking(False)
        self.sock = s
        self.local = s.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    # ------------------------------------------------------------------ sending
    def queue_msg(self, msg) -> None:
        """Pack a pymavlink message (or a ``(msgid, payload)`` pair) and queue it.

        Each link numbers its frames (``seq``) itself, as MAVLink expects per channel.
        """
        c = self.codec
        if isinstance(msg, tuple):
            if self.signer is not None:  # packed and signed in one pass: a batch of one
                self.queue_payloads((msg,))
                return
            frame = pack_frame(msg[0], msg[1], c.seq, c.srcSystem, c.srcComponent)
        else:
            frame = msg.pack(c)
        c.seq = (c.seq + 1) & 0xFF
        self.queue_frame(frame)

    def queue_payloads(self, items) -> None:
        """Queue ``(msgid, payload)`` pairs (wire order) as :meth:`queue_msg` would one by
        one; signed in one batch (one clock reading for the timestamps) when the link signs.
        """
        if not items:
            return
        if self.signer is None:
            for m in items:
                self.queue_msg(m)
            return
        c = self.codec
        frames = self.signer.pack_signed_batch(items, c.seq, c.srcSystem, c.srcComponent)
        c.seq = (c.seq + len(frames)) & 0xFF
        if self.tlog is not None:
            t_us = self.now_us()
            for f in frames:
                self.tlog.write(t_us, f, self.name)  # the writer strips the signature
        self._out += frames
        self._out_bytes += sum(map(len, frames))
        self.counters["tx_frames"] += len(frames)

    def queue_frame(self, frame: bytes) -> None:
        """Queue one unsigned frame (signed here if the link signs); log it unsigned."""
        if self.tlog is not None:
            self.tlog.write(self.now_us(), frame, self.name)
        if self.signer is not None:
            frame = self.signer.sign(frame)
        self._out.append(frame)
        self._out_bytes += len(frame)
        self.counters["tx_frames"] += 1

    def queue_forwarded(self, frame: bytes) -> None:
        """Queue an unsigned frame of another component (the companion's status) with a
        sequence number of this link's own for that component: a receiver on this link
        sees only the forwarded frames, so their original numbers would read as loss."""
        key = (frame[5], frame[6]) if frame[0] == 0xFD else (frame[3], frame[4])
        seq = self._fwd_seq.get(key, 0)
        self._fwd_seq[key] = (seq + 1) & 0xFF
        self.queue_frame(reseq_frame(frame, seq))

    @property
    def pending(self) -> int:
        return len(self._out)

    def flush(self) -> int:
        """Send everything queued, packed into datagrams. Returns the number of datagrams."""
        if not self._out:
            return 0
        frames, self._out, self._out_bytes = self._out, [], 0
        if self.peer is None and self.peer_name is not None:
            self._poll_resolve()
        if self.peer is None:
            self.counters["tx_no_peer"] += len(frames)
            return 0
        sent = 0
        chunk: list[bytes] = []
        size = 0
        for f in frames:
            if chunk and size + len(f) > self.max_datagram:
                sent += self._send(b"".join(chunk))
                chunk, size = [], 0
            chunk.append(f)
            size += len(f)
        if chunk:
            sent += self._send(b"".join(chunk))
        return sent

    def _poll_resolve(self) -> None:
        """Take a finished look-up's answer, or start one (at most once a second)."""
        r = self._resolver
        if r is not None:
            if r.is_alive():
                return
            self._resolver = None
            self.peer = self._resolved
            if self.peer is not None:
                self.counters["peer_resolved"] += 1
                return
        now = time.monotonic()  # I/O adapter: wall clock only paces the DNS retries
        if now >= self._next_resolve:
            self._next_resolve = now + 1.0
            name = self.peer_name

            def look_up():
                self._resolved = try_resolve(*name)

            self._resolver = threading.Thread(target=look_up, name=f"{self.name}-resolve",
                                              daemon=True)
            self._resolver.start()

    def _send(self, data: bytes) -> int:
        try:
            self.sock.sendto(data, self.peer)
        except (BlockingIOError, InterruptedError):
            self.counters["tx_dropped"] += 1
            return 0
        except ConnectionRefusedError:
            # ICMP port unreachable from an earlier datagram: nobody listens (yet). UDP links
            # keep sending, as PX4 does, so a client can connect at any time.
            self.counters["tx_refused"] += 1
            return 0
        except OSError as e:
            # unreachable network, a firewall, a full buffer, or any other refusal of this
            # datagram: counted (and the first of each kind said on stderr), never the end of
            # the plant; the link keeps sending as PX4's UDP links do
            self.counters["tx_error"] += 1
            if e.errno not in (errno.ENETUNREACH, errno.EHOSTUNREACH, errno.EPERM,
                               errno.ENOBUFS):
                key = f"tx_error_{errno.errorcode.get(e.errno, e.errno)}"
                if not self.counters[key]:
                    print(f"hexftc plant: {self.name} link: cannot send to {self.peer}: "
                          f"{e.strerror or e} (counted as {key})", file=sys.stderr, flush=True)
                self.counters[key] += 1
            return 0
        self.counters["tx_datagrams"] += 1
        return 1

    # ------------------------------------------------------------------ receiving
    def recv_all(self, limit: int = 1024) -> list[tuple[bytes, Addr]]:
        """Every datagram waiting on the socket (at most ``limit``), without blocking."""
        out = []
        for _ in range(limit):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue  # a queued ICMP error for an earlier send; not data
            except OSError:
                self.counters["rx_error"] += 1
                break
            out.append((data, addr))
        self.counters["rx_datagrams"] += len(out)
        return out

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
