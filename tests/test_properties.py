"""Property-based tests (hypothesis): what must hold for every convex cross-section and camera set.

* the exact-cone hull contains the truth; the image-based hull contains it up to the
  scan's sub-pixel tolerance;
* adding views never grows the hull;
* the chosen grasp turns and moves with the scene; α stays in [0°, 90°]; J of the
  chosen grasp is the minimum of the J(θ) curve;
* a non-convex (L-shaped) cross-section: the hull is what silhouettes can give — the
  exact-cone hull of the L is the exact-cone hull of its convex hull — the grasp is
  planned on it, and result.json says the hull is only an outer bound.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf
from shapely.geometry import MultiPoint, Point, Polygon

from softgrasp.camera.model import CameraModel
from softgrasp.stages.edge_filter import PivotEdges
from softgrasp.stages.grasp_score import PaperCriterion
from softgrasp.stages.scan import CoverageScan
from softgrasp.stages.segment import RednessSegment
from softgrasp.hardware.sim.render import Scene, render_view
from softgrasp.hardware.sim.rig import apply_image_noise
from softgrasp.objects import build_object
from softgrasp.pipeline import run_pipeline
from softgrasp.stages.evaluate import exact_cone_hull, exact_cones
from softgrasp.stages.cones import cone_from_pixels
from softgrasp.stages.edge_filter import filter_edges
from softgrasp.stages.grasp_score import evaluate_lines, score_grasp
from softgrasp.stages.hull import visual_hull
from softgrasp.stages.scan.circle import scan_view
from softgrasp.stages.segment.redness import segment

from .conftest import compose_cfg
from .helpers import angle_diff_deg

# hypothesis's pytest plugin imports its patch writer (libcst -> mypy_extensions) only to report a
# failure, and that import warns (DeprecationWarning): with warnings as errors the report itself
# crashes as an INTERNALERROR that hides the falsifying example.  Import it once, quietly, here.
with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    try:
        import hypothesis.extra._patching  # noqa: F401
    except ImportError:  # pragma: no cover - libcst not installed: nothing to pre-import
        pass

# derandomized (the same examples every run) and without shrinking, which would re-run renders
# and hulls for minutes: a failure is reported with the example that was generated.
PHASES = (Phase.explicit, Phase.generate)
FAST = settings(max_examples=40, deadline=None, database=None, derandomize=True, phases=PHASES)
SLOW = settings(max_examples=6, deadline=None, database=None, derandomize=True, phases=PHASES,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
EDGES = PivotEdges()
GRASP = PaperCriterion()
SEGMENT, SCAN = RednessSegment(), CoverageScan()
# One pixel of the default camera's scan circle (r = 70 px) spans 0.82° of bearing; the scan
# places edges to a few hundredths of a pixel (README: std 0.012°).  A quarter pixel is the
# tolerance a silhouette line may cut into the truth.
PIXEL_DEG = np.rad2deg(1.0 / 70.0)
IMAGE_TOL_DEG = 0.25 * PIXEL_DEG


def make_object(vertices, x=0.0, y=0.0, yaw=0.0, height=138.0):
    return build_object(OmegaConf.create({"name": "prop", "kind": "polygon", "vertices_mm": np.asarray(vertices).tolist(),
                                          "height_mm": float(height),
                                          "pose": {"x_mm": float(x), "y_mm": float(y), "yaw_deg": float(yaw)}}))


@st.composite
def convex_sections(draw, r_min=12.0, r_max=40.0):
    """A convex polygon (local mm) of 3..8 vertices, not too thin, and a pose near the centre."""
    k = draw(st.integers(3, 8))
    ang = np.sort(np.array(draw(st.lists(st.floats(0, 2 * np.pi), min_size=k, max_size=k, unique=True))))
    rad = np.array(draw(st.lists(st.floats(r_min, r_max), min_size=k, max_size=k)))
    hull = MultiPoint(np.stack([rad * np.cos(ang), rad * np.sin(ang)], 1)).convex_hull
    pts = None
    if hull.geom_type == "Polygon" and hull.area >= 150.0 and hull.area >= 0.15 * hull.length**2 / (4 * np.pi):
        pts = np.asarray(shapely.orient_polygons(hull).exterior.coords)[:-1]
        if np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1).min() < 0.5:
            pts = None  # near-coincident corners: a real prism has none (build_object refuses < 1e-6 mm)
    if pts is None:  # a thin or degenerate draw: a triangle
        pts = np.array([[-20.0, -15.0], [25.0, -12.0], [5.0, 22.0]])
    pose = (draw(st.floats(-20, 20)), draw(st.floats(-20, 20)), draw(st.floats(-180, 180)))
    return pts, pose


@st.composite
def camera_sets(draw, n_min=3, n_max=30):
    """n camera centres around the origin: jittered angles (every gap < 180°) and radii."""
    n = draw(st.integers(n_min, n_max))
    start = draw(st.floats(0, 360))
    jit = np.array(draw(st.lists(st.floats(-0.2, 0.2), min_size=n, max_size=n)))
    rad = np.array(draw(st.lists(st.floats(160.0, 300.0), min_size=n, max_size=n)))
    a = np.deg2rad(start + (np.arange(n) + jit) * 360.0 / n)
    return rad[:, None] * np.stack([np.cos(a), np.sin(a)], 1)


def plan_on(hull, k1=1.0, k2=0.01):
    ef = filter_edges(hull.vertices, hull.lines, EDGES)
    g = score_grasp(hull.vertices, ef.is_real, k1, k2, GRASP, centroid=hull.centroid, face_normals=ef.face_normals)
    return ef, g


def outside_mm(inner: Polygon, outer: Polygon) -> float:
    """How far the worst vertex of ``inner`` lies outside ``outer`` (0 when inside)."""
    pts = np.asarray(inner.exterior.coords)[:-1]
    return max(0.0 if outer.covers(Point(*p)) else outer.exterior.distance(Point(*p)) for p in pts)


# ----------------------------------------------------------------- the hull
@FAST
@given(convex_sections(), camera_sets())
def test_exact_cone_hull_contains_the_truth(section, cams):
    pts, (x, y, yaw) = section
    obj = make_object(pts, x, y, yaw)
    hull = exact_cone_hull(obj, cams)
    assert outside_mm(obj.shape, hull.polygon) <= 1e-6
    assert obj.shape.difference(hull.polygon).area <= 1e-6 * obj.shape.area
    assert hull.polygon.is_valid and Polygon(hull.vertices).exterior.is_ccw


@pytest.mark.slow
@FAST
@given(convex_sections(), camera_sets(n_max=24), st.data())
def test_adding_views_never_grows_the_hull(section, cams, data):
    pts, (x, y, yaw) = section
    obj = make_object(pts, x, y, yaw)
    cones = exact_cones(obj, cams)
    extra = data.draw(camera_sets(n_min=1, n_max=12), label="extra cameras")
    more = cones + [c for c in exact_cones(obj, extra)]
    h0, h1 = visual_hull(cones), visual_hull(more)
    assert h1.polygon.area <= h0.polygon.area * (1 + 1e-9) + 1e-9
    assert outside_mm(h1.polygon, h0.polygon) <= 1e-6  # the new hull lies inside the old one
    assert outside_mm(obj.shape, h1.polygon) <= 1e-6  # and still holds the truth


_CAM = CameraModel()
_Z = 69.0


@pytest.mark.slow
@SLOW
@given(convex_sections(r_min=12.0, r_max=35.0), st.integers(5, 8), st.floats(0, 360))
def test_image_based_hull_contains_the_truth_up_to_the_pixel_tolerance(section, n, start):
    pts, (x, y, yaw) = section
    obj = make_object(pts, x, y, yaw)
    scene = Scene(obj)
    rng = np.random.default_rng(0)
    a = np.deg2rad(start + np.arange(n) * 360.0 / n)
    cones, dist = [], []
    for i, ai in enumerate(a):
        pose = (200 * np.cos(ai), 200 * np.sin(ai), _Z, float(np.rad2deg(ai) + 90.0 + 180.0))
        img = apply_image_noise(render_view(_CAM, scene, pose), OmegaConf.create(
            {"blur_sigma_px": 0, "pixel_sigma": 0, "salt_pepper": 0}), rng)
        s = segment(img, SEGMENT)
        sc = scan_view(s.mask, s.score, _CAM, SCAN, view=i, image_bgr=img)
        cones.append(cone_from_pixels(_CAM, pose, sc.p_s, sc.p_e, i))
        dist.append(np.hypot(*(obj.polygon - pose[:2]).T).max())
    hull = visual_hull(cones)
    tol = max(dist) * np.tan(np.deg2rad(IMAGE_TOL_DEG))  # the farthest a quarter-pixel line moves
    assert outside_mm(obj.shape, hull.polygon) <= tol
    exact = exact_cone_hull(obj, np.array([c.apex for c in cones]))
    inter = hull.polygon.intersection(exact.polygon).area
    assert inter / hull.polygon.union(exact.polygon).area >= 0.97


# ---------------------------------------------------------------- the grasp
def _rot(deg):
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    return np.array([[c, -s], [s, c]])


@FAST
@given(convex_sections(), camera_sets(n_min=8, n_max=36), st.floats(-180, 180), st.floats(-30, 30),
       st.floats(-30, 30), st.sampled_from([0.001, 0.01, 0.05]))
@pytest.mark.slow
def test_grasp_turns_and_moves_with_the_scene(section, cams, psi, tx, ty, k2):
    pts, (x, y, yaw) = section
    obj = make_object(pts, x, y, yaw)
    R, t = _rot(psi), np.array([tx, ty])
    moved = make_object(pts, *(R @ [x, y] + t), yaw + psi)
    h0, h1 = exact_cone_hull(obj, cams), exact_cone_hull(moved, cams @ R.T + t)
    ef0, g0 = plan_on(h0, k2=k2)
    ef1, g1 = plan_on(h1, k2=k2)
    assert g1.J == pytest.approx(g0.J, rel=1e-6, abs=1e-9)  # the same criterion value, whatever the ties
    assert ef1.n_real == ef0.n_real
    if angle_diff_deg(g1.theta_deg, g0.theta_deg + psi) > 1e-3:
        # a different line only when it ties: the turned line scores the same on the moved hull
        turned = evaluate_lines(h1.vertices, ef1.is_real, h1.centroid, np.deg2rad([g0.theta_deg + psi]), 1.0, k2,
                                g1.scale_mm, 0.0, ef1.face_normals)["J"][0]
        assert turned == pytest.approx(g1.J, rel=1e-6, abs=1e-9)
        return
    want = g0.contacts @ R.T + t
    got = g1.contacts if np.linalg.norm(g1.contacts[0] - want[0]) < np.linalg.norm(g1.contacts[1] - want[0]) \
        else g1.contacts[::-1]
    assert np.abs(got - want).max() <= 1e-3
    assert g1.d_mm == pytest.approx(g0.d_mm, rel=1e-6)


@st.composite
def hulls_with_flags(draw):
    pts, _ = draw(convex_sections(r_min=5.0, r_max=60.0))
    real = np.array(draw(st.lists(st.booleans(), min_size=len(pts), max_size=len(pts))))
    return pts, real


@pytest.mark.slow
@FAST
@given(hulls_with_flags(), st.floats(0.0, 1.0), st.floats(0.0, 0.1), st.floats(0.0, 1.0))
def test_alpha_in_range_and_chosen_J_is_the_curve_minimum(hv, k1, k2, capture):
    V, real = hv
    if k1 == 0 and k2 == 0:
        k1 = 1.0
    cfg = PaperCriterion(vertex_capture_mm=capture)
    g = score_grasp(V, real, k1, k2, cfg)
    assert 0.0 <= g.alpha_deg <= 90.0
    assert np.all((g.alphas_deg >= 0.0) & (g.alphas_deg <= 90.0))
    assert np.all((g.curve_alpha >= 0.0) & (g.curve_alpha <= 90.0 + 1e-9))
    assert g.J <= g.curve_J.min() + 1e-12
    # and no line through the centroid that the search did not look at does better
    dense = evaluate_lines(V, real, g.centroid, np.linspace(0, np.pi, 20000, endpoint=False), k1, k2, g.scale_mm,
                           capture)
    assert g.J <= dense["J"].min() + 1e-4
    assert np.all((dense["alpha"] >= 0.0) & (dense["alpha"] <= 90.0 + 1e-9))


@pytest.mark.slow
@FAST
@given(convex_sections(), camera_sets(n_min=6, n_max=36))
def test_alpha_in_range_on_exact_cone_hulls(section, cams):
    pts, (x, y, yaw) = section
    ef, g = plan_on(exact_cone_hull(make_object(pts, x, y, yaw), cams))
    assert 0.0 <= g.alpha_deg <= 90.0
    assert np.all((g.curve_alpha >= 0.0) & (g.curve_alpha <= 90.0 + 1e-9))
    assert g.J <= g.curve_J.min() + 1e-12


def test_alpha_stays_within_90_deg_round_a_sharp_fake_vertex():
    """Regression (found by the property above): a thin triangle seen from 6 views has fake vertices
    that turn the hull by over 90°; the normal interpolated across one turned past the chord
    (α 90.47° on the J curve)."""
    pts = np.array([[12.0, 0.0], [38.7936738, 2.66517488e-169], [-9.0122101, 21.0175036]])
    cams = np.array([[157.05505739, 30.55665144], [91.7032901, 266.47566933], [-109.73668209, 213.44287433],
                     [-237.74280324, 9.44678904], [-94.21795511, -130.74957894], [139.94375558, -160.14562932]])
    _, g = plan_on(exact_cone_hull(make_object(pts, 12.0, -3.387228787085604, 0.0), cams))
    assert g.curve_alpha.max() == pytest.approx(90.0, abs=1e-9) and g.curve_alpha.min() >= 0.0
    # the chosen line's: unchanged by the fix (to rounding: the hull's vertices from another first one,
    # issue 17's half-plane hull, moved it by 1.6e-12°)
    assert g.alpha_deg == pytest.approx(1.1399716497452783, abs=1e-11)


def test_coincident_vertices_are_refused():
    """Regression (found by the grasp property): two vertices 1e-307 mm apart passed shapely's
    validity check, and the renderer's half-planes divided 0 by 0 (a RuntimeWarning, NaN normals)."""
    from softgrasp.errors import ConfigError

    with pytest.raises(ConfigError, match="coincide"):
        make_object([[1.4, -11.9], [12.0, 0.0], [12.0, 1.3e-307], [-3.8, 11.4], [-11.9, -1.1]])


# ------------------------------------------------------------- non-convex L
L_SHAPE = [[-25, -25], [25, -25], [25, -5], [-5, -5], [-5, 25], [-25, 25]]


@pytest.mark.slow
def test_L_shape_hull_is_the_silhouettes_outer_bound(tmp_path):
    over = ["object=polygon", f"object.vertices_mm={L_SHAPE}".replace(" ", ""), "object.pose.x_mm=7",
            "object.pose.y_mm=-4", "object.pose.yaw_deg=20", "n=24", "execute=dryrun"]
    cfg = compose_cfg(over)
    obj = build_object(cfg.object)
    assert not obj.is_convex
    conv = make_object(np.asarray(obj.shape.convex_hull.exterior.coords)[:-1])  # already placed
    res = run_pipeline(cfg, tmp_path, progress=False)
    assert res["status"] == "ok"
    hull = Polygon(res["hull"]["vertices_mm"])
    # silhouettes cannot see the notch: the exact-cone hull of the L is that of its convex hull
    poses = np.array([[v["x_mm"], v["y_mm"]] for v in res["views"]])
    ex_L, ex_conv = exact_cone_hull(obj, poses), exact_cone_hull(conv, poses)
    assert ex_L.polygon.symmetric_difference(ex_conv.polygon).area <= 1e-6 * ex_L.polygon.area
    assert outside_mm(conv.shape, ex_L.polygon) <= 1e-6
    # the image-based hull reaches that limit and so also covers the notch, up to the pixel tolerance
    assert res["metrics"]["iou_vs_exact"] >= 0.98
    tol = 260.0 * np.tan(np.deg2rad(IMAGE_TOL_DEG))
    assert outside_mm(conv.shape, hull) <= tol
    notch = conv.shape.difference(obj.shape)
    assert notch.area > 300 and hull.buffer(tol).covers(notch)
    assert res["metrics"]["area_ratio"] > conv.shape.area / obj.shape.area - 0.05  # bigger than the L by its notch
    # the grasp is planned on the hull: its contacts lie on the hull's boundary
    for c in res["grasp"]["contacts_mm"]:
        assert hull.exterior.distance(Point(*c)) <= 1e-6
    # and the run says what the hull is
    assert any("outer bound" in note for note in res["notes"])
    on_disk = (tmp_path / "result.json").read_text()
    assert "outer bound" in on_disk
