"""MuJoCo execution of planned grasps, and THE EXPERIMENT of issue 6.

The right isosceles triangular prism (legs 67 mm, height 138 mm, grasp plane z = 69 mm):
a face–face grasp whose line is 22.5° off both face normals against a vertex–face grasp
(right-angle vertex to hypotenuse midpoint), at μ_f below tan 22.5° = 0.414 and well
above it. The paper predicts the face–face grasp slips at low friction and the
vertex–face grasp holds; the outcomes below are what MuJoCo 4.0.1 gives with the
default config (elliptic cones, condim 4, impratio 10, noslip 10).
"""

from __future__ import annotations

import json
import math
import os

import mujoco
import numpy as np
import pytest

from softgrasp.errors import ConfigError, StageError
from softgrasp.hardware.mujoco.hand import (
    GraspExecution,
    MujocoHandConfig,
    simulate_grasp,
    tip_centres_mm,
)

TRI = np.array([[0.0, 0.0], [67.0, 0.0], [0.0, 67.0]])
TRI_H, TRI_Z = 138.0, 69.0
RECT = np.array([[0.0, 0.0], [33.0, 0.0], [33.0, 67.0], [0.0, 67.0]])
RECT_SHORT = np.array([[0.0, 33.5], [33.0, 33.5]])  # face–face across the 33 mm side


def face_face_contacts() -> np.ndarray:
    g = TRI.mean(axis=0)
    u = np.array([math.cos(math.radians(22.5)), math.sin(math.radians(22.5))])
    return np.array([g + u * (-g[0] / u[0]), g + u * ((67.0 - g.sum()) / u.sum())])


FACE_FACE = face_face_contacts()
VERTEX_FACE = np.array([[0.0, 0.0], [33.5, 33.5]])
GRASPS = {"face_face": FACE_FACE, "vertex_face": VERTEX_FACE}


def run(grasp: str, mu: float, **kw) -> GraspExecution:
    return simulate_grasp(TRI, TRI_H, GRASPS[grasp], TRI_Z, MujocoHandConfig(friction=mu, **kw))


# ------------------------------------------------------------------- the experiment

EXPERIMENT = [  # (grasp, μ_f, held?) — what MuJoCo gives; agrees with the paper
    ("face_face", 0.25, False),
    ("face_face", 1.0, True),
    ("vertex_face", 0.25, True),
    ("vertex_face", 1.0, True),
]


@pytest.mark.parametrize("grasp, mu, held", EXPERIMENT)
def test_experiment_triangle(grasp: str, mu: float, held: bool) -> None:
    r = run(grasp, mu)
    assert r.success is held, r.reason
    assert not r.collision_on_descent, r.collision_detail
    assert r.wall_time_ms < 2000.0
    if held:
        assert r.lift_mm == pytest.approx(50.0, abs=2.0)
        assert r.slip_mm < 1.5 and r.rotation_deg < 1.0
        # The force-limited closing servo presses with 15 N along the closing line; the
        # face normal takes 15·cos α of it (α = 22.5° face–face, 0° at the vertex grasp).
        alpha = 22.5 if grasp == "face_face" else 0.0
        for f in r.peak_contact_force_n:
            assert f == pytest.approx(15.0 * math.cos(math.radians(alpha)), rel=0.05)
    else:
        # Squeezed out of the 45° wedge of the two faces: dropped, not merely tilted.
        assert r.lift_mm < 0.0 and r.slip_mm > 20.0
        assert "slipped" in r.reason


def test_experiment_thresholds_are_coulomb() -> None:
    # Face–face holds iff μ ≥ tan 22.5° = 0.414; vertex–face iff 2·μ·grip ≥ weight,
    # μ ≥ 1.52 N / 30 N = 0.051. MuJoCo brackets both.
    assert not run("face_face", 0.40).success
    assert run("face_face", 0.43).success
    assert not run("vertex_face", 0.04).success
    r = run("vertex_face", 0.08)
    assert r.success, r.reason
    assert r.object_mass_kg * 9.81 / (2 * 15.0) == pytest.approx(0.0507, abs=0.001)


def test_without_noslip_face_face_creeps_about_the_closing_line() -> None:
    """Why noslip is on by default. With impratio 10 alone, MuJoCo's regularised
    friction lets the face–face grasp turn about its closing line at μ = 1: ~9° after a
    1 s hold (just under the 10° limit), ~21° after 2 s, ~38° after 3 s. The gravity
    torque is then < 10 % of the torsional friction limit, so Coulomb friction would
    hold; it is creep at a rate set by the solver's regulariser (∝ (μ/μ_torsion)²,
    which the soft-contact model keeps constant across μ: μ 0.6 and 1.0 creep alike)."""
    r1 = simulate_grasp(TRI, TRI_H, FACE_FACE, TRI_Z,
                        MujocoHandConfig(friction=1.0, noslip_iterations=0), record_trace=True)
    assert r1.rotation_deg > 5.0 and r1.lift_mm > 40.0
    assert run("face_face", 1.0).rotation_deg < 0.5  # the default (noslip) does not creep
    r06 = run("face_face", 0.6, noslip_iterations=0)
    assert r06.rotation_deg == pytest.approx(r1.rotation_deg, abs=0.5)  # not μ-limited
    r3 = run("face_face", 1.0, noslip_iterations=0, hold_s=3.0)
    assert not r3.success and r3.rotation_deg > 3 * r1.rotation_deg  # keeps turning
    assert run("vertex_face", 1.0, noslip_iterations=0).success  # nothing to creep under
    # The rotation axis is the closing line (hand x axis), not the vertical.
    lift = [f for f in r1.trace if f.phase in ("lift", "hold")]
    q0, q1 = lift[0].object_quat_wxyz, lift[-1].object_quat_wxyz
    dq = np.empty(4)
    q0inv = np.empty(4)
    mujoco.mju_negQuat(q0inv, q0)
    mujoco.mju_mulQuat(dq, q1, q0inv)  # world-frame rotation from q0 to q1
    axis = dq[1:] / np.linalg.norm(dq[1:])
    u = np.r_[FACE_FACE[1] - FACE_FACE[0], 0.0]
    assert abs(axis @ u) / np.linalg.norm(u) > 0.9


def test_rect_short_side_holds_at_mu_one() -> None:
    r = simulate_grasp(RECT, 138.0, RECT_SHORT, 69.0, MujocoHandConfig(friction=1.0))
    assert r.success, r.reason
    assert r.d_mm == pytest.approx(33.0)
    assert r.aperture_mm == pytest.approx(33.0 + 2 * 15.0)
    assert r.object_mass_kg == pytest.approx(500 * 33 * 67 * 138 * 1e-9, rel=1e-3)
    assert r.finger_offset_mm == pytest.approx(0.0, abs=1e-9)
    assert r.wall_time_ms < 2000.0


def test_circle_column_and_non_convex_section_hold() -> None:
    th = np.linspace(0, 2 * np.pi, 97)[:-1]
    circle = np.c_[100 + 30 * np.cos(th), 50 + 30 * np.sin(th)]
    a = math.radians(30.0)
    c = np.array([[100 - 30 * math.cos(a), 50 - 30 * math.sin(a)],
                  [100 + 30 * math.cos(a), 50 + 30 * math.sin(a)]])
    r = simulate_grasp(circle, 100.0, c, 50.0, MujocoHandConfig(friction=0.5))
    assert r.success, r.reason
    # An L-shaped section is split into convex pieces; the mass is still density × volume.
    ell = np.array([[0, 0], [60, 0], [60, 20], [20, 20], [20, 60], [0, 60.0]])
    r = simulate_grasp(ell, 80.0, np.array([[0.0, 10.0], [60.0, 10.0]]), 40.0,
                       MujocoHandConfig(friction=1.0))
    assert r.success, r.reason
    assert r.object_mass_kg == pytest.approx(500 * (60 * 20 + 20 * 40) * 80 * 1e-9, rel=1e-6)


def test_tip_centres_put_contacts_on_the_line() -> None:
    cfg = MujocoHandConfig()
    u = np.array([1.0, 1.0]) / math.sqrt(2)
    t = tip_centres_mm(VERTEX_FACE, np.array([-u, u]), cfg.tip_radius_mm)
    np.testing.assert_allclose(t[0], -9.0 * u)
    np.testing.assert_allclose(t[1], VERTEX_FACE[1] + 9.0 * u)


# ------------------------------------------------------------------------ collisions


def test_collision_on_descent_is_reported() -> None:
    # Planner says the faces are 6 mm further in than they are, and the hand opens only
    # 3 mm wider: the fingertips land on the object's top on the way down.
    r = simulate_grasp(RECT, 138.0, np.array([[6.0, 33.5], [27.0, 33.5]]), 69.0,
                       MujocoHandConfig(friction=1.0, open_margin_mm=3.0),
                       contact_normals_out=np.array([[-1.0, 0.0], [1.0, 0.0]]))
    assert r.collision_on_descent
    assert any("descend" in d and "tip1" in d and "object" in d for d in r.collision_detail)
    assert "approach collided" in r.reason


def test_palm_collision_when_fingers_too_short() -> None:
    r = simulate_grasp(RECT, 138.0, RECT_SHORT, 69.0,
                       MujocoHandConfig(friction=1.0, finger_length_mm=50.0))
    assert r.collision_on_descent
    assert any("palm" in d for d in r.collision_detail)
    assert not r.success


# --------------------------------------------------------------------- result, trace


def test_trace_and_json() -> None:
    r = simulate_grasp(RECT, 138.0, RECT_SHORT, 69.0, MujocoHandConfig(friction=1.0),
                       record_trace=True)
    assert r.trace is not None
    assert len(r.trace) == pytest.approx(r.sim_time_s / 0.02, abs=2)  # ~50 Hz
    f = r.trace[-1]
    assert f.phase == "hold"
    assert f.object_pos_mm.shape == (3,) and f.object_quat_wxyz.shape == (4,)
    assert f.tip_pos_mm.shape == (2, 3)
    assert f.wrist_pos_mm[2] == pytest.approx(69.0 + 50.0, abs=1.0)
    tip_contacts = [c for c in f.contacts if "tip" in c.geom1 + c.geom2]
    assert len(tip_contacts) >= 2
    assert sum(np.linalg.norm(c.force_n) for c in tip_contacts) > 20.0
    d = r.to_dict()
    assert "trace" not in d
    back = json.loads(json.dumps(d, allow_nan=False))
    assert back["success"] is True and len(back["peak_contact_force_n"]) == 2


# ------------------------------------------------------------------------ bad inputs


@pytest.mark.parametrize(
    "kwargs, key",
    [
        (dict(friction=0.0), "execute.friction"),
        (dict(friction=-0.5), "execute.friction"),
        (dict(friction=float("nan")), "execute.friction"),
        (dict(solref_timeconst_s=0.003), "execute.solref_timeconst_s"),  # < 2 × 2 ms
        (dict(timestep_s=0.02), "execute.timestep_s"),
        (dict(condim=5), "execute.condim"),
        (dict(impratio=0.5), "execute.impratio"),
        (dict(cone="round"), "execute.cone"),
        (dict(density_kg_m3=0.0), "execute.density_kg_m3"),
        (dict(grip_force_n=0.0), "execute.grip_force_n"),
        (dict(tip_radius_mm=-1.0), "execute.tip_radius_mm"),
        (dict(lift_mm=4.0), "execute.lift_mm"),
        (dict(noslip_iterations=-1), "execute.noslip_iterations"),
    ],
)
def test_bad_config_is_refused(kwargs: dict, key: str) -> None:
    cfg = MujocoHandConfig(**kwargs)
    with pytest.raises(ConfigError) as e:
        cfg.validate()
    assert e.value.key == key
    with pytest.raises(ConfigError):  # simulate_grasp validates too
        simulate_grasp(RECT, 138.0, RECT_SHORT, 69.0, cfg)


def test_aperture_beyond_the_hand_is_refused() -> None:
    # d = 47.4 mm + 2 × 15 mm = 77.4 mm > 60 mm.
    with pytest.raises(StageError, match="aperture"):
        simulate_grasp(TRI, TRI_H, VERTEX_FACE, TRI_Z, MujocoHandConfig(max_aperture_mm=60.0))


def test_unstable_simulation_is_an_error_not_a_result(tmp_path, monkeypatch) -> None:
    # Undamped stiff tips under a huge grip blow up: MuJoCo flags a bad acceleration
    # (and resets the data); that must surface as an error.
    monkeypatch.chdir(tmp_path)
    cfg = MujocoHandConfig(solref_dampratio=1e-6, grip_force_n=1e4)
    with pytest.raises(StageError, match="unstable"):
        simulate_grasp(RECT, 138.0, RECT_SHORT, 69.0, cfg)
    assert not os.listdir(tmp_path)  # MuJoCo wrote no MUJOCO_LOG.TXT
    assert mujoco.get_mju_user_warning() is None  # the handler was restored


@pytest.mark.parametrize(
    "section, height, contacts, z, match",
    [
        (RECT, 138.0, RECT_SHORT, 150.0, "grasp_plane_z_mm"),
        (RECT, 138.0, RECT_SHORT, 0.0, "grasp_plane_z_mm"),
        (RECT, -1.0, RECT_SHORT, 69.0, "height_mm"),
        (RECT, 138.0, RECT_SHORT[:1], 69.0, "contacts_mm"),
        (RECT, 138.0, np.array([[0.0, 33.5], [0.0, 33.5]]), 69.0, "coincide"),
        (RECT, 138.0, np.array([[-5.0, 33.5], [33.0, 33.5]]), 69.0, "boundary"),
        # Both contacts on the long sides, closing line along them: nothing to press on.
        (RECT, 138.0, np.array([[0.0, 10.0], [0.0, 50.0]]), 69.0, "parallel"),
        (RECT[:2], 138.0, RECT_SHORT, 69.0, "cross_section_mm"),
        (np.array([[0, 0], [10, 10], [10, 0], [0, 10.0]]), 50.0, RECT_SHORT, 20.0,
         "valid simple polygon"),
    ],
)
def test_bad_geometry_is_refused(section, height, contacts, z, match) -> None:
    with pytest.raises(StageError, match=match):
        simulate_grasp(section, height, contacts, z, MujocoHandConfig())


def test_a_tip_sinking_deeper_than_its_radius_is_no_grasp() -> None:
    # 1000 N on the soft tips (tuned at 15 N: 0.9 mm into the object) pushes them 23 mm into the 33 mm side
    # and MuJoCo still lifts the prism: a "held" that is no grasp.  The run is refused, naming what to change
    with pytest.raises(StageError, match=r"not physical: a fingertip sank 2\d\.\d mm .*9 mm radius.*grip_force_n"):
        simulate_grasp(RECT, TRI_H, RECT_SHORT, TRI_Z, MujocoHandConfig(friction=1.0, grip_force_n=1000.0))
    ok = simulate_grasp(RECT, TRI_H, RECT_SHORT, TRI_Z, MujocoHandConfig(friction=1.0, grip_force_n=100.0))
    assert ok.success and 4.0 < ok.max_penetration_mm < 9.0  # deep, but the tip's centre stays outside
