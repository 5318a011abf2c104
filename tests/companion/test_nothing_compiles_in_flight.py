"""Nothing is compiled in flight: a numba kernel first called after a failure compiles in
the tick that needs it (hundreds of milliseconds in a fresh checkout), and in real time the
plant's watchdog takes the motors back meanwhile. Stress flight 1 of a fresh clone lost its
override 1.7 s after the failure that way: the restoration probe's first command went
through the wire contract's compiled rpm → command mapping, which the companion process had
never called before.

The plant and the companion share a process in the harness, so the plant's own calls would
hide such a kernel: the frames of a failure flight are recorded here and replayed into a
CompanionLoop in a fresh interpreter that imports only the companion."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
import textwrap

import pytest

from hexcore import jit

pytestmark = pytest.mark.slow

REPLAY = textwrap.dedent('''
    import json, pickle, sys
    from numba.core.registry import CPUDispatcher
    from companion.loop import CompanionConfig, CompanionLoop
    from hexcore.airframe import load_airframe

    def compiled():
        out = {}
        for name, mod in list(sys.modules.items()):
            if name.split(".")[0] not in ("companion", "hexcore"):
                continue
            for k, v in list(vars(mod).items()):
                if isinstance(v, CPUDispatcher):
                    out[name + "." + k] = sorted(map(str, v.signatures))
        return out

    frames, n_before = pickle.load(open(sys.argv[1], "rb"))
    loop = CompanionLoop(load_airframe("hex-seed000"), CompanionConfig())
    for f in frames[:n_before]:
        loop.step(f)
    before = compiled()
    for f in frames[n_before:]:
        loop.step(f)
    after = compiled()
    new = {k: v for k, v in after.items() if set(v) - set(before.get(k, []))}
    print(json.dumps({"new": new, "failed": list(loop.failed),
                      "probes": loop.detector.state.counters.get("probes", 0),
                      "overriding": loop.overriding}))
''')


@pytest.mark.skipif(not jit.ENABLED, reason="numba disabled (HEXFTC_NUMBA=0): nothing compiles")
def test_a_failure_its_isolation_and_its_probes_compile_nothing(tmp_path):
    from hexftc.harness import Harness
    from sitl_plant.config import PlantConfig

    h = Harness(plant=PlantConfig(initial_altitude_m=3.0), seed=7)
    frames = []
    for _ in range(int(20 / 0.004)):
        frames.append(h.tick())
        if h.loop.converged:
            break
    for _ in range(250):  # 1 s of monitoring: what a healthy flight compiles
        frames.append(h.tick())
    n_before = len(frames)
    assert h.vehicle.inject_motor_failure(2, "off").ok
    for _ in range(1000):  # isolation, reconfiguration, control, two restoration probes
        frames.append(h.tick())
    assert h.loop.failed == (2,)
    path = tmp_path / "frames.pkl"
    path.write_bytes(pickle.dumps((frames, n_before)))
    r = subprocess.run([sys.executable, "-c", REPLAY, str(path)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["failed"] == [2] and out["overriding"] and out["probes"] >= 2
    assert out["new"] == {}, out["new"]
