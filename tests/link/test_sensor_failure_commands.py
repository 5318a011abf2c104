"""MAV_CMD_INJECT_FAILURE for sensors (issue 18), as PX4 SITL answers it.

Every simulated unit/type is ACCEPTED and takes effect; SYS_FAILURE_EN = 0 gives DENIED;
combinations not simulated are UNSUPPORTED; NaN/inf in the used parameters and bad
instances are DENIED — every command answered exactly once, with a reason.
"""

from __future__ import annotations

import math

import pytest

from sitl_plant.link.mav import mavlink as M
from tests.link.rig import Rig, texts

CMD = M.MAV_CMD_INJECT_FAILURE
U = {"gps": M.FAILURE_UNIT_SENSOR_GPS, "baro": M.FAILURE_UNIT_SENSOR_BARO,
     "mag": M.FAILURE_UNIT_SENSOR_MAG, "accel": M.FAILURE_UNIT_SENSOR_ACCEL,
     "gyro": M.FAILURE_UNIT_SENSOR_GYRO}
T = {"ok": M.FAILURE_TYPE_OK, "off": M.FAILURE_TYPE_OFF, "stuck": M.FAILURE_TYPE_STUCK,
     "garbage": M.FAILURE_TYPE_GARBAGE, "wrong": M.FAILURE_TYPE_WRONG, "slow": M.FAILURE_TYPE_SLOW,
     "delayed": M.FAILURE_TYPE_DELAYED, "intermittent": M.FAILURE_TYPE_INTERMITTENT}

#: (unit, MAVLink type) -> the plant's kind
SIMULATED = {("gps", "off"): "off", ("gps", "stuck"): "stuck", ("gps", "wrong"): "glitch",
             ("baro", "off"): "off", ("baro", "stuck"): "stuck", ("mag", "off"): "off",
             ("mag", "stuck"): "stuck", ("accel", "stuck"): "stuck",
             ("accel", "garbage"): "noise", ("gyro", "stuck"): "stuck",
             ("gyro", "garbage"): "noise"}


@pytest.fixture
def rig():
    r = Rig()
    r.vehicle.params.set("SYS_FAILURE_EN", 1)
    yield r
    r.close()


def _acks(msgs):
    return [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == CMD]


@pytest.mark.parametrize("unit,ftype", sorted(SIMULATED))
def test_each_simulated_unit_and_type_is_accepted_and_repaired(rig, unit, ftype):
    ack, msgs = rig.command(rig.api, CMD, U[unit], T[ftype], 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED and len(_acks(msgs)) == 1
    assert rig.vehicle.sensor_faults == {unit: SIMULATED[unit, ftype]}
    assert f"Failure injected: {unit} {SIMULATED[unit, ftype]}" in texts(msgs)
    ack, msgs = rig.command(rig.api, CMD, U[unit], T["ok"], 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED and rig.vehicle.sensor_faults == {}
    ev = [(e.data["unit"], e.data["kind"], e.data["source"]) for e in rig.vehicle.events
          if e.kind == "sensor_fault"]
    assert ev == [(unit, SIMULATED[unit, ftype], "command"), (unit, "ok", "command")]


@pytest.mark.parametrize("unit", sorted(U))
@pytest.mark.parametrize("ftype", sorted(T))
def test_unsimulated_combinations_are_unsupported(rig, unit, ftype):
    if (unit, ftype) in SIMULATED or ftype == "ok":
        return
    ack, msgs = rig.command(rig.api, CMD, U[unit], T[ftype], 0)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED and len(_acks(msgs)) == 1
    assert any("not simulated" in t for t in texts(msgs))
    assert rig.vehicle.sensor_faults == {}


def test_other_units_are_unsupported(rig):
    for unit in (M.FAILURE_UNIT_SENSOR_OPTICAL_FLOW, M.FAILURE_UNIT_SENSOR_AIRSPEED,
                 M.FAILURE_UNIT_SYSTEM_BATTERY, 77):
        ack, msgs = rig.command(rig.api, CMD, unit, T["off"], 0)
        assert ack.result == M.MAV_RESULT_UNSUPPORTED, unit
        assert any("not simulated" in t for t in texts(msgs))


def test_denied_while_sys_failure_en_is_0(rig):
    rig.vehicle.params.set("SYS_FAILURE_EN", 0)
    for unit in U.values():
        ack, msgs = rig.command(rig.api, CMD, unit, T["off"], 0)
        assert ack.result == M.MAV_RESULT_DENIED
        assert any("SYS_FAILURE_EN" in t for t in texts(msgs))
    assert rig.vehicle.sensor_faults == {}


@pytest.mark.parametrize("params,why", [
    ((math.nan, T["off"], 0), "failure unit"),
    ((U["gps"], math.nan, 0), "failure type"),
    ((math.inf, T["off"], 0), "infinite"),
    ((U["gps"], -math.inf, 0), "infinite"),
    ((U["gps"], T["off"], math.inf), "infinite"),
    ((U["gps"], T["off"], 2), "one gps"),
    ((U["gps"], 1.5, 0), "integer"),
    ((U["gps"], T["off"], 0, math.inf), "infinite"),  # an unused param is still checked
])
def test_bad_params_are_denied_with_an_answer(rig, params, why):
    ack, msgs = rig.command(rig.api, CMD, *params)
    assert ack is not None and ack.result == M.MAV_RESULT_DENIED and len(_acks(msgs)) == 1
    assert any(why in t for t in texts(msgs)), texts(msgs)
    assert rig.vehicle.sensor_faults == {}


def test_nan_instance_is_unset_meaning_all(rig):
    ack, _ = rig.command(rig.api, CMD, U["baro"], T["stuck"], math.nan)
    assert ack.result == M.MAV_RESULT_ACCEPTED and rig.vehicle.sensor_faults == {"baro": "stuck"}


def test_gps_off_is_effective_on_the_ground_links(rig):
    rig.run_s(1.5)
    rig.api.drain()
    ack, _ = rig.command(rig.api, CMD, U["gps"], T["off"], 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    rig.vehicle.params.set("SYS_FAILURE_EN", 0)  # as MAVSDK's example: injection stays
    rig.run_s(1.5)
    msgs = rig.api.drain()
    gps = [m for m in msgs if m.get_type() == "GPS_RAW_INT"]
    st = [m for m in msgs if m.get_type() == "SYS_STATUS"]
    assert gps and gps[-1].fix_type == M.GPS_FIX_TYPE_NO_FIX
    assert st and not st[-1].onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    ack, _ = rig.command(rig.api, CMD, U["gps"], T["ok"], 0)
    assert ack.result == M.MAV_RESULT_DENIED  # SYS_FAILURE_EN is 0 now
    rig.vehicle.params.set("SYS_FAILURE_EN", 1)
    ack, _ = rig.command(rig.api, CMD, U["gps"], T["ok"], 0)
    rig.run_s(0.5)
    gps = [m for m in rig.api.drain() if m.get_type() == "GPS_RAW_INT"]
    assert gps and gps[-1].fix_type == 3


def test_motor_injection_still_answers_as_before(rig):
    ack, msgs = rig.command(rig.api, CMD, M.FAILURE_UNIT_SYSTEM_MOTOR, T["slow"], 2)
    assert ack.result == M.MAV_RESULT_ACCEPTED and rig.vehicle.failed_motors == (2,)
    assert "Failure injected: motor 2 partial" in texts(msgs)
    ack, msgs = rig.command(rig.api, CMD, M.FAILURE_UNIT_SYSTEM_MOTOR, T["ok"], 2)
    assert "Failure injected: motor 2 repaired" in texts(msgs)
