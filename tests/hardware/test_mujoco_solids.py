"""execute=mujoco on objects that are not prisms (issue 15.6): the true 3-D object from its convex pieces.

Known answers: a frustum piece's vertices are its base at z = 0 and the base scaled by top_scale
about the local origin at z = h; a cone's apex is one vertex; MuJoCo's mass of the frustum is
density × h/3·(A0 + A1 + √(A0·A1)); on the frustum whose short faces lean by 7.8° the grasp across
them slides out below μ = tan 7.8° + weight/(2·grip) ≈ 0.16 and holds above; and a whole run of
a frustum with execute=mujoco lifts it by the hand's 50 mm.
"""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from softgrasp.hardware.mujoco import world
from softgrasp.hardware.mujoco.hand import MujocoHandConfig, simulate_grasp
from softgrasp.objects import build_object
from ..conftest import compose_cfg


def _same_points(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return len(a) == len(b) and all(np.min(np.linalg.norm(b - p, axis=1)) < tol for p in a)


def test_a_frustum_pieces_vertices_are_its_base_and_its_scaled_top():
    cfg = compose_cfg(["object=frustum"]).object  # 60 mm square, top_scale 0.5, 120 mm, at (12, -7) turned 21°
    obj = build_object(cfg)
    (piece,) = obj.solid.solids
    v = world.convex_vertices(piece.A, piece.b)
    yaw = math.radians(21.0)
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    base = np.array([[-30, -30], [30, -30], [30, 30], [-30, 30]], float) @ R.T + [12.0, -7.0]
    top = 0.5 * (base - [12.0, -7.0]) + [12.0, -7.0]
    assert _same_points(v[v[:, 2] < 60], np.c_[base, np.zeros(4)])
    assert _same_points(v[v[:, 2] > 60], np.c_[top, np.full(4, 120.0)])


def test_a_cones_apex_is_one_vertex():
    obj = build_object(compose_cfg(["object=cone"]).object)  # r 35 mm to a point at 120 mm, axis at (8, -5)
    (piece,) = obj.solid.solids
    v = world.convex_vertices(piece.A, piece.b)
    apex = v[v[:, 2] > 1.0]
    assert len(apex) == 1 and np.allclose(apex[0], [8.0, -5.0, 120.0], atol=1e-6)
    base = v[v[:, 2] < 1.0]
    assert len(base) == len(piece.b) - 2  # one vertex per side face of the inscribed N-gon
    assert np.allclose(np.hypot(base[:, 0] - 8.0, base[:, 1] + 5.0), 35.0)


def test_convex_vertices_refuses_an_empty_polyhedron():
    A = np.array([[0, 0, -1.0], [0, 0, 1.0], [1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    with pytest.raises(ValueError, match="no interior"):
        world.convex_vertices(A, np.array([-10.0, 5.0, 1, 1, 1, 1]))  # 10 <= z <= 5


def test_the_mujoco_frustum_weighs_density_times_its_volume():
    obj = build_object(compose_cfg(["object=frustum"]).object)
    spec = world.new_spec("t")
    world.add_table(spec, 0.5)
    world.add_solid_object(spec, [world.convex_vertices(p.A, p.b) for p in obj.solid.solids], [12.0, -7.0],
                           density=500.0, friction=0.5)
    model = spec.compile()
    a0, a1, h = 60.0 ** 2, 30.0 ** 2, 120.0
    volume_mm3 = h / 3 * (a0 + a1 + math.sqrt(a0 * a1))  # 252 000 mm³
    assert model.body("object").mass[0] == pytest.approx(500.0 * volume_mm3 * 1e-9, rel=1e-6)  # 0.126 kg
    # the body frame is at the given (x, y) on the table; the centre of mass a quarter-ish up (z_c of a frustum)
    zc = h * (a0 + 2 * math.sqrt(a0 * a1) + 3 * a1) / (4 * (a0 + math.sqrt(a0 * a1) + a1))
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    assert np.allclose(d.xpos[model.body("object").id], [0.012, -0.007, 0.0])
    assert d.xipos[model.body("object").id][2] == pytest.approx(zc * 1e-3, rel=1e-6)  # 42.86 mm


@pytest.mark.slow
@pytest.mark.parametrize("mu, held", [(0.14, False), (0.18, True)])
def test_a_grasp_across_faces_leaning_78_deg_holds_from_its_coulomb_limit(mu, held):
    # frustum_lean's short faces lean by atan(0.643·25.45/120) = 7.8° at both contacts: the squeeze pushes the
    # object down them, so it holds while 2μ·grip ≳ 2 tan λ·grip + weight: μ ≳ 0.136 + 0.75 N / 30 N = 0.161
    obj = build_object(compose_cfg(["object=frustum_lean"]).object)
    z = 40.0
    section = obj.slice(z).polygon
    c = np.asarray(Polygon(section).centroid.coords[0])
    yaw = math.radians(30.0)
    u = np.array([math.cos(yaw), math.sin(yaw)])  # the local x axis: the short faces' normal
    half = 25.45 * (1 - (1 - 0.356922) * z / 120.0)
    contacts = np.stack([c - half * u, c + half * u])
    r = simulate_grasp(section, obj.height_mm, contacts, z, MujocoHandConfig(friction=mu),
                       solids_mm=[world.convex_vertices(p.A, p.b) for p in obj.solid.solids])
    assert r.success is held, r.reason
    if held:
        assert r.lift_mm == pytest.approx(50.0, abs=1.0) and r.rotation_deg < 1.0
    else:
        assert r.lift_mm < 10.0  # slid out of the fingers


@pytest.mark.slow
def test_a_frustum_run_with_execute_mujoco_lifts_the_true_frustum(tmp_path):
    from softgrasp.pipeline import run_pipeline

    cfg = compose_cfg(["object=frustum", "capture.heights_mm=[40,80]", "n=12", "execute=mujoco",
                       "execute.record_trace=false", "recording.enabled=false", "recording.plots=false"])
    run_pipeline(cfg, tmp_path, progress=False)
    r = json.loads((tmp_path / "result.json").read_text())
    assert r["status"] == "ok", r["error"]
    ex = r["execute"]
    assert ex["backend"] == "mujoco" and ex["simulated"] is True
    assert ex["object_model"].startswith("the true frustum: 1 convex piece(s), 8 vertices")
    assert ex["object_mass_kg"] == pytest.approx(0.126, rel=1e-6)  # 500 kg/m³ × 252 000 mm³, the whole frustum
    assert ex["success"] is True, ex["reason"]
    assert ex["lift_mm"] == pytest.approx(50.0, abs=1.0)  # the hand's lift_mm
    assert ex["slip_mm"] < 2.0 and ex["rotation_deg"] < 2.0
    assert min(ex["peak_contact_force_n"]) > 10.0  # both fingers squeeze (grip 15 N)
    assert not any("planned and checked only" in n for n in r["notes"])


@pytest.mark.slow
def test_a_mesh_of_convex_parts_is_simulated_part_by_part(tmp_path):
    """step_block.obj (two boxes, one OBJ group each) with execute=mujoco: MuJoCo gets both parts, the
    mass is the density times both boxes' volume (70·40·50 + 35·40·60 mm³ at 500 kg/m³), and the grasp
    the slices chose lifts it."""
    from softgrasp.pipeline import run_pipeline

    cfg = compose_cfg(["object=mesh", "object.file=step_block.obj", "capture.heights_mm=[25,80]", "n=12",
                       "execute=mujoco", "execute.record_trace=false", "recording.enabled=false",
                       "recording.plots=false"])
    run_pipeline(cfg, tmp_path, progress=False)
    r = json.loads((tmp_path / "result.json").read_text())
    assert r["status"] == "ok", r["error"]
    ex = r["execute"]
    assert ex["object_model"].startswith("the true mesh: 2 convex piece(s), 16 vertices, 110 mm tall")
    assert ex["object_mass_kg"] == pytest.approx(500 * (70 * 40 * 50 + 35 * 40 * 60) * 1e-9, rel=1e-6)
    assert ex["success"] is True and ex["lift_mm"] == pytest.approx(50.0, abs=1.0), ex["reason"]


def _oblique_pair_contacts(z: float, axis: str) -> np.ndarray:
    """The two contacts of object=frustum_oblique's slice at ``z`` across its local ``axis`` ("x": the faces
    x = 37 and 87 of the base, "y": y = ±26), through the slice's centre, from the base's numbers alone:
    every section is the base scaled by 1 - 0.5·z/120 towards the local origin, turned 20° and moved to
    (-52, -4)."""
    s = 1.0 - 0.5 * z / 120.0
    yaw = math.radians(20.0)
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    local = np.array([[37.0, 0.0], [87.0, 0.0]]) if axis == "x" else np.array([[62.0, -26.0], [62.0, 26.0]])
    return (s * local) @ R.T + [-52.0, -4.0]


@pytest.mark.slow
@pytest.mark.parametrize("axis, held", [("x", False), ("y", True)])
def test_the_oblique_frustums_grasp_across_its_unequal_leans_turns_beyond_the_limit(axis, held):
    # frustum_oblique at 80 mm, μ 0.2: across x the faces lean -8.8° (outward) and 19.9°; the object pitches
    # about the closing line towards the pitch that balances them, (19.9 + 8.8)/2 = 14.4° (docs/physics.md),
    # and turns past the 10° success limit (measured 13.5°).  Across y both faces lean 6.2°: no pitch balances
    # anything, and it holds still (measured 0.01°).  The lean term (grasp.lean) is what prefers the second.
    obj = build_object(compose_cfg(["object=frustum_oblique"]).object)
    z = 80.0
    contacts = _oblique_pair_contacts(z, axis)
    for p in contacts:  # the contacts lie on the true slice's boundary
        assert Polygon(obj.slice(z).polygon).exterior.distance(Point(p)) < 1e-6
    r = simulate_grasp(obj.slice(z).polygon, obj.height_mm, contacts, z, MujocoHandConfig(friction=0.2),
                       solids_mm=[world.convex_vertices(p.A, p.b) for p in obj.solid.solids])
    assert r.success is held, r.reason
    assert r.lift_mm > 40.0  # lifted either way: it turned, it did not slide out
    if held:
        assert r.rotation_deg < 1.0
    else:
        assert r.rotation_deg > 10.0 and "turned" in r.reason
