"""The paper's results as numbers: a change that breaks the reproduction fails here."""

from __future__ import annotations

import json

import pytest

from softgrasp.viz.recording import read_entity_paths
from softgrasp.tools.reproduce import main

pytestmark = pytest.mark.slow  # whole runs, sweeps and MuJoCo episodes in module fixtures


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["--out", str(out)]) == 0
    return out, json.loads((out / "reproduce.json").read_text())


def test_fig10_switch_near_0006(repro):
    _, r = repro
    f = r["fig10"]
    assert 0.005 < f["k2_switch"] < 0.007  # the paper: 0.006
    # P1 is the 22.5° face–face chord, P2 the right angle to the hypotenuse
    assert f["P1"]["alpha_deg"] == pytest.approx(22.5, abs=1e-6) and f["P1"]["d"] == pytest.approx(0.8710, abs=1e-3)
    assert f["P2"]["alpha_deg"] == pytest.approx(0.0, abs=1e-4) and f["P2"]["d"] == pytest.approx(1.0)
    # the switch is where the two J meet: d1 + 22.5·k2 = 1
    assert f["k2_switch"] == pytest.approx((1 - f["P1"]["d"]) / 22.5, rel=1e-4)


@pytest.mark.parametrize("name,corners", [("rect_prism", 4), ("tri_prism", 3), ("circle_column", 0),
                                          ("half_cylinder", 2)])
def test_figs12_15_hulls(repro, name, corners):
    _, r = repro
    h = r["hulls"][name]
    assert h["iou_vs_exact"] >= h["exact_iou"] - 0.03 or h["iou_vs_exact"] >= 0.97  # noise=paper target
    assert h["iou_vs_exact"] >= 0.97
    assert h["iou"] >= h["exact_iou"] - 0.03
    assert h["n_real"] == corners


def test_figs16_17_rect_grasp_across_the_short_side(repro):
    _, r = repro
    g = r["rect"]
    assert g["across_short_side"]
    assert g["theta_paper_deg"] == pytest.approx((90.0 - g["theta_deg"]) % 180.0)


def test_outputs(repro):
    out, _ = repro
    for f in ("summary.md", "fig10_triangle_k2.png", "figs12-15_hulls.png", "fig16_rect_h_theta.png",
              "fig17_rect_J_theta.png"):
        assert (out / f).stat().st_size > 1000
    paths, _ = read_entity_paths(out / "reproduce.rrd")
    assert {"/reproduce/summary", "/reproduce/plots/fig10_triangle_k2", "/reproduce/plots/figs12-15_hulls"} <= set(paths)
    # the figures and the summary only: no run's entities (a stray /segment/mask and /world before)
    assert all(p.startswith("/reproduce/") or p.startswith("/__") for p in paths), paths
