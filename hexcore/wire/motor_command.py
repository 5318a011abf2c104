"""The normalised motor command, as both ends of the companion link (and the plant) read it.

``c ∈ [0, 1]`` maps linearly onto the commanded rotor speed
``ω_cmd = ω_min + c·(ω_max − ω_min)`` (the airframe's idle and top speed, ``motor.omega_min_rpm``
/ ``motor.omega_max_rpm``); ``c = MOTOR_STOP`` (−1) commands the ESC to stop the motor
(0 rpm, through the motor lag). NaN, ±inf and anything else outside ``[0, 1] ∪ {−1}`` are
invalid, and one invalid value makes the whole frame invalid (``ACTUATOR_OUTPUT_STATUS`` /
``SET_ACTUATOR_CONTROL_TARGET``, docs/ARCHITECTURE.md "Normalised motor command").

One home for the map both ways and the validity rule. The scalar kernels are
:func:`hexcore.jit.njit` compiled, so compiled hot loops can call them (a call between
compiled functions costs nothing); the array functions take any array-like.
"""

from __future__ import annotations

import math

import numpy as np

from hexcore.jit import njit

__all__ = [
    "MOTOR_STOP",
    "STOP_TOLERANCE",
    "command_to_rpm",
    "rpm_to_command",
    "command_to_rpm_scalar",
    "rpm_to_command_scalar",
    "command_value_valid",
    "command_vector_valid",
]

#: Normalised actuator value that means "motor stopped" (ESC commanded to 0 rpm).
MOTOR_STOP = -1.0
#: How close to MOTOR_STOP a (float-rounded) value still means "stopped" in the map.
STOP_TOLERANCE = 1e-9


@njit
def command_to_rpm_scalar(c: float, omega_min_rpm: float, omega_max_rpm: float) -> float:
    """One command → commanded rotor speed (rpm): MOTOR_STOP → 0, else the linear map of
    ``c`` clipped to [0, 1] (NaN stays NaN). Out of contract, anything at or below
    MOTOR_STOP (to :data:`STOP_TOLERANCE`) reads as stopped too."""
    if c <= MOTOR_STOP + STOP_TOLERANCE:
        return 0.0
    if c < 0.0:
        c = 0.0
    elif c > 1.0:
        c = 1.0
    return omega_min_rpm + c * (omega_max_rpm - omega_min_rpm)


@njit
def rpm_to_command_scalar(omega_rpm: float, omega_min_rpm: float, omega_max_rpm: float) -> float:
    """One rotor speed (rpm) → command in [0, 1] (below idle → 0, above top speed → 1)."""
    c = (omega_rpm - omega_min_rpm) / (omega_max_rpm - omega_min_rpm)
    if c < 0.0:
        return 0.0
    if c > 1.0:
        return 1.0
    return c


@njit
def _command_to_rpm_1d(c, lo, hi):
    out = np.empty(c.shape[0])
    for i in range(c.shape[0]):
        out[i] = command_to_rpm_scalar(c[i], lo, hi)
    return out


@njit
def _rpm_to_command_1d(w, lo, hi):
    out = np.empty(w.shape[0])
    for i in range(w.shape[0]):
        out[i] = rpm_to_command_scalar(w[i], lo, hi)
    return out


def command_to_rpm(c, omega_min_rpm: float, omega_max_rpm: float) -> np.ndarray:
    """Normalised commands → commanded rotor speeds (rpm); MOTOR_STOP → 0 (a new array)."""
    a = np.asarray(c, dtype=np.float64)
    return _command_to_rpm_1d(a.ravel(), float(omega_min_rpm),
                              float(omega_max_rpm)).reshape(a.shape)


def rpm_to_command(omega_rpm, omega_min_rpm: float, omega_max_rpm: float,
                   stopped=None) -> np.ndarray:
    """Rotor speeds (rpm) → commands in [0, 1]; where ``stopped`` (a bool mask) → MOTOR_STOP."""
    a = np.asarray(omega_rpm, dtype=np.float64)
    c = _rpm_to_command_1d(a.ravel(), float(omega_min_rpm),
                           float(omega_max_rpm)).reshape(a.shape)
    if stopped is not None:
        c = np.where(stopped, MOTOR_STOP, c)
    return c


def command_value_valid(v: float) -> bool:
    """Whether one value is a valid command: finite and in [0, 1], or MOTOR_STOP."""
    return math.isfinite(v) and (0.0 <= v <= 1.0 or v == MOTOR_STOP)


def command_vector_valid(c, n: int) -> bool:
    """Whether ``c`` is a valid frame of ``n`` commands (every value valid, the right length).
    Anything that is not a numeric vector is invalid too."""
    try:
        a = np.asarray(c, dtype=float)
    except (TypeError, ValueError):
        return False
    if a.shape != (n,):
        return False
    # the scalar rule on plain floats: for a handful of motors faster than numpy's reductions
    return all(map(command_value_valid, a.tolist()))
