"""Typed errors. The CLI turns any HexftcError into a one-line message and exit status 2."""

import argparse


class HexftcError(Exception):
    """Base class for errors a user can fix (bad input, impossible parameters)."""


class AirframeError(HexftcError, ValueError):
    """An airframe file is missing, malformed, or physically impossible."""


class ConfigError(HexftcError, ValueError):
    """A command-line option or configuration value is invalid."""


class SimulationError(HexftcError, RuntimeError):
    """The simulation cannot go on: its state stopped being finite (the integrator diverged).

    The plant raises it from the tick that diverged and on every later one; the CLIs print it
    as one line (exit status 2), the plant process after a STATUSTEXT on every link."""


def check_number(what: str, v, lo: float | None = None, hi: float | None = None, *,
                 lo_open: bool = False) -> float:
    """``v`` as a float if it is a finite real number in range, else a :class:`ConfigError`
    naming ``what`` (``lo_open``: ``v`` must be strictly greater than ``lo``)."""
    import math

    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{what}: must be a number (got {v!r})")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"{what}: must be finite (got {v})")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ConfigError(f"{what}: must be {'>' if lo_open else '>='} {lo:g} (got {v:g})")
    if hi is not None and v > hi:
        raise ConfigError(f"{what}: must be <= {hi:g} (got {v:g})")
    return v


def parse_number(text, what: str, lo: float | None = None, hi: float | None = None, *,
                 lo_open: bool = False, integer: bool = False):
    """A command-line value: the number ``text`` spells, checked as :func:`check_number`."""
    try:
        v = int(text) if integer else float(text)
    except (TypeError, ValueError):
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{what}: {text!r} is not {kind}") from None
    v = check_number(what, v, lo, hi, lo_open=lo_open)
    return int(v) if integer else v


def check_output_file(path, what: str) -> None:
    """Fail now, with one line, if the file ``path`` (an option ``what``) could not be written
    later: its directory missing or not a directory, the path a directory, or not writable.
    Output options are checked at start, never after the flight that was to fill them."""
    import os
    from pathlib import Path

    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise ConfigError(f"{what} {path}: is a directory")
    if not parent.is_dir():
        why = "is not a directory" if parent.exists() else "does not exist"
        raise ConfigError(f"{what} {path}: {parent} {why}")
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ConfigError(f"{what} {path}: not writable")


def make_output_dir(path, what: str):
    """Create the directory ``path`` (an option ``what``) now, as its writer would later, and
    check it is writable; a one-line ConfigError otherwise. Returns it as a Path."""
    import os
    from pathlib import Path

    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"{what} {path}: cannot create directory ({e.strerror or e})") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise ConfigError(f"{what} {path}: not writable")
    return p



class OneLineArgumentParser(argparse.ArgumentParser):
    """An ``argparse.ArgumentParser`` whose errors are one line and exit status 2.

    argparse prints its whole usage block before the error line; the CLIs' contract is one
    line, so the usage becomes a pointer to ``--help``. Subparsers inherit the class.
    """

    def error(self, message):
        import sys

        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def run_cli(prog: str, body, *args) -> int:
    """How every hexftc command ends: ``body(*args)``'s status (None = 0); a
    :class:`HexftcError` as one line ``PROG: error: …`` on stderr and status 2; Ctrl-C (or a
    SIGTERM turned into KeyboardInterrupt) as ``PROG: interrupted`` and status 130."""
    import sys

    try:
        return int(body(*args) or 0)
    except HexftcError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
