"""Long STATUSTEXT (MAVLink 2 id/chunk_seq): the plant's chunks, the readers' assembly."""

from __future__ import annotations

import pytest

from hexcore.statustext import MISSING, TEXT_BYTES, Assembler, Chunker, chunks


@pytest.mark.parametrize("n, sizes", [
    (0, [0]), (1, [1]), (50, [50]),  # fits: one chunk (sent with id 0)
    (51, [50, 1]), (99, [50, 49]),
    (100, [50, 50, 0]),  # a multiple of 50 ends with an empty chunk: the receiver's "last"
    (130, [50, 50, 30]),
])
def test_chunks_fill_the_field_but_the_last(n, sizes):
    text = "".join(chr(ord("a") + i % 26) for i in range(n))
    c = chunks(text)
    assert [len(x) for x in c] == sizes
    assert b"".join(c).decode() == text


def test_chunks_cut_words_and_characters_at_the_byte_and_join_back():
    text = "é" * 40  # 2 bytes each: after the "x", the 25th spans bytes 49..50, the cut
    c = chunks("x" + text)
    assert [len(x) for x in c] == [50, 31]
    assert b"".join(c).decode() == "x" + text


def _feed(asm, src, text, sev=4, msg_id=7, order=None):
    c = chunks(text)
    sid = msg_id if len(c) > 1 else 0
    out = []
    for i in order if order is not None else range(len(c)):
        out += asm.add(src, sev, c[i], sid, i)
    return out


@pytest.mark.parametrize("n", [10, 50, 51, 100, 149, 150, 151])
def test_assembler_joins_what_chunks_cut(n):
    text = ("param MPC_XY_VEL_MAX 99 out of range [0, 20] " * 5)[:n]
    assert _feed(Assembler(), (1, 1), text) == [(4, text)]


def test_assembler_keeps_senders_apart_and_emits_each_text_once():
    a = Assembler()
    long1, long2 = "A" * 120, "B" * 70
    c1, c2 = chunks(long1), chunks(long2)
    out = []
    out += a.add((1, 1), 4, c1[0], 3, 0)
    out += a.add((1, 191), 6, c2[0], 3, 0)  # the companion uses id 3 as well
    out += a.add((1, 1), 4, c1[1], 3, 1)
    out += a.add((1, 191), 6, "short", 0, 0)  # a stand-alone text cuts the companion's short
    out += a.add((1, 1), 4, c1[2], 3, 2)
    assert out == [(6, "B" * 50 + MISSING), (6, "short"), (4, long1)]
    assert a.flush() == []


def test_assembler_marks_lost_chunks_and_ignores_repeats():
    a = Assembler()
    text = "".join(str(i % 10) for i in range(160))  # 4 chunks: 50, 50, 50, 10
    c = chunks(text)
    out = a.add("p", 3, c[0], 9, 0) + a.add("p", 3, c[0], 9, 0)  # repeated
    out += a.add("p", 3, c[2], 9, 2)  # chunk 1 lost
    out += a.add("p", 3, c[3], 9, 3)
    assert out == [(3, text[:50] + MISSING + text[100:])]
    # the last chunk lost: the text comes out when the sender starts another, or on flush
    out = a.add("p", 3, c[0], 10, 0) + a.add("p", 3, c[1], 10, 1)
    assert out == []
    assert a.add("p", 2, "next", 0, 0) == [(3, text[:100] + MISSING), (2, "next")]
    a.add("p", 3, c[0], 11, 0)
    assert a.flush() == [(3, text[:50] + MISSING)] and a.flush() == []


def test_assembler_reads_nul_padded_fields():
    a = Assembler()
    field = b"hello" + b"\x00" * (TEXT_BYTES - 5)
    assert a.add(0, 6, field, 0, 0) == [(6, "hello")]


def test_chunker_numbers_long_texts_and_leaves_short_ones_at_id_zero():
    ch = Chunker()
    assert ch.fields("motor 3 failed") == [(b"motor 3 failed", 0, 0)]
    long = "companion: plant rejected 12 override frames (bad signature) in the last second"
    f1 = ch.fields(long)
    assert [i for _, _, i in f1] == list(range(len(f1))) and len(f1) == 2
    assert {sid for _, sid, _ in f1} == {1}
    assert b"".join(c for c, _, _ in f1).decode() == long
    assert {sid for _, sid, _ in ch.fields(long)} == {2}  # a fresh id per text
    a = Assembler()
    out = [t for c, sid, i in f1 for t in a.add((1, 191), 4, c, sid, i)]
    assert out == [(4, long)]


def test_chunker_ids_wrap_without_zero():
    ch = Chunker()
    ch._last_id = 0xFFFF
    assert {sid for _, sid, _ in ch.fields("x" * 60)} == {1}
