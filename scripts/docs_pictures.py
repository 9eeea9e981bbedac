"""Remake the docs' run pictures: docs/hull_and_grasp.png (the README's) and docs/J_theta.png.

They are one run's own plots (softgrasp/viz/plots.py: plane.png and J_theta.png): the triangular
prism off-centre (x 13 mm, y -8 mm, yaw 17°, as `reproduce` places it), n = 36 views,
noise=paper, the grasp executed in MuJoCo, so their titles carry that run's identity and outcome.

    python scripts/docs_pictures.py [--docs docs] [--run-dir DIR] [overrides ...]

Extra arguments are run overrides (k2=0.001 ...). The run folder (a temporary one unless
--run-dir) keeps result.json, run.rrd and plots/.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

RUN = ["object=tri_prism", "n=36", "noise=paper", "object.pose.x_mm=13", "object.pose.y_mm=-8",
       "object.pose.yaw_deg=17"]
PICTURES = {"plane.png": "hull_and_grasp.png", "J_theta.png": "J_theta.png"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/docs_pictures.py", description=__doc__.splitlines()[0])
    ap.add_argument("--docs", default=str(Path(__file__).resolve().parents[1] / "docs"), help="the docs folder")
    ap.add_argument("--run-dir", default=None, help="keep the run here (default: a temporary folder)")
    ap.add_argument("overrides", nargs="*", help="run overrides after the defaults: " + " ".join(RUN))
    args = ap.parse_args(argv)

    from softgrasp.compose import compose_config
    from softgrasp.pipeline import run_pipeline

    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(args.run_dir or Path(tmp) / "run")
        res = run_pipeline(compose_config([*RUN, *args.overrides]), run_dir, progress=False)
        if res.get("status") != "ok":
            print(f"docs_pictures: the run ended {res.get('status')}: {res.get('error')}", file=sys.stderr)
            return 1
        docs = Path(args.docs)
        for src, dst in PICTURES.items():
            shutil.copyfile(run_dir / "plots" / src, docs / dst)
            print(f"docs_pictures: wrote {docs / dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
