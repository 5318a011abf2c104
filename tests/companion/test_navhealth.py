"""Navigation health (issue 18): hand-driven EKF states, then seeded in-process closed loops.

Unit part: a stand-in EKF status walks NavHealth through ok -> gps-lost -> ok, a glitch's
rejected run, a reset, the degraded band and land_due. Closed loops (slow): the companion
flying on five motors loses GPS for 30 s — it warns within 1 s, says so in FTC_NAV, and
the drift is bounded and stated; with land-on-GPS-loss it lands within 10 m of where GPS
was lost; a 50 m glitch is rejected (warned within 1 s) until the EKF resets to GPS.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from companion.navhealth import NavHealth, NavHealthConfig
from hexcore.errors import ConfigError


@dataclass
class _Status:
    last_gps_rx_us: int = 0
    last_gps_pos_fused_us: int = 0
    gps_pos_gated_run: int = 0
    gps_pos_innov_m: float = 0.0
    gps_reset_jump_m: float = 0.0
    counters: dict = field(default_factory=lambda: {"gps_resets": 0})


class _Ekf:
    def __init__(self):
        self.status = _Status()
        self.initialised = True
        self.P = np.eye(19) * 0.01
        self.pos_N_m = np.array([1.0, 2.0, -3.0])


def test_gps_lost_after_gps_loss_s_then_back():
    e, n = _Ekf(), NavHealth(NavHealthConfig(gps_loss_s=0.5, land_after_s=2.0))
    assert n.update(100_000, e) == [] and n.state == "ok"
    # the last position fused at 0.1 s; nothing arrives afterwards
    e.status.last_gps_rx_us = e.status.last_gps_pos_fused_us = 100_000
    assert n.update(600_000, e) == [] and n.state == "ok"  # exactly 0.5 s: not yet
    (msg,) = n.update(604_000, e)
    assert n.state == "gps-lost" and msg[0] == 2 and msg[1].startswith("nav: GPS lost")
    assert "land in 2 s" in msg[1]
    assert n.lost_at_N_m.tolist() == [1.0, 2.0, -3.0]
    assert not n.land_due(2_096_000) and n.land_due(2_100_000)  # 2 s after the last fusion
    e.status.last_gps_rx_us = e.status.last_gps_pos_fused_us = 3_000_000
    (msg,) = n.update(3_004_000, e)
    assert n.state == "ok" and msg[1].startswith("nav: GPS ok") and not n.land_due(3_004_000)


def test_glitch_is_a_rejected_run_while_fixes_keep_arriving():
    e, n = _Ekf(), NavHealth(NavHealthConfig(reject_run=2, land_after_s=None))
    n.update(0, e)
    e.status.last_gps_rx_us, e.status.gps_pos_gated_run, e.status.gps_pos_innov_m = 100_000, 1, 50.0
    assert n.update(104_000, e) == []  # one gated fix is noise
    e.status.last_gps_rx_us, e.status.gps_pos_gated_run = 200_000, 2
    (msg,) = n.update(204_000, e)
    assert n.state == "gps-rejected" and msg[1] == "nav: GPS rejected (50 m off)"
    assert n.without_gps_s(204_000) == pytest.approx(0.204)  # since the last fusion at 0
    assert not n.land_due(10**9)  # land_after_s None: never
    e.status.counters["gps_resets"] = 1
    e.status.gps_reset_jump_m = 49.6
    e.status.last_gps_pos_fused_us = e.status.last_gps_rx_us = 3_200_000
    e.status.gps_pos_gated_run = 0
    msgs = n.update(3_204_000, e)
    assert [m[1] for m in msgs] == ["nav: reset to GPS, jump 49.6 m",
                                    "nav: GPS ok, position sigma 0.1 m"]


def test_degraded_while_the_covariance_is_wide():
    e, n = _Ekf(), NavHealth(NavHealthConfig(degraded_sigma_m=2.0))
    e.P[1, 1] = 2.5 ** 2
    (msg,) = n.update(4_000, e)
    assert n.state == "degraded" and msg == (4, "nav: degraded, position sigma 2.5 m")


def test_not_judged_before_the_first_gps_fusion():
    e, n = _Ekf(), NavHealth()
    e.status.last_gps_pos_fused_us = -1
    assert n.update(10**8, e) == [] and n.state == "ok"


@pytest.mark.parametrize("kw", [{"gps_loss_s": float("nan")}, {"gps_loss_s": 0.0},
                                {"land_after_s": -1.0}, {"land_after_s": float("inf")},
                                {"reject_run": 0}, {"degraded_sigma_m": 1e9}])
def test_config_is_checked(kw):
    with pytest.raises(ConfigError):
        NavHealthConfig(**kw)


def test_cli_option():
    from companion.cli import parse_land_on_gps_loss

    assert parse_land_on_gps_loss(None).land_after_s == 5.0
    assert parse_land_on_gps_loss("off").land_after_s is None
    assert parse_land_on_gps_loss("12.5").land_after_s == 12.5
    for bad in ("nan", "-3", "x"):
        with pytest.raises(ConfigError):
            parse_land_on_gps_loss(bad)


# ----------------------------------------------------------------------------- closed loops
def _overriding(seed: int, land_after_s):
    from companion.loop import CompanionConfig
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    h = Harness(plant=PlantConfig(initial_altitude_m=3.0), seed=seed,
                companion=CompanionConfig(nav=NavHealthConfig(land_after_s=land_after_s)))
    assert h.run_until_converged()
    h.run(1.0)
    h.vehicle.inject_motor_failure(1, "off")
    h.run(2.0)
    assert h.loop.overriding and h.loop.failed == (1,) and h.loop.nav.state == "ok"
    return h


def _nav_texts(h, t0):
    return [(t - t0, s) for t, _, s in h.statustexts if t >= t0 and s.startswith("nav:")]


@pytest.mark.slow
def test_gps_lost_30_s_on_five_motors_warns_within_1_s_and_drift_is_bounded():
    h = _overriding(7, None)
    v = h.vehicle
    t0, p0 = v.time_s, v.truth.pos_N_m.copy()
    v.inject_sensor_failure("gps", "off")
    h.run(1.0)
    texts = _nav_texts(h, t0)
    assert texts and texts[0][1] == "nav: GPS lost, dead reckoning" and texts[0][0] <= 1.0
    assert h.loop.status.nav == "gps-lost" and h.loop.state == "overriding"
    h.run(29.0)
    drift = float(np.hypot(*(v.truth.pos_N_m - p0)[:2]))
    assert h.loop.nav.sigma_h_m > drift / 3  # the covariance knows it is lost
    v.inject_sensor_failure("gps", "ok")
    h.run(3.0)
    assert not v.crashed and h.loop.nav.state == "ok"
    assert abs(v.truth.pos_N_m[2] + 3.0) < 1.0  # the barometer held the height
    print(f"GPS off 30 s on five motors (seed 7): warned after {texts[0][0]:.2f} s, "
          f"drift {drift:.1f} m")
    assert drift < 25.0


@pytest.mark.slow
@pytest.mark.parametrize("seed", [7, 1])
def test_land_on_gps_loss_lands_within_10_m(seed):
    h = _overriding(seed, 5.0)
    v = h.vehicle
    t0, p0 = v.time_s, v.truth.pos_N_m.copy()
    v.inject_sensor_failure("gps", "off")
    h.run(30.0, until=lambda hh: hh.vehicle.last_touchdown is not None)
    texts = _nav_texts(h, t0)
    assert texts[0][0] <= 1.0 and "land in 5 s" in texts[0][1]
    landing = [t for t, s in texts if s.startswith("nav: no GPS for")]
    assert landing and 5.0 <= landing[0] <= 5.1
    assert [a for _, a in h.actions] == ["land"]
    td = v.last_touchdown
    assert td is not None and not td["crash"] and not v.crashed
    miss = float(np.hypot(*(v.truth.pos_N_m - p0)[:2]))
    print(f"land on GPS loss (seed {seed}): touchdown {td['t_s'] - t0:.1f} s after the loss, "
          f"{miss:.2f} m from where GPS was lost")
    assert miss < 10.0


@pytest.mark.slow
def test_gps_glitch_is_rejected_and_warned_within_1_s():
    h = _overriding(7, None)
    v = h.vehicle
    t0 = v.time_s
    v.inject_sensor_failure("gps", "glitch", 50.0)
    h.run(2.0)
    texts = _nav_texts(h, t0)
    assert texts and texts[0][1].startswith("nav: GPS rejected") and texts[0][0] <= 1.0
    err = float(np.hypot(*(h.loop.ekf.pos_N_m - v.truth.pos_N_m)[:2]))
    assert err < 1.0  # the estimate did not follow the 50 m jump
    assert h.loop.status.nav == "gps-rejected"
    assert not v.crashed
