"""Plant configuration: wind, disturbances, scheduled motor and sensor faults, physics options.

Everything here is plain validated data. Bad values raise :class:`hexcore.errors.ConfigError`
with the field name, so a CLI or campaign script can show a one-line message.

Wind direction follows the meteorological convention: ``from_direction_deg`` is the
direction the wind blows **from**, clockwise from true north (a 90° wind blows from the east
towards the west, i.e. its NED velocity points west).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hexcore.airframe import CONTROL_RATE_HZ, PHYSICS_RATE_HZ, WIND_MAX_M_S
from hexcore.errors import ConfigError, check_number
from hexcore.sensorfaults import SENSOR_FAULT_KINDS, SENSOR_UNITS

__all__ = [
    "WindConfig",
    "GustConfig",
    "FaultSpec",
    "SensorFaultSpec",
    "SENSOR_UNITS",
    "SENSOR_FAULT_KINDS",
    "EstimateNoise",
    "PlantConfig",
    "DISTURBANCE_PROFILES",
    "FAULT_KINDS",
    "SEED003_DT_S",
    "seed003_turbulence_sigma",
]

#: External disturbance profiles (besides wind): "none", or seed 002's time-varying sinusoid:
#: "seed002" the earlier reconstruction (forces in N, moments ÷100), "seed002-paper" the
#: paper's eq. 4 reading (accelerations on the airframe's own mass and inertia;
#: docs/seed004-002.md).
DISTURBANCE_PROFILES = ("none", "seed002", "seed002-paper")
#: Motor fault kinds: complete failure, partial loss of effectiveness, stuck at its speed.
FAULT_KINDS = ("off", "partial", "stuck")
#: Seed 003 integrates its Gauss-Markov processes with explicit Euler at this step (s).
SEED003_DT_S = 0.01


def seed003_turbulence_sigma(K: float, tau_s: float, dt_s: float = SEED003_DT_S) -> float:
    """Stationary 1-sigma of seed 003's turbulence (eqs. 36-37) as the paper integrates it.

    Eq. 36 is ``dv/dt = -a v + b w`` with ``a = 1/τ``, ``b = K/τ`` and ``w`` "zero-mean,
    unit-covariance white noise". Read literally as continuous white noise of unit spectral
    density the stationary variance would be ``b²/(2a) = K²/(2τ)`` (22 m/s for K = 100,
    τ = 10 s: a hurricane). The paper instead integrates with explicit Euler at
    ``ΔT = 10 ms`` drawing one unit normal per step, ``v[k+1] = (1 - aΔT) v[k] + bΔT w[k]``,
    whose stationary variance is ``(bΔT)² / (1 - (1 - aΔT)²)``. That is the reading used
    here: K = 100, τ = 10 s give σ ≈ 2.24 m/s, the gusty-but-flyable level of its Fig. 7.
    """
    K = check_number("turbulence K", K, 0.0)
    tau_s = check_number("turbulence tau_s", tau_s, 0.0, lo_open=True)
    a = 1.0 / tau_s
    b = K / tau_s
    phi = 1.0 - a * dt_s
    if not -1.0 < phi < 1.0:
        raise ConfigError(f"turbulence tau_s: must exceed {dt_s / 2} s (got {tau_s})")
    return math.sqrt((b * dt_s) ** 2 / (1.0 - phi * phi))


@dataclass(frozen=True)
class GustConfig:
    """Seed 003's extreme operating gust (eqs. 38-40), horizontal, in one direction.

    ``v_g(t) = -Δv sin(3π t'/t_g) (1 - cos(2π t'/t_g))`` for ``0 < t' = t - start_s < t_g``,
    with ``Δv = 0.25 · mean wind`` (eq. 39) and ``t_g = 0.71 Δv + 3.51`` s (eq. 40) unless
    given. The peak (at ``t_g/2``) is ``2Δv``. ``direction_deg`` is the meteorological "from"
    direction of the gust; ``None`` draws it uniformly from the wind generator.
    """

    start_s: float = 5.0
    amplitude_m_s: float | None = None  # Δv; None -> 0.25 * mean speed (eq. 39)
    duration_s: float | None = None  # t_g; None -> 0.71 Δv + 3.51 (eq. 40)
    direction_deg: float | None = None  # None -> random horizontal direction

    def __post_init__(self):
        check_number("gust.start_s", self.start_s, 0.0)
        if self.amplitude_m_s is not None:
            check_number("gust.amplitude_m_s", self.amplitude_m_s, 0.0, 100.0)
        if self.duration_s is not None:
            check_number("gust.duration_s", self.duration_s, 0.0, 3600.0, lo_open=True)
        if self.direction_deg is not None:
            check_number("gust.direction_deg", self.direction_deg, -360.0, 360.0)


@dataclass(frozen=True)
class WindConfig:
    """Mean wind + Gauss-Markov turbulence + optional gust + wandering application point.

    Turbulence is a first-order Gauss-Markov process per NED axis with stationary 1-sigma
    ``turbulence_sigma_m_s`` and correlation time ``turbulence_tau_s``, discretised exactly
    (so its statistics do not depend on the physics step). Use :meth:`seed003` to take the
    paper's ``K_t, τ_t`` (see :func:`seed003_turbulence_sigma` for how its white-noise
    intensity is read). The aerodynamic force's application point wanders around the centre of
    mass as its own Gauss-Markov process per body axis (seed 003 Section II-E) with
    ``application_point_sigma_m`` and ``application_point_tau_s``, so wind also makes moments.
    """

    mean_speed_m_s: float = 0.0
    from_direction_deg: float = 0.0  # meteorological: where it blows from, cw from north
    vertical_m_s: float = 0.0  # mean vertical wind, positive down (NED)
    turbulence_sigma_m_s: float = 0.0
    turbulence_tau_s: float = 10.0
    gust: GustConfig | None = None
    application_point_sigma_m: float = 0.0
    application_point_tau_s: float = 20.0

    def __post_init__(self):
        check_number("wind.mean_speed_m_s", self.mean_speed_m_s, 0.0, WIND_MAX_M_S)
        check_number("wind.from_direction_deg", self.from_direction_deg, -360.0, 360.0)
        check_number("wind.vertical_m_s", self.vertical_m_s, -20.0, 20.0)
        check_number("wind.turbulence_sigma_m_s", self.turbulence_sigma_m_s, 0.0, 30.0)
        check_number("wind.turbulence_tau_s", self.turbulence_tau_s, 0.0, 3600.0, lo_open=True)
        check_number("wind.application_point_sigma_m", self.application_point_sigma_m, 0.0, 5.0)
        check_number("wind.application_point_tau_s", self.application_point_tau_s, 0.0, 3600.0,
                lo_open=True)
        if self.gust is not None and not isinstance(self.gust, GustConfig):
            raise ConfigError("wind.gust: must be a GustConfig or None")

    @classmethod
    def seed003(cls, mean_speed_m_s: float, from_direction_deg: float = 0.0, *,
                K_t: float = 100.0, tau_t_s: float = 10.0, gust: bool | GustConfig = True,
                application_point_sigma_m: float = 0.03,
                application_point_tau_s: float = 20.0) -> WindConfig:
        """Seed 003's wind with its turbulence parameters (K_t = 100, τ_t = 10 s).

        The paper's application point (K_ap = 20, τ_ap = 20 s) wanders ~0.3 m around a
        passenger multirotor several metres across; for a 0.73 m hexarotor we scale it to
        3 cm (about a tenth of the arm), a value the caller may change.
        """
        g = GustConfig() if gust is True else (gust or None)
        return cls(mean_speed_m_s=mean_speed_m_s, from_direction_deg=from_direction_deg,
                   turbulence_sigma_m_s=seed003_turbulence_sigma(K_t, tau_t_s),
                   turbulence_tau_s=tau_t_s, gust=g,
                   application_point_sigma_m=application_point_sigma_m,
                   application_point_tau_s=application_point_tau_s)

    @property
    def mean_N_m_s(self) -> tuple[float, float, float]:
        """Mean wind velocity in NED (where the air moves to)."""
        d = math.radians(self.from_direction_deg)
        s = self.mean_speed_m_s
        return (-s * math.cos(d), -s * math.sin(d), self.vertical_m_s)

    @property
    def enabled(self) -> bool:
        return (self.mean_speed_m_s > 0 or self.vertical_m_s != 0
                or self.turbulence_sigma_m_s > 0 or self.gust is not None
                or self.application_point_sigma_m > 0)


@dataclass(frozen=True)
class FaultSpec:
    """A motor fault scheduled at a simulation time (ground truth, logged when it happens)."""

    motor: int  # 1-based
    at_s: float
    kind: str = "off"  # "off" | "partial" | "stuck"
    effectiveness: float = 0.5  # thrust/torque factor for "partial"

    def __post_init__(self):
        if isinstance(self.motor, bool) or not isinstance(self.motor, int) or self.motor < 1:
            raise ConfigError(f"fault motor: must be a motor number >= 1 (got {self.motor!r})")
        check_number("fault at_s", self.at_s, 0.0)
        if self.kind not in FAULT_KINDS:
            raise ConfigError(f"fault kind: {self.kind!r} unknown (known: {', '.join(FAULT_KINDS)})")
        check_number("fault effectiveness", self.effectiveness, 0.0, 1.0)


@dataclass(frozen=True)
class SensorFaultSpec:
    """A sensor fault scheduled at a simulation time (ground truth, logged when it happens).

    ``unit`` is one of :data:`hexcore.sensorfaults.SENSOR_UNITS`, ``kind`` one of that unit's
    :data:`~hexcore.sensorfaults.SENSOR_FAULT_KINDS` or ``"ok"`` (repair). ``magnitude`` is
    the GPS glitch's jump (m) or the IMU noise's 1-sigma (m/s² for accel, rad/s for gyro);
    ``drift_m_s`` makes a glitch's offset grow by that much per second; ``bearing_deg`` is
    the glitch's direction (clockwise from north).
    """

    unit: str
    at_s: float
    kind: str = "off"
    magnitude: float = 0.0
    drift_m_s: float = 0.0
    bearing_deg: float = 0.0

    def __post_init__(self):
        if self.unit not in SENSOR_UNITS:
            raise ConfigError(f"sensor fault unit: {self.unit!r} unknown "
                              f"(known: {', '.join(SENSOR_UNITS)})")
        check_number("sensor fault at_s", self.at_s, 0.0)
        kinds = (*SENSOR_FAULT_KINDS[self.unit], "ok")
        if self.kind not in kinds:
            raise ConfigError(f"{self.unit} fault kind: {self.kind!r} unknown "
                              f"(known: {', '.join(kinds)})")
        check_number(f"{self.unit} fault magnitude", self.magnitude, 0.0, 1e4)
        check_number(f"{self.unit} fault drift_m_s", self.drift_m_s, 0.0, 100.0)
        check_number(f"{self.unit} fault bearing_deg", self.bearing_deg, -360.0, 360.0)
        if self.kind == "noise" and self.magnitude <= 0:
            raise ConfigError(f"{self.unit} noise fault: give its 1-sigma (> 0)")
        if self.kind == "glitch" and self.magnitude == 0 and self.drift_m_s == 0:
            raise ConfigError("gps glitch: give a jump in metres and/or a drift rate (> 0)")


@dataclass(frozen=True)
class EstimateNoise:
    """Errors of the onboard autopilot's state estimate (truth + these), sensor-grade.

    The autopilot flies on the true state plus first-order Gauss-Markov errors with these
    1-sigma values and correlation times, the level a tuned EKF2 with GPS, baro and a good
    IMU reports on a small multirotor; body rates are the true rates plus the gyro's white
    noise (the rate loop runs on the gyro). ``enabled=False`` gives the autopilot the truth.
    """

    enabled: bool = True
    pos_horizontal_m: float = 0.03
    pos_vertical_m: float = 0.05
    pos_tau_s: float = 2.0
    vel_m_s: float = 0.02
    vel_tau_s: float = 0.5
    tilt_rad: float = math.radians(0.2)
    yaw_rad: float = math.radians(0.8)
    att_tau_s: float = 5.0

    def __post_init__(self):
        for k in ("pos_horizontal_m", "pos_vertical_m", "vel_m_s", "tilt_rad", "yaw_rad"):
            check_number(f"estimate.{k}", getattr(self, k), 0.0, 10.0)
        for k in ("pos_tau_s", "vel_tau_s", "att_tau_s"):
            check_number(f"estimate.{k}", getattr(self, k), 0.0, 3600.0, lo_open=True)


@dataclass(frozen=True)
class PlantConfig:
    """Options of one simulated vehicle. Defaults are the truthful plant.

    ``ideal_actuators`` is the *seed 000 reproduction mode only*: motors follow their command
    instantly, without limits, and may spin backwards (negative thrust). It is off by default
    and every controller is judged with it off.
    """

    physics_rate_hz: float = PHYSICS_RATE_HZ  # the rates the airframe loader checks against
    control_rate_hz: float = CONTROL_RATE_HZ
    home_lat_deg: float = 47.397742  # PX4 SITL's default home (Zurich)
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    wind: WindConfig = field(default_factory=WindConfig)
    disturbance: str = "none"  # "none" | "seed002" | "seed002-paper"
    disturbance_scale: float = 1.0
    sensor_noise: bool = True
    aero: bool = True  # body drag, rotor drag, yaw damping
    gyroscopic: bool = True  # rotor gyroscopic and spin-up reaction torques
    ideal_actuators: bool = False  # seed 000 reproduction only (see class doc)
    faults: tuple[FaultSpec, ...] = ()
    sensor_faults: tuple[SensorFaultSpec, ...] = ()  # GPS/baro/mag/IMU faults at given times
    gps_outages_s: tuple[tuple[float, float], ...] = ()  # (start, end) of fix loss
    rpm_telemetry: bool | None = None  # None -> the airframe's sensors.rpm.enabled
    crash_speed_m_s: float = 2.0  # touchdown faster than this is a crash
    crash_tilt_deg: float = 90.0  # tilting past this, in the air or on touchdown, is a crash
    touchdown_tilt_max_deg: float = 35.0  # a touchdown tilted more than this tips over (crash)
    estimate: EstimateNoise = field(default_factory=EstimateNoise)
    initial_altitude_m: float = 0.0  # > 0 starts in the air, level, motors at hover speed
    initial_yaw_deg: float = 0.0

    def __post_init__(self):
        check_number("physics_rate_hz", self.physics_rate_hz, 10.0, 100000.0)
        check_number("control_rate_hz", self.control_rate_hz, 1.0, 10000.0)
        ratio = self.physics_rate_hz / self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                f"physics_rate_hz ({self.physics_rate_hz}) must be an integer multiple of "
                f"control_rate_hz ({self.control_rate_hz})")
        dt_us = 1e6 / self.physics_rate_hz
        if abs(dt_us - round(dt_us)) > 1e-6:
            raise ConfigError(f"physics_rate_hz: step must be a whole number of µs (got {dt_us} µs)")
        if not -90 <= check_number("home_lat_deg", self.home_lat_deg) <= 90:
            raise ConfigError(f"home_lat_deg: must be in [-90, 90] (got {self.home_lat_deg})")
        if not -180 <= check_number("home_lon_deg", self.home_lon_deg) <= 180:
            raise ConfigError(f"home_lon_deg: must be in [-180, 180] (got {self.home_lon_deg})")
        check_number("home_alt_m", self.home_alt_m, -500.0, 9000.0)
        if not isinstance(self.wind, WindConfig):
            raise ConfigError("wind: must be a WindConfig")
        if self.disturbance not in DISTURBANCE_PROFILES:
            raise ConfigError(f"disturbance: {self.disturbance!r} unknown "
                              f"(known: {', '.join(DISTURBANCE_PROFILES)})")
        check_number("disturbance_scale", self.disturbance_scale, 0.0, 100.0)
        for f in self.faults:
            if not isinstance(f, FaultSpec):
                raise ConfigError(f"faults: expected FaultSpec items (got {f!r})")
        for f in self.sensor_faults:
            if not isinstance(f, SensorFaultSpec):
                raise ConfigError(f"sensor_faults: expected SensorFaultSpec items (got {f!r})")
        for span in self.gps_outages_s:
            if len(span) != 2:
                raise ConfigError(f"gps_outages_s: expected (start, end) pairs (got {span!r})")
            a = check_number("gps outage start", span[0], 0.0)
            b = check_number("gps outage end", span[1], 0.0)
            if b <= a:
                raise ConfigError(f"gps outage: end {b} must be after start {a}")
        check_number("crash_speed_m_s", self.crash_speed_m_s, 0.0, 100.0, lo_open=True)
        check_number("crash_tilt_deg", self.crash_tilt_deg, 10.0, 180.0)
        check_number("touchdown_tilt_max_deg", self.touchdown_tilt_max_deg, 1.0, 180.0)
        if not isinstance(self.estimate, EstimateNoise):
            raise ConfigError("estimate: must be an EstimateNoise")
        check_number("initial_altitude_m", self.initial_altitude_m, 0.0, 10000.0)
        check_number("initial_yaw_deg", self.initial_yaw_deg, -360.0, 360.0)

    @property
    def physics_dt_us(self) -> int:
        return int(round(1e6 / self.physics_rate_hz))

    @property
    def substeps(self) -> int:
        return int(round(self.physics_rate_hz / self.control_rate_hz))

    @property
    def tick_dt_us(self) -> int:
        return self.physics_dt_us * self.substeps
