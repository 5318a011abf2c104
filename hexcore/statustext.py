"""Long STATUSTEXT over MAVLink 2: cutting a text into chunks and joining them again.

The wire contract (common.xml, STATUSTEXT ``id``/``chunk_seq``): a text longer than the
50-byte field goes out as chunks sharing a non-zero ``id``, numbered from 0; every chunk but
the last fills the field, and the last is shorter (it holds a NUL), so a text whose length is
a multiple of 50 ends with an empty chunk. A receiver (MAVSDK, QGroundControl) ends a long
text at the first chunk that does not fill the field. Text ``id = 0`` stands alone.

Chunks are cut at byte 50 whatever is there (a word, or a multi-byte UTF-8 character, may
span two chunks); joined, the bytes are the text again. The plant sends with
:func:`chunks`; the mission scripts and the test rig read with :class:`Assembler`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["TEXT_BYTES", "MISSING", "chunks", "Chunker", "Assembler"]

TEXT_BYTES = 50  # STATUSTEXT.text: char[50]
MISSING = "[...]"  # stands where chunks were lost


def chunks(text: str, size: int = TEXT_BYTES) -> list[bytes]:
    """``text`` as UTF-8 in chunks of exactly ``size`` bytes and a shorter last one.

    One chunk (possibly empty) for a text that fits; otherwise the full chunks and a last
    one shorter than ``size`` (empty when the length is a multiple of ``size``), so that the
    receiver can tell where the text ends.
    """
    raw = text.encode("utf-8", "replace")
    if len(raw) <= size:
        return [raw]
    return [raw[i:i + size] for i in range(0, len(raw) + 1, size)]


class Chunker:
    """One sender's STATUSTEXT fields: :meth:`fields` gives ``(text, id, chunk_seq)`` per
    chunk, with ``id`` 0 for a text that fits and a fresh non-zero id (1..65535, wrapping)
    for a longer one. Both link ends send through one of these."""

    def __init__(self) -> None:
        self._last_id = 0

    def fields(self, text: str) -> list[tuple[bytes, int, int]]:
        parts = chunks(text)
        if len(parts) == 1:
            return [(parts[0], 0, 0)]
        self._last_id = (self._last_id % 0xFFFF) + 1
        return [(c, self._last_id, i) for i, c in enumerate(parts)]


@dataclass
class _Open:
    msg_id: int
    severity: int
    next_seq: int = 0
    parts: list[bytes] = field(default_factory=list)

    def text(self) -> str:
        return b"".join(self.parts).decode("utf-8", "replace")


class Assembler:
    """Joins STATUSTEXT chunks per sender, as MAVLink 2 receivers do.

    :meth:`add` takes one STATUSTEXT (its sender, severity, text, ``id``, ``chunk_seq``) and
    returns the texts it completes, as ``(severity, text)``: a stand-alone text at once; a
    long one when its last chunk (shorter than the field) arrives. Lost chunks are marked
    with :data:`MISSING`; a long text whose last chunk never came is returned, marked, when
    the same sender starts another one, or by :meth:`flush`. Repeated chunks are ignored.
    """

    def __init__(self) -> None:
        self._open: dict[object, _Open] = {}

    def add(self, source, severity: int, text: str | bytes, msg_id: int = 0,
            chunk_seq: int = 0) -> list[tuple[int, str]]:
        raw = text.encode("utf-8", "replace") if isinstance(text, str) else bytes(text)
        raw = raw.split(b"\x00", 1)[0]
        out: list[tuple[int, str]] = []
        cur = self._open.get(source)
        if not msg_id:
            if cur is not None:  # a long text cut short by a stand-alone one
                out.append(self._close(source, lost_end=True))
            out.append((int(severity), raw.decode("utf-8", "replace")))
            return out
        if cur is not None and cur.msg_id != msg_id:
            out.append(self._close(source, lost_end=True))
            cur = None
        if cur is None:
            cur = self._open[source] = _Open(msg_id, int(severity))
        if chunk_seq < cur.next_seq:
            return out  # repeated (or older) chunk
        if chunk_seq > cur.next_seq:
            cur.parts.append(MISSING.encode())
        cur.parts.append(raw)
        cur.next_seq = chunk_seq + 1
        if len(raw) < TEXT_BYTES:
            out.append(self._close(source))
        return out

    def flush(self) -> list[tuple[int, str]]:
        """The long texts still waiting for their last chunk, marked as cut short."""
        return [self._close(s, lost_end=True) for s in list(self._open)]

    def _close(self, source, lost_end: bool = False) -> tuple[int, str]:
        cur = self._open.pop(source)
        text = cur.text()
        return cur.severity, text + MISSING if lost_end else text
