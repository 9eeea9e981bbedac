"""figure_png (softgrasp/viz/plots.py): one draw cut to the tight box gives savefig(bbox_inches="tight")'s image;
figures it cannot take that way go through savefig itself."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from PIL import Image  # noqa: E402

from softgrasp.viz import plots  # noqa: E402


def _savefig_tight(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def _pixels(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGBA")).astype(int)


def _run_like(legend_anchor=(1.02, 1.0), suptitle: str | None = None):
    """A run plot's make-up: a titled axes, its labels below, a legend beside it outside the figure."""
    fig, ax = plt.subplots(figsize=(6, 3.2))
    th = np.linspace(0, 360, 361)
    ax.plot(th, 20 + 10 * np.abs(np.sin(np.deg2rad(th))), label="h(θ): centroid to hull boundary")
    ax.axvline(107, ls="--", color="tab:green", label="chosen closing line θ = 107.0° (and + 180°)")
    ax.set(xlabel="θ [deg, CCW from +x]", ylabel="h(θ) [mm]")
    ax.set_title("polar form h(θ): rect_prism, n = 36, noise=none\nIoU 0.956 vs truth", fontsize=8)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=legend_anchor, borderaxespad=0.0)
    if suptitle:
        fig.suptitle(suptitle)
    return fig


class _Chosen:
    """What h_figure reads of a grasp."""

    def __init__(self, theta_deg: float) -> None:
        self.theta_deg = theta_deg


def _two_of(make):
    return make(), make()


@pytest.mark.parametrize("make", [
    _run_like,
    lambda: plots.h_figure(np.linspace(0, 360, 90, endpoint=False), 20 + 5 * np.cos(np.linspace(0, 6, 90)),
                           _Chosen(107.0), plots.RunInfo(object="rect_prism", n=36)),
], ids=["run-like", "h_figure"])
def test_one_draw_gives_savefigs_tight_image(make):
    fig_a, fig_b = _two_of(make)
    ours, want = _pixels(plots.figure_png(fig_a)), _pixels(_savefig_tight(fig_b))
    assert abs(ours.shape[0] - want.shape[0]) <= 1 and abs(ours.shape[1] - want.shape[1]) <= 1
    # the same drawing at most half a pixel apart: blurred over a few pixels, the images agree (measured: at
    # most 63 levels at an edge; a line moved by 3° or a changed title differ by 120-195)
    h, w = min(ours.shape[0], want.shape[0]), min(ours.shape[1], want.shape[1])
    blur = [cv2.blur(cv2.blur(im[:h, :w].astype(np.float32), (3, 3)), (3, 3)) for im in (ours, want)]
    diff = np.abs(blur[0] - blur[1]).max(axis=2)
    assert diff.max() < 90 and diff.mean() < 3
    assert not plt.fignum_exists(fig_a.number)


@pytest.mark.parametrize("make", [lambda: _run_like(suptitle="a figure-level title"),
                                  lambda: _run_like(legend_anchor=(1.9, 1.0))],  # a legend beyond the room added
                         ids=["suptitle", "far legend"])
def test_other_figures_are_savefigs_own(make):
    fig_a, fig_b = _two_of(make)
    assert _pixels(plots.figure_png(fig_a)).shape == _pixels(_savefig_tight(fig_b)).shape
    assert not plt.fignum_exists(fig_a.number)
