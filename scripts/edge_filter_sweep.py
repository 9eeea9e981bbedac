"""Edge-filter precision and recall over n and noise (issue 3), as a markdown table.

Six objects (the paper's four, a pentagon, an ellipse) at a fixed random pose each; a hull
vertex reported real counts as correct when it lies within metrics.corner_tol_mm (1 mm) of a
true corner.

    python scripts/edge_filter_sweep.py [--n 8 12 24 36 72] [--noise none paper heavy]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from tqdm import tqdm

from softgrasp.__main__ import config_dir
from softgrasp.config import register_configs
from softgrasp.pipeline import run_pipeline

OBJECTS = ["rect_prism", "tri_prism", "circle_column", "half_cylinder", "pentagon", "ellipse"]


def pose(name: str) -> list[str]:
    rng = np.random.default_rng(sum(map(ord, name)))
    x, y = rng.uniform(-25, 25, 2)
    return [f"object.pose.x_mm={x:.3f}", f"object.pose.y_mm={y:.3f}", f"object.pose.yaw_deg={rng.uniform(0, 360):.3f}"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=[8, 12, 24, 36, 72])
    ap.add_argument("--noise", nargs="+", default=["none", "paper", "heavy"])
    args = ap.parse_args()
    register_configs()
    rows = {}
    jobs = [(n, z, o) for z in args.noise for n in args.n for o in OBJECTS]
    with tempfile.TemporaryDirectory() as tmp, initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        for n, z, o in tqdm(jobs, desc="sweep"):
            cfg = compose(config_name="config", overrides=[f"object={o}", f"n={n}", f"noise={z}", "execute=dryrun",
                                                           "recording.enabled=false", *pose(o)])
            m = run_pipeline(cfg, Path(tmp) / f"{o}_{n}_{z}", progress=False)["metrics"]
            tp = (m["edge_precision"] or 0.0) * m["real_vertices_found"]  # None: none found
            r = rows.setdefault((z, n), [0.0, 0, 0, [], []])
            r[0] += tp
            r[1] += m["real_vertices_found"]
            r[2] += m["true_corners"]
            r[3].append(m["iou_vs_exact"])
            r[4].append(o if m["real_vertices_found"] != m["true_corners"] or tp < m["real_vertices_found"] else None)
    GlobalHydra.instance().clear()
    print("| noise | n | precision | recall | IoU vs exact (min) | objects with a wrong count |")
    print("|---|---|---|---|---|---|")
    for (z, n), (tp, pred, true, ious, bad) in rows.items():
        p = tp / pred if pred else 1.0
        r_ = tp / true if true else 1.0
        wrong = ", ".join(b for b in bad if b) or "—"
        print(f"| {z} | {n} | {p:.2f} | {r_:.2f} | {min(ious):.3f} | {wrong} |")


if __name__ == "__main__":
    main()
