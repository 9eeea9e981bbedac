"""``execute=mujoco`` through the real CLI composition, and THE EXPERIMENT of issue 6.

The paper's right isosceles prism (legs 67 mm, oracle perception): k2 = 0.001 plans a
face–face grasp (α ≈ 22.7° at both faces), k2 = 0.01 the vertex–face grasp (right-angle
vertex to the hypotenuse, α = 0). At μ_f = 0.25 < tan 22.7° the face–face grasp is
squeezed out of the 45° wedge and drops; at μ_f = 1 it holds; the vertex–face grasp
holds at both (its limit is weight / (2·grip) ≈ 0.05). That is what MuJoCo 4.0.1 gives
with the default contact model (elliptic cones, condim 4, impratio 10, noslip 10) and
what the paper predicts.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
from softgrasp.errors import ConfigError, StageError
from softgrasp.pipeline import run_pipeline
from softgrasp.viz.recording import read_entity_paths

from ..conftest import compose_cfg

pytestmark = pytest.mark.slow  # whole runs, sweeps and MuJoCo episodes in module fixtures

BASE = ["object=tri_prism", "pipeline=oracle", "execute=mujoco"]


def cfg_for(*overrides: str):
    return compose_cfg([*BASE, *overrides])


def run(tmp_path, *overrides: str) -> dict:
    return run_pipeline(cfg_for(*overrides), tmp_path, progress=False)


# (k2, μ_f) → (planned contact kinds, sorted; held?) as MuJoCo gives it
EXPERIMENT = {
    (0.001, 0.25): (["edge", "edge"], False),
    (0.001, 1.0): (["edge", "edge"], True),
    (0.01, 0.25): (["edge", "vertex"], True),
    (0.01, 1.0): (["edge", "vertex"], True),
}


@pytest.fixture(scope="module")
def experiment(tmp_path_factory) -> dict:
    out = {}
    for k2, mu in EXPERIMENT:
        d = tmp_path_factory.mktemp(f"k2_{k2}_mu_{mu}")
        out[k2, mu] = (run(d, f"k2={k2}", f"execute.friction={mu}"), d)
    return out


@pytest.mark.parametrize("k2, mu", list(EXPERIMENT))
def test_the_experiment(experiment, k2: float, mu: float) -> None:
    res, run_dir = experiment[k2, mu]
    kinds, held = EXPERIMENT[k2, mu]
    assert res["status"] == "ok"
    assert sorted(res["grasp"]["contact_kinds"]) == kinds
    ex = res["execute"]
    assert ex["backend"] == "mujoco" and ex["simulated"] is True
    assert ex["friction"] == mu
    assert ex["success"] is held, ex["reason"]
    assert not ex["collision_on_descent"], ex["collision_detail"]
    assert ex["wall_time_ms"] < 2000.0
    if held:
        assert ex["lift_mm"] == pytest.approx(50.0, abs=2.0)
        assert ex["slip_mm"] < 1.5 and ex["rotation_deg"] < 1.0
        assert ex["reason"].startswith("held")
    else:
        assert ex["lift_mm"] < 0.0 and "slipped" in ex["reason"]
    # Ferrari–Canny (3-D soft finger) agrees with the physics on force closure here.
    assert "3-D soft finger" in ex["ferrari_canny_model"]
    assert (ex["ferrari_canny_eps"] > 0) is held
    # What result.json holds is what run_pipeline returned, and is strict JSON.
    on_disk = json.loads((run_dir / "result.json").read_text())
    assert on_disk["execute"]["success"] is held
    json.dumps(on_disk["execute"], allow_nan=False)


def test_face_face_needs_more_friction_than_tan_alpha(experiment) -> None:
    res, _ = experiment[0.001, 1.0]
    alpha = res["grasp"]["alpha_deg"]
    assert 22.0 < alpha < 23.0
    assert 0.25 < math.tan(math.radians(alpha)) < 1.0  # the two μ_f bracket the limit


def test_hull_normals_aim_the_fingers(experiment) -> None:
    # Vertex–face: the vertex finger presses along the closing line (the soft finger
    # envelops the edge), the other along the hypotenuse's normal, which is that line.
    ex = experiment[0.01, 1.0][0]["execute"]
    r = 1 / math.sqrt(2)
    n = sorted(tuple(round(x, 9) for x in v) for v in ex["contact_normals_out"])
    assert n == [(-round(r, 9), -round(r, 9)), (round(r, 9), round(r, 9))]
    assert ex["peak_contact_force_n"] == pytest.approx([15.0, 15.0], rel=0.05)


def test_run_rrd_has_the_simulation(experiment) -> None:
    _, run_dir = experiment[0.001, 0.25]
    paths, ids = read_entity_paths(run_dir / "run.rrd")
    sim = {p for p in paths if p.startswith("/world/sim/")}
    assert {"/world/sim/object", "/world/sim/object/prism", "/world/sim/fingertips",
            "/world/sim/contacts", "/world/sim/forces"} <= sim
    assert len(ids) == 1


def test_friction_sweep_through_the_cli(tmp_path) -> None:
    # A Hydra multirun over execute.friction, as a user would type it.
    sweep = tmp_path / "sweep"
    proc = subprocess.run(
        [sys.executable, "-m", "softgrasp", "run", "--multirun", *BASE, "k2=0.01",
         "execute.friction=0.03,0.5", f"hydra.sweep.dir={sweep}"],
        capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    got = {}
    for job in (0, 1):
        r = json.loads((sweep / str(job) / "result.json").read_text())
        assert r["status"] == "ok"
        got[r["execute"]["friction"]] = r["execute"]["success"]
    # Below weight / (2·grip) ≈ 0.05 even the vertex grasp drops.
    assert got == {0.03: False, 0.5: True}


def test_collision_is_reported_and_optionally_rejected(tmp_path) -> None:
    # Fingers 66 mm long: the palm (69 + 66 = 135 mm) lands on the 138 mm prism's top.
    r = run(tmp_path / "a", "k2=0.01", "execute.finger_length_mm=66")["execute"]
    assert r["collision_on_descent"] and any("palm" in d for d in r["collision_detail"])
    assert r["success"] is True and "approach collided" in r["reason"]
    r = run(tmp_path / "b", "k2=0.01", "execute.finger_length_mm=66",
            "execute.reject_colliding=true")["execute"]
    assert r["held"] is True and r["success"] is False and r["rejected_for_collision"]
    assert r["reason"].startswith("rejected: the approach collided")


@pytest.mark.parametrize(
    "override, key",
    [
        ("execute.friction=0", "execute.friction"),
        ("execute.friction=-1", "execute.friction"),
        ("execute.clearance_mm=0", "execute.clearance_mm"),
        ("execute.condim=5", "execute.condim"),
        ("execute.solref_timeconst_s=0.003", "execute.solref_timeconst_s"),
        ("+execute.no_such_knob=1", "execute.no_such_knob"),
        ("+execute.extra.no_such_knob=1", "execute.no_such_knob"),  # the old spelling, translated
    ],
)
def test_bad_physics_input_names_the_key(tmp_path, override: str, key: str) -> None:
    with pytest.raises(ConfigError) as e:
        run(tmp_path, override)
    assert e.value.key == key
    r = json.loads((tmp_path / "result.json").read_text())
    assert r["status"] == "failed" and key in r["error"]["message"]


def test_aperture_beyond_the_hand_makes_the_planner_choose_another_grasp(tmp_path) -> None:
    # The vertex–face grasp needs 47.4 + 2 × 15 = 77.4 mm between the tip surfaces: with a
    # 75 mm hand the planner passes over it and takes the best line the hand can open for
    # (the 22.5° face–face chord: 41.3 + 30 = 71.3 mm).
    r = run(tmp_path, "k2=0.01", "execute.max_aperture_mm=75")
    assert r["status"] == "ok" and "vertex" not in r["grasp"]["contact_kinds"]
    assert r["grasp"]["rejected_candidates"] > 0 and any("rejected" in n for n in r["notes"])
    assert r["execute"]["aperture_mm"] <= 75.0


def test_no_grasp_the_hand_can_reach_is_an_error(tmp_path) -> None:
    with pytest.raises(StageError, match="no line through the centroid gives a grasp the hand can execute"):
        run(tmp_path, "k2=0.01", "execute.max_aperture_mm=20")
    r = json.loads((tmp_path / "result.json").read_text())
    assert r["status"] == "failed" and "grasp_score" in r["error"]["message"]
