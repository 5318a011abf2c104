"""The motor and its ESC: a speed loop whose torque is limited (one home for plant and
companion).

The ESC asks for the torque that makes the rotor speed a first-order lag of the command,
``τ = J_r (ω_cmd − ω)/τ_lag + τ_a`` with the rotor's drag torque ``τ_a = e kM ω|ω|``; the motor
gives it within ``[−brake, τ_max]`` (``brake`` 0: no braking, the rotor slows by its drag
alone) and the rotor obeys ``J_r ω̇ = τ_m − τ_a``. Unsaturated, ``ω̇ = (ω_cmd − ω)/τ_lag``
exactly.

The plant integrates :func:`speed_loop` inside its RK4 step (``sitl_plant.physics``); the
companion's failure detector predicts the rotor speeds from the applied commands with
:func:`lag_step` (``companion.fdi.detector``), so a rotor held back by its torque limit — a
489 kg vehicle's rotors slow at most 390 rad/s² without braking — is not a model error that
looks like a failure. Pure maths, no state.
"""

from __future__ import annotations

import math

from hexcore.jit import njit

__all__ = ["speed_loop", "lag_step"]


@njit
def speed_loop(w, ww, eff, km, laginv, target, jc, taumax, brake):
    """(τ_m in N m, ω̇ in rpm/s) of one rotor at speed ``w`` rpm (``ww = w|w|``).

    ``km`` drag torque per rpm², ``eff`` its effectiveness, ``laginv`` 1/τ_lag (0: a stuck
    rotor, τ_m = τ_a, ω̇ = 0), ``target`` the commanded speed (rpm), ``jc`` J_r in N m per
    rpm/s, ``taumax`` and ``brake`` the torque limits (N m, both ≥ 0)."""
    taua = eff * km * ww
    wdot = laginv * (target - w)  # the speed loop's demand (rpm/s)
    tm = jc * wdot + taua  # the torque it takes (N m)
    if tm < -brake:
        return -brake, (-brake - taua) / jc
    if tm > taumax:
        return taumax, (taumax - taua) / jc
    return tm, wdot


@njit
def lag_step(w, target, dt, tau_s, eff, km, jc, taumax, brake):
    """(rotor speed after ``dt`` s of the torque-limited speed loop from ``w`` towards
    ``target``, mean ω² over the interval, mean ω over it): rpm, rpm², rpm.

    Where the loop is not saturated at either end the exact first-order lag is used (bit for
    bit the unlimited model); otherwise the interval is split into 8 steps of Heun's method
    on :func:`speed_loop`. ``jc`` ≤ 0 (no rotor inertia in the airframe) is the pure lag."""
    a = math.exp(-dt / tau_s)
    w1 = target + (w - target) * a
    if jc <= 0.0:
        return w1, (w * w + w * w1 + w1 * w1) / 3.0, 0.5 * (w + w1)
    laginv = 1.0 / tau_s
    t0 = jc * laginv * (target - w) + eff * km * w * abs(w)
    t1 = jc * laginv * (target - w1) + eff * km * w1 * abs(w1)
    if -brake <= t0 <= taumax and -brake <= t1 <= taumax:
        return w1, (w * w + w * w1 + w1 * w1) / 3.0, 0.5 * (w + w1)
    m = 8
    h = dt / m
    x = w
    acc = 0.0
    mean = 0.0
    for _ in range(m):
        _, d0 = speed_loop(x, x * abs(x), eff, km, laginv, target, jc, taumax, brake)
        xp = x + h * d0
        _, d1 = speed_loop(xp, xp * abs(xp), eff, km, laginv, target, jc, taumax, brake)
        xn = x + 0.5 * h * (d0 + d1)
        acc += (x * x + x * xn + xn * xn) / 3.0
        mean += 0.5 * (x + xn)
        x = xn
    return x, acc / m, mean / m
