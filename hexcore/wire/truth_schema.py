"""The plant's truth log: ``truth.csv`` columns and ``events.jsonl`` keys (one home).

The plant writes them (``sitl_plant/link/truthlog.py``, ``hexftc plant --truth-log DIR``, the
harness); the readers (``mission/logs.py``) find every column by the names below, so a
reader keeps working when columns are added at the end. Ground truth is for scoring only and
never goes on a MAVLink link.

``truth.csv``, one row per :data:`RATE_HZ` tick, a header line of :func:`columns` (``n``
motors), in this order:

============================ ========== ====================================================
columns                      unit       what
============================ ========== ====================================================
``t_s``                      s          simulation time
``pos_{n,e,d}_m``            m          position, local NED from home
``vel_{n,e,d}_m_s``          m/s        velocity, NED
``q_{w,x,y,z}``              1          attitude quaternion body (FRD) → NED
``roll/pitch/yaw_deg``       deg        ZYX Euler angles of the quaternion
``{p,q,r}_rad_s``            rad/s      body rates (FRD)
``omega{i}_rpm``             rpm        rotor speed, motor i = 1..n
``cmd{i}``                   1          normalised command (hexcore.wire.motor_command)
``override``                 0/1        the companion's override drove the motors
``wind_{n,e,d}_m_s``         m/s        mean wind, NED
``fault_<unit>``             code       sensor fault per unit (hexcore.sensorfaults)
``gps_offset_{n,e}_m``       m          GPS glitch offset
``torque{i}_Nm``             N m        motor torque τ_m, motor i
``shaft_power_W``            W          Σ τ_m ω
``shaft_energy_J``           J          ∫ Σ τ_m ω dt
============================ ========== ====================================================

``events.jsonl``: one JSON object a line, ``{"t_s": …, "kind": …, <data>}``; a data key that
would overwrite ``kind`` is written as ``type``, one that would overwrite ``t_s`` as
``data_t_s``.

:data:`VERSION` counts incompatible changes of this layout (renamed or removed columns);
adding columns at the end does not change it. It is not written into the file.
"""

from __future__ import annotations

from hexcore.sensorfaults import TRUTH_COLUMNS as SENSOR_FAULT_COLUMNS

__all__ = [
    "VERSION", "TRUTH_FILE", "EVENTS_FILE", "RATE_HZ", "TIME", "POS", "VEL", "QUAT", "EULER_DEG",
    "BODY_RATES", "OVERRIDE", "WIND", "SENSOR_FAULT_COLUMNS", "SHAFT", "EVENT_TIME",
    "EVENT_KIND", "EVENT_KIND_RENAMED", "EVENT_TIME_RENAMED", "omega_column", "cmd_column",
    "torque_column", "columns", "unit",
]

VERSION = 1
TRUTH_FILE = "truth.csv"
EVENTS_FILE = "events.jsonl"
RATE_HZ = 100.0

TIME = "t_s"
POS = ("pos_n_m", "pos_e_m", "pos_d_m")
VEL = ("vel_n_m_s", "vel_e_m_s", "vel_d_m_s")
QUAT = ("q_w", "q_x", "q_y", "q_z")
EULER_DEG = ("roll_deg", "pitch_deg", "yaw_deg")
BODY_RATES = ("p_rad_s", "q_rad_s", "r_rad_s")
OVERRIDE = "override"
WIND = ("wind_n_m_s", "wind_e_m_s", "wind_d_m_s")
SHAFT = ("shaft_power_W", "shaft_energy_J")

EVENT_TIME = "t_s"
EVENT_KIND = "kind"
#: Where a data key named like EVENT_KIND / EVENT_TIME goes in an events.jsonl line.
EVENT_KIND_RENAMED = "type"
EVENT_TIME_RENAMED = "data_t_s"


def omega_column(i: int) -> str:
    """Rotor speed of motor ``i`` (1-based)."""
    return f"omega{i}_rpm"


def cmd_column(i: int) -> str:
    """Normalised command of motor ``i`` (1-based)."""
    return f"cmd{i}"


def torque_column(i: int) -> str:
    """Motor torque of motor ``i`` (1-based)."""
    return f"torque{i}_Nm"


def columns(n_motors: int) -> list[str]:
    """The header of a truth.csv for ``n_motors`` motors, in file order."""
    n = int(n_motors)
    cols = [TIME, *POS, *VEL, *QUAT, *EULER_DEG, *BODY_RATES]
    cols += [omega_column(i + 1) for i in range(n)]
    cols += [cmd_column(i + 1) for i in range(n)]
    cols += [OVERRIDE, *WIND]
    cols += list(SENSOR_FAULT_COLUMNS)  # sensor fault codes per unit, GPS glitch offset
    cols += [torque_column(i + 1) for i in range(n)]
    cols += list(SHAFT)
    return cols


_UNITS = {TIME: "s", **dict.fromkeys(POS, "m"), **dict.fromkeys(VEL, "m/s"),
          **dict.fromkeys(QUAT, "1"), **dict.fromkeys(EULER_DEG, "deg"),
          **dict.fromkeys(BODY_RATES, "rad/s"), OVERRIDE: "0/1", **dict.fromkeys(WIND, "m/s"),
          SHAFT[0]: "W", SHAFT[1]: "J"}


def unit(column: str) -> str:
    """The unit of a truth.csv column (``1``: dimensionless, ``code``: a fault code)."""
    if column in _UNITS:
        return _UNITS[column]
    if column.startswith("omega") and column.endswith("_rpm"):
        return "rpm"
    if column.startswith("cmd"):
        return "1"
    if column.startswith("torque") and column.endswith("_Nm"):
        return "N m"
    if column in SENSOR_FAULT_COLUMNS:  # a code per unit, then the GPS glitch offset (m)
        return "m" if column.endswith("_m") else "code"
    raise KeyError(f"{column!r} is not a truth.csv column")
