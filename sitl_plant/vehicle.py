"""The plant's Python API: one simulated vehicle, driven by calling :meth:`Vehicle.tick`.

A :class:`Vehicle` holds the truth physics, sensors, wind, faults, the PX4-like autopilot
and the override arbitration. It owns no socket and reads no clock: the MAVLink server
(``sitl_plant/link/``) and the in-process harness drive it tick by tick (see
docs/ARCHITECTURE.md, "The plant's Python API", and docs/plant.md).

Each tick (``tick_dt_s`` = 4 ms by default):

1. scheduled motor and sensor faults due by the tick's start are applied (and logged);
2. the autopilot runs its mode logic and controller on its estimate (truth + sensor-grade
   errors) at the tick's start;
3. arbitration picks the motor commands: stopped when disarmed, else the companion's last
   valid override frame when the override is engaged and fresh, else the autopilot's;
4. the physics advances ``substeps`` RK4 steps with the IMU sampled at its rate;
5. magnetometer, barometer, GPS (with latency) and rpm telemetry are sampled;
6. the returned :class:`hexcore.messages.SensorFrame` carries the sensors (never truth),
   the motor outputs of this tick, the autopilot's current ``PathTarget``, home and flags.

Randomness: one ``numpy.random.SeedSequence(seed)`` spawns independent generators for the
IMU, the other sensors, the wind, the estimate and gust direction, so turning wind on does
not change the sensor noise sequence (common random numbers across campaign variants).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hexcore.airframe import Airframe, check_airframe, load_airframe
from hexcore.errors import ConfigError
from hexcore.frames import LocalProjection, euler_from_quat, quat_from_euler
from hexcore.messages import MOTOR_STOP, Home, MotorOutputs, SensorFrame
from hexcore.wire.motor_command import command_vector_valid, rpm_to_command

from .autopilot import (
    MAV_LANDED_STATE,
    MAV_RESULT,
    MODE,
    SEV_CRITICAL,
    SEV_INFO,
    SEV_WARNING,
    Autopilot,
    CommandResult,
    MissionItem,
)
from .config import (
    FAULT_KINDS,
    SENSOR_FAULT_KINDS,
    SENSOR_UNITS,
    FaultSpec,
    PlantConfig,
    SensorFaultSpec,
)
from .estimate import EstimateModel
from .params import ParamStore
from .physics import IMU_COLS, NOISE_COLS, NOISE_IMU, OUT_EXTRA, Physics
from .sensors import NoiseBlock, SensorSuite

__all__ = ["Vehicle", "PlantConfig", "CommandResult", "TruthState", "PlantEvent", "MissionItem",
           "MAV_RESULT", "MODE", "MAV_LANDED_STATE", "CONTACT_CHATTER_S"]

#: A lift-off that is back on the ground within this time (s) is contact chatter, not a
#: bounce: the physics lets the vehicle off the ground as soon as the net force points up,
#: and a touchdown made with thrust just above the weight leaves it for a few physics steps
#: without rising a millimetre. Such a contact stays one "touchdown" event (its data count
#: the ``chatter``); a longer flight is a "takeoff" and a second "touchdown".
CONTACT_CHATTER_S = 0.05


@dataclass(slots=True)
class TruthState:
    """Ground truth at the end of the last tick (for logs and scoring only): a fresh record
    on every read of :attr:`Vehicle.truth`, whose arrays are copies (the truth log builds one
    at its rate: not frozen, whose ``__init__`` costs several times as much)."""

    time_us: int
    pos_N_m: np.ndarray
    vel_N_m_s: np.ndarray
    q_NB: np.ndarray
    omega_B_rad_s: np.ndarray
    omega_rpm: np.ndarray
    wind_N_m_s: np.ndarray
    motor_command: np.ndarray  # normalised commands applied during the last tick
    override: bool
    on_ground: bool
    crashed: bool
    failed_motors: tuple[int, ...]  # 1-based, any fault kind
    sensor_faults: tuple[tuple[str, str], ...] = ()  # (unit, kind) of each faulty sensor
    gps_offset_N_m: tuple[float, float] = (0.0, 0.0)  # a GPS glitch's offset now (N, E)
    # motor torque model (docs/plant.md, "Motors"), at the end of the last tick
    motor_torque_Nm: np.ndarray | None = None  # τ_m per motor (N m), in [0, τ_max]
    shaft_power_W: float = 0.0  # Σ τ_m ω (W)
    shaft_energy_J: float = 0.0  # ∫ Σ τ_m ω dt since the plant started (J)

    @property
    def euler_rad(self) -> np.ndarray:
        return euler_from_quat(self.q_NB)

    @property
    def altitude_m(self) -> float:
        return float(-self.pos_N_m[2])


@dataclass(frozen=True)
class PlantEvent:
    time_us: int
    kind: str
    data: dict = field(default_factory=dict)

    @property
    def t_s(self) -> float:
        return self.time_us * 1e-6


class Vehicle:
    """One simulated hexarotor (or any airframe): physics + sensors + autopilot + override.

    Parameters
    ----------
    airframe : Airframe, or a built-in name / TOML path for :func:`hexcore.airframe.load_airframe`.
    config : PlantConfig (defaults: truthful physics, sensor noise on, no wind).
    seed : integer seed of every random stream of this vehicle.
    """

    def __init__(self, airframe: Airframe | str | None = None, config: PlantConfig | None = None,
                 seed: int = 0):
        cfg = config if config is not None else PlantConfig()
        if not isinstance(cfg, PlantConfig):
            raise ConfigError("config must be a PlantConfig")
        # the airframe's bounds at this plant's rates (the integrator's and the sensors')
        rates = (cfg.physics_rate_hz, cfg.control_rate_hz)
        if isinstance(airframe, Airframe):
            af = airframe
            check_airframe(af, *rates)
        else:
            af = load_airframe(airframe, physics_rate_hz=rates[0], control_rate_hz=rates[1])
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f"seed must be a non-negative integer (got {seed!r})")
        self.airframe = af
        self.config = cfg
        self.seed = int(seed)
        ss = np.random.SeedSequence(int(seed))
        r_imu, r_sens, r_wind, r_est, r_misc = (np.random.default_rng(s) for s in ss.spawn(5))
        # a sixth, later stream for sensor-fault noise: the first five are unchanged by it
        r_fault = np.random.default_rng(ss.spawn(1)[0])
        self.n = af.n_rotors
        self.substeps = cfg.substeps
        self.physics_dt_us = cfg.physics_dt_us
        self.tick_dt_us = cfg.tick_dt_us
        for f in cfg.faults:
            af.check_motor_numbers([f.motor], "fault motor")
        gust_dir = float(r_misc.uniform(0.0, 2.0 * math.pi))
        self.physics = Physics(
            af, physics_rate_hz=cfg.physics_rate_hz, wind=cfg.wind, gust_direction_rad=gust_dir,
            disturbance=cfg.disturbance, disturbance_scale=cfg.disturbance_scale, aero=cfg.aero,
            gyroscopic=cfg.gyroscopic, ideal_actuators=cfg.ideal_actuators,
            imu_noise=cfg.sensor_noise, crash_speed_m_s=cfg.crash_speed_m_s,
            crash_tilt_deg=cfg.crash_tilt_deg, touchdown_tilt_max_deg=cfg.touchdown_tilt_max_deg)
        imu = af.sensors.imu
        if cfg.sensor_noise:
            self.physics.set_imu_bias(imu.gyro_bias_initial_rad_s * r_imu.standard_normal(3),
                                      imu.accel_bias_initial_m_s2 * r_imu.standard_normal(3))
        self.projection = LocalProjection(cfg.home_lat_deg, cfg.home_lon_deg, cfg.home_alt_m)
        self._home = Home(cfg.home_lat_deg, cfg.home_lon_deg, cfg.home_alt_m)
        self.sensors = SensorSuite(af, r_sens, self.projection, self.physics_dt_us,
                                   noise=cfg.sensor_noise, gps_outages_s=cfg.gps_outages_s,
                                   rpm_enabled=cfg.rpm_telemetry, fault_rng=r_fault)
        turbulent = cfg.wind.turbulence_sigma_m_s > 0 or cfg.wind.application_point_sigma_m > 0
        self._noise = NoiseBlock([(r_imu if cfg.sensor_noise else None, NOISE_IMU),
                                  (r_wind if turbulent else None, NOISE_COLS - NOISE_IMU)],
                                 rows=4096)
        dt_tick = self.tick_dt_us * 1e-6
        gyro_sigma = (imu.gyro_noise_density_rad_s_rthz / math.sqrt(dt_tick)) if cfg.sensor_noise else 0.0
        self.estimator = EstimateModel(cfg.estimate, r_est, dt_tick, gyro_sigma)
        self.params = ParamStore()
        self.autopilot = Autopilot(af, self.params, self.projection, dt_tick)
        self._w_min = float(af.motor.omega_min_rpm)
        self._w_max = float(af.motor.omega_max_rpm)
        # buffers
        self._out = np.empty((self.substeps, self.physics.nx + OUT_EXTRA + IMU_COLS))
        self.time_us = 0
        self._events: list[PlantEvent] = []
        self._statustexts: list[tuple[int, str]] = []
        self._counters = {"ticks": 0, "override_frames": 0, "override_rejected": 0,
                          "override_timeouts": 0, "faults_injected": 0}
        # motor failures reported from outside the physics (report_motor_failures)
        self._reported_failed: tuple[int, ...] = ()
        self._ca_params_version = -1
        # override arbitration
        self._ovr_engaged = False
        self._ovr_cmd = None
        self._ovr_time_us = -1
        self._ovr_engage_us = 0
        self._cmd = np.full(self.n, MOTOR_STOP)
        self._cmd_source = "autopilot"
        # faults
        self._pending_faults = sorted(cfg.faults, key=lambda f: f.at_s)
        self._faults: dict[int, tuple[str, float]] = {}
        self._pending_sensor_faults = sorted(cfg.sensor_faults, key=lambda f: f.at_s)
        self._pending_payloads: list = []  # (at_s, mass_kg, inertia or None): schedule_payload
        # kernel event counters already seen
        self._seen_td = 0
        self._seen_lo = 0
        self._pending_lo_us: int | None = None  # a lift-off not reported yet (chatter test)
        self._last_td_event: PlantEvent | None = None
        self._seen_upset = 0
        self.crashed = False
        self.crash_info: dict | None = None
        self.last_touchdown: dict | None = None
        yaw = math.radians(cfg.initial_yaw_deg)
        q0 = quat_from_euler(0.0, 0.0, yaw)
        if cfg.initial_altitude_m > 0:
            from hexcore.effectiveness import hover_rpm

            w = hover_rpm(af)
            self.physics.reset(pos_N_m=(0.0, 0.0, -cfg.initial_altitude_m), q_NB=q0,
                               omega_rpm=np.full(self.n, w), on_ground=False)
            ap = self.autopilot
            ap.landed = False
            ap.armed = True
            ap._took_off_since_arm = True
            ap.est = self.estimator.estimate(self.physics.x)
            from .trajectory import Hold

            ap.traj = Hold((0.0, 0.0, -cfg.initial_altitude_m), yaw)
            ap.controller.allocator.allocate(np.array([0, 0, 0, af.weight_N]))
            self._cmd = rpm_to_command(np.full(self.n, w), self._w_min, self._w_max)
        else:
            self.physics.reset(q_NB=q0, on_ground=True)
        self._last_frame: SensorFrame | None = None

    # ------------------------------------------------------------------ basics
    @property
    def tick_dt_s(self) -> float:
        return self.tick_dt_us * 1e-6

    @property
    def time_s(self) -> float:
        return self.time_us * 1e-6

    @property
    def home(self) -> Home:
        """Home: where RTL returns and what relative altitudes mean (DO_SET_HOME moves it)."""
        lat, lon, alt = self.autopilot.home_geo
        if (lat, lon, alt) == (self._home.lat_deg, self._home.lon_deg, self._home.alt_m):
            return self._home
        return Home(lat, lon, alt)

    @property
    def origin(self) -> Home:
        """The local frame's origin (where the vehicle started): what SensorFrame.home and
        the companion link carry, and what ``projection`` is centred on. Never moves."""
        return self._home

    @property
    def home_N_m(self) -> tuple[float, float, float]:
        """Home in the local frame (NED metres from the origin)."""
        return self.autopilot.home_ned

    @property
    def mode(self) -> tuple[int, int]:
        return self.autopilot.mode

    @property
    def armed(self) -> bool:
        return self.autopilot.armed

    @property
    def landed_state(self) -> int:
        return self.autopilot.landed_state

    @property
    def mission_current(self) -> int:
        return self.autopilot.mission_current

    @property
    def mission_finished(self) -> bool:
        return self.autopilot.mission_finished

    @property
    def mission_reached(self) -> list[int]:
        """Sequence numbers of mission items reached since the last call."""
        return self.autopilot.pop_mission_reached()

    @property
    def mission_items(self) -> list[MissionItem]:
        return list(self.autopilot.mission)

    @property
    def orbit_state(self):
        """The active orbit (centre, radius signed, speed, yaw_behaviour) or None."""
        return self.autopilot.orbit_params if self.autopilot.mode == MODE.ORBIT else None

    @property
    def estimate(self):
        """The autopilot's state estimate (what PX4 would report in telemetry)."""
        return self.autopilot.est

    @property
    def events(self) -> list[PlantEvent]:
        return self._events

    @property
    def counters(self) -> dict[str, int]:
        c = dict(self._counters)
        c.update(self.autopilot.counters)
        c["motor_commands_rejected"] = self.physics.rejected_commands
        return c

    @property
    def override_engaged(self) -> bool:
        return self._ovr_engaged

    @property
    def override_since_us(self) -> int:
        """Simulation time the current engagement began, -1 while the autopilot flies."""
        return self._ovr_engage_us if self._ovr_engaged else -1

    @property
    def failed_motors(self) -> tuple[int, ...]:
        return tuple(sorted(self._faults))

    @property
    def gps_fix_lost(self) -> bool:
        return self.sensors.gps_fix_lost

    def pop_statustexts(self) -> list[tuple[int, str]]:
        self._collect()
        out, self._statustexts = self._statustexts, []
        return out

    def record_event(self, kind: str, **data) -> None:
        """Log an event from outside the plant (e.g. the link layer's companion_status)."""
        self._events.append(PlantEvent(self.time_us, str(kind), dict(data)))

    def _collect(self) -> None:
        for kind, data in self.autopilot.pop_events():
            self._events.append(PlantEvent(self.time_us, kind, data))
        self._statustexts.extend(self.autopilot.pop_statustexts())

    def _say(self, severity: int, text: str) -> None:
        self._statustexts.append((severity, text))

    # ------------------------------------------------------------------ truth
    def state_copy(self) -> np.ndarray:
        """A copy of the true state vector (sitl_plant.physics's layout: position, velocity,
        q_NB, body rates, rotor speeds): what :attr:`truth` carries of it, in one copy, for a
        per-tick record (hexftc.harness)."""
        return self.physics.x.copy()

    @property
    def motors_overridden(self) -> bool:
        """The last tick's motor commands were the companion's override (``truth.override``)."""
        return self._cmd_source == "override"

    @property
    def truth(self) -> TruthState:
        x = self.physics.x
        sf = self.sensors.faults
        return TruthState(self.time_us, x[0:3].copy(), x[3:6].copy(), x[6:10].copy(),
                          x[10:13].copy(), x[13:].copy(), self.physics.wind_N_m_s.copy(),
                          self._cmd.copy(), self.motors_overridden, self.physics.on_ground,
                          self.crashed, self.failed_motors,
                          tuple((u, f.kind) for u, f in sf.items()),
                          self.sensors.gps_offset_N_m(self.time_us) if sf else (0.0, 0.0),
                          self.physics.motor_torque_Nm.copy(), self.physics.shaft_power_W,
                          self.physics.shaft_energy_J)

    # ------------------------------------------------------------------ commands
    def _wrap(self, res: CommandResult) -> CommandResult:
        self._collect()
        return res

    def arm(self) -> CommandResult:
        if self.crashed:
            return self._wrap(self.autopilot._denied("vehicle crashed: arming refused"))
        return self._wrap(self.autopilot.arm())

    def disarm(self, force: bool = False) -> CommandResult:
        res = self.autopilot.disarm(force=force)
        if res.ok and self._ovr_engaged:
            self._release("override_released", "disarmed")
        return self._wrap(res)

    def takeoff(self, altitude_m: float | None = None) -> CommandResult:
        return self._wrap(self.autopilot.takeoff(altitude_m))

    def land(self) -> CommandResult:
        return self._wrap(self.autopilot.land())

    def return_to_launch(self) -> CommandResult:
        return self._wrap(self.autopilot.return_to_launch())

    def hold(self) -> CommandResult:
        return self._wrap(self.autopilot.hold())

    def goto(self, pos_N_m, yaw_rad: float = float("nan"),
             speed_m_s: float | None = None) -> CommandResult:
        return self._wrap(self.autopilot.goto(pos_N_m, yaw_rad, speed_m_s))

    def orbit(self, center_N_m, radius_m: float, speed_m_s: float,
              yaw_behaviour: int = 0) -> CommandResult:
        return self._wrap(self.autopilot.orbit(center_N_m, radius_m, speed_m_s, yaw_behaviour))

    def set_mission(self, items) -> CommandResult:
        return self._wrap(self.autopilot.set_mission(items))

    def set_mission_current(self, seq: int) -> CommandResult:
        return self._wrap(self.autopilot.set_mission_current(seq))

    def start_mission(self) -> CommandResult:
        return self._wrap(self.autopilot.start_mission())

    def set_offboard_setpoint(self, pos_N_m=None, vel_N_m_s=None, yaw_rad: float = float("nan"),
                              yaw_rate_rad_s: float = float("nan"), acc_N_m_s2=None) -> bool:
        return self.autopilot.set_offboard_setpoint(pos_N_m, vel_N_m_s, yaw_rad, yaw_rate_rad_s,
                                                    acc_N_m_s2)

    def follow_target_update(self, pos_N_m, vel_N_m_s=None) -> None:
        """FOLLOW_TARGET (already validated and in local NED) for the follow-target mode."""
        self.autopilot.follow_target_update(pos_N_m, vel_N_m_s)

    def set_offboard_attitude(self, q_NB, thrust: float,
                              yaw_rate_rad_s: float = float("nan")) -> bool:
        return self.autopilot.set_offboard_attitude(q_NB, thrust, yaw_rate_rad_s)

    def set_offboard_rates(self, rates_B_rad_s, thrust: float) -> bool:
        return self.autopilot.set_offboard_rates(rates_B_rad_s, thrust)

    # mission-protocol stores, home, speed, ROI (PX4 navigator commands)
    def set_geofence(self, fence) -> CommandResult:
        return self._wrap(self.autopilot.set_geofence(fence))

    def set_rally_points(self, points_N_m) -> CommandResult:
        return self._wrap(self.autopilot.set_rally_points(points_N_m))

    def set_home(self, ned=None) -> CommandResult:
        return self._wrap(self.autopilot.set_home(ned))

    def change_speed(self, speed_m_s: float) -> CommandResult:
        return self._wrap(self.autopilot.change_speed(speed_m_s))

    def set_roi(self, ned=None) -> CommandResult:
        return self._wrap(self.autopilot.set_roi(ned))

    def land_start(self) -> CommandResult:
        return self._wrap(self.autopilot.land_start())

    def pause_continue(self, resume: bool) -> CommandResult:
        return self._wrap(self.autopilot.pause_continue(resume))

    def set_fence_enabled(self, enabled: bool) -> CommandResult:
        self.autopilot.fence_enabled = bool(enabled)
        return CommandResult(MAV_RESULT.ACCEPTED)

    @property
    def fence_active(self) -> bool:
        return self.autopilot.fence_active

    @property
    def fence_breached(self) -> bool:
        return self.autopilot.fence_breached

    def set_mode(self, main_mode: int, sub_mode: int = 0) -> CommandResult:
        return self._wrap(self.autopilot.set_mode(main_mode, sub_mode))

    # ------------------------------------------------------------------ override
    def engage_override(self, engage: bool = True) -> CommandResult:
        """Hand the motors to the companion (True) or take them back (False)."""
        if not engage:
            if self._ovr_engaged:
                self._release("override_released", "companion released")
            return CommandResult(MAV_RESULT.ACCEPTED)
        if not self.armed:
            return CommandResult(MAV_RESULT.DENIED, "not armed")
        if self._ovr_engaged:
            return CommandResult(MAV_RESULT.ACCEPTED, "already engaged")
        self._ovr_engaged = True
        self._ovr_engage_us = self.time_us
        self._events.append(PlantEvent(self.time_us, "override_engaged", {}))
        self._say(SEV_WARNING, "Companion override engaged")
        return CommandResult(MAV_RESULT.ACCEPTED)

    def _release(self, kind: str, why: str, **data) -> None:
        self._ovr_engaged = False
        self.autopilot.controller.reset()
        self.autopilot.take_back()
        self._events.append(PlantEvent(self.time_us, kind, {"reason": why, **data}))
        sev = SEV_CRITICAL if kind == "override_timeout" else SEV_INFO
        self._say(sev, f"Companion override {'timed out' if kind == 'override_timeout' else 'released'}: "
                       f"autopilot has the motors ({why})")

    def report_motor_failures(self, failed, source: str = "companion") -> None:
        """Motors a failure detector outside the physics reports failed (the companion's
        ``FTC_FAILED``; the plant never reads its own injected faults for this). With
        ``CA_FAILURE_MODE`` 1 the autopilot's allocation drops the first of them while the
        autopilot flies the motors (PX4's control allocator with its failure detector): after
        an override timeout its mixer no longer counts on a dead motor. Bad numbers are
        ignored; an empty report puts every motor back."""
        failed = tuple(sorted({int(m) for m in failed if 1 <= int(m) <= self.n}))
        if failed != self._reported_failed:
            self._reported_failed = failed
            self.record_event("motor_failure_report", motors=list(failed), source=source)
        self._apply_failure_mode()

    def _apply_failure_mode(self) -> None:
        self._ca_params_version = self.params.version
        want = self._reported_failed[:1] if self.params.get("CA_FAILURE_MODE") == 1 else ()
        ctrl = self.autopilot.state.controller
        if ctrl.failed == want:
            return
        ctrl.set_failed(want)
        self.record_event("allocation", removed=list(want))
        if want:
            self._say(SEV_WARNING, f"Motor {want[0]} failed: removed from the allocation")
        else:
            self._say(SEV_INFO, "Every motor back in the allocation")

    def submit_override(self, command) -> bool:
        """Offer one frame of normalised motor commands. False: rejected (and counted).

        Valid values are [0, 1] and MOTOR_STOP (-1); NaN, ±inf, anything else or a wrong
        length rejects the whole frame (the rule of :mod:`hexcore.wire.motor_command`). A valid frame is the lockstep answer whether or not
        the override is engaged; it moves the motors only while engaged.
        """
        if not command_vector_valid(command, self.n):  # the rule: hexcore.wire.motor_command
            self._counters["override_rejected"] += 1
            return False
        self._ovr_cmd = np.array(command, dtype=float)
        self._ovr_time_us = self.time_us
        self._counters["override_frames"] += 1
        return True

    # ------------------------------------------------------------------ faults
    def inject_motor_failure(self, motor: int, kind: str = "off", effectiveness: float | None = None,
                             check_enabled: bool = False) -> CommandResult:
        """Fail a motor now (ground truth, logged). ``kind="ok"`` repairs it.

        ``effectiveness`` defaults to param SIM_FAIL_EFF for "partial". The MAVLink layer
        passes ``check_enabled=True`` so MAV_CMD_INJECT_FAILURE obeys SYS_FAILURE_EN.
        """
        if check_enabled and int(self.params.get("SYS_FAILURE_EN")) != 1:
            return CommandResult(MAV_RESULT.DENIED, "failure injection disabled (SYS_FAILURE_EN = 0)")
        if isinstance(motor, bool) or not isinstance(motor, (int, np.integer)) or not 1 <= motor <= self.n:
            return CommandResult(MAV_RESULT.DENIED, f"motor {motor!r} out of range 1..{self.n}")
        if kind not in (*FAULT_KINDS, "ok"):
            return CommandResult(MAV_RESULT.UNSUPPORTED, f"fault kind {kind!r} unknown")
        eff = self.params.get("SIM_FAIL_EFF") if effectiveness is None else effectiveness
        try:
            eff = float(eff)
        except (TypeError, ValueError):
            return CommandResult(MAV_RESULT.DENIED, "effectiveness must be a number")
        if not (math.isfinite(eff) and 0.0 <= eff <= 1.0):
            return CommandResult(MAV_RESULT.DENIED, f"effectiveness {eff} outside [0, 1]")
        self._apply_fault(int(motor), kind, eff, "command")
        return CommandResult(MAV_RESULT.ACCEPTED)

    def schedule_motor_failure(self, motor: int, at_s: float, kind: str = "off",
                               effectiveness: float = 0.5) -> None:
        """Fail a motor at a simulation time (raises ConfigError on bad arguments)."""
        f = FaultSpec(motor=motor, at_s=at_s, kind=kind, effectiveness=effectiveness)
        self.airframe.check_motor_numbers([motor], "fault motor")
        self._pending_faults.append(f)
        self._pending_faults.sort(key=lambda f: f.at_s)

    @property
    def sensor_faults(self) -> dict[str, str]:
        """Faulty sensors now: unit -> kind (ground truth)."""
        return {u: f.kind for u, f in self.sensors.faults.items()}

    def inject_sensor_failure(self, unit: str, kind: str = "off", magnitude: float | None = None,
                              drift_m_s: float | None = None, bearing_deg: float | None = None,
                              check_enabled: bool = False) -> CommandResult:
        """Fail a sensor now (ground truth, logged); ``kind="ok"`` repairs it.

        Units and kinds: :data:`hexcore.sensorfaults.SENSOR_FAULT_KINDS`. ``None`` arguments
        take the parameters: a glitch's jump SIM_GPS_GLT_M, drift SIM_GPS_DRIFT, bearing
        SIM_GPS_GLT_DIR; noise SIM_ACC_NOISE / SIM_GYR_NOISE. The MAVLink layer passes
        ``check_enabled=True`` so MAV_CMD_INJECT_FAILURE obeys SYS_FAILURE_EN.
        """
        if check_enabled and int(self.params.get("SYS_FAILURE_EN")) != 1:
            return CommandResult(MAV_RESULT.DENIED, "failure injection disabled (SYS_FAILURE_EN = 0)")
        if unit not in SENSOR_UNITS:
            return CommandResult(MAV_RESULT.UNSUPPORTED, f"sensor {unit!r} not simulated")
        if kind not in (*SENSOR_FAULT_KINDS[unit], "ok"):
            return CommandResult(MAV_RESULT.UNSUPPORTED, f"{unit} fault {kind!r} not simulated "
                                 f"({', '.join(SENSOR_FAULT_KINDS[unit])}, ok)")
        p = self.params.get
        if magnitude is None:
            magnitude = {"glitch": p("SIM_GPS_GLT_M"), "noise": p("SIM_ACC_NOISE") if unit == "accel"
                         else p("SIM_GYR_NOISE")}.get(kind, 0.0)
        if drift_m_s is None:
            drift_m_s = p("SIM_GPS_DRIFT") if kind == "glitch" else 0.0
        if bearing_deg is None:
            bearing_deg = p("SIM_GPS_GLT_DIR") if kind == "glitch" else 0.0
        try:
            spec = SensorFaultSpec(unit, self.time_s, kind, float(magnitude), float(drift_m_s),
                                   float(bearing_deg))
        except (ConfigError, TypeError, ValueError) as e:
            return CommandResult(MAV_RESULT.DENIED, str(e))
        self._apply_sensor_fault(spec, "command")
        return CommandResult(MAV_RESULT.ACCEPTED)

    def schedule_sensor_failure(self, unit: str, at_s: float, kind: str = "off",
                                magnitude: float = 0.0, drift_m_s: float = 0.0,
                                bearing_deg: float = 0.0) -> None:
        """Fail a sensor at a simulation time (raises ConfigError on bad arguments)."""
        self._pending_sensor_faults.append(
            SensorFaultSpec(unit, at_s, kind, magnitude, drift_m_s, bearing_deg))
        self._pending_sensor_faults.sort(key=lambda f: f.at_s)

    def _apply_sensor_fault(self, f: SensorFaultSpec, source: str) -> None:
        self.sensors.set_fault(f.unit, f.kind, self.time_us, f.magnitude, f.drift_m_s,
                               f.bearing_deg)
        data = {"unit": f.unit, "kind": f.kind, "source": source}
        if f.kind == "glitch":
            data.update(jump_m=f.magnitude, drift_m_s=f.drift_m_s, bearing_deg=f.bearing_deg)
        elif f.kind == "noise":
            data["sigma"] = f.magnitude
        if f.kind != "ok":
            self._counters["faults_injected"] += 1
        self._events.append(PlantEvent(self.time_us, "sensor_fault", data))

    def _apply_fault(self, motor: int, kind: str, eff: float, source: str) -> None:
        self.physics.set_fault(motor, kind, eff)
        if kind == "ok":
            self._faults.pop(motor, None)
        else:
            self._faults[motor] = (kind, eff)
            self._counters["faults_injected"] += 1
        data = {"motor": motor, "kind": kind, "source": source,
                "omega_rpm": float(self.physics.omega_rpm[motor - 1])}
        if kind == "partial":
            data["effectiveness"] = eff
        self._events.append(PlantEvent(self.time_us, "fault", data))

    # ------------------------------------------------------------------ payload
    def add_payload(self, mass_kg: float, inertia_B_kg_m2=None) -> CommandResult:
        """Add (or, negative, drop) ``mass_kg`` at the centre of mass now (ground truth,
        logged as a ``mass_change`` event). ``inertia_B_kg_m2`` is the new inertia; None
        scales the current one with the mass ("proportional mass and inertia", seed 002)."""
        ph = self.physics
        m0 = ph.mass_kg
        try:
            m1 = m0 + float(mass_kg)
            I1 = (ph.inertia_B_kg_m2 * (m1 / m0) if inertia_B_kg_m2 is None
                  else np.asarray(inertia_B_kg_m2, float))
            ph.set_mass_properties(m1, I1)
        except (ConfigError, TypeError, ValueError) as e:
            return CommandResult(MAV_RESULT.DENIED, str(e))
        self._events.append(PlantEvent(self.time_us, "mass_change", {
            "added_kg": float(mass_kg), "mass_kg": m1,
            "inertia_kg_m2": [float(v) for v in np.diag(I1)]}))
        return CommandResult(MAV_RESULT.ACCEPTED)

    def schedule_payload(self, at_s: float, mass_kg: float, inertia_B_kg_m2=None) -> None:
        """:meth:`add_payload` at a simulation time."""
        self._pending_payloads.append((float(at_s), mass_kg, inertia_B_kg_m2))
        self._pending_payloads.sort(key=lambda p: p[0])

    # ------------------------------------------------------------------ tick
    def tick(self) -> SensorFrame:
        """Advance one control tick; return the sensors of that tick."""
        t0 = self.time_us
        t_s = t0 * 1e-6
        ph = self.physics
        while self._pending_faults and self._pending_faults[0].at_s <= t_s + 1e-9:
            f = self._pending_faults.pop(0)
            self._apply_fault(f.motor, f.kind, f.effectiveness, "scheduled")
        while self._pending_sensor_faults and self._pending_sensor_faults[0].at_s <= t_s + 1e-9:
            self._apply_sensor_fault(self._pending_sensor_faults.pop(0), "scheduled")
        while self._pending_payloads and self._pending_payloads[0][0] <= t_s + 1e-9:
            _, dm, inertia = self._pending_payloads.pop(0)
            self.add_payload(dm, inertia)
        if self.params.version != self._ca_params_version:
            self._apply_failure_mode()  # CA_FAILURE_MODE may have changed
        est = self.estimator.estimate(ph.x)
        # while a fresh, valid override drives the motors the autopilot keeps its modes and
        # setpoints but does not run its inner loops and mixer (their output would be dropped)
        overriding = (self._ovr_engaged and self._ovr_cmd is not None
                      and self._ovr_time_us >= self._ovr_engage_us - self.tick_dt_us
                      and (t0 - max(self._ovr_time_us, self._ovr_engage_us)) * 1e-6
                      <= self.params.get("COM_OVR_LOSS_T") + 1e-9)
        ap_cmd = self.autopilot.step(t_s, est, drive=not overriding,
                                     motor_cmd=self._ovr_cmd if overriding else None)
        # --- arbitration
        if self._ovr_engaged:
            if not self.autopilot.armed:
                self._release("override_released", "disarmed")
            elif (t0 - max(self._ovr_time_us, self._ovr_engage_us)) * 1e-6 > self.params.get("COM_OVR_LOSS_T") + 1e-9:
                self._counters["override_timeouts"] += 1
                silent_us = t0 - max(self._ovr_time_us, self._ovr_engage_us)
                self._release("override_timeout", "no valid frame for COM_OVR_LOSS_T",
                              silent_ms=silent_us / 1000.0)
        if not self.autopilot.armed:
            cmd = np.full(self.n, MOTOR_STOP)
            src = "autopilot"
        elif self._ovr_engaged and self._ovr_cmd is not None and self._ovr_time_us >= self._ovr_engage_us - self.tick_dt_us:
            cmd = self._ovr_cmd
            src = "override"
        else:
            cmd = ap_cmd
            src = "autopilot"
        self._cmd = cmd
        self._cmd_source = src
        ph.command_normalised(cmd, self._w_min, self._w_max)
        # --- physics
        n = self.substeps
        noise = self._noise.take(n) if self._noise.active else None
        records, imu = ph.advance(n, noise, self._out)
        self.time_us = t0 + self.tick_dt_us
        self._counters["ticks"] += 1
        self._kernel_events()
        # --- sensors
        mag, baro, gps, rpm = self.sensors.sample(t0, records)
        frame = SensorFrame(
            time_us=self.time_us,
            imu=self.sensors.imu_samples(imu),
            mag=mag, baro=baro, gps=gps, rpm=rpm,
            motors=MotorOutputs(self.time_us, cmd.copy(), src),
            target=self.autopilot.path_target(self.time_us),
            home=self._home,
            armed=self.autopilot.armed,
            override_engaged=self._ovr_engaged,
            override_since_us=self.override_since_us,
        )
        self._collect()
        self._last_frame = frame
        return frame

    def run(self, duration_s: float, callback=None) -> SensorFrame | None:
        """Tick for ``duration_s`` of simulation time; ``callback(frame)`` after each tick."""
        n = int(round(duration_s / self.tick_dt_s))
        frame = None
        for _ in range(n):
            frame = self.tick()
            if callback is not None:
                callback(frame)
        return frame

    def _kernel_events(self) -> None:
        ph = self.physics
        if ph.liftoff_count > self._seen_lo:
            self._seen_lo = ph.liftoff_count
            if self._pending_lo_us is not None:  # a second lift-off: the first was real
                self._events.append(PlantEvent(self._pending_lo_us, "takeoff", {}))
            self._pending_lo_us = int(round(ph.liftoff_time_s * 1e6))
        if (self._pending_lo_us is not None
                and self.time_us - self._pending_lo_us > CONTACT_CHATTER_S * 1e6
                and not ph.touchdown_pending):
            self._events.append(PlantEvent(self._pending_lo_us, "takeoff", {}))
            self._pending_lo_us = None
        if ph.upset_count > self._seen_upset:
            self._seen_upset = ph.upset_count
            self._crash(int(round(ph.upset_time_s * 1e6)), "tilt", None)
        rec = ph.touchdown()
        if rec is not None:
            ph.acknowledge_touchdown()
            self._seen_td = ph.touchdown_count
            td = {"speed_m_s": rec.speed_m_s, "v_down_m_s": rec.v_down_m_s,
                  "tilt_deg": math.degrees(rec.tilt_rad), "crash": rec.crash}
            t_us = int(round(rec.time_s * 1e6))
            lo = self._pending_lo_us
            if lo is not None and lo < t_us:  # the lift-off came before this touchdown
                self._pending_lo_us = None
                prev = self._last_td_event
                if (prev is not None and not td["crash"] and prev.time_us <= lo
                        and t_us - lo <= CONTACT_CHATTER_S * 1e6):
                    # off the ground for a few physics steps without rising: one contact
                    prev.data["chatter"] = prev.data.get("chatter", 0) + 1
                    return
                self._events.append(PlantEvent(lo, "takeoff", {}))
            # (a lift-off later in this tick stays pending: it left this touchdown)
            self.last_touchdown = dict(td, t_s=t_us * 1e-6)
            ev = PlantEvent(t_us, "touchdown", td)
            self._last_td_event = ev
            self._events.append(ev)
            if td["crash"]:
                reason = "speed" if td["v_down_m_s"] > self.config.crash_speed_m_s else "tilt"
                self._crash(t_us, reason, td)
                if self.autopilot.armed:
                    self.autopilot.disarm(force=True, reason="crash")

    def _crash(self, t_us: int, reason: str, td: dict | None) -> None:
        if self.crashed:
            if td is not None and self.crash_info is not None and "touchdown_speed_m_s" not in self.crash_info:
                self.crash_info["touchdown_speed_m_s"] = td["speed_m_s"]
                self.crash_info["touchdown_v_down_m_s"] = td["v_down_m_s"]
            return
        x = self.physics.x
        e = np.degrees(euler_from_quat(x[6:10]))
        info = {"reason": reason, "speed_m_s": float(np.linalg.norm(x[3:6])),
                "v_down_m_s": float(x[5]), "tilt_deg": math.degrees(self.physics.tilt_rad),
                "roll_deg": float(e[0]), "pitch_deg": float(e[1]), "yaw_deg": float(e[2]),
                "pos_N_m": [float(v) for v in x[0:3]]}
        if td is not None:
            info.update(speed_m_s=td["speed_m_s"], v_down_m_s=td["v_down_m_s"], tilt_deg=td["tilt_deg"],
                        touchdown_speed_m_s=td["speed_m_s"], touchdown_v_down_m_s=td["v_down_m_s"])
        self.crashed = True
        self.autopilot.crashed = True
        self.crash_info = dict(info, t_s=t_us * 1e-6)
        self._events.append(PlantEvent(t_us, "crash", info))
        self._say(SEV_CRITICAL, f"Crash detected ({reason})")
