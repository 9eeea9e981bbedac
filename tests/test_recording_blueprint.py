"""The layout a run.rrd opens with, read back from the file (softgrasp.viz.recording.read_blueprint).

The reference framing is computed here from result.json's geometry, not from the recorder's state.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from softgrasp.pipeline import run_pipeline
from softgrasp.viz.recording import RunRecorder, _nice_ticks, read_blueprint, read_entity_paths
from tests.conftest import compose_cfg


def _views(bp: dict) -> dict[str, dict]:
    """Display name -> (view path, its components)."""
    out = {}
    for path, comps in bp.items():
        name = comps.get("ViewBlueprint:display_name")
        if name is not None and path.startswith("/view/"):
            out[name[0]] = {"path": path, **comps}
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("bp")
    cfg = compose_cfg(["object=rect_prism", "object.pose.x_mm=13", "object.pose.y_mm=-8", "object.pose.yaw_deg=17",
                       "n=8", "execute=dryrun"])
    res = run_pipeline(cfg, d, progress=False)
    return d, res


def test_the_recording_opens_on_the_view_timeline_following_to_the_last_view(run):
    d, _ = run
    bp = read_blueprint(d / "run.rrd")
    tp = bp["/time_panel"]
    assert tp["TimePanelBlueprint:timeline"] == ["view"]
    assert tp["TimePanelBlueprint:play_state"] == [3]  # rerun's PlayState: 1 paused, 2 playing, 3 following


def test_the_grasp_plane_is_seen_from_above_framed_on_the_hull(run):
    d, res = run
    bp = read_blueprint(d / "run.rrd")
    views = _views(bp)
    plane = views["grasp plane, from above (world mm)"]
    eye = bp[plane["path"] + "/EyeControls3D"]
    pts = np.vstack([np.asarray(res["hull"]["vertices_mm"], float), np.asarray(res["grasp"]["contacts_mm"], float)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    target = np.asarray(eye["EyeControls3D:look_target"][0])
    position = np.asarray(eye["EyeControls3D:position"][0])
    z = float(res["views"][0]["z_mm"])
    # the target is inside the hull's box (the truth and exact-cone hull are within a mm of it) ...
    assert np.all(target[:2] > lo - 2) and np.all(target[:2] < hi + 2) and target[2] == pytest.approx(z)
    # ... the eye straight above it, at a height that frames the hull, not the 200 mm camera ring
    assert position[:2] == pytest.approx(target[:2], abs=1e-6)
    extent = float((hi - lo).max())
    assert 0.8 * extent < position[2] - target[2] < 3.5 * extent
    assert eye["EyeControls3D:eye_up"] == [[0.0, 1.0, 0.0]]
    # cones and cameras are in the recording, hidden in this panel
    for hidden in ("world/cones", "world/cameras"):
        assert bp[f"{plane['path']}/ViewContents/overrides/{hidden}/visualizers"]["EntityBehavior:visible"] == [False]
    paths, _ = read_entity_paths(d / "run.rrd")
    assert "/world/cameras" in paths and any(p.startswith("/world/cones/") for p in paths)


def test_the_panels_a_user_sees_first(run):
    d, _ = run
    bp = read_blueprint(d / "run.rrd")
    views = _views(bp)
    for name, kind, origin in [("view: image, mask, scan", "2D", "/"), ("h(θ) [mm] vs θ [deg]", "2D", "/plots2d/h"),
                               ("J(θ) vs θ [deg]", "2D", "/plots2d/J"), ("result", "TextDocument", "/summary"),
                               ("log", "TextLog", "/log")]:
        assert views[name]["ViewBlueprint:class_identifier"] == [kind], name
        assert views[name]["ViewBlueprint:space_origin"] == [origin], name
    # the PNG plots, each in a panel of the "plots" tab
    for png in (p.stem for p in (d / "plots").glob("*.png")):
        assert views[png]["ViewBlueprint:space_origin"] == [f"/plots/{png}"]
    tabs = [c for c in bp.values() if c.get("ContainerBlueprint:container_kind") == [1]]  # rerun's Tabs
    assert len(tabs) == 1 and len(tabs[0]["ContainerBlueprint:contents"]) == 4  # run, plots, log, curves on θ
    names = {c.get("ContainerBlueprint:display_name", [None])[0] for c in bp.values()}
    assert {"run", "plots", "curves on θ"} <= names


def test_the_curves_and_the_result_are_static_so_they_show_on_any_timeline(run):
    """h(θ) and J(θ) are drawn as static 2-D plots (a time series shows only on its own timeline)."""
    from rerun.chunk import RrdReader

    d, res = run
    reader = RrdReader(str(d / "run.rrd"))
    static = {str(ch.entity_path) for ch in reader.store().stream() if ch.is_static}
    for e in ("/plots2d/h/curve", "/plots2d/J/curve", "/plots2d/J/chosen", "/summary", "/world/hull", "/world/legend"):
        assert e in static, e
    assert read_blueprint(d / "run.rrd")  # and the layout is there to show them


def test_the_summary_says_the_grasp_and_both_ious(tmp_path):
    """The "result" panel's text, from the typed results as the pipeline logs them."""
    d = tmp_path
    cfg = compose_cfg(["object=tri_prism", "object.pose.x_mm=13", "object.pose.y_mm=-8", "n=8", "execute=dryrun"])
    res = run_pipeline(cfg, d, progress=False)
    from rerun.chunk import RrdReader

    reader = RrdReader(str(d / "run.rrd"))
    text = None
    for ch in reader.store().stream():
        if str(ch.entity_path) == "/summary":
            text = ch.to_record_batch().to_pydict()["TextDocument:text"][-1][0]
    assert text is not None
    m = res["metrics"]
    assert f"IoU {m['iou']:.3f} vs truth" in text and f"{m['iou_vs_exact']:.3f} vs the exact-cone hull" in text
    assert f"grasp θ = {res['grasp']['theta_deg']:.2f}°" in text
    assert f"{res['edges']['n_real']} real corner" in text
    assert "not simulated" in text  # dryrun


def test_real_corners_are_drawn_once_each(tmp_path):
    """Several hull vertices a fraction of a mm apart make one corner: one marker per real_points."""
    rec = RunRecorder(tmp_path / "r.rrd", "corners")
    hull = np.array([[0, 0], [0.2, 0.0], [10, 0], [10, 10], [0, 10]], float)
    rec.plane(0.0, np.zeros((0, 2)), hull, np.array([True, True, True, True, False]),
              real_points=np.array([[0.1, 0.0], [10, 0], [10, 10]]))
    rec.close()
    from rerun.chunk import RrdReader

    for ch in RrdReader(str(tmp_path / "r.rrd")).store().stream():
        cols = ch.to_record_batch().to_pydict()
        if str(ch.entity_path) == "/world/vertices/real":
            assert len(cols["Points3D:positions"][-1]) == 3
        if str(ch.entity_path) == "/world/vertices/fake":
            assert len(cols["Points3D:positions"][-1]) == 1


@pytest.mark.parametrize("lo, hi, expect", [(0.0, 360.0, [0.0, 100.0, 200.0, 300.0]),
                                            (0.93, 2.61, [1.0, 1.5, 2.0, 2.5])])
def test_tick_values_are_round(lo, hi, expect):
    assert _nice_ticks(lo, hi) == pytest.approx(expect)


def test_a_run_folder_names_its_recording(tmp_path):
    from softgrasp.tools.view import main, recording_path, viewer_url

    (tmp_path / "run.rrd").write_bytes(b"")
    assert recording_path(tmp_path) == tmp_path / "run.rrd"
    url = viewer_url(9090, 9877)
    assert url.startswith("http://127.0.0.1:9090/") and "127.0.0.1%3A9877" in url and "localhost" not in url
    assert main([str(tmp_path / "missing")]) == 2
    assert main([str(tmp_path), "--print-url"]) == 0
