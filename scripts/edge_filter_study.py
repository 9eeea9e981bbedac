"""The corner filter on a wide, seeded shape family (issue 14.4): precision and recall as a markdown table.

The family: regular k-gons for k = 3..16, obtuse triangles and random convex polygons, each at a
seeded random pose, seen by n views (12, 24, 36, 72) with noise none and paper.  Every case is a
whole pipeline run (``execute=dryrun``, no recording); the hull handed to the edge filter is kept
(``--cache``), so the filter can be measured again on the very same hulls without re-rendering
(``--from-cache``).  Precision and recall are ``softgrasp.stages.evaluate.edge_metrics`` against
the true corners (within ``metrics.corner_tol_mm``, 1 mm); the second recall counts only the true
corners that turn by at least two view spacings (2·360°/n), the least that sends a corner three
views' lines (the filter's resolution: docs/accuracy.md, "The corner filter").

    python scripts/edge_filter_study.py --cache /tmp/edge_study.npz            # runs the pipeline
    python scripts/edge_filter_study.py --cache /tmp/edge_study.npz --from-cache
    python scripts/edge_filter_study.py --exact                                  # the exact-cone limit
    python scripts/edge_filter_study.py --cache /tmp/edge_study.npz --from-cache --iou   # + IoU table
(run from the repository with PYTHONPATH=. if softgrasp is not installed from it; --pipeline reports the
real vertices the runs themselves wrote, i.e. the filter the runs had.)
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from softgrasp.compose import compose_config
from softgrasp.objects import COLLINEAR_TURN_DEG, build_object, turn_deg
from softgrasp.pipeline import run_pipeline
from softgrasp.stages import edge_filter
from softgrasp.stages.evaluate import edge_metrics

SEED = 14


def _regular(k: int, r: float = 30.0) -> np.ndarray:
    a = np.deg2rad(np.arange(k) * 360.0 / k)
    return r * np.stack([np.cos(a), np.sin(a)], 1)


def _triangle(largest_deg: float, second_deg: float, longest_mm: float = 60.0) -> np.ndarray:
    """A triangle with interior angles (largest, second, rest), its longest side on the x axis."""
    a, b = np.deg2rad(180.0 - largest_deg - second_deg), np.deg2rad(second_deg)  # angles at the long side's ends
    # apex from the two base angles: x = L tan b / (tan a + tan b)
    x = longest_mm * np.tan(b) / (np.tan(a) + np.tan(b))
    apex = np.array([x, x * np.tan(a)])
    p = np.array([[0.0, 0.0], [longest_mm, 0.0], apex])
    return p - p.mean(axis=0)


def family(rng: np.random.Generator) -> list[tuple[str, np.ndarray]]:
    """(name, local CCW vertices mm) of every shape of the study."""
    shapes = [(f"{k}-gon", _regular(k)) for k in range(3, 17)]
    for big, second in ((100.0, 50.0), (120.0, 35.0), (150.0, 18.0)):
        shapes.append((f"tri {big:.0f}/{second:.0f}", _triangle(big, second)))
    for i in range(4):
        while True:
            k = int(rng.integers(4, 9))
            a = np.sort(rng.uniform(0, 2 * np.pi, k))
            r = rng.uniform(18.0, 35.0, k)
            p = np.stack([r * np.cos(a), r * np.sin(a)], 1)
            from shapely.geometry import MultiPoint

            hull = np.asarray(MultiPoint(p).convex_hull.exterior.coords)[:-1]
            # every hull vertex a vertex that turns (the rule the family was drawn with: the same shapes
            # as before polygon_corners's 10° minimum, which 3 of their vertices, 3-10°, fall below)
            if len(hull) >= 4 and (np.abs(turn_deg(hull)) >= COLLINEAR_TURN_DEG).all():
                break
        shapes.append((f"random {i}", hull[::-1] if _area2(hull) < 0 else hull))
    return shapes


def _area2(p: np.ndarray) -> float:
    return float(np.dot(p[:, 0], np.roll(p[:, 1], -1)) - np.dot(np.roll(p[:, 0], -1), p[:, 1]))


def overrides(verts: np.ndarray, pose: tuple[float, float, float], n: int, noise: str) -> list[str]:
    v = json.dumps(np.round(verts, 4).tolist()).replace(" ", "")
    return ["object=polygon", f"object.vertices_mm={v}", f"object.pose.x_mm={pose[0]:.3f}",
            f"object.pose.y_mm={pose[1]:.3f}", f"object.pose.yaw_deg={pose[2]:.3f}", f"n={n}", f"noise={noise}",
            f"seed={n}", "execute=dryrun", "recording.enabled=false", "recording.plots=false"]


def cases(ns, noises):
    rng = np.random.default_rng(SEED)
    shapes = family(rng)
    poses = [(float(rng.uniform(-15, 15)), float(rng.uniform(-15, 15)), float(rng.uniform(0, 360))) for _ in shapes]
    return [(z, n, name, verts, pose) for z in noises for n in ns for (name, verts), pose in zip(shapes, poses)]


def run_hulls(jobs, cache: Path | None) -> dict:
    """Run the pipeline on every case; keep the hull each edge filter got (vertices, lines)."""
    seen = {}
    call = edge_filter.PivotEdges.__call__

    def keep(self, x, ctx):  # measure only: the stage runs unchanged
        from softgrasp.stages.base import upstream
        from softgrasp.stages.hull import Hull

        h = upstream(x, Hull)
        seen["hull"] = (np.asarray(h.vertices, float), np.asarray(h.lines, float))
        return call(self, x, ctx)

    edge_filter.PivotEdges.__call__ = keep
    out = {}
    t0 = time.time()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for i, (z, n, name, verts, pose) in enumerate(jobs):
                seen.clear()
                cfg = compose_config(overrides(verts, pose, n, z))
                try:
                    res = run_pipeline(cfg, Path(tmp) / str(i), progress=False)
                except Exception as e:  # noqa: BLE001 - a failed run is a row of the study
                    print(f"{z} n={n} {name}: failed: {e}", file=sys.stderr)
                    continue
                v, L = seen["hull"]
                out[(z, n, name)] = {"vertices": v, "lines": L, "pipeline_real": np.asarray(
                    res["edges"]["real_vertices_mm"], float).reshape(-1, 2)}
                print(f"[{i + 1}/{len(jobs)} {time.time() - t0:.0f} s] {z} n={n} {name}: "
                      f"{res['edges']['n_real']} real", file=sys.stderr, flush=True)
                if cache is not None:  # after every case: an interrupted study keeps what it measured
                    _save(cache, out)
    finally:
        edge_filter.PivotEdges.__call__ = call
    return out


def exact_hulls(jobs) -> dict:
    """The exact-cone hull of every case at the poses the pipeline takes: the method's limit (no image,
    no noise: the rows say "exact")."""
    from softgrasp.hardware.sim.rig import circle_poses
    from softgrasp.stages.evaluate import exact_cone_hull

    out = {}
    for z, n, name, verts, pose in jobs:
        cfg = compose_config(overrides(verts, pose, n, "none"))
        z_mm = float(cfg.capture.grasp_plane_z_mm)
        xy = np.array([p.as_tuple()[:2] for p in circle_poses(cfg.capture.path, n, z_mm)])
        h = exact_cone_hull(build_object(cfg.object), xy)
        out[(z, n, name)] = {"vertices": h.vertices, "lines": h.lines, "pipeline_real": np.zeros((0, 2))}
    return out


def _save(path: Path, hulls: dict) -> None:
    arrays = {}
    for k, (key, h) in enumerate(hulls.items()):
        arrays[f"{k}_key"] = np.array(json.dumps(list(key)))
        for f, a in h.items():
            arrays[f"{k}_{f}"] = a
    np.savez_compressed(path, **arrays)


def _load(path: Path) -> dict:
    data = np.load(path)
    out = {}
    for name in data.files:
        if name.endswith("_key"):
            k = name[:-4]
            z, n, shape = json.loads(str(data[name]))
            out[(z, int(n), shape)] = {f: data[f"{k}_{f}"] for f in ("vertices", "lines", "pipeline_real")}
    return out


def _kind(reason: str) -> str:
    """What a fake vertex's reason says, without its numbers."""
    for key, kind in (("cannot resolve", "fewer than 3 lines (unresolved at this view spacing)"),
                      ("cannot tell", "a span too narrow to tell a corner at this line scatter"),
                      ("fingertip", "lines fit an arc rounder than the fingertip (smooth, or scatter)"),
                      ("hull turns less", "the hull turns too little"), ("min_span_deg", "span floor")):
        if key in reason:
            return kind
    return reason or "(no reason)"


def _truth(verts: np.ndarray, pose: tuple[float, float, float]):
    """The case's object as ``object=polygon`` with its overrides builds it (no config composition)."""
    from omegaconf import OmegaConf

    return build_object(OmegaConf.create({
        "name": "polygon", "kind": "polygon", "vertices_mm": np.round(verts, 4).tolist(), "radius_mm": None,
        "axes_mm": None, "height_mm": 138.0, "pose": {"x_mm": round(pose[0], 3), "y_mm": round(pose[1], 3),
                                                       "yaw_deg": round(pose[2], 3)}}))


class _Corners:
    """A stand-in truth for edge_metrics: only the corners given."""

    def __init__(self, pts: np.ndarray):
        self._p = pts

    def corner_points(self) -> np.ndarray:
        return self._p


def measure(jobs, hulls: dict, refilter: bool) -> tuple[dict, collections.Counter]:
    """Per (noise, n): summed TP/pred/true (all corners and holdable ones) and the shapes got wrong."""
    edges = edge_filter.PivotEdges()
    rows, reasons = {}, collections.Counter()
    for z, n, name, verts, pose in jobs:
        h = hulls.get((z, n, name))
        r = rows.setdefault((z, n), {"tp": 0.0, "pred": 0, "true": 0, "tp_h": 0.0, "true_h": 0, "bad": []})
        if h is None:
            r["bad"].append(f"{name} (run failed)")
            continue
        truth = _truth(verts, pose)
        if refilter:
            ef = edge_filter.filter_edges(h["vertices"], h["lines"], edges)
            real = ef.real_points
            reasons.update(_kind(e.reason) for e in ef.evidence if not e.real)
        else:
            real = h["pipeline_real"]
        m = edge_metrics(real, truth, 1.0)
        tp = (m["edge_precision"] or 0.0) * m["real_vertices_found"]  # None: none found
        turn = edge_filter.turning_angles(truth.polygon)
        holdable = truth.polygon[truth.corners & (turn >= 2 * 360.0 / n)]  # resolvable: 3 lines or more
        mh = edge_metrics(real, _Corners(holdable), 1.0)
        r["tp"] += tp
        r["pred"] += m["real_vertices_found"]
        r["true"] += m["true_corners"]
        r["tp_h"] += (mh["edge_recall"] or 0.0) * len(holdable)  # None: no such corner
        r["true_h"] += len(holdable)
        if m["real_vertices_found"] != len(holdable) or tp < m["real_vertices_found"]:
            r["bad"].append(f"{name} ({m['real_vertices_found']}/{len(holdable)})")
    return rows, reasons


def table(rows: dict) -> str:
    out = ["| noise | n | precision | recall (all corners) | recall (corners turning ≥ 2·360°/n) "
           "| shapes off (found / such corners) |",
           "|---|---|---|---|---|---|"]
    for (z, n), r in rows.items():
        p = r["tp"] / r["pred"] if r["pred"] else 1.0
        rec = r["tp"] / r["true"] if r["true"] else 1.0
        rh = r["tp_h"] / r["true_h"] if r["true_h"] else 1.0
        bad = ", ".join(r["bad"]) or "—"
        out.append(f"| {z} | {n} | {p:.3f} | {rec:.3f} | {rh:.3f} | {bad} |")
    return "\n".join(out)


def iou_table(jobs, hulls: dict) -> str:
    """Per (noise, n): the hulls' IoU with the exact-cone hull at the same poses (what the method allows)
    and with the truth, median and worst over the family, and the worst shape."""
    from shapely.geometry import Polygon

    exact = exact_hulls([(z, n, name, verts, pose) for z, n, name, verts, pose in jobs])
    rows: dict = {}
    for z, n, name, verts, pose in jobs:
        h = hulls.get((z, n, name))
        if h is None:
            continue
        hull = Polygon(h["vertices"])
        ex = Polygon(exact[(z, n, name)]["vertices"])
        true = _truth(verts, pose).shape
        r = rows.setdefault((z, n), [])
        r.append((hull.intersection(ex).area / hull.union(ex).area, hull.intersection(true).area /
                  hull.union(true).area, name))
    out = ["| noise | n | IoU vs exact cones: median | worst (shape) | IoU vs truth: median | worst |",
           "|---|---|---|---|---|---|"]
    for (z, n), r in rows.items():
        a = np.array([x[0] for x in r])
        b = np.array([x[1] for x in r])
        out.append(f"| {z} | {n} | {np.median(a):.3f} | {a.min():.3f} ({r[int(a.argmin())][2]}) | "
                   f"{np.median(b):.3f} | {b.min():.3f} ({r[int(b.argmin())][2]}) |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[12, 24, 36, 72])
    ap.add_argument("--noise", nargs="+", default=["none", "paper"])
    ap.add_argument("--cache", type=Path, help="npz file keeping the hulls the edge filter got")
    ap.add_argument("--from-cache", action="store_true", help="measure today's filter on the cached hulls")
    ap.add_argument("--exact", action="store_true", help="exact-cone hulls at the same poses, no pipeline run")
    ap.add_argument("--iou", action="store_true",
                    help="also the hulls' IoU with the exact-cone hull and with the truth (the accuracy table)")
    ap.add_argument("--pipeline", action="store_true",
                    help="report the pipeline's own real vertices (as the run wrote them), not a re-filtering")
    args = ap.parse_args()
    jobs = cases(args.n, ["exact"] if args.exact else args.noise)
    if args.exact:
        hulls = exact_hulls(jobs)
    else:
        hulls = _load(args.cache) if args.from_cache else run_hulls(jobs, args.cache)
    rows, reasons = measure(jobs, hulls, refilter=not args.pipeline)
    print(table(rows))
    if args.iou and not args.exact:
        print()
        print(iou_table(jobs, hulls))
    if reasons:
        print()
        print("Fake vertices by reason: " + "; ".join(f"{k}: {v}" for k, v in reasons.most_common()) + ".")


if __name__ == "__main__":
    main()
