"""The MuJoCo trace in run.rrd (RunRecorder.trace3d), sent as one column per entity: what the viewer
shows at every frame's sim_time is what logging the frames one by one showed.

The reference is the row-by-row logger trace3d used before (kept here, independent of the code under
test); both files are read back with rerun's own reader and compared by latest-at at each frame time
(a Clear shows nothing, as an empty batch does).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from softgrasp.viz.recording import RunRecorder

_GREEN, _ORANGE, _WOOD = (40, 200, 80), (255, 160, 0), (150, 110, 60)
GEOMETRY = ("Points3D:positions", "Arrows3D:origins", "Arrows3D:vectors", "Ellipsoids3D:centers",
            "Ellipsoids3D:half_sizes", "Transform3D:translation", "Transform3D:quaternion", "TextLog:text")
STYLE = ("Points3D:colors", "Points3D:radii", "Arrows3D:colors", "Arrows3D:radii", "Ellipsoids3D:colors",
         "Ellipsoids3D:fill_mode")


def _row_by_row(stream: rr.RecordingStream, frames: list[dict], tip_radius_mm, force_scale: float) -> None:
    """trace3d as it was: a log call per entity and frame, a Clear where nothing touches."""
    phase = None
    for f in frames:
        stream.set_time("sim_time", duration=float(f["t"]))
        if f.get("phase") is not None and f["phase"] != phase:
            phase = f["phase"]
            stream.log("world/sim/phase", rr.TextLog(f"sim phase: {phase}"))
        if "object_pos_mm" in f:
            if f.get("object_quat_wxyz") is not None:
                w, x, y, z = (float(v) for v in f["object_quat_wxyz"])
                stream.log("world/sim/object", rr.Transform3D(translation=np.asarray(f["object_pos_mm"], float),
                                                              quaternion=rr.Quaternion(xyzw=[x, y, z, w])))
            else:
                stream.log("world/sim/object", rr.Points3D([f["object_pos_mm"]], colors=[_WOOD], radii=2.0))
        if "tips_mm" in f:
            tips = np.asarray(f["tips_mm"], float)
            if tip_radius_mm is not None:
                stream.log("world/sim/fingertips", rr.Ellipsoids3D(
                    centers=tips, half_sizes=[[float(tip_radius_mm)] * 3] * len(tips),
                    colors=[(60, 120, 230, 160)], fill_mode="solid"))
            else:
                stream.log("world/sim/fingertips", rr.Points3D(tips, colors=[(200, 200, 200)], radii=3.0))
        if f.get("contacts_mm"):
            stream.log("world/sim/contacts", rr.Points3D(f["contacts_mm"], colors=[_GREEN], radii=1.0))
            if f.get("forces_n") is not None:
                vec = np.asarray(f["forces_n"], float).reshape(-1, 3) * force_scale
                stream.log("world/sim/forces", rr.Arrows3D(origins=f["contacts_mm"], vectors=vec, colors=[_ORANGE],
                                                           radii=0.4))
        else:
            stream.log("world/sim/contacts", rr.Clear(recursive=False))
            stream.log("world/sim/forces", rr.Clear(recursive=False))


def _frames(rigid: bool) -> list[dict]:
    """A grasp's trace: approach (no contact), one finger, both, a frame with contacts but no forces, a
    release (no contact again); phases change twice."""
    out = []
    for k in range(12):
        f = {"t": 0.02 * k, "object_pos_mm": [10.0 + 0.1 * k, -3.0, 0.5 * k], "tips_mm": [[k, 30.0, 40.0], [k, -30.0, 40.0]],
             "phase": "approach" if k < 4 else "squeeze" if k < 9 else "lift"}
        if rigid:
            a = 0.05 * k
            f["object_quat_wxyz"] = [np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)]
        if k == 4:
            f["contacts_mm"], f["forces_n"] = [[k, 18.0, 40.0]], [[0.0, -2.0, 0.1]]
        elif 5 <= k <= 9:
            f["contacts_mm"] = [[k, 18.0, 40.0], [k, -18.0, 40.0]]
            f["forces_n"] = None if k == 7 else [[0.0, -3.0 - k, 0.2], [0.0, 3.0 + k, 0.2]]
        out.append(f)
    return out


def _rows(path, timeline: str = "sim_time") -> dict:
    """{entity: [(time, {component: value})]} of every row on ``timeline`` (sim_time in s, or view's step),
    in time then row order."""
    rows = defaultdict(list)
    for chunk in RrdReader(str(path)).store().stream():
        if not chunk.entity_path.startswith("/world/sim") or chunk.entity_path.endswith("/prism"):
            continue
        d = chunk.to_record_batch().to_pydict()
        for i, (rid, t) in enumerate(zip(d["rerun.controls.RowId"], d.get(timeline, [None] * chunk.num_rows))):
            if t is None:
                continue
            comps = {k: v[i] for k, v in d.items() if ":" in k and v[i] is not None}
            rows[chunk.entity_path].append((t.total_seconds() if timeline == "sim_time" else t, rid, comps))
    return {e: sorted(r, key=lambda x: (x[0], x[1])) for e, r in rows.items()}


def _shown(rows: list, t: float) -> dict:
    """What the viewer shows of one entity at time t: each component's latest value; after a Clear, nothing."""
    out: dict = {}
    for tt, _, comps in rows:
        if tt > t + 1e-12:
            break
        if "Clear:is_recursive" in comps:
            out = {}
        out.update({k: v for k, v in comps.items() if not k.startswith("Clear")})
    return out


@pytest.mark.parametrize("rigid,tip_radius", [(True, 4.0), (False, None)], ids=["rigid object, tips", "points"])
def test_the_trace_shows_what_row_by_row_logging_showed(tmp_path, rigid, tip_radius):
    frames = _frames(rigid)
    new = RunRecorder(tmp_path / "columns.rrd", recording_id="columns")
    new.set_view(35)  # the run's last view: the trace is logged after the views
    new.trace3d(frames, tip_radius_mm=tip_radius, force_scale_mm_per_n=2.0)
    new.close()
    old = rr.RecordingStream("softgrasp", recording_id="rows")
    old.save(str(tmp_path / "rows.rrd"))
    old.set_time("view", sequence=35)
    _row_by_row(old, frames, tip_radius, 2.0)
    old.flush()
    old.disconnect()
    got, want = _rows(tmp_path / "columns.rrd"), _rows(tmp_path / "rows.rrd")
    assert set(got) == set(want) == {"/world/sim/object", "/world/sim/fingertips", "/world/sim/contacts",
                                     "/world/sim/forces", "/world/sim/phase"}
    checked = 0
    for entity in want:
        for f in frames:
            g, w = _shown(got[entity], f["t"]), _shown(want[entity], f["t"])
            for comp in GEOMETRY:
                assert np.allclose(np.asarray(g.get(comp) or [], float), np.asarray(w.get(comp) or [], float)) \
                    if "Text" not in comp else g.get(comp) == w.get(comp), (entity, f["t"], comp)
                checked += comp in w
            if any(w.get(c) for c in GEOMETRY):  # something is shown: in the same colours and sizes
                for comp in STYLE:
                    assert g.get(comp) == w.get(comp), (entity, f["t"], comp)
    assert checked > 40
    # on the view timeline (where the recording opens) every row stands at the last view: the end state
    got_v, want_v = _rows(tmp_path / "columns.rrd", "view"), _rows(tmp_path / "rows.rrd", "view")
    for entity in want:
        g, w = _shown(got_v[entity], 35), _shown(want_v[entity], 35)
        for comp in GEOMETRY:
            if "Text" in comp:
                continue
            assert np.allclose(np.asarray(g.get(comp) or [], float), np.asarray(w.get(comp) or [], float)), (entity, comp)
    end = _shown(got_v["/world/sim/fingertips"], 35)
    tips = "Ellipsoids3D:centers" if tip_radius is not None else "Points3D:positions"
    assert np.allclose(np.asarray(end[tips], float), frames[-1]["tips_mm"])
    # the contacts are gone where nothing touches, and the forces of frame 7 (none given) are frame 6's
    contacts = _rows(tmp_path / "columns.rrd")["/world/sim/contacts"]
    assert not _shown(contacts, 0.06).get("Points3D:positions") and not _shown(contacts, 0.22).get("Points3D:positions")
    forces = got["/world/sim/forces"]
    assert _shown(forces, 0.14)["Arrows3D:vectors"] == _shown(forces, 0.12)["Arrows3D:vectors"]
