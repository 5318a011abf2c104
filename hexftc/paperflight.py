"""In-process flights of a plug-in controller on the plant, from a paper's initial state.

The companion's controllers (``companion/control/``: ``step(ControlInput) -> ControlOutput``)
normally fly only after a failure is isolated, on the EKF's estimate. Seeds 004 and 002 are
*nominal* controllers simulated from a given initial state (position, velocity, attitude),
so this module flies one from the first tick:

* the plant (:class:`sitl_plant.vehicle.Vehicle`, truthful physics: motor lag and limits,
  drag, sensor noise) starts armed in the air, its truth state set to the paper's
  (``Physics.reset``), the override engaged at once;
* every tick the controller gets a :class:`ControlInput` and its command goes to
  ``submit_override``, moving the motors from the next tick (the harness's latency);
* ``state="truth"``: the input is the plant's truth (as the papers' simulations have it;
  labelled so in every result). ``state="ekf"``: the companion's EKF
  (``companion.estimation.ErrorStateEkf``) fed the SensorFrames, after it converged while
  the plant's autopilot held the start point (the initial velocity and attitude are then the
  hover's, not the paper's).

Scheduled ``actions`` ``(t_s, callable(vehicle))`` run before the tick at ``t_s`` (a motor
failure, a payload). Seeded, no wall clock. Returns arrays for scoring
(:mod:`hexcore.scoring`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from companion.control.controller import ControlInput
from hexcore.airframe import Airframe, load_airframe
from hexcore.effectiveness import hover_rpm
from hexcore.frames import euler_from_quat, quat_from_euler, quat_to_dcm, tilt_angle_rad
from sitl_plant.config import PlantConfig
from sitl_plant.vehicle import Vehicle

__all__ = ["InitialState", "PaperFlight", "fly"]


@dataclass(frozen=True)
class InitialState:
    pos_N_m: tuple[float, float, float]
    vel_N_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # roll, pitch, yaw


@dataclass
class PaperFlight:
    """What was flown and measured (truth at the tick rate)."""

    airframe: str
    state_source: str
    t_s: np.ndarray
    pos_N_m: np.ndarray
    vel_N_m_s: np.ndarray
    euler_deg: np.ndarray  # roll, pitch, yaw
    tilt_deg: np.ndarray
    omega_rpm: np.ndarray
    saturation: np.ndarray
    info: list = field(default_factory=list)
    events: list = field(default_factory=list)
    crashed: bool = False
    crash: dict | None = None
    aborted: str = ""  # why the flight stopped early (diverged, crashed), else ""


def _input_from_truth(v: Vehicle) -> ControlInput:
    tr = v.truth
    q = np.asarray(tr.q_NB, float)
    return ControlInput(pos_N_m=np.asarray(tr.pos_N_m, float).copy(),
                        vel_N_m_s=np.asarray(tr.vel_N_m_s, float).copy(), R_NB=quat_to_dcm(q),
                        omega_B_rad_s=np.asarray(tr.omega_B_rad_s, float).copy(),
                        pos_ref_N_m=np.full(3, np.nan), vel_ref_N_m_s=np.zeros(3))


def fly(controller_factory, airframe: Airframe | str | None, initial: InitialState,
        duration_s: float, *, plant: PlantConfig | None = None, seed: int = 0,
        state: str = "truth", actions=(), record_info=None, failure=None,
        strategy: str = "auto", reference=None) -> PaperFlight:
    """Fly ``controller_factory(airframe)`` (a callable returning an object with
    ``step(ControlInput) -> ControlOutput``) for ``duration_s`` from ``initial``.

    ``reference(t_s) -> (pos_N_m, vel_N_m_s, yaw_rad)``: the path target handed to the
    controller every tick (a tracking controller's; seed 004's ignores it). A start at or
    below 0.5 m is on the ground at rest: armed, the controller takes off.
    ``record_info(out) -> dict`` picks what of each ``ControlOutput.info`` to keep.
    ``failure=(t_s, motor, isolate_after_s)``: the motor fails (ground truth, the plant's
    event) at ``t_s`` and ``isolate_after_s`` later the controller is reconfigured
    (``reconfigure(plan(airframe, (motor,), preference=strategy))``: the companion's
    strategy for that set, its allocator) — an oracle isolation standing in for the
    companion's detector, whose measured latency is 12-16 ms (docs/companion.md).
    """
    from hexcore.errors import ConfigError, SimulationError

    if state not in ("truth", "ekf"):
        raise ConfigError(f"state source must be truth or ekf (got {state!r})")
    af = airframe if isinstance(airframe, Airframe) else load_airframe(airframe)
    alt = -float(initial.pos_N_m[2])
    on_ground = alt <= 0.5
    if on_ground and (state == "ekf" or any(initial.vel_N_m_s) or any(initial.euler_deg[:2])):
        raise ConfigError("a ground start is at rest and level, on the truth state")
    base = plant or PlantConfig()
    from dataclasses import replace

    pc = replace(base, initial_altitude_m=0.0 if on_ground else alt,
                 initial_yaw_deg=float(initial.euler_deg[2]))
    v = Vehicle(af, pc, seed=seed)
    ekf = None
    if state == "ekf":
        from companion.estimation import EkfConfig, ErrorStateEkf

        ekf = ErrorStateEkf(af, EkfConfig())
        v.goto(np.asarray(initial.pos_N_m, float))
        # the autopilot flies to and holds the start point while the EKF converges
        for _ in range(int(round(30.0 / v.tick_dt_s))):
            ekf.process(v.tick())
            if ekf.status.converged and v.time_s > 8.0:
                break
        if not ekf.status.converged:
            raise SimulationError("EKF did not converge within 30 s")
    elif on_ground:
        res = v.arm()
        if res.result != 0:
            raise SimulationError(f"the plant refused to arm: {res.reason}")
    else:
        r, p, y = (math.radians(a) for a in initial.euler_deg)
        v.physics.reset(pos_N_m=initial.pos_N_m, vel_N_m_s=initial.vel_N_m_s,
                        q_NB=quat_from_euler(r, p, y),
                        omega_rpm=np.full(af.n_rotors, hover_rpm(af)), on_ground=False)
    ctrl = controller_factory(af)
    v.engage_override(True)
    t0 = v.time_s
    actions = list(actions)
    if failure is not None:
        from companion.control.strategies import plan

        t_f, motor, lag = failure
        v.schedule_motor_failure(int(motor), t0 + float(t_f), "off")
        actions.append((float(t_f) + float(lag), lambda _v: ctrl.reconfigure(
            plan(af, (int(motor),), None, strategy))))
    pending = sorted(((t0 + t, i, fn) for i, (t, fn) in enumerate(actions)),
                     key=lambda a: a[:2])
    n = int(round(duration_s / v.tick_dt_s))
    rec = {k: [] for k in ("t", "p", "v", "e", "tilt", "w", "sat")}
    info = []
    aborted = ""
    frame = None
    for _ in range(n):
        while pending and pending[0][0] <= v.time_s + 1e-9:
            pending.pop(0)[2](v)
        if reference is not None:
            pr, vr, yr = reference(v.time_s - t0)
        else:
            pr, vr, yr = np.full(3, np.nan), np.zeros(3), float("nan")
        if ekf is None:
            x = _input_from_truth(v)
        else:
            e = ekf
            x = ControlInput(pos_N_m=e.pos_N_m.copy(), vel_N_m_s=e.vel_N_m_s.copy(),
                             R_NB=e.R_NB.copy(), omega_B_rad_s=e.omega_B_rad_s.copy(),
                             pos_ref_N_m=np.zeros(3), vel_ref_N_m_s=np.zeros(3))
        x.pos_ref_N_m = np.asarray(pr, float)
        x.vel_ref_N_m_s = np.asarray(vr, float)
        x.yaw_ref_rad = float(yr)
        out = ctrl.step(x)
        cmd = np.asarray(out.command, float)
        if not v.submit_override(cmd):
            aborted = f"controller gave an invalid command at t = {v.time_s - t0:.3f} s"
            break
        try:
            frame = v.tick()
        except SimulationError as err:
            aborted = str(err)
            break
        if ekf is not None:
            ekf.process(frame)
        tr = v.truth
        q = np.asarray(tr.q_NB, float)
        rec["t"].append(v.time_s - t0)
        rec["p"].append(np.array(tr.pos_N_m, float))
        rec["v"].append(np.array(tr.vel_N_m_s, float))
        rec["e"].append(np.degrees(euler_from_quat(q)))
        rec["tilt"].append(math.degrees(tilt_angle_rad(q)))
        rec["w"].append(np.array(tr.omega_rpm, float))
        rec["sat"].append(float(out.saturation))
        if record_info is not None:
            info.append(record_info(out))
        if v.crashed:
            aborted = "crashed"
            break
    arr = {k: np.asarray(val, float) for k, val in rec.items()}
    return PaperFlight(airframe=af.name, state_source=state, t_s=arr["t"], pos_N_m=arr["p"],
                       vel_N_m_s=arr["v"], euler_deg=arr["e"], tilt_deg=arr["tilt"],
                       omega_rpm=arr["w"], saturation=arr["sat"], info=info,
                       events=[(e.time_us * 1e-6 - t0, e.kind, dict(e.data)) for e in v.events],
                       crashed=bool(v.crashed), crash=v.crash_info, aborted=aborted)
