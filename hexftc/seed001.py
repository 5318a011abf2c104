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


# --------------------------------------------------------------------------- tracking (§3.1)
def circle_reference(circle, t_s: float):
    """Seed 004's circle as a time law with all derivatives: ``(p, ṗ, p̈, p⁽³⁾, p⁽⁴⁾, ψ, 0, 0)``
    at time ``t_s`` from its southern point, NED, clockwise seen from above when ``clockwise``."""
    import math

    c = np.asarray(circle.center_N_m, float)
    r = circle.radius_m
    w = circle.speed_m_s / r * (1.0 if circle.clockwise else -1.0)
    th = math.pi + w * t_s  # start at the southern point
    cs, sn = math.cos(th), math.sin(th)
    p = c + np.array([r * cs, r * sn, 0.0])
    v = np.array([-r * w * sn, r * w * cs, 0.0])
    a = np.array([-r * w * w * cs, -r * w * w * sn, 0.0])
    j = np.array([r * w**3 * sn, -r * w**3 * cs, 0.0])
    s = np.array([r * w**4 * cs, r * w**4 * sn, 0.0])
    return p, v, a, j, s, 0.0, 0.0, 0.0


def step_reference(step_N_m, t_s: float, at_s: float = 1.0):
    """A position step of ``step_N_m`` (NED offset from the origin) at ``at_s``."""
    z = np.zeros(3)
    p = np.asarray(step_N_m, float) if t_s >= at_s else z
    return p, z, z, z, z, 0.0, 0.0, 0.0


def fly_tracking(af, controller: str, path: str = "circle", duration_s: float | None = None,
                 step_N_m=(2.0, 0.0, -1.0)) -> dict:
    """Truth-state tracking in process (same plant, motor lag, rotor drag; no estimator) by
    seed 001's feedback linearisation (``controller="fl"`` with the full reference, ``"fl-input"``
    through the companion plug-in's ControlInput) or the companion's cascade
    (``"cascade"``, a nominal Strategy). ``path``: ``circle`` (seed 004: r 10 m, 3 m/s, 20 m,
    one lap from its southern point, entered at speed) or ``step``. Returns the errors."""
    from companion.control.controller import CascadeController, ControlInput, Strategy
    from companion.control.feedback_linearization import FeedbackLinearizingController
    from hexcore import scoring
    from hexcore.effectiveness import hover_rpm
    from hexcore.frames import quat_to_dcm
    from hexcore.scenarios import CIRCLE_SEED004
    from hexcore.wire.motor_command import command_to_rpm
    from sitl_plant.physics import Physics

    circle = CIRCLE_SEED004
    tick = 0.004
    if path == "circle":
        ref = lambda t: circle_reference(circle, t)  # noqa: E731
        duration_s = duration_s or circle.lap_time_s
    else:
        ref = lambda t: step_reference(step_N_m, t)  # noqa: E731
        duration_s = duration_s or 8.0
    p0, v0 = ref(0.0)[0], ref(0.0)[1]
    ph = Physics(af, imu_noise=False)
    ph.reset(pos_N_m=p0, vel_N_m_s=v0, omega_rpm=np.full(af.n_rotors, hover_rpm(af)),
             on_ground=False)
    if controller in ("fl", "fl-input"):
        c = FeedbackLinearizingController(af, None, tick)
    elif controller == "cascade":
        c = CascadeController(af, Strategy(name="nominal", failure_class="nominal",
                                           yaw_mode="held"), tick)
    else:
        raise ValueError(controller)
    lo, hi = af.motor.omega_min_rpm, af.motor.omega_max_rpm
    wpred = np.full(af.n_rotors, hover_rpm(af))
    lag = np.exp(-tick / af.motor.time_constant_s)
    P, REF = [], []
    for k in range(int(round(duration_s / tick))):
        t = k * tick
        x = ph.x
        R = quat_to_dcm(x[6:10])
        rf = ref(t)
        if controller == "fl":
            out = c.step_reference(x[0:3], x[3:6], R, x[10:13], rf)
        elif controller == "fl-input":  # the companion plug-in's interface: p_d, ṗ_d, ψ_d only
            out = c.step(ControlInput(pos_N_m=x[0:3].copy(), vel_N_m_s=x[3:6].copy(), R_NB=R,
                                      omega_B_rad_s=x[10:13].copy(), pos_ref_N_m=rf[0],
                                      vel_ref_N_m_s=rf[1], yaw_ref_rad=rf[5],
                                      omega_pred_rpm=wpred))
        else:
            out = c.step(ControlInput(pos_N_m=x[0:3].copy(), vel_N_m_s=x[3:6].copy(), R_NB=R,
                                      omega_B_rad_s=x[10:13].copy(), pos_ref_N_m=rf[0],
                                      vel_ref_N_m_s=rf[1], yaw_ref_rad=rf[5],
                                      omega_pred_rpm=wpred))
        w = command_to_rpm(np.clip(np.asarray(out.command), 0.0, 1.0), lo, hi)
        ph.command_rpm(w)
        wpred = w + (wpred - w) * lag
        ph.advance(4)
        P.append(ph.x[0:3].copy())
        REF.append(ref(t + tick)[0])
    P, REF = np.array(P), np.array(REF)
    t = (np.arange(len(P)) + 1) * tick
    out = {"controller": controller, "path": path, "duration_s": duration_s}
    if path == "circle":
        cross = scoring.circle_cross_track_m(P, np.asarray(circle.center_N_m), circle.radius_m)
        sel = t >= 3.0
        out["cross_track_rms_m"] = float(np.sqrt(np.mean(cross[sel] ** 2)))
        out["cross_track_max_m"] = float(np.max(np.abs(cross[sel])))
        out["along_err_rms_m"] = float(np.sqrt(np.mean(np.sum((P[sel] - REF[sel]) ** 2, 1))))
    else:
        goal = np.asarray(step_N_m, float)
        e = np.linalg.norm(P - goal, axis=1)
        after = t >= 1.0
        settled = np.where(after & (e > 0.05 * np.linalg.norm(goal)))[0]
        out["settle_s"] = float(t[settled[-1]] - 1.0) if len(settled) else 0.0
        dirn = goal / np.linalg.norm(goal)
        out["overshoot_pct"] = float(max(0.0, np.max(P[after] @ dirn) / np.linalg.norm(goal)
                                         - 1.0) * 100.0)
        out["final_err_m"] = float(e[-1])
    return out
