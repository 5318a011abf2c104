"""``hexftc plant`` as a process: user errors, the ready line, clean stop, logs, signed link."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from hexcore.mavframe import sign_frame, split_frames
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec
from sitl_plant.link.signing import signing_time_now
from tests.link.plantproc import HEXFTC, PlantProcess

KEY_HEX = "0f" * 32
# any free local ports for the GCS and API links (the default, PX4's fixed 18570/14580 for the
# default peers, would collide with a plant or a test run elsewhere on the machine)
ANY_LOCAL_PORTS = ("--gcs-local-port", "0", "--api-local-port", "0")


def run_plant(*args, timeout=60):
    return subprocess.run([HEXFTC, "plant", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("args,needle", [
    (["--signing-key", "/nonexistent/k.key"], "not found"),
    (["--fail", "9@3"], "--fail motor"),
    (["--fail", "1"], "MOTOR@T"),
    (["--fail", "1@2:melted"], "kind"),
    (["--wind", "5,x"], "--wind direction"),
    (["--home", "100,0,0"], "--home latitude"),
    (["--home", "47,8"], "LAT,LON,ALT"),
    (["--speed-factor", "-1"], "--speed-factor"),
    (["--speed-factor", "nan"], "finite"),
    (["--param", "NOPE=1"], "unknown parameter"),
    (["--param", "MIS_TAKEOFF_ALT=5000"], "out of range"),
    (["--api-port", "70000"], "--api-port"),
    (["--companion-link-id", "300"], "--companion-link-id"),
])
def test_user_errors_are_one_line_and_exit_2(args, needle):
    r = run_plant(*args)
    assert r.returncode == 2
    err = r.stderr.strip()
    assert "Traceback" not in r.stderr and len(err.splitlines()) == 1, r.stderr
    assert needle in err and err.startswith("hexftc plant: error:")


@pytest.mark.parametrize("content,needle", [
    ("abc\n", "64 hex characters"),
    ("g" * 64 + "\n", "not hexadecimal"),
    (KEY_HEX * 2, "64 hex characters"),
])
def test_bad_key_files(tmp_path, content, needle):
    k = tmp_path / "k.key"
    k.write_text(content)
    r = run_plant("--signing-key", str(k))
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr


def test_signing_key_and_no_signing_are_exclusive(tmp_path):
    k = tmp_path / "k.key"
    k.write_text(KEY_HEX)
    r = run_plant("--signing-key", str(k), "--no-signing")
    assert r.returncode == 2 and "not allowed with" in r.stderr


def test_busy_companion_port_is_a_user_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        r = run_plant("--no-signing", "--companion-bind", "127.0.0.1", "--companion-port",
                      str(port), "--duration", "0.1", *ANY_LOCAL_PORTS)
    assert r.returncode == 2 and "cannot bind" in r.stderr and "Traceback" not in r.stderr


def test_python_m_sitl_plant_is_hexftc_plant():
    r = subprocess.run([sys.executable, "-m", "sitl_plant", "--help"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and "--signing-key" in r.stdout and "--lockstep" in r.stdout
    r = subprocess.run([sys.executable, "-m", "sitl_plant", "--fail", "x"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "hexftc plant: error" in r.stderr


@pytest.mark.e2e
def test_ready_line_sigterm_summary_and_logs(tmp_path):
    k = tmp_path / "k.key"
    k.write_text(KEY_HEX + "\n")
    tlog = tmp_path / "p.tlog"
    p = PlantProcess("--signing-key", str(k), "--speed-factor", "4", "--tlog", str(tlog),
                     "--truth-log", str(tmp_path / "truth"), "--stats-json",
                     str(tmp_path / "s.json"))
    try:
        line = p.ready_line
        assert line.startswith("hexftc plant ready: sysid 1, ")
        assert f"api udp 127.0.0.1:{p.api_port}" in line
        assert f"gcs udp 127.0.0.1:{p.gcs_port}" in line
        assert f"companion udp 127.0.0.1:{p.companion_port} (signed, link_id 0)" in line
        time.sleep(1.0)
        p.proc.send_signal(signal.SIGTERM)
        status, err = p.stop()
    finally:
        p.kill()
    assert status == 0, err
    assert "stopped at t=" in err and "no frames dropped" in err
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["sim_time_s"] > 1.0
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    from sitl_plant.link.tlog import link_tlog_path

    n_hb = 0
    for link in ("gcs", "api"):  # one tlog per link
        log = mavutil.mavlink_connection(str(link_tlog_path(tlog, link)), dialect="common")
        while (m := log.recv_match()) is not None:
            n_hb += m.get_type() == "HEARTBEAT"
    # 1 Hz on the GCS and API links for the simulated time (the companion never connected)
    assert n_hb >= 2 * int(s["sim_time_s"])
    assert bytes.fromhex(KEY_HEX) not in tlog.read_bytes()
    assert (tmp_path / "truth" / "truth.csv").stat().st_size > 0


def test_ready_line_without_key_says_companion_off():
    r = run_plant("--duration", "0.02", "--speed-factor", "0", "--api-port", "9",
                  "--gcs-port", "9", *ANY_LOCAL_PORTS)
    assert r.returncode == 0
    assert "companion off (give --signing-key PATH, or --no-signing)" in r.stdout


@pytest.mark.e2e
def test_signed_companion_process_engages_flies_and_times_out(tmp_path):
    """A pymavlink companion on the signed link: engage, hover on overrides, go silent."""
    k = tmp_path / "k.key"
    k.write_text(KEY_HEX)
    key = bytes.fromhex(KEY_HEX)
    # 3 s of simulation (1.5 s wall at 2x) of override loss tolerance, not the default 0.1 s:
    # this client is Python in the test process, and a loaded machine (a busy neighbour on
    # one core, other sessions' tests) stalls it past 0.5 s; the plant's own timeout is
    # tested in process
    p = PlantProcess("--signing-key", str(k), "--initial-altitude", "8", "--speed-factor", "2",
                     "--companion-timeout", "3.0", "--truth-log", str(tmp_path / "truth"))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(30.0)  # bounds waiting only
    dest = ("127.0.0.1", p.companion_port)
    mav = new_codec(1, 191)
    dec = new_codec(250, 0)
    ts = signing_time_now()

    def send(*msgs):
        nonlocal ts
        out = b""
        for m in msgs:
            ts += 1
            out += sign_frame(m.pack(mav), key, 0, ts)
        sock.sendto(out, dest)

    def recv_msgs():
        """Everything the plant has sent since the last call, oldest first: a client that
        fell behind answers the newest tick only (as a real companion would), so a loaded
        machine delays its answers but never lets them lag further and further behind."""
        data = [sock.recv(65535)]
        sock.setblocking(False)
        try:
            while True:
                data.append(sock.recv(65535))
        except BlockingIOError:
            pass
        finally:
            sock.settimeout(30.0)
        frames = [f for d in data for f in split_frames(d)]
        assert all(f.signed for f in frames)
        return [dec.decode(bytearray(f.buf)) for f in frames]

    from hexcore.airframe import load_airframe
    from hexcore.effectiveness import hover_rpm

    af = load_airframe()
    c_hover = (hover_rpm(af) - af.motor.omega_min_rpm) / (af.motor.omega_max_rpm
                                                          - af.motor.omega_min_rpm)
    try:
        send(M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_GUIDED_ENABLE, 0, 1, 0, 0, 0,
                                            0, 0, 0))
        acked = False
        n_override = 0
        active = []
        # 3 s of simulation (the plant's clock, in its IMU stamps), however long the machine
        # takes; the wall-clock bound only stops a wait that would never end
        t_end = time.monotonic() + 120.0
        t_first_us = t_last_us = None
        while time.monotonic() < t_end and (t_first_us is None
                                            or t_last_us - t_first_us < 3_000_000):
            msgs = recv_msgs()
            for m in msgs:
                if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_NAV_GUIDED_ENABLE:
                    assert m.result == M.MAV_RESULT_ACCEPTED
                    acked = True
            imu = [m for m in msgs if m.get_type() == "HIGHRES_IMU"]
            if imu:
                t_last_us = imu[-1].time_usec
                t_first_us = t_last_us if t_first_us is None else t_first_us
            if imu and acked:
                send(M.MAVLink_set_actuator_control_target_message(
                    imu[-1].time_usec, 0, 1, 1, [c_hover] * 6 + [0, 0]))
                n_override += 1
            aos = [m for m in msgs if m.get_type() == "ACTUATOR_OUTPUT_STATUS"]
            if aos and n_override > 20:
                active.append(aos[-1].active)
        assert acked and n_override > 40
        # the motors followed the override (all six driven by it) on nearly every tick
        assert active.count(0b111111) >= 0.9 * len(active), active
        # silence for 6 s of simulation: COM_OVR_LOSS_T (3 s) passes
        t_quiet_us = t_last_us
        while time.monotonic() < t_end and t_last_us - t_quiet_us < 6_000_000:
            imu = [m for m in recv_msgs() if m.get_type() == "HIGHRES_IMU"]
            t_last_us = imu[-1].time_usec if imu else t_last_us
        status, err = p.stop()
    finally:
        sock.close()
        p.kill()
    assert status == 0
    assert "override_engaged" in err and "override_timeout" in err
    events = [json.loads(x) for x in (tmp_path / "truth" / "events.jsonl").read_text().splitlines()]
    kinds = [e["kind"] for e in events]
    assert "override_engaged" in kinds and "override_timeout" in kinds and "crash" not in kinds


@pytest.mark.e2e
def test_signals_all_through_the_shutdown_still_end_in_a_clean_exit(tmp_path):
    # a supervisor's SIGINT right after its SIGTERM once arrived after the plant had put the
    # default handlers back and ended a clean stop with -SIGINT after its summary (issue 20):
    # a burst of them until the process is gone covers every moment of its shutdown
    p = PlantProcess("--no-signing", "--speed-factor", "4", "--stats-json",
                     str(tmp_path / "s.json"))
    try:
        time.sleep(0.5)
        p.proc.send_signal(signal.SIGTERM)
        t_end = time.monotonic() + 30.0  # bounds the burst only
        sent = 0
        while p.proc.poll() is None and time.monotonic() < t_end:
            p.proc.send_signal(signal.SIGINT)
            sent += 1
            time.sleep(0.001)
        status, err = p.stop()
    finally:
        p.kill()
    assert sent > 0 and status == 0, err
    assert "hexftc plant: stopped at t=" in err and (tmp_path / "s.json").exists()


def _lockstep_with_the_trivial_client(tmp_path, start_after_s: float = 0.0):
    """2 s of an unpaced lockstep plant answered by the trivial client, which starts
    ``start_after_s`` of wall time after the plant's ready line. (stats, answers sent)"""
    from sitl_plant.link.trivialclient import free_port, serve, start_plant

    port = free_port()
    stats = tmp_path / "s.json"
    plant = start_plant("--lockstep", "--speed-factor", "0", "--duration", "2", "--no-signing",
                        "--stats-json", str(stats), companion_port=port)
    try:
        if start_after_s:
            time.sleep(start_after_s)  # a companion that takes its time to start
            assert plant.poll() is None
        answers = serve(port, None, stop_after_idle_s=1.0)
        plant.wait(timeout=60)
    finally:
        if plant.poll() is None:
            plant.kill()
    return json.loads(stats.read_text()), answers


@pytest.mark.e2e
def test_lockstep_process_with_the_trivial_client_answers_every_tick(tmp_path):
    s, answers = _lockstep_with_the_trivial_client(tmp_path)
    assert s["ticks"] == 500 and s["sim_time_s"] == pytest.approx(2.0)
    # simulation time waited for the client's first heartbeat: every tick waited for, and
    # got, its answer (the last one's comes after the plant stopped at its duration)
    assert s["lockstep"]["answered"] == 499 and answers >= 499
    assert s["lockstep"].get("answer_timeouts", 0) == 0 and not s["rejected"]


@pytest.mark.e2e
def test_lockstep_holds_simulation_time_until_a_late_companion_is_heard(tmp_path):
    # the GPS-loss e2e test once saw its fault at 6 s come 0.2 s after the EKF converged: on a
    # loaded machine the unpaced plant had run 3.6 s before the companion was heard
    s, answers = _lockstep_with_the_trivial_client(tmp_path, start_after_s=1.5)
    # every tick but the last waited for its answer: the plant had not run before the client
    assert s["ticks"] == 500 and s["lockstep"]["answered"] == 499 and answers >= 499
    assert s["lockstep"]["start_wait_ms"] > 0  # the hold is reported (its length is the machine's)
    assert "start_wait_timeouts" not in s["lockstep"]


@pytest.mark.e2e
def test_lockstep_without_a_companion_runs_free_after_its_wait_and_says_so(tmp_path):
    from sitl_plant.link.trivialclient import free_port, start_plant

    stats = tmp_path / "s.json"
    plant = start_plant("--lockstep", "--lockstep-wait", "0.3", "--speed-factor", "0",
                        "--duration", "1", "--no-signing", "--stats-json", str(stats),
                        companion_port=free_port())
    try:
        _, err = plant.communicate(timeout=60)
    finally:
        if plant.poll() is None:
            plant.kill()
    assert plant.returncode == 0, err
    s = json.loads(stats.read_text())
    assert s["ticks"] == 250 and s["lockstep"]["start_wait_timeouts"] == 1
    assert "no companion heard in 0.3 s; simulation time runs free" in err


@pytest.mark.parametrize("opt", ["--api-port", "--gcs-port"])
def test_a_ground_peer_port_of_0_is_a_user_error(opt):
    # port 0 is "any" for a local port, but nothing can be sent to it: the kernel refuses
    # every datagram (EINVAL), which once ended the plant with a traceback at its first tick
    r = run_plant("--no-signing", opt, "0", "--duration", "0.1", *ANY_LOCAL_PORTS)
    assert r.returncode == 2 and opt in r.stderr and "Traceback" not in r.stderr
