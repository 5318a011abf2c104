"""The one home of MAVLink signing for both link ends (hexcore.wire.signing): the clock-
following timestamp rule, one key rule, the rejected-stream warning on both sides, and
signing over a long run (minutes of a simulated clock) across a plant restart."""

from __future__ import annotations

import dataclasses
import secrets

import pytest

from companion import mavwire
from companion.link import CompanionLink
from companion.loop import CompanionConfig, CompanionLoop
from hexcore.errors import ConfigError
from hexcore.mavframe import sign_frame, split_frames
from hexcore.statustext import Assembler
from hexcore.wire import signing as ws
from sitl_plant.link import signing as plant_signing
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec
from tests.link.rig import KEY, Rig, texts

T0 = ws.EPOCH_2015_UNIX_S + 300_000_000.0  # a fixed wall clock (2024-ish)


class FakeClock:
    def __init__(self, t: float = T0):
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_outgoing_timestamps_follow_the_clock_and_strictly_increase():
    clk = FakeClock()
    tc = ws.TimestampClock(clk)
    now = ws.signing_time_now(clk)
    # many frames within one 10 µs unit: last + 1 each
    assert [tc.next() for _ in range(3)] == [now, now + 1, now + 2]
    clk.t += 1.0  # the clock moves on: the timestamp is the clock again, not last + 1
    assert tc.next() == now + 100_000
    clk.t -= 5.0  # a clock stepped back: still strictly increasing
    assert tc.next() == now + 100_001


def test_both_ends_use_the_same_signing_rules():
    # one home: the plant's and the companion's names are the same objects
    assert plant_signing.load_key is ws.load_key is mavwire.load_key
    assert plant_signing.parse_key is ws.parse_key
    assert plant_signing.NEW_STREAM_WINDOW == ws.NEW_STREAM_WINDOW == 60 * 100_000
    assert mavwire.EPOCH_2015_UNIX_S == plant_signing.EPOCH_2015_UNIX_S == 1420070400


@pytest.mark.parametrize("text", [KEY.hex(), "0x" + KEY.hex(), "0X" + KEY.hex().upper() + "\n",
                                  "  " + KEY.hex() + "  \n"])
def test_one_key_rule_on_both_ends(tmp_path, text):
    p = tmp_path / "k.key"
    p.write_text(text)
    assert plant_signing.load_key(p) == KEY == mavwire.load_key(p)


@pytest.mark.parametrize("text", [KEY.hex()[:-2], KEY.hex()[:32] + " " + KEY.hex()[32:],
                                  "zz" + KEY.hex()[2:], "0x"])
def test_bad_keys_fail_the_same_way_on_both_ends(tmp_path, text):
    p = tmp_path / "k.key"
    p.write_text(text)
    with pytest.raises(ConfigError) as a:
        plant_signing.load_key(p)
    with pytest.raises(ConfigError) as b:
        mavwire.load_key(p)
    assert str(a.value) == str(b.value) and str(p) in str(a.value)


def test_rejection_watch_warns_after_a_second_then_every_ten_and_on_recovery():
    w = ws.RejectionWatch("companion")
    assert w.rejected("old_timestamp", 100.0) is None
    assert w.rejected("old_timestamp", 101.0) is None  # exactly 1 s: not yet "more than"
    text = w.rejected("old_timestamp", 101.01)
    assert text is not None and "old_timestamp 3" in text and "companion" in text
    assert w.rejected("old_timestamp", 105.0) is None
    assert w.rejected("bad_signature", 111.02) is not None  # repeated after 10 s
    assert "accepted again" in w.accepted(111.5) and w.warnings == 2
    assert not w.rejecting
    # an accepted frame in between restarts the second
    assert w.rejected("bad_signature", 200.0) is None
    assert w.accepted(200.5) is None
    assert w.rejected("bad_signature", 200.9) is None
    assert w.rejected("bad_signature", 201.5) is None


def test_plant_warns_on_stderr_and_statustext_when_the_companion_is_rejected_for_a_second():
    rig = Rig()
    try:
        warned: list[str] = []
        rig.server.cfg.warn = warned.append
        clk = FakeClock(1000.0)
        rig.server.clock = clk
        comp = rig.comp
        old_ts = comp.sign_ts - 120 * 100_000  # two minutes behind: a new stream, too old
        for i in range(6):
            raw = M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(new_codec(1, 191))
            comp.send_raw(sign_frame(raw, KEY, 0, old_ts + i))
            rig.pump(0.02, 1)
            clk.t += 0.25
        assert rig.counters("companion")["old_timestamp"] == 6
        assert len(warned) == 1 and "old_timestamp" in warned[0]
        assert any("rejected" in t for t in texts(rig.gcs.drain()))
        comp.send(M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))  # a fresh, good stream
        rig.pump(0.02, 1)
        assert len(warned) == 2 and "accepted again" in warned[1]
    finally:
        rig.close()


def test_companion_warns_when_the_plants_frames_are_rejected_for_a_second(hexa, capsys):
    clk = FakeClock(50.0)
    lk = CompanionLink(hexa, CompanionLoop(hexa, CompanionConfig(precompute_plans=False)),
                       "udpout:127.0.0.1:9", KEY, log=lambda _m: None, clock=clk)
    sent = []
    lk._send = lambda msgs: sent.append(msgs)
    try:
        forger = mavwire.make_encoder(1, 1, secrets.token_bytes(32))
        for _ in range(6):
            lk.handle_datagram(M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(forger), None)
            clk.t += 0.25
        err = capsys.readouterr().err
        assert "plant frames rejected" in err and "bad_signature" in err
        assert err.count("rejected") == 1
        st = [m for msgs in sent for m in msgs if m.get_type() == "STATUSTEXT"]
        asm = Assembler()  # one text, in MAVLink 2 chunks sharing an id (it exceeds 50 bytes)
        joined = [t for m in st for t in asm.add(1, m.severity, m.text, m.id, m.chunk_seq)]
        assert len(joined) == 1 and "plant frames rejected" in joined[0][1], joined
    finally:
        lk.close()


def _sign_stream(signer_next, n: int, clk: FakeClock, dt_s: float, verifier) -> int:
    """n frames, one per tick of dt_s of the fake clock, through the verifier; rejections."""
    rejected = 0
    codec = new_codec(1, 191)
    raw = M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(codec)
    for _ in range(n):
        f = split_frames(signer_next(raw))[0]
        if verifier.check(f) is not None:
            rejected += 1
        clk.t += dt_s
    return rejected


def test_signing_over_minutes_of_a_simulated_clock_survives_a_plant_restart():
    """Three minutes at 250 Hz (45,000 companion frames): every frame accepted, timestamps
    within a tick of the clock, and a restarted plant (a fresh verifier) accepts the next
    frame. pymavlink's one-unit-per-frame signing, the companion's old sender, falls
    behind by minutes over the same run and the restarted plant refuses it as old."""
    dt = 0.004
    n = 45_000
    clk = FakeClock()
    plant = ws.SignatureVerifier(KEY, clk)
    signer = mavwire.Signer(KEY, clock=clk)
    assert _sign_stream(signer.sign, n, clk, dt, plant) == 0
    assert abs(signer.clock.last - ws.signing_time_now(clk)) <= dt * 100_000 + 1
    restarted = ws.SignatureVerifier(KEY, clk)
    assert _sign_stream(signer.sign, 5, clk, dt, restarted) == 0
    # the old way: +1 unit (10 µs) per frame from the start time
    clk2 = FakeClock()
    plant2 = ws.SignatureVerifier(KEY, clk2)
    ts = [ws.signing_time_now(clk2)]

    def old_sign(raw):
        ts[0] += 1
        return sign_frame(raw, KEY, 0, ts[0])

    assert _sign_stream(old_sign, n, clk2, dt, plant2) == 0  # the same plant keeps it...
    behind_s = (ws.signing_time_now(clk2) - ts[0]) / 100_000
    assert behind_s > 60
    restarted2 = ws.SignatureVerifier(KEY, clk2)
    assert _sign_stream(old_sign, 5, clk2, dt, restarted2) == 5  # ...a restarted one does not
    assert restarted2.counters["old_timestamp"] == 5


def test_the_companion_links_own_frames_are_clock_signed(hexa):
    clk = FakeClock()
    lk = CompanionLink(hexa, CompanionLoop(hexa, CompanionConfig(precompute_plans=False)),
                       "udpout:127.0.0.1:9", KEY, log=lambda _m: None)
    lk.signer = mavwire.Signer(KEY, clock=clk)
    try:
        for _ in range(1000):
            frame = lk._pack(M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
            clk.t += 0.004
        f = split_frames(frame)[0]
        assert f.signed
        assert abs(f.sign_timestamp - ws.signing_time_now(clk)) <= 400 + 1
    finally:
        lk.close()


def test_a_verdict_records_nothing_and_says_what_check_would():
    """The companion looks at the newest datagram of a backlog first (verdict), then checks
    the older ones in order: the look must not make them replays."""
    clk = FakeClock()
    v = ws.SignatureVerifier(KEY, clk)
    signer = mavwire.Signer(KEY, clock=clk)
    enc = mavwire.make_encoder(1, 1)
    frames = []
    for _ in range(3):
        clk.t += 0.004
        frames.append(split_frames(signer.sign(M.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
                                               .pack(enc)))[0])
    assert v.verdict(frames[2]) is None and v.verdict(frames[2]) is None
    assert sum(v.counters.values()) == 0
    assert [v.check(f) for f in frames] == [None, None, None]  # in order: all accepted
    assert v.verdict(frames[1]) == "replayed" and v.verdict(frames[2]) == "replayed"
    assert v.counters["accepted"] == 3 and v.counters["replayed"] == 0
    f = frames[0]
    forged = dataclasses.replace(f, buf=f.buf[:-1] + bytes([f.buf[-1] ^ 1]))
    assert v.verdict(forged) == "bad_signature"
