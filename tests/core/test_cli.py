"""``hexftc analyze``, ``hexftc gains`` and ``hexftc reproduce`` run as real processes."""

import json
import re

import numpy as np
import pytest

from tests.core._helpers import HEX_TEXT, airframe_text, run_cli

EQ46_YAW_COL = np.array([0.8273, 0.8273, 1.6546, 0.8273, 0.8273]) * 1e11


def one_line_error(p, *fragments):
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    err = p.stderr.strip()
    assert "Traceback" not in p.stderr
    assert len(err.splitlines()) == 1, err
    for f in fragments:
        assert f in err, (f, err)
    return err


def test_analyze_table_lists_all_21_sets():
    p = run_cli("analyze")
    assert p.returncode == 0, p.stderr
    rows = [ln for ln in p.stdout.splitlines() if re.match(r"^\d(,\d)?\s", ln)]
    assert len(rows) == 21
    assert rows[0].split()[:2] == ["1", "yaw-relaxed"]
    assert "5233.8" in rows[0] and rows[0].rstrip().endswith("4")  # Theorem 3, motor 4 stopped
    assert "21 failure sets" in p.stdout and "speed range [0, 7000] rpm" in p.stdout


def test_analyze_json_schema_and_values(tmp_path):
    p = run_cli("analyze", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    for k in ("airframe", "omega_min_rpm", "omega_max_rpm", "hover_rpm", "cases"):
        assert k in d
    assert d["airframe"] == "hex-seed000"
    assert (d["omega_min_rpm"], d["omega_max_rpm"]) == (0.0, 7000.0)
    assert d["hover_rpm"] == pytest.approx(4273.40, abs=0.01)
    assert len(d["cases"]) == 21
    c = d["cases"][0]
    assert c["failed"] == [1] and c["class"] == "yaw-relaxed"
    assert c["theorem3"]["stopped"] == [4]
    assert c["theorem3"]["rpm"] == pytest.approx([0, 5233.8205, 5233.8205, 0, 5233.8205,
                                                  5233.8205], abs=1e-3)
    for key in ("yaw_held", "yaw_relaxed"):
        assert set(c[key]) >= {"feasible", "rank", "margin_rpm", "rpm"}
        assert len(c[key]["rpm"]) == 6
    assert c["yaw_held"]["feasible"] and c["yaw_held"]["rank"] == 4
    assert c["yaw_held"]["margin_rpm"] == 0.0
    assert c["yaw_relaxed"]["rank"] == 3 and c["yaw_relaxed"]["margin_rpm"] > 1000
    # a smaller motor: same command, another airframe file, margins move
    af = tmp_path / "hex6500.toml"
    af.write_text(airframe_text(6500.0))
    d2 = json.loads(run_cli("analyze", "--json", "--airframe", str(af)).stdout)
    assert d2["omega_max_rpm"] == 6500.0
    m1, m2 = c["yaw_relaxed"]["margin_rpm"], d2["cases"][0]["yaw_relaxed"]["margin_rpm"]
    assert m2 < m1 - 100
    # --omega-min narrows the range and is reported
    d3 = json.loads(run_cli("analyze", "--json", "--omega-min", "1000").stdout)
    assert d3["omega_min_rpm"] == 1000.0
    assert not d3["cases"][0]["yaw_held"]["feasible"]
    assert d3["cases"][0]["yaw_held"]["margin_rpm"] is None


def test_gains_reproduce_eq_4_6():
    p = run_cli("gains", "--failed", "1", "--poles=-300,-300,-300,-150,-150,-150", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["state_order"] == ["psi", "theta", "phi", "psi_dot", "theta_dot", "phi_dot"]
    assert d["motor_order"] == [2, 3, 4, 5, 6]
    K = np.array(d["K"])
    assert K.shape == (5, 6)
    assert np.allclose(np.abs(K[:, 0]), EQ46_YAW_COL, rtol=1e-4)
    assert sorted(d["closed_loop_eigenvalues"]) == pytest.approx([-300] * 3 + [-150] * 3,
                                                                 abs=1e-6)
    # default poles are the paper's
    d0 = json.loads(run_cli("gains", "--failed", "1", "--json").stdout)
    assert np.allclose(d0["K"], K)


def test_gains_lqr():
    p = run_cli("gains", "--failed", "2", "--lqr", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["method"] == "lqr" and d["motor_order"] == [1, 3, 4, 5, 6]
    assert max(d["closed_loop_eigenvalues"]) < 0
    assert "max_du_rpm2" in d["bryson"]


BAD_CASES = [
    (("gains", "--failed", "7"), ("failed motor 7", "1..6")),
    (("gains", "--failed", "1,1"), ("given twice",)),
    (("gains", "--failed", "x"), ("not an integer",)),
    (("gains",), ("--failed is required",)),
    (("gains", "--failed", "1", "--poles=-300,-300,-300,-150,-150"), ("exactly 6",)),
    (("gains", "--failed", "1", "--poles=-300,-300,-300,-150,-150,50"), ("negative real",)),
    (("gains", "--failed", "1,4"), ("not controllable",)),
    (("analyze", "--omega-min", "-5"), ("omega-min",)),
    (("analyze", "--omega-max", "9000"), ("exceeds",)),
    (("analyze", "--airframe", "/nonexistent/af.toml"), ("no such airframe",)),
    (("reproduce", "seed999"), ("unknown paper",)),
]


@pytest.mark.parametrize("args, fragments", BAD_CASES, ids=[" ".join(a) for a, _ in BAD_CASES])
def test_bad_input_is_one_line_exit_2(args, fragments):
    one_line_error(run_cli(*args), *fragments)


def _bad_airframe(tmp_path, name, text):
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return str(p)


def test_bad_airframe_files(tmp_path):
    unknown = HEX_TEXT.replace("[body]\n", "[body]\nwingspan_m = 1.0\n", 1)
    negmass = HEX_TEXT.replace("mass_kg = 2.0", "mass_kg = -2.0", 1)
    dup = HEX_TEXT.replace("position_B_m = [0.1825, 0.316099272381, 0.0]",
                           "position_B_m = [0.365, 0, 0.0]", 1)
    assert unknown != HEX_TEXT and negmass != HEX_TEXT and dup != HEX_TEXT
    for cmd, text, frags in (
        ("analyze", unknown, ("body.wingspan_m", "unknown key")),
        ("gains", negmass, ("body.mass_kg", "must be > 0")),
        ("analyze", dup, ("rotor[2].position_B_m", "duplicates")),
    ):
        extra = ("--failed", "1") if cmd == "gains" else ()
        one_line_error(run_cli(cmd, "--airframe", _bad_airframe(tmp_path, cmd, text), *extra),
                       *frags)


@pytest.mark.slow
def test_reproduce_seed000_writes_plots(tmp_path):
    out = tmp_path / "seed000"
    p = run_cli("reproduce", "seed000", "--out", str(out))
    assert p.returncode == 0, p.stderr
    pngs = sorted(f.name for f in out.glob("*.png"))
    assert len(pngs) == 6 and all(f.startswith(("fig", "compare")) for f in pngs)
    s = json.loads((out / "summary.json").read_text())
    assert s["gain"]["closed_loop_eigenvalues"] == pytest.approx([-300] * 3 + [-150] * 3,
                                                                 abs=1e-6)
    assert "agrees with every printed digit" in p.stdout
