"""result.json is frozen: every key and every number of five fixed-seed runs, to 1e-9 (what MuJoCo measures, 1e-6 too,
on the MuJoCo release the references were measured with: PINNED_MUJOCO).

The references in tests/data/pinned/ were written by softgrasp before the stage redesign
(commit 2dcfe09) with the old override names; each case here runs with today's names.
Timings, the run id and MuJoCo's wall time are left out: they differ between any two runs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from softgrasp.errors import SoftgraspError
from softgrasp.pipeline import run_pipeline

from .conftest import compose_cfg

PINNED = Path(__file__).parent / "data" / "pinned"

CASES = {
    "sim_paper": ["object=rect_prism", "object.pose.x_mm=13", "object.pose.y_mm=-8", "object.pose.yaw_deg=17",
                  "n=36", "noise=paper", "seed=3", "capture.band_rays=all", "noise.draw=image", "scan.row_window_px=null",
                  "edges.anchor_corners=false", "scan.median_level_px=null"],
    "replay_tri": ["capture=replay", "capture.dataset=tri_prism_paper", "execute=dryrun", "scan.row_window_px=null",
                   "edges.anchor_corners=false", "scan.median_level_px=null"],
    "oracle_tri": ["object=tri_prism", "pipeline=oracle", "k2=0.001"],
    "failed_replay": ["capture=replay", "capture.dataset=tri_prism_paper", "segment.red_threshold=300", "n=8"],
    "sim_binary": ["object=half_cylinder", "object.pose.x_mm=10", "object.pose.y_mm=5", "n=12", "scan=binary",
                   "execute=dryrun", "capture.band_rays=all", "edges.anchor_corners=false"],
}
# issue 17: the simulator's default integrates only the band's pixels near the object or a colour edge with
# 16 rays; the references were rendered with 16 rays in every band pixel, which band_rays=all still gives
# (tests/test_band_path.py compares the two renderers); and its image noise is drawn from streams addressed by
# pixel, the references' with numpy's normal() over the whole image, which noise.draw=image still gives
# 2026-12-24: redness's rows are summed near their first estimate by default (scan.row_window_px=1.0); the
# references summed whole rows, which scan.row_window_px=null still gives (what the default changes in these two
# runs: test_what_the_row_window_changes_in_the_pinned_runs)
# 2026-12-24: each real corner's lines are turned onto their common point by default (edges.anchor_corners,
# softgrasp/stages/anchor.py); the references intersect the lines as measured, which edges.anchor_corners=false
# still gives (what anchoring changes in these runs: test_what_anchoring_changes_in_the_pinned_runs)
# 2026-12-24 (second session): redness's and color's rows read the colours beside the edge nearer to it
# (scan.median_level_px=[1.0, 2.0]); the references read them at scan.level_px, which scan.median_level_px=null
# still gives (what it changes: test_what_reading_the_colours_nearer_changes_in_the_pinned_runs)
# the same runs as the references were made, in the old spelling (translated, with a note)
OLD_SPELLING = {
    "oracle_tri": ["object=tri_prism", "perception=oracle", "k2=0.001"],
    "failed_replay": ["capture=replay", "capture.dataset=tri_prism_paper", "perception.segment.red_threshold=300",
                      "n=8"],
    "sim_binary": ["object=half_cylinder", "object.pose.x_mm=10", "object.pose.y_mm=5", "n=12",
                   "perception.scan.method=binary", "execute.backend=dryrun", "capture.band_rays=all",
                   "edges.anchor_corners=false"],
}


# the one sentence of result.json that names a config option renamed by the redesign
_RENAMED_IN_NOTES = {"perception=oracle": "pipeline=oracle"}


def _renamed(want: dict) -> dict:
    for old, new in _RENAMED_IN_NOTES.items():
        want["notes"] = [n.replace(old, new) for n in want["notes"]]
    return want


# What later issues changed on purpose, each checked exactly by its own test below; everything
# else stays as the references hold it.
#: keys added to result.json since the references
ADDED_KEYS = {"consistency": "issue 12: how consistent the views were (softgrasp/stages/checks.py)"}
#: fields added to a dict of the references since: (its dotted key, field) -> why (each checked by its own test)
ADDED_FIELDS = {("consistency", "arc_median_px"): "2026-12-24: the views' median arc in pixels, for the note on "
                                                  "objects too small in the images (tests/stages/test_checks.py)",
                ("consistency", "dropped_views"): "2026-12-24: the views left out because, without each, every other "
                                                  "edge agrees (checks.drop_views; tests/stages/test_checks.py)",
                ("consistency", "ends_off_mask"): "2026-12-24: ends the scan placed more than 2 px from the mask's own "
                                                  "edge, a many-coloured object's (tests/stages/test_checks.py)"}
#: fields added to every item of a list since the references: (list's dotted key, field) -> why
ADDED_ITEM_FIELDS = {("edges.evidence", "reason"): "issue 14.4: why a vertex is fake ('' when real)"}
#: (case, dotted key) -> the value now, changed since the references
CHANGED = {
    # issue 12: each skip reason once, with its count and what to try, instead of one clause a view
    ("failed_replay", "error.message"):
        "hull: only 0 usable views, need at least 3; no object on the scan circle (nothing red at the grasp "
        "plane's height in this view) in 8 of 8 views: is the object what the segmentation looks for "
        "(segment=redness finds a red object)? try segment=background with a background pass, or segment=color",
}
# issue 14.1: the soft-finger ε on the exact limit surface, torques over one scale per object (the hull's
# largest centroid-to-vertex distance); issue 14.2: one J rule on the truth (a contact within corner_tol_mm
# of a true corner holds it and is measured from it), the optimum refined from one evaluated set
_EPS_MODEL = ("3-D soft finger: L1 grasp wrench space, exact limit surface (f_t/mu)^2 + (tau_n/mu_t)^2 <= f_n^2 "
              "(mu=1, mu_t=2.356 mm = (3π/16)·mu·a, a=4 mm); torques about the hull centroid / L={L} mm, the "
              "hull's largest centroid-vertex distance; hull inward normals")
CHANGED.update({
    # the old 0.0242° was the grid's resolution: the optimum is now refined onto the chosen line
    ("oracle_tri", "metrics.grasp_theta_error_deg"): pytest.approx(0.0, abs=1e-9),
    ("oracle_tri", "metrics.J_true_optimum"): 0.8935329010479102,
    ("oracle_tri", "execute.ferrari_canny_eps"): 0.03966495202605308,
    ("oracle_tri", "execute.ferrari_canny_eps_2d"): 0.16744683375432268,
    ("oracle_tri", "execute.ferrari_canny_model"): _EPS_MODEL.format(L="49.939"),
    # the 1 mm corner rule no longer lets the optimum slide a contact down a face
    ("replay_tri", "metrics.J_true_optimum"): 1.0,
    ("replay_tri", "metrics.J_regret"): 0.025816685486188096,
    ("replay_tri", "metrics.J_true_chosen"): 1.025816685486188,
})
# issue 14.4: the corner filter decides from what the views resolve.  On sim_paper it changes which hull
# vertices of each corner's cluster are marked real (3 more: a corner split by noise now counts its whole
# turn), so the grasp's contact moves by 0.03 mm: this case is re-pinned on the result after it, and
# test_what_issue_14_4_changed_in_sim_paper holds the two references to what that change may move
REPINNED = {"sim_paper": "sim_paper_issue14_4.json"}


def _cluster_starts(evidence: list[dict]) -> list[int]:
    """Each vertex's cluster as the index of the cluster's first vertex (the one whose predecessor,
    cyclically, is in another cluster): a numbering that does not depend on which vertex is first."""
    m = len(evidence)
    cl = [e["cluster"] for e in evidence]
    start = {}
    for i in range(m):
        if cl[i - 1] != cl[i] or m == 1:
            start.setdefault(cl[i], i)
    return [start.get(c, 0) for c in cl]


def _from_the_lowest_vertex(want: dict, got: dict) -> list[str]:
    """issue 17: visual_hull intersects the 2n half-planes itself (their polar duals' convex hull) and
    returns the vertices counter-clockwise from the lowest (least y, then least x), where GEOS's
    overlays started them anywhere.  ``want``'s hull is turned to start where ``got``'s does (the same
    vertices, to 1e-9, or a mismatch is returned) and with it every per-vertex list: the evidence
    (each item's index and cluster: clusters compared as their first vertex, in either), is_real
    and real_vertices_mm (a point per real corner, in their clusters' order round the hull)."""
    wv, gv = (r.get("hull", {}).get("vertices_mm") if r.get("hull") else None for r in (want, got))
    if not wv or not gv:
        return []
    if len(wv) != len(gv):
        return [f"hull.vertices_mm: {len(wv)} vertices != {len(gv)}"]
    m = len(wv)
    r = min(range(m), key=lambda k: math.dist(wv[k], gv[0]))
    turn = list(range(r, m)) + list(range(r))
    want["hull"]["vertices_mm"] = [wv[k] for k in turn]
    e = want.get("edges")
    if e:
        e["is_real"] = [e["is_real"][k] for k in turn]
        # one point a real corner, in the order of their clusters round the hull: turned the same way
        rv, grv = e["real_vertices_mm"], got["edges"]["real_vertices_mm"]
        if rv and grv:
            q = min(range(len(rv)), key=lambda k: math.dist(rv[k], grv[0]))
            e["real_vertices_mm"] = rv[q:] + rv[:q]
        if e["evidence"]:  # (none where the hull is the truth itself: pipeline=oracle)
            ev = [dict(e["evidence"][k], index=i) for i, k in enumerate(turn)]
            for item, start in zip(ev, _cluster_starts(ev)):
                item["cluster"] = start
            e["evidence"] = ev
            for item, start in zip(got["edges"]["evidence"], _cluster_starts(got["edges"]["evidence"])):
                item["cluster"] = start
    return []


def _step(d, k: str):
    """d[k] for a dotted key's part, "name" or "name[i]"."""
    if k.endswith("]"):
        name, i = k[:-1].split("[")
        return d[name][int(i)]
    return d[k]


def _later_changes(case: str, want: dict, got: dict) -> list[str]:
    """Check and take out of ``got`` what later issues changed; returns the mismatches."""
    bad = []
    for (c, key), value in CHANGED.items():
        if c != case:
            continue
        *path, last = key.split(".")
        w, g = want, got
        for k in path:
            w, g = _step(w, k), _step(g, k)
        if _diff(value, g[last]):  # numbers to 1e-9, as everything else (an LP solver differs by ulps)
            bad.append(f"{key}: {g[last]!r} != {value!r}")
        g[last] = w[last]
    for key in ADDED_KEYS:
        got.pop(key, None)
    for (key, name), _ in ADDED_ITEM_FIELDS.items():
        items = got
        for k in key.split("."):
            items = items.get(k) if isinstance(items, dict) else None
        for item in items or []:
            item.pop(name)
    return bad


def _drop_added_fields(want: dict, got: dict) -> None:
    """``got`` without the ADDED_FIELDS its reference (original or re-pinned) does not hold."""
    for (key, name), _ in ADDED_FIELDS.items():
        d, w = _at(got, key), _at(want, key)
        if isinstance(d, dict) and not (isinstance(w, dict) and name in w):
            d.pop(name, None)


def _at(d, dotted: str):
    """``d``'s value at a dotted key, or None."""
    for k in dotted.split("."):
        d = d.get(k) if isinstance(d, dict) else None
    return d


def _strip(r: dict) -> dict:
    r = json.loads(json.dumps(r))  # numpy → plain JSON, as result.json holds it
    r.pop("timings_ms", None)
    r.pop("run_id", None)
    if r.get("execute"):
        r["execute"].pop("wall_time_ms", None)
    return r


#: what MuJoCo measures while it simulates the grasp: its steps are reproducible only on one build and
#: one CPU (its docs), and the smallest of these, the object's turn (0.0016° in oracle_tri), differs in
#: its 5th digit between machines (1.3e-8° here), so these hold to 1e-6 in their unit (mm, °, N) as well
MEASURED_BY_PHYSICS = {".execute.rotation_deg", ".execute.slip_mm", ".execute.lift_mm", ".execute.closed_gap_mm",
                       ".execute.max_penetration_mm", ".execute.peak_contact_force_n"}
#: the MuJoCo release the references' physics was measured with.  Another release changes the solver's
#: numerics (4.2.0 against these: the closed gap by 0.036 mm, a peak force by 0.02 N, the turn by
#: 0.003°), so on another release what MuJoCo measures holds to what the success rule can read, a
#: small fraction of its limits — 0.1 mm (max_slip_mm 5), 0.1° (max_rotation_deg 10), 0.2 N (the 15 N
#: grip) — and everything softgrasp computes, ``success`` included, still to 1e-9
PINNED_MUJOCO = "4.1."
OTHER_RELEASE_TOL = {".execute.rotation_deg": 0.1, ".execute.peak_contact_force_n": 0.2}  # else 0.1 mm


def _physics_tol(path: str) -> float:
    import mujoco

    if mujoco.__version__.startswith(PINNED_MUJOCO):
        return 1e-6
    return OTHER_RELEASE_TOL.get(path, 0.1)


def _diff(a, b, path: str = "") -> list[str]:
    """Every place where ``a`` and ``b`` differ: a missing or extra key, a type, a number beyond 1e-9
    (relative; and for what MuJoCo measures, MEASURED_BY_PHYSICS, 1e-6 absolute on the references'
    MuJoCo release, PINNED_MUJOCO, else what the success rule reads: _physics_tol)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}.{k}: missing" for k in a.keys() - b.keys()]
        out += [f"{path}.{k}: extra" for k in b.keys() - a.keys()]
        for k in a.keys() & b.keys():
            out += _diff(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _diff(x, y, f"{path}[{i}]")]
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool) \
            and not isinstance(b, bool):
        if math.isnan(a) and math.isnan(b):
            return []
        key = path.split("[")[0]
        tol = max(1e-9 * max(1.0, abs(a)), _physics_tol(key) if key in MEASURED_BY_PHYSICS else 0.0)
        return [] if abs(a - b) <= tol else [f"{path}: {a!r} != {b!r}"]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_result_json_unchanged(case, tmp_path):
    want = _renamed(json.loads((PINNED / REPINNED.get(case, f"{case}.json")).read_text()))
    cfg = compose_cfg(CASES[case])
    try:
        run_pipeline(cfg, tmp_path, progress=False)
    except SoftgraspError:
        assert want["status"] == "failed"
    got = _strip(json.loads((tmp_path / "result.json").read_text()))
    if case not in REPINNED:  # a re-pinned reference already holds what later issues changed
        assert _later_changes(case, want, got) == []
    _drop_added_fields(want, got)
    assert _from_the_lowest_vertex(want, got) == []
    assert _diff(want, got) == []


def test_what_issue_14_4_changed_in_sim_paper():
    """The re-pinned sim_paper against the original reference: the same four real corners, to 1e-9;
    every vertex the original called real still real, and 3 more of the same corners' clusters; the
    contacts within 0.05 mm and the grasp angle within 0.2°, J within 0.002; still held.  Besides
    those, only what issues 12-14 added or changed on purpose differs."""
    old = _renamed(json.loads((PINNED / "sim_paper.json").read_text()))
    new = json.loads((PINNED / REPINNED["sim_paper"]).read_text())
    oe, ne = old["edges"], new["edges"]
    assert _diff(oe["real_vertices_mm"], ne["real_vertices_mm"]) == [] and oe["n_real"] == ne["n_real"] == 4
    assert all(b for a, b in zip(oe["is_real"], ne["is_real"]) if a) and sum(ne["is_real"]) == sum(oe["is_real"]) + 3
    og, ng = old["grasp"], new["grasp"]
    gap = [math.dist(a, b) for a, b in zip(og["contacts_mm"], ng["contacts_mm"])]
    assert max(gap) < 0.05 and abs(og["theta_deg"] - ng["theta_deg"]) < 0.2 and abs(og["J"] - ng["J"]) < 0.002
    assert old["execute"]["held"] and new["execute"]["held"]
    assert old.keys() | ADDED_KEYS.keys() == new.keys()


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(OLD_SPELLING))
def test_old_spelling_composes_the_same_config(case, capsys):
    old = compose_cfg(OLD_SPELLING[case])
    assert "now spelt" in capsys.readouterr().err
    assert OmegaConf.to_container(old, resolve=True) == OmegaConf.to_container(compose_cfg(CASES[case]), resolve=True)


def _reference_and_default(case: str, keeps_reference: str, tmp_path) -> tuple[dict, dict]:
    """A pinned case's reference and its run without the override that keeps it as the reference was made
    (``keeps_reference``, one of CASES[case]), i.e. with today's default in its place."""
    old = json.loads((PINNED / REPINNED.get(case, f"{case}.json")).read_text())
    assert keeps_reference in CASES[case]
    run_pipeline(compose_cfg([o for o in CASES[case] if o != keeps_reference]), tmp_path, progress=False)
    return old, json.loads((tmp_path / "result.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("case", ["sim_paper", "replay_tri"])
def test_what_the_row_window_changes_in_the_pinned_runs(case, tmp_path):
    """The two pinned runs with redness's rows summed near their crossing (scan.row_window_px=1.0, the default
    since 2026-12-24) against their references (whole rows): the same real corners, each within 0.1 mm; the
    contacts within 0.1 mm, the grasp angle within 0.15°, J within 0.002; the cones less biased (mean bearing
    error measured +0.018° -> +0.004° and +0.021° -> +0.014°) and the hull at least as close to the exact-cone
    hull (0.9887 -> 0.9895, 0.9968 -> 0.9978)."""
    old, new = _reference_and_default(case, "scan.row_window_px=null", tmp_path)
    assert new["status"] == "ok" and new["edges"]["n_real"] == old["edges"]["n_real"] > 0
    gaps = [min(math.dist(a, b) for b in new["edges"]["real_vertices_mm"]) for a in old["edges"]["real_vertices_mm"]]
    assert max(gaps) < 0.1
    og, ng = old["grasp"], new["grasp"]
    assert max(math.dist(a, b) for a, b in zip(og["contacts_mm"], ng["contacts_mm"])) < 0.1
    assert abs(og["theta_deg"] - ng["theta_deg"]) < 0.15 and abs(og["J"] - ng["J"]) < 0.002
    om, nm = old["metrics"], new["metrics"]
    assert 0 < nm["bearing_error_mean_deg"] < om["bearing_error_mean_deg"] - 0.005
    assert nm["iou_vs_exact"] > om["iou_vs_exact"]


@pytest.mark.slow
@pytest.mark.parametrize("case", ["sim_paper", "replay_tri"])
def test_what_anchoring_changes_in_the_pinned_runs(case, tmp_path):
    """The two pinned runs with each real corner's lines turned onto their common point (edges.anchor_corners,
    the default since 2026-12-24) against their references (the lines as measured): the same real corners,
    each within 0.2 mm (measured 0.153 and 0.109 mm); the contacts within 0.15 mm (0.085, 0.107), the grasp
    angle within 0.25° (0.169°, 0.193°), J within 0.003 (0.0019, 0.0020); every corner anchored, none
    refused, at a spread well under the refusal's 0.3°; the hull within 0.002 of the reference's IoU against
    the exact-cone hull (sim_paper 0.9887 -> 0.9904, replay_tri 0.9968 -> 0.9957: its measured lines pass
    outside its corners by less than their noise, and the turned ones cut a little more of the cones)."""
    old, new = _reference_and_default(case, "edges.anchor_corners=false", tmp_path)
    assert new["status"] == "ok" and new["edges"]["n_real"] == old["edges"]["n_real"] > 0
    a = new["edges"]["anchoring"]
    assert len(a["corners"]) == new["edges"]["n_real"] and all(c["refused"] == "" for c in a["corners"])
    assert a["lines_turned"] >= 3 * len(a["corners"]) and 0 < a["spread_deg"] < 0.3
    gaps = [min(math.dist(p, q) for q in new["edges"]["real_vertices_mm"]) for p in old["edges"]["real_vertices_mm"]]
    assert max(gaps) < 0.2
    og, ng = old["grasp"], new["grasp"]
    assert max(math.dist(p, q) for p, q in zip(og["contacts_mm"], ng["contacts_mm"])) < 0.15
    assert abs(og["theta_deg"] - ng["theta_deg"]) < 0.25 and abs(og["J"] - ng["J"]) < 0.003
    om, nm = old["metrics"], new["metrics"]
    assert abs(nm["iou_vs_exact"] - om["iou_vs_exact"]) < 0.002
    if case == "sim_paper":
        assert nm["iou_vs_exact"] > om["iou_vs_exact"]


@pytest.mark.slow
@pytest.mark.parametrize("case", ["sim_paper", "replay_tri"])
def test_what_reading_the_colours_nearer_changes_in_the_pinned_runs(case, tmp_path):
    """The two pinned runs on today's defaults, with redness's rows reading the colours beside the edge at
    scan.median_level_px=[1.0, 2.0] (the default since the second session of 2026-12-24) and at
    scan.level_px (null, as before): on the ray caster's plain wall, where no stripe lies beside an edge,
    the same real corners within 0.25 mm, the grasp angle within 0.3°, the IoU against the exact-cone hull
    within 0.0015 (measured sim_paper 0.9943 -> 0.9933, replay_tri 0.9976 -> 0.9975) and the bearing
    errors' scatter no larger (0.0216° -> 0.0211°, 0.0142° -> 0.0116°).  What it is for, a striped wall's
    edges: tests/hardware/test_mujoco_capture.py."""
    cfg = [o for o in CASES[case] if o not in ("scan.row_window_px=null", "edges.anchor_corners=false",
                                               "scan.median_level_px=null")]
    runs = {}
    for name, extra in (("near", []), ("level", ["scan.median_level_px=null"])):
        run_pipeline(compose_cfg(cfg + extra), tmp_path / name, progress=False)
        runs[name] = json.loads((tmp_path / name / "result.json").read_text())
    near, level = runs["near"], runs["level"]
    assert near["status"] == level["status"] == "ok"
    assert near["edges"]["n_real"] == level["edges"]["n_real"] > 0
    gaps = [min(math.dist(p, q) for q in near["edges"]["real_vertices_mm"]) for p in level["edges"]["real_vertices_mm"]]
    assert max(gaps) < 0.25
    assert abs(near["grasp"]["theta_deg"] - level["grasp"]["theta_deg"]) < 0.3
    nm, lm = near["metrics"], level["metrics"]
    assert abs(nm["iou_vs_exact"] - lm["iou_vs_exact"]) < 0.0015
    assert nm["bearing_error_std_deg"] <= lm["bearing_error_std_deg"] + 1e-4
