"""Per-episode metrics, as seed 003 defines them where it does (eqs. 63-73): pure functions.

Input is one flight's truth as arrays (:class:`hexftc.campaign.adapter.Flight`), times
relative to the episode start; nothing here runs a simulation or opens a file.

- **Instability** (seed 003, Section IV): an episode is unstable from the first sample at which
  the position error ``‖r − r_ref‖`` reaches ``instability_position_m`` (15 m) or roll or pitch
  passes π/2. With ZYX angles pitch never exceeds π/2, and "|φ| > π/2 or |θ| > π/2" is
  ``cos φ cos θ < 0``, i.e. the tilt ``η_xy = arccos(cos φ cos θ)`` (eq. 72) past 90°: tested
  that way (``instability_tilt_deg``), which does not depend on the Euler extraction.
  The rule is applied from the vehicle's start (pre-roll included: a vehicle that cannot hold
  the wind before the failure is unstable too).
- **Maxima** (eqs. 66-72): over the episode, from its start to its end or to the first
  violation, whichever is first (seed 003 stops an episode there): horizontal and vertical
  position error, |roll|, |pitch|, tilt η̂_xy, heading error η̂_z = max |ψ − ψ(0)| wrapped to
  (−180°, 180°].
- **Mean power** (eq. 64, ``P_m = (1/t_e) ∫ Σ τ_i ω_i dt``, τ_i the motor torque): the
  plant integrates the motors' shaft energy ``E(t) = ∫ Σ τ_m,i ω_i dt`` with its state
  (docs/plant.md, "Motors"), so ``power_W = (E(t_end) − E(t_start)) / (t_end − t_start)``
  over the same window as the maxima, exact to the integrator, not a sampled sum.
  docs/campaign.md, "Power".
- **Ground impact**: any touchdown (the vehicle starts in the air and never lands on purpose);
  ``touchdown_speed_m_s`` is the plant's impact speed.
- **Survived**: stable by seed 003's rule, no ground impact and no crash.
- **Isolation latency**: from each failed motor's fault to the companion's first isolation of
  that motor; the episode's value is the slowest motor of the set (NaN if one was never
  isolated, or without a companion). **False alarms**: first isolations of a motor that had
  not failed (before or after the failure).
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.frames import euler_from_quat, wrap_pi
from hexcore.scoring import seed003_first_unstable, tilt_deg

__all__ = ["position_unstable", "episode_metrics", "mean_power_W", "RPM_TO_RAD_S"]

RPM_TO_RAD_S = math.pi / 30.0


def position_unstable(err_horizontal_m: float, err_vertical_m: float, threshold_m: float) -> bool:
    """Seed 003's position rule: ``‖r − r_ref‖ ≥ threshold`` (3-D distance)."""
    return math.hypot(err_horizontal_m, err_vertical_m) >= threshold_m


def mean_power_W(t_s, shaft_energy_J) -> float:
    """Seed 003 eq. 64 over the samples ``t_s`` from the plant's cumulative shaft energy:
    ``(E[-1] − E[0]) / (t[-1] − t[0])`` (W); NaN for a window of no duration."""
    t = np.asarray(t_s, float)
    e = np.asarray(shaft_energy_J, float)
    if len(t) < 2 or not t[-1] > t[0]:
        return math.nan
    return float((e[-1] - e[0]) / (t[-1] - t[0]))


def episode_metrics(flight, failed_motors, instability_position_m: float = 15.0,
                    instability_tilt_deg: float = 90.0) -> dict:
    """The metric columns of one episode (see the module doc; units in the names)."""
    t = np.asarray(flight.t_s, float)
    eh = np.asarray(flight.err_horizontal_m, float)
    ev = np.asarray(flight.err_vertical_m, float)
    q = np.asarray(flight.q_NB, float)
    tilt = np.radians(tilt_deg(q)) if len(q) else np.zeros(0)
    # seed 003's rule, hexcore.scoring's (the horizontal and vertical errors as a vector)
    k = seed003_first_unstable(np.column_stack([eh, np.zeros_like(eh), ev]), tilt,
                               instability_position_m, math.radians(instability_tilt_deg))
    out: dict = {}
    if k is not None:
        out["unstable"] = True
        att = not tilt[k] <= math.radians(instability_tilt_deg)  # beyond the limit, or NaN
        out["unstable_reason"] = "attitude" if att else "position"
        out["unstable_t_s"] = float(t[k])
        end = k  # inclusive: the violating sample is the episode's last
    else:
        out["unstable"] = False
        out["unstable_reason"] = ""
        out["unstable_t_s"] = math.nan
        end = len(t) - 1
    win = (t >= -1e-9) & (np.arange(len(t)) <= end)
    if not np.any(win):  # unstable before the episode started: score the last pre-roll sample
        win = np.arange(len(t)) == end
    euler = np.array([euler_from_quat(x) for x in q[win]])
    yaw0 = euler[0, 2]
    out["max_err_horizontal_m"] = float(np.max(eh[win]))
    out["max_err_vertical_m"] = float(np.max(ev[win]))
    out["max_roll_deg"] = float(np.degrees(np.max(np.abs(euler[:, 0]))))
    out["max_pitch_deg"] = float(np.degrees(np.max(np.abs(euler[:, 1]))))
    out["max_tilt_deg"] = float(np.degrees(np.max(tilt[win])))
    out["max_heading_err_deg"] = float(np.degrees(max(abs(wrap_pi(y - yaw0)) for y in euler[:, 2])))
    out["power_W"] = mean_power_W(t[win], np.asarray(flight.shaft_energy_J, float)[win])
    out["episode_s"] = float(t[win][-1]) if np.any(t[win] >= 0) else 0.0
    td = flight.touchdown
    out["ground_impact"] = td is not None
    out["touchdown_speed_m_s"] = float(td["speed_m_s"]) if td is not None else math.nan
    out["touchdown_t_s"] = float(td["t_s"]) if td is not None else math.nan
    out["crashed"] = bool(flight.crashed)
    out["survived"] = not (out["unstable"] or out["ground_impact"] or out["crashed"])
    out.update(_isolation(flight, tuple(failed_motors)))
    return out


def _isolation(flight, failed: tuple[int, ...]) -> dict:
    if not flight.companion:
        return {"isolated": False, "isolation_ms": math.nan, "false_alarms": 0}
    fault_t = {}
    for t, m in flight.faults:
        fault_t.setdefault(m, t)
    firsts = [(t, m) for t, m, first in flight.detections if first]
    lat = []
    false_alarms = 0
    for t, m in firsts:
        if m in fault_t and t >= fault_t[m] - 1e-9:
            continue
        false_alarms += 1
    for m in failed:
        if m not in fault_t:
            lat.append(math.nan)
            continue
        ds = [t for t, mm in firsts if mm == m and t >= fault_t[m] - 1e-9]
        lat.append((ds[0] - fault_t[m]) * 1000.0 if ds else math.nan)
    isolated = bool(failed) and all(math.isfinite(x) for x in lat)
    return {"isolated": isolated,
            "isolation_ms": float(max(lat)) if isolated else math.nan,
            "false_alarms": int(false_alarms)}
