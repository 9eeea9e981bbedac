"""A run's plots as a reader sees them: titles that name the run and its outcome, one ring per real
corner, visible fake vertices, J's corner dips explained, labelled axes, legends off the data."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402
from shapely.geometry import Polygon  # noqa: E402

from softgrasp.stages.capture import Views  # noqa: E402
from softgrasp.stages.cones import Silhouettes  # noqa: E402
from softgrasp.stages.edge_filter import Edges  # noqa: E402
from softgrasp.stages.evaluate import Metrics  # noqa: E402
from softgrasp.stages.execute.plan import Execution  # noqa: E402
from softgrasp.stages.grasp_score import Grasp, score_grasp  # noqa: E402
from softgrasp.stages.hull import Hull  # noqa: E402
from softgrasp.viz import plots  # noqa: E402

K1, K2 = 1.0, 0.01
# a triangle (mm) whose three corners are each split into two hull vertices 0.3 mm apart, as noise
# splits a corner; and one fake vertex 0.5 mm outside the middle of the bottom face
CORNERS = np.array([[0.0, 0.0], [60.0, 0.0], [0.0, 45.0]])


def _split_triangle():
    pts, real = [], []
    for i, c in enumerate(CORNERS):
        prev, nxt = CORNERS[i - 1], CORNERS[(i + 1) % 3]
        pts += [c + 0.3 * (prev - c) / np.linalg.norm(prev - c), c + 0.3 * (nxt - c) / np.linalg.norm(nxt - c)]
        real += [True, True]
        if i == 0:  # the fake vertex on the face from corner 0 to corner 1
            pts.append([30.0, -0.5])
            real.append(False)
    return np.array(pts), np.array(real)


VERTICES, IS_REAL = _split_triangle()
REAL_POINTS = VERTICES[[0, 3, 5]]  # one hull vertex per corner (what the edge filter reports)
N_REAL = 3


@pytest.fixture(scope="module")
def grasp():
    assert Polygon(VERTICES).is_valid and Polygon(VERTICES).exterior.is_ccw
    cfg = SimpleNamespace(normalize=True, grid=720, vertex_capture_mm=0.0)
    return score_grasp(VERTICES, IS_REAL, K1, K2, cfg)


INFO = plots.RunInfo(object="tri_prism", n=36, n_asked=36, source="noise=paper", k1=K1, k2=K2, iou=0.904,
                     iou_vs_exact=0.994, outcome="slipped (lift -47 mm, slip 92.7 mm)")


@pytest.fixture(scope="module")
def figs(grasp):
    theta = np.arange(0.0, 360.0, 0.5)
    f = plots.run_figures(theta, np.full_like(theta, 20.0), grasp, VERTICES, IS_REAL, CORNERS,
                          real_points=REAL_POINTS, exact_hull=CORNERS * 1.01, info=INFO)
    for fig in f.values():
        fig.canvas.draw()
    yield f
    for fig in f.values():
        plt.close(fig)


def _line(ax, prefix: str):
    found = [ln for ln in ax.get_lines() if ln.get_label().startswith(prefix)]
    assert len(found) == 1, [ln.get_label() for ln in ax.get_lines()]
    return found[0]


@pytest.mark.parametrize("name", ["h_theta", "J_theta", "plane"])
def test_every_plot_names_the_run_and_its_outcome(figs, name):
    title = figs[name].axes[0].get_title()
    for word in ("tri_prism", "n = 36", "noise=paper", "k1 = 1", "k2 = 0.01", "IoU 0.904 vs truth",
                 "0.994 vs exact cones", "slipped"):
        assert word in title, (word, title)


@pytest.mark.parametrize("name", ["h_theta", "J_theta", "plane"])
def test_axes_are_labelled_with_units_and_the_legend_is_beside_the_data(figs, name):
    fig = figs[name]
    ax = fig.axes[0]
    assert "[" in ax.get_xlabel() and "]" in ax.get_xlabel()
    assert "[" in ax.get_ylabel() and "]" in ax.get_ylabel()
    r = fig.canvas.get_renderer()
    box, leg = ax.get_window_extent(r), ax.get_legend().get_window_extent(r)
    assert leg.x0 >= box.x1  # entirely to the right of the axes: it covers no data


def test_plane_rings_one_marker_per_real_corner_not_per_flagged_vertex(figs):
    ax = figs["plane"].axes[0]
    assert IS_REAL.sum() == 2 * N_REAL  # the flags: two hull vertices per corner
    ring = _line(ax, "real corner")
    assert len(ring.get_xdata()) == N_REAL
    np.testing.assert_allclose(np.c_[ring.get_xdata(), ring.get_ydata()], REAL_POINTS)


def test_plane_fake_vertices_are_visible_and_distinct(figs):
    ax = figs["plane"].axes[0]
    fake, ring = _line(ax, "fake vertex"), _line(ax, "real corner")
    np.testing.assert_allclose(np.c_[fake.get_xdata(), fake.get_ydata()], [[30.0, -0.5]])
    assert fake.get_markersize() >= 4 and fake.get_markerfacecolor() != "none"  # a filled marker, not a speck
    assert ring.get_markerfacecolor() == "none"  # an open ring: the two never look alike
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("fake vertex") for t in labels) and any(t.startswith("real corner") for t in labels)
    assert any(t.startswith("exact-cone hull") for t in labels) and "true cross-section" in labels


def test_J_marks_the_chosen_angle_and_draws_the_corner_dips_apart(figs, grasp):
    ax = figs["J_theta"].axes[0]
    star = _line(ax, "chosen θ")
    assert star.get_xdata()[0] == pytest.approx(grasp.theta_deg) and star.get_ydata()[0] == pytest.approx(grasp.J)
    # the directions from the centroid to each corner's hull vertices, computed here
    p = np.asarray(Polygon(VERTICES).centroid.coords[0])
    dirs = np.rad2deg(np.arctan2(VERTICES[:, 1] - p[1], VERTICES[:, 0] - p[0])) % 180.0
    faces = _line(ax, "J: contacts on faces")
    x, y = np.asarray(faces.get_xdata(), float), np.asarray(faces.get_ydata(), float)
    for d in dirs[IS_REAL]:  # the face curve is broken at every line through a real corner ...
        assert np.all(np.isnan(y[np.isclose(x, d, atol=1e-9)]))
    corner = _line(ax, "J: a contact on a real corner")
    cx = np.asarray(corner.get_xdata(), float)
    for d in dirs[IS_REAL]:  # ... and its value is drawn apart, as a corner's
        assert np.isclose(cx, d, atol=1e-9).any()
    # the corners' spans are shaded and named
    spans = [pt for pt in ax.patches if pt.get_label() == "θ where the line meets a real corner"]
    assert len(spans) == 1 and any(t.get_text() == "θ where the line meets a real corner"
                                   for t in ax.get_legend().get_texts())


def test_corner_windows_span_each_corners_vertices():
    p = np.array([20.0, 15.0])
    w = plots.corner_windows(VERTICES, IS_REAL, REAL_POINTS, p)
    assert len(w) == N_REAL
    dirs = np.rad2deg(np.arctan2(VERTICES[:, 1] - p[1], VERTICES[:, 0] - p[0])) % 180.0
    pairs = np.flatnonzero(IS_REAL).reshape(N_REAL, 2)  # the two hull vertices of each corner
    for k in range(N_REAL):  # each corner's two vertex directions bound one window
        a, b = sorted(dirs[pairs[k]])
        assert any(lo == pytest.approx(a, abs=1e-9) and hi == pytest.approx(b, abs=1e-9) for lo, hi in w), (a, b, w)


def test_h_marks_both_directions_of_the_closing_line(figs, grasp):
    ax = figs["h_theta"].axes[0]
    xs = sorted(ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_linestyle() == "--")
    assert xs == pytest.approx(sorted([grasp.theta_deg, grasp.theta_deg + 180.0]))


@pytest.mark.parametrize("outcome,words", [
    ({"simulated": False, "success": True}, "dry run: plan feasible"),
    ({"simulated": True, "success": True, "lift_mm": 50.1, "slip_mm": 0.67}, "held (lift 50 mm, slip 0.7 mm)"),
    ({"simulated": True, "success": False, "lift_mm": -46.6, "slip_mm": 122.6}, "slipped (lift -47 mm, slip 122.6 mm)"),
    ({"simulated": True, "success": False, "collision_on_descent": True}, "collided on the approach"),
])
def test_outcome_words(outcome, words):
    assert plots.outcome_words(outcome) == words


def test_plot_run_reads_the_identity_off_the_chain_and_the_config(tmp_path, grasp):
    """What plot_run is handed in a run: the last result (its chain) and the context."""
    root = OmegaConf.create({"noise": {"name": "paper"}, "capture": {"grasp_plane_z_mm": 69.0}})
    views = [SimpleNamespace(status="used")] * 34 + [SimpleNamespace(status="skipped")] * 2
    vs = Views(views=views, n_asked=36)
    sil = Silhouettes(views=views, cones=[], n_captured=36, source=vs)
    hull = Hull(polygon=Polygon(VERTICES), vertices=VERTICES, centroid=grasp.centroid, lines=np.zeros((0, 4)),
                line_views=np.zeros(0), source=sil)
    edges = Edges(hull=hull, is_real=IS_REAL, real_points=REAL_POINTS)
    g = Grasp(choice=grasp, edges=edges, criterion=SimpleNamespace(k1=K1, k2=K2), z_mm=69.0, top_mm=138.0,
              h_theta_rad=np.linspace(0, 2 * np.pi, 72, endpoint=False), h_mm=np.full(72, 20.0))
    ex = Execution(source=g, backend="mujoco", plan=None,
                   outcome={"simulated": True, "success": True, "lift_mm": 50.0, "slip_mm": 0.5})
    met = Metrics(values={"iou": 0.912, "iou_vs_exact": 0.995}, truth_mm=CORNERS, exact_hull_mm=CORNERS, source=ex)
    ctx = SimpleNamespace(truth=SimpleNamespace(name="my_triangle", polygon=CORNERS), capture=root.capture)
    out = plots.plot_run(tmp_path, met, ctx)
    assert set(out) == {"h_theta", "J_theta", "plane"}
    assert all((tmp_path / f"{k}.png").stat().st_size > 1000 for k in out)
    info = plots._info(met, ctx, g)
    assert info.title("grasp plane") == ("grasp plane: my_triangle, n = 34 of 36 views used, noise=paper, "
                                         "k1 = 1, k2 = 0.01\nIoU 0.912 vs truth; IoU 0.995 vs exact cones · "
                                         "held (lift 50 mm, slip 0.5 mm)")
    # a replayed dataset is named instead of the noise preset (the recording's noise is the dataset's)
    sil.dataset = "my_tri"
    assert plots._info(met, ctx, g).source == "dataset my_tri"
