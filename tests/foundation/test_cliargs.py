"""``--airframe`` is declared once (:func:`hexcore.cliargs.add_airframe_argument`), with one
default convention per kind of command (issue 16)."""

from __future__ import annotations

import argparse
import ast
import importlib
from pathlib import Path

import pytest

from hexcore.airframe import DEFAULT_AIRFRAME, load_airframe
from hexcore.cliargs import add_airframe_argument
from hexftc.cli import COMMANDS
from mission.cli import SCRIPTS

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("hexcore", "sitl_plant", "companion", "mission", "hexftc")
HOME = "hexcore/cliargs.py"

# the commands that take --airframe, and their default: the campaign's flag is a grid axis that
# overrides the campaign file only when given, so its default is None (see hexcore.cliargs)
EXPECTED = {"analyze": DEFAULT_AIRFRAME, "gains": DEFAULT_AIRFRAME,
            "reproduce": DEFAULT_AIRFRAME, "sim": DEFAULT_AIRFRAME, "plant": DEFAULT_AIRFRAME,
            "companion": DEFAULT_AIRFRAME, "run": DEFAULT_AIRFRAME, "stress": DEFAULT_AIRFRAME,
            "mission circle": DEFAULT_AIRFRAME, "campaign": None}


def _declarations(path: Path) -> list[int]:
    """Lines where ``path`` calls ``<something>.add_argument("--airframe", ...)``."""
    tree = ast.parse(path.read_text(), str(path))
    return [n.lineno for n in ast.walk(tree)
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
            and n.func.attr == "add_argument" and n.args
            and isinstance(n.args[0], ast.Constant) and n.args[0].value == "--airframe"]


def test_airframe_is_declared_only_in_hexcore_cliargs():
    found = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            rel = f.relative_to(ROOT).as_posix()
            if rel != HOME and (lines := _declarations(f)):
                found[rel] = lines
    assert found == {}, f"declare --airframe with hexcore.cliargs.add_airframe_argument: {found}"
    assert _declarations(ROOT / HOME), "the helper itself must declare --airframe"


def _parsers() -> dict[str, argparse.ArgumentParser]:
    """Every hexftc subcommand's (and mission script's) parser, by command."""
    out = {}
    for name, (modname, _) in COMMANDS.items():
        if name == "mission":
            for script, (smod, _) in SCRIPTS.items():
                out[f"mission {script}"] = p = argparse.ArgumentParser()
                importlib.import_module(smod).configure(p)
            continue
        out[name] = p = argparse.ArgumentParser()
        importlib.import_module(modname).configure(name, p)
    return out


def _airframe_actions() -> dict[str, argparse.Action]:
    out = {}
    for cmd, p in _parsers().items():
        acts = [a for a in p._actions if "--airframe" in a.option_strings]
        assert len(acts) <= 1, cmd
        if acts:
            out[cmd] = acts[0]
    return out


def test_every_command_has_the_one_airframe_option():
    acts = _airframe_actions()
    assert {k: a.default for k, a in acts.items()} == EXPECTED
    metavars = {a.metavar for k, a in acts.items() if k != "campaign"}
    assert metavars == {"NAME|PATH"}, metavars
    assert acts["campaign"].metavar == "NAME[,NAME]"


def test_the_default_is_the_airframe_load_airframe_gives_for_none():
    """A command that loads its default loads what it loaded when the default was None."""
    p = argparse.ArgumentParser()
    add_airframe_argument(p)
    default = p.parse_args([]).airframe
    assert isinstance(default, str)
    a, b = load_airframe(default), load_airframe(None)
    assert (a.name, a.source) == (b.name, b.source)


@pytest.mark.parametrize("multiple, given, want", [
    (False, ["--airframe", "octo-x"], "octo-x"),
    (True, ["--airframe", "a,b"], "a,b"),
    (True, [], None),
])
def test_the_value_is_passed_through_as_given(multiple, given, want):
    p = argparse.ArgumentParser()
    add_airframe_argument(p, multiple=multiple)
    assert p.parse_args(given).airframe == want
