"""Issue 15.6's experiment: does the lean term's choice of grasp on a frustum hold better in MuJoCo?

The object is ``object=frustum_lean`` (conf/object/frustum_lean.yaml): a 50.9 × 50 mm rectangle
scaled to 0.357 at 120 mm about a point of one long side, so that side is vertical, the side
across from it leans 15.0° and the two short sides 7.8°.  Every slice is the same rectangle
scaled, so J on the slice is the same at both heights (the height term picks 40 mm, nearer the
centre of volume).  Without the lean term the grasp across the 50 mm (one face vertical, one at
15°) is the shorter one; the lean term (γ = 15° at the leaning face against 7.8° on both short
faces) moves it to the one across the 50.9 mm.  The default k2 = 0.01 makes that 15° vs 7.8° only
~0.06 of J, about what the 36-view hulls' bulges move d/scale and the leans by (the choice moved on
3 of 10 seeds), so the experiment runs at k2 = 0.02 (``--k2``), where it moves on every seed.

For each seed and ``grasp.lean`` true / false the full pipeline runs once
(``capture=sim``, views at ``--heights``, ``n`` each, noise=paper, ``execute=mujoco`` at the
first μ); the planned grasp (contacts, the normals the criterion scored, the slice, the whole
object's convex pieces) is then simulated at every μ with the same call the execute stage makes
(:func:`softgrasp.hardware.mujoco.hand.simulate_grasp`), and the first μ's simulation is checked
to reproduce the stage's.

    python scripts/lean_experiment.py [--seeds 10] [--mu 0.15 0.16 0.17 0.2 0.27 0.35] [--n 36] [--k2 0.02] [--jobs 2]

Prints a markdown table: μ, lean on/off, held out of the seeds (by the pair of faces grasped), the
median slip and turn of the held ones, and how many would hold had the turn limit been 5°.

Measured (10 seeds, about 5 min on 2 cores): both grasps slide out at μ <= 0.16 and hold at
μ >= 0.17 on every seed (statics: tan 7.8° + weight/(2·grip) = 0.161 for the lean term's grasp;
the other holds as low because the object pitches onto its vertical face, which carries the
weight by friction: it turns 7.6° at μ 0.17, 6.4° at 0.2, 3.7° at 0.27, 0.5° at 0.35, against
0.02° for the lean term's grasp).  So the lean term buys a grasp that does not turn, not a lower μ:
with a 5° turn limit the grasp without it fails at μ 0.17 and 0.2 and holds from 0.27.

``--object frustum_oblique`` (conf/object/frustum_oblique.yaml: the x faces lean -8.8° and 19.9°, the
y faces 6.2° each) with ``--k2 0.01 --heights 80 100 --mu 0.15 0.2 0.27 0.35``: without the lean term
every seed grasps across x at 80 mm, with it across y; with the lean term 0 / 10 / 10 / 10 of 10 hold
at those μ (turned 0.01°), without it 0 / 0 / 0 / 10 (turned ≥ 10° below μ 0.35: the pitch that
balances -8.8° against 19.9° is 14.4°).  At ``--heights 40 80`` (grasped at 40 mm) both hold from 0.15.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np


def pair_leans(obj_cfg) -> dict[str, tuple[float, float]]:
    """The leans (deg from the vertical, positive for a face that narrows upward) of an axis-aligned
    rectangular frustum's two face pairs: ``x`` the two faces x = const, ``y`` the two y = const.
    Every section is the base scaled towards the local origin, so a face whose outward normal puts it
    t mm from the origin (negative: the origin lies beyond it) leans by atan(t·(1 - top_scale)/height)."""
    V = np.asarray(obj_cfg.vertices_mm, float)
    k = (1.0 - float(obj_cfg.top_scale)) / float(obj_cfg.height_mm)
    (x0, y0), (x1, y1) = V.min(axis=0), V.max(axis=0)
    lean = (lambda t: float(np.degrees(np.arctan(t * k))) + 0.0)  # (+ 0.0: no "-0.0°" in a label)
    return {"x": (lean(-x0), lean(x1)), "y": (lean(-y0), lean(y1))}


def _label(p: str, leans: dict) -> str:
    a, b = leans[p]
    return f"{p} ({a:.1f}°/{b:.1f}°)"


def _one(args: tuple) -> dict:
    seed, lean, mus, n, heights, k2, obj_name = args
    from softgrasp.compose import compose_config
    from softgrasp.hardware.mujoco.hand import MujocoHandConfig, simulate_grasp
    from softgrasp.hardware.mujoco.world import convex_vertices
    from softgrasp.objects import build_object
    from softgrasp.pipeline import run_pipeline

    cfg = compose_config([f"object={obj_name}", f"capture.heights_mm=[{','.join(f'{z:g}' for z in heights)}]",
                          f"n={n}", f"k2={k2}", "noise=paper", f"seed={seed}", f"grasp.lean={str(lean).lower()}",
                          "execute=mujoco", f"execute.friction={mus[0]}", "execute.record_trace=false",
                          "recording.enabled=false", "recording.plots=false"])
    with tempfile.TemporaryDirectory() as tmp:
        run_pipeline(cfg, Path(tmp), progress=False)
        r = json.loads((Path(tmp) / "result.json").read_text())
    g, ex = r["grasp"], r["execute"]
    obj = build_object(cfg.object)
    z = float(g["z_mm"])
    section = obj.slice(z).polygon
    pieces = [convex_vertices(p.A, p.b) for p in obj.solid.solids]
    yaw = float(cfg.object.pose.yaw_deg)
    # which pair of faces: the closing line's angle from the object's local x axis (the short faces' normal)
    rel = (float(g["theta_deg"]) - yaw) % 180.0
    pair = _label("x" if min(rel, 180 - rel) < 45 else "y", pair_leans(cfg.object))
    out = {"seed": seed, "lean": lean, "z_mm": z, "theta_deg": g["theta_deg"], "pair": pair, "d_mm": g["d_mm"],
           "J": g["J"], "per_slice_J": [s["J"] for s in g["per_slice"]], "by_mu": {}}
    from dataclasses import fields
    hand = {f.name: cfg.execute[f.name] for f in fields(MujocoHandConfig)}
    for mu in mus:
        res = simulate_grasp(section, float(obj.height_mm), np.asarray(g["contacts_mm"], float), z,
                             MujocoHandConfig(**{**hand, "friction": float(mu)}),
                             contact_normals_out=-np.asarray(g["normals_in"], float), solids_mm=pieces)
        out["by_mu"][mu] = {"held": bool(res.success), "slip_mm": res.slip_mm, "rotation_deg": res.rotation_deg,
                            "lift_mm": res.lift_mm, "reason": res.reason}
        if mu == mus[0]:  # the stage's own run: the same numbers
            assert bool(ex["success"]) == bool(res.success) and abs(ex["lift_mm"] - res.lift_mm) < 1e-6, (ex, res)
    return out


def _failure(x: dict) -> str:
    if x["lift_mm"] < 45.0:
        return "slid out"
    return "turned ≥ 10°" if x["rotation_deg"] >= 10.0 else "slipped ≥ 5 mm"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--object", default="frustum_lean", help="a rectangular frustum's object config "
                    "(frustum_lean: leans 0°/15° and 7.8°/7.8°; frustum_oblique: -8.8°/19.9° and 6.2°/6.2°)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--mu", type=float, nargs="+", default=[0.15, 0.16, 0.17, 0.2, 0.27, 0.35])
    ap.add_argument("--n", type=int, default=36)
    ap.add_argument("--heights", type=float, nargs="+", default=[40.0, 80.0])
    ap.add_argument("--k2", type=float, default=0.02,
                    help="J's weight of α (deg); the default 0.01 gives the lean's 15° vs 7.8° only ~0.06 of J, "
                         "about what the 36-view hulls' bulges move d/scale and the leans by")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None, help="also write every run's numbers here")
    a = ap.parse_args()
    tasks = [(s, lean, a.mu, a.n, a.heights, a.k2, a.object) for lean in (True, False) for s in range(a.seeds)]
    with ProcessPoolExecutor(a.jobs) as pool:
        runs = list(pool.map(_one, tasks))
    if a.json:
        a.json.write_text(json.dumps(runs, indent=1, default=float))
    from softgrasp.compose import compose_config

    leans = pair_leans(compose_config([f"object={a.object}"]).object)
    print(f"object={a.object}, capture.heights_mm={a.heights}, n={a.n} each, k2={a.k2:g}, noise=paper, "
          f"seeds 0-{a.seeds - 1}\n")
    for lean in (True, False):
        rs = [r for r in runs if r["lean"] == lean]
        zs = Counter(r["z_mm"] for r in rs)
        pairs = Counter(r["pair"] for r in rs)
        d = [r["d_mm"] for r in rs]
        print(f"grasp.lean={str(lean).lower()}: height {dict(zs)}, pair {dict(pairs)}, "
              f"θ {min(r['theta_deg'] for r in rs):.1f}-{max(r['theta_deg'] for r in rs):.1f}°, "
              f"d {min(d):.1f}-{max(d):.1f} mm, J per slice e.g. {[round(j, 4) for j in rs[0]['per_slice_J']]}")
    print(f"\n| μ | grasp.lean | held / seeds | held by pair: {_label('x', leans)}, {_label('y', leans)} | median slip mm (held) "
          "| median turn ° (held) | held had the turn limit been 5° | why the others failed |")
    print("|---|---|---|---|---|---|---|---|")
    for mu in a.mu:
        for lean in (True, False):
            rs = [r["by_mu"][mu] for r in runs if r["lean"] == lean]
            held = [x for x in rs if x["held"]]
            by_pair = []
            for p in ("x", "y"):
                sel = [r["by_mu"][mu]["held"] for r in runs if r["lean"] == lean and r["pair"].startswith(p)]
                by_pair.append(f"{p} {sum(sel)}/{len(sel)}" if sel else f"{p} –")
            strict = sum(x["held"] and x["rotation_deg"] < 5.0 for x in rs)  # the same runs judged at 5°
            why = Counter(_failure(x) for x in rs if not x["held"])
            med = (lambda k: f"{np.median([x[k] for x in held]):.2f}" if held else "–")
            print(f"| {mu:g} | {str(lean).lower()} | {len(held)}/{len(rs)} | {', '.join(by_pair)} | {med('slip_mm')} | {med('rotation_deg')} | {strict}/{len(rs)} | "
                  f"{'; '.join(f'{k} ×{v}' for k, v in why.items()) or '–'} |")


if __name__ == "__main__":
    main()
