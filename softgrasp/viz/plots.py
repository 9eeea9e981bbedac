"""PNG plots: one run's h(θ), J(θ) and grasp plane (hull, truth, grasp); a calibration's report."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from softgrasp.io.atomic import write_bytes  # noqa: E402

__all__ = ["plot_run", "run_plots", "figure_png", "calibration_plot"]


def figure_png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def plot_run(out_dir: Path, x, ctx) -> dict[str, bytes]:
    """The run's plots from its last result ``x`` (whatever the last stage gave; the grasp and the
    silhouettes are found up its chain), written into ``out_dir``; {} when no grasp was chosen."""
    from softgrasp.stages.base import upstream
    from softgrasp.stages.cones import Silhouettes
    from softgrasp.stages.grasp_score import Grasp

    g = upstream(x, Grasp)
    if g is None:
        return {}
    sil = upstream(x, Silhouettes)
    cams = np.array([] if sil is None else [v.pose.as_tuple()[:2] for v in sil.used]).reshape(-1, 2)
    e = g.edges
    truth = None if ctx.truth is None else np.asarray(ctx.truth.polygon, float)
    return run_plots(out_dir, np.rad2deg(g.h_theta_rad), g.h_mm, g.choice, np.asarray(e.hull.vertices),
                     np.asarray(e.is_real), truth, cams)


def run_plots(out_dir: Path, theta_deg: np.ndarray, h_mm: np.ndarray, grasp, vertices: np.ndarray,
              is_real: np.ndarray, truth: np.ndarray | None, cameras: np.ndarray) -> dict[str, bytes]:
    """Write h_theta.png, J_theta.png and plane.png into out_dir; return their bytes by name."""
    out: dict[str, bytes] = {}
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot(theta_deg, h_mm, color="tab:red")
    ax.set(xlabel="θ [deg, CCW from +x]", ylabel="h(θ) [mm]", title="polar form of the hull about p_g")
    ax.grid(alpha=0.3)
    out["h_theta"] = figure_png(fig)

    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot(grasp.curve_phi_deg, grasp.curve_J, color="tab:blue", lw=1)
    ax.axvline(grasp.theta_deg, color="tab:green", ls="--", label=f"chosen {grasp.theta_deg:.1f}°")
    ax.set(xlabel="closing line θ [deg, CCW from +x]", ylabel="J", title="J(θ) = k1·d + k2·α")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    out["J_theta"] = figure_png(fig)

    fig, ax = plt.subplots(figsize=(5, 5))
    if truth is not None:
        t = np.vstack([truth, truth[:1]])
        ax.plot(t[:, 0], t[:, 1], color="tab:green", lw=1.5, label="true cross-section")
    v = np.vstack([vertices, vertices[:1]])
    ax.plot(v[:, 0], v[:, 1], color="tab:red", lw=1, label="visual hull")
    ax.plot(vertices[~is_real, 0], vertices[~is_real, 1], ".", color="grey", ms=3, label="fake vertex")
    ax.plot(vertices[is_real, 0], vertices[is_real, 1], "o", color="tab:orange", ms=6, mfc="none", label="real vertex")
    c = grasp.contacts
    ax.plot(c[:, 0], c[:, 1], "-o", color="black", lw=2, label=f"grasp θ={grasp.theta_deg:.1f}°")
    ax.set_aspect("equal")
    ax.set(xlabel="x [mm]", ylabel="y [mm]", title="grasp plane")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7)
    out["plane"] = figure_png(fig)

    for name, data in out.items():
        write_bytes(Path(out_dir) / f"{name}.png", data)
    return out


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
