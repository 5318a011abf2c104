"""Motor-failure detection and isolation from the IMU stream, without rpm telemetry.

Model-based residual (the design model is the airframe's effectiveness matrix):

* The plant reports the normalised commands it applies (``SensorFrame.motors``). A first-order
  lag (the airframe's ``time_constant_s``) turns them into predicted rotor speeds at the IMU
  sample rate; ``u = ω²`` (rpm²) per sample interval.
* Angular momentum balance between two consecutive ticks. The mean gyro over tick k, ω̄_k, is
  the mean of the 4 IMU samples; ``J (ω̄_k − ω̄_{k−1})`` equals the torque impulse weighted by a
  triangle over the two ticks, so the rotational residual of tick k is::

      r_rot = J (ω̄_k − ω̄_{k−1}) − Σ_j w_j Δt_j (B_rot e∘u_j − ω_j × J ω_j)     [N·m·s]

  and the thrust residual ``r_T = (−m f̄_z − Σ kF e∘ū) Δt`` (specific force along body z).
* A motor i losing a fraction η of its modelled effect leaves ``r ≈ −η · s_i`` where the
  signature s_i is its column of [B_rot; kF] times its impulse ``Σ w Δt e_i u_i`` in the window.
* Sliding windows of K ticks (K in ``windows``) sum the residuals; a slowly adapted
  disturbance estimate (aerodynamic and unmodelled torques, frozen while a test is active) is
  removed. For each motor the generalised likelihood ratio of "loss of motor i" against "no
  fault" with a Gaussian residual of covariance Σ_K is ``g_i = (s̃_i·z̃)² / (s̃_i·s̃_i)`` for a
  positive loss estimate ``η̂_i = (s̃_i·z̃)/(s̃_i·s̃_i)`` (tilde: whitened by Σ_K). Σ_K is the
  sensor noise (gyro noise enters through the window's two end points only; the accelerometer
  noise grows with √K) plus a model-mismatch floor that grows with K.
* An alarm needs the best g above ``threshold``, a loss estimate of at least ``eta_min``, and
  the best hypothesis clearly ahead of the second (``isolation_ratio``): the isolated motor is
  the best-fitting column. Its modelled effectiveness is then cut to ``1 − η̂`` and tracked
  for ``track_s``: a complete failure (the rotor spinning down through the lag) drives it below
  ``complete_below`` and the motor is declared failed (effectiveness 0); a partial loss settles.
  From then on the model lets a failed rotor spin down through the lag from the speed its last
  effectiveness estimate implies (the physical rotor keeps pushing for tens of milliseconds), so
  the spin-down is not mistaken for a second failure.
* A second failure is found the same way: failed motors drop out of the model and of the
  hypothesis bank (their signature is zero), as do motors deliberately stopped.
* A failed motor is probed for restoration (a motor that comes back, as PX4's failure
  injection "motor ok" makes it): every ``probe_period_s`` the companion commands it to
  ``probe_rpm_fraction`` of its top speed for ``probe_s`` (:meth:`FailureDetector.probe_command`).
  A shadow lag model spins it up from the applied command as if it worked, which gives its
  signature s_p over the probe and the spin-down after it; the residual summed over that
  window is tested against s_p alone: a working motor leaves r ≈ +s_p's effect (a loss
  estimate near −1), a dead one leaves nothing. A gain of at least ``restore_eta`` of the
  modelled effect, above the threshold and explaining the residual (misfit), puts the motor
  back (``Detection.kind`` "restored"). A dead rotor feels nothing of a probe; a restored one
  pushes for ``probe_s`` with about half its hover thrust before it is believed.
* With rpm telemetry (``SensorFrame.rpm``) a motor whose measured speed falls more than 20 %
  (and 200 rpm) below its predicted speed on two consecutive samples is declared failed at once.
  This sees rotors that stop, not propellers that lose thrust at normal speed (partial losses
  stay with the IMU path).

Pure maths: no I/O, no clock; times are simulation microseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hexcore.airframe import Airframe
from hexcore.effectiveness import hover_effectiveness
from hexcore.esc import lag_step
from hexcore.jit import njit
from hexcore.wire.motor_command import command_to_rpm, command_to_rpm_scalar, rpm_to_command

__all__ = ["DetectorConfig", "Detection", "FailureDetector", "MotorModel", "commands_to_rpm",
           "glr_bank"]


@njit
def glr_bank(r_ring, sig_ring, head, filled, windows, dist, sd_table, g_best, eta_best):
    """Best GLR statistic and loss estimate per motor over the sliding windows, written into
    ``g_best`` and ``eta_best`` (n each; 0 where no window shows a loss).

    ``r_ring`` (Kmax, 4) residuals and ``sig_ring`` (Kmax, 4, n) signatures, newest at
    ``head − 1``; ``sd_table[K − 1]`` the 1σ of a K-tick window sum per row. For each window K
    the loss estimate of motor i is η = (s̃ᵢ·z̃)/(s̃ᵢ·s̃ᵢ) and the statistic g = (s̃ᵢ·z̃)²/(s̃ᵢ·s̃ᵢ)
    for η > 0 (a loss), else 0; the window with the largest g wins.
    """
    kmax = r_ring.shape[0]
    n = sig_ring.shape[2]
    for i in range(n):
        g_best[i] = 0.0
        eta_best[i] = 0.0
    for wi in range(windows.shape[0]):
        K = windows[wi]
        if K > filled:
            break
        z = np.zeros(4)
        s = np.zeros((4, n))
        for j in range(K):
            idx = (head - 1 - j) % kmax
            for row in range(4):
                z[row] += r_ring[idx, row] - dist[row]
                for i in range(n):
                    s[row, i] += sig_ring[idx, row, i]
        for i in range(n):
            num = 0.0
            den = 0.0
            for row in range(4):
                sd = sd_table[K - 1, row]
                st = s[row, i] / sd
                num += st * z[row] / sd
                den += st * st
            if den > 1e-12:
                eta = num / den
                g = num * num / den if eta > 0.0 else 0.0
                if g > g_best[i]:
                    g_best[i] = g
                    eta_best[i] = eta


@njit
def motor_step(omega_rpm, omega_cmd_rpm, dts, tau_s, eff, km, jc, taumax, brake):
    """The rotors' torque-limited speed loop (:func:`hexcore.esc.lag_step`) over the sample
    intervals: (mean ω² per interval (k, n), ω at the end, mean ω over the tick)."""
    k = dts.shape[0]
    n = omega_rpm.shape[0]
    u = np.empty((k, n))
    w = omega_rpm.copy()
    wsum = np.zeros(n)
    T = 0.0
    for j in range(k):
        for i in range(n):
            w1, uu, wm = lag_step(w[i], omega_cmd_rpm[i], dts[j], tau_s, eff[i], km[i], jc,
                                  taumax, brake)
            u[j, i] = uu
            wsum[i] += wm * dts[j]
            w[i] = w1
        T += dts[j]
    if T <= 0.0:
        T = 1e-9
    for i in range(n):
        wsum[i] /= T
    return u, w, wsum


@njit
def tick_residual(prev_ue, prev_dts, ue, dts, prev_gyro, gyro, f_z, B_rot, kf, J, m, Jr,
                  yaw_signs, wbar, prev_wbar):
    """Residual r (4: torque impulse N·m·s, thrust impulse N·s) of one tick and the loss
    signatures (4, n); see the module docstring. ``wbar`` mean rotor speeds in rad/s."""
    kp = prev_dts.shape[0]
    k = dts.shape[0]
    n = ue.shape[1]
    imp = np.zeros(n)
    T_w = 0.0
    for j in range(kp):
        wdt = (j + 0.5) / kp * prev_dts[j]
        T_w += wdt
        for i in range(n):
            imp[i] += wdt * prev_ue[j, i]
    for j in range(k):
        wdt = (1.0 - (j + 0.5) / k) * dts[j]
        T_w += wdt
        for i in range(n):
            imp[i] += wdt * ue[j, i]
    om = 0.5 * (gyro + prev_gyro)
    Jom = J @ om
    gt = np.empty(3)
    gt[0] = (om[1] * Jom[2] - om[2] * Jom[1]) * T_w
    gt[1] = (om[2] * Jom[0] - om[0] * Jom[2]) * T_w
    gt[2] = (om[0] * Jom[1] - om[1] * Jom[0]) * T_w
    dJ = J @ (gyro - prev_gyro)
    r = np.empty(4)
    sig = np.empty((4, n))
    for a in range(3):
        acc = 0.0
        for i in range(n):
            acc += B_rot[a, i] * imp[i]
            sig[a, i] = -B_rot[a, i] * imp[i]
        r[a] = dJ[a] - (acc - gt[a])
    if Jr > 0.0:
        hz = 0.0
        dw = 0.0
        for i in range(n):
            hz += yaw_signs[i] * 0.5 * (wbar[i] + prev_wbar[i])
            dw += yaw_signs[i] * (wbar[i] - prev_wbar[i])
        hz *= -Jr
        r[0] -= -om[1] * hz * T_w  # −ω × (0, 0, hz) = (−ω_y hz, ω_x hz, 0)
        r[1] -= om[0] * hz * T_w
        r[2] -= Jr * dw
    T_dt = 0.0
    T_pred = 0.0
    for j in range(k):
        T_dt += dts[j]
    for i in range(n):
        su = 0.0
        for j in range(k):
            su += dts[j] * ue[j, i]
        sig[3, i] = -kf[i] * su
        T_pred += kf[i] * su
    T_pred /= T_dt
    r[3] = (-m * f_z - T_pred) * T_dt
    return r, sig, T_pred


@njit
def tick_front(command, lo_rpm, hi_rpm, dead, omega_rpm, start, dts, tau_s, eff, km, jc, taumax,
               brake, model_eff, shadow_on, shadow_rpm, rpm2rad, has_prev, prev_ue, prev_dts,
               prev_gyro, gyro, f_z, B_rot, kf, J, m, Jr, yaw_signs, prev_wbar,
               w_cmd, ue, omega_end, mean_rpm, shadow_u, shadow_end, wbar, r, sig, scalars):
    """The model side of one tick in one call: the applied commands as speeds
    (:func:`hexcore.wire.motor_command.command_to_rpm_scalar`; dead motors commanded 0), the
    rotors through :func:`motor_step`, ω² scaled by the modelled effectiveness, and (with
    ``shadow_on``) the failed motors' shadow speeds were they working; ``start``: the rotors
    start at the commanded speeds instead of ``omega_rpm`` (:meth:`MotorModel.step`); with
    ``has_prev`` (the previous tick's ``prev_*``) the tick's :func:`tick_residual` too.

    The results go into the arrays after ``prev_wbar`` (allocated once by the caller: numba
    boxes every returned array, ~0.3 µs each): ``w_cmd`` (n), ``ue`` (k, n), ``omega_end``,
    ``mean_rpm`` (n), ``shadow_u`` (k, n; only with ``shadow_on``), ``shadow_end``, ``wbar``
    (n, rad/s), ``r`` (4), ``sig`` (4, n), ``scalars`` [T_dt, T_pred]. ``omega_end`` may be
    ``omega_rpm`` and ``shadow_end`` ``shadow_rpm`` (they are read before written). Returns
    ``ok``: False (a non-finite command) writes nothing but ``w_cmd`` — the motor model's
    and the shadow's speeds stay as they were — and without ``has_prev`` r, sig and T_pred
    are zero. Arithmetic and order as the separate steps it replaces (bit for bit)."""
    n = command.shape[0]
    k = dts.shape[0]
    w_applied = np.empty(n)
    ok = True
    for i in range(n):
        if not np.isfinite(command[i]):
            ok = False
        w_applied[i] = command_to_rpm_scalar(command[i], lo_rpm, hi_rpm)
        w_cmd[i] = 0.0 if dead[i] else w_applied[i]
    if not ok:
        return False
    u, w_end, mean = motor_step(w_cmd if start else omega_rpm, w_cmd, dts, tau_s, eff, km, jc,
                                taumax, brake)
    for j in range(k):
        for i in range(n):
            ue[j, i] = u[j, i] * model_eff[i]
    if shadow_on:
        su, s_end, _ = motor_step(shadow_rpm, w_applied, dts, tau_s, eff, km, jc, taumax,
                                  brake)
        for j in range(k):
            for i in range(n):
                shadow_u[j, i] = su[j, i]
        for i in range(n):
            shadow_end[i] = s_end[i]
    else:
        for i in range(n):
            shadow_end[i] = shadow_rpm[i]
    for i in range(n):
        omega_end[i] = w_end[i]
        mean_rpm[i] = mean[i]
        wbar[i] = mean[i] * rpm2rad
    T_dt = 0.0
    for j in range(k):
        T_dt += dts[j]
    scalars[0] = T_dt
    if has_prev:
        rr, ss, T_pred = tick_residual(prev_ue, prev_dts, ue, dts, prev_gyro, gyro, f_z, B_rot,
                                       kf, J, m, Jr, yaw_signs, wbar, prev_wbar)
        for row in range(4):
            r[row] = rr[row]
            for i in range(n):
                sig[row, i] = ss[row, i]
        scalars[1] = T_pred
    else:
        for row in range(4):
            r[row] = 0.0
            for i in range(n):
                sig[row, i] = 0.0
        scalars[1] = 0.0
    return True


@njit
def adapt_tick(r, dist, sd1, a_dist, a_level, level):
    """One tick of the detector's slow estimates: the disturbance estimate ``dist`` moves a
    fraction ``a_dist`` towards the residual (in place), then the constant-false-alarm-rate
    level — the mean whitened one-tick residual power, ``sd1`` the one-tick 1σ — a fraction
    ``a_level`` towards this tick's (returned). When turbulence makes the residual noisier
    than the model says, the alarm threshold rises in proportion (never below nominal)."""
    p = 0.0
    for i in range(r.shape[0]):
        dist[i] += a_dist * (r[i] - dist[i])
        z = (r[i] - dist[i]) / sd1[i]
        p += z * z
    return level + a_level * (p / 4.0 - level)


def _signature(prev_u, prev_dts, u, dts, b_rot, kf: float) -> np.ndarray:
    """One motor's loss signature over a tick (``tick_residual``'s column for it): ω² per
    sample interval of the previous and this tick, the triangle-weighted torque impulse and
    this tick's thrust impulse, negated (a loss)."""
    kp, k = len(prev_dts), len(dts)
    wp = (np.arange(kp) + 0.5) / kp * prev_dts
    w = (1.0 - (np.arange(k) + 0.5) / k) * dts
    imp = float(wp @ prev_u + w @ u)
    out = np.empty(4)
    out[:3] = -b_rot * imp
    out[3] = -kf * float(dts @ u)
    return out


def commands_to_rpm(af: Airframe, command: np.ndarray) -> np.ndarray:
    """Normalised commands → commanded rotor speed (rpm); MOTOR_STOP → 0
    (:func:`hexcore.wire.motor_command.command_to_rpm` with the airframe's speeds)."""
    return command_to_rpm(command, af.motor.omega_min_rpm, af.motor.omega_max_rpm)


def rpm_to_commands(af: Airframe, omega_rpm: np.ndarray, stopped=None) -> np.ndarray:
    """Rotor speeds (rpm) → normalised commands in [0, 1]; ``stopped`` motors → MOTOR_STOP."""
    return rpm_to_command(omega_rpm, af.motor.omega_min_rpm, af.motor.omega_max_rpm, stopped)


class MotorModel:
    """The rotors' speeds from their commands at IMU sample resolution: the airframe's
    torque-limited speed loop (:mod:`hexcore.esc`, the plant's law), a first-order lag while
    the motor's torque is within its limits."""

    def __init__(self, af: Airframe):
        self.af = af
        self.tau_s = af.motor.time_constant_s
        self.omega_rpm: np.ndarray | None = None
        self._eff = np.ones(af.n_rotors)  # drag of a working propeller
        self._km = np.array([r.km_Nm_per_rpm2 for r in af.rotors], float)
        self._jc = af.motor.rotor_inertia_kg_m2 * 2.0 * math.pi / 60.0  # N m per rpm/s
        self._taumax = float(af.motor_torque_max_Nm)
        self._brake = float(af.motor.brake_torque_max_Nm)

    def reset(self, omega_rpm=None) -> None:
        self.omega_rpm = None if omega_rpm is None else np.asarray(omega_rpm, float).copy()

    def step(self, omega_cmd_rpm: np.ndarray, dts: np.ndarray) -> np.ndarray:
        """Advance over the sample intervals ``dts`` (s); returns (k, n) mean ω² per interval."""
        if self.omega_rpm is None:
            self.omega_rpm = omega_cmd_rpm.copy()
        u, self.omega_rpm, self.mean_rpm = self.lag(self.omega_rpm, omega_cmd_rpm, dts)
        return u

    def lag(self, omega_rpm, omega_cmd_rpm, dts):
        """:func:`motor_step` from ``omega_rpm`` with this airframe's motor (no state)."""
        return motor_step(np.asarray(omega_rpm, float), np.asarray(omega_cmd_rpm, float),
                          np.asarray(dts, float), self.tau_s, self._eff, self._km, self._jc,
                          self._taumax, self._brake)


@dataclass(frozen=True)
class DetectorConfig:
    windows: tuple[int, ...] = (1, 2, 3, 4, 6)  # ticks
    threshold: float = 80.0  # on the GLR statistic g (χ²₁ under pure sensor noise)
    eta_min: float = 0.2  # smallest loss fraction that is a failure
    isolation_ratio: float = 0.6  # second-best g must be below this fraction of the best
    eta_max: float = 1.3  # a motor cannot lose more than all of its effect (+ noise margin)
    misfit_fraction: float = 0.25  # unexplained part of the residual, relative to the explained
    pair_ratio: float = 0.6  # a pair's misfit must be at most this fraction of the next pair's
    thrust_tolerance: float = 0.3  # thrust row: 3σ plus this fraction of the predicted loss
    # per tick, 1σ; yaw is the least certain row (rotor spin-up and spin-down reaction torques
    # J_r·ω̇ reach 1 N·m while a rotor changes speed), so it weighs little in the tests
    mismatch_torque_Nm: tuple[float, float, float] = (0.03, 0.03, 0.25)
    mismatch_thrust_N: float = 0.4
    disturbance_tau_s: float = 0.5
    track_s: float = 0.3
    track_update_ticks: int = 5
    complete_below: float = 0.25  # effectiveness below which a motor is declared failed
    holdoff_s: float = 0.12  # after a complete failure: ~4 motor time constants of spin-down
    level_tau_s: float = 2.0  # time constant of the residual-power tracking (CFAR)
    level_ref: float = 0.5  # residual power (per row, whitened) the threshold is set for; the
    # mismatch floor is conservative: calm flight measures ≈ 0.44, 10 m/s turbulence ≤ 1.4
    arm_thrust_fraction: float = 0.6  # detection runs when predicted thrust > this · weight
    arm_delay_s: float = 0.5  # ... for this long (not during spool-up or ground contact)
    # rpm path: measured more than this fraction (and margin) below the predicted speed on two
    # consecutive samples; the fraction covers the telemetry's latency during fast commands
    rpm_loss_fraction: float = 0.2
    rpm_loss_margin_rpm: float = 200.0
    # steady test at the end of each arm window (an already-failed motor): the window's mean
    # residual must fit one motor's column with at least this loss
    steady_eta_min: float = 0.6
    # ... over this many consecutive arm_delay_s windows from arming: a motor that dies
    # inside the first (before the change test runs) is fully dead in the second
    steady_windows: int = 2
    # restoration probe of a failed motor (module docstring): how often, how long, how fast
    # (fraction of omega_max), the spin-down tail after it that is still tested, and the least
    # gain (fraction of the probe's modelled effect) that puts the motor back
    probe_period_s: float = 1.5
    probe_s: float = 0.25
    probe_rpm_fraction: float = 0.45
    probe_tail_s: float = 0.1
    restore_eta: float = 0.5


@dataclass
class Detection:
    """One isolation decision (motor numbers are 1-based)."""

    time_us: int
    motor: int
    effectiveness: float  # 0 = complete failure
    kind: str  # "complete" | "partial" | "restored" (a failed motor works again)
    statistic: float
    source: str = "imu"  # "imu" | "rpm" | "steady" (a motor already dead when armed) | "probe"
    first: bool = True  # False when this refines an earlier detection of the same motor


@dataclass
class DetectorState:
    active: bool = False
    last_g: float = 0.0
    last_best: int = -1
    counters: dict = field(default_factory=lambda: {"ticks": 0, "alarms": 0, "ambiguous": 0,
                                                    "skipped": 0})


class FailureDetector:
    def __init__(self, af: Airframe, config: DetectorConfig | None = None):
        self.af = af
        self.cfg = config or DetectorConfig()
        n = af.n_rotors
        self.n = n
        B = hover_effectiveness(af)
        self.B_rot = np.ascontiguousarray(B[0:3])
        self.kf = np.ascontiguousarray(B[3])
        self.J = af.body.inertia_B_kg_m2
        # rotor inertia terms (from the airframe): spin-up reaction yaw_sign·J_r·ω̇ about z and
        # the gyroscopic moment −ω × h, h = Σ J_r ω_i (−yaw_sign_i) e_z
        self.Jr = af.motor.rotor_inertia_kg_m2
        self.yaw_signs = np.asarray(af.yaw_signs, float)
        self._rpm2rad = 2.0 * math.pi / 60.0
        self.m = af.mass_kg
        self.motor = MotorModel(af)
        self.effectiveness = np.ones(n)  # public: 0 for a failed motor
        self._model_eff = np.ones(n)  # what the residual model applies (1 for a dead rotor
        self._dead = np.zeros(n, dtype=bool)  # that spins down towards 0 in the motor model)
        self._holdoff_until_us = -1
        self._level = 1.0
        imu = af.sensors.imu
        sg = imu.gyro_noise_density_rad_s_rthz * math.sqrt(imu.rate_hz)
        sa = imu.accel_noise_density_m_s2_rthz * math.sqrt(imu.rate_hz)
        self._sg, self._sa = sg, sa
        self._Kmax = max(self.cfg.windows)
        self._windows = np.array(sorted(self.cfg.windows), dtype=np.int64)
        self._sd_dt = -1.0
        self._sd = np.zeros((self._Kmax, 4))
        self._r = np.zeros((self._Kmax, 4))
        self._sig = np.zeros((self._Kmax, 4, n))
        self._filled = 0
        self._head = 0
        self._prev_u: np.ndarray | None = None
        self._prev_dts: np.ndarray | None = None
        self._prev_omega: np.ndarray | None = None
        self._dist = np.zeros(4)
        self._armed_since_us = -1
        self._steady_z = np.zeros(4)  # arm window: residual and signature sums (steady test)
        self._steady_s = np.zeros((4, n))
        self._steady_k = 0
        self._steady_tested = 0  # steady windows tested since arming
        self._declared = 0  # declarations so far (a steady window with one is not tested)
        self._steady_isolations = 0
        self.last_steady: tuple[int, float, float] | None = None  # (motor, g/threshold, η)
        self._tracking: dict[int, dict] = {}
        self._rpm_low = np.zeros(n, dtype=int)
        # restoration probes: the failed motors' speeds were they working (lag of the
        # applied command), last tick's ω² of that model, the probe under way, and when each
        # failed motor is due next
        self._shadow_rpm = np.zeros(n)
        self._shadow_prev_u: np.ndarray | None = None
        self._probe: dict | None = None
        self._probe_due_us: dict[int, int] = {}
        # the probe's command, through the wire contract's compiled mapping now: compiled in
        # the first probe instead, it stalled a real-time companion past COM_OVR_LOSS_T
        mot = af.motor
        self._probe_cmd = float(rpm_to_command(
            np.array([self.cfg.probe_rpm_fraction * mot.omega_max_rpm]), mot.omega_min_rpm,
            mot.omega_max_rpm)[0])
        self._lo_rpm = float(mot.omega_min_rpm)  # tick_front's command → speed mapping
        self._hi_rpm = float(mot.omega_max_rpm)
        self._zero_rpm = np.zeros(n)
        self._zero_u = np.zeros((1, n))  # stand-ins for tick_front's previous tick, unused
        # tick_front's outputs, allocated once: these live for one tick (omega_end is the
        # motor model's state and mean_rpm its tick mean, both rewritten every tick)...
        self._w_cmd, self._w_end, self._mean_rpm = np.zeros(n), np.zeros(n), np.zeros(n)
        self._r_now, self._sig_now, self._scalars = np.zeros(4), np.zeros((4, n)), np.zeros(2)
        # ...these are kept as the previous tick's as well: two of each, used in turn
        self._ue_pair: tuple[np.ndarray, np.ndarray] | None = None
        self._wbar_pair: tuple[np.ndarray, np.ndarray] | None = None
        self._su_pair: tuple[np.ndarray, np.ndarray] | None = None
        self.state = DetectorState()
        self.failed: set[int] = set()  # 1-based
        self.detections: list[Detection] = []
        self.last_eta = np.zeros(n)
        self.last_g = np.zeros(n)

    # ------------------------------------------------------------------ helpers
    def reset_history(self) -> None:
        """Forget the residual history (after a gap in the data)."""
        self._filled = 0
        self._prev_u = None
        self._prev_omega = None
        self.motor.reset()
        self._armed_since_us = -1
        self._shadow_prev_u = None
        self._probe = None

    def _spare(self, name: str, shape: tuple, held: np.ndarray | None) -> np.ndarray:
        """The one of the pair ``name`` that is not ``held`` (the previous tick's, still read
        this tick); a new pair when the shape changes (another number of IMU samples)."""
        pair = getattr(self, name)
        if pair is None or pair[0].shape != shape:
            pair = (np.zeros(shape), np.zeros(shape))
            setattr(self, name, pair)
        return pair[1] if held is pair[0] else pair[0]

    # ------------------------------------------------------------------ main entry
    def update(self, time_us: int, gyro_mean_B: np.ndarray, f_mean_B: np.ndarray,
               command: np.ndarray | None, dts: np.ndarray, airborne: bool,
               rpm: np.ndarray | None = None) -> list[Detection]:
        """Process one tick. ``gyro_mean_B``/``f_mean_B``: bias-corrected tick means of the
        body rate (rad/s) and specific force (m/s²); ``command``: normalised commands the
        plant applied during the tick; ``dts``: the tick's IMU sample intervals (s)."""
        st = self.state
        st.counters["ticks"] += 1
        out: list[Detection] = []
        if command is None or len(command) != self.n:
            st.counters["skipped"] += 1
            self.reset_history()
            return out
        command = np.ascontiguousarray(command, dtype=np.float64)  # one kernel signature
        dts = np.ascontiguousarray(dts, dtype=np.float64)
        mm = self.motor
        gyro = np.ascontiguousarray(gyro_mean_B, dtype=np.float64)
        start = mm.omega_rpm is None  # the model starts at the commanded speeds
        has_prev = self._prev_u is not None
        if has_prev:
            pu, pd, pg, pw = self._prev_u, self._prev_dts, self._prev_omega, self._prev_wbar
        else:
            pu, pd, pg, pw = self._zero_u, dts, gyro, self._zero_rpm
        k = dts.shape[0]
        ue = self._spare("_ue_pair", (k, self.n), self._prev_u)
        wbar = self._spare("_wbar_pair", (self.n,), self._prev_wbar if has_prev else None)
        shadow_on = bool(self.failed)
        shadow_u = self._spare("_su_pair", (k, self.n), self._shadow_prev_u) if shadow_on \
            else self._zero_u
        w_cmd, w_end, mean, r, sig, sc = (self._w_cmd, self._w_end, self._mean_rpm,
                                          self._r_now, self._sig_now, self._scalars)
        ok = tick_front(
            command, self._lo_rpm, self._hi_rpm, self._dead,
            self._zero_rpm if start else mm.omega_rpm, start, dts, mm.tau_s, mm._eff,
            mm._km, mm._jc, mm._taumax, mm._brake, self._model_eff, shadow_on,
            self._shadow_rpm, self._rpm2rad, has_prev, pu, pd, pg, gyro, float(f_mean_B[2]),
            self.B_rot, self.kf, self.J, self.m, self.Jr, self.yaw_signs, pw,
            w_cmd, ue, w_end, mean, shadow_u, self._shadow_rpm, wbar, r, sig, sc)
        if not ok:
            st.counters["skipped"] += 1
            self.reset_history()
            return out
        T_dt, T_pred = sc.tolist()
        mm.omega_rpm, mm.mean_rpm = w_end, mean
        if not shadow_on:
            shadow_u = None
        if rpm is not None:
            out += self._rpm_check(time_us, rpm, w_cmd)
        shadow_prev_u, self._shadow_prev_u = self._shadow_prev_u, shadow_u
        if not has_prev:
            self._prev_u, self._prev_dts, self._prev_omega = ue, dts, gyro.copy()
            self._prev_wbar = wbar
            return out
        sig_probe = None
        if self._probe is not None and shadow_prev_u is not None:
            i = self._probe["motor"] - 1  # the probed motor's signature were it working
            sig_probe = _signature(shadow_prev_u[:, i], self._prev_dts, shadow_u[:, i], dts,
                                   self.B_rot[:, i], float(self.kf[i]))
        self._prev_wbar = wbar
        self._prev_u, self._prev_dts, self._prev_omega = ue, dts, gyro.copy()
        # ---- detection only in flight with thrust near hover, after spool-up
        thrust_ok = T_pred > self.cfg.arm_thrust_fraction * self.af.weight_N
        if not (airborne and thrust_ok):
            self._armed_since_us = -1
            self._filled = 0
            self._dist[:] = 0.0
            self._probe = None
            return out
        if self._armed_since_us < 0:
            self._armed_since_us = time_us
            self._steady_z[:] = 0.0
            self._steady_s[:] = 0.0
            self._steady_k = 0
            self._steady_tested = 0
        h = self._head
        self._r[h] = r
        self._sig[h] = sig
        self._head = (h + 1) % self._Kmax
        self._filled = min(self._filled + 1, self._Kmax)
        armed_s = (time_us - self._armed_since_us) * 1e-6
        if armed_s < self.cfg.arm_delay_s:
            self._steady_add(r, sig)
            self._adapt(r, T_dt)
            return out
        if self._steady_tested < self.cfg.steady_windows:
            if armed_s >= (self._steady_tested + 1) * self.cfg.arm_delay_s:
                # a window is complete: test it once, then sum the next. Not after an
                # isolation in it: the sum would then hold a loss its motor's column no
                # longer explains (that motor is not a candidate any more)
                self._steady_tested += 1
                quiet = self._steady_isolations == self._declared
                found = self._steady_test(time_us, T_dt) if quiet else []
                self._steady_z[:] = 0.0
                self._steady_s[:] = 0.0
                self._steady_k = 0  # the next _steady_add notes the declarations anew
                if found:
                    return out + found
            self._steady_add(r, sig)
        probing = self._probe_tick(time_us, r, sig_probe, shadow_prev_u is not None, T_dt, out)
        out += self._test(time_us, T_dt)
        if not st.active and not probing:  # a probe's window is tested against this estimate
            self._adapt(r, T_dt)
        return out

    # ------------------------------------------------------------------ restoration probes
    def probe_command(self, time_us: int) -> tuple[int, float] | None:
        """(motor, normalised command) the companion sends this tick to probe a failed
        motor, or None."""
        p = self._probe
        if p is None or time_us >= p["end_us"]:
            return None
        return p["motor"], self._probe_cmd

    def _probe_tick(self, time_us, r, sig_probe, shadow_ready: bool, dt, out) -> bool:
        """Start a probe when one is due, sum its window, conclude it. True while the window
        is open (the disturbance estimate is then frozen)."""
        c = self.cfg
        p = self._probe
        if p is None:
            dead = sorted(self.failed)
            if not dead or self._holdoff_until_us >= 0 or self._tracking or not shadow_ready:
                return False
            for m in dead:
                due = self._probe_due_us.setdefault(m, time_us + int(c.probe_period_s * 1e6))
                if time_us >= due:
                    self._probe = {"motor": m, "end_us": time_us + int(c.probe_s * 1e6),
                                   "z": np.zeros(4), "s": np.zeros(4), "k": 0}
                    self.state.counters["probes"] = self.state.counters.get("probes", 0) + 1
                    return True
            return False
        m = p["motor"]
        if m not in self.failed or sig_probe is None:
            self._probe = None
            return False
        p["z"] += r - self._dist
        p["s"] += sig_probe
        p["k"] += 1
        if time_us < p["end_us"] + int(c.probe_tail_s * 1e6):
            return True
        self._probe = None
        self._probe_due_us[m] = time_us + int(c.probe_period_s * 1e6)
        sd = self._sigma(p["k"], dt)
        zt, st_ = p["z"] / sd, p["s"] / sd
        den = float(st_ @ st_)
        if den < 1e-12:
            return False
        eta = float(st_ @ zt) / den
        g = float(st_ @ zt) ** 2 / den
        mis = float(np.sum((zt - eta * st_) ** 2))
        self.last_probe = (m, eta, g / self.threshold_now, mis / max(g, 1e-12))
        if (-c.eta_max <= eta <= -c.restore_eta and g >= self.threshold_now
                and mis <= c.misfit_fraction * g):
            out.append(self._restore(time_us, m, g))
        return False

    def _restore(self, time_us: int, motor: int, g: float) -> Detection:
        """A failed motor works again: back into the model and the hypothesis bank."""
        i = motor - 1
        self.failed.discard(motor)
        self._probe_due_us.pop(motor, None)
        self.effectiveness[i] = 1.0
        self._model_eff[i] = 1.0
        self._dead[i] = False
        if self.motor.omega_rpm is not None:
            self.motor.omega_rpm[i] = self._shadow_rpm[i]
        self._filled = 0  # the windows were computed with the motor dead
        self.state.counters["restorations"] = self.state.counters.get("restorations", 0) + 1
        d = Detection(time_us, motor, 1.0, "restored", float(g), "probe", first=True)
        self.detections.append(d)
        return d

    def _adapt(self, r: np.ndarray, dt: float) -> None:
        """The slowly adapted disturbance estimate (``disturbance_tau_s``), then the
        constant-false-alarm-rate level (:func:`adapt_tick`)."""
        c = self.cfg
        self._level = adapt_tick(r, self._dist, self._sd_table(dt)[0],
                                 min(1.0, dt / c.disturbance_tau_s), min(1.0, dt / c.level_tau_s),
                                 self._level)

    @property
    def threshold_now(self) -> float:
        return self.cfg.threshold * max(1.0, self._level / self.cfg.level_ref)

    def _steady_add(self, r, sig) -> None:
        if self._steady_k == 0:
            self._steady_isolations = self._declared
        self._steady_z += r
        self._steady_s += sig
        self._steady_k += 1

    def _steady_test(self, time_us: int, dt: float) -> list[Detection]:
        """A motor that was already dead when the detector armed (the companion started, or
        re-converged, after the failure): there is no change to see, and the disturbance
        estimate would absorb the loss within ``disturbance_tau_s``. The arm window's summed
        residual — taken against no disturbance at all — is tested once against every
        motor's column: a loss of at least ``steady_eta_min`` on one motor, clearly ahead of
        the others and explaining the residual (misfit, thrust row), is declared as any
        isolation is. Healthy flight leaves the sum near zero (the model holds); wind torques
        do not look like a motor's column in all four rows."""
        c = self.cfg
        K = self._steady_k
        if K < 2:
            return []
        sd = self._sigma(K, dt)
        zt = self._steady_z / sd
        candidates = [i for i in range(self.n) if self.effectiveness[i] > 0]
        fits = []
        for i in candidates:
            st_ = self._steady_s[:, i] / sd
            den = float(st_ @ st_)
            if den < 1e-12:
                continue
            eta = float(st_ @ zt) / den
            g = float(st_ @ zt) ** 2 / den if eta > 0 else 0.0
            mis = float(np.sum((zt - eta * st_) ** 2))
            fits.append((g, eta, mis, i, st_, den))
        if not fits:
            return []
        fits.sort(key=lambda f: -f[0])
        g, eta, mis, i, st_, den = fits[0]
        second = fits[1][0] if len(fits) > 1 else 0.0
        self.last_steady = (i + 1, g / self.threshold_now, eta)  # for tests and logs
        self.state.counters["steady_tests"] = self.state.counters.get("steady_tests", 0) + 1
        if (g < self.threshold_now or not c.steady_eta_min <= eta <= c.eta_max
                or second > c.isolation_ratio * g or mis > c.misfit_fraction * g):
            return []
        self.state.counters["alarms"] += 1
        self.state.counters["steady_alarms"] = self.state.counters.get("steady_alarms", 0) + 1
        e_new = self.effectiveness[i] * (1.0 - min(eta, 1.0))
        d = self._declare(time_us, i + 1, e_new, g, "steady", first=True)
        # the disturbance estimate learnt the loss during the arm window: forget it
        self._dist[:] = 0.0
        return [d]

    def _window(self, K: int):
        idx = [(self._head - 1 - j) % self._Kmax for j in range(K)]
        z = self._r[idx].sum(axis=0) - K * self._dist
        s = self._sig[idx].sum(axis=0)
        return z, s

    def _sd_table(self, dt: float) -> np.ndarray:
        if self._sd_dt != dt:
            self._sd_dt = dt
            self._sd = np.array([self._sigma(K, dt) for K in range(1, self._Kmax + 1)])
        return self._sd

    def _sigma(self, K: int, dt: float) -> np.ndarray:
        c = self.cfg
        Jd = np.diag(self.J)
        gyro_var = 2.0 * (Jd * self._sg / 2.0) ** 2  # tick means of 4 samples, two end points
        mm = (K * dt * np.asarray(c.mismatch_torque_Nm)) ** 2
        acc_var = K * (self.m * self._sa / 2.0 * dt) ** 2 + (K * dt * c.mismatch_thrust_N) ** 2
        return np.sqrt(np.concatenate([gyro_var + mm, [acc_var]]))

    def _test(self, time_us: int, dt: float) -> list[Detection]:
        c = self.cfg
        st = self.state
        out: list[Detection] = []
        # last_g / last_eta: this tick's statistics, rewritten in place every tick
        g_best, eta_best = self.last_g, self.last_eta
        glr_bank(self._r, self._sig, self._head, self._filled, self._windows, self._dist,
                 self._sd_table(dt), g_best, eta_best)
        for m in list(self._tracking):
            out += self._track(time_us, m, dt)
        if self._holdoff_until_us >= 0:
            if time_us < self._holdoff_until_us:
                return out
            # the failed rotor has spun down: start the windows afresh without its transient
            self._holdoff_until_us = -1
            self._filled = 0
            return out
        if self._tracking:  # no new isolation while one is being refined
            return out
        eff = self.effectiveness.tolist()  # plain floats: cheaper to index than numpy's
        candidates = [i for i in range(self.n) if eff[i] > 0]
        if not candidates:
            return out
        g_list = g_best.tolist()
        # the largest statistic, ties in motor order (max keeps the first of equals)
        i = max(candidates, key=g_list.__getitem__)
        gi = g_list[i]
        st.last_g, st.last_best = float(gi), i + 1
        thr = self.threshold_now
        st.active = gi > 0.25 * thr
        if gi < thr or eta_best[i] < c.eta_min:
            return out
        # the whole order only now (the sort is stable when reversed: its first is max's)
        order = sorted(candidates, key=g_list.__getitem__, reverse=True)
        second = g_best[order[1]] if len(order) > 1 else 0.0
        single_ok = (second <= c.isolation_ratio * gi and eta_best[i] <= c.eta_max
                     and self._misfit([i], dt) <= c.misfit_fraction * gi
                     and self._thrust_consistent([i], dt))
        if not single_ok:
            # no single column explains it: test pairs of the best three (simultaneous
            # failures); otherwise wait for more data
            pair = self._pair_test(order[:3], dt)
            if pair is None:
                st.counters["ambiguous"] += 1
                return out
            st.counters["alarms"] += 1
            for m, eta, g2 in pair:
                e_new = self.effectiveness[m] * (1.0 - min(eta, 1.0))
                out.append(self._declare(time_us, m + 1, e_new, g2, "imu", first=True))
            return out
        st.counters["alarms"] += 1
        eta = float(min(eta_best[i], 1.0))
        e_new = self.effectiveness[i] * (1.0 - eta)
        out.append(self._declare(time_us, i + 1, e_new, gi, "imu", first=True))
        return out

    def _fit(self, cols, dt: float):
        """Least-squares loss fractions of the motors ``cols`` jointly, best window.

        Returns (eta, g, misfit) with g the explained and misfit the unexplained part of the
        whitened window residual, or None."""
        best = None
        sd_tab = self._sd_table(dt)
        for K in self.cfg.windows:
            if K > self._filled:
                break
            z, s = self._window(K)
            sd = sd_tab[K - 1]
            S = s[:, cols] / sd[:, None]
            zt = z / sd
            A = S.T @ S
            try:
                eta = np.linalg.solve(A, S.T @ zt)
            except np.linalg.LinAlgError:
                continue
            g = float(zt @ S @ eta)
            if best is None or g > best[1]:
                pred_T = float(S[3] @ eta)
                best = (eta, g, float(zt @ zt) - g, float(zt[3] - pred_T), pred_T)
        return best

    def _thrust_consistent(self, cols, dt: float) -> bool:
        """Does the thrust row agree with the loss the moment rows imply? (Two neighbours of a
        motor fail together and their moments add up to its column: only the doubled thrust
        loss — and yaw — tells them apart.)"""
        f = self._fit(cols, dt)
        if f is None:
            return False
        return abs(f[3]) <= 3.0 + self.cfg.thrust_tolerance * abs(f[4])

    def _misfit(self, cols, dt: float) -> float:
        f = self._fit(cols, dt)
        return float("inf") if f is None else f[2]

    def _pair_test(self, cands, dt: float):
        """The pair among ``cands`` that explains the residual (simultaneous failures), if it
        is clearly better than every other pair (its misfit at most ``pair_ratio`` of the
        runner-up's); otherwise None (wait for more data: a wrong pair is worse than a late
        one)."""
        c = self.cfg
        fits = []
        for a_ in range(len(cands)):
            for b_ in range(a_ + 1, len(cands)):
                i, j = cands[a_], cands[b_]
                f = self._fit([i, j], dt)
                if f is not None:
                    fits.append((f[2], i, j, f[1], f[0]))
        if not fits:
            return None
        fits.sort(key=lambda x: x[0])
        mis, i, j, g2, eta = fits[0]
        if (eta.min() < c.eta_min or eta.max() > c.eta_max or g2 < self.threshold_now
                or mis > c.misfit_fraction * g2):
            return None
        if len(fits) > 1 and mis > c.pair_ratio * fits[1][0]:
            return None
        return [(i, float(eta[0]), g2), (j, float(eta[1]), g2)]

    def _declare(self, time_us, motor, e_new, g, source, first,
                 keep_windows: bool = False) -> Detection:
        i = motor - 1
        self._declared += 1
        complete = e_new < self.cfg.complete_below
        self.effectiveness[i] = 0.0 if complete else e_new
        if complete:
            # no new isolation while the dead rotor spins down (its reaction torque and the
            # remaining thrust are the least certain part of the model)
            self._holdoff_until_us = time_us + int(self.cfg.holdoff_s * 1e6)
            # the rotor is still spinning down: model it from the speed its thrust implies
            if self.motor.omega_rpm is not None:
                self.motor.omega_rpm[i] *= math.sqrt(max(e_new, 0.0))
            self._model_eff[i] = 1.0
            self._dead[i] = True
        else:
            self._model_eff[i] = e_new
        if complete:
            self.failed.add(motor)
            self._tracking.pop(motor, None)
        elif first:
            self._tracking[motor] = {"since_us": time_us, "last_update_us": time_us}
        # the residual history was computed with the old model: start the windows afresh
        if not keep_windows:
            self._filled = 0
        self.state.active = False
        d = Detection(time_us, motor, float(self.effectiveness[i]),
                      "complete" if complete else "partial", float(g), source, first)
        self.detections.append(d)
        return d

    def _track(self, time_us: int, motor: int, dt: float) -> list[Detection]:
        """Refine the effectiveness of a motor isolated as partially lost.

        Accumulates the residual and the motor's signature over every tick since the last
        refinement (the rotational residual telescopes, so the sum is one long window) and,
        every ``track_update_ticks``, moves the effectiveness to the least-squares estimate
        (two-sided: an over-estimated loss comes back up).
        """
        tr = self._tracking[motor]
        i = motor - 1
        h = (self._head - 1) % self._Kmax
        tr["z"] = tr.get("z", 0.0) + (self._r[h] - self._dist)
        tr["s"] = tr.get("s", 0.0) + self._sig[h][:, i]
        tr["k"] = tr.get("k", 0) + 1
        done = (time_us - tr["since_us"]) * 1e-6 > self.cfg.track_s
        if tr["k"] < self.cfg.track_update_ticks and not done:
            return []
        sd = self._sigma(tr["k"], dt)
        zt, st_ = tr["z"] / sd, tr["s"] / sd
        den = float(st_ @ st_)
        tr["z"], tr["s"], tr["k"] = 0.0, 0.0, 0
        if done:
            del self._tracking[motor]
        if den < 1e-12:
            return []
        eta = float(st_ @ zt) / den
        g = float(st_ @ zt) ** 2 / den
        e_new = float(np.clip(self.effectiveness[i] * (1.0 - eta), 0.0, 1.0))
        if abs(e_new - self.effectiveness[i]) < 0.02:
            return []
        return [self._declare(time_us, motor, e_new, g, "imu", first=False, keep_windows=True)]

    def _rpm_check(self, time_us: int, rpm: np.ndarray, w_cmd: np.ndarray) -> list[Detection]:
        c = self.cfg
        pred = self.motor.omega_rpm
        rpm = np.asarray(rpm, float)
        if pred is None or rpm.shape != (self.n,) or not np.all(np.isfinite(rpm)):
            return []
        low = rpm < (1.0 - c.rpm_loss_fraction) * pred - c.rpm_loss_margin_rpm
        self._rpm_low = np.where(low, self._rpm_low + 1, 0)
        out = []
        for i in np.flatnonzero(self._rpm_low >= 2):
            if self.effectiveness[i] > 0:
                seen = any(d.motor == i + 1 for d in self.detections)
                out.append(self._declare(time_us, int(i) + 1, 0.0, float("inf"), "rpm",
                                         first=not seen))
        return out


def _cross(a, b) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])
