"""``hexftc run`` pieces that need no process: options, the key file, run directories."""

from __future__ import annotations

import argparse
import stat
from dataclasses import replace

import pytest

from hexcore.errors import ConfigError
from hexftc import run as R
from hexftc.cli import main as hexftc_main


def _args(*argv):
    p = argparse.ArgumentParser()
    R.configure("run", p)
    return p.parse_args(list(argv))


def test_defaults_are_seed004_with_motor_1_half_way_round():
    o = R._options(_args())
    assert o.fail_motor == 1 and o.mission_opts.fail_at_s == pytest.approx(10.471975, rel=1e-6)
    assert o.baselines == ["baseline", "baseline_plain"]
    argv = o.mission_argv
    assert argv[argv.index("--fail-motor") + 1] == "1" and "--follower" in argv
    assert R._options(_args("--fail-motor", "0")).fail_motor is None
    assert R._options(_args("--baseline", "none")).baselines == []


@pytest.mark.parametrize("argv, needle", [
    (["--speed", "15"], "9.90 m/s"),
    (["--fail-at", "40"], "after the mission ends"),
    (["--fail-motor", "8"], "has motors 1..6"),
    (["--fail-motor", "0", "--fail-at", "3"], "needs a failing motor"),
    (["--speed-factor", "100"], "--speed-factor"),
    (["--gcs-port", "70000"], "--gcs-port"),
])
def test_bad_input_fails_before_anything_starts(tmp_path, capsys, argv, needle):
    rc = hexftc_main(["run", "--runs-dir", str(tmp_path / "runs"), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "runs").exists()  # nothing was created, nothing flew


def test_signing_key_is_fresh_and_private(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    ka, kb = R._write_key(a), R._write_key(b)
    assert stat.S_IMODE(ka.stat().st_mode) == 0o600
    ta, tb = ka.read_text().strip(), kb.read_text().strip()
    # 32 random bytes as 64 lower-case hex digits (the form --signing-key reads), each run its own
    assert len(ta) == 64 and set(ta) <= set("0123456789abcdef") and ta != tb
    assert bytes.fromhex(ta) != bytes(32)
    with pytest.raises(FileExistsError):  # never overwrites a key
        R._write_key(a)


def test_run_directories_never_collide(tmp_path):
    d1, d2 = R._run_dir(tmp_path), R._run_dir(tmp_path)
    assert d1 != d2 and d1.is_dir() and d2.is_dir()
    (tmp_path / "file").write_text("")
    with pytest.raises(ConfigError):  # --runs-dir under a file: a one-line error, not a traceback
        R._run_dir(tmp_path / "file" / "x")


def test_display_shows_events_not_noise(capsys):
    d = R.Display()
    d.child_line("companion", "plant", "hexftc plant ready: sysid 1, api udp 127.0.0.1:1")
    d.child_line("companion", "plant", "hexftc plant: t=33.8 s fault motor=1 kind=off")
    d.child_line("companion", "plant", "some debug chatter")
    d.child_line("companion", "mission", "mavsdk debug: hello")
    d.child_line("companion", "mission", "[  10.00 s] ready    ready")
    out = capsys.readouterr().out
    assert "plant ready: sysid 1" in out and "fault motor=1" in out and "[  10.00 s] ready" in out
    assert "chatter" not in out and "mavsdk debug" not in out


@pytest.mark.parametrize("argv", [
    [],
    ["--radius", "7.5", "--speed", "2.25", "--altitude", "12", "--yaw", "tangent",
     "--direction", "ccw", "--follower", "offboard", "--laps", "2", "--start-offset", "1.5",
     "--fail-motor", "4", "--fail-at", "3.25", "--fail-type", "stuck"],
    ["--fail-motor", "0", "--speed", "12", "--force", "--yaw", "center"],
])
def test_the_mission_flies_what_run_validated(argv):
    """``hexftc run``'s options are the mission's own: the argv it starts the mission with
    parses, with the mission's parser, back to the options it validated."""
    from mission.circle import configure
    from mission.circle_options import circle_options_from_args

    o = R._options(_args(*argv))
    p = argparse.ArgumentParser()
    configure(p)
    back = circle_options_from_args(p.parse_args(o.mission_argv))
    assert o.mission_opts == replace(back, n_motors=o.mission_opts.n_motors,
                                     gravity_m_s2=o.mission_opts.gravity_m_s2,
                                     warnings=o.mission_opts.warnings)


@pytest.mark.parametrize("where", ["flight", "report"])
def test_a_sigterm_stops_the_run_cleanly_while_flying_and_while_scoring(tmp_path, capsys,
                                                                       monkeypatch, where):
    """SIGTERM is the stop a supervisor (CI, docker, systemd) sends: during the flights and
    during the scoring and report that follow them, ``hexftc run`` says what it stopped and
    exits 130, never a traceback or a bare death by the signal; afterwards SIGTERM is the
    caller's again and the run's signing key is gone."""
    import os
    import signal
    import time

    def _term(*_a, **_k):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5.0)  # the handler interrupts this at once
        raise AssertionError("SIGTERM did not stop the run")

    flown = []
    monkeypatch.setattr(R, "fly", _term if where == "flight" else
                        (lambda fl, *a: flown.append(fl.key)))
    monkeypatch.setattr(R, "_finish", _term)
    before = signal.getsignal(signal.SIGTERM)
    rc = R.run("run", _args("--runs-dir", str(tmp_path / "runs")))
    out = capsys.readouterr().out
    assert rc == 130, out
    want = "interrupted while scoring" if where == "report" else "partial logs in"
    assert want in out, out
    assert signal.getsignal(signal.SIGTERM) is before
    assert not list((tmp_path / "runs").rglob("*.key")), list((tmp_path / "runs").rglob("*"))
    assert flown == ([] if where == "flight" else ["companion", "baseline", "baseline_plain"])
