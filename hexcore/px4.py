"""PX4 conventions both ends of the link share: custom-mode encoding and who is who.

PX4 puts its flight mode in HEARTBEAT.custom_mode as ``main << 16 | sub << 24``
(px4_custom_mode.h); MAVSDK and QGroundControl decode it that way. The plant's autopilot
flies these modes, its MAVLink surface encodes them, and the companion decodes them to know
what the vehicle is doing, so the numbers live here once.
"""

from __future__ import annotations

__all__ = [
    "PX4_MAIN",
    "PX4_AUTO_SUB",
    "PX4_POSCTL_SUB",
    "MODE",
    "MODE_NAMES",
    "px4_custom_mode",
    "px4_mode_from_custom",
    "PLANT_SYSID",
    "PLANT_COMPID",
    "COMPANION_SYSID",
    "COMPANION_COMPID",
]

#: PX4 main modes (px4_custom_mode.h).
PX4_MAIN = {
    "MANUAL": 1,
    "ALTCTL": 2,
    "POSCTL": 3,
    "AUTO": 4,
    "ACRO": 5,
    "OFFBOARD": 6,
    "STABILIZED": 7,
}
#: PX4 AUTO sub modes.
PX4_AUTO_SUB = {
    "READY": 1,
    "TAKEOFF": 2,
    "LOITER": 3,
    "MISSION": 4,
    "RTL": 5,
    "LAND": 6,
    "FOLLOW_TARGET": 8,
    "PRECLAND": 9,
}
#: PX4 POSCTL sub modes.
PX4_POSCTL_SUB = {"POSCTL": 0, "ORBIT": 1}


class MODE:
    """The PX4 modes hexftc's autopilot knows, as (main, sub)."""

    MANUAL = (PX4_MAIN["MANUAL"], 0)
    ALTCTL = (PX4_MAIN["ALTCTL"], 0)
    POSCTL = (PX4_MAIN["POSCTL"], PX4_POSCTL_SUB["POSCTL"])
    ORBIT = (PX4_MAIN["POSCTL"], PX4_POSCTL_SUB["ORBIT"])
    AUTO_READY = (PX4_MAIN["AUTO"], PX4_AUTO_SUB["READY"])
    AUTO_TAKEOFF = (PX4_MAIN["AUTO"], PX4_AUTO_SUB["TAKEOFF"])
    AUTO_LOITER = (PX4_MAIN["AUTO"], PX4_AUTO_SUB["LOITER"])
    AUTO_MISSION = (PX4_MAIN["AUTO"], PX4_AUTO_SUB["MISSION"])
    AUTO_RTL = (PX4_MAIN["AUTO"], PX4_AUTO_SUB["RTL"])
    AUTO_LAND = (PX4_MAIN["AUTO"], PX4_AUTO_SUB["LAND"])
    AUTO_FOLLOW_TARGET = (PX4_MAIN["AUTO"], PX4_AUTO_SUB["FOLLOW_TARGET"])
    ACRO = (PX4_MAIN["ACRO"], 0)
    OFFBOARD = (PX4_MAIN["OFFBOARD"], 0)
    STABILIZED = (PX4_MAIN["STABILIZED"], 0)


#: (main, sub) -> the name used in logs and status texts ("AUTO_LAND").
MODE_NAMES = {v: k for k, v in vars(MODE).items() if not k.startswith("_")}


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """HEARTBEAT.custom_mode for a PX4 (main, sub) mode: ``main << 16 | sub << 24``."""
    return ((int(main_mode) & 0xFF) << 16) | ((int(sub_mode) & 0xFF) << 24)


def px4_mode_from_custom(custom_mode: int) -> tuple[int, int]:
    """Inverse of :func:`px4_custom_mode`: (main, sub)."""
    return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF


#: The plant: system 1, component MAV_COMP_ID_AUTOPILOT1.
PLANT_SYSID = 1
PLANT_COMPID = 1
#: The companion computer: system 1, component MAV_COMP_ID_ONBOARD_COMPUTER.
COMPANION_SYSID = 1
COMPANION_COMPID = 191
