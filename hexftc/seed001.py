"""Seed 001 flown in process: the quadrotor's spinning hover after a lost rotor.

:func:`fly_spin_hover` is one seeded flight through :class:`hexftc.harness.Harness`: hover at
5 m, one motor off, ``hover_s`` of flight with the companion isolating the failure from the IMU
(it flies :class:`companion.control.spin.SpinController` when the core classifies the loss
``spin``), then the autopilot's landing. Figures from the truth (the companion never sees it).
``benchmarks/seed001_spin.py`` runs the four failures; docs/seed001.md has the numbers.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fly_spin_hover"]


def fly_spin_hover(af, motor: int, wind: bool, seed: int = 0, hover_s: float = 20.0, alt_m: float = 5.0,
        land_timeout_s: float = 30.0) -> dict:
    """One flight; truth figures only (the companion never sees them)."""
    from companion.loop import CompanionConfig
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig, WindConfig

    w = WindConfig.seed003(5.0, 0.0, gust=False) if wind else WindConfig()
    h = Harness(af, plant=PlantConfig(initial_altitude_m=alt_m, wind=w),
                companion=CompanionConfig(on_failure="continue"), seed=seed)
    v = h.vehicle
    h.run_until_converged()
    h.run(1.5)
    t_fail = v.time_s
    p_fail = np.array(v.truth.pos_N_m, float)
    v.schedule_motor_failure(motor, t_fail, "off")
    h.run(hover_s)
    a = h.rec.arrays()
    t, p = a["t_s"], a["pos_N_m"]
    sel = t >= t_fail
    alt_loss = float(np.max(p[sel, 2] - p_fail[2]))
    drift = float(np.max(np.hypot(p[sel, 0] - p_fail[0], p[sel, 1] - p_fail[1])))
    tail = sel & (t >= t_fail + hover_s - 5.0)
    yaw = float(np.mean(a["yaw_rate_rad_s"][tail]))  # body z rate ~ spin rate·cos(tilt)
    tilt = float(np.mean(a["tilt_deg"][tail]))
    det = [d.time_us for d in h.loop.detections if d.motor == motor and d.first]
    lat_ms = (det[0] * 1e-6 - t_fail) * 1e3 if det else None
    crashed_hover = v.crashed
    v.land()
    t_land = v.time_s
    h.run(land_timeout_s, until=lambda hh: hh.vehicle.last_touchdown is not None)
    td = v.last_touchdown
    h.close()
    return {"motor": motor, "wind": wind, "seed": seed, "detect_ms": lat_ms,
            "isolated": sorted(h.loop.failed), "strategy": getattr(h.loop.strategy, "name", None),
            "alt_loss_m": alt_loss, "drift_m": drift, "yaw_rate_B_rad_s": yaw, "tilt_deg": tilt,
            "crashed_in_hover": crashed_hover, "landing_s": (td["t_s"] - t_land) if td else None,
            "touchdown_m_s": td["speed_m_s"] if td else None,
            "touchdown_crash": td["crash"] if td else None}
