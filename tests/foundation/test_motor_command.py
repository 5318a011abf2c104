"""The normalised motor command (hexcore.wire.motor_command): the map both ways and the rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexcore.wire.motor_command import (
    MOTOR_STOP,
    command_to_rpm,
    command_to_rpm_scalar,
    command_value_valid,
    command_vector_valid,
    rpm_to_command,
    rpm_to_command_scalar,
)

LO, HI = 1200.0, 7000.0


def test_the_map_is_linear_between_idle_and_top_speed_and_stop_is_zero():
    c = np.array([0.0, 0.25, 1.0, MOTOR_STOP, math.nan])
    w = command_to_rpm(c, LO, HI)
    assert w[:4].tolist() == [LO, LO + 0.25 * (HI - LO), HI, 0.0]
    assert math.isnan(w[4])
    # out of contract: clipped into [idle, top]; anything at or below MOTOR_STOP is stopped
    assert command_to_rpm([1.5, -0.5, -2.0], LO, HI).tolist() == [HI, LO, 0.0]
    assert command_to_rpm(np.zeros((2, 3)), LO, HI).shape == (2, 3)


def test_rpm_to_command_inverts_the_map_and_marks_stopped_motors():
    w = np.array([LO, 3000.0, HI, 100.0, 9000.0])
    c = rpm_to_command(w, LO, HI)
    assert c.tolist() == [0.0, (3000.0 - LO) / (HI - LO), 1.0, 0.0, 1.0]
    np.testing.assert_allclose(command_to_rpm(c[:3], LO, HI), w[:3])
    stopped = rpm_to_command(w, LO, HI, stopped=np.array([0, 1, 0, 0, 1], bool))
    assert stopped[1] == stopped[4] == MOTOR_STOP and stopped[0] == 0.0


@pytest.mark.parametrize("x", [0.0, 0.3, 1.0, MOTOR_STOP, -0.3, 1.7, math.nan])
def test_scalar_kernels_agree_with_the_array_functions(x):
    a = command_to_rpm([x], LO, HI)[0]
    s = command_to_rpm_scalar(x, LO, HI)
    assert (math.isnan(a) and math.isnan(s)) or a == s
    w = LO + x * (HI - LO)
    a2, s2 = rpm_to_command([w], LO, HI)[0], rpm_to_command_scalar(w, LO, HI)
    assert (math.isnan(a2) and math.isnan(s2)) or a2 == s2


def test_validity_rule_one_bad_value_spoils_the_frame():
    for v in (0.0, 0.5, 1.0, MOTOR_STOP):
        assert command_value_valid(v)
    for v in (-0.5, 1.0001, -1.0001, math.nan, math.inf, -math.inf):
        assert not command_value_valid(v)
    assert command_vector_valid([0.0, 0.5, 1.0, MOTOR_STOP], 4)
    assert not command_vector_valid([0.0, 0.5, 1.0, MOTOR_STOP], 3)  # wrong length
    assert not command_vector_valid([0.0, 0.5, math.nan, 1.0], 4)
    assert not command_vector_valid([0.0, 0.5, 1.2, 1.0], 4)
    assert not command_vector_valid(["a", 0.5], 2) and not command_vector_valid(None, 1)
    assert not command_vector_valid([[0.0, 0.5]], 2)
