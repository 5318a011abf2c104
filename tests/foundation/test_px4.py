"""The PX4 conventions both link ends share (hexcore.px4) against pymavlink and PX4's numbers."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as M  # noqa: E402

from hexcore.px4 import (  # noqa: E402
    COMPANION_COMPID,
    MODE,
    MODE_NAMES,
    PLANT_COMPID,
    px4_custom_mode,
    px4_mode_from_custom,
)


def test_component_ids_are_mavlinks():
    assert PLANT_COMPID == M.MAV_COMP_ID_AUTOPILOT1
    assert COMPANION_COMPID == M.MAV_COMP_ID_ONBOARD_COMPUTER


def test_custom_mode_encoding_round_trips_every_mode():
    # PX4 AUTO_LAND: main 4, sub 6 -> 0x06040000 (px4_custom_mode.h)
    assert px4_custom_mode(*MODE.AUTO_LAND) == 0x06040000
    for mode in MODE_NAMES:
        assert px4_mode_from_custom(px4_custom_mode(*mode)) == mode


def test_every_mode_has_its_own_name():
    assert len(MODE_NAMES) == 14 and len(set(MODE_NAMES.values())) == 14
    assert MODE_NAMES[(4, 8)] == "AUTO_FOLLOW_TARGET"
    assert MODE_NAMES[MODE.ORBIT] == "ORBIT" and MODE_NAMES[(4, 6)] == "AUTO_LAND"
