"""``execute.backend = mujoco``: run the planned grasp in MuJoCo from the pipeline.

The glue between the pipeline and :mod:`softgrasp.hardware.mujoco.hand`:

- builds a :class:`MujocoHandConfig` from ``cfg.execute`` (same key names, except
  ``execute.clearance_mm`` → ``approach_clearance_mm``; any other hand field, e.g.
  ``vertex_tol_mm``, can be set through ``execute.extra``) and validates it, so a bad
  value is a :class:`ConfigError` naming the ``execute.<key>`` the user typed;
- aims the fingers with the normals the criterion scored at the planned contacts
  (``GraspResult.normals_in``: the contacts lie on the hull the grasp was planned on,
  which is not always the true boundary; at a real vertex the closing-line direction
  clamped into the vertex's normal interval: a soft finger envelops the edge);
- simulates the true object (``obj.polygon`` extruded to ``obj.height_mm``), logs the
  trace to the recording on the ``sim_time`` timeline, and returns a JSON-safe dict
  for ``result.json.execute``, with the Ferrari–Canny ε of the planned contacts.

A collision on the way down is always reported (``collision_on_descent``,
``collision_detail``); with ``execute.reject_colliding`` it also makes the grasp a
failure whatever the physics did afterwards.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np
from shapely.geometry import Polygon

from softgrasp.errors import ConfigError
from softgrasp.grasp_quality import ferrari_canny_epsilon, soft_contact_torsion_mm
from softgrasp.hardware.mujoco.hand import GraspExecution, MujocoHandConfig, simulate_grasp

__all__ = ["run_mujoco", "hand_config"]

# ExecuteConfig key → MujocoHandConfig field, where the names differ.
_RENAMED = {"approach_clearance_mm": "clearance_mm"}
FORCE_ARROW_MM_PER_N = 2.0  # contact-force arrows in run.rrd: 15 N → 30 mm


def _key_of(field_name: str, from_extra: set[str]) -> str:
    if field_name in from_extra:
        return f"execute.extra.{field_name}"
    return f"execute.{_RENAMED.get(field_name, field_name)}"


def hand_config(ex) -> MujocoHandConfig:
    """The validated :class:`MujocoHandConfig` of an ``execute`` config node.

    Raises:
        ConfigError: ``execute.<key>`` (as the user spells it) is unusable, or
            ``execute.extra`` names a key the hand does not have.
    """
    kw: dict[str, Any] = {}
    for f in fields(MujocoHandConfig):
        key = _RENAMED.get(f.name, f.name)
        if key in ex and ex[key] is not None:
            kw[f.name] = ex[key]
    names = {f.name for f in fields(MujocoHandConfig)}
    extra = dict(ex.get("extra") or {})
    for k, v in extra.items():
        if k not in names or k in kw:
            raise ConfigError(f"execute.extra.{k}",
                              "not a MuJoCo hand setting that lacks its own execute key "
                              "(set execute.<key> for those); hand settings: "
                              + ", ".join(sorted(names - set(kw))))
        kw[k] = v
    cfg = MujocoHandConfig(**kw)
    try:
        return cfg.validate()
    except ConfigError as e:
        name = e.key.split(".", 1)[1]
        if name in _RENAMED or name in extra:
            msg = str(e).split(": ", 1)[1]
            raise ConfigError(_key_of(name, set(extra)), msg) from None
        raise


def _trace_frames(ex: GraspExecution) -> list[dict]:
    frames = []
    for f in ex.trace or []:
        pts, forces = [], []
        for c in f.contacts:
            # Force on the object where the object is in the pair, else on geom2.
            sign = -1.0 if c.geom1.startswith("object") else 1.0
            pts.append(np.asarray(c.pos_mm, float))
            forces.append(sign * np.asarray(c.force_n, float))
        frames.append({"t": f.t_s, "phase": f.phase, "object_pos_mm": f.object_pos_mm,
                       "object_quat_wxyz": f.object_quat_wxyz, "tips_mm": f.tip_pos_mm,
                       "contacts_mm": pts, "forces_n": forces})
    return frames


def run_mujoco(cfg, g, hull_vertices: np.ndarray, obj, z: float, rec) -> dict:
    """Simulate grasp ``g`` on the true object ``obj``; the dict for ``result.json.execute``.

    Args:
        cfg: the composed config (``cfg.execute`` holds the physics keys).
        g: the chosen :class:`~softgrasp.stages.grasp_score.GraspResult` (contacts on the hull).
        hull_vertices: (m, 2) CCW hull the grasp was planned on, mm.
        obj: the true :class:`~softgrasp.objects.SceneObject`.
        z: grasp-plane height, mm.
        rec: the run's :class:`~softgrasp.viz.recording.RunRecorder`.

    Raises:
        ConfigError: an unusable ``execute.<key>`` (e.g. ``execute.friction`` ≤ 0).
        StageError: an aperture beyond ``execute.max_aperture_mm``, a grasp plane outside
            the object, an unstable simulation.
    """
    ex_cfg = cfg.execute
    hand = hand_config(ex_cfg)
    reject = bool(ex_cfg.get("reject_colliding", False))
    contacts = np.asarray(g.contacts, float)
    normals_out = -np.asarray(g.normals_in, float)  # the normals the criterion scored

    res = simulate_grasp(np.asarray(obj.polygon, float), float(obj.height_mm), contacts, float(z),
                         hand, record_trace=bool(ex_cfg.record_trace), contact_normals_out=normals_out)

    mu_t = soft_contact_torsion_mm(hand.friction, hand.torsional_patch_radius_mm)
    centroid = np.asarray(g.centroid, float)
    eps3 = ferrari_canny_epsilon(contacts, -normals_out, hand.friction, mu_t, centroid_mm=centroid)
    eps2 = ferrari_canny_epsilon(contacts, -normals_out, hand.friction, planar=True, centroid_mm=centroid)

    out = res.to_dict()
    held = bool(res.success)
    rejected = reject and res.collision_on_descent
    if rejected:
        out["success"] = False
        out["reason"] = (f"rejected: the approach collided ({'; '.join(res.collision_detail)}); "
                         f"physics: {res.reason}")
    out.update(
        simulated=True, held=held, reject_colliding=reject, rejected_for_collision=bool(rejected),
        friction=float(hand.friction),
        ferrari_canny_eps=float(eps3),
        ferrari_canny_model=(f"3-D soft finger: L1 grasp wrench space, 8-edge inscribed Coulomb "
                             f"cones (mu={hand.friction:g}), torsion ±{mu_t:.3f} mm·f_n "
                             f"((3π/16)·mu·a, a={hand.torsional_patch_radius_mm:g} mm); torques "
                             "about the hull centroid / the farthest contact; hull inward normals"),
        ferrari_canny_eps_2d=float(eps2),
        contact_normals_out=normals_out.tolist(),
        contact_model={"cone": hand.cone, "condim": int(hand.condim), "impratio": float(hand.impratio),
                       "noslip_iterations": int(hand.noslip_iterations),
                       "solref": [float(hand.solref_timeconst_s), float(hand.solref_dampratio)],
                       "timestep_s": float(hand.timestep_s), "grip_force_n": float(hand.grip_force_n),
                       "tip_radius_mm": float(hand.tip_radius_mm)},
    )
    if res.trace is not None:
        local = np.asarray(obj.polygon, float) - np.asarray(Polygon(obj.polygon).centroid.coords[0])
        rec.trace3d(_trace_frames(res), object_section_mm=local, object_height_mm=float(obj.height_mm),
                    tip_radius_mm=hand.tip_radius_mm, force_scale_mm_per_n=FORCE_ARROW_MM_PER_N)
    rec.text(f"execute (mujoco, μ_f={hand.friction:g}): "
             f"{'success' if out['success'] else 'failure'}: {out['reason']}",
             "INFO" if out["success"] else "WARN")
    return out
