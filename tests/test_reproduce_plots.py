"""``softgrasp reproduce``'s figures drawn from values made here (the whole reproduction is
test_reproduce.py, slow): Fig. 10's switch as shaded spans beside the J axis, Figs. 12–15 with
labelled axes and one ring per real corner, the legends off the data; help and usage."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from softgrasp.tools import reproduce  # noqa: E402


def _outside(fig, ax, leg) -> bool:
    """The legend's box shares no area with the axes' box (``fig`` drawn)."""
    r = fig.canvas.get_renderer()
    a, b = ax.get_window_extent(r), leg.get_window_extent(r)
    return b.x0 >= a.x1 or b.x1 <= a.x0 or b.y0 >= a.y1 or b.y1 <= a.y0


@pytest.fixture(scope="module")
def fig10():
    k2s = np.geomspace(1e-4, 0.05, 40)
    d1, a1 = 0.871, 22.5  # P1: face-face; P2: vertex-face, d = 1, α = 0
    J = np.minimum(d1 + a1 * k2s, 1.0)
    vertex = d1 + a1 * k2s > 1.0
    p1 = SimpleNamespace(contacts=np.array([[0.27, 0.0], [0.61, 0.80]]), d=d1, alpha_deg=a1, theta_deg=67.5)
    p2 = SimpleNamespace(contacts=np.array([[0.0, 0.0], [0.71, 0.71]]), d=1.0, alpha_deg=0.0, theta_deg=45.0)
    fig = reproduce.fig10_figure(k2s, J, vertex, (1 - d1) / a1, p1, p2)
    fig.canvas.draw()
    yield fig, k2s, vertex
    plt.close(fig)


def test_fig10_draws_no_indicator_on_the_J_axis_but_shaded_spans(fig10):
    fig, k2s, vertex = fig10
    _, b = fig.axes
    for ln in b.get_lines():  # every curve on the J axis is a J (none is a 0/1 flag)
        y = np.asarray(ln.get_ydata(), float)
        if len(y) > 2:
            assert y.min() > 0.8, ln.get_label()
    spans = {p.get_label(): p for p in b.patches if not p.get_label().startswith("_")}
    assert set(spans) == {"optimum is P2 (vertex–face)", "optimum is P1 (face–face)"}
    # the vertex-face span starts between the last face-face k2 and the first vertex-face one
    x0 = spans["optimum is P2 (vertex–face)"].get_x()
    i = int(np.argmax(vertex))
    assert k2s[i - 1] < x0 < k2s[i]


def test_fig10_axes_have_units_and_legends_off_the_data(fig10):
    fig, *_ = fig10
    for ax in fig.axes:
        assert "[" in ax.get_xlabel() and "[" in ax.get_ylabel()
        assert _outside(fig, ax, ax.get_legend())
    assert "k2 [1/deg]" in fig.axes[1].get_xlabel()


def test_figs12_15_label_their_axes_and_ring_each_real_corner_once():
    sq = np.array([[0.0, 0.0], [40.0, 0.0], [40.0, 30.0], [0.0, 30.0]])
    hull = np.array([[0.0, 0.0], [0.2, -0.1], [40.0, 0.0], [40.0, 30.0], [20.0, 30.4], [0.0, 30.0]])
    panels = [{"name": f"obj{k}", "figure": 12 + k, "truth": sq, "hull": hull,
               "is_real": [True, True, True, True, False, True], "real": hull[[0, 2, 3, 5]], "exact": sq * 1.001,
               "iou": 0.95, "iou_vs_exact": 0.99, "exact_iou": 0.96} for k in range(4)]
    fig = reproduce.hull_figure(panels, "paper")
    try:
        assert "noise=paper" in fig._suptitle.get_text() and "n = 36" in fig._suptitle.get_text()
        for k, ax in enumerate(fig.axes):
            assert ax.get_xlabel() == "x [mm]" and ax.get_ylabel() == "y [mm]"
            assert ax.get_title().startswith(f"Fig. {12 + k}: obj{k}, 4 real corners")
            assert "vs truth 0.950" in ax.get_title() and "vs exact cones 0.990" in ax.get_title()
            (ring,) = [ln for ln in ax.get_lines() if ln.get_label() == "real corner"]
            assert len(ring.get_xdata()) == 4
            (fake,) = [ln for ln in ax.get_lines() if ln.get_label() == "fake vertex"]
            np.testing.assert_allclose(np.c_[fake.get_xdata(), fake.get_ydata()], [[20.0, 30.4]])
            assert ax.get_legend() is None  # one figure legend, below the panels
        (leg,) = fig.legends
        fig.canvas.draw()
        assert {t.get_text() for t in leg.get_texts()} >= {"true cross-section", "visual hull", "real corner",
                                                          "fake vertex", "exact-cone hull (the limit)"}
        assert all(_outside(fig, ax, leg) for ax in fig.axes)
    finally:
        plt.close(fig)


def test_help_on_stdout_and_a_bad_argument_on_stderr(capsys):
    with pytest.raises(SystemExit) as e:
        reproduce.main(["--help"])
    cap = capsys.readouterr()
    assert e.value.code == 0 and cap.err == ""
    assert cap.out.startswith("usage: softgrasp reproduce") and "Fig. 10" in cap.out and "``" not in cap.out
    with pytest.raises(SystemExit) as e:
        reproduce.main(["--bogus"])
    cap = capsys.readouterr()
    assert e.value.code == 2 and cap.out == "" and "unrecognized arguments: --bogus" in cap.err
