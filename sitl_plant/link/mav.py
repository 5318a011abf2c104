"""The MAVLink dialect, ids and PX4 mode encoding used by every link.

Import pymavlink's dialect from here (``from sitl_plant.link.mav import mavlink``) so that
``MAVLINK20`` is always set before pymavlink is first imported.
"""

from __future__ import annotations

# The parent package sitl_plant.link (always imported first) sets MAVLINK20=1.
from pymavlink.dialects.v20 import common as mavlink

from hexcore.px4 import (
    COMPANION_COMPID,
    COMPANION_SYSID,
    PLANT_COMPID,
    PLANT_SYSID,
    PX4_AUTO_SUB,
    PX4_MAIN,
    px4_custom_mode,
    px4_mode_from_custom,
)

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

#: message id -> pymavlink message class, for every message this dialect knows.
MSG_BY_ID: dict[int, type] = dict(mavlink.mavlink_map)


def new_codec(src_system: int = PLANT_SYSID, src_component: int = PLANT_COMPID) -> mavlink.MAVLink:
    """A pymavlink codec with no file attached, for packing (and decoding) frames in memory."""
    mav = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    mav.robust_parsing = True
    return mav
