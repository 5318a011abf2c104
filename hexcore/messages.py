"""Plain data exchanged between the plant and the companion, independent of MAVLink.

The plant's sensor models produce these; the companion's loop consumes them. Over UDP the
MAVLink adapters on both sides convert them to and from messages (see docs/ARCHITECTURE.md
for the mapping); in process they are passed directly, so the same companion loop object runs
in both settings. Nothing here carries ground truth.

Times are simulation time in microseconds since the plant started (``time_us``), as in
MAVLink's ``time_usec`` fields. Arrays are numpy float arrays; units are in the names.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# MOTOR_STOP (-1, "ESC commanded to 0 rpm"), re-exported for the plain data below; it, the
# command <-> rpm map and the validity rule live in hexcore.wire.motor_command.
from hexcore.wire.motor_command import MOTOR_STOP  # noqa: F401


@dataclass(slots=True)
class ImuSample:
    time_us: int
    gyro_B_rad_s: np.ndarray  # (3,) angular rate, FRD, averaged over the sample interval
    accel_B_m_s2: np.ndarray  # (3,) specific force (what an accelerometer reads), FRD


@dataclass(slots=True)
class MagSample:
    time_us: int
    field_B_gauss: np.ndarray  # (3,)


@dataclass(slots=True)
class BaroSample:
    time_us: int
    pressure_alt_m: float  # barometric altitude above mean sea level
    pressure_hpa: float
    temperature_degc: float


@dataclass(slots=True)
class GpsFix:
    time_us: int  # time of validity (when the receiver measured it), not time of arrival
    fix_type: int  # MAVLink GPS_FIX_TYPE: 0/1 no fix, 2 2D, 3 3D
    lat_deg: float
    lon_deg: float
    alt_m: float  # above mean sea level
    vel_N_m_s: np.ndarray  # (3,) NED velocity
    eph_m: float  # horizontal position accuracy (1-sigma)
    epv_m: float
    sacc_m_s: float  # speed accuracy
    satellites: int


@dataclass(slots=True)
class RpmSample:
    time_us: int
    omega_rpm: np.ndarray  # (n,) measured rotor speeds (only when the airframe enables it)


@dataclass(slots=True)
class MotorOutputs:
    """What the plant is commanding its ESCs right now (from its mixer or the override)."""

    time_us: int
    command: np.ndarray  # (n,) normalised: [0, 1] → [omega_min, omega_max], MOTOR_STOP = stopped
    source: str = "autopilot"  # "autopilot" | "override"


_NAN3 = np.full(3, np.nan)
_NAN3.flags.writeable = False  # shared by every target that has no such vector: read-only


def _no_vector() -> np.ndarray:
    return _NAN3


@dataclass(slots=True)
class PathTarget:
    """What the autopilot is flying, so the companion can keep following it after a failure.

    ``kind`` is one of "idle", "takeoff", "hold", "position", "velocity", "orbit", "mission",
    "land", "rtl". Positions are local NED relative to home (m).
    """

    time_us: int
    kind: str
    pos_N_m: np.ndarray = field(default_factory=_no_vector)  # NaN (read-only) when unset
    vel_N_m_s: np.ndarray = field(default_factory=_no_vector)
    yaw_rad: float = float("nan")
    orbit_center_N_m: np.ndarray = field(default_factory=_no_vector)
    orbit_radius_m: float = float("nan")  # > 0 clockwise seen from above, < 0 counter-clockwise
    orbit_speed_m_s: float = float("nan")
    mission_seq: int = -1


@dataclass(slots=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(slots=True)
class SensorFrame:
    """Everything the companion receives for one control tick (250 Hz by default)."""

    time_us: int
    imu: list[ImuSample]  # every IMU sample since the previous frame, oldest first (≥ 1)
    mag: MagSample | None = None
    baro: BaroSample | None = None
    gps: GpsFix | None = None
    rpm: RpmSample | None = None
    motors: MotorOutputs | None = None
    target: PathTarget | None = None
    home: Home | None = None
    armed: bool = False
    override_engaged: bool = False  # the plant's arbitration state at the end of the tick
    override_since_us: int = -1  # when the current engagement began (sim µs), -1 not engaged


@dataclass(slots=True)
class OverrideCommand:
    """The companion's answer for one tick.

    ``command`` uses the same normalisation as :class:`MotorOutputs`. ``engage`` asks the plant
    to hand the motors to the companion (MAV_CMD_DO_SET_ACTUATOR-style engagement command over
    MAVLink); ``release`` hands them back. A command with ``engage`` False and override not
    engaged is a pure lockstep answer and moves no motor.
    """

    time_us: int  # the SensorFrame.time_us this answers
    command: np.ndarray | None = None  # (n,)
    engage: bool = False
    release: bool = False


@dataclass(slots=True)
class CompanionStatus:
    """Periodic status the companion reports (and the plant forwards to GCS/API links)."""

    time_us: int
    state: str  # "converging" | "monitoring" | "overriding" | "landing" | "link-lost"
    failed_motors: tuple[int, ...] = ()
    detection_time_us: int = -1
    failure_class: str = ""  # full | yaw-relaxed | boundary | uncontrollable
    strategy: str = ""
    saturation: float = 0.0  # fraction of motors at a limit, 0..1
    text: str = ""
    nav: str = "ok"  # navigation health: ok | gps-lost | gps-rejected | degraded
