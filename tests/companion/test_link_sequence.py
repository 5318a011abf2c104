"""The companion's outgoing frames carry consecutive MAVLink sequence numbers."""

from companion.link import CompanionLink
from companion.loop import CompanionConfig, CompanionLoop
from hexcore.airframe import load_airframe
from tests.conftest import free_udp_port


def test_outgoing_frames_number_themselves():
    af = load_airframe()
    loop = CompanionLoop(af, CompanionConfig())
    link = CompanionLink(af, loop, f"udpout:127.0.0.1:{free_udp_port()}", None, log=lambda s: None)
    try:
        hb = link.enc.heartbeat_encode(18, 8, 0, 0, 4)
        frames = [link._pack(hb) for _ in range(300)]
    finally:
        link.close()
    seqs = [f[4] for f in frames]  # MAVLink 2: magic, len, incompat, compat, seq
    assert all(f[0] == 0xFD for f in frames)
    assert seqs[:3] == [seqs[0], (seqs[0] + 1) % 256, (seqs[0] + 2) % 256]
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:], strict=False))


def test_the_answer_carries_valid_commands_as_they_are_and_zero_for_invalid_ones():
    """SET_ACTUATOR_CONTROL_TARGET's controls from the loop's command (or the frame's echo):
    valid values (hexcore.wire.motor_command) exactly, anything else 0, unused slots 0."""
    import math

    import numpy as np

    from hexcore.mavframe import mavlink as M
    from hexcore.messages import MotorOutputs, OverrideCommand, SensorFrame
    from hexcore.wire.payload import decode_checked

    af = load_airframe()
    loop = CompanionLoop(af, CompanionConfig(precompute_plans=False))
    link = CompanionLink(af, loop, f"udpout:127.0.0.1:{free_udp_port()}", None, log=lambda s: None)
    try:
        frame = SensorFrame(time_us=8000, imu=[],
                            motors=MotorOutputs(8000, np.array([0.25, -1.0, 0.5, 0.5, 0.5, 0.5]),
                                                "autopilot"))
        cmd = np.array([0.3, math.nan, -1.0, 1.5, math.inf, 1.0 / 3.0])
        answers = {"command": OverrideCommand(time_us=8000, command=cmd),
                   "echo": OverrideCommand(time_us=8000)}
        got = {}
        for name, ans in answers.items():
            msgs = link.answer_messages(frame, ans)
            frames = [link._pack(m) for m in msgs]
            sact = M.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET
            acts = [decode_checked(f) for f in frames if f[7] | (f[8] << 8) == sact]
            assert len(acts) == 1
            got[name] = acts[0]
    finally:
        link.close()

    def wire(values):  # the controls are float32 on the wire
        return [float(np.float32(v)) for v in values]

    assert got["command"].time_usec == 8000
    assert got["command"].controls == wire([0.3, 0.0, -1.0, 0.0, 0.0, 1.0 / 3.0, 0.0, 0.0])
    assert got["echo"].controls == wire([0.25, -1.0, 0.5, 0.5, 0.5, 0.5, 0.0, 0.0])
