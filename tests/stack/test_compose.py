"""The docker-compose stack, tested without a Docker engine.

- the compose file and the CI workflow validate against the compose specification's and
  GitHub's schemas (vendored by check-jsonschema, so this works offline);
- every compose service's command runs, with its environment and the file's interpolation,
  as a local process on loopback (service host names → 127.0.0.1, volumes → temp dirs), in
  the order and with the health checks the file declares, and the mission's exit code is 0;
- the Dockerfile installs the package the way the Makefile does (same pyproject, same
  runtime extras, the same `hexftc` entry point, every package copied).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
import yaml

from hexftc.cli import COMMANDS
from tests.conftest import free_udp_port

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "docker" / "docker-compose.yml"
DOCKERFILE = ROOT / "docker" / "Dockerfile"
WORKFLOW = ROOT / ".github" / "workflows" / "sitl.yml"
BIN = Path(sys.executable).parent

_VAR = re.compile(r"\$\$|\$\{([A-Za-z_][A-Za-z0-9_]*)(?::?-([^}]*))?\}|\$([A-Za-z_][A-Za-z0-9_]*)")


def interpolate(value, env):
    """Compose-style ${VAR}, ${VAR:-default}, ${VAR-default} and $$ on every string."""
    if isinstance(value, str):
        def sub(m):
            if m.group(0) == "$$":
                return "$"
            name = m.group(1) or m.group(3)
            default = m.group(2)
            v = env.get(name)
            if v in (None, "") and default is not None:
                return default
            return v or ""
        return _VAR.sub(sub, value)
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    return value


def load_compose(env) -> dict:
    return interpolate(yaml.safe_load(COMPOSE.read_text()), env)


def dockerfile_instructions() -> list[tuple[str, str]]:
    text = DOCKERFILE.read_text().replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        op, _, rest = line.partition(" ")
        out.append((op.upper(), rest.strip()))
    return out


def image_entrypoint() -> list[str]:
    eps = [json.loads(rest) for op, rest in dockerfile_instructions() if op == "ENTRYPOINT"]
    assert eps, "the Dockerfile has no ENTRYPOINT"
    return eps[-1]


def check_jsonschema(schema: str, path: Path):
    exe = BIN / "check-jsonschema"
    r = subprocess.run([str(exe), "--builtin-schema", schema, str(path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


# ----------------------------------------------------------------------------- validity
def test_compose_file_is_valid_against_the_compose_specification():
    check_jsonschema("vendor.compose-spec", COMPOSE)


def test_ci_workflow_is_valid_and_runs_the_compose_verdict():
    check_jsonschema("vendor.github-workflows", WORKFLOW)
    wf = yaml.safe_load(WORKFLOW.read_text())
    runs = " ".join(step.get("run", "") for job in wf["jobs"].values() for step in job["steps"])
    assert "--exit-code-from mission" in runs and "--abort-on-container-exit" in runs
    assert "bash .ci/run" in runs
    uploads = [s for job in wf["jobs"].values() for s in job["steps"]
               if str(s.get("uses", "")).startswith("actions/upload-artifact")]
    assert uploads and uploads[0]["with"]["path"] == "runs/compose"


def test_compose_services_are_wired_without_loopback_assumptions():
    spec = load_compose({})
    services = spec["services"]
    assert {"plant", "companion", "mission"} <= set(services)
    for name in ("plant", "companion", "mission"):
        svc = services[name]
        args = " ".join(svc["command"])
        assert "127.0.0.1" not in args and "localhost" not in args, name
        assert svc["command"][0] in COMMANDS, f"{name}: unknown hexftc subcommand"
        assert "sitl" in svc["networks"]
    assert "--api-host=mission" in services["plant"]["command"]
    assert any(a.startswith("--connect=udpout:plant:") for a in services["companion"]["command"])
    # one fresh key per run, shared through a volume only the plant and the companion mount
    for name in ("plant", "companion"):
        assert "keys:/keys:ro" in services[name]["volumes"]
    assert not any("keys" in v for v in services["mission"].get("volumes", []))
    assert services["plant"]["depends_on"]["keygen"]["condition"] == "service_completed_successfully"
    assert services["mission"]["depends_on"]["plant"]["condition"] == "service_healthy"
    assert services["mission"]["depends_on"]["companion"]["condition"] == "service_healthy"
    assert "ready" in " ".join(services["plant"]["healthcheck"]["test"])


# ----------------------------------------------------------------------------- Dockerfile
def _pip_installs(text: str) -> list[str]:
    """The requirement specs of every `pip install` in a shell text (options dropped)."""
    specs = []
    lines = [ln for ln in text.splitlines() if "pip" in ln and "install" in ln]
    for cmd in re.split(r"&&|;|\n", "\n".join(lines)):
        words = shlex.split(cmd)
        if "pip" in words and "install" in words:
            rest = words[words.index("install") + 1:]
            specs += [w for w in rest if not w.startswith("-") and w not in ("pip",)]
    return specs


def _extras(spec: str) -> set[str]:
    m = re.search(r"\[([^\]]*)\]", spec)
    return {e.strip() for e in m.group(1).split(",")} if m else set()


def test_dockerfile_installs_the_package_as_the_makefile_does():
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    runs = " && ".join(rest for op, rest in dockerfile_instructions() if op == "RUN")
    docker_specs = [s for s in _pip_installs(runs) if s.startswith(".")]
    make_specs = [s for s in _pip_installs((ROOT / "Makefile").read_text()) if s.startswith(".")]
    assert len(docker_specs) == 1 and len(make_specs) == 1, (docker_specs, make_specs)
    # same project, same runtime extras: the Makefile adds only the test tools of [dev]
    assert _extras(docker_specs[0]) == _extras(make_specs[0]) - {"dev"}
    dev = {re.split(r"[<>=\[ ]", r)[0].lower() for r in pyproject["project"]["optional-dependencies"]["dev"]}
    modules = {"pytest": "pytest", "pytest-timeout": "pytest_timeout", "ruff": "ruff",
               "pyyaml": "yaml", "check-jsonschema": "check_jsonschema"}
    assert dev <= set(modules), f"[dev] grew a requirement the image would miss: {dev - set(modules)}"
    for pkg in ("hexcore", "hexftc", "sitl_plant", "companion", "mission"):
        for src in (ROOT / pkg).rglob("*.py"):
            text = src.read_text()
            for mod in modules.values():
                assert not re.search(rf"^\s*(import|from) {mod}\b", text, re.M), (src, mod)
    # every package the build includes is copied into the image, with the build inputs
    copies = [src for op, rest in dockerfile_instructions() if op == "COPY"
              for src in rest.split()[:-1] if not src.startswith("--")]
    includes = [p.rstrip("*") for p in pyproject["tool"]["setuptools"]["packages"]["find"]["include"]]
    for pkg in includes + ["pyproject.toml", "README.md"]:
        assert pkg in copies, f"the Dockerfile does not COPY {pkg}"
    # the entry point is the project's one console script
    assert image_entrypoint() == list(pyproject["project"]["scripts"])
    # the build-time warm-up is a real hexftc command line: run it here
    warm = [rest for op, rest in dockerfile_instructions() if op == "RUN" and rest.startswith("hexftc ")]
    assert warm
    argv = shlex.split(warm[0].split(">")[0])
    r = subprocess.run([str(BIN / "hexftc"), *argv[1:]], capture_output=True, text=True,
                       timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["crashed"] is False


def test_dockerignore_keeps_the_build_context_clean():
    ignored = (ROOT / ".dockerignore").read_text().split()
    for p in (".git", ".venv", "runs"):
        assert p in ignored


# ----------------------------------------------------------------------------- run locally
class LocalService:
    """One compose service as a local process: hosts → loopback, volumes → temp dirs."""

    def __init__(self, name, svc, hosts, volumes, tmp: Path, env):
        self.name = name
        self.svc = svc
        self.tmp = tmp / f"svc-{name}"
        self.tmp.mkdir(parents=True, exist_ok=True)
        self.mounts = {"/tmp": str(self.tmp)}
        for v in svc.get("volumes", []):
            parts = v.split(":")
            src, dst = parts[0], parts[1]
            self.mounts[dst] = volumes.setdefault(src, str(tmp / f"vol-{len(volumes)}"))
            Path(self.mounts[dst]).mkdir(parents=True, exist_ok=True)
        self.hosts = hosts
        self.env = dict(env)
        self.env.update({k: str(v) for k, v in (svc.get("environment") or {}).items()})
        self.proc = None
        self.log = tmp / f"{name}.log"

    def local(self, arg: str) -> str:
        # a service or extra host name in a host position (after "=", ":", "@" or "//", before
        # ":" or the end), never a bare word (the "plant" subcommand) nor a path (/runs/mission)
        for h in self.hosts:
            arg = re.sub(rf"(?:(?<=[=:@])|(?<=//)){re.escape(h)}(?=:|$)", "127.0.0.1", arg)
        # one pass over every mount point, so a substituted path is never rewritten again
        dsts = sorted(self.mounts, key=len, reverse=True)
        pattern = "|".join(re.escape(d) for d in dsts)
        return re.sub(rf"(?<![\w.])({pattern})(?=/|$|')", lambda m: self.mounts[m.group(1)], arg)

    def argv(self) -> list[str]:
        entry = self.svc.get("entrypoint") or image_entrypoint()
        entry = [entry] if isinstance(entry, str) else list(entry)
        cmd = self.svc.get("command") or []
        cmd = shlex.split(cmd) if isinstance(cmd, str) else list(cmd)
        exe = {"hexftc": str(BIN / "hexftc"), "python": sys.executable}
        # the local executable is not a container path: only the file's arguments are mapped
        return [exe.get(entry[0], entry[0])] + [self.local(a) for a in entry[1:] + cmd]

    def start(self):
        self.proc = subprocess.Popen(self.argv(), env=self.env, cwd=self.tmp,
                                     stdout=self.log.open("w"), stderr=subprocess.STDOUT)

    def healthy(self) -> bool:
        test = self.svc["healthcheck"]["test"]
        assert test[0] == "CMD"
        return subprocess.run([self.local(a) for a in test[1:]]).returncode == 0

    def stop(self):
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.mark.e2e
def test_compose_services_fly_the_scenario_as_local_processes(tmp_path):
    env = dict(os.environ)
    env.update({
        "HEXFTC_API_PORT": str(free_udp_port()),
        "HEXFTC_COMPANION_PORT": str(free_udp_port()),
        "HEXFTC_GCS_PORT": str(free_udp_port()),
        "HEXFTC_SPEED": "4",
    })
    spec = load_compose(env)
    services = spec["services"]
    hosts = list(services) + [h.split(":")[0] for s in services.values()
                              for h in s.get("extra_hosts", [])]
    volumes: dict[str, str] = {}
    local = {n: LocalService(n, s, hosts, volumes, tmp_path, env) for n, s in services.items()}

    order, done = [], set()

    def visit(n):
        if n in done:
            return
        for dep in (services[n].get("depends_on") or {}):
            visit(dep)
        done.add(n)
        order.append(n)

    for n in services:
        visit(n)
    assert order.index("keygen") < order.index("plant") < order.index("companion") < order.index("mission")

    def logs():
        return "\n".join(f"--- {n}\n{s.log.read_text()[-3000:]}" for n, s in local.items()
                         if s.log.exists())

    try:
        for n in order:
            for dep, cond in (services[n].get("depends_on") or {}).items():
                d = local[dep]
                c = cond["condition"]
                deadline = time.monotonic() + 120
                if c == "service_completed_successfully":
                    assert d.proc.wait(60) == 0, logs()
                elif c == "service_healthy":
                    while not d.healthy():
                        assert d.proc.poll() is None, f"{dep} exited\n{logs()}"
                        assert time.monotonic() < deadline, f"{dep} never healthy\n{logs()}"
                        time.sleep(0.5)
            local[n].start()
        key = Path(volumes["keys"]) / "companion.key"
        assert re.fullmatch(r"[0-9a-f]{64}\n", key.read_text())
        assert oct(key.stat().st_mode & 0o777) == "0o600"
        rc = local["mission"].proc.wait(300)
        assert rc == 0, logs()
        assert "plant" in local and local["plant"].proc.poll() is None, logs()
    finally:
        for n in reversed(order):
            local[n].stop()
    runs = Path(volumes[f"{env.get('HEXFTC_RUNS') or '../runs'}/compose"])
    assert (runs / "plant.tlog").stat().st_size > 10000
    assert (runs / "truth" / "truth.csv").exists()
    mission = json.loads((runs / "mission" / "mission.json").read_text())
    assert mission, "the mission wrote no report"
    # no key material in any log
    secret = key.read_text().strip()
    for s in local.values():
        assert secret not in s.log.read_text()
