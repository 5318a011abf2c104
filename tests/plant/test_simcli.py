"""``hexftc sim``: JSON summaries and one-line user errors."""

from __future__ import annotations

import json

import pytest

from hexftc.cli import main


def _sim(capsys, *argv):
    rc = main(["sim", *argv, "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    return json.loads(out)


def test_hover_summary(capsys):
    r = _sim(capsys, "--scenario", "hover", "--duration", "15", "--seed", "2")
    assert r["scenario"] == "hover" and r["sim_time_s"] == pytest.approx(15.0)
    assert not r["crashed"] and r["crash"] is None
    assert r["final_position_error_m"] < 0.3 and r["max_tilt_deg"] < 10
    # the figures are consistent, whatever this machine's speed (benchmarks/physics.py has it)
    rtf = r["sim_time_s"] / r["wall_time_s"]
    # wall_time_s is rounded to 1 ms and the factor to 0.1: allow both roundings
    assert r["real_time_factor"] == pytest.approx(rtf, abs=0.05 + rtf * 0.0005 / r["wall_time_s"] + 1e-3 * rtf)
    assert set(r) >= {"final_position_error_m", "max_tilt_deg", "crashed", "touchdown_speed_m_s",
                      "wall_time_s", "real_time_factor"}


@pytest.mark.slow
def test_failure_without_desaturation_crashes_and_reports_it(capsys):
    r = _sim(capsys, "--scenario", "failure", "--duration", "20", "--fail", "1@12", "--mixer", "clip")
    assert r["faults"] == [{"motor": 1, "at_s": 12.0, "kind": "off"}]
    assert r["crashed"] and r["crash"]["t_s"] > 12.0
    assert r["touchdown_speed_m_s"] > 2.0


@pytest.mark.parametrize("argv, msg", [
    (["--scenario", "loop-the-loop"], "unknown scenario"),
    (["--fail", "1"], "MOTOR@T"),
    (["--fail", "8@2"], "out of range"),
    (["--wind", "fast"], "MEAN"),
    (["--wind", "-3"], "mean_speed"),
    (["--duration", "0"], "--duration"),
    (["--airframe", "no-such-frame"], "no such airframe"),
    (["--fail", "gps@3:glitch"], "glitch:JUMP_M"),
    (["--fail", "gyro@3:noise:inf"], "finite"),
])
def test_user_errors_are_one_line_and_exit_2(capsys, argv, msg):
    rc = main(["sim", *argv])
    out, err = capsys.readouterr()
    assert rc == 2
    assert msg in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_sensor_faults_in_the_summary_and_the_truth_log(capsys, tmp_path):
    from mission.logs import read_sensor_faults

    r = _sim(capsys, "--duration", "4", "--fail", "gps@1+2:off", "--fail", "baro@2:stuck",
             "--truth-log", str(tmp_path))
    assert r["faults"] == []
    assert r["sensor_faults"] == [{"unit": "gps", "at_s": 1.0, "kind": "off"},
                                  {"unit": "baro", "at_s": 2.0, "kind": "stuck"},
                                  {"unit": "gps", "at_s": 3.0, "kind": "ok"}]
    iv = read_sensor_faults(tmp_path)
    assert [k for _, _, k in iv["gps"]] == ["off"] and iv["gps"][0][1] == pytest.approx(3.0, abs=0.015)
    assert iv["baro"][0][2] == "stuck" and iv["baro"][0][1] == pytest.approx(4.0)
