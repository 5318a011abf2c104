"""Error-state extended Kalman filter for the companion: the model, and its filterpy backend.

Nominal state, propagated in floats at the IMU rate (1 kHz) by a compiled strapdown kernel:
position ``p_N`` and velocity ``v_N`` (local NED about home, m, m/s), attitude ``q_NB``,
gyro bias ``b_g`` and accelerometer bias ``b_a`` (body FRD) and a barometer offset ``b_baro``.
The filter estimates the 16-element *error* state

    δx = [δp_N (3), δv_N (3), δθ_B (3), δb_g (3), δb_a (3), δb_baro (1), δd_gps (3)]

with the multiplicative attitude error ``q_true = q_nom ⊗ Exp(δθ_B)``. Its covariance is
propagated once per control tick with the tick's mean IMU data (filterpy's
:class:`~filterpy.kalman.ExtendedKalmanFilter` ``predict`` with our F and Q) and corrected by

* GPS position and velocity, each fused against the nominal state at the fix's *time of
  validity* (a short history buffer; the plant's GPS arrives 110 ms late); the receiver's
  slowly wandering position error is a first-order Gauss–Markov state ``d_gps`` (the
  airframe's ``drift_sigma_m``, ``drift_time_constant_s``), so the covariance stays honest:
  absolute position is never known better than that drift;
* barometric altitude (with the offset state; the barometer is the height reference, as in
  PX4's EKF2 by default);
* the magnetometer's body-frame field against the airframe's earth field.

Every update is gated on its normalised innovation squared (NIS) against a χ² quantile; gated
measurements are counted, and a GPS that stays rejected for ``gps_reset_s`` resets position
and velocity to it (the way PX4's EKF2 recovers after a long dropout). After each update the
error is injected into the nominal state and reset to zero.

Nothing here reads a clock or owns I/O; times are simulation microseconds passed in.

Two backends run this one filter (``EkfConfig.backend``, the companion's ``--ekf``):

* ``compiled`` (the default, :class:`companion.estimation.compiled.CompiledEkf`): the same
  arithmetic as numba kernels over preallocated arrays, a few calls per tick;
* ``filterpy`` (:class:`FilterpyEkf`, below): filterpy's
  :class:`~filterpy.kalman.ExtendedKalmanFilter` ``predict``/``update`` with our F, Q, H, R —
  the readable reference, and where a change to the filter starts.

:class:`ErrorStateEkf` holds what both share — noise model, gates, start-up, the GPS logic,
convergence — and builds the backend the configuration names; the backends differ only in
floating-point rounding (tests/companion/test_ekf_backends.py holds them together).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from scipy.stats import chi2

from hexcore.airframe import Airframe
from hexcore.errors import ConfigError
from hexcore.frames import (
    LocalProjection,
    earth_field_N_gauss,
    quat_from_rotvec,
    quat_multiply,
    quat_to_dcm,
    skew,
)
from hexcore.messages import BaroSample, GpsFix, Home, MagSample, SensorFrame

from .kernels import error_transition, propagate_nominal

N_ERR = 19
IP, IV, ITH, IBG, IBA, IBB, IGD = 0, 3, 6, 9, 12, 15, 16
#: ``EkfConfig.backend`` / ``--ekf``: the default first.
EKF_BACKENDS = ("compiled", "filterpy")

__all__ = ["EKF_BACKENDS", "EkfConfig", "ErrorStateEkf", "EstimatorStatus", "FilterpyEkf",
           "N_ERR", "dcm_from_triad"]


@dataclass(frozen=True)
class EkfConfig:
    """Noise and gating settings. ``None`` takes the value from the airframe's sensor specs."""

    gate_probability: float = 0.9999  # χ² quantile of the NIS gate
    gyro_noise_scale: float = 3.0  # process noise inflation over the datasheet densities
    accel_noise_scale: float = 5.0  # (vibration, model errors of the strapdown mean)
    extra_accel_noise_m_s2_rthz: float = 0.05  # unmodelled specific-force noise (aero, lag)
    gps_reset_s: float = 3.0
    history_ticks: int = 96  # ≥ GPS latency / tick (384 ms at 250 Hz)
    init_pos_sigma_m: float = 2.0
    init_vel_sigma_m_s: float = 0.5
    init_tilt_sigma_rad: float = math.radians(2.0)
    init_yaw_sigma_rad: float = math.radians(10.0)
    # the barometer is the height reference (as PX4's EKF2 by default): referenced to the home
    # altitude at start-up, so its offset is known to a decimetre
    init_baro_bias_sigma_m: float = 0.05
    converged_pos_sigma_m: float = 0.5
    converged_vel_sigma_m_s: float = 0.2
    converged_att_sigma_rad: float = math.radians(2.0)
    converged_min_s: float = 2.0
    backend: str = "compiled"  # EKF_BACKENDS: numba kernels, or filterpy (the reference)

    def __post_init__(self):
        if self.backend not in EKF_BACKENDS:
            raise ConfigError(f"--ekf {self.backend!r} unknown (known: {', '.join(EKF_BACKENDS)})")


@dataclass
class EstimatorStatus:
    initialised: bool = False
    converged: bool = False
    counters: dict = field(default_factory=dict)
    last_gps_us: int = -1
    gps_ok: bool = False
    # what navigation health (companion.navhealth) reads, in the frame time of arrival:
    last_gps_rx_us: int = -1  # last GPS message with a 3D fix
    last_gps_pos_fused_us: int = -1  # last GPS position fused (or reset to)
    gps_pos_gated_run: int = 0  # consecutive GPS positions rejected by the NIS gate
    gps_pos_innov_m: float = 0.0  # horizontal size of the last GPS position innovation
    gps_reset_jump_m: float = 0.0  # horizontal jump of the last reset to GPS


def dcm_from_triad(f_B, m_B, m_N) -> np.ndarray:
    """R_NB from the accelerometer's specific force at rest (−g up) and the magnetic field."""
    d_B = -np.asarray(f_B, float)
    d_B = d_B / np.linalg.norm(d_B)
    d_N = np.array([0.0, 0.0, 1.0])
    e_B = np.cross(d_B, m_B)
    e_B /= np.linalg.norm(e_B)
    e_N = np.cross(d_N, m_N)
    e_N /= np.linalg.norm(e_N)
    n_B = np.cross(e_B, d_B)
    n_N = np.cross(e_N, d_N)
    return np.column_stack([n_N, e_N, d_N]) @ np.column_stack([n_B, e_B, d_B]).T


class ErrorStateEkf:
    """Inertial navigation with GPS, baro and magnetometer aiding. See the module docstring.

    ``ErrorStateEkf(af, config)`` builds the backend ``config.backend`` names
    (:data:`EKF_BACKENDS`). Use :meth:`process` once per :class:`~hexcore.messages.SensorFrame`;
    read the estimate from :attr:`pos_N_m`, :attr:`vel_N_m_s`, :attr:`q_NB`,
    :attr:`omega_B_rad_s`, :attr:`accel_B_m_s2` (bias-corrected specific force), the tick means
    :attr:`omega_mean_B_rad_s`, :attr:`accel_mean_B_m_s2`, the covariance :attr:`P` and the
    last normalised innovations :attr:`nis_last`.

    A backend provides the state attributes and :attr:`P`, and the arithmetic hooks
    ``_alloc``, ``_start``, ``_imu_arrays``, ``_propagate``, ``_gated_update``; it may replace
    ``_fuse_mag``, ``_fuse_baro`` and ``_history_at`` with faster equivalents.
    """

    backend = ""

    def __new__(cls, af: Airframe | None = None, config: EkfConfig | None = None):
        # (defaults: copy and pickle call __new__ with the concrete class and no arguments)
        if cls is ErrorStateEkf:
            name = (config or EkfConfig()).backend
            if name == "filterpy":
                cls = FilterpyEkf
            else:
                from .compiled import CompiledEkf

                cls = CompiledEkf
        return object.__new__(cls)

    def __init__(self, af: Airframe, config: EkfConfig | None = None):
        self.af = af
        self.cfg = config or EkfConfig()
        s = af.sensors
        self.g = af.gravity_m_s2
        self.m_N = earth_field_N_gauss(s.mag.field_intensity_gauss, s.mag.inclination_deg,
                                       s.mag.declination_deg)
        c = self.cfg
        self._q_gyro = (c.gyro_noise_scale * s.imu.gyro_noise_density_rad_s_rthz) ** 2
        self._q_accel = ((c.accel_noise_scale * s.imu.accel_noise_density_m_s2_rthz) ** 2
                         + c.extra_accel_noise_m_s2_rthz ** 2)
        self._q_bg = max(s.imu.gyro_bias_random_walk_rad_s2_rthz, 1e-6) ** 2
        self._q_ba = max(s.imu.accel_bias_random_walk_m_s3_rthz, 1e-5) ** 2
        self._q_bb = max(s.baro.bias_random_walk_m_rthz, 1e-4) ** 2
        gh = max(s.gps.horizontal_noise_m, 0.02) ** 2
        gv = max(s.gps.vertical_noise_m, 0.02) ** 2
        self._drift_sigma = max(s.gps.drift_sigma_m, 1e-3)
        self._drift_tau = s.gps.drift_time_constant_s
        self._R_gps_pos = np.diag([gh, gh, gv])
        self._R_gps_vel = np.eye(3) * max(s.gps.velocity_noise_m_s, 0.02) ** 2
        # the GPS measurement matrices' constant parts (position: δp and the drift, its
        # δv·lag block set per fix; velocity: δv), built once instead of per fix
        self._H_gps_pos = np.zeros((3, N_ERR))
        self._H_gps_pos[:, IP:IP + 3] = np.eye(3)
        self._H_gps_pos[:, IGD:IGD + 3] = np.eye(3)
        self._H_gps_vel = np.zeros((3, N_ERR))
        self._H_gps_vel[:, IV:IV + 3] = np.eye(3)  # writable: a read-only array is another
        # signature for the compiled update (a compile mid-flight); nothing writes into it
        self._R_baro = np.array([[max(s.baro.noise_m, 0.02) ** 2]])
        self._R_mag = np.eye(3) * max(s.mag.noise_gauss, 1e-3) ** 2
        p = c.gate_probability
        self._gate = {1: chi2.ppf(p, 1), 3: chi2.ppf(p, 3)}
        self.status = EstimatorStatus(counters={
            "imu_samples": 0, "imu_rejected": 0, "gps_fused": 0, "gps_gated": 0,
            "gps_rejected": 0, "gps_resets": 0, "baro_fused": 0, "baro_gated": 0,
            "baro_rejected": 0, "mag_fused": 0, "mag_gated": 0, "mag_rejected": 0,
            "frames_without_imu": 0,
        })
        self.nis_last: dict[str, float] = {}
        self._proj: LocalProjection | None = None
        self._home_alt_m = 0.0
        self._last_mag: MagSample | None = None
        self._last_imu_us = -1
        self._init_us = -1
        self._gps_reject_since_us = -1
        self._hist_t = np.full(self.cfg.history_ticks, -1, dtype=np.int64)
        self._hist_p = np.zeros((self.cfg.history_ticks, 3))
        self._hist_v = np.zeros((self.cfg.history_ticks, 3))
        self._hist_i = 0
        self.time_us = -1
        self._alloc()

    # ------------------------------------------------------------------ properties
    @property
    def R_NB(self) -> np.ndarray:
        return quat_to_dcm(self.q_NB)

    @property
    def initialised(self) -> bool:
        return self.status.initialised

    def sigma(self) -> dict[str, float]:
        d = np.sqrt(np.diag(self.P))
        return {"pos_m": float(np.max(d[IP:IP + 3])), "vel_m_s": float(np.max(d[IV:IV + 3])),
                "tilt_rad": float(max(d[ITH], d[ITH + 1])), "yaw_rad": float(d[ITH + 2])}

    # ------------------------------------------------------------------ start-up
    def set_home(self, home: Home) -> None:
        if self._proj is None or (self._proj.lat0_deg, self._proj.lon0_deg) != (
                home.lat_deg, home.lon_deg):
            self._proj = LocalProjection(home.lat_deg, home.lon_deg, home.alt_m)
            self._home_alt_m = float(home.alt_m)

    def _try_initialise(self, frame: SensorFrame, f_B: np.ndarray) -> bool:
        if self._last_mag is None or self._proj is None:
            return False
        gps = frame.gps
        if gps is None or gps.fix_type < 3 or not _gps_finite(gps):
            return False
        if abs(np.linalg.norm(f_B) - self.g) > 0.5:  # not at rest: cannot level from gravity
            return False
        R = dcm_from_triad(f_B, self._last_mag.field_B_gauss, self.m_N)
        from hexcore.frames import dcm_to_quat

        self.q_NB = dcm_to_quat(R)
        self.pos_N_m = self._proj.to_ned(gps.lat_deg, gps.lon_deg, gps.alt_m)
        self.vel_N_m_s = np.asarray(gps.vel_N_m_s, float).copy()
        self.bg[:] = 0.0
        self.ba[:] = 0.0
        s = self.af.sensors
        c = self.cfg
        P = np.zeros((N_ERR, N_ERR))
        P[IP:IP + 3, IP:IP + 3] = np.eye(3) * c.init_pos_sigma_m ** 2
        P[IV:IV + 3, IV:IV + 3] = np.eye(3) * c.init_vel_sigma_m_s ** 2
        P[ITH, ITH] = P[ITH + 1, ITH + 1] = c.init_tilt_sigma_rad ** 2
        P[ITH + 2, ITH + 2] = c.init_yaw_sigma_rad ** 2
        P[IBG:IBG + 3, IBG:IBG + 3] = np.eye(3) * max(2 * s.imu.gyro_bias_initial_rad_s,
                                                      1e-3) ** 2
        P[IBA:IBA + 3, IBA:IBA + 3] = np.eye(3) * max(2 * s.imu.accel_bias_initial_m_s2,
                                                      1e-2) ** 2
        P[IBB, IBB] = self.cfg.init_baro_bias_sigma_m ** 2
        P[IGD:IGD + 3, IGD:IGD + 3] = np.eye(3) * self._drift_sigma ** 2
        self.gps_drift = np.zeros(3)
        self._start(P)
        self.b_baro = 0.0
        self._init_us = frame.time_us
        self.status.initialised = True
        self._hist_t[:] = -1
        return True

    # ------------------------------------------------------------------ main entry
    def process(self, frame: SensorFrame) -> bool:
        """Propagate with the frame's IMU samples and fuse its aiding data.

        Returns False (and changes nothing) when the frame carries no usable IMU sample.
        """
        if frame.home is not None:
            self.set_home(frame.home)
        gyro, accel, dts = self._imu_arrays(frame)
        if gyro is None:
            self.status.counters["frames_without_imu"] += 1
            return False
        if frame.mag is not None and _finite(frame.mag.field_B_gauss):
            self._last_mag = frame.mag
        if not self.status.initialised:
            if not self._try_initialise(frame, accel.mean(axis=0)):
                self.time_us = frame.time_us
                self.omega_B_rad_s = gyro[-1].copy()
                self.accel_B_m_s2 = accel[-1].copy()
                return True
            # fall through: propagate this tick and fuse from the next aiding data on
        self._propagate(gyro, accel, dts, frame.time_us)
        if frame.mag is not None:
            self._fuse_mag(frame.mag)
        if frame.baro is not None:
            self._fuse_baro(frame.baro)
        if frame.gps is not None:
            self._fuse_gps(frame.gps, frame.time_us)
        self._update_convergence(frame.time_us)
        return True

    # ------------------------------------------------------------------ delayed fusion
    def _history_at(self, t_us: int):
        """Nominal (p, v) at time t_us (linear interpolation), or None if outside the buffer."""
        ts = self._hist_t
        valid = ts >= 0
        if not np.any(valid):
            return None
        tmin, tmax = ts[valid].min(), ts[valid].max()
        if t_us > tmax:
            return self.pos_N_m.copy(), self.vel_N_m_s.copy(), 0.0
        if t_us < tmin:
            return None
        order = np.argsort(np.where(valid, ts, np.iinfo(np.int64).max))[: int(valid.sum())]
        tt = ts[order]
        j = int(np.searchsorted(tt, t_us))
        if j == 0 or tt[j] == t_us:
            k = order[j]
            return self._hist_p[k].copy(), self._hist_v[k].copy(), (self.time_us - tt[j]) * 1e-6
        k0, k1 = order[j - 1], order[j]
        a = (t_us - tt[j - 1]) / (tt[j] - tt[j - 1])
        p = (1 - a) * self._hist_p[k0] + a * self._hist_p[k1]
        v = (1 - a) * self._hist_v[k0] + a * self._hist_v[k1]
        return p, v, (self.time_us - t_us) * 1e-6

    # ------------------------------------------------------------------ updates
    def _fuse_mag(self, mag: MagSample) -> None:
        m_B = np.asarray(mag.field_B_gauss, float)
        if not _finite(m_B) or not 0.1 < np.linalg.norm(m_B) / np.linalg.norm(self.m_N) < 3:
            self.status.counters["mag_rejected"] += 1
            return
        h = self.R_NB.T @ self.m_N
        H = np.zeros((3, N_ERR))
        H[:, ITH:ITH + 3] = skew(h)
        self._gated_update("mag", m_B - h, H, self._R_mag)

    def _fuse_baro(self, baro: BaroSample) -> None:
        if not math.isfinite(baro.pressure_alt_m):
            self.status.counters["baro_rejected"] += 1
            return
        z = baro.pressure_alt_m - self._home_alt_m
        pred = -self.pos_N_m[2] + self.b_baro
        H = np.zeros((1, N_ERR))
        H[0, IP + 2] = -1.0
        H[0, IBB] = 1.0
        self._gated_update("baro", np.array([z - pred]), H, self._R_baro)

    def _fuse_gps(self, gps: GpsFix, now_us: int) -> None:
        c = self.status.counters
        if gps.fix_type < 3 or not _gps_finite(gps) or self._proj is None:
            c["gps_rejected"] += 1
            return
        hist = self._history_at(gps.time_us)
        if hist is None:
            c["gps_rejected"] += 1  # older than the history buffer
            return
        p_then, v_then, lag_s = hist
        st = self.status
        st.last_gps_rx_us = now_us
        pos = self._proj.to_ned(gps.lat_deg, gps.lon_deg, gps.alt_m)
        Hp = self._H_gps_pos.copy()
        Hp[:, IV:IV + 3] = -lag_s * _EYE3  # δp(then) ≈ δp(now) − δv·lag
        Rp = self._R_gps_pos.copy()
        if math.isfinite(gps.eph_m) and gps.eph_m > 0:
            # eph includes the drift we model as a state: only its excess is white noise
            white = gps.eph_m ** 2 - self._drift_sigma ** 2
            Rp[0, 0] = Rp[1, 1] = max(Rp[0, 0], white)
        reject_long = (self._gps_reject_since_us >= 0 and
                       now_us - self._gps_reject_since_us > self.cfg.gps_reset_s * 1e6)
        if reject_long:
            st.gps_reset_jump_m = float(np.hypot(*(pos - p_then)[:2]))
            self._reset_to_gps(pos, np.asarray(gps.vel_N_m_s, float), p_then, v_then, Rp)
            st.last_gps_pos_fused_us = now_us
            st.gps_pos_gated_run = 0
            return
        y = pos - p_then - self.gps_drift
        st.gps_pos_innov_m = float(np.hypot(y[0], y[1]))
        ok = self._gated_update("gps", y, Hp, Rp)
        if ok:
            st.last_gps_pos_fused_us = now_us
            st.gps_pos_gated_run = 0
        else:
            st.gps_pos_gated_run += 1
        vel = np.asarray(gps.vel_N_m_s, float)
        v_then = self._history_at(gps.time_us)[1]
        okv = self._gated_update("gps", vel - v_then, self._H_gps_vel, self._R_gps_vel)
        if ok or okv:
            self._gps_reject_since_us = -1
            self.status.last_gps_us = gps.time_us
        elif self._gps_reject_since_us < 0:
            self._gps_reject_since_us = now_us

    def _reset_to_gps(self, pos, vel, p_then, v_then, Rp) -> None:
        dp = pos - p_then
        dv = vel - v_then
        self.pos_N_m = self.pos_N_m + dp
        self.vel_N_m_s = self.vel_N_m_s + dv
        self._hist_p += dp
        self._hist_v += dv
        P = self.P
        P[IP:IP + 6, :] = 0.0
        P[:, IP:IP + 6] = 0.0
        P[IP:IP + 3, IP:IP + 3] = Rp
        P[IV:IV + 3, IV:IV + 3] = self._R_gps_vel
        self.status.counters["gps_resets"] += 1
        self._gps_reject_since_us = -1

    def _update_convergence(self, t_us: int) -> None:
        st = self.status
        st.gps_ok = st.last_gps_us >= 0 and t_us - st.last_gps_us < 1_000_000
        if st.converged or self._init_us < 0:
            return
        if (t_us - self._init_us) * 1e-6 < self.cfg.converged_min_s:
            return
        s = self.sigma()
        c = self.cfg
        if (s["pos_m"] < c.converged_pos_sigma_m and s["vel_m_s"] < c.converged_vel_sigma_m_s
                and s["tilt_rad"] < c.converged_att_sigma_rad
                and s["yaw_rad"] < c.converged_att_sigma_rad and st.gps_ok):
            st.converged = True

    # ------------------------------------------------------------------ consistency
    def nees(self, pos_N_m, vel_N_m_s, q_NB) -> float:
        """Normalised estimation error squared of position, velocity and attitude (9 dof)."""
        from hexcore.frames import quat_conjugate, quat_to_rotvec

        e = np.empty(9)
        e[0:3] = np.asarray(pos_N_m) - self.pos_N_m
        e[3:6] = np.asarray(vel_N_m_s) - self.vel_N_m_s
        e[6:9] = quat_to_rotvec(quat_multiply(quat_conjugate(self.q_NB), np.asarray(q_NB, float)))
        return float(e @ np.linalg.solve(self.P[0:9, 0:9], e))


class FilterpyEkf(ErrorStateEkf):
    """The reference backend: filterpy's ``ExtendedKalmanFilter`` with our F, Q, H and R.

    Plain numpy and filterpy, one readable step at a time (≈ 100 µs per measurement update);
    the compiled backend must agree with it to rounding (tests/companion/test_ekf_backends.py).
    """

    backend = "filterpy"

    def _alloc(self) -> None:
        self.kf = ExtendedKalmanFilter(dim_x=N_ERR, dim_z=3)
        self._F = np.eye(N_ERR)
        self._Q = np.zeros((N_ERR, N_ERR))
        self.pos_N_m = np.zeros(3)
        self.vel_N_m_s = np.zeros(3)
        self.q_NB = np.array([1.0, 0.0, 0.0, 0.0])
        self.bg = np.zeros(3)
        self.ba = np.zeros(3)
        self.b_baro = 0.0
        self.gps_drift = np.zeros(3)
        self.omega_B_rad_s = np.zeros(3)
        self.accel_B_m_s2 = np.zeros(3)

    @property
    def P(self) -> np.ndarray:
        return self.kf.P

    def _start(self, P: np.ndarray) -> None:
        self.kf.P = P
        self.kf.x = np.zeros((N_ERR, 1))

    def _imu_arrays(self, frame: SensorFrame):
        imu = frame.imu
        k = len(imu)
        if k == 0:
            return None, None, None
        try:
            t = np.fromiter((s.time_us for s in imu), dtype=np.int64, count=k)
            gyro = np.array([s.gyro_B_rad_s for s in imu], dtype=float)
            accel = np.array([s.accel_B_m_s2 for s in imu], dtype=float)
        except (TypeError, ValueError):  # ragged or non-numeric samples
            self.status.counters["imu_rejected"] += k
            return None, None, None
        if gyro.shape != (k, 3) or accel.shape != (k, 3):
            self.status.counters["imu_rejected"] += k
            return None, None, None
        # keep samples that are finite and strictly newer than everything seen so far
        ok = np.isfinite(gyro).all(axis=1) & np.isfinite(accel).all(axis=1)
        last = self._last_imu_us
        for j in range(k):
            if ok[j]:
                if t[j] <= last:
                    ok[j] = False  # duplicated or out of order
                else:
                    last = t[j]
        n_bad = k - int(ok.sum())
        if n_bad:
            self.status.counters["imu_rejected"] += n_bad
            t, gyro, accel = t[ok], gyro[ok], accel[ok]
            k = len(t)
            if k == 0:
                return None, None, None
        nominal_dt = 1.0 / self.af.sensors.imu.rate_hz
        prev = np.empty(k, dtype=np.int64)
        prev[0] = self._last_imu_us
        prev[1:] = t[:-1]
        dts = (t - prev) * 1e-6
        if self._last_imu_us < 0:
            dts[0] = nominal_dt
        # a gap (lost samples) is integrated at most over a few nominal intervals
        np.clip(dts, 0.0, 5 * nominal_dt, out=dts)
        self._last_imu_us = int(t[-1])
        self.last_imu_time_us = t
        self.status.counters["imu_samples"] += k
        return gyro, accel, dts

    # ------------------------------------------------------------------ prediction
    def _propagate(self, gyro, accel, dts, t_us: int) -> None:
        self._predict(gyro, accel, dts)
        self.time_us = t_us
        self._push_history(t_us)

    def _predict(self, gyro, accel, dts) -> None:
        p, v, q, om, fB, _fN, T = propagate_nominal(self.pos_N_m, self.vel_N_m_s, self.q_NB,
                                                    self.bg, self.ba, gyro, accel, dts, self.g)
        R_mid = quat_to_dcm(quat_multiply(self.q_NB, quat_from_rotvec(0.5 * om * T)))
        self.pos_N_m, self.vel_N_m_s, self.q_NB = p, v, q
        self.omega_B_rad_s = gyro[-1] - self.bg
        self.accel_B_m_s2 = accel[-1] - self.ba
        self.omega_mean_B_rad_s = om
        self.accel_mean_B_m_s2 = fB
        F = self._F
        F[:] = 0.0
        np.fill_diagonal(F, 1.0)
        error_transition(R_mid, om, fB, T, F)
        Q = self._Q
        ga, gg = self._q_accel * T, self._q_gyro * T
        for i in range(3):
            Q[IV + i, IV + i] = ga
            Q[ITH + i, ITH + i] = gg
            Q[IBG + i, IBG + i] = self._q_bg * T
            Q[IBA + i, IBA + i] = self._q_ba * T
        Q[IBB, IBB] = self._q_bb * T
        phi = math.exp(-T / self._drift_tau)
        for i in range(3):
            F[IGD + i, IGD + i] = phi
            Q[IGD + i, IGD + i] = self._drift_sigma ** 2 * (1.0 - phi * phi)
        self.gps_drift *= phi
        self.kf.F = F
        self.kf.Q = Q
        self.kf.predict()

    def _push_history(self, t_us: int) -> None:
        i = self._hist_i
        self._hist_t[i] = t_us
        self._hist_p[i] = self.pos_N_m
        self._hist_v[i] = self.vel_N_m_s
        self._hist_i = (i + 1) % len(self._hist_t)

    # ------------------------------------------------------------------ updates
    def _gated_update(self, name: str, y: np.ndarray, H: np.ndarray, R: np.ndarray,
                      force: bool = False) -> bool:
        P = self.kf.P
        S = H @ P @ H.T + R
        try:
            nis = float(y @ np.linalg.solve(S, y))
        except np.linalg.LinAlgError:
            self.status.counters[f"{name}_rejected"] += 1
            return False
        self.nis_last[name] = nis
        if not force and nis > self._gate[len(y)]:
            self.status.counters[f"{name}_gated"] += 1
            return False
        kf = self.kf
        kf.dim_z = len(y)
        kf.x = np.zeros((N_ERR, 1))
        z = y.reshape(-1, 1)
        kf.update(z, lambda _x: H, lambda _x: np.zeros((len(y), 1)), R=R)
        self._inject(kf.x[:, 0])
        self.status.counters[f"{name}_fused"] += 1
        return True

    def _inject(self, dx: np.ndarray) -> None:
        self.pos_N_m = self.pos_N_m + dx[IP:IP + 3]
        self.vel_N_m_s = self.vel_N_m_s + dx[IV:IV + 3]
        self.q_NB = quat_multiply(self.q_NB, quat_from_rotvec(dx[ITH:ITH + 3]))
        self.bg = self.bg + dx[IBG:IBG + 3]
        self.ba = self.ba + dx[IBA:IBA + 3]
        self.b_baro += float(dx[IBB])
        self.gps_drift = self.gps_drift + dx[IGD:IGD + 3]
        # keep the delayed-fusion history consistent with the corrected trajectory
        self._hist_p += dx[IP:IP + 3]
        self._hist_v += dx[IV:IV + 3]
        self.kf.x = np.zeros((N_ERR, 1))


_EYE3 = np.eye(3)
_EYE3.flags.writeable = False


def _finite(a) -> bool:
    a = np.asarray(a, dtype=float)
    # element by element: a third of np.isfinite(a).all()'s cost on three numbers
    return (a.shape == (3,) and math.isfinite(a[0]) and math.isfinite(a[1])
            and math.isfinite(a[2]))


def _gps_finite(g: GpsFix) -> bool:
    return (math.isfinite(g.lat_deg) and math.isfinite(g.lon_deg) and math.isfinite(g.alt_m)
            and _finite(g.vel_N_m_s) and -90 <= g.lat_deg <= 90 and -180 <= g.lon_deg <= 180)
