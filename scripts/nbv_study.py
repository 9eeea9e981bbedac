"""Next-best-view against the paper's uniform circle (issue 16): views taken vs J-regret and vs grasp-angle error.

For every object and noise level, three runs: ``capture.policy=nbv`` (the circle of n=36 as candidates),
uniform n=36, and uniform with as many views as nbv took (n=k: the k-view circle).  Objects: the
paper's four, the pentagon, the ellipse and ``--random`` seeded random convex polygons
(object=polygon object.vertices_mm=...).  Every run: execute=dryrun, no recording, no plots.

    python scripts/nbv_study.py --random 20 --jobs 2 --out outputs/nbv_study

writes ``runs.csv`` (one row a run), ``table.md`` (the medians and the win fraction) and
``views_vs_regret.png`` (report's plot of views taken vs J-regret and angle error) in --out, and
prints the table.  A case is "nbv beats uniform" when nbv's J-regret is lower than uniform n=k's by more
than 1e-4; "nbv ties or beats" within 1e-4.  "honest" counts the nbv runs that stopped settled with a
J-regret above their own final J bound by more than ``--slack``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PAPER = ["rect_prism", "tri_prism", "circle_column", "half_cylinder"]
NAMED = PAPER + ["pentagon", "ellipse"]


def random_polygon(seed: int) -> list[list[float]]:
    """A seeded random convex polygon: 4-9 points at random angles and radii 20-45 mm, their convex hull."""
    from shapely.geometry import MultiPoint

    rng = np.random.default_rng([16, seed])
    k = int(rng.integers(4, 10))
    a = np.sort(rng.uniform(0, 2 * np.pi, k))
    r = rng.uniform(20.0, 45.0, k)
    pts = np.stack([r * np.cos(a), r * np.sin(a)], 1)
    hull = np.asarray(MultiPoint([tuple(p) for p in pts]).convex_hull.exterior.coords)[:-1]
    return [[round(float(x), 3), round(float(y), 3)] for x, y in hull]


def object_overrides(name: str) -> list[str]:
    if name.startswith("random"):
        v = random_polygon(int(name[len("random"):]))
        return ["object=polygon", f"object.name={name}", f"object.vertices_mm={json.dumps(v)}"]
    return [f"object={name}"]


def run_one(args) -> dict:
    obj, noise, policy, n, extra = args
    from softgrasp.compose import compose_config
    from softgrasp.pipeline import run_pipeline

    ov = object_overrides(obj) + [f"noise={noise}", f"capture.policy={policy}", f"n={n}", "execute=dryrun",
                                  "recording.enabled=false", "recording.plots=false"] + list(extra)
    row = {"object": obj, "noise": noise, "policy": policy, "n": n}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        try:
            res = run_pipeline(compose_config(ov), Path(d), progress=False)
        except Exception as e:  # noqa: BLE001 - a failed run is a row with its error
            row.update(status="failed", error=str(e)[:200])
            return row
    m = res.get("metrics") or {}
    row.update(status=res["status"], views=len(res["views"]), J_regret=m.get("J_regret"),
               theta_err_deg=m.get("grasp_theta_error_deg"),
               kinds="-".join((res.get("grasp") or {}).get("contact_kinds") or []), wall_s=time.perf_counter() - t0)
    nb = res.get("nbv")
    if nb:
        last = nb["bound"][-1]
        row.update(stop_reason=nb["stop_reason"], settled=nb["stop_reason"].startswith("settled"),
                   J_bound=last["J_bound"], theta_bound_deg=last["theta_bound_deg"],
                   choose_ms=nb["choose_ms_median"])
    return row


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def table(df) -> str:
    import pandas as pd

    out = []
    for noise, g in df.groupby("noise"):
        g = g[g.status == "ok"]
        nb = g[g.policy == "nbv"].set_index("object")
        u36 = g[g.tag == "n36"].set_index("object")
        uk = g[(g.policy == "uniform") & (g.tag == "equal")].set_index("object")
        objs = nb.index.intersection(u36.index).intersection(uk.index)
        nb, u36, uk = nb.loc[objs], u36.loc[objs], uk.loc[objs]
        beats = (nb.J_regret < uk.J_regret - 1e-4)
        ties = (nb.J_regret <= uk.J_regret + 1e-4)
        within = (nb.J_regret <= u36.J_regret + 0.005)
        honest_bad = (nb.settled.astype(bool) & (nb.J_regret > nb.J_bound.fillna(np.inf) + 0.005))
        # the method's own error at n=36 (a corner no view count calls real) is not the choice of views
        beyond_method = (nb.settled.astype(bool)
                         & (nb.J_regret > nb.J_bound.fillna(np.inf) + u36.J_regret + 0.005))
        out.append({
            "noise": noise, "cases": len(objs), "median views nbv": float(nb.views.median()),
            "median J-regret nbv": float(nb.J_regret.median()),
            "median J-regret uniform n=36": float(u36.J_regret.median()),
            "median J-regret uniform n=k": float(uk.J_regret.median()),
            "median θ-err nbv (°)": float(nb.theta_err_deg.median()),
            "median θ-err uniform n=36 (°)": float(u36.theta_err_deg.median()),
            "median θ-err uniform n=k (°)": float(uk.theta_err_deg.median()),
            "nbv beats uniform n=k": f"{beats.mean():.0%}", "nbv ties or beats n=k": f"{ties.mean():.0%}",
            "nbv within 0.005 of n=36": f"{within.mean():.0%}",
            "same contact kinds as n=36": f"{(nb.kinds == u36.kinds).mean():.0%}",
            "settled": f"{nb.settled.astype(bool).mean():.0%}",
            "stopped above own bound (+0.005)": int(honest_bad.sum()),
            "... above own bound + uniform n=36's J-regret (+0.005)": int(beyond_method.sum()),
        })
    t = pd.DataFrame(out).set_index("noise").T
    cols = [str(c) for c in t.columns]
    lines = ["| | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for k, r in t.iterrows():
        lines.append(f"| {k} | " + " | ".join(_fmt(v) for v in r) + " |")
    return "\n".join(lines)


def plot(df, path: Path, n_objects: int) -> None:
    """The study as ``report``'s views_vs_regret plot (the same figure a swept capture.policy gets)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from softgrasp.sweeps.report import _views_figure

    ok = df[df.status == "ok"]
    rows = pd.DataFrame({"nbv.views_taken": np.where(ok.policy == "nbv", ok.views, np.nan),
                         "views.taken": ok.views, "noise": ok.noise, "metrics.J_regret": ok.J_regret,
                         "metrics.grasp_theta_error_deg": ok.theta_err_deg})
    fig = _views_figure(plt, rows, f"scripts/nbv_study.py: {n_objects} objects × noise {', '.join(sorted(set(ok.noise)))}; "
                                   f"uniform at n=36 and at nbv's view count")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--random", type=int, default=20, help="random convex polygons (seeded 0..N-1)")
    ap.add_argument("--noise", default="none,paper")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="outputs/nbv_study")
    ap.add_argument("--seed", type=int, default=0, help="the runs' seed: another draw of the noise")
    ap.add_argument("--nbv", nargs="*", default=[], metavar="KEY=VALUE",
                    help="overrides for the nbv runs only (e.g. capture.nbv.initial_views=3)")
    args = ap.parse_args(argv)
    import pandas as pd

    objs = NAMED + [f"random{i}" for i in range(args.random)]
    noises = args.noise.split(",")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    seed = (f"seed={args.seed}",)  # the noise draw (and the nbv runs' own overrides after it)
    first = [(o, z, p, 36, seed + (tuple(args.nbv) if p == "nbv" else ())) for o in objs for z in noises
             for p in ("nbv", "uniform")]
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        rows = pool.map(run_one, first, chunksize=1)
        for r in rows:
            r["tag"] = "n36" if r["policy"] == "uniform" else "nbv"
        equal = [(r["object"], r["noise"], "uniform", int(r["views"]), seed) for r in rows
                 if r["policy"] == "nbv" and r.get("status") == "ok"]
        more = pool.map(run_one, equal, chunksize=1)
    for r in more:
        r["tag"] = "equal"
    df = pd.DataFrame(rows + more)
    df.to_csv(out / "runs.csv", index=False)
    text = table(df)
    (out / "table.md").write_text(text + "\n")
    plot(df, out / "views_vs_regret.png", len(objs))
    print(text)
    print(f"\n{len(df)} runs in {time.perf_counter() - t0:.0f} s; failed: {int((df.status != 'ok').sum())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
