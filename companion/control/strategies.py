"""Choosing how to fly a failure set, from the core's operating points and classes.

:func:`plan` turns (failed motors, effectiveness, user preference) into a :class:`Strategy`:

* ``full`` → yaw held (heading PD, LQR attitude) on the remaining motors;
* ``yaw-relaxed`` → roll, pitch, thrust and position held, yaw turning at a bounded rate about
  the core's max-margin operating point (seed 001's relaxed hover idea);
  for sets that also have seed 000's Type I yaw-held hover on the boundary (a single failure:
  the opposite motor stopped, Theorem 3's operating point) the alternative ``yaw-held`` strategy
  flies it; ``--strategy auto`` picks the default measured to keep more margin
  (see docs/companion.md);
* ``spin`` (single failures whose only hover is a steady spin, :mod:`hexcore.spin`) → the
  spinning-hover double loop of seed 001 §3.2 (:class:`companion.control.spin.SpinController`);
* ``boundary`` / ``uncontrollable`` → controlled descent (attitude first, thrust second, a slow
  sink rate), which minimises touchdown speed where hover is impossible;
* partial losses → the motor stays in use with its column scaled by the estimated
  effectiveness; the class is that of the nominal set unless the loss is deep.

Operating points are cached per failure set (one LP-based analysis per set, never per tick).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from hexcore.airframe import Airframe
from hexcore.effectiveness import hover_u_rpm2
from hexcore.errors import ConfigError

from .controller import Strategy

STRATEGY_CHOICES = ("auto", "yaw-relaxed", "yaw-held", "paper")

#: What ``auto`` flies for a single complete failure of a yaw-relaxed set (measured, see docs).
AUTO_SINGLE_FAILURE = "yaw-held"


@lru_cache(maxsize=64)
def _analysis(af: Airframe, failed: tuple[int, ...]):
    from hexcore.trim import analyze_failure

    # the spinning hover is searched for single failures only (~1 s a set; as `hexftc
    # analyze --spin auto`)
    return analyze_failure(af, failed, spin=len(failed) == 1)


def spin_solution(af: Airframe, failed):
    """The core's spinning equilibrium of ``failed`` (cached with the analysis)."""
    return _analysis(af, tuple(sorted(int(m) for m in failed))).spin


def warm_up(af: Airframe, max_failed: int = 2) -> int:
    """Analyse every set of up to ``max_failed`` failed motors now (≈ 0.8 s for a hexarotor),
    so that reconfiguring after an isolation costs no LP solve inside the control tick."""
    from hexcore.trim import failure_sets

    sets = failure_sets(af.n_rotors, max_failed)
    for f in sets:
        _analysis(af, tuple(f))
    return len(sets)


#: A quadrotor motor isolated below this effectiveness is flown as lost when that loss is a spin.
SPIN_PARTIAL_BELOW = 0.6


def _spin_strategy(case, failed, e, why: str = "") -> Strategy:
    sp = case.spin
    e = e.copy()
    for m in failed:
        e[m - 1] = 0.0
    return Strategy(name="spin", failure_class="spin", failed=tuple(failed), effectiveness=e,
                    u_pref_rpm2=np.asarray(sp.omega_rpm, float) ** 2, yaw_mode="none",
                    note=f"{why}seed 001 spin: {sp.yaw_rate_rad_s:.1f} rad/s, tilt "
                         f"{sp.tilt_deg:.1f} deg")


def opposite(af: Airframe, motor: int) -> int:
    n = af.n_rotors
    return (motor - 1 + n // 2) % n + 1


def plan(af: Airframe, failed, effectiveness=None, preference: str = "auto") -> Strategy:
    """The strategy for the set of completely failed motors ``failed`` (1-based) and the
    per-motor ``effectiveness`` (partial losses; failed motors 0)."""
    if preference not in STRATEGY_CHOICES:
        raise ConfigError(f"strategy {preference!r} unknown (known: {', '.join(STRATEGY_CHOICES)})")
    failed = tuple(sorted(int(m) for m in failed))
    n = af.n_rotors
    e = np.ones(n) if effectiveness is None else np.clip(np.asarray(effectiveness, float), 0, 1)
    e = e.copy()
    for m in failed:
        e[m - 1] = 0.0
    if not failed and n <= 4 and float(np.min(e)) < SPIN_PARTIAL_BELOW:
        # a deep loss on a quadrotor whose complete loss of that motor is a spin: fly the spin
        # now (a rotor spinning down is first isolated as a partial loss, ~20 ms before it is
        # confirmed failed, and a quadrotor pitches over in that time: every 10 ms of delay
        # costs height, docs/seed001.md)
        m = int(np.argmin(e)) + 1
        case = _analysis(af, (m,))
        if case.classification == "spin":
            return _spin_strategy(case, (m,), e, "deep partial loss flown as lost: ")
    if not failed:
        # partial losses only: keep every motor, scaled; yaw held while the motors allow
        return Strategy(name="partial", failure_class="full", effectiveness=e, yaw_mode="held",
                        u_pref_rpm2=np.full(n, hover_u_rpm2(af)) / np.maximum(e, 0.2),
                        note="partial loss: motor kept with its estimated effectiveness")
    case = _analysis(af, failed)
    cls = case.classification
    if preference == "paper":
        return Strategy(name="paper", failure_class=cls, failed=failed, effectiveness=e,
                        note="seed 000 eq. 4.6 gain on the real loop")
    if cls == "full":
        return Strategy(name="lqr-yaw-held", failure_class=cls, failed=failed, effectiveness=e,
                        u_pref_rpm2=case.yaw_held.u_rpm2, yaw_mode="held")
    if cls == "yaw-relaxed":
        want_held = preference == "yaw-held" or (
            preference == "auto" and len(failed) == 1 and AUTO_SINGLE_FAILURE == "yaw-held")
        if want_held and len(failed) == 1:
            t3 = case.theorem3
            stop = t3.stopped[0] if t3.exists and t3.stopped else opposite(af, failed[0])
            u = np.asarray(t3.u_rpm2, float) if getattr(t3, "u_rpm2", None) is not None else None
            return Strategy(name="yaw-held", failure_class=cls, failed=failed, stopped=(stop,),
                            effectiveness=e, u_pref_rpm2=u, yaw_mode="none",
                            note=f"seed 000 Type I: motor {stop} stopped, Theorem 3 point")
        yr = case.yaw_relaxed
        return Strategy(name="yaw-relaxed", failure_class=cls, failed=failed, effectiveness=e,
                        u_pref_rpm2=yr.u_rpm2, yaw_mode="relaxed",
                        yaw_rate_max_rad_s=1.5 if len(failed) == 1 else 4.0)
    if cls == "spin":
        return _spin_strategy(case, failed, e)
    # boundary / uncontrollable: no robust hover — descend under control
    return Strategy(name="descent", failure_class=cls, failed=failed, effectiveness=e,
                    yaw_mode="none", descend=True, descent_speed_m_s=1.0, allow_stop=True,
                    note="no hover inside the motor range: controlled descent")
