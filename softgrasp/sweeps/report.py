"""``python -m softgrasp report <sweep folder>``: the sweep's table, grouped summary and plots.

Rebuilds ``summary.parquet`` / ``summary.csv`` from the job folders, prints the mean
and spread (std) of the main outcomes per swept key (the grasp angle θ as an axis: its axial
mean and circular std, and only where the runs agree on one grasp) and what the grasps did
(held, slipped, collided: a run whose grasp failed is an ok run, counted apart), writes the
plots the swept keys allow into the sweep folder and logs them, with the summary text, to
``report.rrd``.  A sweep cut short (runs interrupted, missing, not started, unreadable) is one
warning line, and each damaged ``.hydra/overrides.yaml`` one more, naming the file:

    iou_hausdorff_vs_n.png   IoU and Hausdorff distance vs n, one line per object and noise
                             (mean ± std over the runs that share a point: seeds, other keys)
    j_regret_vs_k2.png       J-regret vs k2, per object (and noise), mean ± std
    grasp_theta_vs_k2.png    the chosen grasp angle vs k2: every run a point, one series per
                             object (and noise) and contact kind; never a mean (two grasps of one
                             kind, 22.5° and 67.5°, do not average to a grasp)
    success_vs_k2.png        the rate of held grasps vs k2 (runs whose execute ran physics), one
                             panel per object (a series per friction / noise), each point "held/runs"
    slice_iou_vs_height.png  views at several heights (capture.heights_mm): each slice's IoU against
                             its exact-cone slice vs its height, one series per object (and n,
                             noise), mean ± std
    views_vs_regret.png      capture.policy=uniform,nbv: J-regret and grasp-angle error vs the views
                             taken, every run a point (uniform's median per n, nbv's median)

Each plot's title names the sweep and what its runs share.  Bad input (no such folder,
empty, not a sweep, no finished run) is one line on stderr and exit 2.
"""

from __future__ import annotations

import sys
import uuid
from pathlib import Path

import numpy as np
import pandas as pd

from softgrasp.errors import InputError, SoftgraspError
from softgrasp.sweeps.summary import (AXIAL_COLUMNS, COLLIDED, CORRUPT, HELD, INTERRUPTED, MISSING, NOT_EXECUTED,
                                      NOT_STARTED, OK, SLIPPED, axial_mean_std, collect, grasp_counts, row_outcomes,
                                      status_counts, swept_keys, write_summary)

__all__ = ["main", "build_report", "make_plots", "make_figures", "theta_series", "success_series", "contact_kind",
           "sweep_identity", "grasp_line", "PLOT_NAMES"]

USAGE = "usage: softgrasp report <sweep folder>   (the folder of a --multirun: multirun.yaml and one folder per job)"
HELP = USAGE + """

Rebuilds the sweep's summary.parquet / summary.csv, prints the mean ± std of the outcomes per
swept key and what the grasps did (held / slipped / collided: counted apart from failed runs),
writes iou_hausdorff_vs_n.png, j_regret_vs_k2.png, grasp_theta_vs_k2.png, success_vs_k2.png,
slice_iou_vs_height.png, views_vs_regret.png (those the swept keys allow) and report.rrd into the
sweep folder.

Exit status: 0 done; 2 bad input (no such folder, not a sweep, no finished run), on stderr."""
PLOT_NAMES = ("iou_hausdorff_vs_n", "j_regret_vs_k2", "grasp_theta_vs_k2", "success_vs_k2")
# (column, header, format) of the grouped summary, when the column is in the table.  The grasp angle θ
# is a line's direction (θ and θ + 180° are one grasp): its mean is axial (summary.axial_mean_std: 0.06°
# and 179.99° are one grasp near 0°, not a 90° one), and shown only where the group's runs agree on one
# grasp (see _THETA_AGREE_DEG); runs that hold different grasps (22.5° and 67.5° are two, not a 45° one)
# show their spread alone
_OUTCOMES = (("views.taken", "views", ".3g"), ("metrics.iou", "IoU", ".4f"), ("metrics.hausdorff_mm", "Hausdorff mm", ".3g"),
             ("metrics.J_regret", "J-regret", ".3g"), ("grasp.theta_deg", "θ axial °", ".2f"),
             ("metrics.grasp_theta_error_deg", "θ error °", ".3g"),
             ("execute.success", "success", ".2f"),
             ("timings_ms.total", "time s", ".3g"))
# Above this circular std the runs of a group chose different grasps: distinct grasps of a polygon lie tens
# of degrees apart (a triangle's two face-face grasps: 45°, std 24° over an even mix), while one grasp
# under the paper's noise moves by about a degree from seed to seed.
_THETA_AGREE_DEG = 10.0


def _num(s: pd.Series) -> np.ndarray:
    return pd.to_numeric(s.astype(object).where(s.notna(), np.nan), errors="coerce").to_numpy(float)


def _mean_std(v: np.ndarray, fmt: str) -> str:
    v = v[np.isfinite(v)]
    if not len(v):
        return "-"
    if len(v) == 1:
        return _no_minus_zero(format(float(v[0]), fmt))
    m, sd = float(v.mean()), float(v.std(ddof=1))
    m = 0.0 if abs(m) <= 1e-12 * max(1.0, float(np.abs(v).max())) else m  # runs that sum to zero to rounding
    return _plus_minus(m, sd, fmt, 1e-12 * max(1.0, abs(m)))


def _plus_minus(mean: float, spread: float, fmt: str, rounding: float) -> str:
    """"mean ± spread", a spread within ``rounding`` of 0 shown as 0 (runs that agree to the arithmetic's
    rounding: 7e-16, or a circular std's -0), and no "-0" either side."""
    spread = 0.0 if abs(spread) <= rounding else spread
    return f"{_no_minus_zero(format(mean, fmt))} ± {_no_minus_zero(f'{spread:.2g}')}"


def _no_minus_zero(text: str) -> str:
    """"-0", "-0.000" (a mean of -1e-17 formatted) without its sign; a number that shows as non-zero
    ("-1e-17" under .3g) is left as it is."""
    return text[1:] if text.startswith("-") and not text.strip("-0.e+") else text


def _axial_cell(v: np.ndarray, fmt: str) -> str:
    """An angle mod 180° of a group's runs: the axial mean ± the circular std, or only the spread when
    the runs chose different grasps."""
    v = v[np.isfinite(v)]
    if not len(v):
        return "-"
    mean, std = axial_mean_std(v)
    if len(v) == 1:
        return format(mean, fmt)
    if not std <= _THETA_AGREE_DEG:  # also nan / inf: grasps that cancel have no mean
        return f"differ (±{std:.2g})" if np.isfinite(std) else "differ"
    return _plus_minus(mean, std, fmt, 1e-9)  # runs at one angle: the circular std's rounding (-0, 1e-15)


def _outcome_columns(ok: pd.DataFrame) -> list[tuple[str, str, str]]:
    cols = [c for c in _OUTCOMES if c[0] in ok.columns and ok[c[0]].notna().any()]
    if "execute.simulated" in ok.columns and not ok["execute.simulated"].fillna(False).astype(bool).any():
        cols = [c for c in cols if c[0] != "execute.success"]  # a dry run's success is only feasibility
    if "nbv.views_taken" not in ok.columns:  # the uniform circle takes its n: the column would repeat n
        cols = [c for c in cols if c[0] != "views.taken"]
    return cols


def _value(v) -> np.ndarray:
    if v.dtype == bool or str(v.dtype) == "boolean":
        return v.astype(float).to_numpy(float, na_value=np.nan)
    return _num(v)


def grasp_line(df: pd.DataFrame) -> str:
    """What the grasps of the ok runs did, in one line: a grasp that failed is an ok run, counted here."""
    c = grasp_counts(df)
    if not c:
        return "grasps: none (no run ended ok)"
    failed = c.get(SLIPPED, 0) + c.get(COLLIDED, 0)
    executed = sum(n for k, n in c.items() if k != NOT_EXECUTED)
    words = ", ".join(f"{n} {k}" for k, n in c.items())
    if not executed:
        return f"grasps: {words} (dry runs: planned and checked only)"
    return f"grasps: {words}; {failed} of the {executed} executed with physics failed"


def grouped_summary(df: pd.DataFrame) -> str:
    """Per swept key: runs, ok, the grasps held and failed (where any run executed with physics),
    and mean ± std of the outcomes over the ok runs, as text."""
    ok = df[df["status"] == OK]
    cols = _outcome_columns(ok)
    physics = any(o != NOT_EXECUTED for o in row_outcomes(ok))
    keys = swept_keys(df)
    blocks = []
    for key in [None, *keys]:
        groups = [("all", df)] if key is None else list(df.groupby(df[key].astype(str), sort=False))
        if key is not None:  # numbers in numeric order
            try:
                groups.sort(key=lambda g: float(g[0]))
            except ValueError:
                groups.sort(key=lambda g: g[0])
        rows = []
        for val, g in groups:
            gok = g[g["status"] == OK]
            row = {key or "runs of": val, "runs": len(g), "ok": len(gok)}
            if physics:
                outs = row_outcomes(gok)
                row["held"] = outs.count(HELD)
                row["grasp failed"] = outs.count(SLIPPED) + outs.count(COLLIDED)
            for c, head, fmt in cols:
                if c in AXIAL_COLUMNS:
                    row[head] = _axial_cell(_num(gok[c]), fmt)
                elif c == "timings_ms.total":
                    row[head] = _mean_std(_num(gok[c]) / 1e3, fmt)
                elif c == "execute.success" and "execute.simulated" in gok.columns:
                    # a dry run's success is only the plan's feasibility: the rate is over the grasps simulated
                    sim = gok[gok["execute.simulated"].fillna(False).astype(bool)]
                    row[head] = _mean_std(_value(sim[c]), fmt)
                else:
                    row[head] = _mean_std(_value(gok[c]), fmt)
            rows.append(row)
        title = "whole sweep" if key is None else f"by {key}"
        blocks.append(f"{title}:\n" + pd.DataFrame(rows).to_string(index=False))
    if not keys:
        blocks.append("(no override takes more than one value: nothing to group by)")
    return "\n\n".join(blocks)


# ------------------------------------------------------------------------------ plots
_K2_LABEL = "k2 [1/deg] (weight of α in J)"
_MARKERS = {"edge-edge": "s", "edge-vertex": "^", "vertex-vertex": "D"}
_IDENTITY_KEYS = ("object", "noise", "n", "k1", "k2", "execute", "execute.friction", "pipeline", "scan", "segment")


def _series(ok: pd.DataFrame, x: str, y: str, by: list[str]):
    """[(label, xs, mean, std, raw x, raw y)] of y against x, one series per combination of ``by``."""
    by = [b for b in by if b in ok.columns and ok[b].notna().any()]
    d = pd.DataFrame({"x": _num(ok[x]), "y": _value(ok[y])})
    d["series"] = ok[by].astype(str).agg(" / ".join, axis=1).to_numpy() if by else ""
    d = d[np.isfinite(d["x"]) & np.isfinite(d["y"])]
    out = []
    for label, g in d.groupby("series", sort=True):
        a = g.groupby("x")["y"].agg(["mean", "std", "count"]).sort_index()
        out.append((str(label), a.index.to_numpy(float), a["mean"].to_numpy(float),
                    a["std"].fillna(0.0).to_numpy(float), g["x"].to_numpy(float), g["y"].to_numpy(float)))
    return out, by


def _varies(ok: pd.DataFrame, col: str) -> bool:
    return col in ok.columns and len(set(_num(ok[col])[np.isfinite(_num(ok[col]))])) > 1


def _legend(ax, title: str = "") -> None:
    if ax.get_legend_handles_labels()[1]:
        ax.legend(title=title or None, fontsize=7, title_fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                  borderaxespad=0.0)


def _draw(ax, series, xlabel: str, ylabel: str, by: list[str], logx: bool, legend: bool = True) -> None:
    """Mean ± std per x, one line per series."""
    for label, xs, m, s, rx, ry in series:
        ax.errorbar(xs, m, yerr=s, marker="o", ms=4, capsize=3, lw=1.2, label=label or None)
    if logx:
        ax.set_xscale("log")
    ax.set(xlabel=xlabel, ylabel=ylabel)
    ax.grid(alpha=0.3)
    if legend:
        _legend(ax, " / ".join(by))


def _logx(xs: np.ndarray) -> bool:
    xs = xs[np.isfinite(xs)]
    return bool(len(xs) and xs.min() > 0 and xs.max() / xs.min() >= 10)


def contact_kind(kinds) -> str:
    """A run's contact kinds as one name, c1 and c2 in either order: ``edge-vertex`` for ``vertex-edge``."""
    if not isinstance(kinds, str) or not kinds:
        return "unknown"
    return "-".join(sorted(kinds.split("-")))


def sweep_identity(df: pd.DataFrame, name: str | None = None) -> str:
    """The sweep in a few words: its name, how many runs, what every run shares."""
    fixed = []
    for k in _IDENTITY_KEYS:
        if k in df.columns:
            v = df[k].dropna().astype(str).unique()
            if len(v) == 1:
                fixed.append(f"{k}={v[0]}")
    head = f"sweep {name}: " if name else ""
    return head + f"{len(df)} runs" + (f", all {', '.join(fixed)}" if fixed else "")


def _title(ax_or_fig, what: str, ident: str) -> None:
    (ax_or_fig.suptitle if hasattr(ax_or_fig, "suptitle") else ax_or_fig.set_title)(f"{what}\n{ident}", fontsize=8)


def _offsets(n: int, logx: bool, xs: np.ndarray) -> np.ndarray:
    """Small x offsets that keep n series at one x apart (multiplicative on a log axis)."""
    if n <= 1:
        return np.ones(1) if logx else np.zeros(1)
    u = np.unique(xs[np.isfinite(xs)])
    if logx:
        step = np.min(np.diff(np.log10(u))) if len(u) > 1 else 1.0
        return 10 ** (np.linspace(-0.12, 0.12, n) * step)
    step = np.min(np.diff(u)) if len(u) > 1 else 1.0
    return np.linspace(-0.12, 0.12, n) * step


def theta_series(ok: pd.DataFrame, by: list[str]) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """[(group label, contact kind, k2 of each run, θ of each run)]: one series per object (and noise)
    and contact kind, every run its own point."""
    by = [b for b in by if b in ok.columns and ok[b].notna().any()]
    kinds = (ok["grasp.contact_kinds"] if "grasp.contact_kinds" in ok.columns
             else pd.Series(["unknown"] * len(ok), index=ok.index)).map(contact_kind)
    d = pd.DataFrame({"x": _num(ok["k2"]), "y": _num(ok["grasp.theta_deg"]), "kind": kinds.to_numpy(),
                      "group": ok[by].astype(str).agg(" / ".join, axis=1).to_numpy() if by else ""})
    d = d[np.isfinite(d["x"]) & np.isfinite(d["y"])]
    return [(str(gname), str(kind), g["x"].to_numpy(float), g["y"].to_numpy(float))
            for (gname, kind), g in d.groupby(["group", "kind"], sort=True)]


def _theta_figure(plt, ok: pd.DataFrame, by: list[str], logx: bool, ident: str):
    series = theta_series(ok, by)
    groups = sorted({g for g, *_ in series})
    colors = {g: f"C{i % 10}" for i, g in enumerate(groups)}
    off = _offsets(len(series), logx, _num(ok["k2"]))
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for i, (group, kind, x, y) in enumerate(series):
        xs = x * off[i] if logx else x + off[i]
        label = " / ".join(s for s in (group, kind) if s)
        ax.plot(xs, y, _MARKERS.get(kind, "o"), color=colors[group], ms=6, mfc="none" if kind == "edge-edge" else None,
                mew=1.3, ls="none", alpha=0.85, label=label)
        pts, count = np.unique(np.round(np.stack([xs, y], 1), 6), axis=0, return_counts=True)
        for (px, py), c in zip(pts, count):  # runs that fall on one point: how many
            if c > 1:
                ax.annotate(f"×{c}", (px, py), textcoords="offset points", xytext=(4, 3), fontsize=6,
                            color=colors[group])
    if logx:
        ax.set_xscale("log")
    ax.set(xlabel=_K2_LABEL, ylabel="grasp angle θ [deg, CCW from +x]", ylim=(-5, 185))
    ax.set_yticks(np.arange(0, 181, 30))
    ax.grid(alpha=0.3)
    _legend(ax, " / ".join([*[b for b in by if b in ok.columns], "contact kind"]))
    _title(ax, "chosen grasp angle vs k2: every run a point, by contact kind (no mean)", ident)
    return fig


def success_series(sim: pd.DataFrame, by: list[str]) -> dict[str, list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]]:
    """{object: [(label, k2, runs held, runs)]}: one panel per object, one series per value of ``by``
    (friction, noise) within it, labelled by those values (by the object when ``by`` is empty)."""
    obj = sim["object"].astype(str) if "object" in sim.columns else pd.Series(["?"] * len(sim), index=sim.index)
    by = [b for b in by if b in sim.columns and sim[b].notna().any()]
    d = pd.DataFrame({"object": obj.to_numpy(), "x": _num(sim["k2"]),
                      "held": [o == HELD for o in row_outcomes(sim)],
                      "series": sim[by].astype(str).agg(" / ".join, axis=1).to_numpy() if by else ""})
    d = d[np.isfinite(d["x"])]
    out: dict = {}
    for o, g in d.groupby("object", sort=True):
        for lbl, h in g.groupby("series", sort=True):
            a = h.groupby("x")["held"].agg(["sum", "count"]).sort_index()
            label = ", ".join(f"{b}={v}" for b, v in zip(by, str(lbl).split(" / "))) if by else str(o)
            out.setdefault(str(o), []).append((label, a.index.to_numpy(float), a["sum"].to_numpy(int),
                                               a["count"].to_numpy(int)))
    return out


def _success_figure(plt, sim: pd.DataFrame, by: list[str], logx: bool, ident: str):
    panels = success_series(sim, by)
    cols = 2 if len(panels) == 4 else min(len(panels), 3)
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols + (1.8 if by else 0.4), 3.0 * rows + 0.6), sharey=True,
                             squeeze=False)
    axes = axes.ravel()
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    for j, (ax, (obj, series)) in enumerate(zip(axes, panels.items())):
        for i, (label, x, held, runs) in enumerate(series):
            (line,) = ax.plot(x, held / runs, marker="os^Dv"[i % 5], ms=5, lw=1.2, label=label,
                              color=f"C{(i if by else j) % 10}")
            for xi, h, n in zip(x, held, runs):
                ax.annotate(f"{h}/{n}", (xi, h / n), textcoords="offset points", xytext=(0, 6), ha="center",
                            fontsize=6, color=line.get_color())
        if logx:
            ax.set_xscale("log")
        ax.set(xlabel=_K2_LABEL, ylim=(-0.08, 1.15))
        if j % cols == 0:
            ax.set_ylabel("held (lift and hold)\n[fraction of runs]")
        ax.set_title(obj, fontsize=8)
        ax.grid(alpha=0.3)
        if by and j == cols - 1 or by and len(panels) < cols and j == len(panels) - 1:
            _legend(ax, "")  # the series are the same in every panel: one legend, beside the top row
    _title(fig, "grasps held vs k2, one panel per object (labels: held / runs executed with physics)", ident)
    fig.tight_layout()
    return fig


def slice_table(ok: pd.DataFrame) -> pd.DataFrame:
    """Long form of the slices' columns (``slices.z<z>.iou_vs_exact``): one row per run and slice,
    with the run's object, n and noise, ``z_mm`` and ``iou_vs_exact``."""
    cols = [c for c in ok.columns if c.startswith("slices.z") and c.endswith(".iou_vs_exact")]
    keep = [k for k in ("object", "n", "noise") if k in ok.columns]
    parts = []
    for c in cols:
        z = float(c[len("slices.z"):-len(".iou_vs_exact")])
        part = ok[keep].copy()
        part["z_mm"], part["iou_vs_exact"] = z, _value(ok[c])
        parts.append(part)
    if not parts:
        return pd.DataFrame(columns=[*keep, "z_mm", "iou_vs_exact"])
    out = pd.concat(parts, ignore_index=True)
    return out[np.isfinite(out["iou_vs_exact"].to_numpy(float))]


def _slice_figure(plt, ok: pd.DataFrame, ident: str):
    """Slice IoU (against its exact-cone slice) vs height, or None without slices."""
    t = slice_table(ok)
    if not len(t):
        return None
    by = [k for k in ("object", "n", "noise") if k in t.columns and t[k].nunique() > 1] or \
        [k for k in ("object",) if k in t.columns]
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    series, by = _series(t, "z_mm", "iou_vs_exact", by)
    _draw(ax, series, "slice height z [mm]", "IoU vs the exact-cone slice [–]", by, logx=False)
    _title(ax, "each slice against its own exact-cone reference (mean ± std over the other keys)", ident)
    fig.tight_layout()
    return fig


def views_table(ok: pd.DataFrame) -> pd.DataFrame:
    """One row per run: ``policy`` (nbv where the run has ``nbv.views_taken``, else uniform), ``noise``,
    ``views`` (taken), ``J_regret`` and ``theta_err_deg`` (NaN where the run had no truth)."""
    nb = ok["nbv.views_taken"] if "nbv.views_taken" in ok.columns else pd.Series(np.nan, index=ok.index)
    views = ok["views.taken"] if "views.taken" in ok.columns else ok.get("n", pd.Series(np.nan, index=ok.index))
    col = lambda c: _value(ok[c]) if c in ok.columns else np.full(len(ok), np.nan)  # noqa: E731
    return pd.DataFrame({"policy": np.where(np.isfinite(_num(nb)), "nbv", "uniform"),
                         "noise": ok["noise"].astype(str).to_numpy() if "noise" in ok.columns else "",
                         "views": _num(views), "J_regret": col("metrics.J_regret"),
                         "theta_err_deg": col("metrics.grasp_theta_error_deg")}, index=ok.index)


def _views_figure(plt, ok: pd.DataFrame, ident: str):
    """J-regret and grasp-angle error vs the views taken, nbv against uniform (every run a point; the
    uniform runs' median per n joined by a line, nbv's median as a star), or None unless both ran."""
    t = views_table(ok)
    t = t[np.isfinite(t["views"]) & np.isfinite(t["J_regret"])]
    if set(t["policy"]) != {"nbv", "uniform"}:
        return None
    noises = sorted(t["noise"].unique())
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 3.8), squeeze=False)
    for ax, y, label in zip(axes[0], ("J_regret", "theta_err_deg"),
                            ("J-regret [–] (true J: chosen − optimum)", "grasp angle error [deg]")):
        for k, noise in enumerate(noises):
            for policy, c in (("uniform", "C0"), ("nbv", "C3")):
                g = t[(t["policy"] == policy) & (t["noise"] == noise) & np.isfinite(t[y])]
                if not len(g):
                    continue
                name = f"{policy}" + (f" / {noise}" if len(noises) > 1 else "")
                mk = "os^v"[k % 4]
                ax.scatter(g["views"], g[y], s=12, alpha=0.35, color=c, marker=mk, lw=0)
                if policy == "uniform":
                    m = g.groupby("views")[y].median()
                    ax.plot(m.index, m.to_numpy(), color=c, marker=mk, ls="-" if k == 0 else "--", lw=1.2,
                            label=f"{name}: median per n")
                else:
                    ax.scatter([g["views"].median()], [g[y].median()], s=140, color=c, marker="*P"[k % 2],
                               edgecolor="k", lw=0.6, zorder=5, label=f"{name}: median ({len(g)} runs)")
        # the errors span decades (a settled grasp ~1e-3, a wrong corner ~0.1): linear near 0, log above
        ax.set_yscale("symlog", linthresh=1e-3 if y == "J_regret" else 0.1)
        ax.set(xlabel="views taken", ylabel=label)
        ax.grid(alpha=0.3)
    _legend(axes[0][1], "policy / noise" if len(noises) > 1 else "policy")
    _title(fig, "views taken vs grasp error: capture.policy=nbv against uniform (every run a point)", ident)
    fig.tight_layout()
    return fig


def _one_value(df: pd.DataFrame, ok: pd.DataFrame, key: str) -> str:
    """Why a plot over ``key`` is left out: it takes one value, or only among the runs that ended ok (a
    sweep whose every run failed had read "k2 takes one value" with k2 swept over two)."""
    if not len(ok):
        return "no run ended ok"
    if _varies(df, key):
        return f"{key} takes one value among the {len(ok)} run{'s' if len(ok) > 1 else ''} that ended ok"
    return f"{key} takes one value"


def make_figures(df: pd.DataFrame, name: str | None = None) -> tuple[dict, list[str]]:
    """({name: matplotlib Figure}, [why a plot was left out]) of the plots the sweep's swept keys allow;
    ``name``: the sweep's, for the titles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = df[df["status"] == OK]
    ident = sweep_identity(df, name)
    figs: dict = {}
    skipped: list[str] = []
    have = [c for c in ("metrics.iou", "metrics.hausdorff_mm") if c in ok.columns and ok[c].notna().any()]
    if not _varies(ok, "n"):
        skipped.append(f"iou_hausdorff_vs_n: {_one_value(df, ok, 'n')}")
    elif not have:
        skipped.append("iou_hausdorff_vs_n: no run knows its truth (metrics.iou)")
    else:
        fig, axes = plt.subplots(1, len(have), figsize=(5.2 * len(have) + 1.5, 3.6), squeeze=False)
        labels = {"metrics.iou": "IoU vs truth [–]", "metrics.hausdorff_mm": "Hausdorff distance vs truth [mm]"}
        ns = np.unique(_num(ok["n"])[np.isfinite(_num(ok["n"]))])
        for i, (ax, col) in enumerate(zip(axes[0], have)):
            series, by = _series(ok, "n", col, ["object", "noise"])
            _draw(ax, series, "n [views]", labels[col], by, logx=False, legend=i == len(have) - 1)
            if len(ns) <= 12:
                ax.set_xticks(ns)
        _title(fig, "hull accuracy vs number of views (mean ± std over the other keys)", ident)
        fig.tight_layout()
        figs["iou_hausdorff_vs_n"] = fig

    k2_varies = _varies(ok, "k2")
    logx = k2_varies and _logx(_num(ok["k2"]))
    by_k2 = ["object", "noise"] if "noise" in swept_keys(df) else ["object"]
    for plot, col in (("j_regret_vs_k2", "metrics.J_regret"), ("grasp_theta_vs_k2", "grasp.theta_deg")):
        if not k2_varies:
            skipped.append(f"{plot}: {_one_value(df, ok, 'k2')}")
        elif col not in ok.columns or not ok[col].notna().any():
            skipped.append(f"{plot}: no run has {col}")
        elif plot == "grasp_theta_vs_k2":
            figs[plot] = _theta_figure(plt, ok, by_k2, logx, ident)
        else:
            fig, ax = plt.subplots(figsize=(6.4, 3.8))
            series, by = _series(ok, "k2", col, by_k2)
            _draw(ax, series, _K2_LABEL, "J-regret [–] (true J: chosen − optimum)", by, logx)
            _title(ax, "J-regret vs k2 (mean ± std over the other keys)", ident)
            figs[plot] = fig
    slice_fig = _slice_figure(plt, ok, ident)
    if slice_fig is not None:  # only a sweep with views at several heights has slices: not worth a line otherwise
        figs["slice_iou_vs_height"] = slice_fig
    views_fig = _views_figure(plt, ok, ident)
    if views_fig is not None:  # only a sweep over capture.policy has both: not worth a line otherwise
        figs["views_vs_regret"] = views_fig
    sim = ok[ok["execute.simulated"].fillna(False).astype(bool)] if "execute.simulated" in ok.columns else ok.iloc[:0]
    if not k2_varies:
        skipped.append(f"success_vs_k2: {_one_value(df, ok, 'k2')}")
    elif not len(sim) or "execute.success" not in sim.columns:
        skipped.append("success_vs_k2: no run executed with physics (execute=mujoco)")
    else:
        by = [k for k in ("execute.friction", "noise") if k in swept_keys(df)]
        figs["success_vs_k2"] = _success_figure(plt, sim, by, logx, ident)
    return figs, skipped


def make_plots(df: pd.DataFrame, name: str | None = None) -> tuple[dict[str, bytes], list[str]]:
    """({name: PNG bytes}, [why a plot was left out]) of the plots the sweep's swept keys allow."""
    from softgrasp.viz.plots import figure_png

    figs, skipped = make_figures(df, name)
    return {k: figure_png(f) for k, f in figs.items()}, skipped


# ------------------------------------------------------------------------------ command
def build_report(sweep_dir: str | Path, out=None, err=None) -> dict:
    """Table, summary, plots and report.rrd of one sweep folder; returns what was written.

    ``out`` / ``err``: where the summary and the warnings go (default: stdout / stderr).

    Raises:
        InputError: the folder is not a sweep, or no run of it has finished.
    """
    from softgrasp.io.atomic import write_bytes
    from softgrasp.viz.recording import log_report

    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    sweep_dir = Path(sweep_dir)
    df = collect(sweep_dir)
    counts = status_counts(df)
    done = len(df) - counts.get(MISSING, 0) - counts.get(NOT_STARTED, 0)
    if done == 0:
        raise InputError(sweep_dir, f"no run of this sweep has finished: {len(df)} jobs, "
                         + ", ".join(f"{n} {s}" for s, n in counts.items()))
    pq, csv = write_summary(sweep_dir, df)
    problems = df.attrs.get("problems", [])
    for problem in problems:  # a damaged .hydra/overrides.yaml: its own warning, naming the file
        print(f"softgrasp: warning: {problem}", file=err)
    # every run that did not end (ok or failed): cut by a signal, killed, never begun, unreadable
    explained = {p.split(": unreadable", 1)[0] for p in problems}
    rest = df[[not (isinstance(j, str) and str(sweep_dir / j / ".hydra" / "overrides.yaml") in explained)
               for j in df["job"]]]
    unfinished = {s: n for s, n in status_counts(rest).items() if s in (INTERRUPTED, MISSING, NOT_STARTED, CORRUPT)}
    if unfinished:
        jobs = rest[rest["status"].isin(list(unfinished))]["job"].dropna().astype(str).tolist()
        listed = f" (job folders {', '.join(jobs[:8])}{', ...' if len(jobs) > 8 else ''})" if jobs else ""
        print(f"softgrasp: warning: {sweep_dir}: half-written sweep: "
              + ", ".join(f"{n} of {len(df)} runs {s}" for s, n in unfinished.items()) + listed
              + "; the summary covers the finished runs", file=err)
    head = (f"sweep {sweep_dir}: {len(df)} runs: " + ", ".join(f"{n} {s}" for s, n in counts.items())
            + f"; swept: {', '.join(swept_keys(df)) or 'nothing'}")
    text = head + "\n" + grasp_line(df) + "\n\n" + grouped_summary(df)
    print(text, file=out)
    pngs, skipped = make_plots(df, f"{sweep_dir.parent.name}/{sweep_dir.name}")
    for name in PLOT_NAMES:  # a plot this sweep no longer allows must not linger from an older report
        stale = sweep_dir / f"{name}.png"
        if name not in pngs and stale.is_file():
            stale.unlink()
    for name, data in pngs.items():
        write_bytes(sweep_dir / f"{name}.png", data)
    rrd = sweep_dir / "report.rrd"
    log_report(rrd, pngs, text, recording_id=uuid.uuid4().hex)
    print(f"\nsoftgrasp: wrote {pq.name}, {csv.name}, "
          + "".join(f"{n}.png, " for n in pngs) + f"{rrd.name} in {sweep_dir}", file=out)
    for why in skipped:
        print(f"softgrasp: no plot {why}", file=out)
    return {"table": df, "summary": pq, "csv": csv, "plots": [sweep_dir / f"{n}.png" for n in pngs],
            "rrd": rrd, "text": text}


def main(argv: list[str]) -> int:
    argv = list(argv)
    if argv and argv[0] in ("-h", "--help"):
        print(HELP)
        return 0
    if len(argv) != 1:
        print(f"softgrasp: error: {USAGE}", file=sys.stderr)
        return 2
    try:
        build_report(argv[0])
    except SoftgraspError as e:
        print(f"softgrasp: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"softgrasp: error: {argv[0]}: {e.strerror or e}", file=sys.stderr)
        return 2
    return 0
