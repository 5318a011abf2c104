"""Navigation health: is the companion's position estimate still anchored to GPS?

:class:`NavHealth` reads the EKF's own state once per tick (``companion.estimation``): the
time since it last fused a GPS position, the run of GPS positions its innovation gate
rejected, and its horizontal position covariance. From them it names the state of
navigation (``state``, sent as ``NAMED_VALUE_INT FTC_NAV`` with ``hexcore.wire.ftc_status.NAV_CODES``):

``ok``            GPS positions are being fused;
``gps-lost``      no GPS position fused for ``gps_loss_s`` and none arriving (receiver off,
                  no fix): the EKF dead-reckons on the IMU and barometer;
``gps-rejected``  GPS fixes arrive but their positions fail the gate ``reject_run`` times in
                  a row (a glitch): the EKF rejects them. It keeps fusing GPS velocity if
                  that passes its gate (a pure position jump), so the position stays
                  anchored; if position and velocity are both rejected for the EKF's
                  ``gps_reset_s`` it resets to GPS (as PX4's EKF2 does) and health says how
                  far the estimate jumped;
``degraded``      GPS is fused again but the horizontal 1-sigma is still above
                  ``degraded_sigma_m`` (the dead-reckoning error is being worked off).

Every change of state is a STATUSTEXT (:meth:`update` returns them). ``land_due`` becomes
true once GPS has been lost (or rejected) for ``land_after_s`` — the loop then asks the
autopilot to land if the companion is flying the vehicle. No clock: times are the frames'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexcore.errors import ConfigError
from hexcore.mavframe import mavlink
from hexcore.wire.ftc_status import NAV_CODES

__all__ = ["NavHealthConfig", "NavHealth", "NAV_STATES", "DEFAULT_LAND_ON_GPS_LOSS_S"]

NAV_STATES = tuple(NAV_CODES)

#: Default time without GPS before the companion, flying the vehicle, asks to land. Dead
#: reckoning on five motors drifts 0.4-3 m in 5 s but 10-15 m in 30 s (docs/companion.md),
#: so 5 s keeps the landing within a few metres of where GPS was lost.
DEFAULT_LAND_ON_GPS_LOSS_S = 5.0

#: STATUSTEXT severities: pymavlink's MAV_SEVERITY values
SEV_CRITICAL, SEV_WARNING = mavlink.MAV_SEVERITY_CRITICAL, mavlink.MAV_SEVERITY_WARNING
SEV_NOTICE = mavlink.MAV_SEVERITY_NOTICE


@dataclass(frozen=True)
class NavHealthConfig:
    gps_loss_s: float = 0.5  # 5 fixes of a 10 Hz receiver missing
    reject_run: int = 2  # consecutive gated GPS positions that make a glitch
    degraded_sigma_m: float = 2.0  # horizontal 1-sigma above which navigation is degraded
    land_after_s: float | None = DEFAULT_LAND_ON_GPS_LOSS_S  # None: never ask to land

    def __post_init__(self):
        for k, lo, hi in (("gps_loss_s", 0.05, 60.0), ("degraded_sigma_m", 0.05, 1000.0)):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ConfigError(f"nav health {k}: must be in [{lo:g}, {hi:g}] (got {v!r})")
        if not (isinstance(self.reject_run, int) and 1 <= self.reject_run <= 100):
            raise ConfigError(f"nav health reject_run: must be in [1, 100] (got {self.reject_run!r})")
        v = self.land_after_s
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)
                                  and 0.0 <= v <= 3600.0):
            raise ConfigError(f"--land-on-gps-loss: must be in [0, 3600] s or off (got {v!r})")


class NavHealth:
    def __init__(self, config: NavHealthConfig | None = None):
        self.cfg = config or NavHealthConfig()
        self.state = "ok"
        self.since_us = -1  # when the current state began
        self.gps_lost_since_us = -1  # first tick of the current loss/rejection, -1 if none
        self.lost_at_N_m: np.ndarray | None = None  # estimate where GPS was lost
        self.sigma_h_m = 0.0
        self._resets_seen = 0
        self._armed = False  # health is judged once the EKF has fused GPS at least once

    def _sigma_h(self, ekf) -> float:
        P = ekf.P
        return float(math.sqrt(max(P[0, 0], P[1, 1])))

    def update(self, t_us: int, ekf) -> list[tuple[int, str]]:
        """Judge navigation at frame time ``t_us``; the STATUSTEXTs of any change."""
        st = ekf.status
        if not ekf.initialised or st.last_gps_pos_fused_us < 0:
            return []
        self._armed = True
        c = self.cfg
        self.sigma_h_m = self._sigma_h(ekf)
        out: list[tuple[int, str]] = []
        resets = st.counters.get("gps_resets", 0)
        if resets > self._resets_seen:
            self._resets_seen = resets
            out.append((SEV_WARNING, f"nav: reset to GPS, jump {st.gps_reset_jump_m:.1f} m"))
        age_s = (t_us - st.last_gps_pos_fused_us) * 1e-6
        rx_age_s = (t_us - st.last_gps_rx_us) * 1e-6 if st.last_gps_rx_us >= 0 else math.inf
        if st.gps_pos_gated_run >= c.reject_run and rx_age_s <= c.gps_loss_s:
            new = "gps-rejected"
        elif age_s > c.gps_loss_s:
            new = "gps-rejected" if rx_age_s <= c.gps_loss_s else "gps-lost"
        elif self.sigma_h_m > c.degraded_sigma_m:
            new = "degraded"
        else:
            new = "ok"
        if new in ("gps-lost", "gps-rejected"):
            if self.gps_lost_since_us < 0:
                # the loss began when the last position was fused
                self.gps_lost_since_us = st.last_gps_pos_fused_us
                self.lost_at_N_m = np.array(ekf.pos_N_m, float)
        else:
            self.gps_lost_since_us = -1
        if new != self.state:
            out.append(self._text(new, st))
            self.state = new
            self.since_us = t_us
        return out

    def _text(self, new: str, st) -> tuple[int, str]:
        land = self.cfg.land_after_s
        then = f", land in {land:g} s" if land is not None else ""
        if new == "gps-lost":
            return SEV_CRITICAL, f"nav: GPS lost, dead reckoning{then}"
        if new == "gps-rejected":
            return SEV_CRITICAL, f"nav: GPS rejected ({st.gps_pos_innov_m:.0f} m off){then}"
        if new == "degraded":
            return SEV_WARNING, f"nav: degraded, position sigma {self.sigma_h_m:.1f} m"
        return SEV_NOTICE, f"nav: GPS ok, position sigma {self.sigma_h_m:.1f} m"

    def without_gps_s(self, t_us: int) -> float:
        """Seconds since the last fused GPS position while lost/rejected, else 0."""
        if self.gps_lost_since_us < 0:
            return 0.0
        return (t_us - self.gps_lost_since_us) * 1e-6

    def land_due(self, t_us: int) -> bool:
        a = self.cfg.land_after_s
        return a is not None and self.gps_lost_since_us >= 0 and self.without_gps_s(t_us) >= a
