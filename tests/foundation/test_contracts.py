"""One home per wire contract (issue 16): each is defined once under hexcore/wire/ and imported.

The plant (sitl_plant/), the companion (companion/) and the missions (mission/) share these
contracts; a second definition elsewhere drifts from the first without any test noticing.
This test imports every contract from its home, checks that the modules which re-export a
name hand on the home's object, and scans the source tree (the AST of every ``*.py`` of the
packages, tests excluded: an oracle may restate a contract on purpose) for re-definitions:

* the MAVLink 2 signing epoch (1420070400), a second key parser (``bytes.fromhex``), a second
  ``EPOCH_2015_UNIX_S`` / ``NEW_STREAM_WINDOW`` / ``TS_PER_S``;
* ``MOTOR_STOP =`` and the command <-> rpm map's span ``omega_max_rpm - omega_min_rpm``
  (directly or through names bound to the two speeds);
* the ``FTC_*`` names as string literals, their code tables as dict literals, and alias
  tables (``X = STATE_NAMES``);
* truth.csv column names built by f-strings (``f"omega{i}_rpm"``, ``f"cmd{i}"``,
  ``f"torque{i}_Nm"``) and the truth log's file names;
* STATUSTEXT severities written as numbers (``SEV_* = 4``) instead of pymavlink's.

:data:`ALLOWED` lists the copies that remain in files owned elsewhere; each entry must still
match (a stale allowance fails), so it is removed when its copy is.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import hexcore.wire.engagement as engagement
import hexcore.wire.ftc_status as fs
import hexcore.wire.motor_command as mc
import hexcore.wire.signing as ws
import hexcore.wire.truth_schema as ts

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("hexcore", "sitl_plant", "companion", "mission", "hexftc", "benchmarks")
WIRE = Path("hexcore/wire")

#: (path, check) pairs of copies still to be removed, each with why it is still there.
ALLOWED: dict = {}

_SPEED_ATTRS = {"omega_min_rpm": "min", "omega_max_rpm": "max"}
_FTC_NAMES = {getattr(fs, n) for n in fs.__all__ if n.startswith("NAME_")} | {fs.PREFIX}
_FTC_TABLES = {n: getattr(fs, n) for n in fs.__all__ if n.endswith(("_CODES", "_NAMES"))}
_TRUTH_FSTRINGS = {ts.omega_column("{}"), ts.cmd_column("{}"), ts.torque_column("{}")}
_HOMES = {  # where each check's contract lives (a definition there is the definition)
    "signing-epoch": WIRE / "signing.py", "key-parser": WIRE / "signing.py",
    "signing-constant": WIRE / "signing.py", "motor-stop": WIRE / "motor_command.py",
    "command-span": WIRE / "motor_command.py", "ftc-name": WIRE / "ftc_status.py",
    "ftc-table": WIRE / "ftc_status.py", "ftc-alias": WIRE / "ftc_status.py",
    "truth-column": WIRE / "truth_schema.py", "truth-file-name": WIRE / "truth_schema.py",
}


# ------------------------------------------------------------------------------- the checker
def _target_names(t) -> list[str]:
    if isinstance(t, ast.Name):
        return [t.id]
    if isinstance(t, ast.Attribute):
        return [ast.unparse(t)]
    if isinstance(t, (ast.Tuple, ast.List)):
        return [n for e in t.elts for n in _target_names(e)]
    return []


def _speed_of(v) -> str | None:
    """'min'/'max' when ``v`` is ``<...>.omega_min_rpm`` / ``omega_max_rpm`` (or float() of it)."""
    if isinstance(v, ast.Call) and isinstance(v.func, ast.Name) and v.func.id == "float" \
            and len(v.args) == 1:
        v = v.args[0]
    if isinstance(v, ast.Attribute):
        return _SPEED_ATTRS.get(v.attr)
    return None


def _table_pairs(d: ast.Dict) -> set:
    pairs = set()
    for k, v in zip(d.keys, d.values, strict=True):
        if isinstance(k, ast.Constant) and isinstance(v, ast.Constant):
            pairs.add((k.value, v.value))
    return pairs


def find_copies(source: str, path: str) -> list[tuple[str, int, str]]:
    """(check, line, what) for each re-definition of a wire contract in one file's source."""
    tree = ast.parse(source)
    out: list[tuple[str, int, str]] = []
    speeds: dict[str, str] = {}  # names bound to the airframe's idle / top speed
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign):
            targets = [n for t in node.targets for n in _target_names(t)]
            values = (node.value.elts if isinstance(node.value, ast.Tuple)
                      and len(node.value.elts) == len(targets) else [node.value] * len(targets))
            for name, v in zip(targets, values, strict=True):
                s = _speed_of(v)
                if s is not None:
                    speeds[name] = s
    for node in ast.walk(tree):
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, int) and not isinstance(v, bool) and v == ws.EPOCH_2015_UNIX_S:
                out.append(("signing-epoch", line, str(v)))
            elif isinstance(v, str) and v in _FTC_NAMES:
                out.append(("ftc-name", line, v))
            elif isinstance(v, str) and v in (ts.TRUTH_FILE, ts.EVENTS_FILE):
                out.append(("truth-file-name", line, v))
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names = [n for t in targets for n in _target_names(t)]
            for n in names:
                base = n.rsplit(".", 1)[-1]
                if base == "MOTOR_STOP":
                    out.append(("motor-stop", line, n))
                elif base in ("EPOCH_2015_UNIX_S", "NEW_STREAM_WINDOW", "TS_PER_S"):
                    out.append(("signing-constant", line, n))
            v = node.value
            if isinstance(v, (ast.Name, ast.Attribute)) and \
                    ast.unparse(v).rsplit(".", 1)[-1] in _FTC_TABLES:
                out.append(("ftc-alias", line, f"{', '.join(names)} = {ast.unparse(v)}"))
            if any(n.rsplit(".", 1)[-1].startswith("SEV_") for n in names):
                consts = v.elts if isinstance(v, ast.Tuple) else [v]
                if any(isinstance(c, ast.Constant) and isinstance(c.value, int) for c in consts):
                    out.append(("severity-number", line, ", ".join(names)))
        elif isinstance(node, ast.Dict):
            pairs = _table_pairs(node)
            for tname, table in _FTC_TABLES.items():
                if len(pairs & set(table.items())) >= 3:
                    out.append(("ftc-table", line, tname))
        elif isinstance(node, ast.JoinedStr):
            pattern = "".join(p.value if isinstance(p, ast.Constant) else "{}"
                              for p in node.values)
            if pattern in _TRUTH_FSTRINGS:
                out.append(("truth-column", line, pattern))
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Sub):
            hi = _speed_of(node.left) or speeds.get(ast.unparse(node.left))
            lo = _speed_of(node.right) or speeds.get(ast.unparse(node.right))
            if hi == "max" and lo == "min":
                out.append(("command-span", line, ast.unparse(node)))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr == "fromhex":
            out.append(("key-parser", line, ast.unparse(node)))
    return [c for c in out if _HOMES.get(c[0]) != Path(path)]


def _source_files() -> list[Path]:
    files = []
    for pkg in PACKAGES:
        files += [p for p in (ROOT / pkg).rglob("*.py") if "__pycache__" not in p.parts]
    return sorted(files)


def _all_copies() -> dict[tuple[str, str], list[tuple[int, str]]]:
    found: dict[tuple[str, str], list[tuple[int, str]]] = {}
    for p in _source_files():
        rel = p.relative_to(ROOT).as_posix()
        for check, line, what in find_copies(p.read_text(encoding="utf-8"), rel):
            found.setdefault((rel, check), []).append((line, what))
    return found


# ------------------------------------------------------------------------------- the tests
def test_the_scan_covers_the_three_ends_and_the_homes():
    rel = {p.relative_to(ROOT).as_posix() for p in _source_files()}
    for must in ("sitl_plant/vehicle.py", "sitl_plant/link/truthlog.py", "companion/link.py",
                 "companion/loop.py", "mission/common.py", "mission/logs.py",
                 "hexcore/wire/signing.py", "hexcore/wire/motor_command.py"):
        assert must in rel
    assert len(rel) > 80


def test_no_wire_contract_is_defined_twice():
    found = _all_copies()
    bad = {k: v for k, v in found.items() if k not in ALLOWED}
    assert not bad, "wire contracts defined outside hexcore/wire:\n" + "\n".join(
        f"  {path}:{line}: {check}: {what}" for (path, check), hits in sorted(bad.items())
        for line, what in hits)


def test_every_allowance_is_still_needed():
    found = _all_copies()
    stale = [k for k in ALLOWED if k not in found]
    assert not stale, f"copies gone, remove their ALLOWED entries: {stale}"


@pytest.mark.parametrize("check, snippet", [
    ("signing-epoch", "T = (now - 1420070400) * 100_000\n"),
    ("signing-constant", "EPOCH_2015_UNIX_S = 1\n"),
    ("key-parser", "key = bytes.fromhex(text.strip().removeprefix('0x'))\n"),
    ("motor-stop", "MOTOR_STOP = -1.0\n"),
    ("command-span", "span = af.motor.omega_max_rpm - af.motor.omega_min_rpm\n"),
    ("command-span", "lo, hi = m.omega_min_rpm, m.omega_max_rpm\nc = (w - lo) / (hi - lo)\n"),
    ("command-span", "class V:\n    def __init__(self, af):\n"
                     "        self._w_min = float(af.motor.omega_min_rpm)\n"
                     "        self._w_max = float(af.motor.omega_max_rpm)\n"
                     "    def f(self, c):\n"
                     "        return self._w_min + c * (self._w_max - self._w_min)\n"),
    ("ftc-name", "if name == 'FTC_FAILED':\n    pass\n"),
    ("ftc-table", "STATES = {'converging': 0, 'monitoring': 1, 'overriding': 2}\n"),
    ("ftc-table", "NAMES = {0: 'converging', 1: 'monitoring', 2: 'overriding'}\n"),
    ("ftc-alias", "FTC_STATES = STATE_NAMES\n"),
    ("truth-column", "cols = [f'omega{i + 1}_rpm' for i in range(n)]\n"),
    ("truth-column", "cols = [f'torque{i}_Nm' for i in range(n)]\n"),
    ("truth-file-name", "p = d / 'truth.csv'\n"),
    ("severity-number", "SEV_CRITICAL, SEV_WARNING = 2, 4\n"),
])
def test_the_checker_finds_each_kind_of_copy(check, snippet):
    assert check in {c for c, _, _ in find_copies(snippet, "somewhere/else.py")}


def test_the_checker_leaves_uses_and_the_homes_alone():
    uses = ("from hexcore.wire.motor_command import MOTOR_STOP, command_to_rpm\n"
            "lo, hi = af.motor.omega_min_rpm, af.motor.omega_max_rpm\n"
            "w = command_to_rpm(c, lo, hi)\nheadroom = af.motor.omega_max_rpm - w.max()\n"
            "name = fs.NAME_FAILED\ncol = ts.omega_column(1)\nd = {'ok': 0}\n"
            "SEV_WARNING = mavlink.MAV_SEVERITY_WARNING\n'''FTC_FAILED in a docstring'''\n")
    assert find_copies(uses, "somewhere/else.py") == []
    home = (WIRE / "motor_command.py").as_posix()
    assert find_copies("MOTOR_STOP = -1.0\n", home) == []


def test_each_contract_is_imported_from_its_home():
    import companion.fdi.detector as detector
    import companion.mavwire as mavwire
    import hexcore.messages as messages
    import sitl_plant.link.signing as plant_signing
    from hexcore.airframe import load_airframe

    assert messages.MOTOR_STOP is mc.MOTOR_STOP == -1.0
    for name in ("load_key", "signing_time_now", "EPOCH_2015_UNIX_S"):
        assert getattr(mavwire, name) is getattr(ws, name) is getattr(plant_signing, name)
    assert plant_signing.parse_key is ws.parse_key
    assert ws.EPOCH_2015_UNIX_S == 1420070400  # 2015-01-01T00:00:00Z, the MAVLink spec's
    af = load_airframe()
    c = [0.0, 0.5, 1.0, mc.MOTOR_STOP, 0.25, 0.75]
    assert detector.commands_to_rpm(af, c).tolist() == mc.command_to_rpm(
        c, af.motor.omega_min_rpm, af.motor.omega_max_rpm).tolist()
    assert set(fs.STATE_NAMES) == set(fs.STATE_CODES.values())
    assert engagement.decode_since_us(engagement.encode_since(True, 1_234_000)) == 1_234_000
    cols = ts.columns(6)
    assert len(cols) == len(set(cols)) and cols[0] == ts.TIME
    assert all(ts.unit(c) for c in cols)
