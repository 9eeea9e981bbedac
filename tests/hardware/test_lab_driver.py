"""A lab's own driver, outside softgrasp, plugged in by _target_ — from the command line and
from a config file of the lab's own (tests/hardware/lab_conf/capture/lab_rig.yaml)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from softgrasp.io.dataset import read_dataset
from softgrasp.hardware.replay import truth_object
from softgrasp.pipeline import run_pipeline

from ..conftest import compose_cfg
from .fake_lab_driver import LabArm, LabRig

HERE = Path(__file__).resolve().parent
DS = HERE.parents[1] / "datasets" / "rect_prism_paper"
COMMON = [f"camera.file={DS / 'dataset.yaml'}", "n=8", "execute=dryrun", "recording.images=false"]


def _iou(vertices, truth) -> float:
    a, b = Polygon(vertices), truth.shape
    return a.intersection(b).area / a.union(b).area


@pytest.fixture(scope="module")
def replay_iou(tmp_path_factory) -> float:
    """The hull of the same dataset replayed losslessly (capture=replay), against the truth: 0.771."""
    d = tmp_path_factory.mktemp("replay")
    res = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={DS}", *COMMON[1:]]), d, progress=False)
    assert res["status"] == "ok"
    return _iou(res["hull"]["vertices_mm"], truth_object(read_dataset(DS)))


@pytest.mark.slow
@pytest.mark.parametrize("how", ["override", "own config file"])
def test_an_external_rig_is_picked_up(tmp_path, how, replay_iou):
    LabRig.instances.clear()
    if how == "override":
        ov = ["capture._target_=tests.hardware.fake_lab_driver.LabRig", f"+capture.extra.frames={DS / 'images'}"]
    else:
        ov = [f"hydra.searchpath=[file://{HERE / 'lab_conf'}]", "capture=lab_rig", f"capture.extra.frames={DS / 'images'}"]
    cfg = compose_cfg([*ov, *COMMON])
    res = run_pipeline(cfg, tmp_path, progress=False)
    rig = LabRig.instances[-1]
    assert type(rig) is LabRig and isinstance(rig.arm, LabArm)
    assert res["status"] == "ok" and len(rig.arm.moves) == 8 and not rig.arm.is_connected
    assert not rig.camera.is_connected
    if how == "own config file":
        assert cfg.capture.name == "lab_rig" and rig.arm.host == "10.0.0.2"
    # the views of rect_prism_paper, with poses as the lab's encoders report them (0.01 mm):
    # the hull of a lossless replay within a hair (the rig's frames are the dataset's images)
    ds = read_dataset(DS)
    assert [v["x_mm"] for v in res["views"]] == [p.x_mm for p in rig.arm.moves]
    assert np.allclose([v["x_mm"] for v in res["views"]], [v.x_mm for v in ds.views], atol=0.005)
    assert 0.7 < replay_iou < 0.85  # n = 8: the paper's coarsest circle
    assert _iou(res["hull"]["vertices_mm"], truth_object(ds)) == pytest.approx(replay_iou, abs=0.003)


def test_a_lab_rig_that_takes_one_frame_a_view_says_view_frames_does_nothing(tmp_path):
    """capture.view_frames=3 on a rig that does not combine frames (takes_view_frames False): the run
    says so in a note rather than ignoring it silently."""
    cfg = compose_cfg(["capture._target_=tests.hardware.fake_lab_driver.LabRig", f"+capture.extra.frames={DS / 'images'}",
                       *COMMON, "capture.view_frames=3"])
    res = run_pipeline(cfg, tmp_path, progress=False)
    assert any(n.startswith("capture.view_frames=3 has no effect: LabRig takes one frame a view") for n in res["notes"])
