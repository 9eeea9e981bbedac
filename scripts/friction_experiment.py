"""Issue 6's experiment over a range of μ_f: face–face vs vertex–face grasp in MuJoCo.

Runs the full pipeline (``object=tri_prism pipeline=oracle execute=mujoco``) for the
face–face grasp (k2 = 0.001) and the vertex–face grasp (k2 = 0.01) at each μ_f, writes
a plot (held/slipped, lift, slip vs μ_f) and prints a markdown table.

    python scripts/friction_experiment.py [--out docs/friction_experiment.png] [--mu 0.1 0.2 ...]
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402

import softgrasp.__main__  # noqa: E402
import softgrasp.config  # noqa: E402
from softgrasp.pipeline import run_pipeline  # noqa: E402

GRASPS = {"face–face (k2 = 0.001)": 0.001, "vertex–face (k2 = 0.01)": 0.01}
COLORS = {0.001: "tab:red", 0.01: "tab:blue"}


def run_all(mus: list[float]) -> dict:
    softgrasp.config.register_configs()
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp, \
            initialize_config_dir(config_dir=softgrasp.__main__.config_dir(), version_base="1.3"):
        for k2 in GRASPS.values():
            for mu in mus:
                cfg = compose("config", overrides=[
                    "object=tri_prism", "pipeline=oracle", "execute=mujoco", f"k2={k2}",
                    f"execute.friction={mu}", "recording.enabled=false", "execute.record_trace=false"])
                res = run_pipeline(cfg, Path(tmp) / f"{k2}_{mu}", progress=False)
                out[k2, mu] = res
    return out


def table(res: dict, mus: list[float]) -> str:
    lines = ["| μ_f | " + " | ".join(f"{n}: held, lift mm, slip mm, rot °, ε" for n in GRASPS) + " |",
             "|---:|" + "---|" * len(GRASPS)]
    for mu in mus:
        cells = []
        for k2 in GRASPS.values():
            e = res[k2, mu]["execute"]
            cells.append(f"{'held' if e['success'] else 'slipped'}, {e['lift_mm']:.1f}, {e['slip_mm']:.1f}, "
                         f"{e['rotation_deg']:.1f}, {e['ferrari_canny_eps']:.3f}")
        lines.append(f"| {mu:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(res: dict, mus: list[float], path: Path) -> None:
    fig, ax = plt.subplots(3, 1, figsize=(6.4, 6.4), sharex=True, dpi=100,
                           gridspec_kw={"height_ratios": [1, 1.4, 1.4]})
    mu_arr = np.array(mus)
    for (name, k2), off in zip(GRASPS.items(), (0.1, -0.1)):
        ex = [res[k2, mu]["execute"] for mu in mus]
        ok = np.array([e["success"] for e in ex])
        y = np.full(len(mus), 1.0 + off)
        ax[0].scatter(mu_arr[ok], y[ok], marker="o", color=COLORS[k2], label=name)
        ax[0].scatter(mu_arr[~ok], y[~ok] - 1.0, marker="x", color=COLORS[k2])
        ax[1].plot(mu_arr, [e["lift_mm"] for e in ex], "o-", color=COLORS[k2], label=name)
        ax[2].semilogy(mu_arr, [max(e["slip_mm"], 1e-2) for e in ex], "o-", color=COLORS[k2], label=name)
    alpha = res[0.001, mus[-1]]["grasp"]["alpha_deg"]
    t = math.tan(math.radians(alpha))
    for a in ax:
        a.axvline(t, color="grey", ls="--", lw=1)
    ax[0].text(t, 0.5, f" tan α = {t:.3f}\n (α = {alpha:.1f}°)", va="center", fontsize=8, color="grey")
    ax[0].set_yticks([0, 1], ["slipped", "held"])
    ax[0].set_ylim(-0.5, 1.5)
    ax[0].legend(loc="center right", fontsize=8)
    ax[0].set_title("Right isosceles prism (legs 67 mm), MuJoCo 4.0.1, 15 N grip, 9 mm soft tips", fontsize=9)
    ax[1].set_ylabel("object lift [mm]")
    ax[1].axhline(45.0, color="k", lw=0.5, ls=":")
    ax[2].set_ylabel("slip vs fingers [mm]")
    ax[2].axhline(5.0, color="k", lw=0.5, ls=":")
    ax[2].set_xlabel("fingertip friction μ_f")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "docs" / "friction_experiment.png")
    ap.add_argument("--mu", type=float, nargs="+", default=[round(0.1 * i, 1) for i in range(1, 11)])
    args = ap.parse_args()
    res = run_all(args.mu)
    plot(res, args.mu, args.out)
    print(table(res, args.mu))
    walls = [r["execute"]["wall_time_ms"] for r in res.values()]
    stage = [r["timings_ms"]["execute"] for r in res.values()]
    print(f"\nwall time per simulation: {np.median(walls):.0f} ms median, {max(walls):.0f} ms max; "
          f"execute stage (incl. setup, ε): {np.median(stage):.0f} ms median")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
