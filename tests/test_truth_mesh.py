"""A dataset's truth.mesh (DESIGN §3): an object that is not a prism is recorded with its convex pieces
as object.obj, and a replay simulates them with execute=mujoco (issue 15, physics on the true shape).

The references are computed independently of the code under test: the frustum's volume from its
dimensions (conf/object/frustum.yaml: a 60 mm square to half as wide at 120 mm), and the grasp's
outcome from the simulated run that recorded the dataset.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from softgrasp.errors import InputError
from softgrasp.io.dataset import read_dataset
from softgrasp.io.mesh import convex_piece_mesh, read_obj_pieces, write_obj
from softgrasp.solids import _mesh_volume

from .conftest import compose_cfg

FRUSTUM_MM3 = 120.0 / 3.0 * (60.0 ** 2 + 30.0 ** 2 + 60.0 * 30.0)  # h/3 (A1 + A2 + sqrt(A1 A2))


def _record(out, *overrides):
    from softgrasp.tools.record import main
    assert main(["capture=sim", *overrides, f"out={out}"]) == 0
    return out


@pytest.fixture(scope="module")
def frustum_ds(tmp_path_factory):
    return _record(tmp_path_factory.mktemp("mesh") / "frustum", "object=frustum", "n=12", "noise=none")


def test_convex_pieces_round_trip_through_obj(tmp_path):
    rng = np.random.default_rng(0)
    pieces = [convex_piece_mesh(rng.normal(0, 10, (30, 3)) + [40.0 * k, 0, 0]) for k in range(3)]
    write_obj(tmp_path / "m.obj", pieces, "three blobs")
    back = read_obj_pieces(tmp_path / "m.obj")
    assert len(back) == 3
    for (V, T), (V2, T2) in zip(pieces, back):
        assert np.array_equal(V, V2) and np.array_equal(T, T2)  # 17 digits: exact
        assert _mesh_volume(V2, T2) > 0  # turned outward


def test_record_writes_the_frustums_true_mesh(frustum_ds):
    d = read_dataset(frustum_ds)
    assert (frustum_ds / "object.obj").is_file()
    assert d.truth_mesh is not None and d.truth_mesh.file == "object.obj" and len(d.truth_mesh.pieces) == 1
    V, T = d.truth_mesh.pieces[0]
    assert len(V) == 8 and _mesh_volume(V, T) == pytest.approx(FRUSTUM_MM3, rel=1e-9)
    assert V[:, 2].min() == pytest.approx(0.0, abs=1e-9) and V[:, 2].max() == pytest.approx(120.0)


@pytest.mark.slow
def test_a_replay_simulates_the_true_mesh_as_the_recording_run_did(frustum_ds, tmp_path):
    from softgrasp.pipeline import run_pipeline
    run = ["execute=mujoco", "recording.enabled=false", "recording.plots=false"]
    direct = run_pipeline(compose_cfg(["capture=sim", "object=frustum", "n=12", "noise=none", *run]),
                          tmp_path / "direct", progress=False)
    replay = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={frustum_ds}", "n=12", *run]),
                          tmp_path / "replay", progress=False)
    d, r = (json.loads((tmp_path / k / "result.json").read_text())["execute"] for k in ("direct", "replay"))
    assert r["simulated"] is True and r["object_model"].startswith("the true frustum (object.obj): 1 convex piece")
    assert r["success"] == d["success"] is True
    for key in ("lift_mm", "slip_mm", "rotation_deg", "closed_gap_mm"):  # the same polyhedron, to rounding
        assert r[key] == pytest.approx(d[key], abs=1e-6), key


@pytest.mark.slow
def test_a_bottles_pieces_are_its_convex_decomposition(tmp_path):
    from softgrasp.objects import build_object
    out = _record(tmp_path / "bottle", "object=bottle", "n=4", "noise=none")
    pieces = read_dataset(out).truth_mesh.pieces
    solid = build_object(compose_cfg(["object=bottle"]).object).solid
    assert len(pieces) == len(solid.solids) > 1
    # each piece is its polyhedron: every vertex on it (A v <= b, some plane touched), volume > 0
    for (V, T), p in zip(pieces, solid.solids):
        assert (V @ p.A.T <= p.b + 1e-9).all() and _mesh_volume(V, T) > 0


def test_sections_without_a_mesh_plan_and_check_only(frustum_ds, tmp_path):
    """An older dataset (truth.sections, no truth.mesh) knows the shape at its views' heights only:
    execute=mujoco says so and plans and checks the grasp, as execute=dryrun does."""
    import shutil
    from softgrasp.pipeline import run_pipeline
    old = tmp_path / "old"
    shutil.copytree(frustum_ds, old)
    (old / "object.obj").unlink()
    doc = yaml.safe_load((old / "dataset.yaml").read_text())
    del doc["truth"]["mesh"]
    (old / "dataset.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    res = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={old}", "n=12", "execute=mujoco",
                                    "recording.enabled=false", "recording.plots=false"]), tmp_path / "run",
                       progress=False)
    assert res["status"] == "ok" and res["execute"]["simulated"] is False
    assert any("no truth.mesh" in n for n in res["notes"])


@pytest.mark.parametrize("edit,where,match", [
    (lambda d: (d / "object.obj").unlink(), "dataset.yaml", r"truth\.mesh: object\.obj is not in the dataset folder"),
    (lambda d: _sub(d / "dataset.yaml", "mesh: object.obj", "mesh: ../object.obj"), "dataset.yaml",
     r"truth\.mesh: need a file name inside the dataset folder"),
    (lambda d: _sub(d / "object.obj", "\nv ", "\nv x ", 1), "object.obj", r"object\.obj:\d+: a vertex needs three numbers"),
    (lambda d: _flip_faces(d / "object.obj"), "object.obj", r"piece 0 .* encloses no volume \(its faces turn inward\)"),
    (lambda d: write_obj(d / "object.obj", [_notched_box()]), "object.obj", r"piece 0 is not convex: its convex hull "
                                                                           r"holds 20\.00 % more volume"),
])
def test_a_bad_truth_mesh_is_refused_naming_the_file(frustum_ds, tmp_path, edit, where, match):
    import shutil
    d = tmp_path / "ds"
    shutil.copytree(frustum_ds, d)
    edit(d)
    with pytest.raises(InputError, match=match) as e:
        read_dataset(d)
    assert e.value.path.endswith(where)


def _sub(path, old, new, count=-1):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, count))


def _flip_faces(path):
    lines = [(" ".join(["f", *ln.split()[1:][::-1]]) if ln.startswith("f ") else ln) for ln in path.read_text().splitlines()]
    path.write_text("\n".join(lines) + "\n")


def test_a_prism_recorded_over_a_frustum_leaves_no_stale_mesh(tmp_path):
    out = _record(tmp_path / "ds", "object=frustum", "n=3", "noise=none")
    assert (out / "object.obj").is_file()
    _record(out, "object=rect_prism", "n=3", "noise=none", "overwrite=true")
    assert not (out / "object.obj").exists() and read_dataset(out).truth_mesh is None


def _notched_box():
    """A 3 × 1 × 1 box with its middle third's top lowered to half height (a prism of U section), as a
    closed triangle mesh: volume 2.5, its convex hull's 3 (20 % more)."""
    from softgrasp.solids import _mesh_volume

    # the section in x-z (a U), extruded along y from 0 to 1
    sec = np.array([[0, 0], [3, 0], [3, 1], [2, 1], [2, 0.5], [1, 0.5], [1, 1], [0, 1]], float)
    k = len(sec)
    V = np.array([[x, y, z] for y in (0.0, 1.0) for x, z in sec])
    tris = []
    for i in range(k):  # the sides
        j = (i + 1) % k
        tris += [[i, j, k + j], [i, k + j, k + i]]
    # the two U-shaped caps, as triangles of its convex parts: [0,1,6,7] split at x=1 and x=2
    cap = [[0, 1, 4], [0, 4, 5], [0, 5, 6], [0, 6, 7], [1, 2, 3], [1, 3, 4]]
    tris += [t[::-1] for t in cap] + [[k + a, k + b, k + c] for a, b, c in cap]
    T = np.array(tris)
    if _mesh_volume(V, T) < 0:
        T = T[:, ::-1]
    return V, T
