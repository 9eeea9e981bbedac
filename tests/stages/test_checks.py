"""checks=views: a hull the views do not support fails in one line; result.json says how consistent they were."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from softgrasp.errors import ConfigError, StageError
from softgrasp.hardware.base import Pose
from softgrasp.pipeline import run_pipeline
from softgrasp.stages.base import RunContext, View
from softgrasp.stages.checks import ViewChecks, surround
from softgrasp.stages.cones import Silhouettes, cone_from_bearings
from softgrasp.stages.hull import Hull, describe_skips, skip_reasons, visual_hull
from softgrasp.stages.segment import Segmentation

from ..conftest import circle_positions, compose_cfg

FAST = ["object=rect_prism", "object.pose.x_mm=11", "object.pose.y_mm=-6", "n=8", "execute=dryrun",
        "recording.enabled=false", "recording.plots=false"]


def test_surround_is_a_gap_under_180_degrees():
    ring = circle_positions(6)
    assert surround(ring, np.zeros(2)) and surround(ring, np.array([150.0, 0.0]))
    assert not surround(ring, np.array([400.0, 0.0]))  # outside the ring: all on one side
    half = ring[ring[:, 1] <= 1e-9]  # a half ring: a 180° gap
    assert not surround(half, np.zeros(2))
    assert not surround(ring[:2], np.zeros(2))


def _silhouettes_aimed_at(target: np.ndarray, half_width_deg: float = 1.0) -> Silhouettes:
    """Six cameras on the 200 mm ring, each cone a thin wedge about the bearing to ``target``."""
    views, cones = [], []
    for i, c in enumerate(circle_positions(6)):
        b = np.arctan2(*(target - c)[::-1])
        w = np.deg2rad(half_width_deg)
        cones.append(cone_from_bearings(c, b + w, b - w, view=i))
        views.append(View(index=i, image=None, pose=Pose(c[0], c[1], 69.0, 0.0), camera=None, status="used"))
        views[-1].cone = cones[-1]
    return Silhouettes(views=views, cones=cones, n_captured=6)


def _skipped(errors: dict[int, str], n: int = 8, segmentation=None) -> Silhouettes:
    """n views, those in ``errors`` skipped with that message, the others used."""
    views = [View(index=i, image=None, pose=None, camera=None, status="skipped" if i in errors else "used",
                  error=errors.get(i), segmentation=segmentation) for i in range(n)]
    return Silhouettes(views=views, cones=[], n_captured=n)


def test_reasons_that_differ_only_in_their_numbers_are_one_with_their_ranges():
    msg = "segment, view {}: the background differs over {} % (σ {} levels): is it another pose's? re-record it"
    sil = _skipped({0: msg.format(0, 95, "1.5"), 1: msg.format(1, 97, "1.5"), 2: msg.format(2, 93, "1.4"),
                    5: "scan_circle, view 5: the object covers the whole scan circle"})
    assert skip_reasons(sil) == [
        ("the background differs over 93–97 % (σ 1.4–1.5 levels): is it another pose's? re-record it", [0, 1, 2]),
        ("the object covers the whole scan circle", [5])]
    # each reason once, its count before its advice
    assert describe_skips(sil) == ("the background differs over 93–97 % (σ 1.4–1.5 levels) in 3 of 8 views "
                                   "(views 0-2): is it another pose's? re-record it; the object covers the whole "
                                   "scan circle in 1 of 8 views (view 5)")


def test_no_object_in_any_view_says_what_the_segmentation_would_try():
    blind = {i: f"scan_circle, view {i}: no object on the scan circle (nothing differs from the background at the "
                "grasp plane's height in this view)" for i in range(4)}
    seg = Segmentation(mask=None, score=None, no_object="nothing differs from the background",
                       no_object_hint="is the object in front of the cameras?")
    assert describe_skips(_skipped(blind, n=4, segmentation=seg)) == (
        "no object on the scan circle (nothing differs from the background at the grasp plane's height in this "
        "view) in 4 of 4 views: is the object in front of the cameras?")
    # a view without a segmentation (a lab's stage that returns something else): redness's advice, as before
    assert describe_skips(_skipped(blind, n=4)).endswith(
        "in 4 of 4 views: is the object what the segmentation looks for (segment=redness finds a red object)? "
        "try segment=background with a background pass, or segment=color")


def _hull_of(sil: Silhouettes):
    h = visual_hull(sil.cones)
    h.source = sil
    return h


def test_a_hull_outside_the_ring_of_cameras_fails_naming_where_it_lies():
    far = np.array([430.0, 160.0])  # 459 mm from the ring's centre
    hull = _hull_of(_silhouettes_aimed_at(far))
    assert np.linalg.norm(hull.centroid - far) < 20  # the wedges do agree on a spot, out there
    with pytest.raises(StageError) as e:
        ViewChecks()(hull, RunContext(camera=None, z_mm=69.0, seed=0))
    assert str(e.value).startswith("checks: the hull lies outside the ring of cameras (its centroid is 4")
    assert e.value.partial_result.report["hull_inside_cameras"] is False


def test_a_hull_inside_the_ring_passes_and_is_reported():
    hull = _hull_of(_silhouettes_aimed_at(np.array([12.0, -5.0]), half_width_deg=8.0))
    out = ViewChecks()(hull, RunContext(camera=None, z_mm=69.0, seed=0))
    assert out.source is hull
    assert out.report == {"views_taken": 6, "views_used": 6, "used_fraction": 1.0, "skipped": {},
                          "cameras_surround": True, "hull_inside_cameras": True,
                          "hull_centroid_from_cameras_mm": pytest.approx(np.hypot(12.0, -5.0), abs=1.0),
                          # every ray is tangent to one circle (the wedges' common disc): each touches the hull
                          "edge_gap_median_deg": pytest.approx(0.0, abs=0.01),
                          "edge_gap_max_deg": pytest.approx(0.0, abs=0.01), "edges_disagreeing": 0,
                          "edges_low_contrast": 0, "arc_median_px": None,  # views without a scan: nothing to judge
                          "dropped_views": [], "ends_off_mask": 0}


def _widened(sil: Silhouettes, views: list[int], by_deg: float) -> Silhouettes:
    """The same silhouettes with the entering ray of ``views`` turned outwards by ``by_deg``."""
    a = np.deg2rad(by_deg)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])  # CCW: dir_s is the wedge's CCW side
    for i in views:
        c = sil.cones[i]
        sil.cones[i] = sil.views[i].cone = dataclasses.replace(c, dir_s=R @ c.dir_s)
    return sil


def test_the_gap_is_the_angle_from_a_ray_to_the_hull_seen_from_its_camera():
    from softgrasp.stages.checks import edge_gaps_deg
    square = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
    apex = np.array([0.0, -200.0])
    # the hull's extreme directions from the apex: to (-10, -10) on the left (CCW side), (10, -10) on the right
    left, right = np.arctan2(190.0, -10.0), np.arctan2(190.0, 10.0)
    cone = cone_from_bearings(apex, left + np.deg2rad(2.0), right - np.deg2rad(0.5))
    np.testing.assert_allclose(edge_gaps_deg([cone], square), [[2.0, 0.5]], atol=1e-9)
    touching = cone_from_bearings(apex, left, right)
    np.testing.assert_allclose(edge_gaps_deg([touching], square), [[0.0, 0.0]], atol=1e-9)


def test_views_that_disagree_fail_in_one_line():
    # two views' entering rays turned 10° outwards: the other views leave them far from the hull
    hull = _hull_of(_widened(_silhouettes_aimed_at(np.array([12.0, -5.0]), half_width_deg=8.0), [1, 4], 10.0))
    with pytest.raises(StageError) as e:
        ViewChecks()(hull, RunContext(camera=None, z_mm=69.0, seed=0))
    msg = str(e.value)
    assert msg.startswith("checks: the views disagree: 2 of 12 silhouette edges lie more than 1.5° outside the hull")
    assert "views 1, 4" in msg and "\n" not in msg
    assert e.value.partial_result.report["edges_disagreeing"] == 2


@pytest.mark.slow
def test_too_few_views_with_an_object_fail_in_one_line_and_report_it(tmp_path):
    stages = "[capture,segment,{_target_:tests.lab_stages.KeepFirst,n:3},scan,cones,hull,checks,edges,grasp,execute]"
    with pytest.raises(StageError) as e:
        run_pipeline(compose_cfg(FAST + [f"pipeline.stages={stages}"]), tmp_path, progress=False)
    assert str(e.value) == ("checks: only 3 of 8 views show an object (refused by the filter in 5 of 8 views "
                            "(views 3-7)); a hull from so few is not to be trusted (checks.min_used_fraction=0.5)")
    res = json.loads((tmp_path / "result.json").read_text())
    assert res["status"] == "failed" and res["consistency"]["views_used"] == 3
    assert res["consistency"]["skipped"] == {"refused by the filter": 5}


@pytest.mark.slow
def test_a_blue_object_under_the_red_segmentation_says_what_to_try(tmp_path):
    with pytest.raises(StageError) as e:
        run_pipeline(compose_cfg(FAST + ["object.color_bgr=[200,60,40]"]), tmp_path, progress=False)
    assert "no object on the scan circle" in str(e.value) and "in 8 of 8 views" in str(e.value)
    assert str(e.value).endswith("try segment=background with a background pass, or segment=color")


@pytest.mark.slow
def test_a_good_run_reports_its_views_consistent(tmp_path):
    res = run_pipeline(compose_cfg(FAST), tmp_path, progress=False)
    c = res["consistency"]
    assert (c["views_taken"], c["views_used"], c["hull_inside_cameras"], c["skipped"]) == (8, 8, True, {})
    # the object sits 12.5 mm off the ring's centre; its hull's centroid about there
    assert c["hull_centroid_from_cameras_mm"] == pytest.approx(np.hypot(11, -6), abs=3.0)
    # 33 x 67 mm at ~190 mm from cameras whose scan circle is ~70 px in radius: 10-20° wide, 12-25 px
    assert 10.0 < c["arc_median_px"] < 30.0 and not any("spans only" in n for n in res["notes"])


def test_an_object_a_few_pixels_wide_is_noted(tmp_path):
    """A 3 mm square 200 mm from the cameras spans ~1° of the scan circle, ~1-2 px (0.82°/px): its edges are
    placed to a fraction of a pixel, the size of the object (the run's hull: IoU 0.45 against the exact-cone
    hull, and a grasp 32° off), which the run had reported ok and without a word."""
    res = run_pipeline(compose_cfg(["object=polygon", "object.vertices_mm=[[-1.5,-1.5],[1.5,-1.5],[1.5,1.5],[-1.5,1.5]]",
                                    "n=12", "execute=dryrun", "recording.enabled=false", "recording.plots=false"]),
                       tmp_path, progress=False)
    px = res["consistency"]["arc_median_px"]
    assert 0.5 < px < 3.0
    assert any(n.startswith("checks: the object spans only") and "capture.path.radius_mm" in n for n in res["notes"])


def test_low_contrast_edges_are_the_ends_placed_where_object_and_background_barely_differ():
    """A white prism's shaded face before an off-white wall: its ends are placed at a contrast of
    7-18 score levels (measured on capture=mujoco), a blue prism's at 50-200.  The ends under the
    limit are listed per view; a whole-pixel scan, which measures no contrast, is not judged."""
    from types import SimpleNamespace as NS
    from softgrasp.stages.checks import low_contrast_edges
    views = [NS(index=0, scan=NS(method="coverage", contrast=(118.4, 93.3))),
             NS(index=3, scan=NS(method="coverage-mixed", contrast=(53.8, 14.5))),
             NS(index=4, scan=NS(method="binary", contrast=(7.2, 72.7))),  # the coverage scan gave up there
             NS(index=5, scan=NS(method="binary", contrast=(0.0, 0.0))),  # scan=binary: nothing measured
             NS(index=6, scan=NS(method="coverage", contrast=(14.1, 19.99)))]
    assert low_contrast_edges(views, 20.0) == [(3, ["e"]), (4, ["s"]), (6, ["s", "e"])]
    assert low_contrast_edges(views, 0.0) == []


def test_views_that_disagree_where_the_object_is_close_to_the_background_say_so():
    """Many ends placed at low contrast: the disagreement is the object's colour, not the segmentation;
    the message says how many and what to try (with a background pass: more frames of it)."""
    from types import SimpleNamespace
    sil = _widened(_silhouettes_aimed_at(np.array([12.0, -5.0]), half_width_deg=8.0), [1, 4], 10.0)
    for v in sil.views:
        v.scan = SimpleNamespace(contrast=(5.0, 50.0) if v.index < 3 else (60.0, 50.0), method="coverage")
    with pytest.raises(StageError) as e:
        ViewChecks()(_hull_of(sil), RunContext(camera=None, z_mm=69.0, seed=0))
    msg = str(e.value)
    assert msg.startswith("checks: the views disagree: 2 of 12 silhouette edges")
    assert "3 of 12 edges were placed where the object differs from the background by less than 20" in msg
    assert "capture.background_frames" not in msg  # no background pass to take more frames of
    for v in sil.views:
        v.background = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(StageError) as e:
        ViewChecks()(_hull_of(sil), RunContext(camera=None, z_mm=69.0, seed=0))
    assert "capture.background_frames=4" in str(e.value) and "\n" not in str(e.value)


def test_the_ring_centre_of_cameras_on_a_partial_arc_is_the_circles():
    from softgrasp.stages.checks import ring_centre

    a = np.deg2rad(np.linspace(-60.0, 60.0, 7))  # a 120° arc of the circle r = 200 mm about (5, -3)
    arc = np.c_[5.0 + 200.0 * np.cos(a), -3.0 + 200.0 * np.sin(a)]
    assert np.allclose(ring_centre(arc), [5.0, -3.0], atol=1e-9)
    # seen from the arc's mean (beyond its chord) the cameras span more than 180°, from the circle's centre 120°
    assert surround(arc, arc.mean(axis=0)) and not surround(arc, ring_centre(arc))
    line = np.c_[np.linspace(0, 100, 5), np.zeros(5)]
    assert np.allclose(ring_centre(line), line.mean(axis=0))  # no circle through a line: the mean


def test_cameras_on_a_third_of_the_circle_see_the_object_at_its_centre(tmp_path):
    """capture.path.arc_deg=120: the run had failed, 'the hull lies outside the ring of cameras (its
    centroid 144 mm from their centre)', measured from the cameras' mean."""
    res = run_pipeline(compose_cfg(["object=rect_prism", "capture.path.arc_deg=120", "n=12", "execute=dryrun",
                                    "recording.enabled=false", "recording.plots=false"]), tmp_path, progress=False)
    c = res["consistency"]
    assert res["status"] == "ok" and c["cameras_surround"] is False and c["hull_inside_cameras"] is None
    assert res["metrics"]["iou_vs_exact"] > 0.99


@pytest.mark.parametrize("over,says", [
    # a dark red prism: redness finds parts of it in some views, arcs of 0.8° to 11°
    (["object.color_bgr=[0,0,90]"], "a segmentation that finds only part of the object in some views"),
    # a 3 mm triangle 200 mm away: a fraction of a pixel in each view
    (["object=polygon", "object.vertices_mm=[[0,0],[3,0],[1.5,2.5]]"], "too small in the images"),
])
def test_cones_with_no_common_area_say_what_the_views_saw(tmp_path, over, says):
    """Both had failed blaming "inconsistent poses, calibration, or a different object in some views"."""
    with pytest.raises(StageError) as e:
        run_pipeline(compose_cfg(over + ["n=12", "execute=dryrun", "recording.enabled=false", "recording.plots=false"]),
                     tmp_path, progress=False)
    msg = str(e.value)
    assert msg.startswith("hull: the silhouette cones have no common area") and says in msg and "\n" not in msg


def _checked(sil: Silhouettes, **keys) -> tuple[str, dict | None]:
    """The checks' note or error message on ``sil``'s hull, and the report (``keys``: the stage's)."""
    ctx = RunContext(camera=None, z_mm=69.0, seed=0)
    try:
        out = ViewChecks(**keys)(_hull_of(sil), ctx)
        return " ".join(ctx.notes), out.report
    except StageError as e:
        return str(e), e.partial_result.report


def test_a_view_wider_than_the_others_allow_is_named_and_said_not_to_cut():
    """Six wedges tangent to one disc, view 1's entering ray turned 10° outwards (a shadow beside the object in
    that view): only its own ray lies out of line: the note names it and says it reaches beyond the hull the
    others allow (it had said the view cuts the hull)."""
    text, rep = _checked(_widened(_silhouettes_aimed_at(np.array([12.0, -5.0]), half_width_deg=8.0), [1], 10.0),
                         drop_views=0)
    assert rep["edges_disagreeing"] == 1 and rep["dropped_views"] == []
    assert "without view 1 every edge agrees: its silhouette reaches beyond the hull the others allow" in text
    assert "cuts the hull" not in text


def test_a_view_wider_than_the_others_allow_is_left_out():
    """The same six wedges, view 1's entering ray 10° out (checks.drop_views=1, the default): view 1 is left
    out, the hull is the other five's (their rays all tangent to the disc: every gap 0), and the note and
    result.json say which view and why."""
    sil = _widened(_silhouettes_aimed_at(np.array([12.0, -5.0]), half_width_deg=8.0), [1], 10.0)
    ctx = RunContext(camera=None, z_mm=69.0, seed=0)
    out = ViewChecks()(_hull_of(sil), ctx)
    rep = out.report
    assert [d["view"] for d in rep["dropped_views"]] == [1] and rep["dropped_views"][0]["gap_deg"] > 5.0
    assert rep["views_used"] == 5 and rep["edges_disagreeing"] == 0 and rep["edge_gap_max_deg"] < 0.01
    assert "reached beyond the hull the other views allow" in rep["dropped_views"][0]["why"]
    assert any(n.startswith("checks: view 1 left out: its silhouette reached beyond") for n in ctx.notes)
    new_hull = out.source
    assert isinstance(new_hull, Hull)
    kept = new_hull.source
    assert [v.index for v in kept.used] == [0, 2, 3, 4, 5] and kept.views[1].status == "dropped"
    assert sil.views[1].status == "used"  # the views given are not changed
    # the hull of the other five, built independently
    assert new_hull.polygon.symmetric_difference(visual_hull([c for i, c in enumerate(sil.cones) if i != 1]).polygon
                                                 ).area < 1e-9


def test_a_view_that_cuts_the_hull_is_named_not_blamed_on_a_turn_of_every_view():
    """View 1's entering ray turned 3° inwards: it cuts the hull the others allow, and their rays there lie
    out of line.  Leaving view 1 out makes every edge agree and the hull larger (leaving out the view whose ray
    it put out of line makes them agree too, and changes no hull); no common turn of all the views is claimed."""
    text, rep = _checked(_widened(_silhouettes_aimed_at(np.array([12.0, -5.0]), half_width_deg=8.0), [1], -3.0),
                         drop_views=0)
    assert rep["edges_disagreeing"] >= 1
    assert "without view 1 every edge agrees: its silhouette cuts the hull the others allow" in text
    assert "turned by" not in text


def test_a_view_that_cuts_the_hull_is_left_out_and_the_hull_grows_back():
    """View 1's entering ray 3° inwards, checks.drop_views=1 (the default): view 1 is left out, and the hull is
    the other five's, larger than the cut one and with every ray touching it."""
    sil = _widened(_silhouettes_aimed_at(np.array([12.0, -5.0]), half_width_deg=8.0), [1], -3.0)
    cut = _hull_of(sil)
    ctx = RunContext(camera=None, z_mm=69.0, seed=0)
    out = ViewChecks()(cut, ctx)
    rep = out.report
    assert [d["view"] for d in rep["dropped_views"]] == [1] and rep["edges_disagreeing"] == 0
    assert "cut the hull the other views allow" in rep["dropped_views"][0]["why"]
    rest = visual_hull([c for i, c in enumerate(sil.cones) if i != 1])
    assert out.source.polygon.symmetric_difference(rest.polygon).area < 1e-9 and rest.area > cut.area * 1.01
    # with drop_views=0 the hull stays cut and the run is only told
    kept = ViewChecks(drop_views=0)(cut, RunContext(camera=None, z_mm=69.0, seed=0))
    assert kept.source is cut and kept.report["dropped_views"] == [] and kept.report["edges_disagreeing"] >= 1


@pytest.mark.parametrize("bad", [-1, 4, 1.5, True, None])
def test_drop_views_is_checked(bad):
    with pytest.raises(ConfigError, match="drop_views"):
        ViewChecks(drop_views=bad)


class _Ring:
    """A camera stand-in whose scan curve has 180/π px a degree (1 px a degree)."""

    def scan_radius_px(self) -> float:
        return 180.0 / np.pi


def _scan(arc_deg: tuple[float, float], ends_deg: tuple[float, float], method: str = "coverage"):
    from softgrasp.stages.scan import ScanResult

    return ScanResult(theta_s=float(np.deg2rad(ends_deg[0] % 360)), theta_e=float(np.deg2rad(ends_deg[1] % 360)),
                      p_s=np.zeros(2), p_e=np.zeros(2), arcs_deg=[(0.0, 1.0), arc_deg], chosen=1, method=method)


def test_ends_off_the_mask_counts_the_ends_placed_far_from_the_masks_edge():
    from softgrasp.stages.checks import ends_off_the_mask

    cam = _Ring()
    views = [View(index=0, image=None, pose=None, camera=cam, status="used", scan=_scan((10, 20), (10.5, 17.0))),
             # across 0°: 359.5 is 0.5 px from 359, 2.5 px from 3 the other way
             View(index=1, image=None, pose=None, camera=cam, status="used", scan=_scan((359, 3), (359.5, 5.5))),
             # scan=binary's ends are the mask's: not judged, whatever they say
             View(index=2, image=None, pose=None, camera=cam, status="used", scan=_scan((10, 20), (0, 30), "binary"))]
    n, of, worst = ends_off_the_mask(views)
    assert (n, of) == (2, 4) and worst == pytest.approx(3.0)
    assert ends_off_the_mask(views, px=2.75)[0] == 1


def test_views_that_disagree_with_ends_off_the_mask_are_put_down_to_the_scans_unmixing():
    """Two of six wedges turned 3° inwards (no one view explains it: none is left out), and 3 of the 12 ends lie
    3 px from the mask's edge (a printed, many-coloured object: measured on capture=mujoco's, 17 of 72 up to
    6 px): the error says so and what to try; with the ends on the mask's edge it does not."""
    def sil_with(off: bool) -> Silhouettes:
        sil = _widened(_silhouettes_aimed_at(np.array([12.0, -5.0]), half_width_deg=8.0), [1, 4], -3.0)
        for i, v in enumerate(sil.views):
            v.camera = _Ring()
            shift = 3.0 if off and i in (0, 2, 3) else 0.5
            v.scan = _scan((100.0, 116.0), (100.0 + shift, 116.0))
        return sil

    text, rep = _checked(sil_with(True), max_gap_fraction=0.05)
    assert text.startswith("checks: the views disagree") and rep["dropped_views"] == [] and rep["ends_off_mask"] == 3
    assert "3 of 12 edges were placed more than 2 px from the mask's own edge (up to 3.0 px)" in text
    assert "try scan=binary" in text
    text, rep = _checked(sil_with(False), max_gap_fraction=0.05)
    assert text.startswith("checks: the views disagree") and rep["ends_off_mask"] == 0 and "scan=binary" not in text
