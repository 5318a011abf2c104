"""``hexftc analyze``, ``hexftc gains`` and ``hexftc reproduce``: the reconfiguration core's CLI.

It lives in ``hexftc`` because it prints and writes files; the maths it drives is ``hexcore``'s
(pure: no I/O). Each subcommand is ``configure(name, parser)`` + ``run(name, args) -> int`` (see
docs/ARCHITECTURE.md "The CLI"). Values a user can get wrong are parsed here, not by argparse,
so that every mistake is one line naming what is wrong and exit status 2
(:class:`hexcore.errors.ConfigError` / :class:`~hexcore.errors.AirframeError`, printed by
``hexftc.cli``).
"""

from __future__ import annotations

import math
import sys

import numpy as np

from hexcore.cliargs import add_airframe_argument
from hexcore.errors import ConfigError, make_output_dir, parse_number
from hexcore.jsonout import dumps

__all__ = ["configure", "run"]


# --------------------------------------------------------------------------- parsing helpers
def _parse_float(text, what: str) -> float | None:
    return None if text is None else parse_number(text, what)


def _parse_positive(text, what: str) -> float | None:
    return None if text is None else parse_number(text, what, 0.0, lo_open=True)


def _parse_motor_list(text, what: str = "--failed") -> list[int]:
    if text is None or not str(text).strip():
        raise ConfigError(f"{what} is required: the failed motor number(s), e.g. {what} 1 or "
                          f"{what} 1,4")
    out = []
    for part in str(text).replace(" ", "").split(","):
        if not part:
            raise ConfigError(f"{what}: empty entry in {text!r}")
        try:
            out.append(int(part))
        except ValueError:
            raise ConfigError(f"{what}: motor number {part!r} is not an integer") from None
    return out


def _parse_poles(text) -> list[complex]:
    out = []
    for part in str(text).replace(" ", "").split(","):
        if not part:
            raise ConfigError(f"--poles: empty entry in {text!r}")
        try:
            out.append(complex(part.replace("i", "j")))
        except ValueError:
            raise ConfigError(f"--poles: {part!r} is not a number (e.g. -300 or -50+20j)") from None
    return out


def _load(args):
    from hexcore.airframe import load_airframe

    return load_airframe(args.airframe)


def _num(x, nd=6):
    """JSON-friendly float (None for None/NaN)."""
    if x is None:
        return None
    x = float(x)
    return None if math.isnan(x) else round(x, nd)


def _rpm_list(a):
    return None if a is None else [round(float(v), 4) for v in a]


# --------------------------------------------------------------------------- configure
def configure(name: str, parser) -> None:
    add_airframe_argument(parser)
    if name == "analyze":
        parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
        parser.add_argument("--omega-min", metavar="RPM",
                            help="narrow the analysis range from below (default 0: an ESC can "
                                 "stop a motor; the airframe's idle is motor.omega_min_rpm)")
        parser.add_argument("--omega-max", metavar="RPM",
                            help="narrow the analysis range from above (default the airframe's "
                                 "omega_max_rpm)")
        parser.add_argument("--max-failed", metavar="K", default="2",
                            help="analyse every set of 1..K failed motors (default 2)")
        parser.add_argument("--margin-tol", metavar="RPM", default=None,
                            help="margins below this count as zero (default 10 rpm)")
        parser.add_argument("--spin", choices=("auto", "on", "off"), default="auto",
                            help="search the spinning hover (hexcore.spin, ~1 s a set) for sets "
                                 "with no robust level hover: auto = single failures only "
                                 "(default), on = every such set, off = none")
    elif name == "gains":
        parser.add_argument("--failed", metavar="M[,M]",
                            help="failed motor number(s), 1-based, e.g. 1 or 1,4 (required)")
        g = parser.add_mutually_exclusive_group()
        g.add_argument("--poles", metavar="P1,...",
                       help="closed-loop poles (default seed 000's -300,-300,-300,-150,-150,-150); "
                            "write --poles=-300,... so the minus sign is not read as an option")
        g.add_argument("--lqr", action="store_true",
                       help="LQR with Bryson's rule (seed 003 eqs. 51-53) instead of poles")
        parser.add_argument("--method", choices=("seed000", "place_poles"), default="seed000",
                            help="pole placement: seed000 = the decoupling construction that "
                                 "reproduces eq. 4.6 (default); place_poles = scipy's")
        parser.add_argument("--model", choices=("rotational", "full"), default="rotational",
                            help="rotational = seed 000's 6-state model (default); full = the "
                                 "12-state model (NED position/velocity, roll/pitch/yaw, body rates)")
        parser.add_argument("--bryson-angle-rad", metavar="RAD", default="0.1",
                            help="LQR: acceptable angle error (default 0.1 rad)")
        parser.add_argument("--bryson-rate-rad-s", metavar="RAD_S", default="1.0",
                            help="LQR: acceptable rate error (default 1 rad/s)")
        parser.add_argument("--bryson-pos-m", metavar="M", default="1.0",
                            help="LQR, full model: acceptable position error (default 1 m)")
        parser.add_argument("--bryson-vel-m-s", metavar="M_S", default="1.0",
                            help="LQR, full model: acceptable velocity error (default 1 m/s)")
        parser.add_argument("--bryson-du-rpm2", metavar="RPM2", default=None,
                            help="LQR: acceptable motor command change in rpm^2 (default: the "
                                 "smallest room any running motor has to a speed limit)")
        parser.add_argument("--bryson", metavar="SET", choices=("loose", "nominal", "tight"),
                            default=None,
                            help="with --lqr: seed 003's controller, the 12-state reduced model "
                                 "at level hover with Table 6's cost set loose|nominal|tight "
                                 "(--failed optional; hexftc.seed003)")
        parser.add_argument("--json", action="store_true", help="print JSON")
    elif name == "reproduce":
        parser.add_argument("paper", metavar="PAPER", nargs="?",
                            help="which seed paper to reproduce: seed000 or seed003")
        parser.add_argument("--out", metavar="DIR", default=None,
                            help="output directory for PNGs and summary.json "
                                 "(default runs/PAPER)")
        s3 = parser.add_argument_group("seed003 (vehicle A, uam-seed003-a, unless --airframe "
                                       "names another)")
        s3.add_argument("--episodes", metavar="N", default=None,
                        help="episodes per cost set and mean wind speed (default 50; the paper "
                             "flew 500)")
        s3.add_argument("--failure-episodes", metavar="N", default=None,
                        help="rotor-failure episodes per controller (default min(N, 10))")
        s3.add_argument("--companion-episodes", metavar="N", default=None,
                        help="rotor-failure episodes per wind with the companion isolating "
                             "the failure itself (EKF, detector, LQR rebuilt; default "
                             "min(failure episodes, 3); 0: none)")
        s3.add_argument("--duration", metavar="S", default=None,
                        help="episode length (default seed 003's 15 s; shorter only for tests)")
        s3.add_argument("--wind", metavar="V[,V]", default=None,
                        help="mean wind speeds, m/s (default 0,5,...,30)")
        s3.add_argument("--jobs", metavar="N", default=None,
                        help="local worker processes (default 2; 1 = this process)")
        s3.add_argument("--dask", metavar="local|ADDRESS", default=None,
                        help="run the episodes on Dask: a LocalCluster of --jobs workers, or "
                             "an existing scheduler (as hexftc campaign --dask)")
    else:  # pragma: no cover - hexftc.cli only routes the three names above
        raise ValueError(f"hexftc.corecli does not provide {name!r}")


def run(name: str, args) -> int:
    handlers = {"analyze": _run_analyze, "gains": _run_gains, "reproduce": _run_reproduce}
    if name not in handlers:  # pragma: no cover
        raise ValueError(f"hexftc.corecli does not provide {name!r}")
    try:
        return handlers[name](args)
    except BrokenPipeError:  # output piped into e.g. `head`, which closed early: not an error
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


# --------------------------------------------------------------------------- analyze
def _spin_dict(sp):
    """JSON of a :class:`hexcore.spin.SpinSolution` (None when not searched)."""
    if sp is None:
        return None
    def vec(a, nd=6):
        return (None if a is None else [round(float(v), nd) for v in a])
    return {"exists": sp.exists, "feasible": sp.feasible, "margin_rpm": _num(sp.margin_rpm, 3),
            "omega_needed_rpm": _num(sp.omega_needed_rpm, 3), "rpm": _rpm_list(sp.omega_rpm),
            "yaw_rate_rad_s": _num(sp.yaw_rate_rad_s, 4), "tilt_deg": _num(sp.tilt_deg, 4),
            "omega_B_rad_s": vec(sp.omega_B_rad_s), "down_B": vec(sp.down_B),
            "vel_B_m_s": vec(sp.vel_B_m_s), "circle_radius_m": _num(sp.circle_radius_m, 5),
            "thrust_N": _num(sp.thrust_N, 4), "sink_rate_m_s": sp.sink_rate_m_s,
            "residual": None if sp.residual is None else float(f"{sp.residual:.3g}"),
            "note": sp.reason}


def analysis_report(af, omega_min_rpm=None, omega_max_rpm=None, max_failed: int = 2,
                    margin_tol_rpm: float | None = None, spin: str = "auto") -> dict:
    """The JSON document of ``hexftc analyze`` (plain data). ``spin``: which sets with no
    robust level hover get the spinning-hover search (``auto``: single failures)."""
    from hexcore.effectiveness import hover_rpm
    from hexcore.trim import MARGIN_TOL_RPM, analysis_range, analyze_failure, failure_sets

    tol = MARGIN_TOL_RPM if margin_tol_rpm is None else margin_tol_rpm
    lo, hi = analysis_range(af, omega_min_rpm, omega_max_rpm)
    want = {"on": lambda f: True, "off": lambda f: False, "auto": lambda f: len(f) == 1}[spin]
    cases = [analyze_failure(af, f, omega_min_rpm, omega_max_rpm, tol, spin=want(f))
             for f in failure_sets(af.n_rotors, max_failed)]

    def hover(h):
        d = {"feasible": h.feasible, "rank": h.rank, "margin_rpm": _num(h.margin_rpm, 3),
             "rpm": _rpm_list(h.omega_rpm), "margin_raw_rpm": _num(h.margin_raw_rpm, 3),
             "pinned": list(h.pinned), "free_margin_rpm": _num(h.free_margin_rpm, 3)}
        if "Mz" not in h.held:
            d["yaw_torque_Nm"] = _num(h.yaw_torque_Nm, 6)
            d["min_yaw_torque_Nm"] = _num(h.min_yaw_torque_Nm, 6)
        return d

    out_cases = []
    for c in cases:
        t3 = c.theorem3
        out_cases.append({
            "failed": list(c.failed),
            "remaining": list(c.remaining),
            "class": c.classification,
            "theorem3": {"rpm": _rpm_list(t3.omega_rpm), "stopped": list(t3.stopped),
                         "within_limits": t3.within_limits, "note": t3.reason,
                         "add_on_rows": t3.addon_rows.tolist()},
            "yaw_held": hover(c.yaw_held),
            "yaw_relaxed": hover(c.yaw_relaxed),
            "spin": _spin_dict(c.spin),
        })
    counts = {k: sum(1 for c in cases if c.classification == k)
              for k in ("full", "yaw-relaxed", "spin", "boundary", "uncontrollable")}
    return {"airframe": af.name, "airframe_file": af.source, "n_rotors": af.n_rotors,
            "omega_min_rpm": lo, "omega_max_rpm": hi,
            "airframe_idle_rpm": af.motor.omega_min_rpm,
            "hover_rpm": round(hover_rpm(af), 4), "margin_tolerance_rpm": tol,
            "spin_search": spin,
            "class_counts": counts, "cases": out_cases}


def _fmt_margin(h) -> str:
    if not h["feasible"]:
        return "      -"
    return f"{h['margin_rpm']:7.1f}"


def _print_table(rep: dict, out) -> None:
    n = rep["n_rotors"]
    w = 7
    print(f"hexftc analyze: {rep['airframe']} ({n} rotors), every set of failed motors", file=out)
    print(f"  speed range [{rep['omega_min_rpm']:g}, {rep['omega_max_rpm']:g}] rpm "
          f"(airframe idle {rep['airframe_idle_rpm']:g} rpm), six-motor hover "
          f"{rep['hover_rpm']:.2f} rpm" if n == 6 else
          f"  speed range [{rep['omega_min_rpm']:g}, {rep['omega_max_rpm']:g}] rpm, "
          f"all-motor hover {rep['hover_rpm']:.2f} rpm", file=out)
    print(f"  margin: how far every running motor can stay from the range limits (rpm; below "
          f"{rep['margin_tolerance_rpm']:g} rpm counts as 0)", file=out)
    print("", file=out)
    speeds_hdr = " ".join(f"{'m' + str(i):>{w}}" for i in range(1, n + 1))
    hdr1 = (f"{'failed':<8}{'class':<16}{'yaw held':<20}{'yaw relaxed':<28}"
            f"Theorem 3 speeds (ideal, rpm)")
    hdr2 = (f"{'':<8}{'':<16}{'ok':<4}{'rank':>4}{'margin':>9}   "
            f"{'ok':<4}{'rank':>4}{'margin':>9}{'Mz N·m':>9}  {speeds_hdr}  stopped")
    print(hdr1, file=out)
    print(hdr2, file=out)
    print("-" * len(hdr2), file=out)
    for c in rep["cases"]:
        yh, yr, t3 = c["yaw_held"], c["yaw_relaxed"], c["theorem3"]
        mz = "-" if yr.get("yaw_torque_Nm") is None else f"{yr['yaw_torque_Nm'] + 0.0:.3f}"
        mz = "0.000" if mz == "-0.000" else mz
        if t3["rpm"] is None:
            why = ("hover equations inconsistent" if "inconsistent" in t3["note"] else
                   "would need omega^2 < 0" if "omega^2 < 0" in t3["note"] else
                   "underdetermined")
            speeds = f"{'no solution: ' + why:<{(w + 1) * n - 1}}"
            stopped = ""
        else:
            speeds = " ".join(f"{v:{w}.1f}" for v in t3["rpm"])
            stopped = ",".join(map(str, t3["stopped"])) or "-"
            if not t3["within_limits"]:
                stopped += "  (> omega_max)"
        line = (f"{','.join(map(str, c['failed'])):<8}{c['class']:<16}"
                f"{'yes' if yh['feasible'] else 'no':<4}{yh['rank']:>4}{_fmt_margin(yh):>9}   "
                f"{'yes' if yr['feasible'] else 'no':<4}{yr['rank']:>4}{_fmt_margin(yr):>9}"
                f"{mz:>9}  {speeds}  {stopped}")
        print(line.rstrip(), file=out)
    counts = ", ".join(f"{k} {v}" for k, v in rep["class_counts"].items())
    print("", file=out)
    print(f"{len(rep['cases'])} failure sets: {counts}", file=out)
    print("Mz: yaw torque left by the max-margin yaw-relaxed hover. Classes: full = yaw held "
          "with margin; yaw-relaxed = roll/pitch/thrust held with margin (the vehicle turns); "
          "spin = a steady spinning hover with margin (hexcore.spin); "
          "boundary = hover only with a motor on a limit; uncontrollable = no hover.", file=out)
    _print_spin_table(rep, out)


def _print_spin_table(rep: dict, out) -> None:
    rows = [c for c in rep["cases"] if c.get("spin") is not None]
    if not rows:
        return
    n = rep["n_rotors"]
    print("", file=out)
    print("Spinning hover (hexcore.spin: constant body rates, thrust axis tilted about the "
          "vertical spin axis; rotor drag and yaw damping of the airframe):", file=out)
    speeds_hdr = " ".join(f"{'m' + str(i):>7}" for i in range(1, n + 1))
    hdr = (f"{'failed':<8}{'ok':<4}{'margin':>9}{'needs':>8}{'yaw r/s':>9}{'tilt°':>7}"
           f"  {speeds_hdr}  note")
    print(hdr, file=out)
    print("-" * len(hdr), file=out)
    for c in rows:
        sp = c["spin"]
        def fmt(v, w, nd):
            return (f"{'-':>{w}}" if v is None else f"{v:{w}.{nd}f}")
        speeds = (" ".join(f"{v:7.0f}" for v in sp["rpm"]) if sp["rpm"] is not None
                  else f"{'-':<{8 * n - 1}}")
        note = "" if sp["feasible"] else sp["note"]
        print(f"{','.join(map(str, c['failed'])):<8}{'yes' if sp['feasible'] else 'no':<4}"
              f"{fmt(sp['margin_rpm'], 9, 1)}{fmt(sp['omega_needed_rpm'], 8, 0)}"
              f"{fmt(sp['yaw_rate_rad_s'], 9, 2)}{fmt(sp['tilt_deg'], 7, 2)}  {speeds}  {note}"
              .rstrip(), file=out)


def _run_analyze(args) -> int:
    af = _load(args)
    try:
        max_failed = int(args.max_failed)
    except ValueError:
        raise ConfigError(f"--max-failed: not an integer: {args.max_failed!r}") from None
    tol = _parse_float(args.margin_tol, "--margin-tol")
    if tol is not None and tol < 0:
        raise ConfigError(f"--margin-tol: must be >= 0 rpm (got {args.margin_tol})")
    rep = analysis_report(af, _parse_float(args.omega_min, "--omega-min"),
                          _parse_float(args.omega_max, "--omega-max"), max_failed, tol,
                          spin=args.spin)
    if args.json:
        print(dumps(rep, indent=2))  # NaN/inf as null: always valid JSON
    else:
        _print_table(rep, sys.stdout)
    return 0


# --------------------------------------------------------------------------- gains
def _operating_point(af, failed):
    """Level-hover operating point with yaw held: Theorem 3 if it exists, else the yaw-held
    max-margin hover. Returns (u all motors, description dict)."""
    from hexcore.trim import theorem3, yaw_held_hover

    t3 = theorem3(af, failed)
    if t3.exists:
        return t3.u_rpm2, {"source": "theorem3", "rpm": _rpm_list(t3.omega_rpm),
                           "stopped": list(t3.stopped), "within_limits": t3.within_limits}
    yh = yaw_held_hover(af, failed)
    if yh.feasible:
        return yh.u_rpm2, {"source": "yaw_held_max_margin", "rpm": _rpm_list(yh.omega_rpm),
                           "margin_rpm": yh.margin_rpm, "within_limits": True}
    raise ConfigError(
        f"failed motor(s) {','.join(map(str, failed))}: no level hover with yaw held exists "
        f"(Theorem 3: {t3.reason}); the linear models here need that equilibrium "
        f"(see hexftc analyze)")


def gains_report(af, failed, poles=None, lqr: bool = False, method: str = "seed000",
                 model: str = "rotational", bryson_angle_rad: float = 0.1,
                 bryson_rate_rad_s: float = 1.0, bryson_pos_m: float = 1.0,
                 bryson_vel_m_s: float = 1.0, bryson_du_rpm2: float | None = None) -> dict:
    """The JSON document of ``hexftc gains`` (plain data)."""
    from hexcore import gains as G
    from hexcore.linearize import (
        SEED000_STATE_ORDER,
        controllability_rank,
        linearize_full,
        rotational_model_hover,
    )
    from hexcore.trim import analysis_range

    failed = list(af.check_motor_numbers(failed, "failed motor"))
    if not failed:
        raise ConfigError("--failed: give at least one failed motor")
    if len(failed) >= af.n_rotors:
        raise ConfigError(f"--failed: all {af.n_rotors} motors failed")
    u_all, op = _operating_point(af, failed)
    if model == "rotational":
        A, B, remaining = rotational_model_hover(af, failed)
        state_order = list(SEED000_STATE_ORDER)
        units = "rpm^2/rad (angles), rpm^2/(rad/s) (rates)"
    elif model == "full":
        A, B, so = linearize_full(af, failed, u_all)
        remaining = tuple(m for m in range(1, af.n_rotors + 1) if m not in failed)
        state_order = list(so)
        units = "rpm^2 per state unit (m, m/s, rad, rad/s)"
    else:
        raise ConfigError(f"--model: unknown model {model!r} (rotational or full)")
    n = A.shape[0]
    rank = controllability_rank(A, B)
    rep: dict = {"airframe": af.name, "failed": failed, "model": model,
                 "state_order": state_order, "motor_order": list(remaining),
                 "operating_point": op, "controllability_rank": rank, "n_states": n}
    if rank < n:
        raise ConfigError(f"failed motor(s) {','.join(map(str, failed))}: the {model} model is "
                          f"not controllable (rank {rank} < {n}); no stabilising gain exists")
    if lqr:
        lo, hi = analysis_range(af)
        u_rem = u_all[[m - 1 for m in remaining]]
        if bryson_du_rpm2 is None:
            room = np.concatenate([u_rem - lo**2, hi**2 - u_rem])
            room = room[room > 1e-6 * hi**2]
            bryson_du_rpm2 = float(np.min(room))
        if model == "rotational":
            xmax = [bryson_angle_rad] * 3 + [bryson_rate_rad_s] * 3
        else:
            xmax = ([bryson_pos_m] * 3 + [bryson_vel_m_s] * 3 + [bryson_angle_rad] * 3
                    + [bryson_rate_rad_s] * 3)
        Q, R = G.bryson(xmax, bryson_du_rpm2, n_inputs=len(remaining))
        res = G.lqr(A, B, Q, R)
        K, eig = res.K, res.closed_loop_eigenvalues
        rep["method"] = "lqr"
        rep["bryson"] = {"max_state": xmax, "max_du_rpm2": bryson_du_rpm2,
                         "reference": "seed 003 eqs. 51-53: q_n = 1/x_n^2, r = 1/u^2"}
    else:
        p = list(G.SEED000_POLES) if poles is None else poles
        if model == "full" and poles is None:
            raise ConfigError("--model full: give 12 poles with --poles=... (seed 000's six are "
                              "for the rotational model) or use --lqr")
        pv = G.check_poles(p, n, "--poles")
        if method == "seed000":
            if model != "rotational":
                raise ConfigError("--method seed000 is the rotational model's construction; "
                                  "use --method place_poles with --model full")
            K = G.decoupling_gain(B[3:6], pv)
            rep["method"] = "seed000-decoupling"
            rep["construction"] = ("K = G_acc^+ [diag(p_i p_i+3), -diag(p_i + p_i+3)], "
                                   "G_acc = Z(eta_op) S_rot (reduced); axis i (psi, theta, phi) "
                                   "gets (s - p_i)(s - p_i+3)")
        else:
            K = G.place(A, B, pv)
            rep["method"] = "place_poles"
        eig = G.closed_loop_eigenvalues(A, B, K)
        rep["poles_requested"] = [[float(c.real), float(c.imag)] if c.imag else float(c.real)
                                  for c in pv]
    rep["K"] = K.tolist()
    rep["K_units"] = units
    rep["closed_loop_eigenvalues"] = [float(e.real) for e in eig]
    rep["closed_loop_eigenvalues_imag"] = [float(e.imag) for e in eig]
    if model == "rotational":
        # what a 0.1 deg yaw error asks of each motor: the paper's gains vs what motors can give
        rep["du_for_0p1deg_yaw_rpm2"] = (-K[:, 0] * math.radians(0.1)).tolist()
    return rep


def _run_gains(args) -> int:
    af = _load(args)
    if getattr(args, "bryson", None) is not None:
        return _run_gains_seed003(af, args)
    failed = _parse_motor_list(args.failed)
    poles = _parse_poles(args.poles) if args.poles is not None else None
    rep = gains_report(
        af, failed, poles=poles, lqr=args.lqr, method=args.method, model=args.model,
        bryson_angle_rad=_parse_positive(args.bryson_angle_rad, "--bryson-angle-rad"),
        bryson_rate_rad_s=_parse_positive(args.bryson_rate_rad_s, "--bryson-rate-rad-s"),
        bryson_pos_m=_parse_positive(args.bryson_pos_m, "--bryson-pos-m"),
        bryson_vel_m_s=_parse_positive(args.bryson_vel_m_s, "--bryson-vel-m-s"),
        bryson_du_rpm2=_parse_positive(args.bryson_du_rpm2, "--bryson-du-rpm2"))
    if args.json:
        print(dumps(rep, indent=2))  # NaN/inf as null: always valid JSON
        return 0
    K = np.asarray(rep["K"])
    print(f"hexftc gains: {rep['airframe']}, failed motor(s) "
          f"{','.join(map(str, rep['failed']))}, {rep['model']} model, method {rep['method']}")
    op = rep["operating_point"]
    print(f"  operating point ({op['source']}): "
          + " ".join(f"m{i + 1} {v:.1f}" for i, v in enumerate(op["rpm"])) + " rpm")
    if not op.get("within_limits", True):
        print("  note: this operating point needs motors above omega_max: it exists only for "
              "ideal actuators (see hexftc analyze)")
    print(f"  controllability rank {rep['controllability_rank']} of {rep['n_states']}; "
          f"delta_u = -K delta_x, K in {rep['K_units']}")
    names = rep["state_order"]
    cw = max(13, max(len(s) for s in names) + 2)
    print("  " + f"{'motor':<7}" + "".join(f"{s:>{cw}}" for s in names))
    for mm, row in zip(rep["motor_order"], K, strict=True):
        print("  " + f"{mm:<7}" + "".join(f"{v:>{cw}.4e}" for v in row))
    ev = [complex(r, i) for r, i in zip(rep["closed_loop_eigenvalues"],
                                        rep["closed_loop_eigenvalues_imag"], strict=True)]
    print("  closed-loop eigenvalues: " + ", ".join(
        f"{e.real:.4g}" if abs(e.imag) < 1e-9 * max(1.0, abs(e)) else f"{e.real:.4g}{e.imag:+.4g}j"
        for e in ev))
    return 0


def _run_gains_seed003(af, args) -> int:
    """``--lqr --bryson SET``: seed 003's LQR (:func:`hexftc.seed003.gains_report`)."""
    from hexftc.seed003 import gains_report as seed003_gains

    if not args.lqr:
        raise ConfigError("--bryson: seed 003's cost sets are for --lqr")
    failed = _parse_motor_list(args.failed) if args.failed else []
    rep = seed003_gains(af, args.bryson, failed)
    if args.json:
        print(dumps(rep, indent=2))
        return 0
    print(f"hexftc gains: {rep['airframe']}, seed 003 LQR, cost set {rep['cost_set']}, failed "
          f"{rep['failed'] or 'none'}; delta_u = -K delta_x, K in {rep['K_units']}")
    names = rep["state_order"]
    print("  " + f"{'motor':<7}" + "".join(f"{s:>12}" for s in names))
    for mm, row in zip(rep["motor_order"], rep["K"], strict=True):
        print("  " + f"{mm:<7}" + "".join(f"{v:>12.4g}" for v in row))
    print("  closed-loop eigenvalues: " + ", ".join(
        f"{r:.4g}" if abs(i) < 1e-9 else f"{r:.4g}{i:+.4g}j"
        for r, i in zip(rep["closed_loop_eigenvalues"], rep["closed_loop_eigenvalues_imag"],
                        strict=True)) + (" (stable)" if rep["stable"] else " (NOT stable)"))
    return 0


# --------------------------------------------------------------------------- reproduce
def _run_reproduce(args) -> int:
    if args.paper is None:
        raise ConfigError("which paper? hexftc reproduce seed000|seed003")
    if args.paper == "seed003":
        from hexftc.seed003 import run_reproduce

        return run_reproduce(args)
    if args.paper != "seed000":
        raise ConfigError(f"unknown paper {args.paper!r}: this build reproduces seed000 and "
                          f"seed003")
    if args.out is None:
        args.out = "runs/seed000"
    af = _load(args)
    if af.n_rotors != 6:
        raise ConfigError(f"seed 000's examples are for a hexarotor; {af.name!r} has "
                          f"{af.n_rotors} rotors")
    from hexftc.seed000 import reproduce, write_outputs

    make_output_dir(args.out, "--out")  # now, not after the minutes of simulation
    print("hexftc reproduce seed000: simulating examples (a)-(c), ideal actuator and real "
          f"motors ({af.name}) ...", flush=True)
    summary, runs = reproduce(af)
    try:
        files = write_outputs(summary, runs, args.out)
    except OSError as e:
        raise ConfigError(f"--out {args.out}: cannot write: {e.strerror}") from None
    g = summary["gain"]
    print("  Theorem 3 (motor 1 failed): " + " ".join(
        f"m{i + 1} {v:.4f}" for i, v in enumerate(summary["theorem3"]["rpm"]))
        + f" rpm, stopped {summary['theorem3']['stopped']}")
    print(f"  K (seed 000 construction) vs eq. 4.6 magnitudes: max |difference| "
          f"{g['max_abs_deviation_from_eq46_1e11']:.1e} x 1e11 "
          f"({'agrees with every printed digit' if g['max_abs_deviation_from_eq46_1e11'] <= 5e-5 else 'DIFFERS'}); "
          f"closed-loop eigenvalues {', '.join(f'{e:.1f}' for e in g['closed_loop_eigenvalues'])}")
    ex = summary["examples"]
    print(f"  (b)/(c) ideal: the 0.1 deg yaw error asks for u down to "
          f"{ex['c_ideal']['min_u_cmd_rpm2']:.3g} rpm^2 (omega^2 < 0) and up to "
          f"{ex['c_ideal']['max_u_cmd_rpm2']:.3g} rpm^2 (omega_max^2 = "
          f"{summary['limits_real']['omega_hi_rpm'] ** 2:.3g})")
    print(f"  (c) real motors, 1 s: max |angle| {ex['c_real_extended']['max_abs_angle_rad']:.3f} rad"
          f" with lag, {ex['c_limits_only_extended']['max_abs_angle_rad']:.4f} rad with limits only"
          f" (ideal {ex['c_ideal']['max_abs_angle_rad']:.5f} rad)")
    for f in files:
        print(f"  wrote {f}")
    return 0
