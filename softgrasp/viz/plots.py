"""PNG plots: one run's h(θ), J(θ) and grasp plane (hull, truth, grasp); a calibration's report.

Every run plot's title names the run (object, views, noise or dataset, k1/k2) and what came of it
(IoU vs the truth and vs the exact-cone hull, held / slipped / dry run): a PNG copied out of its run
folder still says what it shows.  The ``*_figure`` functions return the matplotlib Figure (the
tests read titles, labels and artists off it); ``run_plots`` / ``plot_run`` write the PNGs.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from softgrasp.io.atomic import write_bytes  # noqa: E402

__all__ = ["RunInfo", "plot_run", "run_plots", "run_figures", "h_figure", "J_figure", "plane_figure",
           "corner_windows", "outcome_words", "figure_png", "calibration_plot", "LEGEND_OUTSIDE"]

#: a legend beside the axes, never over the data
LEGEND_OUTSIDE = dict(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
_CORNER_COLOR, _CHOSEN_COLOR = "tab:orange", "tab:green"


#: room (inches: left, bottom, right, top) added around a figure drawn once (:func:`figure_png`): the run
#: plots' legends stand beside the axes and their labels below, outside the figure's own size
_GROW_IN = (1.0, 1.0, 4.0, 1.0)


def figure_png(fig, dpi: int = 110) -> bytes:
    """``fig`` as PNG bytes at ``dpi``, cropped to what it draws plus savefig's pad, as
    ``savefig(bbox_inches="tight")`` gives it; the figure is closed.

    savefig's tight box draws the figure twice, and lays out every text twice (its second renderer has
    another size, so matplotlib's text-metrics cache misses): half a run's plotting time.  Here, when the
    figure holds nothing but axes (their legends, titles and labels move with them), it is grown by
    ``_GROW_IN`` around the axes as they stand, drawn once, and the tight box cut out of the pixels.  The
    image is savefig's to within the half pixel its box is rounded to; a figure with figure-level
    artists, or whose content reaches beyond the room added, goes through savefig itself."""
    try:
        data = _drawn_once(fig, dpi)
        if data is None:
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
            data = buf.getvalue()
    finally:
        plt.close(fig)
    return data


def _drawn_once(fig, dpi: int) -> bytes | None:
    """:func:`figure_png`'s one draw, or None where it does not apply: a figure with figure-level artists is
    left unchanged; one whose content reaches beyond the room added has been grown, with its axes where
    they stood in inches, so savefig's tight box of it is still the original's."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image
    from PIL.PngImagePlugin import PngInfo

    if fig.texts or fig.legends or fig.images or fig.patches or fig.lines or fig.subfigs or \
            fig.get_layout_engine() is not None:
        return None
    left, bottom, right, top = _GROW_IN
    W, H = (float(v) for v in fig.get_size_inches())
    W2, H2 = W + left + right, H + bottom + top
    for ax in fig.axes:  # the same place and size in inches in the larger figure
        p = ax.get_position(original=True)
        ax.set_position([(p.x0 * W + left) / W2, (p.y0 * H + bottom) / H2, p.width * W / W2, p.height * H / H2],
                        which="both")
    fig.set_size_inches(W2, H2)
    fig.set_dpi(dpi)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    box = fig.get_tightbbox(canvas.get_renderer()).padded(float(matplotlib.rcParams["savefig.pad_inches"]))
    if box.x0 < 0 or box.y0 < 0 or box.x1 > W2 or box.y1 > H2:
        return None  # it reaches beyond the room added: savefig's canvas grows to it
    rgba = np.asarray(canvas.buffer_rgba())
    h = rgba.shape[0]
    x0, x1 = int(round(box.x0 * dpi)), int(round(box.x1 * dpi))
    y0, y1 = h - int(round(box.y1 * dpi)), h - int(round(box.y0 * dpi))  # pixel rows run down
    info = PngInfo()
    info.add_text("Software", f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/")
    out = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgba[y0:y1, x0:x1])).save(out, format="png", dpi=(dpi, dpi), pnginfo=info)
    return out.getvalue()


def outcome_words(outcome: dict | None) -> str | None:
    """What the execution did, in a few words: held (lift, slip) / slipped / collided / dry run (the
    words of softgrasp.sweeps.summary.grasp_outcome)."""
    from softgrasp.sweeps.outcome import COLLIDED, NOT_EXECUTED, grasp_outcome

    if not outcome:
        return None
    kind = grasp_outcome(outcome)
    if kind == NOT_EXECUTED:
        return "dry run: plan feasible" if outcome.get("success") else "dry run: plan NOT feasible"
    lift, slip = outcome.get("lift_mm"), outcome.get("slip_mm")
    how = ", ".join(s for s in ((f"lift {lift:.0f} mm" if lift is not None else ""),
                                (f"slip {slip:.1f} mm" if slip is not None else "")) if s)
    how = f" ({how})" if how else ""
    return ("collided on the approach" if kind == COLLIDED else kind) + how


@dataclass
class RunInfo:
    """What a plot's title says about the run; any field may be unknown (None)."""

    object: str = "unknown object"
    n: int | None = None  # views used
    n_asked: int | None = None
    source: str | None = None  # "noise=paper" or "dataset my_tri"
    k1: float | None = None
    k2: float | None = None
    iou: float | None = None  # vs the truth
    iou_vs_exact: float | None = None  # vs the exact-cone hull
    outcome: str | None = None  # outcome_words(...)

    def identity(self) -> str:
        n = None if self.n is None else (f"n = {self.n}" if self.n_asked in (None, self.n)
                                         else f"n = {self.n} of {self.n_asked} views used")
        k = ", ".join(f"{name} = {v:g}" for name, v in (("k1", self.k1), ("k2", self.k2)) if v is not None)
        return ", ".join(s for s in (self.object, n, self.source, k) if s)

    def result(self) -> str:
        iou = "; ".join(f"IoU {v:.3f} vs {ref}" for v, ref in ((self.iou, "truth"), (self.iou_vs_exact, "exact cones"))
                        if v is not None)
        return " · ".join(s for s in (iou, self.outcome) if s)

    def title(self, what: str) -> str:
        return "\n".join(s for s in (f"{what}: {self.identity()}", self.result()) if s)


# ------------------------------------------------------------------------------ a run's plots
def _noise_name(ctx) -> str | None:
    """The run's noise preset: a sibling of the capture node in the run's config (ctx.capture)."""
    from omegaconf import DictConfig, OmegaConf

    node = getattr(ctx, "capture", None)
    if not isinstance(node, DictConfig):
        return None
    name = OmegaConf.select(node._get_root(), "noise.name", default=None)
    return None if name is None else str(name)


def _info(x, ctx, g) -> RunInfo:
    from softgrasp.stages.base import upstream
    from softgrasp.stages.capture import Views
    from softgrasp.stages.cones import Silhouettes
    from softgrasp.stages.evaluate import Metrics
    from softgrasp.stages.execute.plan import Execution

    sil, views = upstream(x, Silhouettes), upstream(x, Views)
    met, ex = upstream(x, Metrics), upstream(x, Execution)
    dataset = (sil.dataset if sil is not None else None) or (views.dataset if views is not None else None)
    noise = _noise_name(ctx)
    vals = met.values if met is not None else {}
    crit = g.criterion
    return RunInfo(object=ctx.truth.name if ctx.truth is not None else (dataset or "unknown object"),
                   n=None if sil is None else len(sil.used),
                   n_asked=views.n_asked if views is not None else (None if sil is None else sil.n_captured),
                   source=(f"dataset {dataset}" if dataset else "the exact shape, no views" if sil is None and views is None
                           else None if noise is None else f"noise={noise}"),
                   k1=None if crit is None else float(crit.k1), k2=None if crit is None else float(crit.k2),
                   iou=vals.get("iou"), iou_vs_exact=vals.get("iou_vs_exact"),
                   outcome=outcome_words(ex.outcome if ex is not None else None))


def plot_run(out_dir: Path, x, ctx, info: RunInfo | None = None) -> dict[str, bytes]:
    """The run's plots from its last result ``x`` (whatever the last stage gave; the grasp, the
    silhouettes, the metrics and the execution are found up its chain), written into ``out_dir``;
    {} when no grasp was chosen.  ``info``: the title's run identity (default: read off the chain
    and ``ctx``)."""
    from softgrasp.stages.base import upstream
    from softgrasp.stages.evaluate import Metrics
    from softgrasp.stages.grasp_score import Grasp

    g = upstream(x, Grasp)
    if g is None:
        return {}
    e, met = g.edges, upstream(x, Metrics)
    truth = (met.truth_mm if met is not None and met.truth_mm is not None
             else None if ctx.truth is None else np.asarray(ctx.truth.polygon, float))
    return run_plots(out_dir, np.rad2deg(g.h_theta_rad), g.h_mm, g.choice, np.asarray(e.hull.vertices),
                     np.asarray(e.is_real), truth, real_points=np.asarray(e.real_points, float),
                     exact_hull=None if met is None else met.exact_hull_mm,
                     info=info if info is not None else _info(x, ctx, g))


def run_figures(theta_deg: np.ndarray, h_mm: np.ndarray, grasp, vertices: np.ndarray, is_real: np.ndarray,
                truth: np.ndarray | None, real_points: np.ndarray | None = None,
                exact_hull: np.ndarray | None = None, info: RunInfo | None = None) -> dict:
    """{"h_theta", "J_theta", "plane": Figure} of one run (see the ``*_figure`` functions)."""
    info = info or RunInfo()
    return {"h_theta": h_figure(theta_deg, h_mm, grasp, info),
            "J_theta": J_figure(grasp, vertices, is_real, real_points, info),
            "plane": plane_figure(grasp, vertices, is_real, truth, real_points, exact_hull, info)}


def run_plots(out_dir: Path, theta_deg: np.ndarray, h_mm: np.ndarray, grasp, vertices: np.ndarray,
              is_real: np.ndarray, truth: np.ndarray | None, real_points: np.ndarray | None = None,
              exact_hull: np.ndarray | None = None, info: RunInfo | None = None) -> dict[str, bytes]:
    """Write h_theta.png, J_theta.png and plane.png into out_dir; return their bytes by name."""
    figs = run_figures(theta_deg, h_mm, grasp, vertices, is_real, truth, real_points, exact_hull, info)
    out = {name: figure_png(fig) for name, fig in figs.items()}
    for name, data in out.items():
        write_bytes(Path(out_dir) / f"{name}.png", data)
    return out


def _real_points(vertices: np.ndarray, is_real: np.ndarray, real_points: np.ndarray | None) -> np.ndarray:
    """One point per real corner: the edge filter's (a noisy corner is several hull vertices, all flagged
    real, but one corner); without them every real vertex is its own corner."""
    if real_points is not None:
        return np.asarray(real_points, float).reshape(-1, 2)
    return np.asarray(vertices, float)[np.asarray(is_real, bool)].reshape(-1, 2)


def corner_windows(vertices: np.ndarray, is_real: np.ndarray, real_points: np.ndarray | None,
                   centroid: np.ndarray) -> list[tuple[float, float]]:
    """[(lo, hi)] line directions (deg, [0, 180), lo ≤ hi, hi may pass 180) through ``centroid`` that meet
    each real corner: the hull vertices of one corner (each flagged real vertex goes to its nearest
    corner point) span a small arc of directions; a corner of one vertex gives lo = hi."""
    V = np.asarray(vertices, float)
    real = np.flatnonzero(np.asarray(is_real, bool))
    pts = _real_points(V, is_real, real_points)
    if not len(real) or not len(pts):
        return []
    owner = np.argmin(np.linalg.norm(V[real, None, :] - pts[None], axis=2), axis=1)
    p = np.asarray(centroid, float)
    out = []
    for k in range(len(pts)):
        members = np.vstack([V[real[owner == k]], pts[k:k + 1]])
        a = np.rad2deg(np.arctan2(members[:, 1] - p[1], members[:, 0] - p[0])) % 180.0
        ref = a[-1]  # unwrap around the corner point's own direction
        rel = (a - ref + 90.0) % 180.0 - 90.0
        out.append((float((ref + rel.min()) % 180.0), float((ref + rel.min()) % 180.0 + np.ptp(rel))))
    return sorted(out)


def _in_windows(phi: np.ndarray, windows: list[tuple[float, float]], eps: float = 1e-9) -> np.ndarray:
    m = np.zeros(len(phi), bool)
    for lo, hi in windows:
        rel = (phi - lo) % 180.0
        m |= (rel <= hi - lo + eps) | (rel >= 180.0 - eps)
    return m


def h_figure(theta_deg: np.ndarray, h_mm: np.ndarray, grasp, info: RunInfo | None = None):
    """h(θ) about the centroid, the chosen closing line's two directions marked."""
    info = info or RunInfo()
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(theta_deg, h_mm, color="tab:red", lw=1.2, label="h(θ): centroid to hull boundary")
    for i, t in enumerate((grasp.theta_deg, grasp.theta_deg + 180.0)):
        ax.axvline(t % 360.0, color=_CHOSEN_COLOR, ls="--", lw=1.2,
                   label=f"chosen closing line θ = {grasp.theta_deg:.1f}° (and + 180°)" if i == 0 else None)
    ax.set(xlabel="θ [deg, CCW from +x]", ylabel="h(θ) [mm]", xlim=(0, 360))
    ax.set_xticks(np.arange(0, 361, 45))
    ax.set_title(info.title("polar form h(θ) of the hull"), fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, **LEGEND_OUTSIDE)
    return fig


def J_figure(grasp, vertices: np.ndarray, is_real: np.ndarray, real_points: np.ndarray | None = None,
             info: RunInfo | None = None):
    """J(θ) over the closing lines, the chosen θ marked.

    J drops sharply where the line meets a real corner (the finger envelops it: α is the angle left
    outside the corner's normal interval, 0 when the chord lies inside it).  With noise a corner is
    a cluster of hull vertices a fraction of a degree wide, so on the θ axis the drop is a thin
    spike: those lines are drawn apart (orange, their span shaded), not joined into the curve.
    """
    info = info or RunInfo()
    phi, J = np.asarray(grasp.curve_phi_deg, float), np.asarray(grasp.curve_J, float)
    windows = corner_windows(vertices, is_real, real_points, grasp.centroid)
    corner = _in_windows(phi, windows)
    fig, ax = plt.subplots(figsize=(6, 3.2))
    line = np.where(corner, np.nan, J)  # the curve is broken, not bridged, across a corner's lines
    ax.plot(phi, line, color="tab:blue", lw=1.2, label="J: contacts on faces")
    for i, (lo, hi) in enumerate(windows):
        mid, w = 0.5 * (lo + hi), max(hi - lo, 0.8)  # a span too narrow to see is drawn 0.8° wide
        for shift in (0.0, -180.0):
            ax.axvspan(mid + shift - w / 2, mid + shift + w / 2, color=_CORNER_COLOR, alpha=0.18, lw=0,
                       label="θ where the line meets a real corner" if i == 0 and shift == 0.0 else None)
    if corner.any():
        ax.plot(phi[corner], J[corner], ".", color=_CORNER_COLOR, ms=4,
                label="J: a contact on a real corner (α drops)")
    ax.axvline(grasp.theta_deg, color=_CHOSEN_COLOR, ls="--", lw=1)
    ax.plot([grasp.theta_deg], [grasp.J], "*", color=_CHOSEN_COLOR, ms=12, mec="black", mew=0.6,
            label=f"chosen θ = {grasp.theta_deg:.1f}°, J = {grasp.J:.3f}")
    scale = float(getattr(grasp, "scale_mm", 1.0))
    ylabel = (f"J [–]  (d in units of R = {scale:.1f} mm, α in deg)" if scale != 1.0
              else "J  (d in mm, α in deg)")
    ax.set(xlabel="closing line θ [deg, CCW from +x]", ylabel=ylabel, xlim=(0, 180))
    ax.set_xticks(np.arange(0, 181, 30))
    ax.set_title(info.title("J(θ) = k1·d + k2·α"), fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, **LEGEND_OUTSIDE)
    return fig


def plane_figure(grasp, vertices: np.ndarray, is_real: np.ndarray, truth: np.ndarray | None,
                 real_points: np.ndarray | None = None, exact_hull: np.ndarray | None = None,
                 info: RunInfo | None = None):
    """The grasp plane: truth, exact-cone hull, visual hull, real corners (one ring each), fake
    vertices, the centroid and the chosen grasp; framed on the hull, the legend beside it."""
    info = info or RunInfo()
    V, real = np.asarray(vertices, float), np.asarray(is_real, bool)
    corners = _real_points(V, real, real_points)
    fig, ax = plt.subplots(figsize=(6.4, 5))

    def ring(P, **kw):
        P = np.asarray(P, float)
        p = np.vstack([P, P[:1]])
        ax.plot(p[:, 0], p[:, 1], **kw)

    if truth is not None:
        ring(truth, color="tab:green", lw=1.6, label="true cross-section")
    ring(V, color="tab:red", lw=1.1, label=f"visual hull ({len(V)} vertices)")
    if exact_hull is not None and len(exact_hull) >= 3:  # over the hull: the two nearly coincide
        ring(exact_hull, color="tab:purple", lw=1, ls=(0, (3, 3)), label="exact-cone hull (the method's limit)")
    ax.plot(V[~real, 0], V[~real, 1], "o", color="0.6", mec="0.1", mew=0.7, ms=5, ls="none",
            label=f"fake vertex ({int((~real).sum())})")
    ax.plot(corners[:, 0], corners[:, 1], "o", color=_CORNER_COLOR, mfc="none", mew=1.8, ms=10, ls="none",
            label=f"real corner ({len(corners)})")
    c = np.asarray(grasp.contacts, float)
    ax.plot(c[:, 0], c[:, 1], "-o", color="black", lw=2, ms=5,
            label=f"grasp θ = {grasp.theta_deg:.1f}°, d = {grasp.d_mm:.1f} mm, α = {grasp.alpha_deg:.1f}°"
                  + (f" ({'–'.join(grasp.contact_kinds)})" if getattr(grasp, "contact_kinds", None) else ""))
    if getattr(grasp, "centroid", None) is not None:
        ax.plot(*np.asarray(grasp.centroid, float), "+", color="black", ms=9, ls="none", label="centroid p_g")
    ax.set_aspect("equal")
    ax.margins(0.08)
    ax.set(xlabel="x [mm] (world)", ylabel="y [mm] (world)")
    ax.set_title(info.title("grasp plane"), fontsize=8)
    ax.grid(alpha=0.2)
    ax.legend(fontsize=7, **LEGEND_OUTSIDE)
    return fig


def calibration_plot(path: Path, per_image_rms_px: dict[str, float], rejected: list[str],
                     profile: list[tuple[float, float]], xi: float, xi_bounds: tuple[float, float],
                     support: tuple[float, float], rms_px: float) -> bytes:
    """Write a calibration's report PNG at ``path``; return its bytes.

    Left: each used image's RMS reprojection error (px), the rejected images named
    below.  Right: the fit's RMS (px) along the profile of ξ, the supported range
    shaded, the mirror's bounds dashed and the chosen ξ marked.
    """
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(10, 3.4), gridspec_kw={"width_ratios": [1.2, 1]})
    names = list(per_image_rms_px)
    a0.bar(range(len(names)), [per_image_rms_px[k] for k in names], color="tab:blue")
    a0.axhline(rms_px, color="k", lw=1, ls="--", label=f"all corners {rms_px:.3f} px")
    a0.set_xticks(range(len(names)), [Path(k).stem for k in names], rotation=60, ha="right", fontsize=7)
    a0.set(ylabel="RMS reprojection error [px]", title="per image")
    if rejected:
        a0.set_xlabel("rejected: " + ", ".join(Path(r).name for r in rejected), fontsize=7)
    a0.legend(loc="best", fontsize=8)
    lo_b, hi_b = xi_bounds
    if profile:
        x, y = np.array(profile, float).T
        a1.plot(x, y, ".-", color="tab:red", ms=3, lw=1)
        pad = 0.15 * max(x.max() - x.min(), 0.02)
        a1.set_xlim(min(x.min(), xi) - pad, max(x.max(), xi) + pad)
    a1.axvspan(*support, color="tab:green", alpha=0.15, label=f"supported {support[0]:.2f}–{support[1]:.2f}")
    for b in sorted({lo_b, hi_b}):
        a1.axvline(b, color="grey", ls="--", lw=1)
    a1.axvline(xi, color="tab:green", lw=1.5, label=f"ξ = {xi:.3f}" + (" (on a bound)" if xi in (lo_b, hi_b) else ""))
    bounds = f"ξ = {lo_b:g}" if lo_b == hi_b else f"{lo_b:g} ≤ ξ ≤ {hi_b:g}"
    a1.set(xlabel=f"ξ (dashed: the mirror's bounds, {bounds})", ylabel="RMS [px], ξ held",
           title="profile of the fit along ξ")
    a1.legend(loc="best", fontsize=8)
    a1.grid(alpha=0.3)
    fig.tight_layout()
    png = figure_png(fig)
    write_bytes(Path(path), png)
    return png
