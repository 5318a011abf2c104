"""The MAVLink dialect, ids and PX4 mode encoding used by every link.

Import pymavlink's dialect from here (``from sitl_plant.link.mav import mavlink``) so that
``MAVLINK20`` is always set before pymavlink is first imported.
"""

from __future__ import annotations

# The parent package sitl_plant.link (always imported first) sets MAVLINK20=1.
from pymavlink.dialects.v20 import common as mavlink

__all__ = [
    "mavlink",
    "PLANT_SYSID",
    "PLANT_COMPID",
    "COMPANION_SYSID",
    "COMPANION_COMPID",
    "new_codec",
    "px4_custom_mode",
    "px4_mode_from_custom",
    "PX4_MAIN",
    "PX4_AUTO_SUB",
    "MSG_BY_ID",
]

#: The plant: system 1, component MAV_COMP_ID_AUTOPILOT1.
PLANT_SYSID = 1
PLANT_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1
#: The companion computer: system 1, component MAV_COMP_ID_ONBOARD_COMPUTER (191).
COMPANION_SYSID = 1
COMPANION_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER

#: PX4 main modes (px4_custom_mode.h) — the numbers MAVSDK decodes from HEARTBEAT.custom_mode.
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

#: message id -> pymavlink message class, for every message this dialect knows.
MSG_BY_ID: dict[int, type] = dict(mavlink.mavlink_map)


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """HEARTBEAT.custom_mode for a PX4 (main, sub) mode: ``main << 16 | sub << 24``."""
    return ((int(main_mode) & 0xFF) << 16) | ((int(sub_mode) & 0xFF) << 24)


def px4_mode_from_custom(custom_mode: int) -> tuple[int, int]:
    """Inverse of :func:`px4_custom_mode`: (main, sub)."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def new_codec(src_system: int = PLANT_SYSID, src_component: int = PLANT_COMPID) -> mavlink.MAVLink:
    """A pymavlink codec with no file attached, for packing (and decoding) frames in memory."""
    mav = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    mav.robust_parsing = True
    return mav
