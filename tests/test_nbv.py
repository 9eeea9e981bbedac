"""capture.policy=nbv (issue 16): the bounds, the score and the stop rule on known answers; the config keys."""

from __future__ import annotations

import numpy as np
import pytest

from softgrasp.config import validate
from softgrasp.errors import ConfigError
from softgrasp.pipeline import run_pipeline
from softgrasp.stages import nbv

from .conftest import compose_cfg

FAST = ["execute=dryrun", "recording.enabled=false", "recording.plots=false"]
SQUARE = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
SIDES = np.array([[0, 0, 1, 0], [10, 0, 0, 1], [10, 10, -1, 0], [0, 10, 0, -1]], float)


def _run(tmp_path, *over):
    return run_pipeline(compose_cfg(["capture.policy=nbv", *FAST, *over]), tmp_path, progress=False)


# ------------------------------------------------------------------ the pure functions
def test_inner_bound_of_a_square_seen_only_face_on_is_empty_and_pivots_make_it_the_square():
    # four lines along the sides: each touches somewhere on its side, so the object may be a point's
    # neighbourhood of the centre (one touch point per side, opposite corners): no inner bound
    assert len(nbv.inner_bound(SQUARE, SIDES, 0.01)) == 0
    # lines through the corners from other directions pin the corners: the square itself (within tol)
    diag = np.array([[0, 0, 1, -1], [10, 0, 1, 1], [10, 10, -1, 1], [0, 10, 1, 1]], float)
    inner = nbv.inner_bound(SQUARE, np.vstack([SIDES, diag]), 0.01)
    assert nbv.polygon_area(inner) == pytest.approx(100.0, rel=0.01)
    # or the real corners given as sure points
    assert nbv.polygon_area(nbv.inner_bound(SQUARE, SIDES, 0.01, sure=SQUARE)) == pytest.approx(100.0)


def test_inner_bound_of_a_circle_lies_inside_it_and_a_triangle_hull_has_none():
    a = np.arange(24) * 2 * np.pi / 24
    lines = np.hstack([10 * np.stack([np.cos(a), np.sin(a)], 1), np.stack([-np.sin(a), np.cos(a)], 1)])
    hull = 10 / np.cos(np.pi / 24) * np.stack([np.cos(a + np.pi / 24), np.sin(a + np.pi / 24)], 1)
    inner = nbv.inner_bound(hull, lines, 0.01)
    assert len(inner) >= 12 and np.hypot(*inner.T).max() <= 10.0 + 1e-9  # sound: inside the true circle
    assert nbv.polygon_area(inner) > 0.9 * np.pi * 100
    tri = np.array([[0, 0], [10, 0], [0, 10]], float)
    tl = np.array([[0, 0, 1, 0], [10, 0, -1, 1], [0, 10, 0, -1]], float)
    assert len(nbv.inner_bound(tri, tl, 0.01)) == 0  # a sliver along any edge fits


def test_score_is_how_far_the_deepest_cut_reaches_past_the_contacts():
    hull = np.array([[-20, -10], [20, -10], [30, 10], [-30, 10]], float)
    inner = np.array([[-10, -5], [10, -5], [10, 5], [-10, 5]], float)
    contacts = np.array([[30, 10], [-20, -10]], float)  # two hull corners not yet pinned
    far = 200 * np.array([[np.cos(t), np.sin(t)] for t in np.deg2rad(np.arange(0, 360, 45))])
    s = nbv.score_candidates(far, hull, inner, contacts, np.zeros((0, 2)))
    assert s.shape == (8,) and np.all(s >= 0) and s.max() > 0
    # the known object (inner = hull): no view can cut anything
    assert np.allclose(nbv.score_candidates(far, hull, hull, contacts, np.zeros((0, 2))), 0.0, atol=1e-9)
    # the depth by hand: from (200, 0) the upper tangent to the inner box touches (10, 5); the contact
    # (30, 10) lies beyond it by its distance to that line (plus the hull's deepest vertex, x 0.1)
    u = np.array([10.0, 5.0]) - far[0]
    u /= np.hypot(*u)
    depth = abs((30 - 200) * u[1] - (10 - 0) * u[0])
    assert s[0] >= depth - 1e-9


def test_stop_rule():
    inf = {"J_bound": float("inf"), "theta_bound_deg": float("inf"), "flat": False}
    assert nbv.stop_test(inf, 0.01, 2.0) == (False, "no inner bound yet")
    ok, why = nbv.stop_test({"J_bound": 0.004, "theta_bound_deg": 1.0, "flat": False}, 0.01, 2.0)
    assert ok and why.startswith("settled: J bound")
    assert not nbv.stop_test({"J_bound": 0.004, "theta_bound_deg": 30.0, "flat": False}, 0.01, 2.0)[0]
    ok, why = nbv.stop_test({"J_bound": 0.004, "theta_bound_deg": 30.0, "flat": True}, 0.01, 2.0)
    assert ok and "J alone" in why
    assert not nbv.stop_test({"J_bound": 0.02, "theta_bound_deg": 0.0, "flat": True}, 0.01, 2.0)[0]


# ------------------------------------------------------------------ the config keys
@pytest.mark.parametrize("over, key", [
    (["capture.policy=best"], "capture.policy"),
    (["capture.policy=nbv", "capture.max_views=3"], "capture.max_views"),
    (["capture.policy=nbv", "capture.max_views=40"], "capture.max_views"),
    (["capture.policy=nbv", "capture.nbv.initial_views=2"], "capture.nbv.initial_views"),
    (["capture.policy=nbv", "capture.stop.j_tol=-1"], "capture.stop.j_tol"),
    (["capture.policy=nbv", "capture.stop.theta_tol_deg=100"], "capture.stop.theta_tol_deg"),
    (["capture.policy=nbv", "capture.stop.min_score_mm=-1"], "capture.stop.min_score_mm"),
    (["capture.policy=nbv", "capture.heights_mm=[30,60]", "object=frustum"], "capture.policy"),
])
def test_bad_nbv_keys_are_refused_in_one_line_naming_the_key(over, key):
    with pytest.raises(ConfigError) as e:
        validate(compose_cfg(over))
    msg = str(e.value)
    assert e.value.key == key and f"{key}':" in msg and "\n" not in msg


def test_uniform_ignores_the_nbv_keys():
    validate(compose_cfg(["n=3"]))  # initial_views (4) > n is no matter for uniform


# ------------------------------------------------------------------ known answers, end to end
#: what noise allows above the stated bound: noise=none still has the scan's sub-pixel error (bearings to
#: ~0.02°, line tolerance 0.01-0.3 mm), which moves J on the truth by ~1e-3; noise=paper by ~5e-3
SLACK_NONE, SLACK_PAPER = 0.001, 0.005


def _honest(res, slack: float) -> None:
    nb = res["nbv"]
    last = nb["bound"][-1]
    if nb["stop_reason"].startswith("settled"):
        assert res["metrics"]["J_regret"] <= last["J_bound"] + slack, nb["stop_reason"]


def test_square_settles_in_few_views_with_the_uniform_grasp(tmp_path):
    res = _run(tmp_path, "object=polygon", "object.vertices_mm=[[-25,-25],[25,-25],[25,25],[-25,25]]",
               "object.pose.yaw_deg=10")
    nb = res["nbv"]
    assert res["status"] == "ok" and nb["stop_reason"].startswith("settled")
    assert len(res["views"]) == nb["views_taken"] == len(nb["order"]) <= 12
    assert [v["view"] for v in res["views"]] == nb["order"]  # in the order taken
    assert nb["scores"][:4] == [None] * 4 and all(s is not None for s in nb["scores"][4:])
    assert res["metrics"]["J_regret"] < 0.01 and res["grasp"]["contact_kinds"] == ["edge", "edge"]
    _honest(res, SLACK_NONE)


def test_fig10_triangle_settles_on_the_vertex_face_grasp(tmp_path):
    res = _run(tmp_path, "object=tri_prism")
    nb = res["nbv"]
    assert nb["stop_reason"].startswith("settled") and nb["views_taken"] <= 12
    assert sorted(res["grasp"]["contact_kinds"]) == ["edge", "vertex"]
    assert res["metrics"]["J_regret"] < 0.01 and res["metrics"]["grasp_theta_error_deg"] < 2.0
    _honest(res, SLACK_NONE)


@pytest.mark.slow
def test_circle_never_settles_a_corner_and_stops_on_J_alone(tmp_path):
    res = _run(tmp_path, "object=circle_column", "capture.stop.j_tol=0.05")
    nb = res["nbv"]
    assert "J alone" in nb["stop_reason"] and nb["views_taken"] < 36
    assert res["edges"]["n_real"] == 0
    _honest(res, SLACK_NONE)


@pytest.mark.slow
def test_noisy_triangle_stops_honestly(tmp_path):
    res = _run(tmp_path, "object=tri_prism", "noise=paper", "seed=2")
    _honest(res, SLACK_PAPER)


def test_replay_chooses_among_the_recorded_views(tmp_path):
    res = _run(tmp_path, "capture=replay", "capture.dataset=tri_prism_paper", "capture.max_views=6")
    nb = res["nbv"]
    assert res["status"] == "ok" and nb["candidates"] == 8 and nb["views_taken"] <= 6
    assert len(set(nb["order"])) == len(nb["order"])  # each recorded view once
    assert nb["stop_reason"]


def test_a_rig_that_cannot_choose_is_refused(tmp_path):
    from softgrasp.hardware.sim.rig import SimRig

    SimRig.chooses_poses = False
    try:
        with pytest.raises(ConfigError, match="capture.policy"):
            _run(tmp_path, "object=tri_prism")
    finally:
        SimRig.chooses_poses = True


# ------------------------------------------------------------------ what a user sees
def _view_rows(rrd) -> dict[str, list[tuple[int, dict]]]:
    """{entity path: [(view timeline step, that row's columns)]} of an .rrd, read with rerun's reader."""
    from rerun.chunk import RrdReader

    out: dict[str, list[tuple[int, dict]]] = {}
    for chunk in RrdReader(str(rrd)).store().stream():
        cols = chunk.to_record_batch().to_pydict()
        for k, step in enumerate(cols.get("view") or []):
            if step is not None:
                out.setdefault(str(chunk.entity_path), []).append((int(step), {c: v[k] for c, v in cols.items()}))
    return out


def _ring_area(row: dict) -> float:
    strips = row.get("LineStrips3D:strips") or []
    return nbv.polygon_area(np.asarray(strips[0])[:-1, :2]) if strips else 0.0


def test_the_recording_replays_the_choice_on_the_view_timeline(tmp_path):
    res = run_pipeline(compose_cfg(["capture.policy=nbv", "object=tri_prism", "execute=dryrun",
                                    "recording.plots=false"]), tmp_path, progress=False)
    nb = res["nbv"]
    order, taken = nb["order"], nb["views_taken"]
    rows = _view_rows(tmp_path / "run.rrd")
    # step k of the view timeline is the k-th view taken: its cone is logged there, whatever its pose index
    for k, i in enumerate(order):
        assert [s for s, _ in rows[f"/world/cones/{i}"]] == [k], (i, k)
    # a decision after every view from the first bound on (the first views are taken without one)
    first = len(nb["bound"]) and nb["bound"][0]["views"]
    steps = [s for s, _ in rows["/world/nbv/inner"]]
    assert steps == list(range(first - 1, taken)) == [b["views"] - 1 for b in nb["bound"]]
    hull = [_ring_area(r) for _, r in sorted(rows["/world/nbv/hull"], key=lambda t: t[0])]
    inner = [_ring_area(r) for _, r in sorted(rows["/world/nbv/inner"], key=lambda t: t[0])]
    assert all(b <= a + 1e-6 for a, b in zip(hull, hull[1:]))  # more views only cut the hull
    assert all(0 <= i <= h + 1e-6 for i, h in zip(inner, hull)) and inner[-1] > 0
    # the candidates and the next pose at every decision but the last, which is cleared
    nxt = sorted(rows["/world/nbv/next"], key=lambda t: t[0])
    for (s, r), pose in zip(nxt[:-1], order[first:]):
        assert r["Points3D:labels"] == [f"next: pose {pose}"], s
    assert nxt[-1][0] == taken - 1 and nxt[-1][1].get("Clear:is_recursive") is not None
    logs = [r["TextLog:text"][0] for s, r in rows["/log"] if s == first - 1 and "nbv after" in r["TextLog:text"][0]]
    assert len(logs) == 1 and logs[0].startswith(f"nbv after {first} views: J bound ")
    assert f"next: pose {order[first]} (best scores: pose {order[first]} " in logs[0], logs[0]
    cand = dict(rows["/world/nbv/candidates"])
    assert len(cand[first - 1]["Points3D:positions"]) == nb["candidates"] - first  # the poses not yet taken


def test_the_report_plots_views_taken_against_regret_for_both_policies():
    import pandas as pd

    from softgrasp.sweeps.report import make_figures, views_table
    from softgrasp.sweeps.summary import _flatten_result

    rows = []
    for policy, n, views, regret in (("uniform", 12, 12, 0.17), ("uniform", 36, 36, 0.004),
                                     ("nbv", 36, 7, 0.006), ("nbv", 36, 9, 0.002)):
        res = {"status": "ok", "object": "kite", "n": n, "noise": "paper",
               "views": [{"view": i, "status": "used"} for i in range(views)],
               "metrics": {"J_regret": regret, "grasp_theta_error_deg": 100 * regret}}
        if policy == "nbv":
            res["nbv"] = {"views_taken": views, "stop_reason": "settled"}
        rows.append(_flatten_result(res))
    df = pd.DataFrame(rows)
    t = views_table(df)
    assert t["policy"].tolist() == ["uniform", "uniform", "nbv", "nbv"]
    assert t["views"].tolist() == [12, 36, 7, 9] and t["J_regret"].tolist() == [0.17, 0.004, 0.006, 0.002]
    figs, _ = make_figures(df)
    ax = figs["views_vs_regret"].axes[0]
    assert set(ax.get_legend_handles_labels()[1]) == {"uniform: median per n", "nbv: median (2 runs)"}
    star = [c for c in ax.collections if len(c.get_offsets()) == 1][-1]
    assert np.allclose(star.get_offsets()[0], [8.0, 0.004])  # nbv's median views and J-regret
    assert "views_vs_regret" not in make_figures(df[t["policy"] == "uniform"])[0]  # one policy: no plot


def test_a_corner_the_views_have_not_decided_is_cut_off_in_one_bound_shape():
    # the square's corner (10, 10), split by the hull into two vertices of one cluster the edge filter
    # called fake: the object may lack it; the sure region stops at the chord (10, 4)-(4, 10).  Cutting
    # the corner (both its vertices) leaves conv(I ∪ the other three corners): 100 - 6·6/2 = 82 by hand.
    from softgrasp.stages.edge_filter import VertexEvidence

    H = np.array([[0, 0], [10, 0], [10, 9.9], [9.9, 10], [0, 10]], float)
    inner = np.array([[0, 0], [10, 0], [10, 4], [4, 10], [0, 10]], float)
    ev = [VertexEvidence(0, 0, 3, 90, 90, True), VertexEvidence(1, 1, 3, 90, 90, True),
          VertexEvidence(2, 2, 2, 80, 90, False, "2 lines"), VertexEvidence(3, 2, 2, 80, 90, False, "2 lines"),
          VertexEvidence(4, 3, 3, 90, 90, True)]
    groups = nbv.undecided_corners(len(H), ev, 10.0)
    assert [g.tolist() for g in groups] == [[2, 3]]  # one corner, both its vertices
    assert nbv.undecided_vertices(H, ev, 10.0).tolist() == [[10, 9.9], [9.9, 10]]  # what the score aims at
    cut = nbv._corner_shapes(H, inner, groups)
    assert list(cut) == ["cut 2,3"] and nbv.polygon_area(cut["cut 2,3"]) == pytest.approx(82.0)
    assert nbv._corner_shapes(H, inner, []) == {}  # all decided: no cut
    # a cluster that turns less than min_turn_deg is a face's crossing, not a corner to cut
    flat = [VertexEvidence(2, 2, 2, 5, 4.0, False, "2 lines")]
    assert nbv.undecided_corners(len(H), flat, 10.0) == []


def test_a_corner_the_hull_spread_over_two_vertices_is_one_undecided_corner():
    # random polygon 2's 13.9° corner at 7 views: the hull puts vertices at (0, 0), turning 9.9°, and
    # 4.2 mm on, turning 4.0° (each its own cluster, called fake): neither turns by 10°, together they do
    from softgrasp.stages.edge_filter import VertexEvidence

    H = np.array([[0, 0], [4.2, 0], [30, 10], [10, 40], [-20, 20]], float)
    ev = [VertexEvidence(0, 0, 2, 9.9, 9.9, False, "2 lines"), VertexEvidence(1, 1, 2, 4.0, 4.0, False, "2 lines"),
          VertexEvidence(2, 2, 3, 90, 90, True), VertexEvidence(3, 3, 3, 90, 90, True),
          VertexEvidence(4, 4, 3, 90, 90, True)]
    assert nbv.undecided_corners(len(H), ev, 10.0) == []  # without the vertices: per cluster only
    assert [g.tolist() for g in nbv.undecided_corners(len(H), ev, 10.0, H)] == [[0, 1]]
    assert nbv.undecided_vertices(H, ev, 10.0).tolist() == [[0, 0], [4.2, 0]]  # what the score aims at
    far = H.copy()
    far[1] = [nbv.SPLIT_CORNER_MM + 0.1, 0.0]  # farther apart than SPLIT_CORNER_MM: two faces' crossings
    assert nbv.undecided_corners(len(H), ev, 10.0, far) == []
    weak = [VertexEvidence(0, 0, 2, 5.0, 5.0, False, "2 lines"), VertexEvidence(1, 1, 2, 4.0, 4.0, False, "2 lines")]
    assert nbv.undecided_corners(len(H), weak + ev[2:], 10.0, H) == []  # 9° together: less than min_turn_deg
    # a cluster of two vertices counts its turn once
    one = [VertexEvidence(0, 0, 2, 6.0, 6.0, False, "2 lines"), VertexEvidence(1, 0, 2, 6.0, 6.0, False, "2 lines")]
    assert nbv.undecided_corners(len(H), one + ev[2:], 10.0, H) == []


RANDOM1 = "object.vertices_mm=[[-31.371,-15.522],[-37.869,10.991],[-22.346,35.451],[17.868,30.143],[20.86,8.316]]"


def test_a_grasp_no_view_can_decide_stops_stalled_with_the_36_view_grasp(tmp_path):
    # a pentagon whose chosen grasp keeps a J bound ~0.02 > j_tol however many views (uniform n = 15 / 24 /
    # 36 / 72 are 0.015 / 0.011 / 0.013 / 0.017 off: a blunt corner): once no candidate can cut near the
    # contacts or an undecided corner, nbv stops, says it did not settle, and holds the 36-view grasp
    # within what it says the views can still change (measured: 15 views, J-regret 0.0195 against the
    # 36 views' 0.0134, its J bound 0.022; the angle 0.58° from the 36-view grasp's, its bound 1.53°.
    # Before the corners were anchored, 2026-12-24, the two regrets were 0.0181 and 0.0183)
    res = _run(tmp_path / "nbv", "object=polygon", RANDOM1)
    nb = res["nbv"]
    assert nb["stop_reason"].startswith("stalled, not settled") and nb["views_taken"] <= 20
    last = nb["bound"][-1]
    assert last["J_bound"] > 0.01  # what it says: not settled
    assert res["metrics"]["J_regret"] <= last["J_bound"]
    u36 = run_pipeline(compose_cfg(["object=polygon", RANDOM1, *FAST]), tmp_path / "u36", progress=False)
    assert abs(res["metrics"]["J_regret"] - u36["metrics"]["J_regret"]) < last["J_bound"]
    gap = abs(res["grasp"]["theta_deg"] - u36["grasp"]["theta_deg"])
    assert min(gap, 180.0 - gap) < last["theta_bound_deg"]
    assert res["grasp"]["contact_kinds"] == u36["grasp"]["contact_kinds"]


def test_nbv_without_a_capture_stage_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"capture\.policy': nbv chooses the views a capture stage takes"):
        _run(tmp_path, "pipeline=oracle", "object=tri_prism")


def test_views_without_a_feasible_grasp_are_spread_and_each_decision_row_is_complete(tmp_path):
    # a hand that opens to 30 mm fits no grasp of the 47 mm triangle: nbv spreads its views to max_views
    import json

    from softgrasp.errors import StageError

    with pytest.raises(StageError, match="grasp"):  # and the run says so: no grasp on the views it took
        _run(tmp_path, "object=tri_prism", "n=12", "execute.max_aperture_mm=30", "capture.max_views=6")
    res = json.loads((tmp_path / "result.json").read_text())
    nb = res["nbv"]
    assert res["status"] == "failed"
    assert nb["views_taken"] == 6 and nb["stop_reason"].startswith("max_views 6 reached, not settled: no grasp yet")
    assert all(set(b) == {"views", "J_bound", "theta_bound_deg", "J_spread", "inner_area_fraction", "flat", "why"}
               for b in nb["bound"])
    assert nb["bound"][0]["flat"] is None and nb["order"][:4] == [0, 3, 6, 9]

