"""The plant's report of the override engagement, in every tick's companion datagram.

``NAMED_VALUE_INT`` named :data:`NAME` (``OVR_SINCE``), from the autopilot (1/1) on the
companion link, once per control tick: ``time_boot_ms`` is the tick's simulation time (ms)
and ``value`` the simulation time (ms) at which the current engagement began, or
:data:`NOT_ENGAGED` (-1) while the autopilot has the motors. The companion compares it
with what it wants (docs/mavlink.md, "Engagement"): a value that changes means the plant
released and engaged again in between.
"""

from __future__ import annotations

__all__ = ["NAME", "NOT_ENGAGED", "encode_since", "decode_since_us"]

NAME = "OVR_SINCE"
NOT_ENGAGED = -1


def encode_since(engaged: bool, since_us: int) -> int:
    """The NAMED_VALUE_INT value for an engagement that began at ``since_us`` (sim µs)."""
    if not engaged:
        return NOT_ENGAGED
    return int(min(max(since_us, 0) // 1000, 2**31 - 1))


def decode_since_us(value: int) -> int:
    """Engagement start in simulation µs, or -1 when not engaged."""
    v = int(value)
    return -1 if v < 0 else v * 1000
