"""The docker-compose stack, checked without a Docker engine (fast; in `make test`).

The real thing, the image built and the stack flown in containers, is test_docker.py
(`make compose-test`); what is here catches a broken file before anything is built:

- the compose file validates against Compose v2's schema (the compose specification, vendored
  by check-jsonschema, so this works offline) and, where Debian's docker-compose 1.29 is
  installed, against its own schema and its own `config` (1.29 rejects keys v2 accepts, such as
  a top-level `name:`); the CI workflow against GitHub's schema;
- every service's command is a hexftc command line its own parser accepts, and the services
  are wired through the network, not loopback;
- the Dockerfile installs the package the way the Makefile does (same pyproject, same runtime
  requirements, the same `hexftc` entry point, every package copied), on a base image that is
  a build argument; the wheelhouse check tells fitting wheels from misfits.
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

from hexftc.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "docker" / "docker-compose.yml"
DOCKERFILE = ROOT / "docker" / "Dockerfile"
WORKFLOW = ROOT / ".github" / "workflows" / "sitl.yml"
WHEELHOUSE = ROOT / "docker" / "wheelhouse.py"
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


def check_jsonschema(path: Path, builtin: str | None = None, schemafile: Path | None = None):
    exe = BIN / "check-jsonschema"
    which = ["--builtin-schema", builtin] if builtin else ["--schemafile", str(schemafile)]
    r = subprocess.run([str(exe), *which, str(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def compose_v1() -> tuple[str, Path] | None:
    """(docker-compose, its compose_spec.json) when Debian's docker-compose 1.x is installed."""
    exe = shutil.which("docker-compose")
    if exe is None:
        return None
    r = subprocess.run([exe, "version", "--short"], capture_output=True, text=True, timeout=60)
    if r.returncode != 0 or not r.stdout.strip().startswith("1."):
        return None
    # 1.x is a Python program: its schema is in its own package, next to the interpreter
    # its script names
    first = Path(exe).read_text(errors="replace").splitlines()[0]
    python = first[2:].strip().split()[0] if first.startswith("#!") else "python3"
    r = subprocess.run([python, "-c", "import compose.config, os; "
                        "print(os.path.dirname(compose.config.__file__))"],
                       capture_output=True, text=True, timeout=60)
    return exe, Path(r.stdout.strip()) / "compose_spec.json"


# ----------------------------------------------------------------------------- validity
def test_compose_file_is_valid_against_compose_v2s_schema():
    check_jsonschema(COMPOSE, builtin="vendor.compose-spec")


def test_compose_file_is_accepted_by_docker_compose_1_29():
    v1 = compose_v1()
    if v1 is None:
        pytest.skip("Debian's docker-compose 1.x is not installed (apt-get install docker-compose)")
    exe, schema = v1
    assert schema.exists(), schema
    check_jsonschema(COMPOSE, schemafile=schema)
    r = subprocess.run([exe, "-f", str(COMPOSE), "config", "--quiet"], capture_output=True,
                       text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    # a top-level `name:` is what 1.29 rejects: the project name comes from docker/.env
    assert "name" not in yaml.safe_load(COMPOSE.read_text())
    assert "COMPOSE_PROJECT_NAME=hexftc" in (COMPOSE.parent / ".env").read_text().split()


def test_ci_workflow_is_valid_and_runs_the_compose_stage():
    check_jsonschema(WORKFLOW, builtin="vendor.github-workflows")
    wf = yaml.safe_load(WORKFLOW.read_text())
    runs = " ".join(step.get("run", "") for job in wf["jobs"].values() for step in job["steps"])
    assert "bash .ci/run" in runs
    assert "make compose-test" in runs and "--docker-required" in runs
    uploads = [s for job in wf["jobs"].values() for s in job["steps"]
               if str(s.get("uses", "")).startswith("actions/upload-artifact")]
    assert uploads and uploads[0]["with"]["path"] == "runs/compose-test"
    # the verdict flag test_docker.py runs, as the README tells users to run it
    src = (ROOT / "tests" / "stack" / "test_docker.py").read_text()
    assert '"--exit-code-from", "mission"' in src and '"--abort-on-container-exit"' in src


def test_ci_runs_the_compose_stage_after_the_test_suite():
    ci = (ROOT / ".ci" / "run").read_text()
    assert ci.index("make test") < ci.index(".ci/compose-stage")
    stage = (ROOT / ".ci" / "compose-stage").read_text()
    assert "COMPOSE_TEST_ARGS=--docker-required" in stage
    assert "tests.stack.engine check" in stage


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
    assert services["mission"]["depends_on"]["plant"]["condition"] == "service_healthy"
    assert services["mission"]["depends_on"]["companion"]["condition"] == "service_healthy"
    assert "ready" in " ".join(services["plant"]["healthcheck"]["test"])
    assert services["plant"]["depends_on"]["keygen"]["condition"] == "service_healthy"
    assert "host.docker.internal:host-gateway" in services["plant"]["extra_hosts"]
    assert any(a.startswith("--gcs-host=host.docker.internal") for a in services["plant"]["command"])


def _parse(argv: list[str]):
    """Parse a hexftc command line as `hexftc` does (argparse errors are SystemExit 2)."""
    name = argv[0]
    parser = argparse.ArgumentParser(prog=f"hexftc {name}")
    importlib.import_module(COMMANDS[name][0]).configure(name, parser)
    return parser.parse_args(argv[1:])


def test_every_service_command_is_a_command_line_hexftc_accepts():
    spec = load_compose({})
    for name in ("plant", "companion", "mission"):
        args = _parse(spec["services"][name]["command"])
        assert args is not None, name
    plant = _parse(spec["services"]["plant"]["command"])
    assert plant.lockstep and plant.signing_key == "/keys/companion.key"
    assert plant.ready_file and plant.tlog.startswith("/runs/") and plant.truth_log.startswith("/runs/")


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


def test_the_base_image_is_a_build_argument_defaulting_to_the_registrys_python():
    ins = dockerfile_instructions()
    assert ins[0] == ("ARG", "BASE_IMAGE=python:3.11-slim")
    froms = [rest.split()[0] for op, rest in ins if op == "FROM"]
    assert froms and all(f == "${BASE_IMAGE}" for f in froms)
    build = load_compose({})["x-hexftc"]["build"]
    assert build["args"]["BASE_IMAGE"] == "python:3.11-slim"
    assert load_compose({"HEXFTC_BASE_IMAGE": "hexftc-base:bookworm"})["x-hexftc"]["build"][
        "args"]["BASE_IMAGE"] == "hexftc-base:bookworm"
    script = (ROOT / "docker" / "base-image.sh").read_text()
    assert "--variant=minbase --include=python3,python3-venv,python3-pip" in script


def _fake_wheels(d: Path, names: list[str]) -> None:
    d.mkdir(parents=True, exist_ok=True)
    for n in names:
        (d / n).write_bytes(b"")


def _wheelhouse(*args):
    return subprocess.run([sys.executable, str(WHEELHOUSE), *args], capture_output=True,
                          text=True, timeout=120)


def test_wheelhouse_check_tells_fitting_wheels_from_misfits(tmp_path):
    me = f"cp{sys.version_info[0]}{sys.version_info[1]}"
    other = "cp27" if me != "cp27" else "cp312"
    fits = [f"numba-0.1-{me}-{me}-manylinux_2_17_x86_64.whl", "cycler-0.1-py3-none-any.whl",
            "mavsdk-4.1.0-cp38-abi3-manylinux_2_28_x86_64.whl"]
    if not sys.platform.startswith("linux") or "x86_64" not in __import__("platform").machine():
        pytest.skip("the fake wheel names are for x86-64 Linux")
    _fake_wheels(tmp_path / "good", fits)
    r = _wheelhouse("check", str(tmp_path / "good"))
    assert r.returncode == 0, r.stderr
    assert "3 wheels fit" in r.stdout
    misfit = f"scipy-1.0-{other}-{other}-manylinux_2_17_x86_64.whl"
    _fake_wheels(tmp_path / "bad", [*fits, misfit, "not-a-wheel.whl"])
    r = _wheelhouse("check", str(tmp_path / "bad"))
    assert r.returncode == 1
    assert misfit in r.stderr and "not a wheel file name" in r.stderr and "numba" not in r.stderr
    (tmp_path / "empty").mkdir()
    assert _wheelhouse("check", str(tmp_path / "empty")).returncode == 3


def test_wheelhouse_refuses_to_build_for_another_python(tmp_path):
    r = _wheelhouse("build", "--dir", str(tmp_path), "--python", "2.7")
    assert r.returncode == 2
    assert "the image runs Python 2.7" in r.stderr
    assert not any(tmp_path.iterdir())


def test_wheelhouse_requirements_are_pyprojects(tmp_path):
    """What ``pip install .[extras]`` resolves: dependencies, then each extra asked for."""
    (tmp_path / "pyproject.toml").write_text(
        '[project]\nname = "x"\ndependencies = ["numpy>=1.26", "scipy"]\n'
        '[project.optional-dependencies]\ngcs = ["MAVProxy>=1.8"]\ndev = ["pytest"]\n')
    r = _wheelhouse("requirements", str(tmp_path / "pyproject.toml"))
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["numpy>=1.26", "scipy"]
    r = _wheelhouse("requirements", str(tmp_path / "pyproject.toml"), "--extras", "dev,gcs")
    assert r.stdout.split() == ["numpy>=1.26", "scipy", "pytest", "MAVProxy>=1.8"]
    r = _wheelhouse("requirements", str(tmp_path / "pyproject.toml"), "--extras", "docs")
    assert r.returncode != 0 and "no extra 'docs'" in r.stderr
    # and the project's own: its run-time dependencies, not the dev extras
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    r = _wheelhouse("requirements", str(ROOT / "pyproject.toml"))
    assert r.stdout.split() == pyproject["project"]["dependencies"]
    assert not set(r.stdout.split()) & set(pyproject["project"]["optional-dependencies"]["dev"])


def _dockerignored(patterns: list[str], path: str) -> bool:
    """Docker's rule: a path is left out of the context if it or a parent directory matches a
    pattern (anchored at the context root; ``*``, ``?`` and ``[...]`` within one segment,
    ``**`` any depth)."""
    def rx(pat: str) -> re.Pattern:
        out = ""
        for part in re.split(r"(\*\*/?|\*|\?|\[[^]]*\])", pat.strip("/")):
            out += {"**/": "(?:.*/)?", "**": ".*", "*": "[^/]*", "?": "[^/]"}.get(
                part, part if part.startswith("[") else re.escape(part))
        return re.compile(out + r"\Z")
    parts = path.split("/")
    prefixes = ["/".join(parts[:i]) for i in range(1, len(parts) + 1)]
    return any(rx(p).match(q) for p in patterns for q in prefixes)


def test_dockerignore_keeps_the_build_context_clean():
    patterns = [x.strip() for x in (ROOT / ".dockerignore").read_text().splitlines()
                if x.strip() and not x.startswith("#")]
    assert not any(p.startswith("!") for p in patterns)  # _dockerignored knows no exceptions
    # local state, caches and logs never reach the daemon
    for path in (".git/HEAD", ".venv/bin/python", "runs/20260101-000000/flight.tlog",
                 "hexcore/__pycache__/x.cpython-311.pyc", "tests/link/__pycache__/a.pyc",
                 "hexftc.egg-info/PKG-INFO", ".pytest_cache/v/x", "flight.tlog",
                 "sitl_plant/x.pyc"):
        assert _dockerignored(patterns, path), path
    # everything the Dockerfile copies does
    copied = [rest.split()[0] for op, rest in dockerfile_instructions()
              if op == "COPY" and not rest.startswith("--from")]
    assert "pyproject.toml" in copied and "hexcore" in copied
    for src in copied:
        files = [src] if (ROOT / src).is_file() else [
            str(f.relative_to(ROOT)) for f in (ROOT / src).rglob("*")
            if f.is_file() and "__pycache__" not in f.parts]
        for f in files:
            if (ROOT / src).name == "wheelhouse" and f.endswith(".whl"):
                continue
            assert not _dockerignored(patterns, f), f
