"""Reference trajectories the in-process paper flights hand to tracking controllers.

How a scenario is flown (``hexcore.scenarios`` says what): seed 002's waypoints, one per
leg, joined by minimum-jerk (quintic) segments that start and end at rest, so position,
velocity and acceleration are continuous (the paper names the waypoints and their 5 s
interval, not the curve between them). Pure functions of time.
"""

from __future__ import annotations

import numpy as np

from hexcore.scenarios import WaypointScenario

__all__ = ["waypoint_reference"]


def _min_jerk(s: float) -> tuple[float, float, float]:
    s = min(max(s, 0.0), 1.0)
    return (10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4,
            60 * s - 180 * s**2 + 120 * s**3)


def waypoint_reference(sc: WaypointScenario):
    """``ref(t_s) -> (pos_N_m, vel_N_m_s, yaw_rad)`` for ``sc`` (and ``ref.acc(t_s)``)."""
    pts = [np.asarray(sc.start_N_m, float)] + [np.asarray(w, float) for w in sc.waypoints_N_m]
    T = float(sc.leg_s)

    def seg(t: float):
        k = int(np.clip(t // T, 0, len(pts) - 2))
        if t >= T * (len(pts) - 1):
            return pts[-1], np.zeros(3), np.zeros(3)
        a, b = pts[k], pts[k + 1]
        f, df, ddf = _min_jerk((t - k * T) / T)
        return a + (b - a) * f, (b - a) * df / T, (b - a) * ddf / (T * T)

    def ref(t_s: float):
        p, v, _ = seg(float(t_s))
        return p, v, float(sc.yaw_ref_rad)

    ref.acc = lambda t_s: seg(float(t_s))[2]
    return ref
