"""The companion loop: estimator → detector → mode logic → controller → allocator, per tick.

:class:`CompanionLoop` is the one place the companion is wired together, as a block diagram
would be. It is synchronous and owns no socket or clock: ``step(frame)`` takes the plant's
:class:`~hexcore.messages.SensorFrame` for one control tick and returns the
:class:`~hexcore.messages.OverrideCommand` answering it. The in-process harness
(``hexftc/harness.py``) calls it directly; the MAVLink process (``companion/link.py``) only
converts messages around it.

Modes (``status.state``): ``converging`` (EKF not converged yet) → ``monitoring`` (estimating
and testing for failures, not touching the motors) → ``overriding`` (a failure is isolated: the
override is engaged in the same answer, with the first command) → ``landing`` (overriding while
the autopilot's target descends) and ``link-lost`` (no frames for ``link_loss_s``; the plant's
watchdog takes the motors back after ``COM_OVR_LOSS_T``).

Engagement is explicit state on both ends (docs/companion.md, "Engagement"): every frame says
whether the plant has the override engaged and since when (``SensorFrame.override_engaged``,
``override_since_us``). Whenever a failure is isolated and the plant does not report the
override engaged, the loop asks for it again (``engage`` in the answer) — at once the first
time, then after a back-off of 20 ms doubling to 1 s while the plant keeps refusing — with a
STATUSTEXT each time, counted in ``reengagements``; ``status.state`` says ``engaging`` until
the plant reports it. Nothing is inferred from a link loss. A frame stream whose simulation
time restarts (a restarted plant) is detected and the loop re-synchronises (a new flight).

Bad input is rejected, counted (``counters``) and reported, never raised: frames older than or
equal to the last one (out of order, duplicated), frames without usable IMU data, NaN in any
sensor field (the sample is dropped), NaN or missing path targets (hold the last valid point),
GPS dropouts (the EKF dead-reckons and widens its covariance; reported as ``gps_ok``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hexcore.airframe import Airframe
from hexcore.errors import ConfigError
from hexcore.jit import njit
from hexcore.mavframe import mavlink
from hexcore.messages import MOTOR_STOP, CompanionStatus, OverrideCommand, SensorFrame

from .control import STRATEGY_CHOICES, CascadeController, ControlInput, Strategy, plan
from .control.paper import PaperController
from .control.reference import ReferenceShaper
from .control.strategies import warm_up
from .estimation import EkfConfig, ErrorStateEkf
from .fdi import Detection, DetectorConfig, FailureDetector
from .navhealth import NavHealth, NavHealthConfig

ON_FAILURE_CHOICES = ("continue", "hold", "land")
#: Touchdown by impact: the tick's mean specific force beyond this many g (and beyond
#: 1.5 x the thrust-to-weight ratio), below IMPACT_MAX_HEIGHT_M over home, while descending.
IMPACT_G = 4.0
#: Path targets flown unshaped: offboard velocity and acceleration setpoint streams.
UNSHAPED_KINDS = ("velocity", "acceleration")
#: Touchdown by a stopped descent needs the thrust asked for below this share of the weight.
LOW_THRUST_SHARE = 0.6
IMPACT_MAX_HEIGHT_M = 3.0

#: STATUSTEXT severities: pymavlink's MAV_SEVERITY values
SEV_CRITICAL, SEV_WARNING = mavlink.MAV_SEVERITY_CRITICAL, mavlink.MAV_SEVERITY_WARNING
SEV_NOTICE, SEV_INFO = mavlink.MAV_SEVERITY_NOTICE, mavlink.MAV_SEVERITY_INFO

#: Back-off between engagement requests the plant did not honour (simulation µs).
ENGAGE_WAIT_US = 20_000
ENGAGE_WAIT_MAX_US = 1_000_000
#: Consecutive in-order frames behind the newest one that mean the plant's clock restarted.
RESYNC_FRAMES = 5
#: Simulation time without a control tick (a stall of this process, its backlog estimated
#: but not flown) after which the reference shaper restarts from the vehicle's state: its
#: state is the reference of before the gap, and catching up from it tilted a recapture to
#: 17° (stress flight 22).
CONTROL_GAP_RESTART_US = 50_000

__all__ = ["CompanionConfig", "CompanionLoop", "ON_FAILURE_CHOICES"]


@dataclass(frozen=True)
class CompanionConfig:
    strategy: str = "auto"  # auto | yaw-relaxed | yaw-held | paper
    on_failure: str = "continue"  # continue | hold | land
    link_loss_s: float = 0.1
    status_period_s: float = 0.5
    min_height_m: float = 0.5  # detection runs above this height over home
    touchdown_s: float = 0.25  # landing, descent asked for but stopped this long: on the ground
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    ekf: EkfConfig = field(default_factory=EkfConfig)
    enable_override: bool = True  # False: detect and report only (shadow mode)
    precompute_plans: bool = True  # analyse every 1- and 2-motor set at start-up (~1 s, once)
    nav: NavHealthConfig = field(default_factory=NavHealthConfig)  # GPS loss, land-on-loss
    shape_reference: bool = True  # False: fly the autopilot's setpoints unshaped (A/B runs)
    #: None: a plug-in controller (controller_factory) flies only after an isolation, as the
    #: cascade. A height (m over home): the plug-in also flies the healthy vehicle, engaged
    #: once the EKF has converged and the armed vehicle is above it (seeds 004 and 002).
    plugin_engage_height_m: float | None = None

    def __post_init__(self):
        if self.strategy not in STRATEGY_CHOICES:
            raise ConfigError(f"--strategy {self.strategy!r} unknown "
                              f"(known: {', '.join(STRATEGY_CHOICES)})")
        if self.on_failure not in ON_FAILURE_CHOICES:
            raise ConfigError(f"--on-failure {self.on_failure!r} unknown "
                              f"(known: {', '.join(ON_FAILURE_CHOICES)})")
        if not 0.01 <= self.link_loss_s <= 10:
            raise ConfigError(f"link loss timeout must be in [0.01, 10] s (got {self.link_loss_s})")
        h = self.plugin_engage_height_m
        if h is not None and not (isinstance(h, (int, float)) and 0.0 <= h <= 1000.0):
            raise ConfigError(f"plug-in engage height must be in [0, 1000] m (got {h!r})")


class CompanionLoop:
    """See the module docstring. Plug in your own controller by passing ``controller_factory``:
    a callable ``(airframe, strategy, tick_s) -> object with step(ControlInput) -> ControlOutput``.
    """

    def __init__(self, airframe: Airframe, config: CompanionConfig | None = None,
                 controller_factory=None):
        self.af = airframe
        self.cfg = config or CompanionConfig()
        self.ekf = ErrorStateEkf(airframe, self.cfg.ekf)
        self.detector = FailureDetector(airframe, self.cfg.detector)
        self.nav = NavHealth(self.cfg.nav)
        self._factory = controller_factory
        if self.cfg.precompute_plans:
            warm_up(airframe)
        self.strategy: Strategy | None = None
        self.controller = None
        self.state = "converging"
        self.failed: tuple[int, ...] = ()
        self.detection_time_us = -1
        self.detections: list[Detection] = []
        self.saturation = 0.0
        self.counters = {"frames": 0, "frames_out_of_order": 0, "frames_duplicate": 0,
                         "frames_no_imu": 0, "gaps": 0, "link_lost": 0, "targets_invalid": 0,
                         "reconfigurations": 0, "engagements": 0, "reengagements": 0,
                         "override_lapses": 0, "engage_refused": 0, "time_resets": 0}
        self._last_time_us = -1
        self._texts: list[tuple[int, str]] = []
        self._actions: list[str] = []
        self._last_status_us = -(10**12)
        self._hold_N_m: np.ndarray | None = None
        self._engaged_sent = False
        self._released = False
        self._reset_engagement()
        self._behind: list[int] = []  # frames behind the newest one, in order (time reset?)
        self._last_cmd: np.ndarray | None = None
        self._shaper = ReferenceShaper()  # the path target made flyable (control/reference.py)
        self._last_control_us = -(1 << 62)  # frame time of the last control tick
        self._ground_since: int | None = None  # land detector (see _on_ground)
        self._grounded = False
        self._landing_seen = False
        self._impact_m_s2 = max(IMPACT_G, 1.5 * airframe.thrust_to_weight) * airframe.gravity_m_s2
        self._vz_before_m_s = 0.0  # EKF down speed before this tick's prediction (impact test)
        self._tick_s = 0.004
        if self.cfg.precompute_plans:
            self._warm_controller()
        self.converged_at_us = -1
        self.last_output = None
        self.mission_phase = "fly"

    # ------------------------------------------------------------------ outputs
    @property
    def status(self) -> CompanionStatus:
        s = self.strategy
        state = self.state
        if state in ("overriding", "landing") and self.overriding and not self.plant_engaged:
            state = "engaging"  # asked for, but the plant does not report it engaged
        return CompanionStatus(
            time_us=max(self._last_time_us, 0), state=state, failed_motors=self.failed,
            detection_time_us=self.detection_time_us,
            failure_class=s.failure_class if s else "", strategy=s.name if s else "",
            saturation=float(self.saturation), text=s.note if s else "", nav=self.nav.state)

    def pop_statustexts(self) -> list[tuple[int, str]]:
        out, self._texts = self._texts, []
        return out

    def pop_actions(self) -> list[str]:
        """Mission actions the autopilot should take (``"land"``, ``"hold"``), oldest first."""
        out, self._actions = self._actions, []
        return out

    def status_due(self, time_us: int) -> bool:
        """True once per ``status_period_s`` (the adapters send the periodic status then)."""
        if time_us - self._last_status_us >= self.cfg.status_period_s * 1e6:
            self._last_status_us = time_us
            return True
        return False

    def _say(self, severity: int, text: str) -> None:
        self._texts.append((severity, text[:50]))

    @property
    def converged(self) -> bool:
        return self.ekf.status.converged

    @property
    def overriding(self) -> bool:
        """A failure is isolated and the companion wants the motors (engaged or asking)."""
        return self.controller is not None and self.cfg.enable_override and not self._released

    def held_command(self):
        """The last command flown while the companion wants the motors, else ``None``: what a
        keep-alive answer to an old frame of a backlog carries (``companion.link``), so that
        it holds the motors where they are instead of moving them to a command computed from
        a state hundreds of milliseconds old."""
        return self._last_cmd if self.overriding else None

    @property
    def plant_engaged(self) -> bool:
        """What the plant reported in the last frame: the override is engaged."""
        return self._plant_engaged

    # ------------------------------------------------------------------ engagement
    def _reset_engagement(self) -> None:
        self._plant_engaged = False
        self._plant_since_us = -1
        self._engage_req_us: int | None = None  # frame time our outstanding request answered
        self._engage_wait_us = ENGAGE_WAIT_US
        self._had_engagement = False  # the plant reported our engagement since the request
        self._released_since_engaged = False  # we released it ourselves since we last asked
        self._release_req_us: int | None = None
        self._lapse_seen_until_us = -1  # a lapse engage_ahead counted, up to this frame time

    def _sync_engagement(self, frame: SensorFrame) -> None:
        """Take the plant's report of the engagement (every frame) as the truth."""
        eng = bool(frame.override_engaged)
        since = int(frame.override_since_us)
        if eng:
            req = self._engage_req_us
            # honoured: an engagement that began at or after our request (ms resolution on
            # the wire); one older than it is a backlog frame from before engage_ahead asked
            if (not self._plant_engaged or since != self._plant_since_us) and (
                    req is None or since + 1000 > req):
                self._engage_req_us = None
                self._engage_wait_us = ENGAGE_WAIT_US
            self._had_engagement = True
        elif (self._plant_engaged and self.overriding and frame.armed
              and frame.time_us > self._lapse_seen_until_us):
            self.counters["override_lapses"] += 1  # released without our asking
        self._plant_engaged = eng
        self._plant_since_us = since

    def on_engage_refused(self, result: int) -> None:
        """The plant answered an engagement request with something else than ACCEPTED."""
        self.counters["engage_refused"] += 1

    def _want_engage(self, t: int) -> bool:
        """Ask for the override in this answer? (see the module docstring)."""
        if self._plant_engaged:
            return False
        req = self._engage_req_us
        if req is not None:
            if t - req < self._engage_wait_us:
                return False  # asked; the plant's report may not have caught up yet
            self._engage_wait_us = min(2 * self._engage_wait_us, ENGAGE_WAIT_MAX_US)
        # a new engagement after we released (a restored motor, then a new failure) is not
        # a re-engagement
        again = self.counters["engagements"] > 0 and not self._released_since_engaged
        self._released_since_engaged = False
        self._engage_req_us = t
        self._engaged_sent = True
        self.counters["engagements"] += 1
        if again:
            self.counters["reengagements"] += 1
            why = "lapsed" if self._had_engagement else "not engaged"
            self._say(SEV_WARNING, f"companion: re-engaging override ({why}, "
                                   f"{self.counters['reengagements']})")
        self._had_engagement = False
        return True

    def engage_ahead(self, time_us: int, plant_engaged: bool) -> OverrideCommand | None:
        """Ask for the override from the newest frame of a backlog, before the older frames
        are stepped (``companion.link``; after a stall of this process that outlived the
        plant's override watchdog, stepping 150 frames first cost 11 ticks without the
        motors at 2x speed).

        ``time_us`` and ``plant_engaged`` are that frame's time and the plant's report in
        it. When the companion wants the motors and the plant reports that it has them, the
        answer asks for the override (the usual back-off and STATUSTEXT) with the last
        command; ``None`` when there is nothing to send ahead. The older frames are then
        stepped as usual: their engagement reports precede this request and do not cancel
        it, nor ask again."""
        t = int(time_us)
        if (plant_engaged or not self.overriding or self._last_cmd is None
                or t <= self._last_time_us):
            return None
        if self._plant_engaged:  # (the link calls this only for an armed vehicle)
            # a lapse: the stepping of the backlog sees it only if the backlog still holds a
            # frame from before the plant took the motors back; when the frames before the
            # loss were all stepped already, only this report shows it
            self.counters["override_lapses"] += 1
            self._lapse_seen_until_us = t
        self._plant_engaged = False  # the newest report, ahead of the ones in between
        if not self._want_engage(t):
            return None
        self.counters["engaged_ahead"] = self.counters.get("engaged_ahead", 0) + 1
        return OverrideCommand(time_us=t, command=self._last_cmd, engage=True)

    def _time_reset(self, t: int) -> None:
        """The plant's simulation time started again (a restarted plant): a new flight.

        Estimator, detector, strategy and landing state start afresh (the vehicle is not the
        one they were tracking); counters and the engagement history are kept."""
        old = self._last_time_us
        self.counters["time_resets"] += 1
        self.ekf = ErrorStateEkf(self.af, self.cfg.ekf)
        self.detector = FailureDetector(self.af, self.cfg.detector)
        self.nav = NavHealth(self.cfg.nav)  # the new flight's GPS history, not the old one's
        self.strategy = None
        self.controller = None
        self.state = "converging"
        self.failed = ()
        self.detection_time_us = -1
        self.saturation = 0.0
        self._hold_N_m = None
        self._engaged_sent = False
        self._released = False
        self._last_cmd = None
        self._shaper = ReferenceShaper()
        self._last_control_us = -(1 << 62)
        self._ground_since = None
        self._grounded = False
        self._landing_seen = False
        self.converged_at_us = -1
        self.last_output = None
        self.mission_phase = "fly"
        self._last_status_us = -(10**12)
        self._reset_engagement()
        self._last_time_us = self._behind[0] - 1
        self._say(SEV_WARNING, f"companion: plant time reset ({old * 1e-6:.1f} s -> "
                               f"{t * 1e-6:.1f} s), resync")

    # ------------------------------------------------------------------ link supervision
    def on_link_timeout(self) -> None:
        """Called by an adapter when no frame arrived for ``link_loss_s`` of its own clock."""
        if self.state != "link-lost":
            self.counters["link_lost"] += 1
            self._prev_state = self.state
            self.state = "link-lost"
            # no release is inferred from this: the next frame says whether the plant still
            # has the override engaged (a stalled plant) or took the motors back (re-engage)
            self._say(SEV_WARNING, "companion: link lost, override stopped")
        self.detector.reset_history()

    # ------------------------------------------------------------------ main entry
    def step(self, frame: SensorFrame, control: bool = True) -> OverrideCommand:
        """One tick: estimate, detect, reconfigure, and (``control``) fly.

        ``control=False`` is for the older frames of a backlog that will not be answered
        (``companion.link`` after a stall of this process): the estimator and the detector
        take the frame, the controller does not run, the answer carries no command. A
        command computed from a state hundreds of milliseconds old would reach the motors
        only after the backlog, at the wrong time; the newest frame gets the command."""
        c = self.counters
        t = int(frame.time_us)
        if t <= self._last_time_us:
            if t < self._last_time_us and (not self._behind or t > self._behind[-1]):
                self._behind.append(t)
                if len(self._behind) >= RESYNC_FRAMES:  # in order among themselves: the
                    self._time_reset(t)  # plant's clock restarted, not a stray datagram
            else:
                self._behind.clear()
            if t <= self._last_time_us:
                c["frames_duplicate" if t == self._last_time_us else "frames_out_of_order"] += 1
                return OverrideCommand(time_us=t)  # never act on stale data
        self._behind.clear()
        gap_s = (t - self._last_time_us) * 1e-6 if self._last_time_us >= 0 else 0.0
        self._last_time_us = t
        c["frames"] += 1
        if gap_s > self.cfg.link_loss_s:
            c["gaps"] += 1
            self.on_link_timeout()
        if self.state == "link-lost":
            self.state = getattr(self, "_prev_state", "monitoring")
            self._say(SEV_NOTICE, "companion: link back")
        self._sync_engagement(frame)
        self._vz_before_m_s = float(self.ekf.vel_N_m_s[2]) if self.ekf.initialised else 0.0
        if not self.ekf.process(frame):
            c["frames_no_imu"] += 1
            return self._answer(t, None)
        if self.ekf.status.converged and self.converged_at_us < 0:
            self.converged_at_us = t
            self._say(SEV_INFO, "companion: EKF converged")
            if self.state == "converging":
                self.state = "monitoring"
        self._navigation(t)
        # ---- detection
        if self.ekf.initialised and frame.motors is not None:
            height = -self.ekf.pos_N_m[2]
            airborne = bool(frame.armed and self.converged and height > self.cfg.min_height_m)
            dts = self._tick_dts()
            rpm = frame.rpm.omega_rpm if frame.rpm is not None else None
            dets = self.detector.update(t, self.ekf.omega_mean_B_rad_s,
                                        self.ekf.accel_mean_B_m_s2, frame.motors.command, dts,
                                        airborne, rpm)
            for d in dets:
                self._on_detection(d, frame)
        self._maybe_start_plugin(frame)
        # ---- control
        cmd = None
        if self.controller is not None and not self._released:
            if not frame.armed:
                self._release(t, "disarmed")
            elif not control:
                c["control_skipped"] = c.get("control_skipped", 0) + 1
                return OverrideCommand(time_us=t)
            else:
                cmd = self._control(frame)
        return self._answer(t, cmd)

    def _navigation(self, t: int) -> None:
        """Navigation health (companion.navhealth): report it, and after
        ``nav.land_after_s`` without GPS ask the autopilot to land while we fly the vehicle."""
        for sev, text in self.nav.update(t, self.ekf):
            self._say(sev, text)
        if self.nav.land_due(t) and self.overriding and self.state == "overriding":
            self._say(SEV_CRITICAL, f"nav: no GPS for {self.nav.without_gps_s(t):.0f} s, landing")
            self._actions.append("land")
            self.state = "landing"

    def _tick_dts(self) -> np.ndarray:
        """The tick's IMU sample intervals (s), clipped to [0.1, 5] ms; the first is taken equal
        to the second. Sets ``_tick_s`` (their unclipped sum). One compiled call."""
        t = getattr(self.ekf, "last_imu_time_us", None)
        if t is None or len(t) == 0:
            return np.full(4, 1e-3)
        if not isinstance(t, np.ndarray) or t.dtype != np.int64:
            t = np.asarray(t, dtype=np.int64)
        out = np.empty(len(t))
        self._tick_s = _tick_intervals(t, 1.0 / self.af.sensors.imu.rate_hz, out)
        return out

    def _answer(self, t: int, cmd) -> OverrideCommand:
        if cmd is None or not self.cfg.enable_override:
            release = self._released and self._engaged_sent
            if release:
                self._engaged_sent = False
            elif self._plant_engaged and not self.overriding:
                # engaged at the plant but not wanted (e.g. left by a companion that was
                # restarted, or shadow mode): our echo would freeze the motors, hand them back
                req = self._release_req_us
                if req is None or t - req >= ENGAGE_WAIT_US:
                    self._release_req_us = t
                    self.counters["unwanted_releases"] = self.counters.get(
                        "unwanted_releases", 0) + 1
                    release = True
            return OverrideCommand(time_us=t, release=release)
        engage = self._want_engage(t)
        self._last_cmd = cmd
        return OverrideCommand(time_us=t, command=cmd, engage=engage)

    def _release(self, t: int, why: str) -> None:
        self._released = True
        self._released_since_engaged = True
        self._shaper = ReferenceShaper()  # a later override starts on the target again
        self.state = "monitoring"
        self._say(SEV_INFO, f"companion: override released ({why})")

    # ------------------------------------------------------------------ reconfiguration
    def _warm_controller(self) -> None:
        """Build and step the default controller for motor 1 failed once, now.

        The first override tick must not pay for loading (or, on a fresh machine, compiling)
        the allocator's numba kernel and solving the controller's Riccati equations: in real
        time that delayed the first command by several ticks. The reference shaper's kernel
        is loaded too (its first call took 0.14 s: at 2x speed a 0.3 s gap in the commands
        right after a failure, and a crash in a stress flight)."""
        self.ekf.R_NB  # noqa: B018 - the attitude every control tick reads: a numba kernel
        # first loaded in the isolating tick (6 ms)
        z = np.zeros(3)
        w = ReferenceShaper()
        w.step(z, z, self._tick_s)
        w.step(z, z, self._tick_s)
        if self._factory is not None or self.af.n_rotors < 4:
            return
        if self.cfg.strategy != "paper":
            from .control.spin import warm_spin

            for m in range(1, self.af.n_rotors + 1):  # the sets a spin flies (quadrotors)
                if plan(self.af, (m,), None, self.cfg.strategy).name == "spin":
                    warm_spin(self.af, (m,), self._tick_s)
        s = plan(self.af, (1,), None, "auto" if self.cfg.strategy == "paper" else self.cfg.strategy)
        c = CascadeController(self.af, s, self._tick_s)
        z = np.zeros(3)
        c.step(ControlInput(pos_N_m=z.copy(), vel_N_m_s=z.copy(), R_NB=np.eye(3),
                            omega_B_rad_s=z.copy(), pos_ref_N_m=z.copy(),
                            vel_ref_N_m_s=z.copy()))

    def _maybe_start_plugin(self, frame: SensorFrame) -> None:
        """A nominal plug-in (``plugin_engage_height_m``): take the healthy vehicle over once
        converged, armed and above the height; once per flight (a release stays a release)."""
        h = self.cfg.plugin_engage_height_m
        if (h is None or self._factory is None or self.controller is not None
                or getattr(self, "_plugin_started", False) or not self.cfg.enable_override
                or not frame.armed or not self.converged
                or -float(self.ekf.pos_N_m[2]) < h):
            return
        self._plugin_started = True
        n = self.af.n_rotors
        s = Strategy(name="plugin", failure_class="full", effectiveness=np.ones(n),
                     yaw_mode="held", note="plug-in controller on the healthy vehicle")
        self.strategy = s
        self.controller = self._factory(self.af, s, self._tick_s)
        self._released = False
        self.state = "overriding"
        if self._hold_N_m is None:
            self._hold_N_m = self.ekf.pos_N_m.copy()
        self._say(SEV_NOTICE, "companion: plug-in controller engaged")

    def _on_detection(self, d: Detection, frame: SensorFrame) -> None:
        det = self.detector
        failed = tuple(sorted(det.failed))
        if d.kind == "restored":
            self._on_restored(d, failed)
            return
        first_ever = self.detection_time_us < 0
        if first_ever:
            self.detection_time_us = d.time_us
        self.detections.append(d)
        changed = failed != self.failed or self.strategy is None or d.kind == "partial"
        self.failed = failed
        if not changed:
            return
        s = plan(self.af, failed, det.effectiveness, self.cfg.strategy)
        self.strategy = s
        self.counters["reconfigurations"] += 1
        self._build_controller(s, frame)
        self._released = False
        if self.state not in ("landing",):
            self.state = "overriding"
        if self._hold_N_m is None:
            self._hold_N_m = self.ekf.pos_N_m.copy()
        if d.first:
            what = (f"motor {d.motor} failed" if d.kind == "complete" or d.effectiveness < 0.7
                    else f"motor {d.motor} at {d.effectiveness:.0%}")
            # name the class of the set with this motor out (a first isolation of a complete
            # failure still shows some thrust while the rotor spins down)
            worst = s if d.kind == "complete" else plan(
                self.af, tuple(sorted(set(failed) | {d.motor})), None, self.cfg.strategy)
            action = self.cfg.on_failure
            if worst.descend:
                action = "land"
            word = {"continue": "continuing", "hold": "holding", "land": "landing"}[action]
            self._say(SEV_CRITICAL, f"{what}, {worst.failure_class}, {word}")
            if action in ("hold", "land"):
                self._actions.append(action)
            if action == "land":
                self.state = "landing"
        elif d.kind == "complete":
            self._say(SEV_WARNING, f"motor {d.motor} confirmed failed, {s.name}")

    def _build_controller(self, s: Strategy, frame: SensorFrame | None) -> None:
        """The controller that flies strategy ``s`` (a reconfiguration: after an isolation or
        a restoration); a cascade takes over the integrators of the one before it."""
        if s.name == "paper":
            self.controller = PaperController(self.af, s, self._tick_s)
        elif s.name == "spin" and self._factory is None:
            from .control.spin import SpinController  # seed 001's spinning hover

            old = self.controller  # a partial loss confirmed complete: the same spin flies on
            if not (isinstance(old, SpinController) and old.s.failed == s.failed):
                self.controller = SpinController(self.af, s, self._tick_s)
        elif self._factory is not None:
            if hasattr(self.controller, "reconfigure"):  # a plug-in already flying: its
                self.controller.reconfigure(s)  # law's states carry on, new allocator
            else:
                self.controller = self._factory(self.af, s, self._tick_s)
        else:
            old = self.controller
            self.controller = CascadeController(self.af, s, self._tick_s)
            if isinstance(old, CascadeController):
                self.controller.int_N = old.int_N.copy()
                self.controller.ref_offset_N = old.ref_offset_N.copy()
            elif frame is not None and frame.target is not None and np.all(np.isfinite(frame.target.pos_N_m)):
                self.controller.ref_offset_N = self.ekf.pos_N_m - np.asarray(
                    frame.target.pos_N_m, float)

    def _on_restored(self, d: Detection, failed: tuple[int, ...]) -> None:
        """A failed motor works again (the detector's probe): with no failure left the
        override goes back to the autopilot, which flies every motor; otherwise the set that
        is left is planned and flown as any reconfiguration."""
        self.detections.append(d)
        self.failed = failed
        self.counters["restorations"] = self.counters.get("restorations", 0) + 1
        if failed:
            s = plan(self.af, failed, self.detector.effectiveness, self.cfg.strategy)
            self._say(SEV_WARNING, f"motor {d.motor} works again, {s.name}")
            self.strategy = s
            self.counters["reconfigurations"] += 1
            self._build_controller(s, None)
            return
        self._say(SEV_WARNING, f"motor {d.motor} works again, autopilot flies every motor")
        self.strategy = None
        self.controller = None
        self._hold_N_m = None
        if not self._released:
            self._release(d.time_us, f"motor {d.motor} restored")

    # ------------------------------------------------------------------ control
    def _target(self, frame: SensorFrame):
        tg = frame.target
        ok = tg is not None and _finite3(tg.pos_N_m)
        if ok:
            pos = np.asarray(tg.pos_N_m, float)
            vel = np.asarray(tg.vel_N_m_s, float)
            if not _finite3(vel):
                vel = np.zeros(3)
            self._hold_N_m = pos.copy()
            yaw = tg.yaw_rad
            if tg.kind == "land" and self.state == "overriding":
                self.state = "landing"
        else:
            pos = self._hold_N_m if self._hold_N_m is not None else self.ekf.pos_N_m.copy()
            vel = np.zeros(3)
            yaw = float("nan")
            if tg is not None and _finite3(tg.vel_N_m_s):
                # a velocity setpoint (PX4's land and offboard velocity): integrate it
                vel = np.asarray(tg.vel_N_m_s, float)
                self._hold_N_m = pos + vel * self._tick_s
                if tg.kind == "land" and self.state == "overriding":
                    self.state = "landing"
            elif tg is not None and tg.kind != "idle":  # idle: the autopilot has no setpoint
                self.counters["targets_invalid"] += 1
        return pos, vel, yaw

    def _on_ground(self, frame: SensorFrame, vel_ref: np.ndarray) -> bool:
        """A land detector in the style of PX4's: while landing, the ground stops the descent
        the setpoint asks for. After ``touchdown_s`` of that (or once the autopilot, having
        detected the landing itself, has no setpoint left) the vehicle is on the ground and
        stays so until it disarms: without this the controller's height loop kept hover thrust
        after touchdown and the vehicle hopped before the autopilot disarmed it."""
        if self._grounded:
            return True
        tg = frame.target
        landing = tg is not None and tg.kind == "land"
        if landing:
            self._landing_seen = True
        elif tg is not None and tg.kind == "idle" and self._landing_seen:
            # the autopilot detected the landing itself and dropped its setpoint
            return self._touch_down("autopilot landed")
        else:
            self._ground_since = None
            return False
        vz = float(self.ekf.vel_N_m_s[2])
        t = frame.time_us
        if vel_ref[2] > 0.2 and self._impact():
            # the accelerometers felt the ground stop the descent: idle at once. Waiting
            # touchdown_s here let the attitude loop answer the impact's jolt with full
            # thrust on two motors, and the vehicle left the ground again for a tick
            return self._touch_down("impact")
        if vel_ref[2] > 0.2 and abs(vz) < 0.15 and self._low_thrust():
            # descent asked for, stopped, and the thrust well below hover: only the ground
            # holds a vehicle up that asks for so little (in the air it would be falling at
            # 0.4 g; a stopped-descent test alone fired 15 m up when a shaped reference
            # started the descent more gently than the autopilot's setpoint)
            if self._ground_since is None:
                self._ground_since = t
            if (t - self._ground_since) * 1e-6 >= self.cfg.touchdown_s:
                return self._touch_down("descent stopped")
        else:
            self._ground_since = None
        return False

    def _low_thrust(self) -> bool:
        """The collective thrust asked for last tick is below ``LOW_THRUST_SHARE`` of the
        weight."""
        out = self.last_output
        if out is None or len(out.wrench_req) < 4:
            return False
        if not np.any(out.wrench_req):
            return True  # a controller that reports no wrench (paper): the stop alone decides
        return float(out.wrench_req[3]) < LOW_THRUST_SHARE * self.af.weight_N

    def _impact(self) -> bool:
        """A touchdown's jolt: specific force beyond what the rotors can give (``IMPACT_G``
        times the weight, above the thrust-to-weight ratio) while descending low over home."""
        e = self.ekf
        f = float(np.linalg.norm(e.accel_mean_B_m_s2))
        limit = self._impact_m_s2
        low = -float(e.pos_N_m[2]) < IMPACT_MAX_HEIGHT_M
        return bool(low and self._vz_before_m_s > 0.1 and f > limit)

    def _touch_down(self, why: str) -> bool:
        self._grounded = True
        self._say(SEV_INFO, f"touchdown ({why}), motors idle")
        return True

    def _control(self, frame: SensorFrame) -> np.ndarray:
        pos, vel, yaw = self._target(frame)
        if self._on_ground(frame, vel):
            # ground idle: running motors at idle, stopped or failed ones stay stopped
            last = self._last_cmd if self._last_cmd is not None else np.zeros(self.af.n_rotors)
            return np.where(np.asarray(last) == MOTOR_STOP, MOTOR_STOP, 0.0)
        e = self.ekf
        # the autopilot's setpoints (planned for six motors: 3 m/s² brakes, descents started
        # mid-brake) through an acceleration- and jerk-limited filter; feedback keeps its
        # full authority for wind
        # Not shaped: a controlled descent without hover (nothing to gain), and an offboard
        # velocity/acceleration stream — an outside controller closing its own loop, which
        # PX4 does not smooth either (the shaper's lag in that loop doubled the offboard
        # follower's cross-track error). The shaper then restarts on the target.
        descending = self.strategy is not None and self.strategy.descend
        stream = frame.target is not None and frame.target.kind in UNSHAPED_KINDS
        t = int(frame.time_us)
        gap = t - self._last_control_us > CONTROL_GAP_RESTART_US
        if gap and self._shaper.started:
            # from the vehicle's state, as PX4's flight tasks start from it: restarted on the
            # target instead (an orbit the shaped reference lagged), a 100 ms stall tilted to
            # 18° (stress flight 12)
            self._shaper.reset(self.ekf.pos_N_m, self.ekf.vel_N_m_s)
            self.counters["shaper_restarts"] = self.counters.get("shaper_restarts", 0) + 1
        if gap and self._last_control_us >= 0 and hasattr(self.controller, "restart"):
            # a plug-in with states of its own (observers, filters) hears of the gap too
            self.controller.restart()
            self.counters["controller_restarts"] = self.counters.get("controller_restarts", 0) + 1
        self._last_control_us = t
        if self.cfg.shape_reference and not descending and not stream:
            pos, vel = self._shaper.step(pos, vel, self._tick_s)
        else:
            self._shaper = ReferenceShaper()
        x = ControlInput(pos_N_m=e.pos_N_m, vel_N_m_s=e.vel_N_m_s, R_NB=e.R_NB,
                         omega_B_rad_s=e.omega_B_rad_s, pos_ref_N_m=pos, vel_ref_N_m_s=vel,
                         yaw_ref_rad=yaw, omega_pred_rpm=self.detector.motor.omega_rpm)
        out = self.controller.step(x)
        self.last_output = out
        self.saturation = out.saturation
        cmd = np.asarray(out.command, float)
        if cmd.shape != (self.af.n_rotors,) or not all(map(math.isfinite, cmd.tolist())):
            # a plugged-in controller returned garbage: keep the last good command
            self.counters["controller_invalid"] = self.counters.get("controller_invalid", 0) + 1
            return self._last_cmd
        probe = self.detector.probe_command(frame.time_us)
        if probe is not None:  # a failed motor is probed for restoration (companion.fdi)
            cmd = cmd.copy()
            cmd[probe[0] - 1] = probe[1]
        return cmd


@njit
def _tick_intervals(t_us, first_s, out):
    """``out[i]`` = the interval before sample i (s) clipped to [0.1, 5] ms, the first one
    equal to the second (``first_s`` for a single sample); returns their unclipped sum."""
    k = t_us.shape[0]
    total = 0.0
    for i in range(k):
        if i > 0:
            d = (t_us[i] - t_us[i - 1]) * 1e-6
        elif k > 1:
            d = (t_us[1] - t_us[0]) * 1e-6
        else:
            d = first_s
        total += d
        out[i] = min(max(d, 1e-4), 5e-3)
    return total


def _finite3(v) -> bool:
    """The three elements of a vector finite (the per-tick checks: cheaper than numpy's, and
    than iterating over a numpy array); a vector of another length is not a 3-vector."""
    return (len(v) == 3 and math.isfinite(v[0]) and math.isfinite(v[1])
            and math.isfinite(v[2]))
