"""Typed parameter store of the onboard autopilot, PX4 names where PX4 has one.

Each parameter has a MAVLink type (``INT32`` or ``REAL32``), a default, a range and a unit.
:meth:`ParamStore.set` range-checks and type-checks and raises :class:`ParamError` (a
:class:`~hexcore.errors.HexftcError`) with a one-line reason, so the MAVLink layer can answer
PARAM_SET honestly and the CLI can print it. The autopilot reads values live with
:meth:`ParamStore.get` every tick: a change takes effect on the next tick.

Parameters whose name is not a PX4 one are marked ``px4=False`` (hexftc's own).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hexcore.errors import HexftcError

__all__ = ["ParamError", "ParamSpec", "ParamStore", "PARAM_SPECS"]


class ParamError(HexftcError, ValueError):
    """Unknown parameter, wrong type or value out of range."""


@dataclass(frozen=True)
class ParamSpec:
    name: str
    type: str  # "INT32" | "REAL32"
    default: float
    min: float
    max: float
    unit: str
    description: str
    px4: bool = True
    #: the value describes something the plant does not let you change (e.g. the EKF2
    #: configuration of an estimator that is not EKF2): readable, and only its value is accepted
    fixed: bool = False


def _f(name, default, lo, hi, unit, desc, px4=True):
    return ParamSpec(name, "REAL32", float(default), float(lo), float(hi), unit, desc, px4)


def _i(name, default, lo, hi, unit, desc, px4=True):
    return ParamSpec(name, "INT32", int(default), int(lo), int(hi), unit, desc, px4)


def _fixed(name, type_, value, unit, desc):
    v = int(value) if type_ == "INT32" else float(value)
    return ParamSpec(name, type_, v, v, v, unit, desc, True, True)


PARAM_SPECS: tuple[ParamSpec, ...] = (
    # missions, take-off, landing, RTL
    _f("MIS_TAKEOFF_ALT", 2.5, 0.5, 1000, "m", "take-off altitude above home"),
    _f("MPC_TKO_SPEED", 1.5, 0.5, 5, "m/s", "take-off climb rate"),
    _f("MPC_XY_CRUISE", 5.0, 0.5, 20, "m/s", "horizontal speed in auto modes"),
    _f("MPC_XY_VEL_MAX", 12.0, 0.5, 20, "m/s", "maximum horizontal velocity"),
    _f("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8, "m/s", "maximum climb rate"),
    _f("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4, "m/s", "maximum descent rate"),
    _f("MPC_LAND_SPEED", 0.7, 0.3, 4, "m/s", "descent rate of the final landing phase"),
    _f("MPC_LAND_ALT2", 5.0, 0.0, 122, "m", "below this height land at MPC_LAND_SPEED"),
    _f("MPC_ACC_HOR", 3.0, 0.5, 15, "m/s^2", "horizontal acceleration of auto trajectories"),
    _f("MPC_ACC_UP_MAX", 4.0, 0.5, 15, "m/s^2", "upward acceleration of auto trajectories"),
    _f("MPC_ACC_DOWN_MAX", 3.0, 0.5, 15, "m/s^2", "downward acceleration of auto trajectories"),
    _f("MPC_JERK_AUTO", 4.0, 1, 80, "m/s^3", "jerk limit of braking in auto modes"),
    _f("MPC_TILTMAX_AIR", 45.0, 20, 89, "deg", "maximum tilt in the air"),
    _f("MPC_YAWRAUTO_MAX", 45.0, 5, 360, "deg/s", "yaw rate limit of auto modes"),
    _f("NAV_ACC_RAD", 2.0, 0.05, 200, "m", "mission acceptance radius"),
    _f("MC_ORBIT_RAD_MAX", 1000.0, 1, 10000, "m", "largest orbit radius"),
    # position and velocity loops
    _f("MPC_XY_P", 0.95, 0, 4, "1/s", "horizontal position gain"),
    _f("MPC_Z_P", 1.0, 0, 4, "1/s", "vertical position gain"),
    _f("MPC_XY_VEL_P_ACC", 2.2, 0.1, 10, "1/s", "horizontal velocity P (acceleration)"),
    _f("MPC_XY_VEL_I_ACC", 0.6, 0, 10, "1/s^2", "horizontal velocity I (acceleration)"),
    _f("MPC_XY_VEL_D_ACC", 0.2, 0, 2, "1", "horizontal velocity D (acceleration)"),
    _f("MPC_Z_VEL_P_ACC", 4.0, 0.1, 15, "1/s", "vertical velocity P (acceleration)"),
    _f("MPC_Z_VEL_I_ACC", 2.0, 0, 15, "1/s^2", "vertical velocity I (acceleration)"),
    _f("MPC_Z_VEL_D_ACC", 0.0, 0, 2, "1", "vertical velocity D (acceleration)"),
    # attitude and rate loops (hexftc's rate gains are angular-acceleration gains, not PX4's
    # normalised torque gains, although the names are PX4's)
    _f("MC_ROLL_P", 7.0, 0, 20, "1/s", "roll attitude gain"),
    _f("MC_PITCH_P", 7.0, 0, 20, "1/s", "pitch attitude gain"),
    _f("MC_YAW_P", 2.8, 0, 10, "1/s", "yaw attitude gain"),
    _f("MC_YAW_WEIGHT", 0.4, 0, 1, "1", "yaw weight of the attitude error (tilt first)"),
    _f("MC_ROLLRATE_MAX", 220.0, 0, 1800, "deg/s", "roll rate limit"),
    _f("MC_PITCHRATE_MAX", 220.0, 0, 1800, "deg/s", "pitch rate limit"),
    _f("MC_YAWRATE_MAX", 200.0, 0, 1800, "deg/s", "yaw rate limit"),
    _f("MC_ROLLRATE_P", 40.0, 0, 400, "1/s", "roll rate P (rad/s^2 per rad/s)"),
    _f("MC_ROLLRATE_I", 20.0, 0, 400, "1/s^2", "roll rate I"),
    _f("MC_ROLLRATE_D", 0.5, 0, 5, "1", "roll rate D (rad/s^2 per rad/s^2)"),
    _f("MC_PITCHRATE_P", 40.0, 0, 400, "1/s", "pitch rate P"),
    _f("MC_PITCHRATE_I", 20.0, 0, 400, "1/s^2", "pitch rate I"),
    _f("MC_PITCHRATE_D", 0.5, 0, 5, "1", "pitch rate D"),
    _f("MC_YAWRATE_P", 10.0, 0, 400, "1/s", "yaw rate P"),
    _f("MC_YAWRATE_I", 5.0, 0, 400, "1/s^2", "yaw rate I"),
    _f("MC_DTERM_CUTOFF", 30.0, 0, 1000, "Hz", "rate D-term low-pass cut-off"),
    _i("MC_MIXER_MODE", 0, 0, 1, "",
       "mixer: 0 bounded allocation, roll/pitch before thrust before yaw (PX4-like "
       "desaturation); 1 pseudo-inverse with per-motor clipping (no desaturation)", px4=False),
    _i("CA_FAILURE_MODE", 0, 0, 1, "",
       "motor failures: 0 ignored; 1 the first motor the failure detector reports (here the "
       "companion's FTC_FAILED) is removed from the allocation while the autopilot flies"),
    # commander
    _f("COM_OF_LOSS_T", 0.5, 0, 60, "s", "offboard setpoints older than this -> hold"),
    _f("COM_OVR_LOSS_T", 0.1, 0.004, 10,
       "s", "companion override frames older than this -> autopilot takes the motors back",
       px4=False),
    # land detector (sitl_plant/land_detector.py; PX4's LNDMC_* defaults)
    _f("LNDMC_TRIG_TIME", 1.0, 0.1, 10, "s", "time through the three land detector stages"),
    _f("LNDMC_Z_VEL_MAX", 0.25, 0.05, 2, "m/s", "vertical speed bound of the landed state"),
    _f("LNDMC_XY_VEL_MAX", 1.5, 0.1, 5, "m/s", "horizontal speed bound of the landed state"),
    _f("LNDMC_ROT_MAX", 20.0, 1, 360, "deg/s", "roll/pitch rate bound of the landed state"),
    _f("COM_DISARM_LAND", 2.0, -1, 20, "s", "auto-disarm this long after landing (<0 off)"),
    _f("COM_DISARM_PRFLT", 10.0, -1, 20, "s", "auto-disarm if not taken off (<0 off)"),
    _i("SYS_FAILURE_EN", 0, 0, 1, "", "allow MAV_CMD_INJECT_FAILURE"),
    _f("SIM_FAIL_EFF", 0.5, 0, 1, "1", "effectiveness of a 'slow' (partial) injected motor failure",
       px4=False),
    # sensor failure injection (MAV_CMD_INJECT_FAILURE; hexftc's, PX4 SITL has fixed values)
    _f("SIM_GPS_GLT_M", 50.0, 0, 10000, "m", "jump of an injected GPS glitch (FAILURE_TYPE_WRONG)",
       px4=False),
    _f("SIM_GPS_DRIFT", 0.0, 0, 100, "m/s", "growth of an injected GPS glitch's offset",
       px4=False),
    _f("SIM_GPS_GLT_DIR", 0.0, -360, 360, "deg", "bearing of an injected GPS glitch (cw from "
       "north)", px4=False),
    _f("SIM_ACC_NOISE", 0.5, 0, 100, "m/s^2", "1-sigma of injected accelerometer noise "
       "(FAILURE_TYPE_GARBAGE)", px4=False),
    _f("SIM_GYR_NOISE", 0.05, 0, 10, "rad/s", "1-sigma of injected gyro noise "
       "(FAILURE_TYPE_GARBAGE)", px4=False),
    # --- PX4 parameters that MAVSDK, QGroundControl and MAVProxy read at connect, with PX4's
    # defaults and ranges (PX4 v1.14/1.15 parameter definitions)
    # return mode (navigator rtl_params): how sitl_plant.autopilot flies RTL
    _f("RTL_RETURN_ALT", 60.0, 0, 150, "m", "RTL climbs to at least this height above home "
       "(outside RTL_MIN_DIST)"),
    _f("RTL_DESCEND_ALT", 30.0, 2, 100, "m", "RTL descends to this height above home, "
       "loiters RTL_LAND_DELAY, then lands"),
    _f("RTL_LAND_DELAY", 0.0, -1, 300, "s", "loiter at RTL_DESCEND_ALT this long before "
       "landing; -1: loiter there and do not land"),
    _f("RTL_MIN_DIST", 10.0, 0.5, 100, "m", "within this horizontal distance of home the "
       "return altitude follows the RTL_CONE_ANG cone instead of RTL_RETURN_ALT"),
    _i("RTL_CONE_ANG", 45, 0, 90, "deg", "half angle of the return cone above home "
       "(0: no cone, always RTL_RETURN_ALT)"),
    _i("RTL_TYPE", 0, 0, 0, "", "return type: only 0 (home or closest rally point, direct "
       "path) is flown"),
    # follow target (flight_mode_manager follow_target_params; sitl_plant.follow_target)
    _f("FLW_TGT_HT", 8.0, 8.0, 1000, "m", "follow-target height above home (FLW_TGT_ALT_M 0/1) "
       "or above the target (2)"),
    _f("FLW_TGT_DST", 8.0, 1.0, 1000, "m", "horizontal distance to the followed target"),
    _f("FLW_TGT_FA", 180.0, -180, 180, "deg", "follow angle from the target's course, "
       "clockwise: 0 in front, 90 right, 180 behind"),
    _f("FLW_TGT_RS", 0.1, 0, 1, "", "responsiveness of the target estimate: 0 follows every "
       "measurement, 1 very smooth"),
    _i("FLW_TGT_ALT_M", 0, 0, 2, "", "follow altitude: 0 above home, 1 above terrain (flat: "
       "as 0), 2 above the target"),
    _f("FLW_TGT_MAX_VEL", 5.0, 0, 20, "m/s", "max tangential speed when the follow angle "
       "changes"),
    # geofence (navigator geofence_params)
    _i("GF_ACTION", 2, 0, 5, "", "geofence breach action: 0 none, 1 warning, 2 hold, "
       "3 return, 4 terminate (motors off), 5 land"),
    _f("GF_MAX_HOR_DIST", 0.0, 0, 10000, "m", "horizontal distance from home that breaches "
       "the fence (0: off)"),
    _f("GF_MAX_VER_DIST", 0.0, 0, 10000, "m", "height above home that breaches the fence "
       "(0: off)"),
    # commander: failsafes with no RC and no datalink-loss detection in SITL
    _i("NAV_DLL_ACT", 0, 0, 0, "", "datalink-loss action: only 0 (disabled), the plant "
       "does not detect GCS link loss"),
    _f("COM_DL_LOSS_T", 10.0, 5, 300, "s", "datalink-loss timeout (no effect while "
       "NAV_DLL_ACT = 0)"),
    _i("NAV_RCL_ACT", 2, 0, 6, "", "RC-loss action (no RC in SITL: never triggers)"),
    _i("COM_RCL_EXCEPT", 0, 0, 31, "", "modes exempt from RC-loss failsafe, bitmask (no RC "
       "in SITL)"),
    _i("COM_RC_IN_MODE", 3, 0, 4, "", "manual control source (no sticks in SITL: no effect)"),
    _f("COM_RC_LOSS_T", 0.5, 0, 35, "s", "RC-loss timeout (no RC in SITL)"),
    _i("COM_OBL_RC_ACT", 0, 0, 7, "", "offboard-loss action: 0/1/2 position hold (no "
       "sticks), 3 return, 4 land, 5 hold, 6 terminate, 7 disarm"),
    _i("COM_ARM_WO_GPS", 1, 0, 1, "", "allow arming without GPS (the plant arms whenever "
       "landed)"),
    _i("MAV_SYS_ID", 1, 1, 1, "", "MAVLink system id of the plant (fixed)"),
    _i("MAV_COMP_ID", 1, 1, 1, "", "MAVLink component id of the autopilot (fixed)"),
    _f("NAV_MC_ALT_RAD", 0.8, 0.05, 200, "m", "altitude acceptance radius of mission items"),
    # EKF2: the plant's estimate is truth plus sensor-grade errors, not EKF2 (docs/plant.md);
    # these are reported with PX4's defaults for clients that read them and cannot be changed
    _fixed("EKF2_EN", "INT32", 1, "", "EKF2 enabled (the plant's estimate stands in for it)"),
    _fixed("EKF2_GPS_CTRL", "INT32", 7, "", "GPS aiding mask (lon/lat, alt, 3D velocity)"),
    _fixed("EKF2_HGT_REF", "INT32", 1, "", "height reference (1: GPS)"),
    _fixed("EKF2_BARO_CTRL", "INT32", 1, "", "barometer aiding enabled"),
    _fixed("EKF2_MAG_TYPE", "INT32", 0, "", "magnetometer fusion (0: automatic)"),
    _fixed("EKF2_GPS_DELAY", "REAL32", 110.0, "ms", "GPS measurement delay (the simulated "
           "receiver's latency)"),
    _fixed("EKF2_EV_CTRL", "INT32", 0, "", "external vision aiding (none)"),
    _fixed("EKF2_RNG_CTRL", "INT32", 0, "", "range finder aiding (none)"),
    _fixed("EKF2_OF_CTRL", "INT32", 0, "", "optical flow aiding (none)"),
)


class ParamStore:
    """Named, typed, range-checked parameters, in a stable order (index = MAVLink index)."""

    def __init__(self, specs: tuple[ParamSpec, ...] = PARAM_SPECS):
        self._specs = {s.name: s for s in specs}
        self._order = [s.name for s in specs]
        self._values: dict[str, float] = {s.name: s.default for s in specs}
        self.version = 0  # increments on every successful set
        self._snap: dict[str, float] = {}
        self._snap_version = -1

    def __contains__(self, name: str) -> bool:
        return name in self._specs

    def __len__(self) -> int:
        return len(self._order)

    def names(self) -> list[str]:
        return list(self._order)

    def spec(self, name: str) -> ParamSpec:
        try:
            return self._specs[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def index(self, name: str) -> int:
        self.spec(name)
        return self._order.index(name)

    def type_of(self, name: str) -> str:
        return self.spec(name).type

    def get(self, name: str) -> float:
        return self._values[name]

    def __getitem__(self, name: str) -> float:
        try:
            return self._values[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def set(self, name: str, value) -> float:
        """Set a value; returns the stored value. Raises ParamError (nothing changes)."""
        s = self.spec(name)
        if isinstance(value, bool):
            value = int(value)
        if not isinstance(value, (int, float)):
            raise ParamError(f"{name}: must be a number (got {value!r})")
        v = float(value)
        if not math.isfinite(v):
            raise ParamError(f"{name}: must be finite (got {value!r})")
        if s.type == "INT32":
            if v != int(v):
                raise ParamError(f"{name}: is an integer parameter (got {value!r})")
            v = int(v)
        if s.fixed and v != s.default:
            raise ParamError(f"{name}: fixed at {_fmt(s.default)} (describes the plant, "
                             "not a setting)")
        if not s.min <= v <= s.max:
            raise ParamError(f"{name}: {value!r} out of range [{_fmt(s.min)}, {_fmt(s.max)}] {s.unit}".rstrip())
        self._values[name] = v
        self.version += 1
        return v

    def items(self):
        return [(n, self._values[n]) for n in self._order]

    def snapshot(self) -> dict[str, float]:
        """All values as a dict, rebuilt only after a change (cheap to call every tick)."""
        if self._snap_version != self.version:
            self._snap = dict(self._values)
            self._snap_version = self.version
        return self._snap

    def reset(self, name: str | None = None) -> None:
        for n in ([name] if name else self._order):
            self._values[n] = self.spec(n).default
        self.version += 1


def _fmt(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else str(v)
