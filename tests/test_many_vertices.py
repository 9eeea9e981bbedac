"""A polygon of many vertices (issue 14.9): a 1000-gon of radius 30 mm written to 0.001 mm.

It was called non-convex (a tolerance of 1e-9 · area), rendered as 998 triangles (~1000
half-plane tests a ray, 4.5 s a view) and failed in MuJoCo with "unstable … timestep_s" when
MuJoCo's arena was full.  Now: convex within CONVEX_TOL_MM, what the renderer and MuJoCo get is
within SECTION_TOL_MM of it (~150 edges), the metrics keep the exact polygon, and a full arena
is named as such.  Its true corners (what the corner metrics count) are those of the section
simplified within SECTION_TOL_MM that turn by at least MIN_CORNER_TURN_DEG: none, where every one
of its 1000 vertices counted (recall 0 on a shape no soft finger holds by an edge).
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from omegaconf import OmegaConf
from shapely.geometry import Polygon

from softgrasp.camera.model import build_camera
from softgrasp.errors import StageError
from softgrasp.hardware.mujoco.hand import MujocoHandConfig, simulate_grasp
from softgrasp.objects import (CONTACT_TOL_MM, CONVEX_TOL_MM, MIN_CORNER_TURN_DEG, SECTION_TOL_MM, build_object,
                               convex_dent_mm, convex_pieces, polygon_corners)
from softgrasp.pipeline import run_pipeline

from .conftest import compose_cfg

_TH = np.linspace(0.0, 2 * np.pi, 1000, endpoint=False)
#: the issue's case: 1000 vertices on a circle of radius 30 mm, rounded to 0.001 mm
GON_1000 = np.round(30.0 * np.stack([np.cos(_TH), np.sin(_TH)], axis=1), 3)
OVERRIDE = "object.vertices_mm=[" + ",".join(f"[{x:.3f},{y:.3f}]" for x, y in GON_1000) + "]"


def _polygon(vertices) -> object:
    return build_object(OmegaConf.create({"name": "p", "kind": "polygon", "vertices_mm": np.asarray(vertices).tolist(),
                                          "height_mm": 100.0, "pose": {"x_mm": 0.0, "y_mm": 0.0, "yaw_deg": 0.0}}))


def _hausdorff_mm(a: np.ndarray, b: np.ndarray) -> float:
    """Hausdorff distance of two rings' boundaries, the segments densified to 1/20 of their length."""
    return float(shapely.hausdorff_distance(Polygon(a).exterior, Polygon(b).exterior, densify=0.05))


def test_the_rounded_1000_gon_is_convex_and_renders_from_few_edges() -> None:
    obj = _polygon(GON_1000)  # as object=polygon OVERRIDE gives it (the slow test below runs that)
    assert obj.is_convex
    assert convex_dent_mm(GON_1000) <= CONVEX_TOL_MM
    # the truth the metrics use is the exact polygon, every vertex as given
    assert np.array_equal(obj.polygon, GON_1000)
    # the renderer tests a ray against one convex piece of few edges (was 998 triangles)
    (piece,) = obj.pieces
    assert piece.ellipse_Q is None and len(piece.A) <= 200
    # and those edges are the simplified section's, within the stated tolerance of the truth
    (ring,) = convex_pieces(obj.polygon)
    assert len(ring) == len(piece.A)
    assert _hausdorff_mm(ring, GON_1000) <= SECTION_TOL_MM


def test_the_section_tolerance_is_a_small_fraction_of_a_pixel_at_the_closest_camera() -> None:
    # capture=sim keeps the object >= 20 mm inside the camera circle: the closest a camera comes.
    cam = build_camera(compose_cfg([]))
    th = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    curve = cam.scan_curve(th)  # the grasp plane's image: the silhouette is read along it
    rays = cam.lift(np.concatenate([curve, curve + [1.0, 0.0], curve + [0.0, 1.0]]))
    rays = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    c, dx, dy = np.split(rays, 3)
    rad_per_px = np.minimum(np.arccos(np.clip((c * dx).sum(1), -1, 1)), np.arccos(np.clip((c * dy).sum(1), -1, 1)))
    # the finest pixel anywhere on the curve, in either image direction
    mm_per_px = 20.0 * np.nanmin(rad_per_px[rad_per_px > 0])
    assert SECTION_TOL_MM / mm_per_px < 1.0 / 20.0
    assert CONVEX_TOL_MM < SECTION_TOL_MM


def test_a_dent_beyond_the_tolerance_is_not_convex() -> None:
    # 0.001 mm in (rounding-sized) is convex; 0.05 mm in is a real dent
    for depth, convex in ((1e-3, True), (0.05, False)):
        v = 30.0 * np.stack([np.cos(_TH[::10]), np.sin(_TH[::10])], axis=1)
        v[7] *= (30.0 * np.cos(2 * np.pi / 100) - depth) / 30.0  # that far inside its neighbours' chord
        assert convex_dent_mm(v) == pytest.approx(depth, rel=1e-6)
        assert (convex_dent_mm(v) <= CONVEX_TOL_MM) is convex
        assert _polygon(v).is_convex is convex


@pytest.mark.parametrize("name", ["rect_prism", "tri_prism", "pentagon", "polygon"])
def test_few_vertex_polygons_are_given_unchanged(name: str) -> None:
    # the paper's objects render bit for bit as before: nothing to simplify, the ring itself
    obj = build_object(compose_cfg([f"object={name}"]).object)
    for tol in (SECTION_TOL_MM, CONTACT_TOL_MM):  # the renderers', the hand's
        (ring,) = convex_pieces(obj.polygon, tol)
        assert np.array_equal(ring, obj.polygon)


def test_a_full_arena_is_named_not_blamed_on_the_timestep() -> None:
    # a serrated 200-gon (1 mm teeth): 198 triangles, each on the table, overflow MuJoCo's arena
    th = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    r = np.where(np.arange(200) % 2 == 0, 30.0, 29.0)
    gear = np.c_[r * np.cos(th), r * np.sin(th)]
    assert len(convex_pieces(gear)) > 150
    with pytest.raises(StageError) as e:
        simulate_grasp(gear, 100.0, np.array([[-30.0, 0.0], [30.0, 0.0]]), 50.0, MujocoHandConfig())
    msg = str(e.value)
    assert "arena" in msg and "object.vertices_mm" in msg and "mjWARN_CNSTRFULL" in msg
    assert "timestep_s" not in msg and "unstable" not in msg and "\n" not in msg


@pytest.mark.slow
def test_a_run_of_the_1000_gon_measures_it_and_holds_it(tmp_path) -> None:
    res = run_pipeline(compose_cfg(["object=polygon", OVERRIDE, "n=24"]), tmp_path, progress=False)
    assert res["status"] == "ok", res.get("error")
    # the reference, independently: the exact polygon against the run's hull
    truth, hull = Polygon(GON_1000), Polygon(res["hull"]["vertices_mm"])
    iou = truth.intersection(hull).area / truth.union(hull).area
    # 24 tangent views of a circle bound it by a 24-gon, IoU <= 1 / ((24/π) tan(π/24)) = 0.9943
    assert iou >= 0.99
    assert res["metrics"]["iou"] == pytest.approx(iou, abs=1e-9)
    ex = res["execute"]
    assert ex["held"] or "arena" in ex["reason"], ex["reason"]
    # no true corners: the hull's vertices are not scored against 1000 "corners" (recall was 0)
    m = res["metrics"]
    assert m["true_corners"] == 0 and m["edge_recall"] is None
    assert any(n.startswith("metrics: edge_recall is null") or n.startswith("metrics: edge_precision and edge_recall")
               for n in res["notes"])


def _regular(k: int, r: float = 30.0) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    return r * np.stack([np.cos(a), np.sin(a)], axis=1)


def test_the_1000_gon_has_no_true_corners() -> None:
    turn = 360.0 / 1000  # 0.36° a vertex, 2.9° where the section simplified within 0.01 mm keeps one
    assert turn < MIN_CORNER_TURN_DEG
    assert _polygon(GON_1000).corners.sum() == 0
    assert polygon_corners(GON_1000).sum() == 0


@pytest.mark.parametrize("r", [3.0, 9.0, 18.0, 30.0, 100.0])
@pytest.mark.parametrize("k", [100, 1000, 5000])
def test_a_curve_has_no_true_corners_however_finely_it_is_written(r: float, k: int) -> None:
    # simplified within tol, a curve of radius r turns by <= sqrt(8·tol/r) a vertex: < 10° from 2.6 mm
    assert np.degrees(np.sqrt(8 * SECTION_TOL_MM / r)) < MIN_CORNER_TURN_DEG
    assert polygon_corners(np.round(_regular(k, r), 3)).sum() == 0


@pytest.mark.parametrize("k", list(range(3, 36)))
def test_a_regular_polygon_of_up_to_35_sides_keeps_every_vertex_as_a_corner(k: int) -> None:
    assert polygon_corners(_regular(k)).all()


@pytest.mark.parametrize("name, n", [("rect_prism", 4), ("tri_prism", 3), ("pentagon", 5), ("polygon", 4)])
def test_the_shipped_polygons_keep_exactly_their_vertices(name: str, n: int) -> None:
    obj = build_object(compose_cfg([f"object={name}"]).object)
    assert len(obj.polygon) == n and obj.corners.all()


def test_the_curved_objects_flags_agree_with_the_rule() -> None:
    # circle, ellipse and half-disk set their flags by kind; the polygon rule gives the same on their sections
    for name, n in (("circle_column", 0), ("circle", 0), ("ellipse", 0), ("half_cylinder", 2)):
        obj = build_object(compose_cfg([f"object={name}"]).object)
        assert obj.corners.sum() == n
        assert np.array_equal(polygon_corners(obj.polygon), obj.corners), name


def test_a_corner_written_as_a_tiny_bevel_is_one_corner() -> None:
    # a 40 mm square whose corner (40, 40) is cut 0.004 mm deep: two 45° vertices 0.006 mm apart,
    # one corner for anything that sees the section within SECTION_TOL_MM
    sq = np.array([[0, 0], [40, 0], [40, 39.996], [39.996, 40], [0, 40]], float)
    assert polygon_corners(sq).sum() == 4
    assert polygon_corners(sq)[[0, 1, 4]].all()


def test_the_hands_object_keeps_its_facets_fine_enough_for_a_grasp_at_the_friction_limit() -> None:
    # across the half-cylinder's arc at its centroid the faces tilt 25° (asin(7.6/18)), 1.6° inside
    # μ = 0.5's cone: the exact section holds it, so must the hand's simplified one (CONTACT_TOL_MM;
    # SECTION_TOL_MM's 65 facets, 2.8° apart, let it squeeze out)
    from shapely.geometry import LineString

    obj = build_object(compose_cfg(["object=half_cylinder"]).object)
    assert len(convex_pieces(obj.polygon, CONTACT_TOL_MM)[0]) < len(obj.polygon) / 2
    line = LineString([obj.centroid - [200.0, 0.0], obj.centroid + [200.0, 0.0]]).intersection(obj.shape)
    res = simulate_grasp(obj.polygon, obj.height_mm, np.array(line.coords), 69.0, MujocoHandConfig(friction=0.5))
    assert res.success, res.reason
