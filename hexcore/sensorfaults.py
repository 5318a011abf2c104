"""Sensor faults: the units, the kinds each unit can have, and their codes in the truth log.

The plant injects them (``sitl_plant.sensors``, ``--fail gps@20:off``, MAV_CMD_INJECT_FAILURE)
and writes the active kind per unit into ``truth.csv`` (columns :data:`TRUTH_COLUMNS`);
``mission.logs`` reads them back. Codes are MAVLink's ``FAILURE_TYPE`` numbers where MAVLink
has the kind (OK 0, OFF 1, STUCK 2, GARBAGE 3 = noise, WRONG 4 = GPS glitch); ``nofix`` (the
receiver keeps sending, without a fix) has no MAVLink failure type and is code 8.
"""

from __future__ import annotations

__all__ = ["SENSOR_UNITS", "SENSOR_FAULT_KINDS", "FAULT_CODES", "TRUTH_COLUMNS",
           "truth_column", "kind_from_code"]

#: The sensors a fault can be injected into (one of each on the plant).
SENSOR_UNITS = ("gps", "baro", "mag", "accel", "gyro")

#: What each unit can do besides "ok" (which repairs it):
#: off: no data at all; nofix: GPS messages without a fix; stuck: the last value repeated;
#: glitch: GPS position offset by N metres (optionally growing at a drift rate);
#: noise: extra white noise of a given 1-sigma on every sample.
SENSOR_FAULT_KINDS = {
    "gps": ("off", "nofix", "stuck", "glitch"),
    "baro": ("off", "stuck"),
    "mag": ("off", "stuck"),
    "accel": ("stuck", "noise"),
    "gyro": ("stuck", "noise"),
}

#: Truth-log code of each kind (MAVLink FAILURE_TYPE where it exists).
FAULT_CODES = {"ok": 0, "off": 1, "stuck": 2, "noise": 3, "glitch": 4, "nofix": 8}


def truth_column(unit: str) -> str:
    """The truth.csv column holding ``unit``'s fault code."""
    return f"fault_{unit}"


#: Columns the truth log adds for sensor faults: one code per unit, and the GPS glitch's
#: current offset (metres north and east, 0 without a glitch).
TRUTH_COLUMNS = tuple(truth_column(u) for u in SENSOR_UNITS) + ("gps_offset_n_m",
                                                                 "gps_offset_e_m")


def kind_from_code(code: int) -> str:
    for k, c in FAULT_CODES.items():
        if c == int(code):
            return k
    return f"code {int(code)}"
