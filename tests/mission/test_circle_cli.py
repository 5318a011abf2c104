"""Bad input to ``hexftc mission circle`` is refused before anything flies (exit 2, one line)."""

from __future__ import annotations

import math

import pytest

from hexcore.errors import ConfigError
from hexftc.cli import main as hexftc_main
from mission.circle import main
from mission.circle_options import CircleOptions, make_circle, validate
from mission.pathfollow import SpeedBoundError
from tests.conftest import free_udp_port


def _err(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


@pytest.mark.parametrize("argv, needle", [
    (["--speed", "15"], "largest speed on this circle is 9.90 m/s"),
    (["--fail-motor", "1", "--fail-at", "30"], "after the mission ends"),
    (["--fail-motor", "1", "--fail-at", "25", "--laps", "1"], "after the mission ends"),
    (["--fail-motor", "7"], "airframe 'hex-seed000' has motors 1..6"),
    (["--fail-motor", "0"], "out of range"),
    (["--fail-at", "3"], "--fail-at needs --fail-motor"),
    (["--yaw", "north"], "--yaw must be degrees"),
    (["--radius", "0"], "--radius"),
    (["--laps", "0"], "--laps"),
    (["--speed", "nan"], "--speed"),
    (["--airframe", "no-such-frame"], "no-such-frame"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, needle):
    rc, err = _err(capsys, argv + ["--timeout", "0.2"])
    assert rc == 2
    assert len(err) == 1 and needle in err[0], err
    assert "Traceback" not in "\n".join(err)


def test_unreachable_plant_is_a_clear_error(capsys):
    port = free_udp_port()
    rc = hexftc_main(["mission", "circle", "--connect", f"udpin://127.0.0.1:{port}", "--timeout", "0.5"])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"no autopilot heard on udpin://127.0.0.1:{port} within 0.5 s" in err


def test_defaults_are_seed004s_case():
    o = validate(CircleOptions(fail_motor=1))
    c = o.circle
    assert (c.radius_m, c.speed_m_s, c.altitude_m, c.yaw_rad) == (10.0, 3.0, 20.0, 0.0)
    # Half a lap: π r / α.
    assert o.fail_at_s == pytest.approx(math.pi * 10.0 / 3.0)
    assert o.n_motors == 6
    # Home on the circle's southern point unless an offset is asked for.
    assert c.center_N_m == (10.0, 0.0, -20.0)
    assert make_circle(CircleOptions(start_offset_m=3.0)).center_N_m == (13.0, 0.0, -20.0)


def test_force_turns_the_bound_into_a_warning():
    with pytest.raises(SpeedBoundError):
        validate(CircleOptions(speed_m_s=15.0))
    o = validate(CircleOptions(speed_m_s=15.0, force=True))
    assert len(o.warnings) == 1 and "--force" in o.warnings[0]
    with pytest.raises(ConfigError):
        validate(CircleOptions(start_offset_m=-9.5))


def test_mission_json_is_strict_json_without_nan(tmp_path):
    """A time or score the flight does not have is null in mission.json, never a bare NaN."""
    import json
    from types import SimpleNamespace

    from mission.circle import MissionResult
    from mission.circle_report import write_mission_report

    r = MissionResult(outcome="aborted", reason="no telemetry",
                      timeline={"connect_s": math.nan, "takeoff_s": 1.5},
                      companion={"detection_s": math.inf})
    doc = write_mission_report(tmp_path, validate(CircleOptions()),
                               SimpleNamespace(result=r, watch=None), wall_s=math.nan)
    text = (tmp_path / "mission.json").read_text()

    def no_constants(name):
        raise AssertionError(f"mission.json holds {name}")

    back = json.loads(text, parse_constant=no_constants)
    assert back["timeline_s"] == {"connect_s": None, "takeoff_s": 1.5}
    assert back["companion"]["detection_s"] is None and back["wall_s"] is None
    assert back["outcome"] == doc["outcome"] == "aborted"
