"""Seed 003's LQR for vehicle A (hexcore.gains.seed003_lqr) and its companion controller."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from companion.control.controller import ControlInput, Strategy
from companion.control.seed003_lqr import Seed003LqrController
from hexcore.airframe import load_airframe
from hexcore.effectiveness import hover_effectiveness
from hexcore.errors import ConfigError
from hexcore.gains import SEED003_BRYSON, seed003_hover_u_rpm2, seed003_lqr
from tests.core._helpers import run_cli


@pytest.fixture(scope="module")
def af():
    return load_airframe("uam-seed003-a")


@pytest.mark.parametrize("cost_set", ["loose", "nominal", "tight"])
def test_lqr_closed_loop_stable(af, cost_set):
    d = seed003_lqr(af, cost_set)
    assert d.K.shape == (16, 12)
    assert np.all(d.closed_loop_eigenvalues.real < -0.1)
    # Bryson's rule: q = 1/x^2 in the model's units (Table 6 in m, m/s, deg, deg/s)
    c = SEED003_BRYSON[cost_set]
    assert d.Q[0, 0] == pytest.approx(1 / c["r_xy_m"] ** 2)
    assert d.Q[8, 8] == pytest.approx(1 / math.radians(c["psi_deg"]) ** 2)
    # u_bar = 50 rad/s on n is 2 n_op u_bar on n^2, in rpm^2
    n_op_rad_s = math.sqrt(d.u_op_rpm2[0]) * math.pi / 30
    assert 1 / math.sqrt(d.R[0, 0]) == pytest.approx(2 * n_op_rad_s * 50 * (30 / math.pi) ** 2)


def test_tighter_sets_weigh_position_more(af):
    k = {c: np.abs(seed003_lqr(af, c).K[:, 0]).max() for c in ("loose", "nominal", "tight")}
    assert k["loose"] < k["nominal"] < k["tight"]


def test_failure_operating_point_is_a_hover(af):
    u, remaining = seed003_hover_u_rpm2(af, (1,))
    assert remaining == tuple(range(2, 17))
    H = hover_effectiveness(af)[:, 1:]
    assert np.allclose(H @ u, [0, 0, 0, af.weight_N], atol=1e-6 * af.weight_N)
    d = seed003_lqr(af, "nominal", (1,))
    assert d.K.shape == (15, 12) and np.all(d.closed_loop_eigenvalues.real < 0)
    with pytest.raises(ConfigError, match="cost set"):
        seed003_lqr(af, "medium")


def _input(pos):
    z = np.zeros(3)
    return ControlInput(pos_N_m=np.asarray(pos, float), vel_N_m_s=z, R_NB=np.eye(3), omega_B_rad_s=z,
                        pos_ref_N_m=z, vel_ref_N_m_s=z, yaw_ref_rad=0.0)


def test_controller_hovers_at_reference_and_pushes_back(af):
    c = Seed003LqrController(af, None, 0.001, "nominal", reconfigure=False)
    out = c.step(_input([0, 0, 0]))
    w = np.sqrt(out.u_rpm2)
    assert np.allclose(w * math.pi / 30, 230.5235, atol=1e-3)
    # 0.1 m too low (NED +z): more thrust on every rotor
    out = c.step(_input([0, 0, 0.1]))
    assert np.all(np.sqrt(out.u_rpm2) > w)
    # a companion plug-in: the failed rotor is stopped and the gain has 15 rows
    s = Strategy(name="seed003-lqr", failure_class="full", failed=(3,))
    make = Seed003LqrController.factory("nominal")
    r = make(af, s, 0.004)
    out = r.step(_input([0, 0, 0]))
    assert out.command[2] == -1.0 and r.K.shape == (15, 12)


def test_gains_cli_prints_K_and_eigenvalues():
    p = run_cli("gains", "--airframe", "uam-seed003-a", "--lqr", "--bryson", "nominal", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert np.asarray(d["K"]).shape == (16, 12) and d["stable"] is True
    assert max(d["closed_loop_eigenvalues"]) < 0
    assert d["operating_point"]["rad_s"][0] == pytest.approx(230.5235, abs=1e-3)


def test_reproduce_seed003_tiny(tmp_path):
    """The command end to end with one episode per point, one wind, 3 s episodes."""
    out = tmp_path / "s3"
    p = run_cli("reproduce", "seed003", "--episodes", "1", "--failure-episodes", "1", "--wind",
                "10", "--duration", "3", "--jobs", "1", "--out", str(out),
                "--companion-episodes", "0")
    assert p.returncode == 0, p.stderr
    assert "3 wind episodes (1 per point" in p.stdout and "ran 7 episodes" in p.stdout
    d = json.loads((out / "summary.json").read_text())
    assert d["episodes_total"] == 7 and len(d["summary"]) == 7
    nominal = [s for s in d["summary"] if s["cost_set"] == "nominal" and s["fail_motor"] == 0]
    assert nominal[0]["stability_pct"] == 100.0 and 0 < nominal[0]["r_xy_m"] < 1.0
    assert (out / "fig10_vehicle_a.png").stat().st_size > 10000
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 7
    assert {r["controller"] for r in d["paper_comparison"]["rotor_failure"]} == {"unchanged", "reconfigured"}


def test_reproduce_seed003_bad_option():
    p = run_cli("reproduce", "seed003", "--episodes", "0")
    assert p.returncode == 2 and "--episodes: must be in [1, 100000]" in p.stderr


@pytest.mark.slow
def test_seed003_rows_same_on_dask_and_in_process():
    """--dask local runs the same pure episode function: the same rows (wall time aside)."""
    pytest.importorskip("distributed")
    from hexftc.seed003 import Seed003Episode, run_specs

    specs = [Seed003Episode(cost_set="tight", wind_mean_m_s=20.0, index=i, duration_s=3.0)
             for i in range(2)]
    a = run_specs(specs, jobs=1)
    b = run_specs(specs, jobs=1, dask="local")
    for x, y in zip(a, b, strict=True):
        x.pop("wall_s"), y.pop("wall_s")
        assert x == y


@pytest.mark.slow
def test_rotor_failure_unchanged_vs_reconfigured():
    """Rotor 1 off at 2 s in still air (turbulence on): both survive; the reconfigured LQR
    leaves a smaller stationary position error than the paper's unchanged gain."""
    from hexftc.seed003 import failure_specs, run_specs

    rows = run_specs([s.__class__(**{**s.__dict__, "duration_s": 6.0})
                      for s in failure_specs(1, motors=(1,))])
    by = {r["controller"]: r for r in rows}
    assert by["unchanged"]["stable"] and by["reconfigured"]["stable"]
    assert by["reconfigured"]["r_xy_m"] < 0.5 * by["unchanged"]["r_xy_m"]
    assert by["unchanged"]["wind_from_deg"] == by["reconfigured"]["wind_from_deg"]  # same draws


@pytest.mark.slow
def test_companion_isolates_the_rotor_and_rebuilds_the_lqr_in_a_seed003_episode():
    """Section IV-B with the companion in the loop instead of the oracle's 0.1 s timer: the
    plant's sensors, the EKF, the plug-in LQR flying from the start; rotor 1 off at 2 s is
    isolated from its speed telemetry (its drag-only spin-down crosses the rule's threshold
    after ~0.2 s: tests/companion/test_vehicle_a.py) and the LQR is rebuilt without it."""
    from hexftc.seed003 import Seed003Episode, fly_episode

    r = fly_episode(Seed003Episode(cost_set="nominal", wind_mean_m_s=0.0, index=0,
                                   fail_motor=1, controller="companion", duration_s=4.0))
    assert r["stable"] and r["t_end_s"] == pytest.approx(4.0)
    assert (r["detected_motor"], r["detection_source"]) == (1, "rpm")
    assert 100.0 < r["detection_ms"] <= 250.0 and r["other_declared"] == []
    assert r["controller_without"] == [1]
    assert r["r_xy_m"] < 0.5 and r["r_z_m"] < 0.2 and r["eta_xy_deg"] < 10.0
    assert 50e3 < r["power_W"] < 70e3  # 58.8 kW at hover (docs/seed003.md), 15 rotors a bit more


def test_reproduce_seed003_companion_episodes_option_is_checked():
    p = run_cli("reproduce", "seed003", "--companion-episodes", "x")
    assert p.returncode == 2 and "--companion-episodes: must be a number" in p.stderr
