"""Issue 12: what the segmentation cannot see fails in one line naming the stage and what to try.

One recording (a blue prism, 8 views, noise=paper, with its background pass) and three datasets
made from it, each with a known answer:

* the blue prism under ``segment=redness``: nothing red anywhere;
* the empty scene: the background pass as the views, and a second take of it (its own noise,
  as a lab's second pass would have) as their backgrounds: no object under any segmentation,
  and under ``segment=background`` the sensor noise must not become one;
* each view given the background of the next pose (45° on): refused by ``segment=background``;
  and the same for most views only: the few left do not make a hull.

And the correct backgrounds: the mismatch check keeps quiet and the hull is as accurate as ever.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from softgrasp.camera.model import build_camera
from softgrasp.errors import StageError
from softgrasp.hardware.sim.rig import SimRig
from softgrasp.io.dataset import read_dataset, write_dataset
from softgrasp.objects import build_object
from softgrasp.pipeline import run_pipeline
from softgrasp.tools.record import record

from .conftest import compose_cfg

N = 8
SCENE = ["object=rect_prism", "object.pose.x_mm=10", "object.color_bgr=[200,80,40]", "noise=paper", f"n={N}",
         "capture.backgrounds=true"]
REPLAY = ["execute=dryrun", "recording.enabled=false", "recording.plots=false", f"n={N}"]
REDNESS_HINT = ("is the object what the segmentation looks for (segment=redness finds a red object)? try "
                "segment=background with a background pass, or segment=color")


def _copy(ds, out: Path, images=None, backgrounds=None) -> Path:
    """``ds`` written to ``out`` with other images and/or backgrounds (same poses, camera, truth)."""
    n = len(ds)
    write_dataset(out, ds.camera, ds.grasp_plane_z_mm, ds.views,
                  images if images is not None else [ds.load_image(i) for i in range(n)],
                  truth_cross_section_mm=ds.truth_cross_section_mm, truth_object=ds.truth_object,
                  truth_corners=ds.truth_corners, truth_height_mm=ds.truth_height_mm,
                  backgrounds=backgrounds if backgrounds is not None else [ds.load_background(i) for i in range(n)])
    return out


@pytest.fixture(scope="module")
def datasets(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("silhouettes")
    cfg = compose_cfg(SCENE)
    record(cfg, root / "blue", progress=False)
    ds = read_dataset(root / "blue")
    bgs = [ds.load_background(i) for i in range(N)]
    # a second take of the empty scene from the same true poses, with noise of its own (another seed)
    again = SimRig(cfg.capture, build_camera(cfg), build_object(cfg.object), cfg.noise, int(cfg.seed) + 1)
    second = [again.background(i, ds.views[i].true_pose) for i in range(N)]
    shifted = bgs[1:] + bgs[:1]  # view i gets the background of pose i + 1
    return {"blue": root / "blue",
            "empty": _copy(ds, root / "empty", images=bgs, backgrounds=second),
            "shifted": _copy(ds, root / "shifted", backgrounds=shifted),
            # views 3, 5, 7 keep theirs: three views around the object, fewer than half
            "mostly_shifted": _copy(ds, root / "mostly_shifted",
                                    backgrounds=[bgs[i] if i in (3, 5, 7) else shifted[i] for i in range(N)])}


def _fails(tmp_path, dataset: Path, extra: list[str]) -> tuple[str, dict]:
    """Replay ``dataset``; the StageError's message and result.json."""
    with pytest.raises(StageError) as e:
        run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={dataset}"] + REPLAY + extra), tmp_path,
                     progress=False)
    res = json.loads((tmp_path / "result.json").read_text())
    assert res["status"] == "failed" and res["error"] == {"type": "StageError", "message": str(e.value)}
    return str(e.value), res


@pytest.mark.slow
def test_a_blue_prism_under_the_red_segmentation_fails_saying_what_to_try(datasets, tmp_path):
    msg, res = _fails(tmp_path, datasets["blue"], [])
    assert msg == ("hull: only 0 usable views, need at least 3; no object on the scan circle (nothing red at the "
                   f"grasp plane's height in this view) in {N} of {N} views: {REDNESS_HINT}")
    assert [v["error"] for v in res["views"]] == [
        f"scan_circle, view {i}: no object on the scan circle (nothing red at the grasp plane's height in this view)"
        for i in range(N)]


@pytest.mark.slow
@pytest.mark.parametrize("segment, nothing, hint", [
    ("redness", "nothing red", REDNESS_HINT),
    ("background", "nothing differs from the background",
     "is the object in front of the cameras, and was the background pass taken without it?"),
], ids=["redness", "background"])
def test_the_empty_scene_fails_saying_nothing_is_there(datasets, tmp_path, segment, nothing, hint):
    msg, res = _fails(tmp_path, datasets["empty"], [f"segment={segment}"])
    assert msg == (f"hull: only 0 usable views, need at least 3; no object on the scan circle ({nothing} at the "
                   f"grasp plane's height in this view) in {N} of {N} views: {hint}")
    assert all(v["status"] == "skipped" and "no object on the scan circle" in v["error"] for v in res["views"])


_MISMATCH = (r"the background differs from the view over (\d+)(?:–(\d+))? % of the lit image \(by \d+(?:–\d+)? "
             r"levels in the median there; the sensor noise σ is [\d.]+(?:–[\d.]+)? levels\)")
_MISMATCH_ADVICE = ": is it from another pose? re-record the background pass at this pose " \
                   "(segment.max_changed_fraction=0.5)"


@pytest.mark.slow
def test_the_background_of_another_pose_fails_in_one_line_on_the_command_line(datasets, tmp_path):
    p = subprocess.run([sys.executable, "-m", "softgrasp", "run", "capture=replay",
                        f"capture.dataset={datasets['shifted']}", "segment=background", *REPLAY,
                        f"hydra.run.dir={tmp_path}"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 2
    errors = [ln for ln in re.split(r"[\r\n]+", p.stderr) if ln.startswith("softgrasp: error:")]
    assert len(errors) == 1, p.stderr
    m = re.fullmatch(r"softgrasp: error: hull: only 0 usable views, need at least 3; " + _MISMATCH
                     + f" in {N} of {N} views" + re.escape(_MISMATCH_ADVICE), errors[0])
    assert m, errors[0]
    assert int(m.group(1)) > 50  # the smallest share refused: above segment.max_changed_fraction
    res = json.loads((tmp_path / "result.json").read_text())
    assert res["status"] == "failed"
    for i, v in enumerate(res["views"]):
        assert re.fullmatch(rf"segment, view {i}: " + _MISMATCH + re.escape(_MISMATCH_ADVICE), v["error"]), v["error"]


@pytest.mark.slow
def test_most_views_refused_fail_the_run_in_one_line(datasets, tmp_path):
    msg, res = _fails(tmp_path, datasets["mostly_shifted"], ["segment=background"])
    assert re.fullmatch(rf"checks: only 3 of {N} views show an object \(" + _MISMATCH
                        + rf" in 5 of {N} views \(views 0-2, 4, 6\)" + re.escape(_MISMATCH_ADVICE)
                        + r"\); a hull from so few is not to be trusted \(checks.min_used_fraction=0.5\)", msg), msg
    assert [v["status"] for v in res["views"]] == ["used" if i in (3, 5, 7) else "skipped" for i in range(N)]
    assert res["consistency"]["views_used"] == 3


@pytest.mark.slow
def test_the_right_backgrounds_are_not_refused(datasets, tmp_path):
    res = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={datasets['blue']}", "segment=background"]
                                   + REPLAY), tmp_path, progress=False)
    assert res["status"] == "ok" and all(v["status"] == "used" for v in res["views"])
    # the bar test_segment_background.py sets for a blue prism by background difference at noise=paper
    assert res["metrics"]["iou_vs_exact"] >= 0.99, res["metrics"]["iou_vs_exact"]


def test_a_background_pass_the_segmentation_does_not_read_is_noted(datasets, tmp_path):
    """segment=color on a dataset with a background pass ends ok (the blue prism is there to find) and
    says that the pass went unread; segment=background, which reads it, says nothing of the kind."""
    color = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={datasets['blue']}", "segment=color"]
                                     + REPLAY), tmp_path / "color", progress=False)
    assert color["status"] == "ok"
    unread = [n for n in color["notes"] if "background pass" in n]
    assert unread == [f"{N} of {N} views have a background pass that segment=color does not read: segment=background "
                      "unmixes each pixel against its own background (before a striped wall: red prism 0.990 against "
                      "redness's 0.980, README)"]
    background = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={datasets['blue']}",
                                           "segment=background"] + REPLAY), tmp_path / "background", progress=False)
    assert not any("background pass" in n for n in background["notes"])


@pytest.fixture(scope="module")
def tri12(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("tri12")
    record(compose_cfg(["object=tri_prism", "noise=paper", "n=12"]), d / "tri", progress=False)
    return d / "tri"


def _rewritten(ds, out: Path, views=None, images=None) -> Path:
    """``ds`` written to ``out`` with other view rows (poses) and/or images, its camera and truth kept."""
    write_dataset(out, ds.camera, ds.grasp_plane_z_mm, views if views is not None else ds.views,
                  images if images is not None else [ds.load_image(i) for i in range(len(ds))],
                  truth_cross_section_mm=ds.truth_cross_section_mm, truth_object=ds.truth_object,
                  truth_corners=ds.truth_corners, truth_height_mm=ds.truth_height_mm)
    return out


def test_poses_turned_against_their_images_fail_saying_by_how_much(tri12, tmp_path):
    """Every recorded yaw 2° too large (a dataset's yaw_deg column, or an arm's): each view's wedge turned 2°
    about its camera.  The views (8 of the 12 replayed) disagree, and the message had blamed the
    segmentation; turned back by about 2° they agree, and the message says so."""
    import dataclasses

    ds = read_dataset(tri12)
    turned = _rewritten(ds, tmp_path / "yaw2", views=[dataclasses.replace(v, yaw_deg=v.yaw_deg + 2.0) for v in ds.views])
    msg, _ = _fails(tmp_path / "run", turned, [])
    assert msg.startswith("checks: the views disagree") and "\n" not in msg
    turn = float(re.search(r"they agree once every view is turned by ([-+][0-9.]+)° about its camera", msg).group(1))
    assert abs(turn + 2.0) <= 0.25 and "yaw" in msg  # the grid of turns tried is 0.25° (measured: -2.25° here)
    assert "segmentation" not in msg


def test_one_view_replayed_at_another_pose_is_left_out(tmp_path):
    """A red triangular prism, 12 views; view 3's image replaced by view 0's (30° round the circle): its
    silhouette cuts the hull the others allow, and one edge of 24 disagrees.  By default (checks.drop_views=1)
    view 3 is left out and the hull is the other 11's; with checks.drop_views=0 the run keeps it, says so
    (fewer than the 10 % that fail a run), naming the view that leaving out makes every edge agree."""
    record(compose_cfg(["object=tri_prism", "noise=paper", "n=12"]), tmp_path / "tri", progress=False)
    ds = read_dataset(tmp_path / "tri")
    images = [ds.load_image(i) for i in range(12)]
    images[3] = images[0]
    write_dataset(tmp_path / "dup", ds.camera, ds.grasp_plane_z_mm, ds.views, images,
                  truth_cross_section_mm=ds.truth_cross_section_mm, truth_object=ds.truth_object,
                  truth_corners=ds.truth_corners, truth_height_mm=ds.truth_height_mm)
    over = ["capture=replay", f"capture.dataset={tmp_path / 'dup'}", "execute=dryrun", "recording.enabled=false",
            "recording.plots=false", "n=12"]
    run_pipeline(compose_cfg(over + ["checks.drop_views=0"]), tmp_path / "kept", progress=False)
    r = json.loads((tmp_path / "kept" / "result.json").read_text())
    assert r["status"] == "ok" and r["consistency"]["edges_disagreeing"] == 1
    note = next(n for n in r["notes"] if "outside the hull the other views allow" in n)
    assert "without view 3 every edge agrees" in note and "check view 3" in note
    assert r["metrics"]["area_ratio_vs_exact"] < 0.98  # the hull is cut indeed: the note is not a false alarm
    run_pipeline(compose_cfg([o for o in over if not o.startswith("recording.enabled")]), tmp_path / "run",
                 progress=False)
    r = json.loads((tmp_path / "run" / "result.json").read_text())
    from rerun.chunk import RrdReader

    texts = {"/summary": [], "/log": []}
    for ch in RrdReader(str(tmp_path / "run" / "run.rrd")).store().stream():
        if str(ch.entity_path) in texts:
            d = ch.to_record_batch().to_pydict()
            texts[str(ch.entity_path)] += [t[0] for t in d.get("TextDocument:text", d.get("TextLog:text", []))]
    assert any("views left out" in t and ": 3" in t for t in texts["/summary"])  # the recording says so too
    assert any(t.startswith("view 3 left out by the checks") for t in texts["/log"])
    assert r["status"] == "ok" and r["consistency"]["edges_disagreeing"] == 0
    assert [d["view"] for d in r["consistency"]["dropped_views"]] == [3] and r["consistency"]["views_used"] == 11
    # view 0's silhouette seen from view 3's pose: one edge lies 2.8° beyond the hull, and the hull was cut (above)
    assert r["views"][3]["status"] == "dropped" and "reached beyond the hull" in r["views"][3]["error"]
    assert any(n.startswith("checks: view 3 left out") for n in r["notes"])
    # the exact-cone hull is of the 12 true poses; the 11 views' hull is within a few tenths of a percent of it
    assert r["metrics"]["iou_vs_exact"] > 0.99 and r["metrics"]["area_ratio_vs_exact"] > 0.995
