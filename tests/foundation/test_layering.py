"""The import graph runs one way, and ``hexcore`` is pure (issue 16; docs/ARCHITECTURE.md,
"Packages and who owns what").

::

    hexftc  ──►  sitl_plant, companion, mission  ──►  hexcore

- ``hexcore`` imports no other first-party package and no matplotlib, writes no files and has
  no command line (no ``__main__``, no ``sys.argv``);
- ``sitl_plant``, ``companion`` and ``mission`` import only ``hexcore`` of the first-party
  packages: the plant and the companion meet only on the wire (so neither imports the other),
  the missions only speak MAVSDK, and nothing below ``hexftc`` imports ``hexftc``;
- ``hexftc`` (the console script, the harness, campaigns, reports) may import everything.

Read from the source with :mod:`ast` (every ``import``, also inside functions, and every
``importlib.import_module("...")`` with a literal name), so a lazy import cannot hide an arrow.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FIRST_PARTY = ("hexcore", "sitl_plant", "companion", "mission", "hexftc")

# package -> the first-party packages it may import (besides itself)
ALLOWED = {
    "hexcore": set(),
    "sitl_plant": {"hexcore"},
    "companion": {"hexcore"},
    "mission": {"hexcore"},
    "hexftc": {"hexcore", "sitl_plant", "companion", "mission"},
}
# third-party packages a package may not import
FORBIDDEN_THIRD_PARTY = {"hexcore": {"matplotlib"}}

# calls that write to the file system, by the name called (``x.NAME(...)`` or ``NAME(...)``)
WRITING_METHODS = {"write_text", "write_bytes", "savefig", "savez", "savez_compressed",
                   "savetxt", "tofile", "to_csv", "dump", "write", "writelines", "mkdir",
                   "makedirs", "touch", "unlink", "symlink_to", "hardlink_to"}
# ``os.NAME(...)`` that change the file system (``os.replace`` etc.; str.replace is fine)
WRITING_OS = {"remove", "unlink", "rename", "renames", "replace", "rmdir", "removedirs",
              "mkdir", "makedirs", "truncate", "open", "write", "symlink", "link", "chmod"}
# the file-system writes hexcore makes, and why: make_output_dir is the shared check of
# an output option (create the directory at start, as its writer would, so a bad --out fails
# in one line before minutes of work); hexcore.errors is the documented home of those checks.
# hexcore.realtime writes /proc/self/autogroup: no output, a scheduler setting the kernel
# takes only through that file (as setpriority takes the nice value), next to setpriority
ALLOWED_WRITES = {("hexcore/errors.py", "mkdir"), ("hexcore/realtime.py", "open for writing"),
                  ("hexcore/realtime.py", "write")}


def _modules(pkg: str) -> list[Path]:
    files = sorted((ROOT / pkg).rglob("*.py"))
    assert files, f"no sources under {pkg}/"
    return files


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _tree(path: Path) -> ast.AST:
    return ast.parse(path.read_text(), _rel(path))


def _imports(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in ``tree``."""
    out = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            out += [(n.lineno, a.name) for a in n.names]
        elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
            out.append((n.lineno, n.module))
        elif (isinstance(n, ast.Call) and n.args and isinstance(n.args[0], ast.Constant)
              and isinstance(n.args[0].value, str)
              and (_name(n.func) in ("import_module", "__import__"))):
            out.append((n.lineno, n.args[0].value))
    return out


def _name(func: ast.expr) -> str | None:
    if isinstance(func, ast.Attribute):
        return func.attr
    if isinstance(func, ast.Name):
        return func.id
    return None


def _receiver(func: ast.expr) -> str | None:
    if isinstance(func, ast.Attribute) and isinstance(func.value, ast.Name):
        return func.value.id
    return None


def _writes_mode(call: ast.Call, pos: int) -> bool:
    """Whether an ``open`` call's mode (positional ``pos`` or ``mode=``) may write: a literal
    with w, a, x or +, or a mode that is not a literal (it cannot be shown to read only)."""
    mode = next((k.value for k in call.keywords if k.arg == "mode"), None)
    if mode is None and len(call.args) > pos:
        mode = call.args[pos]
    if mode is None:
        return False  # the default mode "r"
    if isinstance(mode, ast.Constant) and isinstance(mode.value, str):
        return any(c in mode.value for c in "wax+")
    return True


def _writes(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, what) of every call in ``tree`` that writes to the file system."""
    out = []
    for n in ast.walk(tree):
        if not isinstance(n, ast.Call):
            continue
        name, recv = _name(n.func), _receiver(n.func)
        if recv == "os":
            if name in WRITING_OS:
                out.append((n.lineno, f"os.{name}"))
            continue
        if recv == "shutil":
            out.append((n.lineno, f"shutil.{name}"))
        elif recv in ("np", "numpy") and name == "save":
            out.append((n.lineno, f"{recv}.save"))
        elif name == "open" and _writes_mode(n, 1 if isinstance(n.func, ast.Name) else 0):
            out.append((n.lineno, "open for writing"))
        elif name in WRITING_METHODS:
            out.append((n.lineno, name))
    return out


def _top(module: str) -> str:
    return module.split(".")[0]


@pytest.mark.parametrize("pkg", FIRST_PARTY)
def test_imports_run_one_way(pkg):
    bad = []
    for f in _modules(pkg):
        for line, mod in _imports(_tree(f)):
            top = _top(mod)
            if top in FIRST_PARTY and top != pkg and top not in ALLOWED[pkg]:
                bad.append(f"{_rel(f)}:{line} imports {mod}")
            if top in FORBIDDEN_THIRD_PARTY.get(pkg, ()):
                bad.append(f"{_rel(f)}:{line} imports {mod}")
    may = ", ".join(sorted(ALLOWED[pkg])) or "nothing"
    assert not bad, (f"of the first-party packages {pkg} may import {may}; not "
                     f"{', '.join(sorted(FORBIDDEN_THIRD_PARTY.get(pkg, ()))) or '-'}:\n"
                     + "\n".join(bad))


def test_hexcore_writes_no_files():
    bad = [f"{_rel(f)}:{line} {what}" for f in _modules("hexcore")
           for line, what in _writes(_tree(f))
           if (_rel(f), what) not in ALLOWED_WRITES]
    assert not bad, "hexcore is pure: file output belongs in hexftc (or the plant, the "\
                    "companion, the missions):\n" + "\n".join(bad)


def test_the_allowed_writes_are_still_there():
    """An exception nobody needs any more is removed, not kept as a hole."""
    found = {(_rel(f), what) for f in _modules("hexcore") for _, what in _writes(_tree(f))}
    assert ALLOWED_WRITES <= found, ALLOWED_WRITES - found


def test_hexcore_has_no_command_line():
    bad = [_rel(f) for f in _modules("hexcore") if f.name == "__main__.py"]
    for f in _modules("hexcore"):
        for n in ast.walk(_tree(f)):
            if (isinstance(n, ast.Compare) and isinstance(n.left, ast.Name)
                    and n.left.id == "__name__"):
                bad.append(f"{_rel(f)}:{n.lineno} if __name__ == ...")
            if (isinstance(n, ast.Attribute) and n.attr == "argv"
                    and isinstance(n.value, ast.Name) and n.value.id == "sys"):
                bad.append(f"{_rel(f)}:{n.lineno} sys.argv")
    assert not bad, "hexcore has no CLI (commands live in hexftc and the packages above "\
                    "hexcore):\n" + "\n".join(bad)


# the checks themselves: each finds what it is for (a planted line, not the repository)
@pytest.mark.parametrize("src, found", [
    ("import hexftc.cli", ["hexftc.cli"]),
    ("from sitl_plant.vehicle import Vehicle", ["sitl_plant.vehicle"]),
    ("def f():\n    import matplotlib.pyplot as plt", ["matplotlib.pyplot"]),
    ("import importlib\nimportlib.import_module('hexftc.seed000')", ["importlib", "hexftc.seed000"]),
    ("from . import x", []),
])
def test_imports_are_found(src, found):
    assert [m for _, m in _imports(ast.parse(src))] == found


@pytest.mark.parametrize("src, found", [
    ("open(p, 'w')", ["open for writing"]),
    ("open(p, mode='a')", ["open for writing"]),
    ("open(p, m)", ["open for writing"]),
    ("open(p)", []),
    ("open(p, 'rb')", []),
    ("Path(p).open('w')", ["open for writing"]),
    ("Path(p).open()", []),
    ("p.write_text(s)", ["write_text"]),
    ("fig.savefig(p)", ["savefig"]),
    ("np.save(p, a)", ["np.save"]),
    ("np.savez(p, a=a)", ["savez"]),
    ("json.dump(d, f)", ["dump"]),
    ("os.replace(a, b)", ["os.replace"]),
    ("s.replace('a', 'b')", []),
    ("os.access(p, os.W_OK)", []),
    ("shutil.copy(a, b)", ["shutil.copy"]),
])
def test_writes_are_found(src, found):
    assert [w for _, w in _writes(ast.parse(src))] == found
