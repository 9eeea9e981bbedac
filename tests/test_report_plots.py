"""``softgrasp report``'s plots and counts on a sweep table made here: grasp angles never averaged
across grasps, success per object, failed grasps counted, titles, units, help and usage."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from softgrasp.sweeps import report  # noqa: E402

OBJECTS = ("circle_column", "half_cylinder", "rect_prism", "tri_prism")
K2S = (0.001, 0.003, 0.01, 0.03)


def _table() -> pd.DataFrame:
    """4 objects x 4 k2 x 3 seeds, every run ok; below the triangle's switch the face-face grasp is
    22.5° for seed 0 and 67.5° otherwise (the two mirror grasps), above it an edge-vertex grasp whose
    c1 is the edge or the vertex; every third run's grasp slips."""
    rows = []
    for obj in OBJECTS:
        for k2 in K2S:
            for seed in range(3):
                face = k2 < 0.006
                kind = "edge-edge" if face else ("vertex-edge" if seed % 2 else "edge-vertex")
                rows.append({"job": str(len(rows)), "status": "ok", "object": obj, "k2": k2, "seed": seed,
                             "n": 36, "noise": "paper", "grasp.contact_kinds": kind,
                             "grasp.theta_deg": (22.5 if seed == 0 else 67.5) if face else 45.0,
                             "execute.simulated": True, "execute.success": len(rows) % 3 != 0,
                             "execute.collision_on_descent": False, "metrics.J_regret": 0.01 * seed,
                             "metrics.iou": 0.9})
    rows.append({"job": str(len(rows)), "status": "failed", "object": "tri_prism", "k2": 0.01, "seed": 9,
                 "n": 36, "noise": "paper"})  # a failed run: no grasp, not a failed grasp
    df = pd.DataFrame(rows)
    df.attrs["override_keys"] = ["object", "k2", "seed"]
    return df


@pytest.fixture(scope="module")
def table():
    return _table()


@pytest.fixture(scope="module")
def figs(table):
    f, skipped = report.make_figures(table, "day/time")
    yield f, skipped
    for fig in f.values():
        plt.close(fig)


def _series(ax):
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def test_the_plots_this_sweep_allows(figs):
    f, skipped = figs
    assert set(f) == {"j_regret_vs_k2", "grasp_theta_vs_k2", "success_vs_k2"}
    assert skipped == ["iou_hausdorff_vs_n: n takes one value"]


def test_grasp_theta_one_series_per_object_and_contact_kind_every_run_a_point(figs, table):
    ax = figs[0]["grasp_theta_vs_k2"].axes[0]
    series = _series(ax)
    ok = table[table["status"] == "ok"]
    kind = ok["grasp.contact_kinds"].map(lambda k: "-".join(sorted(k.split("-"))))  # vertex-edge is edge-vertex
    expected = {f"{o} / {k}": g["grasp.theta_deg"].to_numpy() for (o, k), g in ok.groupby([ok["object"], kind])}
    assert {s.get_label() for s in series} == set(expected)
    assert len(series) == 2 * len(OBJECTS)
    for s in series:  # the runs' own angles, unjoined: no mean of 22.5° and 67.5° anywhere
        assert s.get_linestyle() == "None"
        assert sorted(s.get_ydata()) == sorted(expected[s.get_label()])
    assert not any(np.isclose(y, 45.0) for s in series if "edge-edge" in s.get_label() for y in s.get_ydata())


def test_success_one_panel_and_one_series_per_object(figs, table):
    fig = figs[0]["success_vs_k2"]
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert sorted(ax.get_title() for ax in panels) == list(OBJECTS)
    sim = table[(table["status"] == "ok")]
    for ax in panels:
        (s,) = _series(ax)
        g = sim[sim["object"] == ax.get_title()].astype({"execute.success": float})
        rate = g.groupby("k2")["execute.success"].mean()
        np.testing.assert_allclose(s.get_xdata(), rate.index.to_numpy())
        np.testing.assert_allclose(s.get_ydata(), rate.to_numpy())
        held = g.groupby("k2")["execute.success"].sum().astype(int).to_numpy()
        assert [t.get_text() for t in ax.texts] == [f"{h}/3" for h in held]  # runs held / runs, per point


@pytest.mark.parametrize("name", ["j_regret_vs_k2", "grasp_theta_vs_k2", "success_vs_k2"])
def test_titles_name_the_sweep_axes_have_units_legends_off_the_data(figs, name):
    fig = figs[0][name]
    titles = [fig._suptitle.get_text() if fig._suptitle else ""] + [ax.get_title() for ax in fig.axes]
    assert any("sweep day/time: 49 runs" in t and "noise=paper" in t and "n=36" in t for t in titles), titles
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        assert "k2 [1/deg]" in ax.get_xlabel()
        leg = ax.get_legend()
        if leg is not None:
            assert leg.get_window_extent(r).x0 >= ax.get_window_extent(r).x1
    assert all("[" in ax.get_ylabel() for ax in fig.axes if ax.get_ylabel())


def test_failed_grasps_are_counted_apart_from_failed_runs(table):
    ok = table[table["status"] == "ok"]
    held = int(ok["execute.success"].sum())
    assert report.grasp_line(table) == (f"grasps: {held} held, {len(ok) - held} slipped; "
                                        f"{len(ok) - held} of the {len(ok)} executed with physics failed")
    text = report.grouped_summary(table)
    whole = text.split("\n\n")[0].splitlines()
    head, row = whole[1].split(), whole[2].split()
    assert head[:5] == ["runs", "of", "runs", "ok", "held"] and "failed" in head
    assert row[:5] == ["all", str(len(table)), str(len(ok)), str(held), str(len(ok) - held)]
    assert "θ °" not in text  # no mean grasp angle in the text either


def test_contact_kind_names():
    assert report.contact_kind("vertex-edge") == report.contact_kind("edge-vertex") == "edge-vertex"
    assert report.contact_kind("edge-edge") == "edge-edge" and report.contact_kind(None) == "unknown"


def test_help_on_stdout_usage_on_stderr(capsys):
    assert report.main(["--help"]) == 0
    cap = capsys.readouterr()
    assert cap.out.startswith("usage: softgrasp report <sweep folder>") and "report.rrd" in cap.out
    assert cap.err == "" and "``" not in cap.out
    assert report.main(["a", "b"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.startswith("softgrasp: error: usage: softgrasp report")


def test_success_is_the_rate_over_the_grasps_simulated_not_the_dry_runs():
    """A sweep over execute=dryrun,mujoco: a dry run's execute.success says only that the plan is feasible.
    Two dry runs (success true) and two simulated grasps, one held: the sweep's success is 0.50 over the two
    simulated, beside "held 1", not 0.75 over all four; the dry runs' own row has no success rate."""
    rows = []
    for backend, sim, ok_grasp in (("dryrun", False, True), ("dryrun", False, True), ("mujoco", True, True),
                                   ("mujoco", True, False)):
        rows.append({"job": str(len(rows)), "status": "ok", "execute": backend, "n": 36,
                     "grasp.contact_kinds": "edge-edge", "grasp.theta_deg": 30.0, "execute.simulated": sim,
                     "execute.success": ok_grasp, "execute.collision_on_descent": False, "metrics.iou": 0.9})
    df = pd.DataFrame(rows)
    df.attrs["override_keys"] = ["execute"]
    text = report.grouped_summary(df)
    blocks = {b.splitlines()[0]: b.splitlines()[1:] for b in text.strip().split("\n\n")}

    def cell(block: str, first: str, col: str) -> str:
        head, *rows = blocks[block]
        row = next(r for r in rows if r.split()[0] == first)
        at = head.index(col) + len(col)  # the columns are right-aligned under their heads
        return row[:at].split()[-1]

    assert cell("whole sweep:", "all", "held") == "1" and cell("whole sweep:", "all", "success") == "0.71"
    assert "0.50 ± 0.71" in blocks["whole sweep:"][1]
    assert cell("by execute:", "dryrun", "success") == "-"
    assert blocks["by execute:"][2].rstrip().endswith("0.50 ± 0.71")
    assert "± -0" not in text  # one angle in every run: its spread is 0, not "-0"


def test_a_plot_left_out_says_whether_the_key_or_the_ok_runs_took_one_value():
    """k2 swept over two values and every run failed: it had read "k2 takes one value"."""
    df = pd.DataFrame([{"job": "0", "status": "failed", "k2": 0.01, "n": 12},
                       {"job": "1", "status": "failed", "k2": 0.1, "n": 12}])
    df.attrs["override_keys"] = ["k2"]
    assert report.make_figures(df, "x")[1] == [f"{p}: no run ended ok" for p in
                                               ("iou_hausdorff_vs_n", "j_regret_vs_k2", "grasp_theta_vs_k2",
                                                "success_vs_k2")]
    df.loc[0, "status"] = "ok"
    skipped = report.make_figures(df, "x")[1]
    assert skipped[0] == "iou_hausdorff_vs_n: n takes one value"  # n was not swept
    assert skipped[1] == "j_regret_vs_k2: k2 takes one value among the 1 run that ended ok"
