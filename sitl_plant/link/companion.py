"""The companion link: sensor frames out, signed actuator overrides in.

Plant -> companion, every control tick, one datagram (docs/ARCHITECTURE.md, "MAVLink surface"):
HIGHRES_IMU per IMU sample (magnetometer and barometer folded into the first sample at or
after their own time, flagged in ``fields_updated``), HIL_GPS when a fix arrives,
ACTUATOR_OUTPUT_STATUS, POSITION_TARGET_LOCAL_NED; at lower rates HEARTBEAT, EXTENDED_SYS_STATE,
HOME_POSITION, SYSTEM_TIME and ORBIT_EXECUTION_STATUS while orbiting. Never ground truth.

Companion -> plant: :class:`OverrideGuard` decides, frame by frame, whether a
SET_ACTUATOR_CONTROL_TARGET may be used: right link, right source (1/191), right target,
group 0, signed (unless signing is off). The values (finite, in ``[0, 1] ∪ {-1}``) are
checked by ``Vehicle.submit_override``, which also counts them; a valid frame moves the
motors only while the override is engaged.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from hexcore.wire.payload import layout
from sitl_plant.link.mav import COMPANION_COMPID, COMPANION_SYSID, PLANT_SYSID, mavlink

__all__ = ["encode_sensor_frame", "OverrideGuard", "IMU_FIELDS", "decode_controls"]

M = mavlink

IMU_FIELDS = {
    "acc": 0x7,
    "gyro": 0x38,
    "mag": 0x1C0,
    "abs_pressure": 0x200,
    "pressure_alt": 0x800,
    "temperature": 0x1000,
}
_ACC_GYRO = IMU_FIELDS["acc"] | IMU_FIELDS["gyro"]
_BARO = IMU_FIELDS["abs_pressure"] | IMU_FIELDS["pressure_alt"] | IMU_FIELDS["temperature"]


ID_HIGHRES_IMU = M.MAVLINK_MSG_ID_HIGHRES_IMU
ID_HIL_GPS = M.MAVLINK_MSG_ID_HIL_GPS
_HIGHRES_IMU = layout(ID_HIGHRES_IMU)  # wire order = declared order
_HIL_GPS = layout(ID_HIL_GPS)  # fix_type moves behind cog on the wire


def encode_sensor_frame(frame) -> list[tuple[int, bytes]]:
    """The (message id, payload) pairs one SensorFrame becomes: HIGHRES_IMU ×n, HIL_GPS.

    Payloads are packed straight into MAVLink wire order with pymavlink's layouts
    (:func:`hexcore.wire.payload.layout`, what the companion reads them with; this runs every
    tick); tests hold them byte for byte against pymavlink's own packing.
    ACTUATOR_OUTPUT_STATUS and POSITION_TARGET_LOCAL_NED are added by the server (they share
    builders with the telemetry links).
    """
    out = []
    imu = frame.imu
    mag = frame.mag
    baro = frame.baro
    mag_at = _attach_index(imu, mag.time_us) if mag is not None else -1
    baro_at = _attach_index(imu, baro.time_us) if baro is not None else -1
    pack = _HIGHRES_IMU.pack
    for i, s in enumerate(imu):
        # the (3,) arrays hexcore.messages declares, as plain floats in one call each
        ax, ay, az = s.accel_B_m_s2.tolist()
        gx, gy, gz = s.gyro_B_rad_s.tolist()
        fields = _ACC_GYRO
        mx = my = mz = 0.0
        p_hpa = alt = temp = 0.0
        if i == mag_at:
            mx, my, mz = mag.field_B_gauss.tolist()
            fields |= IMU_FIELDS["mag"]
        if i == baro_at:
            p_hpa = float(baro.pressure_hpa)
            alt = float(baro.pressure_alt_m)
            temp = float(baro.temperature_degc)
            fields |= _BARO
        out.append((ID_HIGHRES_IMU, pack(int(s.time_us), ax, ay, az, gx, gy, gz, mx, my, mz,
                                         p_hpa, 0.0, alt, temp, fields, 0)))
    gps = frame.gps
    if gps is not None:
        v = gps.vel_N_m_s
        vn, ve, vd = float(v[0]), float(v[1]), float(v[2])
        speed = math.hypot(vn, ve)
        cog = int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000 if speed > 0.2 else 0xFFFF
        out.append((ID_HIL_GPS, _HIL_GPS.pack(
            int(gps.time_us), int(round(gps.lat_deg * 1e7)), int(round(gps.lon_deg * 1e7)),
            int(round(gps.alt_m * 1000)), _u16(gps.eph_m * 100), _u16(gps.epv_m * 100),
            _u16(speed * 100), _i16(vn * 100), _i16(ve * 100), _i16(vd * 100), cog,
            int(gps.fix_type), int(gps.satellites) & 0xFF, 0, 0)))
    return out


def _attach_index(imu, t_us: int) -> int:
    """Index of the first IMU sample at or after ``t_us`` (the last one if none is)."""
    for i, s in enumerate(imu):
        if s.time_us >= t_us:
            return i
    return len(imu) - 1


def _i16(x: float) -> int:
    return int(max(-32768, min(32767, round(float(x)))))


def _u16(x: float) -> int:
    return int(max(0, min(65534, round(float(x)))))


def decode_controls(msg, n_motors: int) -> np.ndarray:
    """The first ``n_motors`` controls of a SET_ACTUATOR_CONTROL_TARGET as a float array."""
    return np.array(msg.controls[:n_motors], dtype=float)


class OverrideGuard:
    """Per-frame checks for SET_ACTUATOR_CONTROL_TARGET on the companion link.

    The signature itself is checked by the link's SigningGuard before a frame gets here;
    this class checks what the frame says. ``check(msg)`` returns ``None`` if the frame may be
    used (as a lockstep answer, and for the motors when engaged), else the reason, counted.
    """

    def __init__(self, n_motors: int):
        self.n_motors = int(n_motors)
        self.counters: Counter = Counter()

    def check(self, msg) -> str | None:
        if msg.get_srcSystem() != COMPANION_SYSID or msg.get_srcComponent() != COMPANION_COMPID:
            return self._reject("wrong_source")
        if msg.target_system not in (0, PLANT_SYSID) or msg.target_component not in (
            0, M.MAV_COMP_ID_AUTOPILOT1
        ):
            return self._reject("wrong_target")
        if msg.group_mlx != 0:
            return self._reject("wrong_group")
        return None

    def _reject(self, reason: str) -> str:
        self.counters[reason] += 1
        return reason
