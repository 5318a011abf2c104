"""Helpers for the reconfiguration-core tests: modified airframe files and the CLI."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from hexcore.airframe import builtin_airframe_path

HEX_TEXT = builtin_airframe_path("hex-seed000").read_text()
ROOT = Path(__file__).resolve().parents[2]


def airframe_text(omega_max_rpm: float | None = None, text: str = HEX_TEXT) -> str:
    """The seed hexarotor's TOML with another top speed."""
    if omega_max_rpm is not None:
        text, n = re.subn(r"(?m)^omega_max_rpm = .*$", f"omega_max_rpm = {omega_max_rpm}", text)
        assert n == 1
    return text


def run_cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """Run ``hexftc ARGS`` as a real process (same interpreter as the tests)."""
    return subprocess.run([sys.executable, "-m", "hexftc.cli", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)
