"""The companion's status as it goes over MAVLink (companion → plant → GCS/API links).

``NAMED_VALUE_INT`` values at 2 Hz, with these names and codes; the companion
(``companion/link.py``) sends them, the plant forwards them, the mission scripts
(``mission/common.py``) and the log readers decode them. Unknown codes show as numbers.
"""

from __future__ import annotations

__all__ = ["STATE_CODES", "CLASS_CODES", "STRATEGY_CODES", "STATE_NAMES", "CLASS_NAMES",
           "STRATEGY_NAMES", "NAME_STATE", "NAME_FAILED", "NAME_DET_US", "NAME_CLASS",
           "NAME_STRATEGY", "NAME_SATURATION", "NAME_REENGAGEMENTS", "NAV_CODES", "NAV_NAMES",
           "NAME_NAV", "PREFIX"]

#: ``FTC_STATE``: converging (EKF not converged), monitoring, overriding (the plant reports the
#: override engaged), landing (overriding a descent), link-lost (no sensor frames), engaging
#: (a failure is isolated and the override asked for, but the plant does not report it engaged)
STATE_CODES = {"converging": 0, "monitoring": 1, "overriding": 2, "landing": 3, "link-lost": 4,
               "engaging": 5}
#: ``FTC_CLASS``: the core's class of the failure set
CLASS_CODES = {"": 0, "full": 1, "yaw-relaxed": 2, "boundary": 3, "uncontrollable": 4,
               "spin": 5}
#: ``FTC_STRAT``: the strategy flown
STRATEGY_CODES = {"": 0, "yaw-relaxed": 1, "yaw-held": 2, "descent": 3, "paper": 4,
                  "partial": 5, "lqr-yaw-held": 6, "plugin": 7, "spin": 8}

#: ``FTC_NAV``: navigation health (companion.navhealth.NAV_STATES)
NAV_CODES = {"ok": 0, "gps-lost": 1, "gps-rejected": 2, "degraded": 3}

STATE_NAMES = {v: k for k, v in STATE_CODES.items()}
CLASS_NAMES = {v: k for k, v in CLASS_CODES.items()}
STRATEGY_NAMES = {v: k for k, v in STRATEGY_CODES.items()}
NAV_NAMES = {v: k for k, v in NAV_CODES.items()}

#: Every name below starts with it (readers skip other NAMED_VALUE_* names by it).
PREFIX = "FTC_"
NAME_STATE = "FTC_STATE"
NAME_FAILED = "FTC_FAILED"  # bitmask, bit 0 = motor 1
NAME_DET_US = "FTC_DET_US"  # simulation time of the first isolation (µs), -1 none
NAME_CLASS = "FTC_CLASS"
NAME_STRATEGY = "FTC_STRAT"
NAME_SATURATION = "FTC_SAT"  # NAMED_VALUE_FLOAT: fraction of running motors on a limit
NAME_NAV = "FTC_NAV"
NAME_REENGAGEMENTS = "FTC_REENG"  # times the override was asked for again after a lapse
