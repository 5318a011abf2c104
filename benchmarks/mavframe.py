"""Cost of checking the companion link's traffic: hexcore.mavframe.split_frames.

One datagram as the companion sends it each control tick and the plant receives it is a
few signed MAVLink 2 frames; the plant's sensor datagram to the companion has six (four
HIGHRES_IMU, ACTUATOR_OUTPUT_STATUS, HEARTBEAT). Timed: splitting and CRC-checking one
such datagram (signature verification is the receiver's, not timed here), best of 5 runs
of 20,000 datagrams. A corrupted one is timed too, the slow path: its first third ends in
a frame cut short with a broken checksum and a false start marker, then the rest follows.

The last printed line is the figure: ``split_frames <x> us per 6-frame datagram``.
"""

from __future__ import annotations

import timeit

from hexcore.mavframe import sign_frame, split_frames
from hexcore.px4 import PLANT_COMPID, PLANT_SYSID
from sitl_plant.link.mav import mavlink as M
from sitl_plant.link.mav import new_codec

N = 20_000
KEY = bytes(range(32))


def _datagram() -> bytes:
    mav = new_codec(PLANT_SYSID, PLANT_COMPID)
    msgs = [M.MAVLink_highres_imu_message(1000 * k, *[0.1] * 12, 0x3F, 0) for k in range(4)]
    msgs += [M.MAVLink_actuator_output_status_message(4000, 0, [0.5] * 32),
             M.MAVLink_heartbeat_message(13, 12, 129, 0, 4, 3)]
    return b"".join(sign_frame(m.pack(mav), KEY, 0, 10**12 + k) for k, m in enumerate(msgs))


def _us_per_call(data: bytes) -> float:
    return min(timeit.repeat(lambda: split_frames(data), number=N, repeat=5)) / N * 1e6


def main() -> None:
    good = _datagram()
    assert len(split_frames(good)) == 6
    bad = bytearray(good[: len(good) // 3])
    bad[-14] ^= 0xFF
    bad[-10:] = bytes([0xFD, 30, 0x04, 0, 1, 1, 0, 0, 0, 0])
    corrupted = bytes(bad) + good[len(good) // 3:]
    print(f"corrupted datagram: {_us_per_call(corrupted):.1f} us "
          f"({len(split_frames(corrupted))} good frames kept)")
    print(f"split_frames {_us_per_call(good):.1f} us per 6-frame datagram")


if __name__ == "__main__":
    main()
