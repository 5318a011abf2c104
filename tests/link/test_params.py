"""The parameter protocol over the plant's real ParamStore, message by message."""

from __future__ import annotations

import struct

import pytest

from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.params import INT32, REAL32, ParamProtocol, decode_value, encode_value
from sitl_plant.params import ParamStore


class Rec:
    def __init__(self):
        self.sent = []  # (link, msg)
        self.bcast = []
        self.texts = []

    def send(self, link, msg):
        self.sent.append((link, msg))

    def broadcast(self, msg):
        self.bcast.append(msg)

    def statustext(self, sev, text, link):
        self.texts.append(text)


@pytest.fixture
def proto():
    r = Rec()
    store = ParamStore()
    return ParamProtocol(store, r.send, r.broadcast, r.statustext, burst=7), store, r


def req_list():
    m = M.MAVLink_param_request_list_message(1, 1)
    m._header = M.MAVLink_header(21, srcSystem=245, srcComponent=190)
    return m


def with_src(m, sysid=245, compid=190):
    m._header = M.MAVLink_header(m.id, srcSystem=sysid, srcComponent=compid)
    return m


def test_bytewise_encoding_matches_struct_reinterpretation():
    assert encode_value(1, INT32) == struct.unpack("<f", struct.pack("<i", 1))[0]
    assert decode_value(encode_value(-7, INT32), INT32) == -7
    assert encode_value(2.5, REAL32) == 2.5


def test_list_sends_every_parameter_once_in_index_order_over_several_ticks(proto):
    p, store, r = proto
    p.handle(req_list(), "api")
    ticks = 0
    while p._pending:
        p.poll()
        ticks += 1
    n = len(store)
    assert ticks == -(-n // 7)  # ceil(n / burst)
    vals = [m for _, m in r.sent]
    assert [m.param_index for m in vals] == list(range(n))
    assert all(m.param_count == n for m in vals)
    names = [m.param_id for m in vals]
    assert names == store.names()
    for m in vals:
        want_t = INT32 if store.type_of(m.param_id) == "INT32" else REAL32
        assert m.param_type == want_t
        assert decode_value(m.param_value, want_t) == pytest.approx(store.get(m.param_id))


def test_read_by_name_and_by_index(proto):
    p, store, r = proto
    p.handle(with_src(M.MAVLink_param_request_read_message(1, 1, b"MIS_TAKEOFF_ALT", -1)), "gcs")
    p.handle(with_src(M.MAVLink_param_request_read_message(1, 1, b"", 3)), "gcs")
    (_, a), (_, b) = r.sent
    assert a.param_id == "MIS_TAKEOFF_ALT" and a.param_value == pytest.approx(2.5)
    assert a.param_index == store.index("MIS_TAKEOFF_ALT")
    assert b.param_index == 3 and b.param_id == store.names()[3]


def test_read_unknown_gets_param_error(proto):
    p, _, r = proto
    p.handle(with_src(M.MAVLink_param_request_read_message(1, 1, b"NOPE", -1)), "gcs")
    (_, m), = r.sent
    assert m.get_type() == "PARAM_ERROR" and m.error == M.MAV_PARAM_ERROR_DOES_NOT_EXIST


def test_set_float_is_stored_and_broadcast(proto):
    p, store, r = proto
    p.handle(with_src(M.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 10.0, REAL32)), "api")
    assert store.get("MIS_TAKEOFF_ALT") == 10.0
    (m,) = r.bcast
    assert m.param_id == "MIS_TAKEOFF_ALT" and m.param_value == 10.0 and m.param_type == REAL32


def test_set_int_bytewise(proto):
    p, store, r = proto
    p.handle(with_src(M.MAVLink_param_set_message(1, 1, b"SYS_FAILURE_EN",
                                                  encode_value(1, INT32), INT32)), "api")
    assert store.get("SYS_FAILURE_EN") == 1
    assert decode_value(r.bcast[0].param_value, INT32) == 1


def test_set_with_wrong_type_refused_and_current_value_echoed(proto):
    p, store, r = proto
    p.handle(with_src(M.MAVLink_param_set_message(1, 1, b"SYS_FAILURE_EN", 1.0, REAL32)), "api")
    assert store.get("SYS_FAILURE_EN") == 0
    kinds = [m.get_type() for _, m in r.sent]
    assert kinds == ["PARAM_ERROR", "PARAM_VALUE"]
    assert decode_value(r.sent[1][1].param_value, INT32) == 0
    assert r.texts and "INT32" in r.texts[0]
    assert p.counters["rejected_set"] == 1 and not r.bcast


@pytest.mark.parametrize("value", [5000.0, -1.0, float("nan"), float("inf")])
def test_set_out_of_range_or_non_finite_refused(proto, value):
    p, store, r = proto
    p.handle(with_src(M.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", value, REAL32)), "api")
    assert store.get("MIS_TAKEOFF_ALT") == 2.5
    assert r.sent[0][1].get_type() == "PARAM_ERROR"
    assert r.sent[1][1].param_value == pytest.approx(2.5)
    assert not r.bcast and r.texts


def test_set_unknown_name(proto):
    p, _, r = proto
    p.handle(with_src(M.MAVLink_param_set_message(1, 1, b"NOT_A_PARAM", 1.0, REAL32)), "api")
    assert r.sent[0][1].get_type() == "PARAM_ERROR" and p.counters["unknown_set"] == 1
