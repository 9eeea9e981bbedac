"""`python -m softgrasp bench --quick`: the table's columns, bench.json, finite ratios (no timing thresholds)."""

from __future__ import annotations

import json
import math

from softgrasp.tools.bench import BASELINE_COLUMNS, STAGE_COLUMNS, main

STAGES = ("render", "segment", "scan", "cones", "hull", "edge filter", "grasp score", "execute (MuJoCo)",
          "rerun logging")
COMPARISONS = ("perception: whole image vs band only", "hull: polygon vs 2-D grid carving",
               "hull: polygon vs 3-D voxel carving", "grasp score: vectorised vs per-angle loop")


def test_quick_bench_writes_table_and_json(tmp_path, capsys):
    out, png = tmp_path / "bench.json", tmp_path / "scaling.png"
    assert main(["--quick", "--out", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    header = [ln.split() for ln in text.splitlines() if ln.startswith("stage ") or ln.startswith("comparison ")]
    assert header[0] == list(STAGE_COLUMNS) and header[1] == list(BASELINE_COLUMNS)
    res = json.loads(out.read_text())
    assert res["quick"] is True
    assert not list(tmp_path.glob(".bench.json.*"))  # the atomic writer left no temporary file
    stages = {r["stage"] for r in res["stages"]}
    assert set(STAGES) <= stages
    for r in res["stages"]:
        assert math.isfinite(r["median_ms"]) and r["median_ms"] >= 0 and r["iqr_ms"] >= 0
    comps = {r["comparison"]: r for r in res["baselines"]}
    assert set(COMPARISONS) <= set(comps)
    for r in res["baselines"]:
        assert r["ratio"] is not None and math.isfinite(r["ratio"]) and r["ratio"] > 0, r
    # equal accuracy: the grid's cell is the one that reaches the IoU target against the polygon
    grid = comps["hull: polygon vs 2-D grid carving"]
    assert grid["iou_vs_polygon"] >= res["setup"]["iou_target"]
    assert comps["hull: polygon vs 3-D voxel carving"]["cell_mm"] == grid["cell_mm"]
    assert {t["target"] for t in res["targets"]} >= {"perception_per_view_ms", "plan_ms", "voxel_ratio", "run_s"}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_option_is_refused(capsys):
    assert main(["--repeats", "0"]) == 2
    assert "repeats" in capsys.readouterr().err
