"""Every command-line error path is one line and exit status 2 (issue 18).

Unwritable outputs fail at start (not after the flight), unreadable inputs and ports in use
are one line, a second plant on the same GCS/API links fails at start, a diverged
integration stops ``hexftc sim`` and ``hexftc plant`` with one line (and a STATUSTEXT), and
no JSON a command writes contains a bare NaN. Most run ``hexftc.cli.main`` in process (the
same code path as the console script, fast); the port tests start real processes.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hexcore.airframe import builtin_airframe_path
from tests.conftest import free_udp_port

HEXFTC = str(Path(sys.executable).with_name("hexftc"))
HEX = builtin_airframe_path("hex-seed000").read_text()
ANY_LOCAL = ["--gcs-local-port", "0", "--api-local-port", "0"]


def main_error(capsys, argv, *fragments):
    """Run ``hexftc ARGV`` in process; assert exit 2 and one stderr line; return the line."""
    from hexftc.cli import main

    rc = main(argv)
    out, err = capsys.readouterr()
    err = err.strip()
    assert rc == 2, (rc, out[-500:], err)
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith(f"hexftc {argv[0]}: error: "), err
    for f in fragments:
        assert f in err, (f, err)
    return out, err


def strict_json(text: str):
    """json.loads that refuses NaN/Infinity, as RFC 8259 (and jq, JavaScript) do."""
    def bad(c):
        raise ValueError(f"not JSON: {c}")

    return json.loads(text, parse_constant=bad)


@pytest.fixture
def not_a_dir(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    return f  # a path below it cannot be created, even by root


# ----------------------------------------------------------------------------- outputs at start
@pytest.mark.parametrize("argv,opt", [
    (["plant", "--no-signing", "--duration", "0.1", "--stats-json", "{bad}/s.json"],
     "--stats-json"),
    (["plant", "--no-signing", "--duration", "0.1", "--ready-file", "{bad}/ready"],
     "--ready-file"),
    (["plant", "--no-signing", "--duration", "0.1", "--tlog", "{bad}/f.tlog"], "f.tlog"),
    (["plant", "--no-signing", "--duration", "0.1", "--truth-log", "{bad}/truth"], "truth"),
    (["sim", "--duration", "1", "--truth-log", "{bad}/truth"], "truth"),
    (["companion", "--no-signing", "--duration", "1", "--ready-file", "{bad}/r"],
     "--ready-file"),
    (["mission", "circle", "--timeout", "1", "--report", "{bad}/report"], "--report"),
    (["reproduce", "seed000", "--out", "{bad}/out"], "--out"),
    (["run", "--runs-dir", "{bad}/runs"], "--runs-dir"),
], ids=lambda a: a if isinstance(a, str) else " ".join(a[:2]))
def test_unwritable_outputs_fail_at_start(capsys, not_a_dir, argv, opt):
    argv = [a.replace("{bad}", str(not_a_dir)) for a in argv]
    if argv[0] == "plant":
        argv += ANY_LOCAL + ["--api-port", str(free_udp_port()), "--gcs-port",
                             str(free_udp_port()), "--companion-port", str(free_udp_port())]
    out, err = main_error(capsys, argv, opt)
    # nothing ran: no ready line, no flight, no simulation progress
    assert "ready" not in out and "simulating" not in out and "connect" not in out, out


def test_plant_stats_json_is_valid_json_written_at_the_end(tmp_path):
    from hexftc.cli import main

    p = tmp_path / "s.json"
    rc = main(["plant", "--no-signing", "--duration", "0.2", "--speed-factor", "0",
               "--stats-json", str(p), "--api-port", "9", "--gcs-port", "9",
               "--companion-bind", "127.0.0.1", "--companion-port", str(free_udp_port()),
               *ANY_LOCAL])
    assert rc == 0
    assert strict_json(p.read_text())["ticks"] == 50


# ----------------------------------------------------------------------------- inputs
@pytest.mark.parametrize("argv", [
    ["plant", "--signing-key", "{key}"],
    ["companion", "--signing-key", "{key}", "--duration", "1"],
    ["sim", "--airframe", "{key}", "--duration", "1"],
    ["mission", "circle", "--airframe", "{key}"],
], ids=lambda a: a[0])
def test_non_utf8_input_files_are_one_line(tmp_path, capsys, argv):
    k = tmp_path / "k.bin"
    k.write_bytes(b"\xff\xfe\x00" + b"0f" * 32)
    main_error(capsys, [a.replace("{key}", str(k)) for a in argv], str(k))


@pytest.mark.parametrize("url,needle", [
    ("bogus", "not a MAVSDK connection URL"),
    ("udpin://127.0.0.1:notaport", "HOST:PORT"),
    ("udpin://127.0.0.1:70000", "out of range"),
])
def test_mission_connect_url_is_checked_before_connecting(capsys, url, needle):
    main_error(capsys, ["mission", "circle", "--connect", url, "--timeout", "1"], needle)


def test_ports_in_use_are_one_line(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        main_error(capsys, ["companion", "--no-signing", "--connect", f"udpin:127.0.0.1:{port}",
                            "--duration", "1"], "Address already in use")
        main_error(capsys, ["mission", "circle", "--connect", f"udpin://127.0.0.1:{port}",
                            "--timeout", "1"], "Address already in use", "another MAVSDK client")
        main_error(capsys, ["plant", "--no-signing", "--duration", "0.1", "--api-port", "9",
                            "--gcs-port", "9", "--gcs-local-port", str(port),
                            "--api-local-port", "0"],
                   f"gcs link: cannot bind UDP 0.0.0.0:{port}", "another plant")


# ----------------------------------------------------------------------------- two plants
def test_local_ports_follow_px4_sitl():
    from hexcore.errors import ConfigError
    from sitl_plant.link.cli import local_port

    assert local_port(None, 14550, "gcs") == 18570  # PX4 SITL instance 0
    assert local_port(None, 14540, "api") == 14580
    assert local_port(None, 14541, "api") == 14581  # instance 1
    assert local_port("0", 14540, "api") == 0
    assert local_port("15000", 14540, "api") == 15000
    with pytest.raises(ConfigError, match="--gcs-local-port"):
        local_port(None, 65000, "gcs")


def test_a_plant_s_own_local_ports_must_differ(capsys):
    main_error(capsys, ["plant", "--no-signing", "--gcs-local-port", "15000",
                        "--companion-port", "15000"], "local ports must differ")


def _free_pair(offset: int) -> int:
    """A free port P whose P + offset is free too (both are bound by the plant)."""
    for _ in range(50):
        p = free_udp_port()
        if p + offset > 65535:
            continue
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.bind(("0.0.0.0", p + offset))
            return p
        except OSError:
            continue
    raise RuntimeError("no free port pair")


@pytest.mark.e2e
def test_second_plant_on_the_same_links_fails_at_start():
    """As PX4 SITL, each link binds a fixed local port derived from its peer port, so a second
    plant sending to the same GCS and MAVSDK ports fails at start instead of running silently
    next to the first; on other ports it runs."""
    gcs, api = _free_pair(18570 - 14550), _free_pair(14580 - 14540)
    args = ["plant", "--gcs-port", str(gcs), "--api-port", str(api), "--speed-factor", "0"]
    first = subprocess.Popen([HEXFTC, *args, "--duration", "600"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        assert first.stdout.readline().startswith("hexftc plant ready:")
        r = subprocess.run([HEXFTC, *args, "--duration", "0.1"], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert r.stderr.count("\n") == 1 and r.stdout == "", (r.stdout, r.stderr)
        assert (f"gcs link: cannot bind UDP 0.0.0.0:{gcs + 4020} (Address already in use): "
                "another plant") in r.stderr
        # its own GCS port, the same API port: the API link is the clash
        r = subprocess.run([HEXFTC, *args[:-4], "--gcs-port", str(_free_pair(4020)),
                            "--api-port", str(api), "--speed-factor", "0", "--duration", "0.1"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and f"api link: cannot bind UDP 0.0.0.0:{api + 40}" in r.stderr
        assert first.poll() is None  # the first plant never noticed
    finally:
        first.terminate()
        first.communicate(timeout=30)


# ----------------------------------------------------------------------------- divergence
@pytest.fixture
def unchecked_airframes(monkeypatch):
    """Let an airframe past the loader's bounds, to show what the plant does when its
    integration diverges anyway (the bounds make that rare, the detector makes it loud)."""
    import hexcore.airframe
    import sitl_plant.physics
    import sitl_plant.vehicle

    for mod in (hexcore.airframe, sitl_plant.physics, sitl_plant.vehicle):
        monkeypatch.setattr(mod, "check_airframe", lambda *a, **k: None)


def _fast_lag(tmp_path) -> Path:
    """An airframe RK4 at 1 kHz cannot integrate: a 0.1 mN m motor on a 1e-10 kg m² rotor
    (its speed settles with time scale J_r c/(2 kM ω) of microseconds, the loader's bound is
    4 ms). (A 0.3 ms lag alone no longer diverges: the motor's torque limits clip the
    overshoots that made it.)"""
    p = tmp_path / "tau.toml"
    p.write_text(HEX.replace("rotor_inertia_kg_m2 = 6.0e-5",
                             "rotor_inertia_kg_m2 = 1e-10\ntorque_max_Nm = 1e-4"))
    return p


def test_diverged_physics_raises_and_keeps_raising(tmp_path, unchecked_airframes):
    from hexcore.errors import SimulationError
    from sitl_plant.vehicle import Vehicle

    v = Vehicle(str(_fast_lag(tmp_path)))
    v.arm()
    with pytest.raises(SimulationError, match=r"diverged by t = 0\.0\d\d s: rotor speeds .* "
                                              r"outside \[0, 7000\] rpm \(RK4 at 1000 Hz"):
        for _ in range(25):  # the spin-up to idle gets there within 0.1 s
            v.tick()
    with pytest.raises(SimulationError):  # never silently goes on from a garbage state
        v.tick()


def test_sim_reports_divergence_as_a_failure_not_crashed_false(tmp_path, capsys,
                                                               unchecked_airframes):
    out, err = main_error(capsys, ["sim", "--airframe", str(_fast_lag(tmp_path)), "--json",
                                   "--duration", "2", "--truth-log", str(tmp_path / "t")],
                          "simulation diverged by t = 0.004 s")
    assert out == ""  # no summary claiming "crashed": false
    assert (tmp_path / "t" / "truth.csv").exists()  # the log up to there is kept


def test_plant_stops_with_statustext_and_one_line(tmp_path, capsys, unchecked_airframes):
    from sitl_plant.link.mav import mavlink as M
    from tests.link.rig import texts

    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.5)
    try:
        main_error(capsys, ["plant", "--airframe", str(_fast_lag(tmp_path)), "--no-signing",
                            "--companion-bind", "127.0.0.1", "--companion-port",
                            str(free_udp_port()), "--gcs-port", str(gcs.getsockname()[1]),
                            "--api-port", "9", *ANY_LOCAL, "--speed-factor", "0",
                            "--initial-altitude", "10", "--duration", "5"],
                   "simulation diverged by t = 0.0", "rotor")
        from hexcore.mavframe import split_frames
        from sitl_plant.link.mav import new_codec

        dec = new_codec(250, 0)
        msgs = []
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:
            try:
                data = gcs.recv(65535)
            except TimeoutError:
                break
            msgs += [dec.decode(bytearray(f.buf)) for f in split_frames(data)]
    finally:
        gcs.close()
    st = [m for m in msgs if m.get_type() == "STATUSTEXT"]
    assert "Simulation diverged: plant stopped" in texts(st)
    assert any(m.severity == M.MAV_SEVERITY_EMERGENCY for m in st)


# ----------------------------------------------------------------------------- JSON
def test_json_outputs_never_contain_nan(capsys, monkeypatch):
    import numpy as np

    from hexcore.jsonout import dumps
    from sitl_plant import simcli

    doc = {"a": float("nan"), "b": [np.float64("inf"), -np.inf, 1.5], "c": np.int64(3),
           "d": np.array([1.0, np.nan]), "e": None, "f": True}
    assert strict_json(dumps(doc)) == {"a": None, "b": [None, None, 1.5], "c": 3,
                                       "d": [1.0, None], "e": None, "f": True}
    monkeypatch.setattr(simcli, "simulate", lambda args: {"max_tilt_deg": float("nan"),
                                                          "crashed": False})
    from hexftc.cli import main

    assert main(["sim", "--json"]) == 0
    assert strict_json(capsys.readouterr().out) == {"max_tilt_deg": None, "crashed": False}
    assert main(["analyze", "--json", "--max-failed", "1"]) == 0
    assert len(strict_json(capsys.readouterr().out)["cases"]) == 6


@pytest.mark.parametrize("argv,needle", [
    (["--wind", "fast"], "--wind speed: 'fast' is not a number"),
    (["--wind", "70"], "--wind speed: must be <= 60"),
    (["--seed", "-1"], "--seed must be >= 0"),
    (["--flight-timeout", "inf"], "--flight-timeout must be a finite number"),
])
def test_run_checks_what_its_plants_would_reject_before_anything_starts(tmp_path, capsys,
                                                                        argv, needle):
    """These used to surface as 'plant exited with status 2 before it was ready (see
    plant.log)' after a run directory was made."""
    main_error(capsys, ["run", "--runs-dir", str(tmp_path / "runs"), *argv], needle)
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("argv,needle", [
    (["sim", "--duration", "abc"], "invalid float value: 'abc'"),
    (["companion", "--strategy", "bogus"], "invalid choice: 'bogus'"),
    (["mission", "circle", "--radius", "x"], "invalid float value: 'x'"),
    (["mission"], "required: SCRIPT"),
    (["plant", "--bogus"], "unrecognized arguments: --bogus"),
    (["plant", "--signing-key", "k", "--no-signing"], "not allowed with"),
    (["bogus"], "invalid choice: 'bogus'"),
])
def test_argparse_errors_are_one_line_too(capsys, argv, needle):
    """argparse printed its usage block (5-13 lines) before the error line."""
    from hexftc.cli import main

    with pytest.raises(SystemExit) as ei:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert ei.value.code == 2 and len(err.splitlines()) == 1, err
    assert needle in err and err.endswith("--help)"), err


def test_python_m_entry_points_share_the_one_line_errors():
    for mod, bad in (("companion", "--duration=x"), ("mission.circle", "--laps=x"),
                     ("sitl_plant", "--bogus")):
        r = subprocess.run([sys.executable, "-m", mod, bad], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (mod, r.stderr)


def test_harness_json_output_is_checked_before_the_campaign(capsys, not_a_dir):
    from hexftc.harness import main

    assert main(["--json", str(not_a_dir / "h.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--json" in err and "not a directory" in err


def test_run_cli_is_how_every_command_ends(capsys):
    from hexcore.errors import ConfigError, run_cli

    assert run_cli("x", lambda a: None, 1) == 0
    assert run_cli("x", lambda: 3) == 3

    def bad():
        raise ConfigError("--speed-factor must be >= 0")

    def ctrl_c():
        raise KeyboardInterrupt

    assert run_cli("hexftc plant", bad) == 2
    assert capsys.readouterr().err == "hexftc plant: error: --speed-factor must be >= 0\n"
    assert run_cli("companion", ctrl_c) == 130
    assert capsys.readouterr().err == "companion: interrupted\n"

    def bug():
        raise ZeroDivisionError  # a programming error is not turned into a user error

    with pytest.raises(ZeroDivisionError):
        run_cli("x", bug)
