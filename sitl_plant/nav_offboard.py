"""Offboard setpoints for the plant autopilot's navigator (PX4's offboard input and
FlightTaskOffboard): position/velocity/acceleration, attitude or body-rate setpoints that
an external controller streams, checked as PX4 checks them and flown as the OFFBOARD mode's
trajectory. Whether the stream is still alive is :meth:`OffboardInput.fresh`; what happens
when it is not is the commander's (COM_OBL_RC_ACT)."""

from __future__ import annotations

import math

from .autopilot_state import NAN, AutopilotState
from .controller import ATTITUDE, CASCADE, RATES, Setpoint

__all__ = ["OffboardInput", "OffboardTarget"]


class OffboardInput:
    """The latest accepted offboard setpoint and when it came."""

    def __init__(self, state: AutopilotState):
        self.s = state
        #: ("cascade", pos, vel, acc, yaw, yaw_rate, acc_only_axes) | ("attitude", q, thrust,
        #: yaw_rate) | ("rates", rates, thrust); None: none yet, or dropped
        self.latest = None
        self._time = -math.inf

    def set_offboard_setpoint(self, pos_N_m=None, vel_N_m_s=None, yaw_rad=NAN,
                              yaw_rate_rad_s=NAN, acc_N_m_s2=None) -> bool:
        """A position/velocity/acceleration setpoint (NaN components: not set).

        PX4's rules (PositionControl's input check): every axis needs a position, a velocity
        or an acceleration; north and east are set together; an axis with neither position
        nor velocity flies its acceleration alone. Infinite values are refused.
        """
        def vec(v):
            if v is None:
                return (NAN, NAN, NAN)
            a = tuple(float(x) for x in v)
            if len(a) != 3:
                raise ValueError
            return a

        try:
            pos = vec(pos_N_m)
            vel = vec(vel_N_m_s)
            acc = vec(acc_N_m_s2)
            yaw = float(yaw_rad)
            yr = float(yaw_rate_rad_s)
        except (TypeError, ValueError):
            return self._rejected()
        vals = pos + vel + acc + (yaw, yr)
        good = not any(math.isinf(v) for v in vals)
        for part in (pos, vel, acc):
            if (part[0] == part[0]) != (part[1] == part[1]):
                good = False  # north without east (or the reverse)
        acc_only = 0
        for i in range(3):
            has_pv = pos[i] == pos[i] or vel[i] == vel[i]
            if not has_pv:
                if acc[i] != acc[i]:
                    good = False
                else:
                    acc_only |= 1 << i
        if not good:
            return self._rejected()
        return self._accepted(("cascade", pos, vel, acc, yaw, yr, acc_only))

    def set_offboard_attitude(self, q_NB, thrust: float, yaw_rate_rad_s: float = NAN) -> bool:
        """PX4 offboard attitude: a unit quaternion (w, x, y, z) and thrust in [0, 1]."""
        try:
            q = tuple(float(v) for v in q_NB)
            th = float(thrust)
            yr = float(yaw_rate_rad_s)
        except (TypeError, ValueError):
            q, th, yr = (), NAN, NAN
        nq = math.sqrt(sum(v * v for v in q)) if len(q) == 4 and all(map(math.isfinite, q)) \
            else NAN
        if not (abs(nq - 1.0) <= 0.1 and math.isfinite(th) and 0.0 <= th <= 1.0
                and not math.isinf(yr)):
            return self._rejected()
        return self._accepted(("attitude", tuple(v / nq for v in q), th, yr))

    def set_offboard_rates(self, rates_B_rad_s, thrust: float) -> bool:
        """PX4 offboard body rates (rad/s, FRD) and thrust in [0, 1]."""
        try:
            r = tuple(float(v) for v in rates_B_rad_s)
            th = float(thrust)
        except (TypeError, ValueError):
            r, th = (), NAN
        lim = math.radians(1800.0)
        if not (len(r) == 3 and all(math.isfinite(v) and abs(v) <= lim for v in r)
                and math.isfinite(th) and 0.0 <= th <= 1.0):
            return self._rejected()
        return self._accepted(("rates", r, th))

    def _rejected(self) -> bool:
        self.s.counters["offboard_rejected"] += 1
        return False

    def _accepted(self, ob) -> bool:
        self.latest = ob
        self._time = self.s.t
        self.s.counters["offboard_setpoints"] += 1
        return True

    def fresh(self) -> bool:
        """Whether an offboard setpoint came within COM_OF_LOSS_T."""
        return self.latest is not None and self.s.t - self._time <= self.s.p("COM_OF_LOSS_T")

    def drop(self) -> None:
        """Forget the last setpoint (the stream was lost: a new one must come to re-enter)."""
        self.latest = None

    def target(self, yaw_hold_rad: float) -> OffboardTarget:
        """The latest setpoint as a trajectory; ``yaw_hold_rad``: the yaw held when it sets none."""
        return OffboardTarget(self.latest, yaw_hold_rad)


class OffboardTarget:
    """The latest offboard setpoint as this tick's controller setpoint (see set_offboard_*)."""

    def __init__(self, ob, yaw_hold: float):
        self.ob = ob
        self.end = None
        if ob[0] == "cascade":
            _, pos, vel, acc, yaw, yr, acc_only = ob
            if yaw != yaw:
                yaw = yaw_hold if yr != yr else NAN
            self.kind = ("position" if any(v == v for v in pos) else
                         "velocity" if any(v == v for v in vel) else "acceleration")
            self._sp = Setpoint(pos, vel, tuple(0.0 if a != a else a for a in acc), yaw,
                                0.0 if yr != yr else yr, CASCADE, acc_only)
            self.end = pos
        elif ob[0] == "attitude":
            _, q, th, yr = ob
            self.kind = "attitude"
            self._sp = Setpoint(yaw_rate=0.0 if yr != yr else yr, mode=ATTITUDE, q=q, thrust=th)
        else:
            _, r, th = ob
            self.kind = "rates"
            self._sp = Setpoint(mode=RATES, rates=r, thrust=th)

    def setpoint(self) -> Setpoint:
        return self._sp

    def sample(self, t: float):
        sp = self._sp
        return sp.pos, sp.vel, sp.acc, sp.yaw, sp.yaw_rate

    def done(self, t: float) -> bool:
        return True
