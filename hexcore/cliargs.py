"""Command-line options that more than one CLI declares, declared once (argparse only: no I/O).

Every command that flies or analyses an airframe takes ``--airframe`` through
:func:`add_airframe_argument`: one spelling, one metavar, one help text, one default. The value
is checked where it is loaded (:func:`hexcore.airframe.load_airframe`: a TOML file or a
built-in name), so a bad one is the same one-line error in every command.

Two default conventions exist, because two kinds of command exist:

- one airframe (``plant``, ``companion``, ``sim``, ``analyze``/``gains``/``reproduce``,
  ``run``, ``stress``, ``mission circle``): the default is the built-in name
  :data:`hexcore.airframe.DEFAULT_AIRFRAME`, a string and never ``None``, so a command that
  hands it on to a child process's command line (``hexftc run``, ``hexftc stress``) can do so
  as it is, and a command that loads it loads the same airframe ``load_airframe(None)`` would;
- a grid axis (``campaign``, ``multiple=True``): comma-separated names or files, default
  ``None`` = "not given", because the flag *overrides* the campaign file's ``airframes`` and
  only a flag that was given may override it (``hexftc.campaign.cli``).
"""

from __future__ import annotations

__all__ = ["add_airframe_argument"]


def add_airframe_argument(parser, *, multiple: bool = False, help: str | None = None):
    """Add ``--airframe`` to ``parser`` (an ``ArgumentParser`` or an argument group) and
    return the argparse action.

    ``multiple=False``: ``--airframe NAME|PATH``, default ``hex-seed000``.
    ``multiple=True``: ``--airframe NAME[,NAME]``, default ``None`` (not given).
    ``help`` replaces the words before the colon (what the airframe is for in that command).
    """
    from hexcore.airframe import DEFAULT_AIRFRAME  # here: --help need not load numpy first

    if multiple:
        return parser.add_argument(
            "--airframe", metavar="NAME[,NAME]", default=None,
            help=f"{help or 'airframes'}: built-in airframe names or TOML files, "
                 f"comma-separated (default: the campaign file's, else the campaign's)")
    return parser.add_argument(
        "--airframe", metavar="NAME|PATH", default=DEFAULT_AIRFRAME,
        help=f"{help or 'airframe'}: a built-in airframe name or a TOML file "
             f"(default {DEFAULT_AIRFRAME})")
