"""The README's accuracy table of issue 12: renderer × segmentation × object colour × wall.

For each renderer (softgrasp's ray caster ``capture=sim``, MuJoCo's ``capture=mujoco``), each
object look and each wall, one dataset is recorded (n views, noise=paper, with its background
pass), then replayed with each segmentation; a JPEG-80 copy of the MuJoCo datasets (what an
MJPG webcam gives, with 4:2:2 and with 4:2:0 chroma) is replayed too.  Prints a markdown table of IoU against the exact-cone
hull, real corners found / true corners, J-regret and the run's status.

    MUJOCO_GL=egl python scripts/segmentation_matrix.py --out /tmp/segmatrix [--n 36] [--seed 0]

Recording is the slow part (MuJoCo: ~2-3 s a view with its background on 2 cores); the
datasets are kept in ``--out`` and reused when the script is run again.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2

LOOKS = {  # name -> object overrides
    "red": ["object.color_bgr=[40,40,200]"],
    "blue": ["object.color_bgr=[200,80,40]"],
    "white": ["object.color_bgr=[235,235,235]"],
    "wood": ["object.color_bgr=[90,137,181]", "object.texture=wood"],
    "textured": ["object.color_bgr=[60,60,200]", "object.texture=print"],
}
SEGMENTS = ["background", "redness", "color"]
WALLS = ["plain", "stripes"]
OBJECT = ["object=rect_prism", "object.pose.x_mm=10", "object.pose.y_mm=-6", "object.pose.yaw_deg=17"]


def sh(args: list[str], log: Path) -> int:
    with open(log, "w") as f:
        return subprocess.run([sys.executable, "-m", "softgrasp", *args], stdout=f, stderr=subprocess.STDOUT).returncode


#: JPEG chroma subsampling: 4:2:2 is what USB webcams stream as MJPG, 4:2:0 OpenCV's default
SAMPLING = {"422": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_422, "420": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420}


def jpeg_copy(src: Path, dst: Path, quality: int = 80, sampling: str = "422") -> None:
    """The dataset with every image and background re-encoded as JPEG ``quality`` (read back as PNG)."""
    if dst.exists():
        return
    shutil.copytree(src, dst)
    for png in sorted(dst.rglob("*.png")):
        img = cv2.imread(str(png), cv2.IMREAD_COLOR)
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality,
                                             cv2.IMWRITE_JPEG_SAMPLING_FACTOR, SAMPLING[sampling]])
        cv2.imwrite(str(png), cv2.imdecode(buf, cv2.IMREAD_COLOR))  # lossy once, stored losslessly


def row(res: Path) -> dict:
    d = json.loads(res.read_text())
    m = d.get("metrics") or {}
    return {"status": d.get("status"), "iou_vs_exact": m.get("iou_vs_exact"),
            "found": m.get("real_vertices_found"), "corners": m.get("true_corners"), "J_regret": m.get("J_regret"),
            "error": (d.get("error") or {}).get("message")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--n", type=int, default=36)
    ap.add_argument("--renderers", default="sim,mujoco")
    ap.add_argument("--looks", default=",".join(LOOKS))
    ap.add_argument("--walls", default=",".join(WALLS))
    ap.add_argument("--seed", type=int, default=0, help="the recording's noise draw (the README's table: 0)")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for renderer in a.renderers.split(","):
        for look in a.looks.split(","):
            if renderer == "sim" and look in ("wood", "textured"):
                continue  # the ray caster paints one flat colour
            for wall in a.walls.split(","):
                name = f"{renderer}_{look}_{wall}"
                ds = a.out / "datasets" / name
                if not (ds / "dataset.yaml").exists():
                    rc = sh(["record", f"capture={renderer}", *OBJECT, *LOOKS[look], f"capture.world.wall={wall}",
                             "capture.backgrounds=true", "noise=paper", f"n={a.n}", f"seed={a.seed}", f"out={ds}", "overwrite=true"],
                            a.out / f"record_{name}.log")
                    if rc:
                        print(f"record {name} failed: see {a.out / f'record_{name}.log'}", file=sys.stderr)
                        continue
                sets = [("png", ds)]
                if renderer == "mujoco":
                    for sampling in SAMPLING:
                        jpeg = a.out / "datasets" / f"{name}_jpeg80_{sampling}"
                        jpeg_copy(ds, jpeg, sampling=sampling)
                        sets.append((f"jpeg80 {sampling[0]}:{sampling[1]}:{sampling[2]}", jpeg))
                for enc, path in sets:
                    for seg in SEGMENTS:
                        run = a.out / "runs" / f"{name}_{enc}_{seg}"
                        sh(["run", "capture=replay", f"capture.dataset={path}", f"segment={seg}", "execute=dryrun",
                            f"hydra.run.dir={run}", "recording.enabled=false"], a.out / f"run_{name}_{enc}_{seg}.log")
                        r = row(run / "result.json") if (run / "result.json").exists() else {"status": "no result"}
                        r.update(renderer=renderer, look=look, wall=wall, encoding=enc, segment=seg)
                        rows.append(r)
                        print(json.dumps(r), flush=True)
    (a.out / "matrix.json").write_text(json.dumps(rows, indent=1))
    print("\n| renderer | object | wall | images | segment | IoU vs exact | real corners | J-regret | status |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        iou = f"{r['iou_vs_exact']:.4f}" if r.get("iou_vs_exact") is not None else "–"
        jr = f"{r['J_regret']:.4f}" if r.get("J_regret") is not None else "–"
        found = f"{r.get('found')}/{r.get('corners')}" if r.get("found") is not None else "–"
        status = r["status"] if r["status"] == "ok" else f"{r['status']}: {(r.get('error') or '')[:60]}"
        print(f"| {r['renderer']} | {r['look']} | {r['wall']} | {r['encoding']} | {r['segment']} | {iou} | {found} "
              f"| {jr} | {status} |")


if __name__ == "__main__":
    main()
