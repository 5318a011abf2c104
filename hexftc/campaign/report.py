"""``report.html`` of a campaign: one self-contained page (plots embedded as PNG data).

What a reviewer of a fault-tolerant controller looks for, in order: the stability percentage
against mean wind speed per strategy (companion and both baselines) with 95 % Wilson
intervals, the failure-set × strategy table, power, the distributions of the seed 003 maxima
(box plots), the companion's isolation latency and false alarms, and how to reproduce it.
Averages and distributions of errors and power are over the episodes that survived (seed 003
averages over its stable episodes, eqs. 65, 69, 73); stability is over all flown episodes.
Episodes that could not be flown (``error``) are counted and listed, never scored.

Matplotlib through its object API (``Figure``, Agg): no pyplot state, no display.
"""

from __future__ import annotations

import base64
import html
import io
import math

import numpy as np
from matplotlib.figure import Figure

from .adapter import BASELINES

__all__ = ["write_report", "wilson_interval", "stability_table", "STRATEGY_LABELS"]

STRATEGY_LABELS = {
    "auto": "companion (auto)", "yaw-relaxed": "companion (yaw-relaxed)",
    "yaw-held": "companion (yaw-held)", "paper": "companion (seed 000 paper gain)",
    "none": "no companion, desaturating mixer", "plain": "no companion, plain mixer",
}
COLOURS = {"auto": "#1f77b4", "yaw-relaxed": "#17becf", "yaw-held": "#2ca02c",
           "paper": "#ff7f0e", "none": "#9467bd", "plain": "#8c564b"}


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k/n (in [0, 1]); (nan, nan) for n = 0."""
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    # the interval contains p; at 0 and n exactly 0 and 1 (not round-off of them)
    return (0.0 if k == 0 else min(c - h, p), 1.0 if k == n else max(c + h, p))


def _label(s: str) -> str:
    return STRATEGY_LABELS.get(s, s)


def _png(fig: Figure) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _figure(fig: Figure, caption: str) -> str:
    return (f"<figure><img alt='{html.escape(caption)}' src='data:image/png;base64,{_png(fig)}'>"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def stability_table(df, by: list[str]):
    """Survived / flown per group (errored episodes left out), with the Wilson interval."""
    ok = df[df["error"] == ""]
    g = ok.groupby(by, sort=True)["survived"].agg(["sum", "count"]).reset_index()
    g = g.rename(columns={"sum": "survived", "count": "n"})
    g["survived"] = g["survived"].astype(int)
    g["pct"] = 100.0 * g["survived"] / g["n"]
    ci = [wilson_interval(int(k), int(n)) for k, n in zip(g["survived"], g["n"], strict=True)]
    g["lo_pct"] = [100.0 * a for a, _ in ci]
    g["hi_pct"] = [100.0 * b for _, b in ci]
    return g


def _strategies(df, c) -> list[str]:
    present = set(df["strategy"])
    return [s for s in c.strategies if s in present]


def _panels(df, c):
    """(title, sub-frame) per airframe × phase present."""
    out = []
    for af in sorted(set(df["airframe"])):
        for ph in [p for p in c.phases if p in set(df["phase"])]:
            sub = df[(df["airframe"] == af) & (df["phase"] == ph)]
            title = ph if df["airframe"].nunique() == 1 else f"{af}, {ph}"
            out.append((title, sub))
    return out


def plot_stability(df, c) -> Figure:
    panels = _panels(df, c)
    fig = Figure(figsize=(5.2 * len(panels), 3.8))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    strategies = _strategies(df, c)
    for ax, (title, sub) in zip(axes, panels, strict=True):
        t = stability_table(sub, ["strategy", "wind_m_s"])
        for i, s in enumerate(strategies):
            r = t[t["strategy"] == s]
            if r.empty:
                continue
            x = r["wind_m_s"].to_numpy() + (i - (len(strategies) - 1) / 2) * 0.12
            y = r["pct"].to_numpy()
            err = np.clip(np.vstack([y - r["lo_pct"].to_numpy(), r["hi_pct"].to_numpy() - y]),
                          0.0, None)  # round-off at 0 % and 100 %
            ax.errorbar(x, y, yerr=err, marker="o", ms=4, capsize=3, lw=1.5,
                        color=COLOURS.get(s), label=_label(s),
                        ls="--" if s in BASELINES else "-")
        ax.set_title(title)
        ax.set_xlabel("mean wind speed (m/s)")
        ax.set_ylabel("survived (%)")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower left")
    fig.suptitle("Stability (seed 003's rule, no ground impact) against mean wind, 95 % Wilson intervals",
                 fontsize=10)
    return fig


def plot_power(df, c) -> Figure:
    panels = _panels(df, c)
    fig = Figure(figsize=(5.2 * len(panels), 3.6))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (title, sub) in zip(axes, panels, strict=True):
        ok = sub[(sub["error"] == "") & sub["survived"]]
        for s in _strategies(df, c):
            r = ok[ok["strategy"] == s].groupby("wind_m_s")["power_W"]
            if r.ngroups == 0:
                continue
            m, sd = r.mean(), r.std().fillna(0.0)
            ax.errorbar(m.index, m.to_numpy(), yerr=sd.to_numpy(), marker="o", ms=4, capsize=3,
                        color=COLOURS.get(s), label=_label(s), ls="--" if s in BASELINES else "-")
        ax.set_title(title)
        ax.set_xlabel("mean wind speed (m/s)")
        ax.set_ylabel("mean motor power (1/t_e) ∫ Σ τ_m ω dt (W)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Mean motor power, seed 003 eq. 64, over survived episodes (mean ± 1 s.d.)",
                 fontsize=9)
    return fig


_ERR = [("max_err_horizontal_m", "max horizontal error (m)"),
        ("max_err_vertical_m", "max height error (m)"),
        ("max_tilt_deg", "max tilt (deg)")]


def plot_errors(df, c) -> Figure:
    panels = _panels(df, c)
    strategies = _strategies(df, c)
    fig = Figure(figsize=(5.2 * len(panels), 3.0 * len(_ERR)))
    axes = fig.subplots(len(_ERR), len(panels), squeeze=False)
    winds = sorted(set(df["wind_m_s"]))
    width = 0.8 / max(len(strategies), 1)
    for j, (title, sub) in enumerate(panels):
        ok = sub[(sub["error"] == "") & sub["survived"]]
        for i, (col, ylabel) in enumerate(_ERR):
            ax = axes[i][j]
            for k, s in enumerate(strategies):
                data, pos = [], []
                for wi, wv in enumerate(winds):
                    v = ok[(ok["strategy"] == s) & (ok["wind_m_s"] == wv)][col].dropna().to_numpy()
                    if len(v):
                        data.append(v)
                        pos.append(wi + (k - (len(strategies) - 1) / 2) * width)
                if not data:
                    continue
                bp = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True,
                                showfliers=True, flierprops={"ms": 2})
                for b in bp["boxes"]:
                    b.set_facecolor(COLOURS.get(s, "#999"))
                    b.set_alpha(0.6)
                ax.plot([], [], color=COLOURS.get(s, "#999"), lw=6, alpha=0.6, label=_label(s))
            ax.set_xticks(range(len(winds)))
            ax.set_xticklabels([f"{w:g}" for w in winds])
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3, axis="y")
            if i == 0:
                ax.set_title(title)
            if i == len(_ERR) - 1:
                ax.set_xlabel("mean wind speed (m/s)")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Seed 003 maxima over survived episodes (box: quartiles, whiskers 1.5 IQR)",
                 fontsize=10)
    return fig


def plot_latency(df, c) -> Figure | None:
    comp = df[(df["error"] == "") & ~df["strategy"].isin(list(BASELINES))
              & (df["failure_set"] != "none")]
    if comp.empty:
        return None
    fig = Figure(figsize=(7, 3.4))
    ax = fig.subplots()
    lat = comp["isolation_ms"].dropna()
    if len(lat):
        # log-spaced: the bulk sits at a few ticks (4 ms each), a tail may reach seconds
        lo = max(1.0, float(lat.min()) * 0.8)
        bins = np.geomspace(lo, max(lo * 10, float(lat.max()) * 1.25), 50)
        ax.set_xscale("log")
        for s in _strategies(comp, c):
            v = comp[comp["strategy"] == s]["isolation_ms"].dropna()
            if len(v):
                ax.hist(v, bins=bins, alpha=0.6, color=COLOURS.get(s),
                        label=f"{_label(s)}: median {v.median():.0f} ms, "
                              f"p95 {v.quantile(0.95):.0f} ms, n = {len(v)}")
        ax.legend(fontsize=8)
    missed = int((~comp["isolated"]).sum())
    ax.set_xlabel("isolation latency: fault → companion isolates the motor (ms)")
    ax.set_ylabel("episodes")
    ax.set_title(f"Isolation latency ({missed} of {len(comp)} failure episodes not isolated)",
                 fontsize=10)
    ax.grid(alpha=0.3)
    return fig


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1200px;margin:1.5em auto;
padding:0 1em;color:#222} h1{font-size:1.45em} h2{font-size:1.15em;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0;font-size:.92em}
td,th{border-bottom:1px solid #ddd;padding:.2em .6em;text-align:left}
th{background:#f5f5f5} td.n{text-align:right;font-variant-numeric:tabular-nums}
td.bad{color:#b00} td.good{color:#060}
img{max-width:100%;border:1px solid #eee} figcaption{color:#666;font-size:.85em}
code{background:#f6f6f6;padding:.1em .3em;border-radius:3px} .small{color:#666;font-size:.9em}
.note{background:#fff8e1;border-left:5px solid #f0b400;padding:.5em .9em}
"""


def _pct_cell(k: int, n: int) -> str:
    if n == 0:
        return "<td class='n'>—</td>"
    p = 100.0 * k / n
    cls = "good" if p >= 95 else "bad" if p < 50 else ""
    return f"<td class='n {cls}'>{p:.0f} % <span class='small'>({k}/{n})</span></td>"


def _pivot_html(df, c, row_key: str, row_title: str, rows=None) -> str:
    e = html.escape
    strategies = _strategies(df, c)
    t = stability_table(df, [row_key, "strategy"])
    rows = rows if rows is not None else sorted(set(t[row_key]))
    parts = [f"<table><tr><th>{e(row_title)}</th>"
             + "".join(f"<th>{e(_label(s))}</th>" for s in strategies) + "</tr>"]
    for r in rows:
        cells = []
        for s in strategies:
            x = t[(t[row_key] == r) & (t["strategy"] == s)]
            cells.append(_pct_cell(int(x["survived"].sum()), int(x["n"].sum())))
        rv = f"{r:g} m/s" if isinstance(r, float) else str(r)
        parts.append(f"<tr><td>{e(rv)}</td>{''.join(cells)}</tr>")
    parts.append("</table>")
    return "".join(parts)


def _failure_order(df) -> list[str]:
    def key(s: str):
        return (0, ()) if s == "none" else (len(s.split("+")), tuple(int(x) for x in s.split("+")))
    return sorted(set(df["failure_set"]), key=key)


def write_report(out_dir, c, df, res, command: str = ""):
    """Write ``out_dir/report.html`` for the table ``df`` of campaign ``c``; returns its path."""
    from pathlib import Path

    e = html.escape
    out_dir = Path(out_dir)
    flown = df[df["error"] == ""]
    parts = ["<!doctype html><html><head><meta charset='utf-8'>",
             f"<title>hexftc campaign — {e(c.name)}</title><style>{_CSS}</style></head><body>",
             f"<h1>hexftc campaign: {e(c.name)}</h1>"]
    if c.description:
        parts.append(f"<p>{e(c.description)}</p>")
    state = ("complete" if res.complete else
             f"<b>incomplete: {res.done} of {res.total} episodes</b> (run the same command again "
             f"to resume)")
    parts.append(f"<p class='small'>{len(df)} episodes in the table, {state}; this run flew "
                 f"{res.ran} on {e(res.executor)}"
                 + (f" at {res.episodes_per_min:.1f} episodes/min" if math.isfinite(res.episodes_per_min) else "")
                 + f", {res.skipped} were already in the store.</p>")
    if len(flown) == 0:
        parts.append("<p>No episode flown yet.</p></body></html>")
        path = out_dir / "report.html"
        path.write_text("\n".join(parts), encoding="utf-8")
        return path
    # headline: overall stability per strategy
    overall = stability_table(flown, ["strategy"])
    parts.append("<h2>Headline</h2><table><tr><th>strategy</th><th>survived</th>"
                 "<th>95 % interval</th><th>episodes</th></tr>")
    for s in _strategies(flown, c):
        r = overall[overall["strategy"] == s].iloc[0]
        parts.append(f"<tr><td>{e(_label(s))}</td><td class='n'>{r['pct']:.1f} %</td>"
                     f"<td class='n'>{r['lo_pct']:.1f}–{r['hi_pct']:.1f} %</td>"
                     f"<td class='n'>{int(r['n'])}</td></tr>")
    parts.append("</table>")
    parts.append(_figure(plot_stability(flown, c), "stability against mean wind speed"))
    for title, sub in _panels(flown, c):
        parts.append(f"<h2>Survived by wind speed — {e(title)}</h2>")
        parts.append(_pivot_html(sub, c, "wind_m_s", "mean wind"))
    for title, sub in _panels(flown, c):
        parts.append(f"<h2>Survived by failure set — {e(title)}</h2>")
        sub = sub.assign(failure=[f if k in ("off", "none") else f"{f} ({k})"
                                  for f, k in zip(sub["failure_set"], sub["failure_kind"], strict=True)])
        parts.append(_pivot_html(sub, c, "failure", "failed motors"))
    parts.append("<h2>Power</h2><p class='note'>Column <code>power_W</code>: seed 003's mean "
                 "power (eq. 64), (1/t<sub>e</sub>) ∫ Σ τ<sub>m,i</sub> ω<sub>i</sub> dt with "
                 "τ<sub>m</sub> the plant's motor torque (speed loop limited to [0, τ<sub>max</sub>], "
                 "no regenerative braking), from the shaft energy the plant integrates.</p>")
    parts.append(_figure(plot_power(flown, c), "mean motor power"))
    parts.append("<h2>Error distributions</h2>")
    parts.append(_figure(plot_errors(flown, c), "seed 003 maxima"))
    fig = plot_latency(flown, c)
    comp = flown[~flown["strategy"].isin(list(BASELINES))]
    if fig is not None or len(comp):
        parts.append("<h2>Failure detection and isolation</h2>")
        if fig is not None:
            parts.append(_figure(fig, "isolation latency"))
        fa = int(comp["false_alarms"].sum()) if len(comp) else 0
        n_fa = int((comp["false_alarms"] > 0).sum()) if len(comp) else 0
        parts.append(f"<p>False alarms (isolations of a motor that had not failed): {fa} in "
                     f"{n_fa} of {len(comp)} companion episodes.</p>")
    errs = df[df["error"] != ""]
    if len(errs):
        parts.append(f"<h2>Episodes that could not be flown ({len(errs)})</h2><table>"
                     "<tr><th>id</th><th>cell</th><th>error</th></tr>")
        for _, r in errs.head(50).iterrows():
            parts.append(f"<tr><td>{e(r['id'])}</td><td>{e(r['phase'])}, {r['wind_m_s']:g} m/s, "
                         f"{e(r['failure_set'])}, {e(r['strategy'])}</td><td>{e(r['error'])}</td></tr>")
        parts.append("</table>")
    parts.append("<h2>Campaign</h2><table>")
    for k, v in c.to_dict().items():
        if k == "source":
            continue
        parts.append(f"<tr><th>{e(k)}</th><td>{e(str(v))}</td></tr>")
    parts.append("</table>")
    if command:
        parts.append(f"<p class='small'>Reproduce (or resume) with <code>{e(command)}</code>. "
                     f"Table: <a href='episodes.parquet'>episodes.parquet</a>, "
                     f"<a href='episodes.csv'>episodes.csv</a> (columns in docs/campaign.md).</p>")
    parts.append("</body></html>")
    path = out_dir / "report.html"
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text("\n".join(parts), encoding="utf-8")
    tmp.replace(path)
    return path
