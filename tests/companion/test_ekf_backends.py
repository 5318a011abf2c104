"""The compiled EKF backend against the filterpy reference (and against itself without numba).

The same seeded sensor frames go through both backends (``EkfConfig.backend``); every tick
their states, covariances, NIS and counters must agree:

* nominal state (position m, velocity m/s, quaternion, biases, baro offset, GPS drift) and the
  bias-corrected rates and forces: within ``ATOL_STATE`` = 1e-9 absolute;
* covariance: within ``RTOL_P`` = 1e-9 of its largest element, every element;
* the last NIS of each sensor: within 1e-9 relative;
* counters and navigation status fields: equal.

(The two differ only in rounding — summation order, a cofactor 3×3 inverse instead of LU;
measured differences are ~1e-13 m and ~1e-15 of max |P|.)
"""

from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.estimation import EkfConfig, ErrorStateEkf
from companion.estimation.compiled import CompiledEkf
from companion.estimation.ekf import FilterpyEkf

from .synth import SynthSensors

ATOL_STATE = 1e-9
RTOL_P = 1e-9
RTOL_NIS = 1e-9
NIS_NAMES = ("mag", "baro", "gps")
STATUS_FIELDS = ("initialised", "converged", "last_gps_us", "gps_ok", "last_gps_rx_us",
                 "last_gps_pos_fused_us", "gps_pos_gated_run", "gps_pos_innov_m",
                 "gps_reset_jump_m")
REPO = Path(__file__).resolve().parents[2]


def synth_frames(af, seconds: float = 40.0, seed: int = 7) -> list:
    """Manoeuvring flight with everything the filter must handle: GPS dropouts (25–30 s), a
    20 m GPS outlier (gated, 20.0 s), a GPS position and velocity offset held past
    ``gps_reset_s`` (a reset, 12–17 s),
    a NaN gyro sample and a duplicated frame (rejected IMU samples)."""
    ss = SynthSensors(af, np.random.default_rng(seed))
    deg_per_m = 180 / math.pi / 6371000.0
    out = []
    for i in range(int(250 * seconds)):
        fr = ss.frame()
        t = fr.time_us * 1e-6
        ss.gps_enabled = not 25.0 <= t < 30.0
        if fr.gps is not None and (20.0 <= t < 20.12 or 12.0 <= t < 17.0):
            fr.gps.lat_deg += 20.0 * deg_per_m
            if t < 17.0:
                fr.gps.vel_N_m_s = fr.gps.vel_N_m_s + np.array([3.0, 0.0, 0.0])
        if i == 1500:
            fr.imu[2].gyro_B_rad_s = np.array([np.nan, 0.0, 0.0])
        out.append(fr)
        if i == 1600:
            out.append(copy.deepcopy(fr))
    return out


def plant_frames(af, seconds: float = 10.0) -> list:
    """The plant's own frames (seed 1): a hover at 3 m flown by its autopilot."""
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    h = Harness(airframe=af, plant=PlantConfig(initial_altitude_m=3.0), seed=1,
                with_companion=False)
    return [copy.deepcopy(h.vehicle.tick()) for _ in range(int(seconds / h.vehicle.tick_dt_s))]


def fly(af, frames, backend: str) -> dict:
    """Every tick's state, covariance and NIS (arrays), and the final counters and status."""
    e = ErrorStateEkf(af, EkfConfig(backend=backend))
    assert e.backend == backend
    state, cov, nis = [], [], []
    for fr in frames:
        e.process(fr)
        state.append(np.concatenate([e.pos_N_m, e.vel_N_m_s, e.q_NB, e.bg, e.ba, [e.b_baro],
                                     e.gps_drift, e.omega_B_rad_s, e.accel_B_m_s2]))
        cov.append(e.P.copy())
        nis.append([e.nis_last.get(k, np.nan) for k in NIS_NAMES])
    st = e.status
    return {"state": np.array(state), "P": np.array(cov), "nis": np.array(nis),
            "counters": dict(st.counters),
            "status": {k: getattr(st, k) for k in STATUS_FIELDS}}


def assert_same_flight(a: dict, b: dict) -> None:
    np.testing.assert_allclose(a["state"], b["state"], rtol=0, atol=ATOL_STATE)
    scale = np.abs(a["P"]).max(axis=(1, 2), keepdims=True)
    assert np.all(np.abs(a["P"] - b["P"]) <= RTOL_P * scale)
    np.testing.assert_allclose(a["nis"], b["nis"], rtol=RTOL_NIS, atol=0)  # NaN where unset
    assert a["counters"] == b["counters"]
    for k, v in a["status"].items():
        assert b["status"][k] == pytest.approx(v, rel=1e-9, abs=1e-9), k


def test_default_backend_is_compiled(hexa):
    assert type(ErrorStateEkf(hexa)) is CompiledEkf
    assert type(ErrorStateEkf(hexa, EkfConfig(backend="filterpy"))) is FilterpyEkf


@pytest.fixture(scope="module")
def synth(hexa):
    frames = synth_frames(hexa)
    return fly(hexa, frames, "compiled"), fly(hexa, frames, "filterpy")


def test_backends_agree_on_synthetic_flight(synth):
    compiled, ref = synth
    assert_same_flight(ref, compiled)
    c = ref["counters"]
    # the flight reached every branch the comparison is meant to cover
    assert c["gps_gated"] > 0 and c["gps_resets"] > 0 and c["imu_rejected"] == 1 + 4
    assert c["mag_fused"] > 0 and c["baro_fused"] > 0 and ref["status"]["converged"]


def test_backends_agree_on_plant_frames(hexa):
    frames = plant_frames(hexa)
    ref = fly(hexa, frames, "filterpy")
    assert_same_flight(ref, fly(hexa, frames, "compiled"))
    assert ref["status"]["converged"] and ref["counters"]["gps_fused"] > 0


_NO_NUMBA = """
import numpy as np, sys
from hexcore import jit
assert not jit.ENABLED
from hexcore.airframe import load_airframe
from tests.companion.test_ekf_backends import fly, synth_frames
af = load_airframe("hex-seed000")
r = fly(af, synth_frames(af, seconds=4.0), "compiled")
np.savez(sys.argv[1], state=r["state"], P=r["P"], nis=r["nis"])
"""


def test_compiled_backend_without_numba_gives_the_same_numbers(hexa, tmp_path):
    """HEXFTC_NUMBA=0 (read at import, hence a subprocess) runs the kernels as plain Python."""
    out = tmp_path / "nonumba.npz"
    env = dict(os.environ, HEXFTC_NUMBA="0")
    subprocess.run([sys.executable, "-c", _NO_NUMBA, str(out)], cwd=REPO, env=env, check=True,
                   timeout=600)
    slow = np.load(out)
    fast = fly(hexa, synth_frames(hexa, seconds=4.0), "compiled")
    np.testing.assert_allclose(slow["state"], fast["state"], rtol=0, atol=1e-12)
    scale = np.abs(fast["P"]).max(axis=(1, 2), keepdims=True)
    assert np.all(np.abs(slow["P"] - fast["P"]) <= 1e-12 * scale)
    np.testing.assert_allclose(slow["nis"], fast["nis"], rtol=1e-12, atol=0)
    assert np.isfinite(fast["nis"][-1]).all()  # every sensor was fused in those 4 s


def test_companion_ekf_option_names_the_backends(capsys):
    from hexftc.cli import main

    assert main(["companion", "--no-signing", "--ekf", "bogus"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "hexftc companion: error: --ekf 'bogus' unknown (known: compiled, filterpy)"


@pytest.mark.parametrize("backend", ["compiled", "filterpy"])
def test_a_copy_flies_on_independently(hexa, backend):
    """copy/pickle build the concrete class without arguments; the compiled state arrays
    (which the public attributes are views of) are the copy's own."""
    frames = synth_frames(hexa, seconds=2.0)
    e = ErrorStateEkf(hexa, EkfConfig(backend=backend))
    for fr in frames[:400]:
        e.process(fr)
    c = copy.deepcopy(e)
    assert type(c) is type(e) and not np.shares_memory(c.P, e.P)
    for fr in frames[400:]:
        c.process(fr)
    assert c.time_us > e.time_us and not np.array_equal(c.pos_N_m, e.pos_N_m)
    for fr in frames[400:]:
        e.process(fr)
    np.testing.assert_array_equal(c.pos_N_m, e.pos_N_m)
    np.testing.assert_array_equal(c.P, e.P)
