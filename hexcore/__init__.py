"""hexcore — the flight maths both sides of hexftc share.

Pure, synchronous numpy/scipy code with no I/O: the airframe description and its loader,
frame and quaternion conventions, the control-effectiveness model, allocation, operating
points, linearisation and gains, and the plain message types that carry sensor data and
actuator commands between the plant and the companion (the MAVLink adapters convert them).
"""

from hexcore.errors import HexftcError

__all__ = ["HexftcError"]
