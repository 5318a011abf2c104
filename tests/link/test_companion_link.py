"""The companion link at byte level: sensor datagrams out, guarded overrides in.

Unsigned, badly signed, replayed and old frames, wrong ids, wrong link, NaN setpoints,
unknown message ids, bad CRCs, truncated frames and a 10x flood: the plant keeps flying
and counts exactly what it dropped.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.mavframe import sign_frame, split_frames
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec
from tests.link.rig import KEY, Rig, texts


def hover_cmd(v):
    af = v.airframe
    from hexcore.effectiveness import hover_rpm

    c = (hover_rpm(af) - af.motor.omega_min_rpm) / (af.motor.omega_max_rpm - af.motor.omega_min_rpm)
    return [c] * af.n_rotors + [0.0] * (8 - af.n_rotors)


def override(t_us, controls, target=(1, 1), group=0):
    return M.MAVLink_set_actuator_control_target_message(int(t_us), group, target[0], target[1],
                                                         list(controls))


def heartbeat():
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID,
                                       0, 0, M.MAV_STATE_ACTIVE, 3)


def fly_to(rig, alt=5.0, seconds=8.0):
    rig.command(rig.api, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.command(rig.api, M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, rig.vehicle.home.alt_m + alt)
    rig.run_s(seconds)


def connect_companion(rig):
    rig.comp.send(heartbeat())
    rig.pump()
    assert rig.server.companion.peer == rig.comp.addr


def engage(rig):
    ack, msgs = rig.command(rig.comp, M.MAV_CMD_NAV_GUIDED_ENABLE, 1)
    return ack


def fly_engaged(rig):
    """Hover at 5 m with the companion connected and the override engaged; the hover command."""
    fly_to(rig)
    connect_companion(rig)
    assert engage(rig).result == M.MAV_RESULT_ACCEPTED
    return hover_cmd(rig.vehicle)


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_nothing_goes_to_the_companion_before_it_has_authenticated(rig):
    rig.tick(5)
    assert rig.comp.drain() == []
    assert rig.counters("companion")["tx_frames"] == 0


def test_one_signed_datagram_per_tick_with_the_contract_messages(rig):
    connect_companion(rig)
    rig.comp.drain()
    datagrams = []
    for _ in range(3):
        rig.tick()
        while True:
            try:
                data, _ = rig.comp.sock.recvfrom(65535)
            except BlockingIOError:
                break
            datagrams.append(data)
    assert len(datagrams) == 3
    dec = new_codec(250, 0)
    for i, d in enumerate(datagrams):
        frames = split_frames(d)
        assert all(f.signed for f in frames)
        msgs = [dec.decode(bytearray(f.buf)) for f in frames]
        types = [m.get_type() for m in msgs]
        assert types.count("HIGHRES_IMU") == 4
        assert "ACTUATOR_OUTPUT_STATUS" in types and "POSITION_TARGET_LOCAL_NED" in types
        imu = [m for m in msgs if m.get_type() == "HIGHRES_IMU"]
        # the tick's last IMU sample carries the tick's time (the frame time)
        assert [m.time_usec for m in imu] == [rig.vehicle.time_us - (2 - i) * 4000 - 3000 + k
                                              * 1000 for k in range(4)]
        for m in imu:
            assert m.fields_updated & 0x3F == 0x3F
            assert m.zacc == pytest.approx(-9.81, abs=0.5)  # on the ground: specific force up
    assert not {"LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE"} & set(
        m.get_type() for d in datagrams for m in
        (dec.decode(bytearray(f.buf)) for f in split_frames(d)))


def test_mag_baro_and_gps_reach_the_companion_with_their_flags(rig):
    connect_companion(rig)
    rig.comp.drain()
    rig.run_s(1.0)
    msgs = rig.comp.drain()
    imu = rig.comp.of_type("HIGHRES_IMU", msgs)
    mag = [m for m in imu if m.fields_updated & 0x1C0]
    baro = [m for m in imu if m.fields_updated & 0xA00]
    assert 95 <= len(mag) <= 101 and 48 <= len(baro) <= 51  # 100 Hz and 50 Hz
    assert all(0.2 < math.hypot(m.xmag, m.ymag, m.zmag) < 0.8 for m in mag)  # gauss
    assert all(m.pressure_alt == pytest.approx(rig.vehicle.home.alt_m, abs=2.0) for m in baro)
    gps = rig.comp.of_type("HIL_GPS", msgs)
    assert 8 <= len(gps) <= 11
    assert all(g.time_usec < rig.vehicle.time_us for g in gps)  # time of validity
    assert gps[-1].fix_type == 3
    assert gps[-1].lat == pytest.approx(rig.vehicle.home.lat_deg * 1e7, abs=50)


def test_override_moves_motors_only_when_engaged_signed_and_valid(rig):
    fly_to(rig)
    connect_companion(rig)
    v = rig.vehicle
    c = hover_cmd(v)
    # not engaged: a valid frame is accepted as an answer but moves nothing
    rig.comp.send(override(v.time_us, c))
    rig.pump()
    rig.tick()
    assert rig.counters("companion")["override_not_engaged"] == 1
    assert rig.vehicle.truth.override is False
    # engagement from the API link is refused
    ack, msgs = rig.command(rig.api, M.MAV_CMD_NAV_GUIDED_ENABLE, 1)
    assert ack is not None and ack.result == M.MAV_RESULT_DENIED and not v.override_engaged
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert any("only from the companion" in t for t in texts), texts  # and says why
    assert rig.vehicle.truth.override is False
    # from the companion it is accepted
    assert engage(rig).result == M.MAV_RESULT_ACCEPTED and v.override_engaged
    for _ in range(25):
        rig.comp.send(override(v.time_us, c))
        rig.pump(0.005, 1)
        rig.tick()
    assert v.truth.override is True
    assert rig.counters("companion")["override_accepted"] == 25
    assert np.allclose(v.truth.motor_command, c[:6])


def test_rejected_override_frames_are_counted_by_reason(rig):
    c = fly_engaged(rig)
    v = rig.vehicle
    comp = rig.comp
    cnt = rig.counters("companion")

    # unsigned
    raw = override(v.time_us, c).pack(new_codec(1, 191))
    comp.send_raw(raw)
    # signed with the wrong key
    comp.send_raw(sign_frame(override(v.time_us, c).pack(new_codec(1, 191)), b"\x01" * 32, 0,
                             comp.sign_ts + 10))
    # wrong source component (signed correctly)
    other = new_codec(1, 42)
    comp.sign_ts += 1
    comp.send_raw(sign_frame(override(v.time_us, c).pack(other), KEY, 0, comp.sign_ts))
    # wrong target system / component
    comp.send(override(v.time_us, c, target=(9, 1)))
    comp.send(override(v.time_us, c, target=(1, 42)))
    # wrong group
    comp.send(override(v.time_us, c, group=1))
    # NaN, inf and out-of-range values
    comp.send(override(v.time_us, [math.nan] + c[1:]))
    comp.send(override(v.time_us, [math.inf] + c[1:]))
    comp.send(override(v.time_us, [1.5] + c[1:]))
    comp.send(override(v.time_us, [-0.5] + c[1:]))
    rig.pump()
    assert cnt["unsigned"] == 1
    assert cnt["bad_signature"] == 1
    assert cnt["wrong_source"] == 1
    assert cnt["wrong_target"] == 2
    assert cnt["wrong_group"] == 1
    assert cnt["bad_values"] == 4
    assert cnt["override_accepted"] == 0
    # MOTOR_STOP (-1) is a valid value
    comp.send(override(v.time_us, [-1.0] + c[1:]))
    rig.pump()
    assert cnt["override_accepted"] == 1


def test_replayed_and_old_frames_rejected_and_forged_future_does_not_lock_out(rig):
    c = fly_engaged(rig)
    v = rig.vehicle
    comp = rig.comp
    cnt = rig.counters("companion")
    captured = comp.send(override(v.time_us, c))
    rig.pump()
    assert cnt["override_accepted"] == 1
    comp.send_raw(captured)  # replay of a genuine frame
    rig.pump()
    assert cnt["replayed"] == 1 and cnt["override_accepted"] == 1
    # a forged frame from the far future, signed with a wrong key
    forged = sign_frame(override(v.time_us, c).pack(new_codec(1, 191)), b"\x77" * 32, 0,
                        comp.sign_ts + 10**10)
    comp.send_raw(forged)
    rig.pump()
    assert cnt["bad_signature"] == 1
    comp.send(override(v.time_us, c))  # the genuine sender carries on
    rig.pump()
    assert cnt["override_accepted"] == 2
    # a new stream (other link id) with a timestamp more than a minute old
    old = sign_frame(override(v.time_us, c).pack(new_codec(1, 191)), KEY, 5,
                     comp.sign_ts - 61 * 100_000)
    comp.send_raw(old)
    rig.pump()
    assert cnt["old_timestamp"] == 1 and cnt["override_accepted"] == 2


def test_override_from_another_link_is_dropped(rig):
    c = fly_engaged(rig)
    rig.api.send(override(rig.vehicle.time_us, c))
    rig.pump()
    assert rig.counters("api")["override_wrong_link"] == 1


def test_override_loss_reverts_to_the_autopilot_and_says_so(rig):
    c = fly_engaged(rig)
    v = rig.vehicle
    for _ in range(10):
        rig.comp.send(override(v.time_us, c))
        rig.pump(0.005, 1)
        rig.tick()
    assert v.truth.override
    rig.gcs.drain()
    rig.run_s(0.3)  # no frames for 0.3 s > COM_OVR_LOSS_T = 0.1 s
    assert not v.override_engaged and not v.truth.override
    assert any(e.kind == "override_timeout" for e in v.events)
    assert any("timed out" in t for t in texts(rig.gcs.drain()))
    assert any("override_timeout" in line for line in rig.logs)
    rig.run_s(2.0)
    assert -v.truth.pos_N_m[2] == pytest.approx(5.0, abs=0.6) and not v.crashed


def test_malformed_traffic_is_dropped_and_counted_while_flying(rig):
    fly_to(rig)
    connect_companion(rig)
    cnt = rig.counters("companion")
    comp = rig.comp
    good = comp.frame(heartbeat())
    # unknown message id, valid structure (CRC cannot be checked without CRC_EXTRA)
    unknown = bytes([0xFD, 4, 0, 0, 1, 1, 191, 0x99, 0x99, 0x09, 1, 2, 3, 4, 0, 0])
    # The signature bytes are arbitrary and may hold a start marker, which the parser
    # rightly treats as a possible frame (and counts): pick a corrupted frame without one,
    # so the counts below are exact. tests/link/test_wire.py covers the false starts.
    # The signing timestamp's higher bytes stay put for a while (byte 1 for 0.66 s, byte 2
    # for 168 s, byte 3 for 12 h): when one of them is a marker every try has it, so a
    # failed try also moves the timestamp on (forward only, as signing requires).
    for i in range(100):
        bad_crc = bytearray(comp.frame(heartbeat()))
        bad_crc[-14] ^= 0xFF  # a CRC byte (before the 13-byte signature)
        if not {0xFD, 0xFE} & set(bad_crc[1:]):
            break
        comp.sign_ts += 1 << (8 * (1 + i % 3))
    else:
        pytest.fail("no corrupted frame without a start marker in 100 tries")
    truncated = comp.frame(heartbeat())[:-20]
    comp.send_raw(unknown + bytes(bad_crc) + good + truncated)
    comp.send_raw(b"\x00" * 50)
    rig.pump()
    assert cnt["unknown_id"] == 1
    assert cnt["bad_crc"] == 1
    assert cnt["truncated"] >= 1
    assert cnt["garbage"] >= 1
    assert cnt["heartbeats"] == 2  # connect_companion's and the good one
    rig.run_s(1.0)
    assert -rig.vehicle.truth.pos_N_m[2] == pytest.approx(5.0, abs=0.3)
    rej = rig.server.rejections()["companion"]
    assert rej["unknown_id"] == 1 and rej["bad_crc"] == 1


def test_flood_of_ten_times_nominal_traffic(rig):
    """10 overrides per tick (2500/s) plus junk: the vehicle flies, every drop is counted."""
    c = fly_engaged(rig)
    v = rig.vehicle
    cnt = rig.counters("companion")
    n_ticks = 250
    for _ in range(n_ticks):
        frames = [rig.comp.frame(override(v.time_us, c)) for _ in range(8)]
        frames.append(override(v.time_us, c).pack(new_codec(1, 191)))  # unsigned
        frames.append(rig.comp.frame(override(v.time_us, [math.nan] * 8)))
        rig.comp.send_raw(b"".join(frames))
        rig.server.service(0.002)
        rig.tick()
    rig.pump()
    assert cnt["override_accepted"] == 8 * n_ticks
    assert cnt["unsigned"] == n_ticks
    assert cnt["bad_values"] == n_ticks
    assert v.override_engaged and not v.crashed
    assert -v.truth.pos_N_m[2] == pytest.approx(5.0, abs=0.5)


def test_api_flood_of_junk_does_not_stop_the_vehicle(rig):
    fly_to(rig)
    cnt = rig.counters("api")
    for _ in range(100):
        rig.api.send(*[M.MAVLink_command_long_message(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)
                       for _ in range(10)])
        rig.server.service(0.0)
        rig.tick()
    rig.pump()
    assert rig.server.counters["cmd_31000_MAV_RESULT_UNSUPPORTED"] == 1000
    assert cnt["rx_frames"] >= 1000
    assert -rig.vehicle.truth.pos_N_m[2] == pytest.approx(5.0, abs=0.3)


def test_companion_status_is_forwarded_to_gcs_and_api_and_logged(rig):
    connect_companion(rig)
    rig.api.drain()
    rig.gcs.drain()
    rig.comp.send(M.MAVLink_named_value_int_message(0, b"FTC_FAILED", 1),
                  M.MAVLink_statustext_message(M.MAV_SEVERITY_CRITICAL, b"motor 1 failed", 0, 0))
    rig.pump()
    rig.tick()
    for client in (rig.api, rig.gcs):
        msgs = client.drain()
        nv = client.of_type("NAMED_VALUE_INT", msgs)
        assert nv and nv[0].name == "FTC_FAILED" and nv[0].value == 1
        assert nv[0].get_srcComponent() == 191  # forwarded, not re-originated
        st = [m for m in client.of_type("STATUSTEXT", msgs) if m.get_srcComponent() == 191]
        assert st and "motor 1 failed" in st[0].text
        assert not any(getattr(m, "_signed", False) for m in msgs)
    kinds = [e for e in rig.vehicle.events if e.kind == "companion_status"]
    assert len(kinds) == 2


def test_no_signing_accepts_unsigned_companion_frames():
    r = Rig(signing=False)
    try:
        assert "UNSIGNED" in r.server.ready_line()
        fly_to(r)
        r.comp.send(heartbeat())
        r.pump()
        assert r.command(r.comp, M.MAV_CMD_NAV_GUIDED_ENABLE, 1)[0].result == 0
        r.comp.send(override(r.vehicle.time_us, hover_cmd(r.vehicle)))
        r.pump()
        assert r.counters("companion")["override_accepted"] == 1
        # and the plant's own companion frames are unsigned then
        r.tick()
        assert not any(f.signed for f in split_frames(r.comp.sock.recv(65535)))
    finally:
        r.close()


def test_rejections_are_reported_on_the_gcs_link_periodically(rig):
    rig.server.cfg.report_period_s = 1.0
    connect_companion(rig)
    rig.comp.send_raw(override(0, [0.5] * 8).pack(new_codec(1, 191)))  # unsigned
    rig.comp.send_raw(b"\x01\x02\x03")
    rig.pump()
    rig.gcs.drain()
    rig.run_s(2.2)
    t = [x for x in texts(rig.gcs.drain()) if "link dropped" in x]
    assert len(t) == 1  # reported once: nothing new was dropped after that
    assert "companion link dropped 2 new, 2 total" in t[0]
    assert "unsigned 1" in t[0] and "garbage 1" in t[0]


def test_tlog_records_both_directions_of_the_signed_link_without_signatures(tmp_path):
    import os

    path = tmp_path / "c.tlog"
    r = Rig(tlog=str(path))
    try:
        connect_companion(r)
        r.tick(3)
        r.comp.send(override(r.vehicle.time_us, hover_cmd(r.vehicle)))
        r.pump()
    finally:
        r.close()
    from sitl_plant.link.tlog import link_tlog_path

    path = link_tlog_path(path, "companion")  # one tlog per link: the companion link's
    data = path.read_bytes()
    assert KEY not in data
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="common")
    seen = []
    while (m := log.recv_match()) is not None:
        assert not m._signed and not (m.get_header().incompat_flags & 1)
        seen.append((m.get_type(), m.get_srcComponent()))
    assert seen.count(("HIGHRES_IMU", 1)) == 12  # 3 ticks x 4 samples, plant -> companion
    assert ("SET_ACTUATOR_CONTROL_TARGET", 191) in seen  # companion -> plant
    assert ("HEARTBEAT", 191) in seen


def test_the_companions_ftc_failed_is_the_autopilots_motor_failure_report(rig):
    """CA_FAILURE_MODE's failure detector is the companion: its FTC_FAILED bitmask reaches
    Vehicle.report_motor_failures; with mode 1 the autopilot's mixer drops the motor."""
    connect_companion(rig)
    v = rig.vehicle
    ctrl = v.autopilot.state.controller
    rig.comp.send(M.MAVLink_named_value_int_message(0, b"FTC_FAILED", 0b100100))  # motors 3, 6
    rig.pump()
    rig.tick()
    reports = [e for e in v.events if e.kind == "motor_failure_report"]
    assert [e.data["motors"] for e in reports] == [[3, 6]]
    assert ctrl.failed == ()  # CA_FAILURE_MODE 0 (PX4's default): reported, not acted on
    v.params.set("CA_FAILURE_MODE", 1)
    rig.tick()
    assert ctrl.failed == (3,)  # the first reported motor, as PX4's mode 1
    rig.comp.send(M.MAVLink_named_value_int_message(0, b"FTC_FAILED", 0))
    rig.pump()
    rig.tick()
    assert ctrl.failed == ()
    assert [e.data["removed"] for e in v.events if e.kind == "allocation"] == [[3], []]


def test_a_companion_heard_again_after_a_silence_is_logged_with_its_length(rig):
    # the stress campaign measures a stalled companion's re-engagement from when it ran
    # again; the kernel's SIGCONT is not that moment on a loaded machine, this event is
    connect_companion(rig)
    rig.run_s(0.04)  # 10 ticks: a silence shorter than 50 ms is not one
    rig.comp.send(heartbeat())
    rig.pump()
    rig.run_s(0.2)
    rig.comp.send(heartbeat())
    rig.pump()
    ev = [e for e in rig.vehicle.events if e.kind == "companion_resumed"]
    assert len(ev) == 1
    assert ev[0].data["silent_s"] == pytest.approx(0.2, abs=0.005)
    assert ev[0].time_us == rig.vehicle.time_us
