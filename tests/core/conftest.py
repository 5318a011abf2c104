"""Fixtures for the reconfiguration-core tests."""

from __future__ import annotations

import pytest

from hexcore.airframe import load_airframe
from tests.core._helpers import airframe_text


@pytest.fixture
def hexa_omega_max(tmp_path):
    """Factory: the seed hexarotor with another omega_max, loaded from a real TOML file."""

    def make(omega_max_rpm: float):
        p = tmp_path / f"hex_{int(omega_max_rpm)}.toml"
        p.write_text(airframe_text(omega_max_rpm))
        return load_airframe(p), p

    return make
