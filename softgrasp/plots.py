"""PNG plots of one run: h(θ), J(θ) and the grasp plane (hull, truth, grasp)."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .atomic import write_bytes  # noqa: E402

__all__ = ["run_plots", "figure_png"]


def figure_png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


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
