"""Telemetry for the GCS and API links: message builders and per-link stream scheduling.

Each link has a :class:`StreamSchedule` of message id -> interval in simulation time. The
defaults below are PX4-like rates; ``MAV_CMD_SET_MESSAGE_INTERVAL`` changes them per link
(interval 0 restores the default, -1 stops the stream), ``MAV_CMD_REQUEST_MESSAGE`` sends one
instance now. Rates are in simulation time, as in PX4 SITL: at ``--speed-factor 4`` a 10 Hz
stream arrives 40 times per wall-clock second, which is what a client sees from a vehicle
whose clock runs four times faster.

What is reported: the plant's vehicle state (position, velocity, attitude, rates), which a
real autopilot would report from its estimator; GPS_RAW_INT carries the simulated receiver's
fix (with its noise and latency), not the truth. None of this is ever sent to the companion.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.frames import LocalProjection, euler_from_quat
from hexcore.wire.payload import layout
from sitl_plant.link.mav import PLANT_SYSID, mavlink, px4_custom_mode

__all__ = ["StreamSchedule", "TelemetryBuilder", "DEFAULT_RATES_HZ", "STREAMABLE"]

M = mavlink
S = M  # sensor bit names live in the dialect too

#: Default stream rates (Hz, simulation time) on the GCS and API links.
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_ALTITUDE: 5.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: 5.0,
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 0.0,  # available on request
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 0.0,
    # sensor and estimator messages MAVSDK's telemetry plugin asks for (set_rate_imu,
    # set_rate_scaled_imu, set_rate_odometry, ...): off until requested
    M.MAVLINK_MSG_ID_HIGHRES_IMU: 0.0,
    M.MAVLINK_MSG_ID_SCALED_IMU: 0.0,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE: 0.0,
    M.MAVLINK_MSG_ID_ODOMETRY: 0.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 0.0,
    M.MAVLINK_MSG_ID_RC_CHANNELS: 0.0,  # no RC in SITL: chancount 0 (MAVSDK rc_status)
}
#: Messages that can be streamed or requested on GCS/API links.
STREAMABLE = set(DEFAULT_RATES_HZ) | {M.MAVLINK_MSG_ID_AUTOPILOT_VERSION}
#: Largest interval SET_MESSAGE_INTERVAL accepts (µs): one message an hour.
MAX_INTERVAL_US = 3_600_000_000

_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_PREARM_CHECK
)


class StreamSchedule:
    """Which messages one link streams, and when each is next due (simulation µs)."""

    def __init__(self, rates_hz: dict[int, float] | None = None):
        rates = DEFAULT_RATES_HZ if rates_hz is None else rates_hz
        self.default_us = {mid: _interval_us(hz) for mid, hz in rates.items()}
        self.interval_us = dict(self.default_us)
        self.next_us: dict[int, int] = {mid: 0 for mid in self.interval_us}
        self._next_any = 0  # earliest next_us of any enabled stream (fast path of due())

    def set_interval(self, msgid: int, interval_us: float, now_us: int) -> bool:
        """SET_MESSAGE_INTERVAL semantics: 0 = default, -1 = off, > 0 = that interval.

        The caller has checked the interval (finite, -1, 0 or in (0, MAX_INTERVAL_US])."""
        if msgid not in self.default_us:
            return False
        if interval_us == 0:
            iv = self.default_us[msgid]
        elif interval_us < 0:
            iv = 0
        else:
            iv = max(int(interval_us), 1000)  # at most 1 kHz: one message per physics step
        self.interval_us[msgid] = iv
        self.next_us[msgid] = now_us
        self._next_any = min(self._next_any, now_us)
        return True

    def get_interval(self, msgid: int) -> int:
        """MESSAGE_INTERVAL semantics: -1 off, 0 not available, else µs."""
        if msgid not in self.interval_us:
            return 0
        iv = self.interval_us[msgid]
        return iv if iv > 0 else -1

    def due(self, now_us: int) -> list[int]:
        if now_us < self._next_any:
            return []
        out = []
        nxt_any = now_us + 3_600_000_000
        for mid, iv in self.interval_us.items():
            if iv <= 0:
                continue
            nxt = self.next_us[mid]
            if now_us >= nxt:
                out.append(mid)
                nxt += iv
                # never schedule into the past (after a pause or a big step): re-anchor
                if nxt <= now_us:
                    nxt = now_us + iv
                self.next_us[mid] = nxt
            if nxt < nxt_any:
                nxt_any = nxt
        self._next_any = nxt_any
        return out

    def trigger(self, msgid: int, now_us: int) -> None:
        """Make a stream due now (e.g. HEARTBEAT on a mode change)."""
        if msgid in self.next_us:
            self.next_us[msgid] = now_us
            self._next_any = min(self._next_any, now_us)


def _interval_us(hz: float) -> int:
    return int(round(1e6 / hz)) if hz > 0 else 0


class TelemetryBuilder:
    """Builds telemetry messages from the vehicle's current state.

    ``vehicle`` is a :class:`sitl_plant.vehicle.Vehicle` (or anything with the same API);
    ``frame`` the latest SensorFrame (for the GPS fix and the path target);
    ``start_unix_us`` anchors SYSTEM_TIME.time_unix_usec to simulation time.
    """

    def __init__(self, vehicle, airframe, start_unix_us: int, mav_type: int):
        self.v = vehicle
        self.airframe = airframe
        self.start_unix_us = int(start_unix_us)
        self.mav_type = mav_type
        self.frame = None
        self.last_gps = None
        self._proj: LocalProjection | None = None
        self._home_key = None

    # ------------------------------------------------------------------ state helpers
    def update(self, frame) -> None:
        self.frame = frame
        if frame is not None and frame.gps is not None:
            self.last_gps = frame.gps

    #: a receiver silent for this long (an injected GPS failure) is reported as no fix
    GPS_STALE_US = 1_000_000

    def _gps(self):
        """The last GPS fix, or None once the receiver has been silent for GPS_STALE_US."""
        g = self.last_gps
        if g is None or int(self.v.time_us) - int(g.time_us) > self.GPS_STALE_US:
            return None
        return g

    @property
    def proj(self) -> LocalProjection:
        """The projection of the local frame: centred on its origin (which DO_SET_HOME does
        not move; home is a point in it)."""
        h = getattr(self.v, "origin", None) or self.v.home
        key = (h.lat_deg, h.lon_deg, h.alt_m)
        if key != self._home_key:
            self._proj = LocalProjection(h.lat_deg, h.lon_deg, h.alt_m)
            self._home_key = key
        return self._proj

    @property
    def time_us(self) -> int:
        return int(self.v.time_us)

    @property
    def time_boot_ms(self) -> int:
        return (int(self.v.time_us) // 1000) & 0xFFFFFFFF

    def state(self):
        """(pos_N_m, vel_N_m_s, q_NB, omega_B_rad_s) the autopilot reports: its estimate."""
        est = getattr(self.v, "estimate", None)
        if est is None:
            s = self.v.truth
            return s.pos_N_m, s.vel_N_m_s, s.q_NB, s.omega_B_rad_s
        return est.pos, est.vel, est.q, est.omega

    def base_mode(self) -> int:
        bm = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        main, _ = self.v.mode
        if self.v.armed:
            bm |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if main in (2, 3, 4, 6, 7):  # ALTCTL POSCTL AUTO OFFBOARD STABILIZED
            bm |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if main in (3, 4, 6):
            bm |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if main == 4:
            bm |= M.MAV_MODE_FLAG_AUTO_ENABLED
        return bm

    def system_status(self) -> int:
        if getattr(self.v, "crashed", False):
            return M.MAV_STATE_EMERGENCY
        return M.MAV_STATE_ACTIVE if self.v.armed else M.MAV_STATE_STANDBY

    # ------------------------------------------------------------------ builders
    def build(self, msgid: int):
        fn = _BUILDERS.get(msgid)
        return None if fn is None else fn(self)

    def heartbeat(self):
        main, sub = self.v.mode
        return M.MAVLink_heartbeat_message(
            self.mav_type, M.MAV_AUTOPILOT_PX4, self.base_mode(), px4_custom_mode(main, sub),
            self.system_status(), 3,
        )

    def sys_status(self):
        gps = self._gps()
        present = _SENSORS
        health = _SENSORS
        if gps is None or gps.fix_type < 3:
            health &= ~M.MAV_SYS_STATUS_SENSOR_GPS
        if getattr(self.v, "failed_motors", ()):
            health &= ~M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        # the geofence bit, as PX4: present and enabled while a fence is active, unhealthy
        # while breached (without it MAVProxy reports a breach)
        present |= M.MAV_SYS_STATUS_GEOFENCE
        enabled = present if getattr(self.v, "fence_active", False) else (
            present & ~M.MAV_SYS_STATUS_GEOFENCE)
        health |= M.MAV_SYS_STATUS_GEOFENCE
        if getattr(self.v, "fence_breached", False):
            health &= ~M.MAV_SYS_STATUS_GEOFENCE
        return M.MAVLink_sys_status_message(
            present, enabled, health, 0, 0xFFFF, -1, -1, 0, 0, 0, 0, 0, 0,
        )

    def extended_sys_state(self):
        return M.MAVLink_extended_sys_state_message(
            M.MAV_VTOL_STATE_UNDEFINED, int(self.v.landed_state))

    def home_position(self):
        h = self.v.home
        x, y, z = (float(c) for c in getattr(self.v, "home_N_m", (0.0, 0.0, 0.0)))
        return M.MAVLink_home_position_message(
            int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)), int(round(h.alt_m * 1000)),
            x, y, z, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.time_us,
        )

    def origin_position(self):
        """HOME_POSITION for the companion link: the local frame's origin, which never moves
        (the companion's EKF projects GPS around it; ARCHITECTURE.md)."""
        h = getattr(self.v, "origin", None) or self.v.home
        return M.MAVLink_home_position_message(
            int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)), int(round(h.alt_m * 1000)),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.time_us,
        )

    def _home_down(self) -> float:
        return float(getattr(self.v, "home_N_m", (0.0, 0.0, 0.0))[2])

    def attitude(self):
        _, _, q, w = self.state()
        rpy = euler_from_quat(np.asarray(q, dtype=float))
        return M.MAVLink_attitude_message(
            self.time_boot_ms, float(rpy[0]), float(rpy[1]), float(rpy[2]),
            float(w[0]), float(w[1]), float(w[2]),
        )

    def attitude_quaternion(self):
        _, _, q, w = self.state()
        return M.MAVLink_attitude_quaternion_message(
            self.time_boot_ms, float(q[0]), float(q[1]), float(q[2]), float(q[3]),
            float(w[0]), float(w[1]), float(w[2]), [0.0, 0.0, 0.0, 0.0],
        )

    def global_position_int(self):
        p, v, q, _ = self.state()
        lat, lon, alt = self.proj.to_geodetic(float(p[0]), float(p[1]), float(p[2]))
        yaw = float(euler_from_quat(np.asarray(q, dtype=float))[2])
        hdg = int(round(math.degrees(yaw) * 100)) % 36000
        return M.MAVLink_global_position_int_message(
            self.time_boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round(alt * 1000)), int(round(-(float(p[2]) - self._home_down()) * 1000)),
            _i16(v[0] * 100), _i16(v[1] * 100), _i16(v[2] * 100), hdg,
        )

    def local_position_ned(self):
        p, v, _, _ = self.state()
        return M.MAVLink_local_position_ned_message(
            self.time_boot_ms, float(p[0]), float(p[1]), float(p[2]),
            float(v[0]), float(v[1]), float(v[2]),
        )

    def gps_raw_int(self):
        g = self._gps()
        if g is None:
            return M.MAVLink_gps_raw_int_message(
                self.time_us, M.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, 0xFFFF, 0xFFFF, 0xFFFF, 0xFFFF, 0)
        vn, ve = float(g.vel_N_m_s[0]), float(g.vel_N_m_s[1])
        speed = math.hypot(vn, ve)
        cog = int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000 if speed > 0.2 else 0xFFFF
        return M.MAVLink_gps_raw_int_message(
            int(g.time_us), int(g.fix_type), int(round(g.lat_deg * 1e7)),
            int(round(g.lon_deg * 1e7)), int(round(g.alt_m * 1000)),
            _u16(g.eph_m * 100), _u16(g.epv_m * 100), _u16(speed * 100), cog,
            int(g.satellites), int(round(g.alt_m * 1000)), _u32(g.eph_m * 1000),
            _u32(g.epv_m * 1000), _u32(g.sacc_m_s * 1000), 0, 0,
        )

    def battery_status(self):
        # The plant models no battery: voltage and charge are reported as unknown.
        cells = [0xFFFF] * 10
        return M.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 0x7FFF, cells, -1, -1, -1,
            -1, 0, M.MAV_BATTERY_CHARGE_STATE_UNDEFINED, [0, 0, 0, 0], 0, 0,
        )

    def vfr_hud(self):
        p, v, q, _ = self.state()
        # airspeed needs the wind, which an autopilot without an airspeed sensor estimates;
        # the plant reports the true air-relative speed
        air = np.asarray(v, dtype=float) - np.asarray(self.v.truth.wind_N_m_s, dtype=float)
        yaw = float(euler_from_quat(np.asarray(q, dtype=float))[2])
        hdg = int(round(math.degrees(yaw))) % 360
        alt = self.proj.alt0_m - float(p[2])
        throttle = 0
        fr = self.frame
        if fr is not None and fr.motors is not None and len(fr.motors.command):
            c = np.clip(np.asarray(fr.motors.command, dtype=float), 0.0, 1.0)
            throttle = int(round(100 * float(np.mean(c))))
        return M.MAVLink_vfr_hud_message(
            float(np.linalg.norm(air)), float(math.hypot(v[0], v[1])), hdg, throttle,
            float(alt), float(-v[2]),
        )

    def altitude(self):
        p, _, _, _ = self.state()
        local = -float(p[2])
        amsl = self.proj.alt0_m + local
        rel = -(float(p[2]) - self._home_down())
        # bottom clearance: the ground is flat at the origin's altitude
        return M.MAVLink_altitude_message(self.time_us, amsl, amsl, local, rel, local, local)

    # -- sensors and estimator on request (MAVSDK set_rate_imu / scaled_imu / odometry)
    def _last_imu(self):
        fr = self.frame
        return fr.imu[-1] if fr is not None and fr.imu else None

    def highres_imu(self):
        s = self._last_imu()
        if s is None:
            return None
        fr = self.frame
        a, g = s.accel_B_m_s2, s.gyro_B_rad_s
        mag = fr.mag.field_B_gauss if fr.mag is not None else (0.0, 0.0, 0.0)
        updated = 0x3F | (0x1C0 if fr.mag is not None else 0)
        pa = alt = temp = 0.0
        if fr.baro is not None:
            pa, alt, temp = fr.baro.pressure_hpa, fr.baro.pressure_alt_m, fr.baro.temperature_degc
            updated |= 0x200 | 0x800 | 0x1000
        return M.MAVLink_highres_imu_message(
            int(s.time_us), float(a[0]), float(a[1]), float(a[2]), float(g[0]), float(g[1]),
            float(g[2]), float(mag[0]), float(mag[1]), float(mag[2]), float(pa), 0.0,
            float(alt), float(temp), updated, 0)

    def scaled_imu(self):
        s = self._last_imu()
        if s is None:
            return None
        fr = self.frame
        a = np.asarray(s.accel_B_m_s2) * (1000.0 / 9.80665)  # mG
        g = np.asarray(s.gyro_B_rad_s) * 1000.0  # mrad/s
        m = (np.asarray(fr.mag.field_B_gauss) * 1000.0 if fr.mag is not None
             else np.zeros(3))  # mgauss
        return M.MAVLink_scaled_imu_message(
            self.time_boot_ms, *(_i16(v) for v in a), *(_i16(v) for v in g),
            *(_i16(v) for v in m), 0)

    def scaled_pressure(self):
        fr = self.frame
        b = fr.baro if fr is not None else None
        if b is None:
            return None
        return M.MAVLink_scaled_pressure_message(
            self.time_boot_ms, float(b.pressure_hpa), 0.0, int(round(b.temperature_degc * 100)),
            0)

    def odometry(self):
        p, v, q, w = self.state()
        nan21 = [math.nan] * 21
        return M.MAVLink_odometry_message(
            self.time_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, float(p[0]), float(p[1]),
            float(p[2]), [float(c) for c in q], *_body(q, v), float(w[0]), float(w[1]),
            float(w[2]), nan21, nan21, 0, M.MAV_ESTIMATOR_TYPE_NAIVE, 0)

    def rc_channels(self):
        """No RC receiver in SITL: zero channels, every channel unused, RSSI unknown."""
        return M.MAVLink_rc_channels_message(self.time_boot_ms, 0, *([0xFFFF] * 18), 255)

    def attitude_target(self):
        """The autopilot's attitude, rate and thrust setpoint of the last control step."""
        ctl = getattr(getattr(self.v, "autopilot", None), "controller", None)
        if ctl is None or not getattr(self.v, "armed", False):
            return None
        q = [float(c) for c in ctl.last_q_sp]
        r = [float(c) for c in ctl.last_rate_sp]
        thrust = ctl.last_thrust_N / self.airframe.max_thrust_N
        return M.MAVLink_attitude_target_message(self.time_boot_ms, 0, q, r[0], r[1], r[2],
                                                 float(thrust))

    def system_time(self):
        return M.MAVLink_system_time_message(self.start_unix_us + self.time_us,
                                             self.time_boot_ms)

    def mission_current(self, total: int = 0):
        """MISSION_CURRENT: current item, total and the mission state machine's state."""
        seq = int(getattr(self.v, "mission_current", 0) or 0)
        main, sub = self.v.mode
        if total == 0:
            state = M.MISSION_STATE_NO_MISSION
        elif getattr(self.v, "mission_finished", False):
            state = M.MISSION_STATE_COMPLETE
        elif main == 4 and sub == 4:
            state = M.MISSION_STATE_ACTIVE
        else:
            state = M.MISSION_STATE_NOT_STARTED if seq == 0 else M.MISSION_STATE_PAUSED
        return M.MAVLink_mission_current_message(max(0, min(seq, 0xFFFF)), total, state, 0)

    def orbit_execution_status(self):
        t = self.frame.target if self.frame is not None else None
        if t is None or t.kind != "orbit" or not np.all(np.isfinite(t.orbit_center_N_m)):
            return None
        c = t.orbit_center_N_m
        lat, lon, alt = self.proj.to_geodetic(float(c[0]), float(c[1]), float(c[2]))
        return M.MAVLink_orbit_execution_status_message(
            self.time_us, float(t.orbit_radius_m), M.MAV_FRAME_GLOBAL_INT,
            int(round(lat * 1e7)), int(round(lon * 1e7)), float(alt),
        )

    def actuator_output_status(self):
        return actuator_output_status(self.frame, self.time_us)

    def position_target_local_ned(self):
        return position_target_local_ned(self.frame, self.time_boot_ms)

    def autopilot_version(self):
        caps = (
            M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        )
        # flight_sw_version encodes "1.15.0 dev" the PX4 way (major<<24|minor<<16|patch<<8|type)
        sw = (1 << 24) | (15 << 16) | (0 << 8) | 0
        uid = (0x4845584654430000 | PLANT_SYSID)  # "HEXFTC" + sysid
        return M.MAVLink_autopilot_version_message(
            caps, sw, 0, 0, 0, bytes(8), bytes(8), bytes(8), 0, 0, uid, bytes(18),
        )


ID_AOS = M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS
ID_PTLN = M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED
_AOS = layout(ID_AOS)  # time_usec, active, actuator[32]
_PTLN = layout(ID_PTLN)  # time_boot_ms, x..yaw_rate, type_mask, coordinate_frame
_NAN32 = (math.nan,) * 32


def actuator_output_status(frame, time_us: int) -> tuple[int, bytes]:
    """ACTUATOR_OUTPUT_STATUS (id, payload) from a SensorFrame's MotorOutputs; unused NaN."""
    vals = list(_NAN32)
    active = 0
    if frame is not None and frame.motors is not None:
        cmd = frame.motors.command
        n = min(len(cmd), 32)
        vals[:n] = np.asarray(cmd[:n], dtype=float).tolist()  # plain floats, one call
        if frame.motors.source == "override":
            active = (1 << n) - 1
    return ID_AOS, _AOS.pack(int(time_us), active, *vals)


_IGN_POS = 0x7
_IGN_VEL = 0x38
_IGN_ACC = 0x1C0
_IGN_YAW = 0x400
_IGN_YAW_RATE = 0x800


def position_target_local_ned(frame, time_boot_ms: int) -> tuple[int, bytes]:
    """POSITION_TARGET_LOCAL_NED (id, payload) from a SensorFrame's PathTarget.

    ``type_mask`` marks what is not valid (NaN in the target); acceleration and yaw rate
    are never set.
    """
    t = frame.target if frame is not None else None
    if t is None:
        mask = _IGN_POS | _IGN_VEL | _IGN_ACC | _IGN_YAW | _IGN_YAW_RATE
        return ID_PTLN, _PTLN.pack(int(time_boot_ms), *([0.0] * 11), mask, M.MAV_FRAME_LOCAL_NED)
    p = t.pos_N_m
    v = t.vel_N_m_s
    px, py, pz = float(p[0]), float(p[1]), float(p[2])
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    mask = _IGN_ACC | _IGN_YAW_RATE
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
        mask |= _IGN_POS
        px = py = pz = 0.0
    if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(vz)):
        mask |= _IGN_VEL
        vx = vy = vz = 0.0
    yaw = float(t.yaw_rad)
    if not math.isfinite(yaw):
        mask |= _IGN_YAW
        yaw = 0.0
    return ID_PTLN, _PTLN.pack(int(time_boot_ms), px, py, pz, vx, vy, vz, 0.0, 0.0, 0.0, yaw,
                               0.0, mask, M.MAV_FRAME_LOCAL_NED)


def _body(q, v_N):
    """NED velocity in body FRD (R_NB^T v)."""
    w, x, y, z = (float(c) for c in q)
    vn, ve, vd = (float(c) for c in v_N)
    r = ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
         (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
         (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))
    return tuple(r[0][i] * vn + r[1][i] * ve + r[2][i] * vd for i in range(3))


def _i16(x: float) -> int:
    return int(max(-32768, min(32767, round(float(x)))))


def _u16(x: float) -> int:
    return int(max(0, min(65534, round(float(x)))))


def _u32(x: float) -> int:
    return int(max(0, min(0xFFFFFFFE, round(float(x)))))


_BUILDERS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: TelemetryBuilder.heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: TelemetryBuilder.sys_status,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: TelemetryBuilder.extended_sys_state,
    M.MAVLINK_MSG_ID_HOME_POSITION: TelemetryBuilder.home_position,
    M.MAVLINK_MSG_ID_ATTITUDE: TelemetryBuilder.attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: TelemetryBuilder.attitude_quaternion,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: TelemetryBuilder.global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: TelemetryBuilder.local_position_ned,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: TelemetryBuilder.gps_raw_int,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: TelemetryBuilder.battery_status,
    M.MAVLINK_MSG_ID_VFR_HUD: TelemetryBuilder.vfr_hud,
    M.MAVLINK_MSG_ID_ALTITUDE: TelemetryBuilder.altitude,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: TelemetryBuilder.system_time,
    M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: TelemetryBuilder.orbit_execution_status,
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: TelemetryBuilder.actuator_output_status,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: TelemetryBuilder.position_target_local_ned,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: TelemetryBuilder.autopilot_version,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: TelemetryBuilder.highres_imu,
    M.MAVLINK_MSG_ID_SCALED_IMU: TelemetryBuilder.scaled_imu,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE: TelemetryBuilder.scaled_pressure,
    M.MAVLINK_MSG_ID_ODOMETRY: TelemetryBuilder.odometry,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: TelemetryBuilder.attitude_target,
    M.MAVLINK_MSG_ID_RC_CHANNELS: TelemetryBuilder.rc_channels,
}
