"""capture=replay: a recorded dataset gives the run that recorded it; the shipped datasets end to end."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from shapely.geometry import Polygon

from softgrasp.io.dataset import dataset_roots, read_dataset
from softgrasp.errors import ConfigError, InputError, StageError
from softgrasp.hardware.replay import ReplayRig, subset_indices, truth_object
from softgrasp.pipeline import run_pipeline

from .conftest import compose_cfg
from .helpers import exact_limit

DATASETS = Path(__file__).resolve().parent.parent / "datasets"
PAPER = ["rect_prism", "tri_prism", "circle_column", "half_cylinder"]
# what `datasets/README.md` says each was recorded with (besides object= and out=)
RECORDED_WITH = ["capture=sim", "noise=paper", "n=8", "object.pose.x_mm=13", "object.pose.y_mm=-8",
                 "object.pose.yaw_deg=17", "capture.band_rays=all", "noise.draw=image"]  # datasets/README.md
# differs between any two runs: identity and wall-clock times
VOLATILE = {"run_id", "timings_ms", "wall_time_ms"}


def _numbers(x, path=""):
    """Every leaf of a result.json, by path, without the volatile keys."""
    if isinstance(x, dict):
        out = {}
        for k, v in x.items():
            if k not in VOLATILE:
                out.update(_numbers(v, f"{path}/{k}"))
        return out
    if isinstance(x, list):
        out = {f"{path}#len": len(x)}
        for i, v in enumerate(x):
            out.update(_numbers(v, f"{path}[{i}]"))
        return out
    return {path: x}


def test_shipped_datasets_fit_and_are_listed():
    total = sum(f.stat().st_size for f in DATASETS.rglob("*") if f.is_file())
    assert total < 20_000_000, f"datasets/ is {total / 1e6:.2f} MB"
    readme = (DATASETS / "README.md").read_text()
    for name in PAPER:
        assert f"{name}_paper" in readme and f"object={name}" in readme
    assert DATASETS in [r.resolve() for r in dataset_roots()]


@pytest.mark.slow
def test_replay_gives_the_numbers_of_the_run_that_recorded_it(tmp_path):
    """tri_prism_paper was recorded from exactly this simulated run: every number of
    result.json (hull, edges, grasp, MuJoCo execution, metrics against the truth and the
    exact cones, per-view poses and scan angles) comes back bit for bit."""
    sim_ov = ["object=tri_prism", *[o for o in RECORDED_WITH if o != "capture=sim"]]
    sim = run_pipeline(compose_cfg(sim_ov), tmp_path / "sim", progress=False)
    rep = run_pipeline(compose_cfg(["capture=replay", "capture.dataset=tri_prism_paper", "n=8", "object=tri_prism"]),
                       tmp_path / "replay", progress=False)
    assert sim["status"] == rep["status"] == "ok"
    a = _numbers(json.loads((tmp_path / "sim" / "result.json").read_text()))
    b = _numbers(json.loads((tmp_path / "replay" / "result.json").read_text()))
    assert a == b
    assert "/metrics/iou_vs_exact" in b and "/execute/lift_mm" in b  # the exact-cone metrics and MuJoCo ran


@pytest.mark.slow
def test_a_smaller_n_takes_an_evenly_spaced_subset(tmp_path):
    ds = read_dataset(DATASETS / "rect_prism_paper")
    res = run_pipeline(compose_cfg(["capture=replay", "capture.dataset=rect_prism_paper", "n=4", "execute=dryrun"]),
                       tmp_path, progress=False)
    assert res["status"] == "ok" and subset_indices(8, 4) == [0, 2, 4, 6]
    for v, i in zip(res["views"], [0, 2, 4, 6]):
        assert (v["x_mm"], v["y_mm"], v["yaw_deg"]) == (ds.views[i].x_mm, ds.views[i].y_mm, ds.views[i].yaw_deg)
    assert subset_indices(36, 12)[:3] == [0, 3, 6] and subset_indices(10, 3) == [0, 3, 6]


@pytest.mark.slow
def test_more_views_asked_than_recorded_replays_them_all(tmp_path):
    res = run_pipeline(compose_cfg(["capture=replay", "capture.dataset=rect_prism_paper", "n=36", "execute=dryrun",
                                    "capture.grasp_plane_z_mm=80"]), tmp_path, progress=False)
    assert res["status"] == "ok" and res["n"] == 8 and len(res["views"]) == 8
    assert any("n=36 asked, 8 views" in note for note in res["notes"])
    # the grasp plane is the dataset's, not the config's
    assert res["execute"]["plan"]["grasp_mm"][2] == pytest.approx(69.0)


@pytest.mark.parametrize("overrides,error,needle", [
    (["capture.dataset=no_such_dataset"], InputError, "available: circle_column_paper"),
    (["capture.dataset=null"], ConfigError, "capture.dataset"),
    (["capture.extra.camera=mine"], ConfigError, "capture.extra.camera"),
])
@pytest.mark.slow
def test_replay_refuses_with_the_key(tmp_path, overrides, error, needle):
    cfg = compose_cfg(["capture=replay", "capture.dataset=rect_prism_paper", "n=8", "execute=dryrun", *overrides])
    with pytest.raises(error, match=needle):
        run_pipeline(cfg, tmp_path, progress=False)
    res = json.loads((tmp_path / "result.json").read_text())
    assert res["status"] == "failed" and needle.split(",")[0] in res["error"]["message"]


def test_a_broken_dataset_is_refused_with_file_and_line(tmp_path):
    d = tmp_path / "broken"
    shutil.copytree(DATASETS / "rect_prism_paper", d)
    lines = (d / "poses.csv").read_text().splitlines()
    lines[3] = lines[3].replace(lines[3].split(",")[1], "nan", 1)
    (d / "poses.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"poses\.csv:4: x_mm: 'nan' is not a finite number"):
        run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={d}", "n=8"]), tmp_path / "run", progress=False)


def test_truth_object_from_the_dataset(tmp_path):
    ds = read_dataset(DATASETS / "half_cylinder_paper")
    obj = truth_object(ds)
    assert obj.name == "half_cylinder" and obj.height_mm == 138.0
    assert np.array_equal(obj.polygon, ds.truth_cross_section_mm) and obj.corners.sum() == 2
    # clockwise in the file: the flags turn with their vertices; no height: twice the plane's
    ds.truth_cross_section_mm = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 0.0]])
    ds.truth_corners, ds.truth_height_mm = [True, False, True], None
    obj = truth_object(ds)
    assert obj.polygon.tolist() == [[10.0, 0.0], [0.0, 10.0], [0.0, 0.0]]
    assert obj.corners.tolist() == [True, False, True] and obj.height_mm == 138.0
    ds.truth_cross_section_mm = None
    assert truth_object(ds) is None


@pytest.mark.slow
def test_without_truth_there_are_no_metrics(tmp_path):
    d = tmp_path / "no_truth"
    shutil.copytree(DATASETS / "rect_prism_paper", d)
    doc = yaml.safe_load((d / "dataset.yaml").read_text())
    del doc["truth"]
    (d / "dataset.yaml").write_text(yaml.safe_dump(doc))
    rig = ReplayRig(compose_cfg(["capture=replay", f"capture.dataset={d}"]).capture)
    assert rig.truth is None and hasattr(rig, "true_pose")
    res = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={d}", "n=8", "execute=dryrun"]),
                       tmp_path / "run", progress=False)
    assert res["status"] == "ok" and res["metrics"] == {}


# ----------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def paper_runs(tmp_path_factory):
    out = {}
    for name in PAPER:
        d = tmp_path_factory.mktemp(name)
        res = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={name}_paper", "n=8", f"object={name}"]),
                           d, progress=False)
        ds = read_dataset(DATASETS / f"{name}_paper")
        true_xy = np.array([v.true_pose[:2] for v in ds.views])
        out[name] = (res, exact_limit(truth_object(ds), true_xy, res["k1"], res["k2"]))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", PAPER)
def test_replayed_paper_datasets(paper_runs, name):
    """Replaying the shipped recordings (8 views, noise=paper, object off-centre).

    Bounds, against what the method allows at these very poses (the exact-cone hull of
    the true camera centres, helpers.exact_limit), and measured in simulation with the
    same run (identical numbers, test above):

    | object | IoU vs truth | exact-cone IoU | IoU vs exact | real corners | angle error (limit) |
    | rect_prism    | 0.768 | 0.774 | 0.992 | 4 (4 true)         | 0.16° (0.00°) |
    | tri_prism     | 0.686 | 0.688 | 0.997 | 3 (3 true)         | 2.48° (2.66°) |
    | circle_column | 0.964 | 0.973 | 0.990 | 1 (0 true; limit 2) | 0.00° (0.02°) |
    | half_cylinder | 0.806 | 0.818 | 0.986 | 3 (2 true; limit 5) | 7.48° (7.18°) |

    Eight views leave a coarse hull (the exact cones themselves reach only 0.69-0.97),
    so the image-based hull is held to the exact cones: within 0.02 IoU of their IoU
    with the truth and 0.98 IoU with their hull.  The bearing errors behind that
    (≈ 0.02° mean, 0.08° max: the pose σ 0.05 mm of noise=paper alone is 0.014° at
    200 mm) cost ≤ 0.011 IoU here.  Corners: every true corner found; on the prisms no
    fake one; on the curved objects no more fakes than the exact-cone hull itself shows
    (with 8 views its vertices on a curve are far apart and turn like corners).  The
    grasp angle within 0.5° of the one planned on the exact-cone hull (as test_e2e).
    """
    res, lim = paper_runs[name]
    m = res["metrics"]
    assert res["status"] == "ok" and res["n"] == 8 and all(v["status"] == "used" for v in res["views"])
    assert m["exact_iou"] == pytest.approx(lim["iou"], abs=1e-9)
    assert m["iou"] >= lim["iou"] - 0.02
    assert m["iou_vs_exact"] >= 0.98
    # the column has no true corner: its recall is undefined (null, issue 14.9)
    assert m["edge_recall"] == (None if name == "circle_column" else 1.0)
    if name in ("rect_prism", "tri_prism"):
        assert res["edges"]["n_real"] == {"rect_prism": 4, "tri_prism": 3}[name]
        assert m["edge_precision"] == 1.0
    else:
        assert res["edges"]["n_real"] <= lim["n_real"]
    assert m["grasp_theta_error_deg"] <= lim["theta_error_deg"] + 0.5
    assert res["execute"]["success"] is True
    hull = Polygon(res["hull"]["vertices_mm"])
    assert hull.area == pytest.approx(res["hull"]["area_mm2"])


@pytest.mark.parametrize("edit,needle", [
    (lambda d: _sub(d / "poses.csv", ",true_yaw_deg", ",yaw_true"), r"poses\.csv:1: true-pose columns come all four "
                                                                      r"or none; missing true_yaw_deg"),
    (lambda d: _field(d / "poses.csv", 4, 6, "inf"), r"poses\.csv:4: true_x_mm: 'inf' is not a finite number"),
    (lambda d: _sub(d / "dataset.yaml", "height_mm: 138.0", "height_mm: -1"), r"dataset\.yaml:\d+: truth\.height_mm: -1"),
    (lambda d: _sub(d / "dataset.yaml", "provenance:\n", "provenance: 3\nold_provenance:\n"),
     r"dataset\.yaml:\d+: provenance: must be a mapping"),
])
def test_the_optional_truth_extensions_are_checked_too(tmp_path, edit, needle):
    d = tmp_path / "ds"
    shutil.copytree(DATASETS / "tri_prism_paper", d)
    edit(d)
    with pytest.raises(InputError, match=needle):
        read_dataset(d)


def _sub(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def _field(path: Path, line: int, col: int, value: str) -> None:
    lines = path.read_text().splitlines()
    row = lines[line - 1].split(",")
    row[col] = value
    lines[line - 1] = ",".join(row)
    path.write_text("\n".join(lines) + "\n")


def test_a_dataset_without_truth_is_planned_not_simulated(tmp_path):
    """Found in review: with the default execute=mujoco a capture without the true shape
    (a real rig; a dataset recorded without truth) failed after the whole capture.  It
    now plans and checks the grasp (as execute=dryrun), says so, and the run is ok."""
    bare = tmp_path / "bare"
    shutil.copytree(DATASETS / "rect_prism_paper", bare)
    doc = yaml.safe_load((bare / "dataset.yaml").read_text())
    del doc["truth"]
    (bare / "dataset.yaml").write_text(yaml.safe_dump(doc))
    cfg = compose_cfg(["capture=replay", f"capture.dataset={bare}", "recording.images=false",
                       "recording.plots=false"])
    assert cfg.execute._target_.endswith("MujocoExecute")
    res = run_pipeline(cfg, tmp_path / "run", progress=False)
    assert res["status"] == "ok"
    ex = res["execute"]
    assert ex["backend"] == "dryrun" and ex["requested_backend"] == "mujoco" and ex["simulated"] is False
    assert any("execute=mujoco needs the object's true shape" in n for n in res["notes"])
    # across the short side of the prism, recorded at yaw 17°
    assert res["grasp"]["theta_deg"] % 180 == pytest.approx(90.0 + 17.0, abs=2.0)
    assert "iou" not in res["metrics"]  # nothing to compare against


def test_a_dataset_of_two_views_says_so(tmp_path):
    """Found in review: the message ended in an empty 'unusable: '."""
    two = tmp_path / "two"
    shutil.copytree(DATASETS / "rect_prism_paper", two)
    lines = (two / "poses.csv").read_text().splitlines()
    (two / "poses.csv").write_text("\n".join(lines[:3]) + "\n")
    cfg = compose_cfg(["capture=replay", f"capture.dataset={two}", "execute=dryrun", "recording.enabled=false"])
    with pytest.raises(StageError) as ei:
        run_pipeline(cfg, tmp_path / "run", progress=False)
    msg = str(ei.value)
    assert "only 2 usable views, need at least 3" in msg
    assert f"the capture gave only 2 view(s) (capture.dataset={two} has 2)" in msg


@pytest.mark.slow
def test_a_replayed_subset_names_the_recorded_views(tmp_path):
    """n=4 of 8: the run numbers its views 0..3; each says which recorded view it is."""
    cfg = compose_cfg(["capture=replay", "capture.dataset=rect_prism_paper", "n=4", "execute=dryrun",
                       "recording.enabled=false"])
    res = run_pipeline(cfg, tmp_path / "run", progress=False)
    assert [v["view"] for v in res["views"]] == [0, 1, 2, 3]
    assert [v.get("dataset_view", v["view"]) for v in res["views"]] == [0, 2, 4, 6]
    assert "dataset_view" not in res["views"][0]  # view 0 is recorded view 0
    assert [v["yaw_deg"] % 360 for v in res["views"]] == pytest.approx([res["views"][0]["yaw_deg"] % 360 + d
                                                                        for d in (0, 90, 180, 270)], abs=1e-6)
