"""``python -m softgrasp reproduce``: the paper's results, item by item, next to ours.

Writes ``outputs/reproduce/`` (or ``--out DIR``): PNG figures, one ``reproduce.rrd``,
``summary.md`` comparing each item with the paper, and ``reproduce.json`` with the
numbers (the tests assert them):

* Fig. 10 — the right triangle with circumradius 1, k1 = 1: the optimal grasp as a
  function of k2 and the k2 of the switch from P1 (face–face) to P2 (vertex–face),
  found by bisection (the paper: 0.006).
* Figs. 12–15 — the visual hulls of the four objects from 36 simulated views with the
  paper-like noise, the true cross-section and the exact-cone hull drawn over them.
* Figs. 16–17 — h(θ) and J(θ) of the rectangular prism and the chosen grasp angle, in
  our frame and in the paper's (clockwise from the image's upward vertical).
"""

from __future__ import annotations

import argparse
import sys
import uuid
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from softgrasp.io.atomic import write_bytes, write_json, write_text  # noqa: E402
from softgrasp.errors import SoftgraspError  # noqa: E402
from softgrasp.viz.plots import figure_png  # noqa: E402
from softgrasp.viz.recording import log_report  # noqa: E402
from softgrasp.stages.grasp_score import PaperCriterion, score_grasp  # noqa: E402

__all__ = ["main", "fig10", "fig10_figure", "switch_k2", "hull_figures", "hull_figure", "rect_curves"]

PAPER_K2_SWITCH = 0.006
PAPER_RECT_THETA_DEG = 150.0  # the paper's Fig. 17, its own image frame
# The right isosceles triangle of Fig. 10 with circumradius 1 (hypotenuse = diameter = 2).
TRIANGLE = np.array([[0.0, 0.0], [np.sqrt(2.0), 0.0], [0.0, np.sqrt(2.0)]])
OBJECTS = ("rect_prism", "tri_prism", "circle_column", "half_cylinder")
# off-centre so no bias hides in 36 identical views (docs/accuracy.md)
POSE = ["object.pose.x_mm=13", "object.pose.y_mm=-8", "object.pose.yaw_deg=17"]


HELP = """The paper's results, item by item, next to ours:

  Fig. 10       the right triangle (circumradius 1, k1 = 1): the optimal grasp vs k2 and the
                k2 where it switches from face-face to vertex-face (the paper: 0.006)
  Figs. 12-15   the visual hulls of rect_prism, tri_prism, circle_column, half_cylinder from
                36 simulated views (noise=paper), with the truth and the exact-cone hull
  Figs. 16-17   h(theta) and J(theta) of the rectangular prism and its grasp angle

Writes into the output folder: the figures (PNG), reproduce.rrd, summary.md and
reproduce.json.  Takes a few minutes (five pipeline runs).  Exit status 0; 2 on an error
(one line on stderr)."""


def _grasp(k2: float, poly: np.ndarray = TRIANGLE):
    return score_grasp(poly, np.ones(len(poly), bool), 1.0, k2, PaperCriterion(k1=1.0, k2=k2))


def _is_vertex_grasp(k2: float) -> bool:
    return "vertex" in _grasp(k2).contact_kinds


def switch_k2(lo: float = 1e-4, hi: float = 0.1, iters: int = 40) -> float:
    """The k2 where the triangle's optimum switches from face–face to vertex–face (bisection)."""
    if _is_vertex_grasp(lo) or not _is_vertex_grasp(hi):
        raise SoftgraspError(f"no single switch between k2={lo} and {hi}")
    for _ in range(iters):
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if _is_vertex_grasp(mid) else (mid, hi)
    return float(np.sqrt(lo * hi))


def _spans(x: np.ndarray, flag: np.ndarray) -> list[tuple[float, float]]:
    """[(x0, x1)] of the runs of ``flag`` along sorted ``x``, each edge halfway (geometrically) to the
    neighbouring sample."""
    out, i, n = [], 0, len(x)
    while i < n:
        if not flag[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and flag[j + 1]:
            j += 1
        lo = x[i] if i == 0 else np.sqrt(x[i - 1] * x[i])
        hi = x[j] if j == n - 1 else np.sqrt(x[j] * x[j + 1])
        out.append((float(lo), float(hi)))
        i = j + 1
    return out


def fig10_figure(k2s: np.ndarray, J: np.ndarray, vertex: np.ndarray, k2_star: float, p1, p2):
    """Fig. 10's Figure: left the triangle with P1 and P2; right the optimum's J vs k2, the k2 where the
    optimum is the vertex–face grasp P2 shaded (not a 0/1 curve on the J axis), the switch marked."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.4))
    t = np.vstack([TRIANGLE, TRIANGLE[:1]])
    a.plot(t[:, 0], t[:, 1], "k-", label="triangle (all corners real)")
    for g, name, col in ((p1, "P1 face–face", "tab:red"), (p2, "P2 vertex–face", "tab:blue")):
        a.plot(g.contacts[:, 0], g.contacts[:, 1], "-o", color=col,
               label=f"{name}: θ = {g.theta_deg:.1f}°, d = {g.d:.3f}, α = {g.alpha_deg:.1f}°")
    a.plot(*TRIANGLE.mean(0), "k+", ms=10, ls="none", label="centroid p_g")
    a.set_aspect("equal")
    a.set(xlabel="x [circumradius]", ylabel="y [circumradius]")
    a.set_title("right isosceles triangle, circumradius 1, k1 = 1", fontsize=9)
    a.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1)
    k2s, J, vertex = np.asarray(k2s, float), np.asarray(J, float), np.asarray(vertex, bool)
    for i, (lo, hi) in enumerate(_spans(k2s, vertex)):
        b.axvspan(lo, hi, color="tab:blue", alpha=0.12, lw=0,
                  label="optimum is P2 (vertex–face)" if i == 0 else None)
    for i, (lo, hi) in enumerate(_spans(k2s, ~vertex)):
        b.axvspan(lo, hi, color="tab:red", alpha=0.08, lw=0,
                  label="optimum is P1 (face–face)" if i == 0 else None)
    b.semilogx(k2s, J, "k-", lw=1.5, label="J of the optimum")
    b.semilogx(k2s, p1.d + p1.alpha_deg * k2s, color="tab:red", ls=":", lw=1,
               label=f"J of P1 = {p1.d:.3f} + {p1.alpha_deg:.1f}°·k2")
    b.axvline(k2_star, color="tab:green", ls="--", label=f"switch, ours: k2 = {k2_star:.5f}")
    b.axvline(PAPER_K2_SWITCH, color="grey", ls=":", label=f"switch, paper: k2 = {PAPER_K2_SWITCH}")
    b.set_xlim(k2s.min(), k2s.max())
    b.set_ylim(min(J.min(), p1.d) - 0.05, max(J.max(), 1.0) + 0.05)
    b.set(xlabel="k2 [1/deg] (k1 = 1)", ylabel="J = k1·d + k2·α [–] (d in circumradii)")
    b.set_title("the optimal grasp's J vs k2", fontsize=9)
    b.grid(alpha=0.3, which="both")
    b.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    fig.suptitle("Fig. 10: the optimum switches from a face–face to a vertex–face grasp as k2 grows", fontsize=10)
    return fig


def fig10(out: Path) -> tuple[dict, dict[str, bytes]]:
    """Fig. 10: the optimum vs k2 and the switch, with P1 and P2 drawn."""
    k2s = np.geomspace(1e-4, 0.05, 80)
    gs = [_grasp(k) for k in k2s]
    k2_star = switch_k2()
    p1, p2 = _grasp(0.5 * k2_star), _grasp(2.0 * k2_star)
    fig = fig10_figure(k2s, np.array([g.J for g in gs]), np.array(["vertex" in g.contact_kinds for g in gs]),
                       k2_star, p1, p2)
    png = figure_png(fig)
    write_bytes(out / "fig10_triangle_k2.png", png)
    nums = {"k2_switch": k2_star, "paper_k2_switch": PAPER_K2_SWITCH,
            "P1": {"d": p1.d, "alpha_deg": p1.alpha_deg, "theta_deg": p1.theta_deg},
            "P2": {"d": p2.d, "alpha_deg": p2.alpha_deg, "theta_deg": p2.theta_deg}}
    return nums, {"fig10_triangle_k2": png}


def _run(name: str, run_dir: Path, extra: list[str]) -> tuple[dict, np.ndarray, np.ndarray | None]:
    """One pipeline run of an object; returns its result, the true cross-section and the exact-cone hull
    of its used views (at the poses the run reports: they differ from the true ones by the arm's noise,
    σ 0.05 mm with noise=paper, far below a line's width)."""
    from softgrasp.compose import compose_config
    from softgrasp.objects import build_object
    from softgrasp.pipeline import run_pipeline
    from softgrasp.stages.evaluate import exact_cone_hull

    cfg = compose_config([f"object={name}", "n=36", *POSE, *extra])
    res = run_pipeline(cfg, run_dir, progress=False)
    write_text(run_dir / "config.yaml", OmegaConf.to_yaml(cfg))
    obj = build_object(cfg.object)
    used = np.array([[v["x_mm"], v["y_mm"]] for v in res.get("views", []) if v.get("status") == "used"]).reshape(-1, 2)
    exact = np.asarray(exact_cone_hull(obj, used).vertices, float) if len(used) >= 3 else None
    return res, obj.polygon, exact


def hull_figure(panels: list[dict], noise: str):
    """Figs. 12–15's Figure: one panel per object with keys ``name``, ``figure`` (its number), ``truth``,
    ``hull``, ``is_real`` (per hull vertex), ``real`` (one point per real corner), ``exact`` (the
    exact-cone hull or None), ``iou``, ``iou_vs_exact``, ``exact_iou``; the legend below the panels."""
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 4.4), squeeze=False)
    for ax, p in zip(axes[0], panels):
        def ring(P, **kw):
            P = np.asarray(P, float)
            q = np.vstack([P, P[:1]])
            ax.plot(q[:, 0], q[:, 1], **kw)

        ring(p["truth"], color="tab:green", lw=1.4, label="true cross-section")
        hv, is_real = np.asarray(p["hull"], float), np.asarray(p["is_real"], bool)
        ring(hv, color="tab:red", lw=1.1, label="visual hull")
        if p.get("exact") is not None:
            ring(p["exact"], color="tab:purple", lw=1, ls=(0, (3, 3)), label="exact-cone hull (the limit)")
        ax.plot(hv[~is_real, 0], hv[~is_real, 1], "o", color="0.6", mec="0.1", mew=0.6, ms=4, ls="none",
                label="fake vertex")
        real = np.asarray(p["real"], float).reshape(-1, 2)
        ax.plot(real[:, 0], real[:, 1], "o", mfc="none", color="tab:orange", mew=1.6, ms=9, ls="none",
                label="real corner")
        ax.set_aspect("equal")
        ax.margins(0.08)
        ax.set(xlabel="x [mm]", ylabel="y [mm]")
        ax.grid(alpha=0.2)
        ax.set_title(f"Fig. {p['figure']}: {p['name']}, {len(real)} real corners\nIoU vs truth {p['iou']:.3f} "
                     f"(limit {p['exact_iou']:.3f}), vs exact cones {p['iou_vs_exact']:.3f}", fontsize=8)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.02), ncol=len(labels), fontsize=8)
    fig.suptitle(f"Figs. 12–15: visual hulls from n = 36 simulated views, noise={noise}, "
                 "objects at x 13 mm, y −8 mm, yaw 17°", fontsize=10)
    fig.tight_layout()
    return fig


def hull_figures(out: Path, noise: str = "paper") -> tuple[dict, dict[str, bytes]]:
    """Figs. 12–15: each object's hull with the truth and the exact-cone hull over it."""
    nums: dict = {}
    panels = []
    for name, figno in zip(OBJECTS, (12, 13, 14, 15)):
        res, truth, exact = _run(name, out / "runs" / name, [f"noise={noise}", "execute=dryrun"])
        m = res["metrics"]
        nums[name] = {"figure": figno, "iou": m["iou"], "iou_vs_exact": m["iou_vs_exact"],
                      "exact_iou": m["exact_iou"], "hausdorff_mm": m["hausdorff_mm"],
                      "n_real": res["edges"]["n_real"]}
        panels.append({"name": name, "figure": figno, "truth": truth, "hull": res["hull"]["vertices_mm"],
                       "is_real": res["edges"]["is_real"], "real": res["edges"]["real_vertices_mm"],
                       "exact": exact, "iou": m["iou"], "iou_vs_exact": m["iou_vs_exact"],
                       "exact_iou": m["exact_iou"]})
    png = figure_png(hull_figure(panels, noise))
    write_bytes(out / "figs12-15_hulls.png", png)
    return nums, {"figs12-15_hulls": png}


def rect_curves(out: Path) -> tuple[dict, dict[str, bytes]]:
    """Figs. 16–17: h(θ) and J(θ) of the rectangular prism and the chosen grasp angle."""
    res, _, _ = _run("rect_prism", out / "runs" / "rect_prism_curves", ["noise=paper", "execute=dryrun"])
    g = res["grasp"]
    yaw = 17.0  # the object's yaw in this set-up: its short side's normal is at 90° + 17°
    pngs = {}
    src = out / "runs" / "rect_prism_curves" / "plots"
    for figno, name in ((16, "h_theta"), (17, "J_theta")):
        pngs[f"fig{figno}_{name}"] = (src / f"{name}.png").read_bytes()
        write_bytes(out / f"fig{figno}_rect_{name}.png", pngs[f"fig{figno}_{name}"])
    nums = {"theta_deg": g["theta_deg"], "theta_paper_deg": g["theta_paper_deg"], "d_mm": g["d_mm"],
            "alpha_deg": g["alpha_deg"], "short_side_normal_deg": 90.0 + yaw,
            "paper_theta_deg": PAPER_RECT_THETA_DEG,
            "across_short_side": abs(((g["theta_deg"] - (90.0 + yaw)) + 90) % 180 - 90) < 2.0}
    return nums, pngs


def _summary(f10: dict, hulls: dict, rect: dict) -> str:
    lines = ["# The paper, reproduced", "",
             "Yoshikawa, Koeda, Fujimoto: shape recognition and grasping with soft fingers and an "
             "omnidirectional camera. Ours: 36 simulated views on a 200 mm circle, `noise=paper`, "
             "objects off-centre (x 13, y −8 mm, yaw 17°).", "",
             "| item | paper | softgrasp |", "|---|---|---|",
             f"| Fig. 10: k2 where the triangle's optimum switches P1 → P2 | ≈ 0.006 | {f10['k2_switch']:.5f} "
             f"(P1: d = {f10['P1']['d']:.3f}, α = {f10['P1']['alpha_deg']:.1f}°; P2: d = {f10['P2']['d']:.3f}, "
             f"α = {f10['P2']['alpha_deg']:.1f}°) |"]
    for name, v in hulls.items():
        lines.append(f"| Fig. {v['figure']}: visual hull of {name} | \"not accurate enough yet\" | IoU {v['iou']:.3f} "
                     f"vs truth (exact-cone limit {v['exact_iou']:.3f}), {v['iou_vs_exact']:.3f} vs the exact-cone "
                     f"hull; {v['n_real']} real corners |")
    lines.append(f"| Figs. 16–17: rectangular prism, grasp angle | 150° in its image (across the short side) | "
                 f"{rect['theta_deg']:.1f}° CCW from +x = {rect['theta_paper_deg']:.1f}° clockwise from image-up; "
                 f"{'across' if rect['across_short_side'] else 'NOT across'} the short side "
                 f"(its normal is at {rect['short_side_normal_deg']:.0f}°), d = {rect['d_mm']:.1f} mm |")
    lines += ["", "The paper's 150° is measured in its own image of an object placed at an unknown yaw, so "
              "only \"across the short side\" is comparable; our angle is given in both conventions.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="softgrasp reproduce", description=HELP,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="outputs/reproduce", help="output folder (default outputs/reproduce)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    try:
        f10, p1 = fig10(out)
        hulls, p2 = hull_figures(out)
        rect, p3 = rect_curves(out)
    except SoftgraspError as e:
        print(f"softgrasp: error: {e}", file=sys.stderr)
        return 2
    nums = {"fig10": f10, "hulls": hulls, "rect": rect}
    write_json(out / "reproduce.json", nums)
    write_text(out / "summary.md", _summary(f10, hulls, rect))
    # the figures and the summary alone: no run entities (a run's layout would show empty panels)
    log_report(out / "reproduce.rrd", {**p1, **p2, **p3}, _summary(f10, hulls, rect), uuid.uuid4().hex,
               root="reproduce", application_id="softgrasp_reproduce", markdown=True)
    print(_summary(f10, hulls, rect))
    print(f"softgrasp: wrote {out}/summary.md, reproduce.json, reproduce.rrd and the figures")
    return 0
