"""``hexftc campaign [FILE.toml] [flags]``: seeded Monte-Carlo campaigns (docs/campaign.md).

The file names the grid and the draws; every grid flag overrides the file's key of the same
meaning (without a file the flags and the defaults make the campaign). Errors are one line
naming the key or the flag, exit status 2. Exit status 0 when every episode of the campaign is
in the table without an error, 1 when some episodes errored, 130 when interrupted (run the
same command again to resume).
"""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
from pathlib import Path

from hexcore.cliargs import add_airframe_argument
from hexcore.errors import ConfigError, parse_number

__all__ = ["configure", "run"]


def _list(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def _numbers(text: str, flag: str) -> list[float]:
    return [parse_number(x, flag) for x in _list(text)]


def _wind(text: str):
    """``0,3,6`` or ``0:12:3`` (start:stop:step, stop included)."""
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ConfigError(f"--wind {text!r}: use START:STOP:STEP or a comma list")
        a, b, s = (parse_number(x, "--wind") for x in parts)
        return {"start": a, "stop": b, "step": s}
    v = _numbers(text, "--wind")
    if not v:
        raise ConfigError("--wind: no wind speed given")
    return v


def _failures(text: str):
    """``singles``, ``pairs``, ``none`` or sets like ``1;2,5`` (semicolons between sets)."""
    if text in ("singles", "pairs", "none"):
        return text
    sets = []
    for part in text.split(";"):
        ms = [parse_number(x, "--failures", integer=True) for x in _list(part)]
        if not ms:
            raise ConfigError(f"--failures {text!r}: an empty motor set")
        sets.append(ms)
    return sets


def _pair(text: str, flag: str):
    v = _numbers(text, flag)
    if len(v) == 1:
        return v[0]
    if len(v) == 2:
        return v
    raise ConfigError(f"{flag} {text!r}: a number or LOW,HIGH")


# flag -> (dest, section, key, converter)
_OVERRIDES = {
    "--airframe": ("airframe", "", "airframes", _list),
    "--strategies": ("strategies", "", "strategies", _list),
    "--phases": ("phases", "", "phases", _list),
    "--episodes": ("episodes", "", "episodes_per_cell",
                   lambda t: parse_number(t, "--episodes", integer=True)),
    "--seed": ("seed", "", "base_seed", lambda t: parse_number(t, "--seed", integer=True)),
    "--wind": ("wind", "wind", "mean_m_s", _wind),
    "--failures": ("failures", "failure", "motors", _failures),
    "--kinds": ("kinds", "failure", "kinds", _list),
    "--fail-at": ("fail_at", "failure", "at_s", lambda t: _pair(t, "--fail-at")),
    "--duration": ("duration", "episode", "duration_s", lambda t: parse_number(t, "--duration")),
}


def configure(name: str, p: argparse.ArgumentParser) -> None:
    p.description = ("Monte-Carlo campaign: every cell of a grid (airframe × wind × failure set "
                     "× kind × phase × strategy) flown as seeded in-process episodes, scored with "
                     "seed 003's metrics, stored resumably, with a table and report.html.")
    p.add_argument("file", nargs="?", default=None, metavar="FILE.toml",
                   help="campaign file (docs/campaign.md); without it the flags below and the "
                        "defaults make the campaign")
    g = p.add_argument_group("grid (override the file's keys)")
    add_airframe_argument(g, multiple=True)
    g.add_argument("--strategies", metavar="S[,S]",
                   help="auto, yaw-relaxed, yaw-held, paper (companion); none (no companion, "
                        "desaturating mixer), plain (no companion, MC_MIXER_MODE 1)")
    g.add_argument("--phases", metavar="P[,P]", help="hover, circle")
    g.add_argument("--wind", metavar="LIST|A:B:STEP", help="mean wind speeds, m/s (0,4,8 or 0:12:2)")
    g.add_argument("--failures", metavar="SETS", help="singles, pairs, none, or sets like '1;2,5'")
    g.add_argument("--kinds", metavar="K[,K]", help="off, partial, stuck")
    g.add_argument("--fail-at", metavar="S|LO,HI", help="failure time after the episode start (s); LO,HI draws uniformly")
    g.add_argument("--duration", metavar="S", help="episode length (s, seed 003: 15)")
    g.add_argument("--episodes", metavar="N", help="episodes per cell")
    g.add_argument("--seed", metavar="N", help="base seed")
    g.add_argument("--turbulence", action=argparse.BooleanOptionalAction, default=None,
                   help="seed 003 turbulence (K_t = 100, tau_t = 10 s)")
    g.add_argument("--gust", action=argparse.BooleanOptionalAction, default=None,
                   help="seed 003's extreme operating gust from the episode start")
    r = p.add_argument_group("running")
    r.add_argument("--out", metavar="DIR", default=None,
                   help="campaign directory: store, table, report (default runs/campaigns/NAME); "
                        "running again resumes")
    r.add_argument("--jobs", metavar="N", default=None,
                   help="local worker processes (default: all cores; 1 runs in this process)")
    r.add_argument("--dask", metavar="local|tcp://HOST:PORT", default=None,
                   help="run on dask.distributed: a LocalCluster of --jobs workers, or an "
                        "existing scheduler")
    r.add_argument("--fresh", action="store_true", help="discard the directory's store first")
    r.add_argument("--dry-run", action="store_true",
                   help="check the campaign, print its grid and size, fly nothing")
    r.add_argument("--no-report", action="store_true", help="table only, no report.html")
    r.add_argument("--quiet", action="store_true", help="no progress bar")


def overrides_from_args(args) -> dict:
    ov = {}
    for flag, (dest, section, key, conv) in _OVERRIDES.items():
        v = getattr(args, dest, None)
        if v is not None:
            ov[flag] = (section, key, conv(v))
    if args.turbulence is not None:
        ov["--turbulence"] = ("wind", "turbulence", bool(args.turbulence))
    if args.gust is not None:
        ov["--gust"] = ("wind", "gust", bool(args.gust))
    return ov


def _sigterm(signum, frame):
    raise KeyboardInterrupt


def run(name: str, args: argparse.Namespace) -> int:
    from .spec import load_campaign

    c = load_campaign(args.file, overrides_from_args(args))
    jobs = None if args.jobs is None else parse_number(args.jobs, "--jobs", 1, 1024, integer=True)
    if args.dask is not None and args.dask != "local" and "://" not in args.dask:
        raise ConfigError(f"--dask {args.dask!r}: 'local' or a scheduler address such as "
                          f"tcp://127.0.0.1:8786")
    out_dir = Path(args.out) if args.out else Path("runs") / "campaigns" / c.name
    if args.dry_run:
        from .spec import expand

        specs = expand(c)
        print(f"campaign {c.name}: {c.n_cells} cells × {c.episodes_per_cell} episodes = "
              f"{len(specs)} episodes")
        print(f"  airframes {', '.join(Path(a).name for a in c.airframes)}; phases "
              f"{', '.join(c.phases)}; strategies {', '.join(c.strategies)}")
        print(f"  wind {', '.join(f'{w:g}' for w in c.wind_mean_m_s)} m/s (turbulence "
              f"{'on' if c.turbulence else 'off'}, gust {'on' if c.gust else 'off'}); "
              f"{len(c.failure_sets)} failure sets × kinds {', '.join(c.failure_kinds)}")
        print(f"  output {out_dir}")
        return 0
    from .runner import run_campaign

    command = "hexftc campaign " + " ".join(shlex.quote(a) for a in sys.argv[2:]) \
        if len(sys.argv) > 1 and sys.argv[1] == "campaign" else ""
    old = signal.signal(signal.SIGTERM, _sigterm)
    try:
        res = run_campaign(c, out_dir, jobs=jobs, dask=args.dask, fresh=args.fresh,
                           progress=not args.quiet, report=not args.no_report, command=command)
    finally:
        signal.signal(signal.SIGTERM, old)
    rate = (f", {res.episodes_per_min:.1f} episodes/min" if res.ran and res.episodes_per_min == res.episodes_per_min
            else "")
    print(f"campaign {c.name}: {res.done}/{res.total} episodes in {res.out_dir}/episodes.parquet"
          + (f"; this run flew {res.ran} in {res.wall_s:.0f} s{rate} ({res.executor})" if res.ran else ""))
    if "report.html" in res.files:
        print(f"report: {res.files['report.html']}")
    if res.interrupted:
        print(f"campaign {c.name}: interrupted; run the same command again to resume",
              file=sys.stderr)
        return 130
    if res.errors:
        print(f"campaign {c.name}: {res.errors} episodes could not be flown (column 'error', "
              f"listed in the report)", file=sys.stderr)
        return 1
    return 0
