"""Bounds of the cost-bearing keys and messages that name the key to change (issue 14, items 6-7).

Each case is the issue's own: a key whose absurd value ended in a traceback, a run that never
finished, or a message that did not say which key to change.  Each must now be refused before
the run takes a view, in one line naming the dotted key (a ConfigError), and the value at the
bound itself must still be accepted.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from softgrasp.config import validate
from softgrasp.errors import ConfigError
from softgrasp.pipeline import run_pipeline

from .conftest import compose_cfg

FAST = ["n=3", "execute=dryrun", "recording.enabled=false", "recording.plots=false"]


def _build(cfg) -> None:
    """What a run does before its first stage: validate, the camera, every stage built."""
    from softgrasp.pipeline import build_camera
    from softgrasp.stages.base import RunContext
    from softgrasp.stages.build import build_pipeline

    validate(cfg)
    ctx = RunContext(camera=build_camera(cfg), z_mm=float(cfg.capture.grasp_plane_z_mm), seed=int(cfg.seed))
    build_pipeline(cfg, ctx)


def _refused(over: list[str]) -> ConfigError:
    with pytest.raises(ConfigError) as ei:
        _build(compose_cfg(over))
    assert "\n" not in str(ei.value)
    return ei.value


# ----------------------------------------------------------- item 6: keys without bounds
@pytest.mark.parametrize("over,key,words", [
    (["seed=-1"], "seed", "[0, 4294967295]"),  # was numpy's ValueError from default_rng
    (["noise.blur_sigma_px=1e6"], "noise.blur_sigma_px", "[0, 59.875]"),  # was std::bad_alloc
    (["segment.open_px=100000"], "segment.open_px", "[0, 64]"),  # asked for 40 GB
    (["segment.open_px=-1"], "segment.open_px", "[0, 64]"),  # was accepted
    (["segment.close_px=100000"], "segment.close_px", "[0, 64]"),
    (["grasp.grid=1000000000"], "grasp.grid", "[36, 36000]"),  # was a MemoryError
    (["scan.samples=65536"], "scan.samples", "[360, 32000]"),  # was cv2.remap's assertion
    (["camera.image_size=[20000,20000]"], "camera.image_size", "[16, 8192]"),  # was a MemoryError
    (["camera.image_size=[4000,3000]", "camera.cx=1999.5", "camera.cy=1499.5"], "camera.image_size",
     "MP to render"),  # 36 views of 12 MP ran > 120 s
    (["execute.hold_s=1e6"], "execute.hold_s", "budget of 20000"),  # never finished
    (["execute.timestep_s=1e-7"], "execute.timestep_s", "budget of 20000"),  # never finished
    # the same bounds on the other keys that cost time or memory
    (["execute.open_margin_mm=1e9"], "execute.open_margin_mm", "budget of 20000"),  # closes at 60 mm/s
    (["execute.noslip_iterations=1000000000"], "execute.noslip_iterations", "[0, 100]"),
    (["execute.lift_mm=1e9"], "execute.lift_mm", "at most 1000"),
    (["capture.timeout_ms=1000000000"], "capture.timeout_ms", "(0, 60000]"),
    (["capture.retries=1000000000"], "capture.retries", "[0, 10]"),
    (["noise.pixel_sigma=1e9"], "noise.pixel_sigma", "[0, 255]"),
    # found by scripts/fuzz_keys.py: a D that is no lens ran past 60 s (Newton's inverse on every ray)
    (["camera.D=[0.0,0.0,0.0,-1]"], "camera.D", "does not invert"),
    (["execute.tip_radius_mm=1e-9"], "execute.tip_radius_mm", ">= 1 mm"),  # was MuJoCo's mjMINVAL on 'finger1'
])
def test_cost_bearing_keys_are_bounded(over, key, words):
    e = _refused(over)
    assert e.key == key and words in str(e), str(e)
    assert any(w in str(e) for w in ("got ", "MP", "steps", "the distortion [")), str(e)  # the value asked for, or what it costs


@pytest.mark.parametrize("over", [
    ["seed=4294967295"], ["noise.blur_sigma_px=59.875"], ["segment.open_px=64"], ["grasp.grid=36000"],
    ["scan.samples=32000"], ["execute.hold_s=30"], ["execute.timestep_s=0.0002"],
    ["camera.image_size=[8192,3000]", "camera.cx=4095.5", "camera.cy=1499.5", "n=4"],
    ["camera.D=[-0.3,0.1,0.001,0.001]"], ["camera.D=[-0.01,0.0,0.0,0.0]"],
])
def test_the_bounds_themselves_are_accepted(over):
    _build(compose_cfg(over))


def test_scan_samples_at_the_bound_pass_through_remap():
    """scan.samples=32000: the scan's remap of the image curve runs (65536 tripped its assertion)."""
    import cv2

    from softgrasp.camera.model import build_camera
    from softgrasp.stages.scan.circle import _sample_maps

    cam = build_camera(compose_cfg([]))
    (y0, y1, x0, x1), mx, my = _sample_maps(cam, 32000, (cam.height, cam.width))
    img = np.zeros((cam.height, cam.width), np.float32)
    out = cv2.remap(img[y0:y1, x0:x1], mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    assert out.shape == (1, 32000)


def test_step_budget_names_the_key_and_counts_the_steps():
    from softgrasp.hardware.mujoco.hand import MAX_STEPS, MujocoHandConfig

    assert MujocoHandConfig().steps() < MAX_STEPS / 10  # the default: ~1 800 steps
    for kw, key in ((dict(hold_s=1e6), "execute.hold_s"), (dict(timestep_s=1e-7), "execute.timestep_s"),
                    (dict(hold_s=1e308), "execute.hold_s")):
        with pytest.raises(ConfigError) as ei:
            MujocoHandConfig(**kw).validate()
        assert ei.value.key == key and "steps" in str(ei.value)


# ----------------------------------------------------------- item 7: keys not named
@pytest.mark.parametrize("over,key", [
    (["capture.path.start_deg=nan"], "capture.path.start_deg"),
    (["execute.density_kg_m3=1e-9"], "execute.density_kg_m3"),  # was MuJoCo's "mass and inertia ... mjMINVAL"
    (["object.height_mm=1e9"], "object.height_mm"),  # was MuJoCo "unstable, try a smaller timestep_s"
])
def test_messages_name_the_key(over, key):
    assert _refused(over).key == key


def _run_refused(tmp_path, over: list[str]) -> ConfigError:
    """A whole run: refused by the capture rig before it takes a view; result.json says why."""
    with pytest.raises(ConfigError) as ei:
        run_pipeline(compose_cfg(over + FAST), tmp_path / "run", progress=False)
    res = json.loads((tmp_path / "run" / "result.json").read_text())
    assert res["status"] == "failed" and str(ei.value) == res["error"]["message"]
    assert not [v for v in res.get("views") or [] if v.get("status") == "used"]
    return ei.value


def test_camera_circle_beyond_the_arms_reach_names_the_radius(tmp_path):
    """capture.path.radius_mm=1e6 stopped the capture with "arm: pose out of reach"."""
    e = _run_refused(tmp_path, ["capture.path.radius_mm=1e6"])
    assert e.key == "capture.path.radius_mm" and "reach of 600 mm" in str(e)


def test_an_object_smaller_than_a_pixel_is_refused(tmp_path):
    """An object no view sees more than a pixel of (a 1 mm column at 200 mm) is refused, naming its size key."""
    e = _run_refused(tmp_path, ["object=circle", "object.radius_mm=0.5"])
    assert e.key == "object.radius_mm" and "below what the views can resolve" in str(e)


def _rig(over):
    from softgrasp.camera.model import build_camera
    from softgrasp.hardware.sim.rig import SimRig
    from softgrasp.objects import build_object

    cfg = compose_cfg(over)
    return SimRig(cfg.capture, build_camera(cfg), build_object(cfg.object), cfg.noise, 0)


def test_a_sliver_the_views_cannot_resolve_gets_a_note():
    """object=ellipse object.axes_mm=[30,0.01] ended ok with IoU 0.004 and no word: the exact cones of
    36 views give a hull of IoU < 0.01 against it, and the run now says so (result.json's notes)."""
    rig = _rig(["object=ellipse", "object.axes_mm=[30,0.01]"])
    rig.planned_poses(36)
    assert len(rig.notes) == 1, rig.notes
    note = rig.notes[0]
    assert note.startswith("object.axes_mm: the object is 0.02 mm across") and "below what the views can resolve" in note
    iou = float(note.split("IoU ")[1].split()[0])
    assert iou < 0.01
    # a concave object: the hull of exact cones is its convex hull, which they resolve (IoU 0.37 against the
    # object itself, which the note had blamed on the camera's resolution)
    concave = ["object=polygon", "object.vertices_mm=[[0,0],[50,0],[10,10],[0,50]]"]
    for over in ([], ["object=ellipse", "object.axes_mm=[30,6]"], ["object=tri_prism"], concave):
        rig = _rig(over)
        rig.planned_poses(36)
        assert not rig.notes, (over, rig.notes)


def test_the_sliver_runs_to_the_end_with_the_note(tmp_path):
    res = run_pipeline(compose_cfg(["object=ellipse", "object.axes_mm=[30,0.01]", "n=12", "execute=dryrun",
                                    "recording.enabled=false", "recording.plots=false"]), tmp_path, progress=False)
    assert res["status"] == "ok"
    assert any("below what the views can resolve" in n for n in res["notes"])


@pytest.mark.parametrize("key", ["calib_center_px", "calib_xi"])
def test_a_noise_sigma_of_minus_zero_is_zero(key):
    """Found by scripts/fuzz_keys.py: noise.calib_center_px=-0.0 passed the checks (it is not < 0) and then
    was numpy's "ValueError: scale < 0" in the rig."""
    _rig([f"noise.{key}=-0.0"])


def test_a_valid_polygon_too_small_is_refused_for_its_size_not_its_shape():
    """A 0.3 mm triangle (0.0375 mm²) had been refused as "not a simple polygon of positive area"."""
    from softgrasp.errors import ConfigError
    from softgrasp.objects import build_object

    with pytest.raises(ConfigError, match=r"object.vertices_mm.*area is 0.0375 mm², under 1 mm²"):
        build_object(compose_cfg(["object=polygon", "object.vertices_mm=[[0,0],[0.3,0],[0.15,0.25]]"]).object)
    with pytest.raises(ConfigError, match="simple polygon of positive area"):  # collinear: no area at all
        build_object(compose_cfg(["object=polygon", "object.vertices_mm=[[0,0],[10,0],[20,0]]"]).object)
