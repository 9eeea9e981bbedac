"""Datasets with views at several heights (issue 15): truth.sections, the replay's truth and subset rule,
and a recording of a non-prism that replays to the run that recorded it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from softgrasp.camera.model import CameraModel
from softgrasp.errors import ConfigError, InputError
from softgrasp.hardware.replay import ReplayRig, subset_indices, subset_per_height
from softgrasp.io.dataset import HEIGHT_DECIMALS, TruthSection, ViewRecord, read_dataset, write_dataset
from softgrasp.objects import build_object
from softgrasp.solids import listed_sections

from .conftest import compose_cfg

W, H = 32, 24  # the format has no size of its own: small images keep these fast
HEIGHTS = (30.0, 60.0, 90.0)
FOOTPRINT = [[-30.0, -30.0], [30.0, -30.0], [30.0, 30.0], [-30.0, 30.0]]
VOLATILE = {"run_id", "timings_ms", "wall_time_ms"}  # differ between any two runs


def _camera() -> CameraModel:
    return CameraModel(width=W, height=H, fx=10.0, fy=10.0, cx=15.5, cy=11.5, xi=0.95)


def _square(z: float) -> list[list[float]]:
    s = 1.0 - 0.5 * z / 120.0  # conf/object/frustum.yaml's scaling, untransformed
    return [[s * x, s * y] for x, y in FOOTPRINT]


def _sections(heights=HEIGHTS) -> list[TruthSection]:
    return [TruthSection(z, np.asarray(_square(z)), [True] * 4) for z in heights]


def _views(n_per_height: int, heights=HEIGHTS) -> list[ViewRecord]:
    out = []
    for z in heights:
        for k in range(n_per_height):
            a = 2 * np.pi * k / n_per_height
            i = len(out)
            out.append(ViewRecord(i, 200.0 * np.cos(a), 200.0 * np.sin(a), z, float(np.rad2deg(a)),
                                  image=f"images/{i:03d}.png"))
    return out


def _write(root: Path, n_per_height: int = 4, heights=HEIGHTS, sections=None) -> Path:
    views = _views(n_per_height, heights)
    images = [np.full((H, W, 3), 40 + i, np.uint8) for i in range(len(views))]
    write_dataset(root, _camera(), 69.0, views, images, truth_cross_section_mm=FOOTPRINT, truth_object="frustum",
                  truth_corners=[True] * 4, truth_height_mm=120.0,
                  truth_sections=_sections(heights) if sections is None else sections)
    return root


@pytest.fixture
def ds(tmp_path) -> Path:
    return _write(tmp_path / "ds")


def _rig(root: Path, *overrides: str) -> ReplayRig:
    cfg = compose_cfg(["capture=replay", f"capture.dataset={root}", *overrides])
    return ReplayRig(cfg.capture)


# ----------------------------------------------------------------------------- the format
def test_sections_round_trip_exactly_and_ascending(tmp_path):
    root = _write(tmp_path / "ds", sections=list(reversed(_sections())))  # given in any order
    d = read_dataset(root)
    assert [s.z_mm for s in d.truth_sections] == list(HEIGHTS)  # written ascending
    for s in d.truth_sections:
        assert s.cross_section_mm.tolist() == _square(s.z_mm) and s.corners == [True] * 4
    assert d.truth_cross_section_mm.tolist() == FOOTPRINT and d.truth_height_mm == 120.0  # kept for old readers
    assert sorted({v.z_mm for v in d.views}) == list(HEIGHTS)
    doc = yaml.safe_load((root / "dataset.yaml").read_text())
    assert [s["z_mm"] for s in doc["truth"]["sections"]] == list(HEIGHTS)


def test_a_dataset_without_sections_reads_as_before(tmp_path):
    root = tmp_path / "ds"
    write_dataset(root, _camera(), 69.0, _views(2, (69.0,)), [np.zeros((H, W, 3), np.uint8)] * 2,
                  truth_cross_section_mm=FOOTPRINT)
    assert read_dataset(root).truth_sections is None
    assert "sections" not in (root / "dataset.yaml").read_text()


def test_heights_group_as_the_slices_do():
    from softgrasp.stages.slices import _Z_DECIMALS
    assert HEIGHT_DECIMALS == _Z_DECIMALS


def _line_of(text: str, needle: str, nth: int = 1) -> int:
    lines = [i + 1 for i, ln in enumerate(text.splitlines()) if needle in ln]
    return lines[nth - 1]


# each: (what to replace in dataset.yaml, by what, what the message says, the line's text, which occurrence)
REFUSALS = {
    "no z_mm": ("  - z_mm: 60.0\n    cross_section_mm:\n", "  - cross_section_mm:\n",
                "truth.sections[1]: missing z_mm", "  - cross_section_mm:", 1),
    "z twice": ("  - z_mm: 90.0", "  - z_mm: 60.0", "truth.sections[2].z_mm: 60 mm is listed twice (also "
                "truth.sections[1]", "  - z_mm: 60.0", 2),
    "z twice to 0.001 mm": ("  - z_mm: 90.0", "  - z_mm: 60.0004", "listed twice", "  - z_mm: 60.0004", 1),
    "nan coordinate": ("    - [-22.5, 22.5]\n    corners", "    - [-22.5, .nan]\n    corners",
                       "truth.sections[1].cross_section_mm[3]: nan is not a finite number", "[-22.5, .nan]", 1),
    "inf coordinate": ("    - [22.5, -22.5]", "    - [.inf, -22.5]",
                       "truth.sections[1].cross_section_mm[1]: inf is not a finite number", "[.inf, -22.5]", 1),
    "z not a number": ("  - z_mm: 30.0", "  - z_mm: low", "truth.sections[0].z_mm: 'low' is not a number",
                       "z_mm: low", 1),
    "z above the top": ("  - z_mm: 90.0", "  - z_mm: 130.0", "truth.sections[2].z_mm: 130 mm is outside the object",
                        "z_mm: 130.0", 1),
    "a point not a pair": ("    - [-22.5, 22.5]\n    corners", "    - [-22.5]\n    corners",
                           "truth.sections[1].cross_section_mm[3]: need [x, y]", "    - [-22.5]", 1),
    "too few points": ("    cross_section_mm:\n    - [-22.5, -22.5]\n    - [22.5, -22.5]\n    - [22.5, 22.5]\n"
                       "    - [-22.5, 22.5]\n    corners: [true, true, true, true]\n",
                       "    cross_section_mm: [[0, 0], [1, 1]]\n",
                       "truth.sections[1].cross_section_mm: need a list of at least 3", "[[0, 0], [1, 1]]", 1),
    "corners count": ("    corners: [true, true, true, true]\n  - z_mm: 60.0",
                      "    corners: [true, true]\n  - z_mm: 60.0", "truth.sections[0].corners: 2 flags for 4",
                      "corners: [true, true]", 1),
    "an entry not a mapping": ("  - z_mm: 30.0\n", "  - 30.0\n  - z_mm: 31.0\n",
                               "truth.sections[0]: need a mapping", "  - 30.0", 1),
}


@pytest.mark.parametrize("case", list(REFUSALS))
def test_a_bad_section_is_refused_in_one_line_naming_file_and_line(ds, case):
    old, new, says, at, nth = REFUSALS[case]
    path = ds / "dataset.yaml"
    text = path.read_text()
    assert old in text, (case, text)
    text = text.replace(old, new, 1)
    path.write_text(text)
    with pytest.raises(InputError) as ei:
        read_dataset(ds)
    msg, line = str(ei.value), _line_of(text, at, nth)
    assert msg.startswith(f"{path}:{line}: ") and says in msg and "\n" not in msg, (msg, line)


def test_sections_without_the_footprint_are_refused(ds):
    path = ds / "dataset.yaml"
    doc = yaml.safe_load(path.read_text())
    del doc["truth"]["cross_section_mm"], doc["truth"]["corners"]
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    with pytest.raises(InputError, match=r"dataset.yaml:\d+: truth.sections: needs truth.cross_section_mm"):
        read_dataset(ds)


def test_sections_not_a_list_are_refused(ds):
    path = ds / "dataset.yaml"
    text = path.read_text()
    text = text[:text.index("  sections:")] + "  sections: {z_mm: 30}\nprovenance: null\n"
    path.write_text(text)
    with pytest.raises(InputError) as ei:
        read_dataset(ds)
    assert str(ei.value).startswith(f"{path}:{_line_of(text, '  sections:')}: truth.sections: need a list")


def test_a_row_at_a_height_with_no_section_is_refused_naming_its_line(ds):
    path = ds / "poses.csv"
    lines = path.read_text().splitlines()
    lines[6] = lines[6].replace(",60.0,", ",45.0,")  # the 6th view (line 7): the second height's second
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as ei:
        read_dataset(ds)
    assert str(ei.value) == (f"{path}:7: z_mm: 45 mm, but dataset.yaml's truth.sections has no section at that "
                             "height (listed: 30, 60, 90 mm)")


@pytest.mark.parametrize("kw, match", [
    (dict(truth_sections=_sections((30.0, 60.0))), "views at 90 mm have no section"),
    (dict(truth_sections=_sections((30.0, 30.0, 60.0, 90.0))), "two sections at 30 mm"),
    (dict(truth_sections=[TruthSection(30.0, np.array([[0.0, 0.0], [1.0, np.nan], [0.0, 1.0]]))]),
     "finite"),
    (dict(truth_sections=_sections(), truth_cross_section_mm=None, truth_corners=None), "footprint"),
])
def test_write_refuses_sections_the_reader_would(tmp_path, kw, match):
    args = dict(truth_cross_section_mm=FOOTPRINT, truth_corners=[True] * 4, truth_height_mm=120.0)
    args.update(kw)
    views = _views(1)
    with pytest.raises(ValueError, match=match):
        write_dataset(tmp_path / "ds", _camera(), 69.0, views, [np.zeros((H, W, 3), np.uint8)] * len(views), **args)
    assert not (tmp_path / "ds" / "dataset.yaml").exists()


# ----------------------------------------------------------------------------- the replay's truth
def test_the_replays_truth_slices_at_the_listed_heights_only(ds):
    rig = _rig(ds)
    truth = rig.truth
    assert not truth.is_prism and truth.polygon.tolist() == FOOTPRINT and truth.height_mm == 120.0
    for z in HEIGHTS:
        s = truth.slice(z)
        assert s.polygon.tolist() == _square(z) and s.corners.tolist() == [True] * 4 and s.whole is truth
    assert truth.slice(60.0004).polygon.tolist() == _square(60.0)  # the same height to 0.001 mm
    with pytest.raises(ConfigError) as ei:
        truth.slice(45.0)
    assert "no section at 45 mm" in str(ei.value) and "lists 30, 60, 90 mm only" in str(ei.value)


def test_listed_sections_keep_each_flag_with_its_vertex_when_made_ccw():
    cw = np.array(_square(30.0))[::-1]
    s = listed_sections(120.0, [(30.0, cw, [True, False, True, True])])
    assert s.section(30.0).tolist() == _square(30.0)
    assert s.corners_at(30.0).tolist() == [True, True, False, True]
    with pytest.raises(ValueError, match="outside the object"):
        listed_sections(120.0, [(130.0, cw, None)])


def test_a_listed_section_without_corners_is_decided_from_its_polygon(tmp_path):
    root = _write(tmp_path / "ds", sections=[TruthSection(z, np.asarray(_square(z))) for z in HEIGHTS])
    assert _rig(root).truth.slice(30.0).corners.tolist() == [True] * 4


# ----------------------------------------------------------------------------- the subset rule
def test_a_smaller_n_takes_n_views_at_each_height():
    hs = [30.0] * 24 + [60.0] * 24 + [90.0] * 24
    got = subset_per_height(hs, 12)
    assert got == [h * 24 + k for h in range(3) for k in subset_indices(24, 12)]
    assert subset_per_height(hs, 40) == list(range(72))  # more than recorded: every view
    assert subset_per_height([30.0, 60.0, 30.0, 60.0], 1) == [0, 1]  # file order, each height's first
    assert subset_per_height([69.0] * 36, 12) == subset_indices(36, 12)  # one height: as before


def test_the_replay_rig_plans_n_at_each_height(ds):
    rig = _rig(ds)
    assert rig.heights_mm == list(HEIGHTS)
    poses = rig.planned_poses(2)  # 4 recorded at each height
    assert [p.z_mm for p in poses] == [30.0, 30.0, 60.0, 60.0, 90.0, 90.0]
    assert [rig.dataset_view_id(k) for k in range(6)] == [0, 2, 4, 6, 8, 10]
    assert len(rig.planned_poses(12)) == 12  # every recorded view: the run's note says fewer than asked


def test_capture_heights_mm_replays_those_heights_only(ds):
    rig = _rig(ds, "capture.heights_mm=[90,30]")
    assert rig.heights_mm == [30.0, 90.0]  # in the dataset's order
    assert [p.z_mm for p in rig.planned_poses(4)] == [30.0] * 4 + [90.0] * 4
    with pytest.raises(ConfigError, match=r"capture.heights_mm.*45 mm: .* has views at 30, 60, 90 mm only"):
        _rig(ds, "capture.heights_mm=[30,45]")


def test_one_height_plans_as_before(tmp_path):
    root = _write(tmp_path / "ds", n_per_height=9, heights=(69.0,))
    rig = _rig(root)
    assert rig.heights_mm == [69.0]
    assert [rig.dataset_view_id(k) for k in range(len(rig.planned_poses(4)))] == subset_indices(9, 4)


# ----------------------------------------------------------------------------- record, then replay
def _record(out: Path, *overrides: str) -> Path:
    from softgrasp.tools.record import main
    assert main(["capture=sim", *overrides, f"out={out}"]) == 0
    return out


def test_record_writes_the_exact_section_at_each_recorded_height(tmp_path):
    out = _record(tmp_path / "ds", "object=frustum", "capture.heights_mm=[30,90]", "n=3", "noise=none")
    d = read_dataset(out)
    obj = build_object(compose_cfg(["object=frustum"]).object)
    assert [v.z_mm for v in d.views] == [30.0] * 3 + [90.0] * 3
    assert [s.z_mm for s in d.truth_sections] == [30.0, 90.0]
    for s in d.truth_sections:
        want = obj.slice(s.z_mm)
        assert s.cross_section_mm.tolist() == want.polygon.tolist() and s.corners == want.corners.tolist()
    assert np.array_equal(d.truth_cross_section_mm, obj.polygon)  # the footprint, for old readers
    assert d.truth_height_mm == 120.0 and d.provenance["heights_mm"] == [30.0, 90.0]


def _flat(x, path=""):
    """Every leaf of a result.json by its path, without what differs between any two runs."""
    if isinstance(x, dict):
        return {k: v for key, val in x.items() if key not in VOLATILE for k, v in _flat(val, f"{path}/{key}").items()}
    if isinstance(x, list):
        out = {f"{path}#len": len(x)}
        for i, v in enumerate(x):
            out.update(_flat(v, f"{path}[{i}]"))
        return out
    return {path: x}


RUN = ["execute=dryrun", "recording.enabled=false", "recording.plots=false"]


@pytest.mark.slow
@pytest.mark.parametrize("scene", [
    ["object=frustum", "capture.heights_mm=[30,60,90]", "n=12", "noise=none"],
    ["object=bottle", "capture.heights_mm=[40,150]", "n=8", "noise=paper"],
], ids=["frustum", "bottle"])
def test_a_recording_at_several_heights_replays_to_the_run_that_recorded_it(scene, tmp_path):
    """The issue's Done-when, the dataset half: the simulated run and the replay of its recording give
    the same result.json (hull, edges, grasp, metrics, slices, views: every number but the timings)."""
    from softgrasp.pipeline import run_pipeline
    out = _record(tmp_path / "ds", *scene)
    n = [o for o in scene if o.startswith("n=")]
    direct = run_pipeline(compose_cfg(["capture=sim", *scene, *RUN]), tmp_path / "direct", progress=False)
    replay = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={out}", *n, *RUN]), tmp_path / "replay",
                          progress=False)
    assert direct["status"] == replay["status"] == "ok", (direct.get("error"), replay.get("error"))
    d, r = (json.loads((tmp_path / k / "result.json").read_text()) for k in ("direct", "replay"))
    assert len(r["slices"]) == len(scene[1].split(","))
    for key in ("hull", "edges", "grasp", "metrics", "slices"):
        assert json.dumps(_flat(r[key]), sort_keys=True) == json.dumps(_flat(d[key]), sort_keys=True), key
    assert _flat(r) == _flat(d)  # and everything else (views, consistency, notes)
    assert r["metrics"]["iou_vs_exact"] is not None  # the true poses came with the recording


@pytest.mark.slow
def test_a_smaller_n_replays_n_views_at_each_height(tmp_path):
    from softgrasp.pipeline import run_pipeline
    out = _record(tmp_path / "ds", "object=frustum", "capture.heights_mm=[30,90]", "n=8", "noise=none")
    res = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={out}", "n=4", *RUN]), tmp_path / "run",
                       progress=False)
    assert res["status"] == "ok", res.get("error")
    assert [s["views"] for s in res["slices"]] == [4, 4]
    d = read_dataset(out)
    want = [d.views[i] for i in [0, 2, 4, 6, 8, 10, 12, 14]]
    assert [(v["x_mm"], v["y_mm"], v["z_mm"]) for v in res["views"]] == [(w.x_mm, w.y_mm, w.z_mm) for w in want]
    assert not any("views available" in n for n in res["notes"])  # 4 at each of 2 heights: as asked
