"""Seed 000 reproduced: examples (a), (b), (c) of Section 4, ideal and with real motors.

The paper's setting ("ideal actuator", labelled so everywhere): motor speeds are whatever the
controller asks, instantly, with no limits; ``u = ω²`` may even go negative (a rotor spinning
backwards with reversed thrust). The same scenarios are then run with the airframe's motors as
they are: each commanded speed is clipped to the analysis range ``[0, ω_max]`` (an ESC can
stop a motor) and reached through the first-order lag ``τ`` of the airframe file.

- (a) Figs. 9–10: open loop, Theorem 3 speeds (motor 1 failed, motor 4 stopped), 1 s from
  level hover at 3 m. Ideal: the vehicle starts exactly at the operating point. Real: it
  starts at the six-motor hover speed when motor 1 dies, and the other motors reach the
  Theorem 3 speeds through the lag.
- (b) Figs. 11–15: the linearised closed loop (eq. 3.25) with K of eq. 4.6 and the
  variational translation (eq. 3.26), ψ(0) = 0.00174533 rad (0.1°), 0.1 s.
- (c) Figs. 15–19: the nonlinear closed loop (eqs. 3.27, 3.30) with the same K, same start.
  The real run is also continued to 1 s to show what follows the saturation.

:func:`reproduce` is pure (numbers and trajectories, scipy's ``solve_ivp``); :func:`write_outputs`
does the I/O (matplotlib with the Agg backend, PNGs and ``summary.json``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from hexcore.airframe import Airframe
from hexcore.effectiveness import effectiveness_matrix, hover_rpm
from hexcore.gains import (
    SEED000_EQ46_MAGNITUDES_1E11,
    SEED000_POLES,
    closed_loop_eigenvalues,
    place_seed000,
)
from hexcore.linearize import (
    SEED000_STATE_ORDER,
    controllability_rank,
    full_u,
    inertia_tuples,
    jacobians,
    rotational_rhs,
    translational_accel_N,
)
from hexcore.trim import theorem3

__all__ = ["Run", "Actuator", "simulate", "reproduce", "write_outputs", "PSI0_RAD", "FAILED"]

#: Example (b)/(c) initial yaw error (rad): 0.1°.
PSI0_RAD = 0.00174533
FAILED = (1,)
START_HEIGHT_M = 3.0
TUMBLE_RAD = np.radians(80.0)  # stop a run when roll or pitch passes this (Euler singularity)


@dataclass(frozen=True)
class Actuator:
    """How commanded squared speeds become actual ones.

    ``ideal``: instantly, unlimited, may be negative (seed 000's setting). Otherwise each
    commanded ω is clipped to ``[omega_lo_rpm, omega_hi_rpm]`` and followed with lag ``tau_s``.
    """

    ideal: bool
    omega_lo_rpm: float = 0.0
    omega_hi_rpm: float = np.inf
    tau_s: float = 0.0

    @property
    def label(self) -> str:
        if self.ideal:
            return "ideal actuator (seed 000: no limits, no lag)"
        lag = f"lag {1e3 * self.tau_s:g} ms" if self.tau_s > 0 else "no lag"
        return f"real limits [{self.omega_lo_rpm:g}, {self.omega_hi_rpm:g}] rpm, {lag}"

    @property
    def has_state(self) -> bool:
        return not self.ideal and self.tau_s > 0


@dataclass
class Run:
    """One simulated scenario. Arrays have one row per output time."""

    name: str
    actuator: Actuator
    t_s: np.ndarray
    x_rot: np.ndarray  # (N, 6): ψ, θ, φ (rad), ψ̇, θ̇, φ̇ (rad/s); deviations in (b)
    pos_N_m: np.ndarray  # (N, 3): NED position (deviation in (b))
    vel_N_m_s: np.ndarray  # (N, 3)
    du_cmd_rpm2: np.ndarray  # (N, m): commanded δu of the remaining motors
    du_act_rpm2: np.ndarray  # (N, m): actual δu
    omega_act_rpm: np.ndarray  # (N, m): actual speed (NaN where the ideal u is negative)
    motors: tuple[int, ...]
    u_op_rpm2: np.ndarray  # (m,)
    stopped_reason: str = ""
    extra: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- simulation
def _actual_u(act: Actuator, u_cmd, omega_state):
    """(u actual, commanded ω after clipping) for the current motor state."""
    if act.ideal:
        return u_cmd, None
    u_clip = np.clip(u_cmd, act.omega_lo_rpm**2, act.omega_hi_rpm**2)
    if act.tau_s <= 0:
        return u_clip, None
    return omega_state**2, np.sqrt(u_clip)


def simulate(name, af, act, t_end, x0_rot, pos0, vel0, omega0, u_op_rem, K, remaining,
              linear=None, n_out=1001):
    """Integrate one scenario with ``solve_ivp`` (RK45, rtol 1e-9).

    ``x0_rot``: (ψ, θ, φ, ψ̇, θ̇, φ̇) at t = 0 (deviations from the level operating point);
    ``pos0``/``vel0``: NED; ``omega0``: motor speeds (rpm) at t = 0 when the actuator has lag;
    ``u_op_rem``: operating-point u of the ``remaining`` motors; ``K``: δu = −K δx, or ``None``
    for open loop. ``linear=(F, G, Jx, Ju)`` integrates the variational model (eqs. 3.25–3.26:
    δẍ = F δx + G δu, δr̈ = Jx δη + Ju δu) instead of the nonlinear one (eqs. 3.27, 3.30).
    Nonlinear runs stop when roll or pitch pass 80° (the Euler model's singularity is at 90°).
    """
    m = len(remaining)
    cols = [i - 1 for i in remaining]
    B6 = effectiveness_matrix(af)
    inertia = inertia_tuples(af)
    u_all = np.zeros(af.n_rotors)

    def u_command(x_rot):
        if K is None:
            return u_op_rem.copy()
        return u_op_rem - K @ x_rot  # x_op = 0

    def rhs(t, y):
        x_rot, vel = y[0:6], y[9:12]
        omega = y[12:12 + m] if act.has_state else None
        u_cmd = u_command(x_rot)
        u_act, w_cmd = _actual_u(act, u_cmd, omega)
        if linear is None:
            u_all[cols] = u_act
            dx = rotational_rhs(af, x_rot, u_all, B6, inertia)
            acc = translational_accel_N(af, x_rot[0:3], u_all, B6)
        else:
            F, G, Jx, Ju = linear
            du = u_act - u_op_rem
            dx = F @ x_rot + G @ du
            acc = Jx @ x_rot[0:3] + Ju @ du
        out = [dx, vel, acc]
        if act.has_state:
            out.append((w_cmd - omega) / act.tau_s)
        return np.concatenate(out)

    def tumble(t, y):
        return TUMBLE_RAD - max(abs(y[1]), abs(y[2]))

    tumble.terminal = True
    y0 = np.concatenate([x0_rot, pos0, vel0] + ([omega0] if act.has_state else []))
    t_eval = np.linspace(0.0, t_end, n_out)
    sol = solve_ivp(rhs, (0.0, t_end), y0, method="RK45", t_eval=t_eval, rtol=1e-9,
                    atol=1e-12, max_step=(2e-4 if not act.ideal else 1e-3),
                    events=None if linear is not None else tumble)
    if sol.status < 0:  # pragma: no cover - integration failure is a bug
        raise RuntimeError(f"seed000 {name}: ODE solver failed: {sol.message}")
    Y = sol.y.T
    x_rot = Y[:, 0:6]
    du_cmd = np.array([u_command(x) for x in x_rot]) - u_op_rem
    if act.has_state:
        omega_act = Y[:, 12:12 + m]
        u_act = omega_act**2
    else:
        u_act = np.array([_actual_u(act, u, None)[0] for u in du_cmd + u_op_rem])
        omega_act = np.where(u_act >= 0, np.sqrt(np.abs(u_act)), np.nan)
    reason = ""
    if sol.status == 1:
        reason = (f"roll or pitch passed {np.degrees(TUMBLE_RAD):.0f} deg at "
                  f"t = {sol.t_events[0][0]:.3f} s: the vehicle tumbles")
    return Run(name=name, actuator=act, t_s=sol.t, x_rot=x_rot, pos_N_m=Y[:, 6:9],
               vel_N_m_s=Y[:, 9:12], du_cmd_rpm2=du_cmd, du_act_rpm2=u_act - u_op_rem,
               omega_act_rpm=omega_act, motors=tuple(remaining), u_op_rpm2=u_op_rem,
               stopped_reason=reason)


def _translational_jacobians(af, u_op_all, failed):
    remaining = [m for m in range(1, af.n_rotors + 1) if m not in failed]
    B6 = effectiveness_matrix(af)

    def f(eta, ur):
        return translational_accel_N(af, eta, full_u(af, failed, ur), B6)

    u_rem = u_op_all[[m - 1 for m in remaining]]
    return jacobians(f, np.zeros(3), u_rem, 1e-6, 1e-6 * af.motor.omega_max_rpm**2)


def reproduce(af: Airframe, t_end_a_s: float = 1.0, t_end_bc_s: float = 0.1,
              t_end_extended_s: float = 1.0) -> tuple[dict, dict[str, Run]]:
    """Run examples (a)–(c), ideal and real. Returns ``(summary, runs)``; no I/O."""
    t3 = theorem3(af, FAILED)
    if not t3.exists:  # pragma: no cover - the seed airframe always has one
        raise RuntimeError(f"no Theorem 3 solution for motor 1 failed on {af.name}: {t3.reason}")
    K, F, G, remaining = place_seed000(af, FAILED, SEED000_POLES)
    cols = [m - 1 for m in remaining]
    u_op = t3.u_rpm2[cols]
    omega_op = np.sqrt(u_op)
    Jx, Ju = _translational_jacobians(af, t3.u_rpm2, FAILED)
    ideal = Actuator(ideal=True)
    real = Actuator(ideal=False, omega_lo_rpm=0.0, omega_hi_rpm=af.motor.omega_max_rpm,
                    tau_s=af.motor.time_constant_s)
    limits_only = Actuator(ideal=False, omega_lo_rpm=0.0, omega_hi_rpm=af.motor.omega_max_rpm,
                           tau_s=0.0)
    z3 = np.zeros(3)
    pos0 = np.array([0.0, 0.0, -START_HEIGHT_M])
    x0 = np.zeros(6)
    x0[0] = PSI0_RAD
    w_hover = np.full(len(remaining), hover_rpm(af))

    runs = {
        "a_ideal": simulate("a", af, ideal, t_end_a_s, np.zeros(6), pos0, z3, None, u_op, None,
                             remaining),
        "a_real": simulate("a", af, real, t_end_a_s, np.zeros(6), pos0, z3, w_hover, u_op, None,
                            remaining),
        "b_ideal": simulate("b", af, ideal, t_end_bc_s, x0, z3, z3, None, u_op, K, remaining,
                             linear=(F, G, Jx, Ju)),
        "b_real": simulate("b", af, real, t_end_bc_s, x0, z3, z3, omega_op, u_op, K, remaining,
                            linear=(F, G, Jx, Ju)),
        "c_ideal": simulate("c", af, ideal, t_end_bc_s, x0, pos0, z3, None, u_op, K, remaining),
        "c_real": simulate("c", af, real, t_end_bc_s, x0, pos0, z3, omega_op, u_op, K, remaining),
        "c_real_extended": simulate("c", af, real, t_end_extended_s, x0, pos0, z3, omega_op,
                                     u_op, K, remaining, n_out=2001),
        "c_limits_only_extended": simulate("c", af, limits_only, t_end_extended_s, x0, pos0, z3,
                                            None, u_op, K, remaining, n_out=2001),
    }
    dev = np.abs(np.abs(K) / 1e11 - SEED000_EQ46_MAGNITUDES_1E11)
    nz = SEED000_EQ46_MAGNITUDES_1E11 > 0
    rel = dev[nz] / SEED000_EQ46_MAGNITUDES_1E11[nz]
    eig = closed_loop_eigenvalues(F, G, K)

    def run_summary(r: Run) -> dict:
        lo = r.actuator.omega_lo_rpm**2 - r.u_op_rpm2 if not r.actuator.ideal else None
        out = {
            "actuator": r.actuator.label,
            "t_end_s": float(r.t_s[-1]),
            "max_abs_angle_rad": float(np.max(np.abs(r.x_rot[:, 0:3]))),
            "final_angles_rad": {k: float(v) for k, v in zip(("psi", "theta", "phi"),
                                                               r.x_rot[-1, 0:3], strict=True)},
            "max_abs_du_cmd_rpm2": float(np.max(np.abs(r.du_cmd_rpm2))),
            "min_u_cmd_rpm2": float(np.min(r.du_cmd_rpm2 + r.u_op_rpm2)),
            "max_u_cmd_rpm2": float(np.max(r.du_cmd_rpm2 + r.u_op_rpm2)),
            "max_abs_pos_dev_m": float(np.max(np.abs(r.pos_N_m - r.pos_N_m[0]))),
            "max_abs_vel_m_s": float(np.max(np.abs(r.vel_N_m_s))),
            "stopped": r.stopped_reason or None,
        }
        if lo is not None:
            hi = r.actuator.omega_hi_rpm**2 - r.u_op_rpm2
            sat = (r.du_cmd_rpm2 < lo - 1.0) | (r.du_cmd_rpm2 > hi + 1.0)
            out["fraction_of_time_any_command_beyond_limits"] = float(np.mean(np.any(sat, axis=1)))
        return out

    summary = {
        "paper": "seed 000: hexarotor operating points and state feedback after complete motor "
                 "failures, Section 4 examples (a)-(c)",
        "airframe": af.name,
        "hover_rpm_six_motors": hover_rpm(af),
        "failed": list(FAILED),
        "theorem3": {"rpm": t3.omega_rpm.tolist(), "stopped": list(t3.stopped),
                     "add_on_rows_Q": t3.addon_rows.tolist()},
        "gain": {
            "construction": "K = G_acc^+ [diag(l_i l_i+3), -diag(l_i + l_i+3)] (decoupling, "
                            "minimum-norm right inverse; see docs/analysis.md)",
            "poles": list(SEED000_POLES),
            "state_order": list(SEED000_STATE_ORDER),
            "motor_order": list(remaining),
            "K_rpm2_per_state": K.tolist(),
            "eq46_magnitudes_1e11": SEED000_EQ46_MAGNITUDES_1E11.tolist(),
            "max_abs_deviation_from_eq46_1e11": float(np.max(dev)),
            "max_rel_deviation_nonzero_entries": float(np.max(rel)),
            "closed_loop_eigenvalues": eig.real.tolist(),
            "controllability_rank": controllability_rank(F, G),
        },
        "limits_real": {"omega_lo_rpm": real.omega_lo_rpm, "omega_hi_rpm": real.omega_hi_rpm,
                        "tau_s": real.tau_s,
                        "u_op_rpm2": u_op.tolist(),
                        "du_range_rpm2": [[float(real.omega_lo_rpm**2 - u), float(
                            real.omega_hi_rpm**2 - u)] for u in u_op]},
        "initial_psi_rad": PSI0_RAD,
        "examples": {k: run_summary(r) for k, r in runs.items()},
    }
    return summary, runs


# --------------------------------------------------------------------------- I/O
_ANGLE_LABELS = (r"$\psi$ (yaw)", r"$\theta$ (pitch)", r"$\phi$ (roll)")
_RATE_LABELS = (r"$\dot\psi$", r"$\dot\theta$", r"$\dot\phi$")
_NED_LABELS = ("north", "east", "down")


def _motor_colors(motors):
    import matplotlib.pyplot as plt

    cyc = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {mm: cyc[(mm - 1) % len(cyc)] for mm in motors}


_LINE_STYLES = ("-", "--", ":")


def _plot_three(ax, t, Y, labels):
    """Three components against time, told apart by line style."""
    for k in range(3):
        ax.plot(t, Y[:, k], label=labels[k], lw=1.4, ls=_LINE_STYLES[k])


def _finish(ax, title: str, ylabel: str, **legend):
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.legend(**({"fontsize": 7} | legend))
    ax.grid(alpha=0.3)


def _plot_angles(ax, r: Run, deltas: bool, title: str):
    p = r"$\delta$" if deltas else ""
    _plot_three(ax, r.t_s, r.x_rot[:, 0:3], [p + lab for lab in _ANGLE_LABELS])
    peak = float(np.max(np.abs(r.x_rot[:, 0:3])))
    if peak < 1e-9:  # an equilibrium: show it on the paper's scale, not round-off magnified
        ax.set_ylim(-1.0, 1.0)
        ax.text(0.02, 0.05, f"max |angle| = {peak:.1e} rad (round-off)", transform=ax.transAxes,
                fontsize=7)
    _finish(ax, title, "Tait-Bryan angle [rad]")


def _plot_rates(ax, r: Run, title: str):
    _plot_three(ax, r.t_s, r.x_rot[:, 3:6], [r"$\delta$" + lab for lab in _RATE_LABELS])
    _finish(ax, title, "Euler angle rate [rad/s]")


def _plot_pos(ax, r: Run, title: str, height: bool = False):
    if height:
        y = r.pos_N_m * np.array([1.0, 1.0, -1.0])
        _plot_three(ax, r.t_s, y, ["north", "east", "height (up)"])
        _finish(ax, title, "position [m]")
    else:
        _plot_three(ax, r.t_s, r.pos_N_m - r.pos_N_m[0],
                    [r"$\delta$" + lab for lab in _NED_LABELS])
        _finish(ax, title, "position change, NED [m]")


def _plot_vel(ax, r: Run, title: str):
    _plot_three(ax, r.t_s, r.vel_N_m_s, [r"$\delta v$ " + lab for lab in _NED_LABELS])
    _finish(ax, title, "velocity, NED [m/s]")


def _plot_du(ax, r: Run, title: str, limits: Actuator | None = None, actual: bool = False):
    col = _motor_colors(r.motors)
    for j, mm in enumerate(r.motors):
        ax.plot(r.t_s, r.du_cmd_rpm2[:, j], color=col[mm], lw=1.3,
                label=rf"$\delta u_{mm}$ commanded")
        if actual:
            ax.plot(r.t_s, r.du_act_rpm2[:, j], color=col[mm], lw=1.0, ls="--")
    if limits is not None:
        for j, mm in enumerate(r.motors):
            lo = limits.omega_lo_rpm**2 - r.u_op_rpm2[j]
            hi = limits.omega_hi_rpm**2 - r.u_op_rpm2[j]
            ax.axhline(lo, color=col[mm], lw=0.8, ls=":")
            ax.axhline(hi, color=col[mm], lw=0.8, ls=":")
        ax.text(0.02, 0.02, "dotted: what motors can give (omega in [0, omega_max]); "
                + ("dashed: actual" if actual else ""), transform=ax.transAxes, fontsize=6)
    _finish(ax, title, r"$\delta u = \delta(\omega^2)$ [rpm$^2$]", fontsize=6, ncol=2)


def _plot_omega(ax, r: Run, title: str, limits: Actuator | None = None,
                reference_max_rpm: float | None = None):
    col = _motor_colors(r.motors)
    for j, mm in enumerate(r.motors):
        ax.plot(r.t_s, r.omega_act_rpm[:, j], color=col[mm], lw=1.3, label=rf"$\omega_{mm}$")
    neg = ~np.isfinite(r.omega_act_rpm)
    if np.any(neg):
        ax.text(0.3, 0.7, "gaps: u = omega^2 < 0 asked\n(rotor would spin backwards)",
                transform=ax.transAxes, fontsize=6, color="crimson")
    if limits is not None and np.isfinite(limits.omega_hi_rpm):
        ax.axhline(limits.omega_hi_rpm, color="k", lw=0.8, ls=":")
    elif reference_max_rpm is not None:
        ax.axhline(reference_max_rpm, color="k", lw=0.8, ls=":")
        ax.text(0.98, reference_max_rpm, "airframe omega_max (not applied)", fontsize=6,
                ha="right", va="bottom", transform=ax.get_yaxis_transform())
    # ideal runs leave the top right empty once the transient is over; real ones stay below
    # omega_max, where the middle right is clearer
    _finish(ax, title, "motor speed [rpm]", fontsize=6, ncol=3,
            loc="upper right" if limits is None else "center right")


def _save(fig, path: Path, files: list[Path]):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    files.append(path)


def write_outputs(summary: dict, runs: dict[str, Run], out_dir: str | Path) -> list[Path]:
    """Write the PNGs and summary.json into ``out_dir``; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    IDEAL = "IDEAL actuator (seed 000)"
    omega_max = summary["limits_real"]["omega_hi_rpm"]

    # ---- paper figure groups, ideal actuator
    a = runs["a_ideal"]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    _plot_angles(ax[0], a, False, f"Fig. 9 (a): angles, Theorem 3 open loop — {IDEAL}")
    _plot_pos(ax[1], a, f"Fig. 10 (a): position from 3 m — {IDEAL}", height=True)
    _save(fig, out / "fig09-10_example_a_ideal.png", files)

    for key, figs, what in (("b", (11, 12, 13, 14, 15), "linearised closed loop (3.25)"),
                            ("c", (15, 16, 17, 18, 19), "nonlinear closed loop (3.27)")):
        r = runs[f"{key}_ideal"]
        fig, ax = plt.subplots(2, 3, figsize=(14, 7.5))
        _plot_angles(ax[0, 0], r, True, f"Fig. {figs[0]} ({key}): angles")
        _plot_rates(ax[0, 1], r, f"Fig. {figs[1]} ({key}): angle rates")
        _plot_pos(ax[0, 2], r, f"Fig. {figs[2]} ({key}): position change")
        _plot_vel(ax[1, 0], r, f"Fig. {figs[3]} ({key}): velocity")
        _plot_du(ax[1, 1], r, f"Fig. {figs[4]} ({key}): motor signals, K of eq. 4.6")
        _plot_omega(ax[1, 2], r, f"({key}): the motor speeds this asks for",
                    reference_max_rpm=omega_max)
        fig.suptitle(f"Seed 000 example ({key}), {what}, motor 1 failed, motor 4 stopped, "
                     f"psi(0) = 0.1 deg — {IDEAL}", fontsize=10)
        _save(fig, out / f"fig{figs[0]}-{figs[-1]}_example_{key}_ideal.png", files)

    # ---- ideal vs real, side by side
    ra = runs["a_real"]
    fig, ax = plt.subplots(3, 2, figsize=(11, 10), sharex=True)
    for col, r in enumerate((a, ra)):
        head = IDEAL if col == 0 else r.actuator.label + ", starts from six-motor hover"
        _plot_angles(ax[0, col], r, False, f"(a) angles — {head}")
        _plot_pos(ax[1, col], r, "(a) position", height=True)
        _plot_omega(ax[2, col], r, "(a) motor speeds", r.actuator)
    if ra.stopped_reason:
        ax[0, 1].text(0.02, 0.05, ra.stopped_reason, transform=ax[0, 1].transAxes, fontsize=7)
    fig.suptitle("Example (a), Theorem 3 speeds with no feedback: ideal vs real motors",
                 fontsize=11)
    _save(fig, out / "compare_a_ideal_vs_real.png", files)

    for key in ("b", "c"):
        cols = [runs[f"{key}_ideal"], runs[f"{key}_real"]]
        if key == "c":
            cols += [runs["c_limits_only_extended"], runs["c_real_extended"]]
        fig, ax = plt.subplots(3, len(cols), figsize=(5.2 * len(cols), 10), squeeze=False)
        for col, r in enumerate(cols):
            head = IDEAL if r.actuator.ideal else r.actuator.label
            if r.t_s[-1] > 0.2:
                head += f", continued to {r.t_s[-1]:g} s"
            _plot_angles(ax[0, col], r, True, f"({key}) angles — {head}")
            _plot_du(ax[1, col], r, f"({key}) commanded vs possible", None if r.actuator.ideal
                     else r.actuator, actual=not r.actuator.ideal)
            if r.actuator.ideal:
                lim = runs[f"{key}_real"].actuator
                for j, mm in enumerate(r.motors):
                    c = _motor_colors(r.motors)[mm]
                    ax[1, col].axhline(lim.omega_lo_rpm**2 - r.u_op_rpm2[j], color=c, lw=0.8,
                                       ls=":")
                    ax[1, col].axhline(lim.omega_hi_rpm**2 - r.u_op_rpm2[j], color=c, lw=0.8,
                                       ls=":")
                ax[1, col].text(0.02, 0.02, "dotted: what real motors can give",
                                transform=ax[1, col].transAxes, fontsize=6)
            _plot_omega(ax[2, col], r, f"({key}) motor speeds", None if r.actuator.ideal
                        else r.actuator, reference_max_rpm=omega_max)
        fig.suptitle(f"Example ({key}) with K of eq. 4.6: ideal actuator vs the airframe's "
                     f"real motors", fontsize=11)
        _save(fig, out / f"compare_{key}_ideal_vs_real.png", files)

    p = out / "summary.json"
    p.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    files.append(p)
    return files
