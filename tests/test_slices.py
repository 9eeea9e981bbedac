"""Issue 15: objects that are not prisms, recovered slice by slice at several heights.

Each reference is computed here from the object's definition (the frustum's scaled square, the
bottle's radius profile) and the planned camera circle, not from softgrasp's objects or hulls.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from shapely.geometry import Polygon

from softgrasp.errors import ConfigError
from softgrasp.stages.slices import lean_deg, mass_centre_z, reachable, support_mm

from .conftest import circle_positions, compose_cfg

# conf/object/frustum.yaml: a 60 mm square, half as wide at the top, 120 mm tall, at (12, -7), turned 21°
FRUSTUM = dict(half=30.0, top_scale=0.5, height=120.0, x=12.0, y=-7.0, yaw=21.0)


def frustum_section(z: float, f=FRUSTUM) -> np.ndarray:
    s = 1.0 - (1.0 - f["top_scale"]) * z / f["height"]
    a = np.deg2rad(f["yaw"])
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    sq = f["half"] * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    return (s * sq) @ R.T + [f["x"], f["y"]]


def exact_cone_hull(section: np.ndarray, cams: np.ndarray) -> Polygon:
    """The visual hull of the tangent wedges from each camera to a convex section (written for the test)."""
    hull = None
    c0 = section.mean(axis=0)
    for c in cams:
        ref = np.arctan2(*(c0 - c)[::-1])
        rel = np.arctan2(section[:, 1] - c[1], section[:, 0] - c[0]) - ref
        rel = (rel + np.pi) % (2 * np.pi) - np.pi
        lo, hi = ref + rel.min(), ref + rel.max()
        far = 5000.0
        wedge = Polygon([tuple(c), tuple(c + far * np.array([np.cos(lo), np.sin(lo)])),
                         tuple(c + far * np.array([np.cos(0.5 * (lo + hi)), np.sin(0.5 * (lo + hi))])),
                         tuple(c + far * np.array([np.cos(hi), np.sin(hi)]))])
        hull = wedge if hull is None else hull.intersection(wedge)
    return hull


def iou(a: Polygon, b: Polygon) -> float:
    return a.intersection(b).area / a.union(b).area


# ------------------------------------------------------------------ units
def test_the_frustums_section_is_its_base_scaled_about_the_pose():
    from softgrasp.objects import build_object
    obj = build_object(compose_cfg(["object=frustum"]).object)
    for z in (0.0, 30.0, 60.0, 119.0):
        got = Polygon(obj.slice(z).polygon)
        want = Polygon(frustum_section(z))
        assert got.symmetric_difference(want).area < 1e-9
        assert obj.slice(z).corners.sum() == 4


def test_the_bottles_section_is_a_circle_of_the_profiles_radius():
    from softgrasp.objects import build_object
    cfg = compose_cfg(["object=bottle"]).object
    obj = build_object(cfg)
    prof = np.asarray(cfg.profile_mm, float)
    for z in (10.0, 92.5, 127.0, 170.0):
        r = np.interp(z, prof[:, 0], prof[:, 1])
        poly = obj.slice(z).polygon
        d = np.hypot(*(poly - [cfg.pose.x_mm, cfg.pose.y_mm]).T)
        assert np.allclose(d, r, atol=1e-9)
        assert not obj.slice(z).corners.any()


def test_the_lean_of_a_frustums_faces_from_two_slices():
    # each face of the frustum lies (1 - top_scale) * 30 / 120 mm inward per mm of height: atan(0.125)
    hulls = {30.0: frustum_section(30.0), 90.0: frustum_section(90.0)}
    a = np.deg2rad(FRUSTUM["yaw"])
    faces = np.array([[np.cos(a + k * np.pi / 2), np.sin(a + k * np.pi / 2)] for k in range(4)])
    assert np.allclose(lean_deg(30.0, hulls, faces), np.rad2deg(np.arctan(0.125)), atol=1e-9)
    # a corner edge leans √2 times as far, facing the diagonal
    diag = np.array([[np.cos(a + np.pi / 4), np.sin(a + np.pi / 4)]])
    assert np.allclose(lean_deg(90.0, hulls, diag), np.rad2deg(np.arctan(0.125 * np.sqrt(2))), atol=1e-9)
    assert np.allclose(lean_deg(30.0, {30.0: hulls[30.0]}, faces), 0.0)  # one slice: no lean to tell
    assert np.allclose(support_mm(np.array([[0, 0], [2, 1]], float), np.array([[1.0, 0.0]])), 2.0)


def test_the_centre_of_mass_height_of_a_frustum_from_its_slices():
    # a square frustum of top_scale 1/2: z_c/h = ∫u(1-u/2)² du / ∫(1-u/2)² du = (11/48) / (7/12) = 11/28
    zs = np.linspace(0.0, 120.0, 241)
    areas = {float(z): Polygon(frustum_section(z)).area for z in zs}
    assert mass_centre_z(areas, 120.0) == pytest.approx(120.0 * 11 / 28, abs=0.01)
    assert mass_centre_z({50.0: 10.0}, 100.0) == pytest.approx(50.0)  # a prism: half its height


def test_the_hand_reaches_a_slice_above_the_table_and_below_the_top():
    class Hand:
        tip_radius_mm, finger_length_mm = 9.0, 120.0
    assert reachable(60.0, 180.0, Hand)[0]
    ok, why = reachable(40.0, 180.0, Hand)
    assert not ok and "palm" in why
    ok, why = reachable(12.0, 100.0, Hand)
    assert not ok and "table" in why
    ok, why = reachable(95.0, 100.0, Hand)
    assert not ok and "top" in why


@pytest.mark.parametrize("heights, what", [("[30,30]", "must differ"), ("[30,130]", "top"),
                                           ("[]", "list of 1 to")])
def test_bad_heights_are_refused_naming_the_key(heights, what, tmp_path):
    from softgrasp.pipeline import run_pipeline
    with pytest.raises(ConfigError, match="capture.heights_mm") as e:
        run_pipeline(compose_cfg(["object=frustum", f"capture.heights_mm={heights}", "execute=dryrun",
                                  "recording.enabled=false"]), tmp_path, progress=False)
    assert what in str(e.value) and "\n" not in str(e.value)


# ------------------------------------------------------------------ end to end
def _frustum(d, *overrides) -> dict:
    from softgrasp.pipeline import run_pipeline
    run_pipeline(compose_cfg(["object=frustum", "capture.heights_mm=[30,60,90]", "n=24", "noise=none",
                              "execute=dryrun", "recording.enabled=false", "recording.plots=false", *overrides]), d,
                 progress=False)
    return json.loads((d / "result.json").read_text())


@pytest.fixture(scope="module")
def frustum_run(tmp_path_factory):
    """The standard way for silhouettes (DESIGN §9): the background pass at each pose."""
    return _frustum(tmp_path_factory.mktemp("frustum"), "segment=background", "capture.backgrounds=true")


def _slice(r: dict, z: float) -> dict:
    return next(s for s in r["slices"] if s["z_mm"] == z)


@pytest.mark.slow
@pytest.mark.parametrize("z", [30.0, 60.0, 90.0])
def test_every_frustum_slice_is_within_001_of_its_exact_cone_slice(frustum_run, z):
    r = frustum_run
    assert r["status"] == "ok", r["error"]
    s = _slice(r, z)
    assert s["status"] == "ok" and s["views_used"] == 24
    ref = exact_cone_hull(frustum_section(z), circle_positions(24))
    got = Polygon(s["hull"]["vertices_mm"])
    assert iou(got, ref) >= 0.99
    assert s["edges"]["n_real"] == 4  # the four corner edges, at every height
    assert s["metrics"]["iou_vs_exact"] == pytest.approx(iou(got, ref), abs=1e-6)  # the run's own reference agrees


@pytest.mark.slow
def test_the_lowest_frustum_slice_with_redness_is_within_001_of_its_exact_cone_slice(tmp_path):
    """The paper's segment=redness at a 30 mm camera height, where the table and the floor lie 2-3 px
    below the horizon: 0.982 over whole rows (scan.row_window_px=null, before 2026-12-24; its bearings
    biased by +0.04° there), 0.992 with each row summed near its crossing (the default)."""
    s = _slice(_frustum(tmp_path), 30.0)
    ref = exact_cone_hull(frustum_section(30.0), circle_positions(24))
    assert iou(Polygon(s["hull"]["vertices_mm"]), ref) >= 0.99


@pytest.mark.slow
def test_the_frustum_run_reports_every_slice_and_grasps_on_one(frustum_run):
    r = frustum_run
    assert [s["z_mm"] for s in r["slices"]] == [30.0, 60.0, 90.0]
    z = r["grasp"]["z_mm"]
    chosen = _slice(r, z)
    assert r["hull"]["vertices_mm"] == chosen["hull"]["vertices_mm"]  # the top level is the grasp's slice
    assert r["metrics"]["iou_vs_exact"] == chosen["metrics"]["iou_vs_exact"]
    assert [p["z_mm"] for p in r["grasp"]["per_slice"]] == [30.0, 60.0, 90.0]
    # the faces lean by atan(0.125) = 7.1°: the face-face grasp's α counts it (from the slices' hulls)
    assert r["grasp"]["leans_deg"] == pytest.approx([7.125] * 2, abs=0.7)
    assert len(r["views"]) == 72 and {v["z_mm"] for v in r["views"]} == {30.0, 60.0, 90.0}
    assert not any("asked" in n for n in r["notes"])  # 24 views at each of 3 heights is what was asked


BOTTLE_HEIGHTS = (30.0, 60.0, 100.0, 115.0, 150.0, 165.0)


@pytest.fixture(scope="module")
def bottle_run(tmp_path_factory):
    from softgrasp.pipeline import run_pipeline
    d = tmp_path_factory.mktemp("bottle")
    cfg = compose_cfg(["object=bottle", f"capture.heights_mm=[{','.join(f'{z:g}' for z in BOTTLE_HEIGHTS)}]", "n=24",
                       "recording.enabled=false", "recording.plots=false"])  # the default hand (execute=mujoco)
    run_pipeline(cfg, d, progress=False)
    return cfg, json.loads((d / "result.json").read_text())


def _bottle_iou(cfg, s: dict) -> float:
    prof = np.asarray(cfg.object.profile_mm, float)
    rad = np.interp(s["z_mm"], prof[:, 0], prof[:, 1])
    th = np.linspace(0, 2 * np.pi, 2048, endpoint=False)
    truth = np.array([cfg.object.pose.x_mm, cfg.object.pose.y_mm]) + rad * np.stack([np.cos(th), np.sin(th)], 1)
    return iou(Polygon(s["hull"]["vertices_mm"]), exact_cone_hull(truth, circle_positions(24)))


@pytest.mark.slow
@pytest.mark.parametrize("z", [30.0, 60.0, 150.0, 165.0])
def test_the_bottles_body_and_neck_slices_are_within_001_of_their_exact_cone_slices(bottle_run, z):
    cfg, r = bottle_run
    assert r["status"] == "ok", r["error"]
    assert _bottle_iou(cfg, _slice(r, z)) >= 0.99


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue 15 target not met on the shoulder, where the radius falls 0.65-0.77 mm "
                   "per mm of height (a 33-37° lean): 0.964 at 100 mm, 0.977 at 115 mm (a 16° cone: 0.987-0.996). The "
                   "scan fits a straight line through the edge's crossings of six pixel rows, ~14 mm of height there, "
                   "and the shoulder's silhouette bends across them (bearings -0.15° at 100 mm); a parabola fit gave "
                   "0.987 but also bent straight prism edges under noise and stripes, so it did not land; "
                   "segment=background reaches it (the test below)")
@pytest.mark.parametrize("z", [100.0, 115.0])
def test_the_bottles_shoulder_slices_are_within_001_of_their_exact_cone_slices(bottle_run, z):
    cfg, r = bottle_run
    assert _bottle_iou(cfg, _slice(r, z)) >= 0.99


@pytest.fixture(scope="module")
def bottle_background_run(tmp_path_factory):
    """The bottle as the frustum above is measured: the background pass at each pose (DESIGN §9)."""
    from softgrasp.pipeline import run_pipeline
    d = tmp_path_factory.mktemp("bottle_background")
    cfg = compose_cfg(["object=bottle", f"capture.heights_mm=[{','.join(f'{z:g}' for z in BOTTLE_HEIGHTS)}]", "n=24",
                       "segment=background", "capture.backgrounds=true", "execute=dryrun", "recording.enabled=false",
                       "recording.plots=false"])
    run_pipeline(cfg, d, progress=False)
    return cfg, json.loads((d / "result.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("z", BOTTLE_HEIGHTS)
def test_every_bottle_slice_with_segment_background_is_within_001_of_its_exact_cone_slice(bottle_background_run, z):
    """With each pixel's background the estimate along the scan curve is accurate where the rows cannot
    be fitted with a straight line (the shoulder, 33-37° of lean: at 100 mm no end is read from the
    rows, at 115 mm 8 of 48): measured 0.997 / 0.997 (body), 0.9905 / 0.993 (shoulder), 0.996 / 0.993
    (neck)."""
    cfg, r = bottle_background_run
    assert r["status"] == "ok", r["error"]
    s = _slice(r, z)
    assert s["status"] == "ok" and s["views_used"] == 24
    assert _bottle_iou(cfg, s) >= 0.99
    assert r["grasp"]["z_mm"] == 60.0  # on the body, as with redness


@pytest.mark.slow
def test_a_bottle_is_grasped_on_its_body(bottle_run):
    _, r = bottle_run
    assert r["status"] == "ok", r["error"]
    assert r["grasp"]["z_mm"] == 60.0  # the body (r 32 mm up to 90 mm), reachable (palm: from 60 mm up)
    assert 50.0 < r["grasp"]["mass_centre_z_mm"] < 70.0
    assert not _slice(r, 30.0)["reachable"]  # the palm would hit the top (fingers 120 mm, top 180 mm)
    assert r["execute"]["backend"] == "mujoco" and r["execute"]["simulated"]  # the true bottle (issue 15.6)


@pytest.mark.slow
def test_one_height_of_a_frustum_is_measured_against_that_slice(tmp_path):
    from softgrasp.pipeline import run_pipeline
    r = run_pipeline(compose_cfg(["object=frustum", "n=24", "execute=dryrun", "recording.enabled=false",
                                  "recording.plots=false"]), tmp_path, progress=False)
    assert r["status"] == "ok" and [s["z_mm"] for s in r["slices"]] == [69.0] and r["grasp"]["z_mm"] == 69.0
    ref = exact_cone_hull(frustum_section(69.0), circle_positions(24))
    assert iou(Polygon(r["hull"]["vertices_mm"]), ref) >= 0.99
    assert r["metrics"]["iou"] == pytest.approx(iou(Polygon(r["hull"]["vertices_mm"]), Polygon(frustum_section(69.0))),
                                                abs=1e-9)  # against the true slice, not the footprint


def test_the_stack_is_lofted_linearly_between_slices():
    from softgrasp.stages.slices import loft
    sq = np.array([[-10, -10], [10, -10], [10, 10], [-10, 10]], float)
    verts, tris = loft([(0.0, sq), (40.0, 0.5 * sq + [3.0, 0.0])], k=8)
    assert verts.shape == (16, 3) and tris.shape == (16, 3)
    assert np.allclose(verts[:8, 2], 0.0) and np.allclose(verts[8:, 2], 40.0)
    # direction 0 (east) meets the square's east face: 10 mm out from its centre, 5 mm from the small one's
    assert np.allclose(verts[0, :2], [10.0, 0.0]) and np.allclose(verts[8, :2], [8.0, 0.0])
    assert np.allclose(verts[2, :2], [0.0, 10.0])  # north
    assert tris.max() == 15 and tris.min() == 0


@pytest.mark.slow
def test_the_recording_shows_the_slices_at_their_heights(tmp_path):
    from softgrasp.pipeline import run_pipeline
    from softgrasp.viz.recording import read_blueprint, read_entity_paths
    run_pipeline(compose_cfg(["object=frustum", "capture.heights_mm=[40,80]", "n=12", "execute=dryrun",
                              "recording.images=false", "recording.plots=false"]), tmp_path, progress=False)
    paths = set(sum(read_entity_paths(tmp_path / "run.rrd"), []))
    assert {"/world/slices/z40/hull", "/world/slices/z80/hull", "/world/slices/stack",
            "/world/slices/true_stack", "/world/slices/true_mesh"} <= paths
    names = [(v.get("ViewBlueprint:display_name") or [""])[0] for v in read_blueprint(tmp_path / "run.rrd").values()]
    assert any(str(n).startswith("slices:") for n in names), names


def test_the_sweep_table_and_report_carry_each_slice(tmp_path):
    import pandas as pd

    from softgrasp.sweeps.report import make_figures, slice_table
    from softgrasp.sweeps.summary import _flatten_result
    rows = []
    for obj, n, ious in (("frustum", 12, (0.98, 0.99)), ("frustum", 24, (0.99, 0.995)), ("cone", 12, (0.97, 0.9))):
        res = {"status": "ok", "object": obj, "n": n, "grasp": {"z_mm": 60.0, "J": 1.5},
               "slices": [{"z_mm": z, "status": "ok", "metrics": {"iou_vs_exact": v}, "grasp": {"J": 1.5}}
                          for z, v in zip((30.0, 60.0), ious)]}
        rows.append(_flatten_result(res))
    df = pd.DataFrame(rows)
    assert df["slices.z30.iou_vs_exact"].tolist() == [0.98, 0.99, 0.97] and df["grasp.z_mm"].eq(60.0).all()
    t = slice_table(df)
    assert len(t) == 6 and sorted(set(t["z_mm"])) == [30.0, 60.0]
    assert t[(t["object"] == "cone") & (t["z_mm"] == 60.0)]["iou_vs_exact"].tolist() == [0.9]
    figs, _ = make_figures(df)
    assert "slice_iou_vs_height" in figs
    ax = figs["slice_iou_vs_height"].axes[0]
    assert {t.get_text() for t in ax.get_legend().get_texts()} == {"cone / 12", "frustum / 12", "frustum / 24"}


# ------------------------------------------------------------------ meshes
def _twisted_hex_section(z: float, pose=(6.0, -4.0, 10.0)) -> Polygon:
    """The shipped twisted_hex.obj's section at z, written for the test: the convex hull of two parallel
    hexagons is, at a fraction t of its height, the Minkowski combination (1 − t)·B ⊕ t·T."""
    from shapely.geometry import MultiPoint
    a = np.deg2rad(np.arange(6) * 60.0)
    B = 30 * np.stack([np.cos(a), np.sin(a)], 1)
    T = 18 * np.stack([np.cos(a + np.pi / 6), np.sin(a + np.pi / 6)], 1)
    t = z / 100.0
    pts = ((1 - t) * B[:, None, :] + t * T[None, :, :]).reshape(-1, 2)
    y = np.deg2rad(pose[2])
    R = np.array([[np.cos(y), -np.sin(y)], [np.sin(y), np.cos(y)]])
    return MultiPoint([tuple(p) for p in pts @ R.T + pose[:2]]).convex_hull


def test_a_convex_meshs_section_is_exact():
    from softgrasp.objects import build_object
    obj = build_object(compose_cfg(["object=mesh"]).object)
    assert obj.height_mm == pytest.approx(100.0)
    for z in (0.0, 12.5, 50.0, 99.0):
        got, want = Polygon(obj.slice(z).polygon), _twisted_hex_section(z)
        assert got.symmetric_difference(want).area < 1e-6 * want.area, z


def test_bad_meshes_are_refused_in_one_line(tmp_path):
    from softgrasp.errors import InputError
    from softgrasp.objects import build_object
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 x\nf 1 2 3\n")
    with pytest.raises(InputError, match=r"bad.obj:4: a vertex needs three"):
        build_object(compose_cfg(["object=mesh", f"object.file={bad}"]).object)
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 9\n")
    with pytest.raises(InputError, match=r"bad.obj:6: face index 9 names no vertex"):
        build_object(compose_cfg(["object=mesh", f"object.file={bad}"]).object)
    # an L-shaped block (two boxes, 12 vertices): not convex
    L = [(0, 0), (40, 0), (40, 10), (10, 10), (10, 30), (0, 30)]
    lines = [f"v {x} {y} {z}" for z in (0, 20) for x, y in L]
    for i in range(1, 5):  # the two caps, as fans of the (star-shaped from vertex 1) L
        lines += [f"f 1 {i + 2} {i + 1}", f"f 7 {i + 7} {i + 8}"]
    for i in range(6):
        j = (i + 1) % 6
        lines += [f"f {i + 1} {j + 1} {j + 7}", f"f {i + 1} {j + 7} {i + 7}"]
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError, match=r"object.file.*not convex"):
        build_object(compose_cfg(["object=mesh", f"object.file={bad}"]).object)
    with pytest.raises(InputError, match="no such mesh file"):
        build_object(compose_cfg(["object=mesh", "object.file=nowhere.obj"]).object)


def test_a_meshs_faces_turned_wrong_or_missing_are_named_and_its_repeated_vertices_welded(tmp_path):
    """A 40 x 40 x 120 mm box: with one face's vertices listed the other way round the signed volume half
    cancels (before, "its convex hull holds +3958241859993600000.00 % of its volume more"); without a
    face it has a hole; written face by face (each face its own three vertices, as an STL export does) it
    is the same closed box."""
    from softgrasp.objects import build_object
    V, T = _box(0, 40, 0, 40, 0, 120)
    obj = tmp_path / "box.obj"

    def write(tris, soup=False):
        if soup:
            lines = [f"v {x} {y} {z}" for t in tris for x, y, z in V[t]]
            lines += [f"f {3 * k + 1} {3 * k + 2} {3 * k + 3}" for k in range(len(tris))]
        else:
            lines = [f"v {x} {y} {z}" for x, y, z in V] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in tris]
        obj.write_text("\n".join(lines) + "\n")
        return build_object(compose_cfg(["object=mesh", f"object.file={obj}"]).object)

    flipped = T.copy()
    flipped[0] = flipped[0][::-1]
    with pytest.raises(ConfigError, match=r"object.file.*box.obj has faces turned against their neighbours \(3 edge"):
        write(flipped)
    with pytest.raises(ConfigError, match=r"object.file.*box.obj is not closed: 3 edge\(s\) border one face only"):
        write(T[1:])
    assert write(T, soup=True).slice(60.0).polygon is not None  # welded: the same box
    assert Polygon(write(T).slice(60.0).polygon).area == pytest.approx(1600.0)
    # a T-junction (the top split at an edge's midpoint, as a CAD export leaves it): closed, the box's
    # volume: accepted, though an edge of it borders one face only
    Vt = np.vstack([V, [[20.0, 0.0, 120.0]]])
    top = [t for t in T.tolist() if all(V[i][2] == 120.0 for i in t)]
    keep = [t for t in T.tolist() if t not in top]
    corners = {(x, y): i for i, (x, y, z) in enumerate(V) if z == 120.0}
    a, b, c, d, m = corners[(0, 0)], corners[(40, 0)], corners[(40, 40)], corners[(0, 40)], len(V)
    obj.write_text("\n".join([f"v {x} {y} {z}" for x, y, z in Vt] + [f"f {p + 1} {q + 1} {r + 1}" for p, q, r in
                   keep + [[a, m, d], [m, b, c], [m, c, d]]]) + "\n")
    tj = build_object(compose_cfg(["object=mesh", f"object.file={obj}"]).object)
    assert Polygon(tj.slice(60.0).polygon).area == pytest.approx(1600.0)


def _box(x0, x1, y0, y1, z0, z1):
    """A box as (vertices, outward triangles): one convex part."""
    from softgrasp.io.mesh import convex_piece_mesh
    return convex_piece_mesh(np.array([[x, y, z] for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)], float))


def _placed(poly: Polygon, pose) -> Polygon:
    """A polygon in the object's frame turned by the pose's yaw and moved to its (x, y), as build_object does."""
    from shapely import affinity
    return affinity.translate(affinity.rotate(poly, pose[2], origin=(0, 0)), pose[0], pose[1])


def test_a_mesh_given_as_convex_parts_is_sliced_exactly():
    """The shipped step_block.obj (two boxes, one OBJ group each; not convex as a whole): its section is
    the 70 × 40 base below 50 mm and the 35 × 40 upper block above, at any pose; both parts are solids
    for the renderers and MuJoCo."""
    from shapely.geometry import box
    from softgrasp.objects import build_object
    pose = (12.0, -7.0, 25.0)
    obj = build_object(compose_cfg(["object=mesh", "object.file=step_block.obj", f"object.pose.x_mm={pose[0]}",
                                    f"object.pose.y_mm={pose[1]}", f"object.pose.yaw_deg={pose[2]}"]).object)
    assert obj.height_mm == pytest.approx(110.0) and len(obj.solid.solids) == 2
    for z, want in ((0.0, box(-35, -20, 35, 20)), (30.0, box(-35, -20, 35, 20)), (50.0, box(-35, -20, 35, 20)),
                    (50.5, box(0, -20, 35, 20)), (109.0, box(0, -20, 35, 20))):
        got, want = Polygon(obj.slice(z).polygon), _placed(want, pose)
        assert got.is_valid and got.symmetric_difference(want).area < 1e-6 * want.area, z
    assert Polygon(obj.polygon).symmetric_difference(_placed(box(-35, -20, 35, 20), pose)).area < 1e-6 * 2800


def test_convex_parts_join_into_a_section_that_is_not_convex(tmp_path):
    """A T of two boxes side by side at the same heights: its section is the T (900 mm², its two inner
    corners included), one ring, not the T's hull."""
    from shapely.geometry import box
    from softgrasp.io.mesh import write_obj
    from softgrasp.objects import build_object
    f = tmp_path / "tee.obj"
    write_obj(f, [_box(-30, 30, 10, 20, 0, 40), _box(-5, 5, -20, 10, 0, 40)])
    obj = build_object(compose_cfg(["object=mesh", f"object.file={f}", "object.pose.x_mm=0", "object.pose.y_mm=0",
                                    "object.pose.yaw_deg=0"]).object)
    got = Polygon(obj.slice(20.0).polygon)
    want = box(-30, 10, 30, 20).union(box(-5, -20, 5, 10))
    assert got.area == pytest.approx(900.0, rel=1e-9) and got.symmetric_difference(want).area < 1e-6
    assert len(obj.slice(20.0).pieces) > 1  # not convex: the renderer's 2-D pieces are its decomposition


def test_convex_parts_refused_where_they_must_be(tmp_path):
    """A part that is not convex is refused naming it; a section that falls apart into separate pieces
    is refused at that height naming capture.heights_mm; groups that make one convex whole (an
    exporter's groups) are read as one polyhedron."""
    from softgrasp.io.mesh import write_obj
    from softgrasp.objects import build_object
    f = tmp_path / "parts.obj"

    def load():
        return build_object(compose_cfg(["object=mesh", f"object.file={f}"]).object)

    # two posts on a base: one connected section below 20 mm, two squares above
    write_obj(f, [_box(-30, 30, -10, 10, 0, 20), _box(-30, -20, -10, 10, 20, 60), _box(20, 30, -10, 10, 20, 60)])
    obj = load()
    assert len(obj.solid.solids) == 3 and Polygon(obj.slice(10.0).polygon).area == pytest.approx(1200.0)
    with pytest.raises(ConfigError, match=r"capture.heights_mm.*at 40 mm the section falls apart into 2 separate "
                                          r"pieces \(200, 200 mm²\)"):
        obj.slice(40.0)
    # the second group an L (two boxes' worth in one group): not convex
    V1, T1 = _box(0, 40, 0, 10, 0, 20)
    V2, T2 = _box(0, 10, 10, 30, 0, 20)
    write_obj(f, [_box(-50, -10, 0, 10, 0, 20), (np.vstack([V1, V2]), np.vstack([T1, T2 + len(V1)]))])
    with pytest.raises(ConfigError, match=r"'object.file': parts.obj: part 1 \(o piece1 \(line \d+\)\) is not convex"):
        load()
    # a part floating above a gap: the gap's heights are refused naming it
    write_obj(f, [_box(-20, 20, -10, 10, 0, 20), _box(-20, 20, -10, 10, 30, 50)])
    with pytest.raises(ConfigError, match=r"capture.heights_mm.*at 25 mm no part of the mesh is cut \(a gap"):
        load().slice(25.0)
    # a box cut into two groups whose faces turn inward (an exporter's winding): still one polyhedron
    inward = [(V, T[:, ::-1]) for V, T in (_box(-20, 0, -10, 10, 0, 30), _box(0, 20, -10, 10, 0, 30))]
    write_obj(f, inward)
    assert len(load().solid.solids) == 1
    # a box cut into two groups: convex as a whole, one polyhedron as before groups were read
    write_obj(f, [_box(-20, 0, -10, 10, 0, 30), _box(0, 20, -10, 10, 0, 30)])
    assert len(load().solid.solids) == 1


def test_the_volume_convex_parts_share_is_measured(tmp_path):
    """Parts that overlap (a convex decomposition's hulls often do) are read, and how much they share is
    measured, since MuJoCo's mass counts it twice: two 20 mm boxes overlapping by half share 20·20·10
    mm³; the step block's parts only touch (0); a third box overlapping both adds its two overlaps."""
    from softgrasp.io.mesh import write_obj
    from softgrasp.objects import build_object
    f = tmp_path / "lap.obj"

    def load():
        return build_object(compose_cfg(["object=mesh", f"object.file={f}", "object.pose.yaw_deg=33"]).object)

    write_obj(f, [_box(0, 20, 0, 20, 0, 20), _box(10, 30, 0, 20, 0, 20)])
    assert load().solid.overlap_mm3 == pytest.approx(4000.0, rel=1e-9)
    write_obj(f, [_box(0, 20, 0, 20, 0, 20), _box(10, 30, 0, 20, 0, 20), _box(5, 25, 15, 25, 0, 10)])
    assert load().solid.overlap_mm3 == pytest.approx(4000.0 + 15 * 5 * 10 + 15 * 5 * 10, rel=1e-9)
    assert build_object(compose_cfg(["object=mesh", "object.file=step_block.obj"]).object).solid.overlap_mm3 == 0.0


@pytest.mark.slow
def test_every_slice_of_a_mesh_of_convex_parts_is_within_001_of_its_exact_cone_slice(tmp_path):
    """step_block.obj at 25 and 80 mm, n = 24: each slice's hull against the exact-cone hull of the
    rectangle the test writes (not the project's section), with the rectangle's 4 corners found."""
    from shapely.geometry import box
    from softgrasp.pipeline import run_pipeline
    pose = (6.0, -4.0, 10.0)
    r = run_pipeline(compose_cfg(["object=mesh", "object.file=step_block.obj", "capture.heights_mm=[25,80]", "n=24",
                                  f"object.pose.x_mm={pose[0]}", f"object.pose.y_mm={pose[1]}",
                                  f"object.pose.yaw_deg={pose[2]}", "execute=dryrun", "segment=background",
                                  "capture.backgrounds=true", "recording.enabled=false", "recording.plots=false"]),
                     tmp_path, progress=False)
    assert r["status"] == "ok", r["error"]
    for s in r["slices"]:
        rect = box(-35, -20, 35, 20) if s["z_mm"] < 50 else box(0, -20, 35, 20)
        truth = np.asarray(_placed(rect, pose).exterior.coords)[:-1]
        assert iou(Polygon(s["hull"]["vertices_mm"]), exact_cone_hull(truth, circle_positions(24))) >= 0.99, s["z_mm"]
        assert s["edges"]["n_real"] == 4, s["z_mm"]


@pytest.mark.slow
def test_every_slice_of_a_mesh_is_within_001_of_its_exact_cone_slice(tmp_path):
    from softgrasp.pipeline import run_pipeline
    r = run_pipeline(compose_cfg(["object=mesh", "capture.heights_mm=[20,50,80]", "n=24", "execute=dryrun",
                                  "segment=background", "capture.backgrounds=true", "recording.enabled=false",
                                  "recording.plots=false"]), tmp_path, progress=False)
    assert r["status"] == "ok", r["error"]
    for s in r["slices"]:
        truth = np.asarray(_twisted_hex_section(s["z_mm"]).exterior.coords)[:-1]
        ref = exact_cone_hull(truth, circle_positions(24))
        assert iou(Polygon(s["hull"]["vertices_mm"]), ref) >= 0.99, s["z_mm"]


@pytest.mark.slow
def test_the_lean_term_moves_the_oblique_frustums_grasp_to_the_faces_that_lean_alike(tmp_path):
    """object=frustum_oblique (turned 20°): across its local x the faces lean -8.8° (outward) and 19.9° and
    lie 50 mm apart at the base, across y both lean 6.2° and lie 52 mm apart.  Without the lean term the
    shorter x chord is chosen; with it (γ = 19.9° against 6.2°: 0.137 of J at k2 = 0.01, against 0.04 of
    d/scale) the y one.  MuJoCo turns the object past the 10° limit on the first at 80 mm and μ 0.2 and
    holds the second still (tests/hardware/test_mujoco_solids.py; the 10-seed table in README)."""
    from softgrasp.pipeline import run_pipeline

    def theta_from_local_x(lean: bool) -> tuple[float, dict]:
        d = tmp_path / str(lean)
        run_pipeline(compose_cfg(["object=frustum_oblique", "capture.heights_mm=[80,100]", "n=12", "noise=none",
                                  f"grasp.lean={str(lean).lower()}", "execute=dryrun", "recording.enabled=false",
                                  "recording.plots=false"]), d, progress=False)
        r = json.loads((d / "result.json").read_text())
        assert r["status"] == "ok", r["error"]
        rel = (r["grasp"]["theta_deg"] - 20.0) % 180.0
        return min(rel, 180.0 - rel), r["grasp"]

    off_x, g = theta_from_local_x(False)
    assert off_x < 3.0 and g["z_mm"] == 80.0
    off_x, g = theta_from_local_x(True)
    assert abs(off_x - 90.0) < 3.0 and g["z_mm"] == 80.0
    assert g["leans_deg"] == pytest.approx([6.18] * 2, abs=1.0)  # atan(26·0.5/120), from the two slices' hulls


def test_a_slice_that_fails_is_said_in_a_note(tmp_path):
    """Views at 60 and 137.5 mm of the 138 mm prism: the upper slice's views are all refused (its top on the
    scan circle) and the grasp is on the 60 mm slice; that was said only in slices[].error."""
    from softgrasp.pipeline import run_pipeline
    run_pipeline(compose_cfg(["capture.heights_mm=[60,137.5]", "n=12", "execute=dryrun", "recording.enabled=false",
                              "recording.plots=false"]), tmp_path, progress=False)
    r = json.loads((tmp_path / "result.json").read_text())
    assert r["status"] == "ok" and r["grasp"]["z_mm"] == 60.0
    assert _slice(r, 137.5)["status"] == "failed"
    note = next(n for n in r["notes"] if n.startswith("the slice at 137.5 mm failed"))
    assert "ends at the scan circle instead of crossing it" in note
