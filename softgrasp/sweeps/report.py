"""``python -m softgrasp report <sweep folder>``: the sweep's table, grouped summary and plots.

Rebuilds ``summary.parquet`` / ``summary.csv`` from the job folders, prints the mean
and spread (std) of the main outcomes per swept key, writes the plots the swept keys
allow into the sweep folder and logs them, with the summary text, to ``report.rrd``:

    iou_hausdorff_vs_n.png   IoU and Hausdorff distance vs n, one line per object and noise
    j_regret_vs_k2.png       J-regret vs k2, per object (and noise)
    grasp_theta_vs_k2.png    the chosen grasp angle vs k2, per object (and noise)
    success_vs_k2.png        the success rate vs k2 (runs whose execute ran physics), per
                             object (and friction)

Each point is the mean over the runs that share it (seeds, other keys), the error bar
their standard deviation.  Bad input (no such folder, empty, not a sweep, no finished
run) is one line on stderr and exit 2.
"""

from __future__ import annotations

import sys
import uuid
from pathlib import Path

import numpy as np
import pandas as pd

from softgrasp.errors import InputError, SoftgraspError
from softgrasp.sweeps.summary import MISSING, NOT_STARTED, OK, collect, status_counts, swept_keys, write_summary

__all__ = ["main", "build_report", "PLOT_NAMES"]

USAGE = "usage: softgrasp report <sweep folder>   (the folder of a --multirun: multirun.yaml and one folder per job)"
PLOT_NAMES = ("iou_hausdorff_vs_n", "j_regret_vs_k2", "grasp_theta_vs_k2", "success_vs_k2")
# (column, header, format) of the grouped summary, when the column is in the table
_OUTCOMES = (("metrics.iou", "IoU", ".4f"), ("metrics.hausdorff_mm", "Hausdorff mm", ".3g"),
             ("metrics.J_regret", "J-regret", ".3g"), ("metrics.grasp_theta_error_deg", "θ error °", ".3g"),
             ("grasp.theta_deg", "θ °", ".4g"), ("execute.success", "success", ".2f"),
             ("timings_ms.total", "time s", ".3g"))


def _num(s: pd.Series) -> np.ndarray:
    return pd.to_numeric(s.astype(object).where(s.notna(), np.nan), errors="coerce").to_numpy(float)


def _mean_std(v: np.ndarray, fmt: str) -> str:
    v = v[np.isfinite(v)]
    if not len(v):
        return "-"
    if len(v) == 1:
        return format(float(v[0]), fmt)
    return f"{format(float(v.mean()), fmt)} ± {float(v.std(ddof=1)):.2g}"


def _outcome_columns(ok: pd.DataFrame) -> list[tuple[str, str, str]]:
    cols = [c for c in _OUTCOMES if c[0] in ok.columns and ok[c[0]].notna().any()]
    if "execute.simulated" in ok.columns and not ok["execute.simulated"].fillna(False).astype(bool).any():
        cols = [c for c in cols if c[0] != "execute.success"]  # a dry run's success is only feasibility
    return cols


def _value(v) -> np.ndarray:
    if v.dtype == bool or str(v.dtype) == "boolean":
        return v.astype(float).to_numpy(float, na_value=np.nan)
    return _num(v)


def grouped_summary(df: pd.DataFrame) -> str:
    """Per swept key: runs, ok, and mean ± std of the outcomes over the ok runs, as text."""
    ok = df[df["status"] == OK]
    cols = _outcome_columns(ok)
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
            for c, head, fmt in cols:
                row[head] = _mean_std(_value(gok[c]), fmt) if c != "timings_ms.total" else \
                    _mean_std(_num(gok[c]) / 1e3, fmt)
            rows.append(row)
        title = "whole sweep" if key is None else f"by {key}"
        blocks.append(f"{title}:\n" + pd.DataFrame(rows).to_string(index=False))
    if not keys:
        blocks.append("(no override takes more than one value: nothing to group by)")
    return "\n\n".join(blocks)


# ------------------------------------------------------------------------------ plots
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


def _draw(ax, series, xlabel: str, ylabel: str, by: list[str], logx: bool, runs: bool = False,
          legend: bool = True) -> None:
    """Mean ± std per x; with ``runs`` the individual runs as faint dots and the mean as a line."""
    for label, xs, m, s, rx, ry in series:
        if runs:
            (line,) = ax.plot(xs, m, marker="o", ms=4, lw=1.2, label=label or None)
            ax.plot(rx, ry, ".", color=line.get_color(), alpha=0.35, ms=5)
        else:
            ax.errorbar(xs, m, yerr=s, marker="o", ms=4, capsize=3, lw=1.2, label=label or None)
    if logx:
        ax.set_xscale("log")
    ax.set(xlabel=xlabel, ylabel=ylabel)
    ax.grid(alpha=0.3)
    if legend and any(lbl for lbl, *_ in series):
        ax.legend(title=" / ".join(by), fontsize=7, title_fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))


def _logx(xs: np.ndarray) -> bool:
    xs = xs[np.isfinite(xs)]
    return bool(len(xs) and xs.min() > 0 and xs.max() / xs.min() >= 10)


def make_plots(df: pd.DataFrame) -> tuple[dict[str, bytes], list[str]]:
    """({name: PNG bytes}, [why a plot was left out]) of the plots the sweep's swept keys allow."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from softgrasp.viz.plots import figure_png

    ok = df[df["status"] == OK]
    pngs: dict[str, bytes] = {}
    skipped: list[str] = []
    have = [c for c in ("metrics.iou", "metrics.hausdorff_mm") if c in ok.columns and ok[c].notna().any()]
    if not _varies(ok, "n"):
        skipped.append("iou_hausdorff_vs_n: n takes one value")
    elif not have:
        skipped.append("iou_hausdorff_vs_n: no run knows its truth (metrics.iou)")
    else:
        fig, axes = plt.subplots(1, len(have), figsize=(5.2 * len(have), 3.6), squeeze=False)
        labels = {"metrics.iou": "IoU vs truth", "metrics.hausdorff_mm": "Hausdorff vs truth [mm]"}
        ns = np.unique(_num(ok["n"])[np.isfinite(_num(ok["n"]))])
        for i, (ax, col) in enumerate(zip(axes[0], have)):
            series, by = _series(ok, "n", col, ["object", "noise"])
            _draw(ax, series, "n (views)", labels[col], by, logx=False, legend=i == len(have) - 1)
            if len(ns) <= 12:
                ax.set_xticks(ns)
        fig.suptitle("hull accuracy vs number of views (mean ± std over the other keys)", fontsize=9)
        pngs["iou_hausdorff_vs_n"] = figure_png(fig)

    k2_varies = _varies(ok, "k2")
    logx = k2_varies and _logx(_num(ok["k2"]))
    by_k2 = ["object", "noise"] if "noise" in swept_keys(df) else ["object"]
    for name, col, ylab in (("j_regret_vs_k2", "metrics.J_regret", "J-regret (true J: chosen − optimum)"),
                            ("grasp_theta_vs_k2", "grasp.theta_deg", "grasp angle θ [deg, CCW from +x]")):
        if not k2_varies:
            skipped.append(f"{name}: k2 takes one value")
        elif col not in ok.columns or not ok[col].notna().any():
            skipped.append(f"{name}: no run has {col}")
        else:
            fig, ax = plt.subplots(figsize=(5.2, 3.6))
            series, by = _series(ok, "k2", col, by_k2)
            _draw(ax, series, "k2 (weight of α)", ylab, by, logx, runs=name == "grasp_theta_vs_k2")
            ax.set_title("mean over runs (dots: each run)" if name == "grasp_theta_vs_k2"
                         else "mean ± std over the other keys", fontsize=9)
            pngs[name] = figure_png(fig)
    sim = ok[ok["execute.simulated"].fillna(False).astype(bool)] if "execute.simulated" in ok.columns else ok.iloc[:0]
    if not k2_varies:
        skipped.append("success_vs_k2: k2 takes one value")
    elif not len(sim) or "execute.success" not in sim.columns:
        skipped.append("success_vs_k2: no run executed with physics (execute=mujoco)")
    else:
        fig, ax = plt.subplots(figsize=(5.2, 3.6))
        by = ["object"] + [k for k in ("execute.friction", "noise") if k in swept_keys(df)]
        series, by = _series(sim, "k2", "execute.success", by)
        _draw(ax, series, "k2 (weight of α)", "success rate (lift and hold)", by, logx)
        ax.set_ylim(-0.05, 1.05)
        pngs["success_vs_k2"] = figure_png(fig)
    return pngs, skipped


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
    unfinished = {s: n for s, n in counts.items() if s in (MISSING, NOT_STARTED, "corrupt")}
    if unfinished:
        jobs = df[df["status"].isin(list(unfinished))]["job"].dropna().astype(str).tolist()
        listed = f" (job folders {', '.join(jobs[:8])}{', ...' if len(jobs) > 8 else ''})" if jobs else ""
        print(f"softgrasp: warning: {sweep_dir}: half-written sweep: "
              + ", ".join(f"{n} of {len(df)} runs {s}" for s, n in unfinished.items()) + listed
              + "; the summary covers the finished runs", file=err)
    head = (f"sweep {sweep_dir}: {len(df)} runs: " + ", ".join(f"{n} {s}" for s, n in counts.items())
            + f"; swept: {', '.join(swept_keys(df)) or 'nothing'}")
    text = head + "\n\n" + grouped_summary(df)
    print(text, file=out)
    pngs, skipped = make_plots(df)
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
        print(USAGE)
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
