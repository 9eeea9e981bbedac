"""``execute=mujoco``: run the planned grasp in MuJoCo on the true object.

The stage's keys are :class:`~softgrasp.hardware.mujoco.hand.MujocoHandConfig`'s fields (one
schema, checked by its ``validate``) plus ``record_trace`` and ``reject_colliding``. It

- aims the fingers with the normals the criterion scored at the planned contacts
  (``GraspResult.normals_in``: the contacts lie on the hull the grasp was planned on,
  which is not always the true boundary; at a real vertex the closing-line direction
  clamped into the vertex's normal interval: a soft finger envelops the edge);
- simulates the true object (``truth.polygon`` extruded to ``truth.height_mm``; for a slice of
  an object that is not a prism, ``truth.whole``'s convex polyhedra, ``Solid.solids``, each a
  convex mesh from its vertices) and returns an :class:`~softgrasp.stages.execute.Execution`
  with the trace for the recording and the Ferrari–Canny ε of the planned contacts;
- without a true object (a real rig, a dataset recorded without truth) plans and checks the
  grasp as ``execute=dryrun`` does, and says so in a note.

A collision on the way down is always reported (``collision_on_descent``,
``collision_detail``); with ``reject_colliding`` it also makes the grasp a failure
whatever the physics did afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon

from softgrasp.errors import ConfigError
from softgrasp.grasp_quality import ferrari_canny_epsilon, soft_contact_torsion_mm, torque_scale_mm
from softgrasp.hardware.mujoco.hand import GraspExecution, MujocoHandConfig, simulate_grasp
from softgrasp.hardware.mujoco.world import convex_vertices
from softgrasp.stages.base import RunContext, register
from softgrasp.stages.execute.dryrun import DryRunExecute
from softgrasp.stages.execute.plan import Execution, ExecuteStage

__all__ = ["MujocoExecute"]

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


def _contact_model(hand: MujocoHandConfig) -> dict:
    return {"cone": hand.cone, "condim": int(hand.condim), "impratio": float(hand.impratio),
            "noslip_iterations": int(hand.noslip_iterations),
            "solref": [float(hand.solref_timeconst_s), float(hand.solref_dampratio)],
            "timestep_s": float(hand.timestep_s), "grip_force_n": float(hand.grip_force_n),
            "tip_radius_mm": float(hand.tip_radius_mm)}


@register("execute", "mujoco")
@dataclass
class MujocoExecute(MujocoHandConfig, ExecuteStage):
    """The grasp in MuJoCo: the hand's and the contact's settings are MujocoHandConfig's fields."""

    record_trace: bool = True  # log the simulation to run.rrd on the sim_time timeline
    reject_colliding: bool = False  # a hand/object or hand/table touch before closing fails the grasp

    def __post_init__(self) -> None:
        self.check_geometry()
        try:
            self.validate()
        except ConfigError as e:  # the hand names its keys execute.<field>: the stage's own key
            raise ConfigError(e.key.split(".", 1)[-1], str(e).split(": ", 1)[1]) from None

    def hand(self) -> MujocoHandConfig:
        """The hand's settings alone (what simulate_grasp takes)."""
        from dataclasses import fields

        return MujocoHandConfig(**{f.name: getattr(self, f.name) for f in fields(MujocoHandConfig)})

    def __call__(self, x, ctx: RunContext) -> Execution:
        grasp = self.grasp_of(x)
        truth = ctx.truth
        whole = None if truth is None else truth.whole
        shapeless = whole is not None and not whole.solid.solids
        if truth is None or shapeless:
            # a real rig (or a dataset recorded without truth) gives the shape to find, not one
            # MuJoCo could be handed; a dataset of an object that is not a prism, with its sections
            # but no truth.mesh, knows the shape at its views' heights only: plan and check only
            ctx.note("execute=mujoco needs the object's true shape, which this capture does not know"
                     + (" (the dataset gives its sections at the views' heights but no truth.mesh: "
                        "re-record it with this softgrasp, which writes object.obj)" if shapeless else "")
                     + ": the grasp is planned and checked only, as with execute=dryrun")
            dry = DryRunExecute(tip_radius_mm=self.tip_radius_mm, open_margin_mm=self.open_margin_mm,
                                clearance_mm=self.clearance_mm, lift_mm=self.lift_mm,
                                max_aperture_mm=self.max_aperture_mm)
            ex = dry(grasp, ctx)
            ex.requested_backend = "mujoco"
            return ex
        g = grasp.choice
        plan = grasp.plan_with(self, ctx)
        hand = self.hand()
        contacts = np.asarray(g.contacts, float)
        normals_out = -np.asarray(g.normals_in, float)  # the normals the criterion scored
        # a slice of an object that is not a prism (a frustum, a bottle): MuJoCo gets the whole object, its
        # convex pieces as they are; truth.polygon is then the section at the grasp's height
        solids = None if whole is None else [convex_vertices(p.A, p.b) for p in whole.solid.solids]
        res = simulate_grasp(np.asarray(truth.polygon, float), float(truth.height_mm), contacts, float(ctx.z_mm),
                             hand, record_trace=bool(self.record_trace), contact_normals_out=normals_out,
                             solids_mm=solids)
        mu_t = soft_contact_torsion_mm(hand.friction, hand.torsional_patch_radius_mm)
        centroid = np.asarray(g.centroid, float)
        # one torque scale per object: the hull the grasp was planned on, its largest centroid–vertex distance
        L = torque_scale_mm(grasp.edges.hull.vertices, centroid)
        eps3 = ferrari_canny_epsilon(contacts, -normals_out, hand.friction, mu_t, centroid_mm=centroid,
                                     length_scale_mm=L)
        eps2 = ferrari_canny_epsilon(contacts, -normals_out, hand.friction, planar=True, centroid_mm=centroid,
                                     length_scale_mm=L)
        out = res.to_dict()
        held = bool(res.success)
        rejected = bool(self.reject_colliding) and res.collision_on_descent
        if rejected:
            out["success"] = False
            out["reason"] = (f"rejected: the approach collided ({'; '.join(res.collision_detail)}); "
                             f"physics: {res.reason}")
        out.update(
            simulated=True, held=held, reject_colliding=bool(self.reject_colliding),
            rejected_for_collision=bool(rejected), friction=float(hand.friction),
            ferrari_canny_eps=float(eps3),
            ferrari_canny_model=(f"3-D soft finger: L1 grasp wrench space, exact limit surface "
                                 f"(f_t/mu)^2 + (tau_n/mu_t)^2 <= f_n^2 (mu={hand.friction:g}, "
                                 f"mu_t={mu_t:.3f} mm = (3π/16)·mu·a, a={hand.torsional_patch_radius_mm:g} mm); "
                                 f"torques about the hull centroid / L={L:.3f} mm, the hull's largest "
                                 "centroid-vertex distance; hull inward normals"),
            ferrari_canny_eps_2d=float(eps2),
            contact_normals_out=normals_out.tolist(),
            contact_model=_contact_model(hand),
        )
        if solids is not None:
            out["object_model"] = (f"the true {whole.solid.kind}: {len(solids)} convex piece(s), "
                                   f"{sum(len(v) for v in solids)} vertices, {truth.height_mm:g} mm tall")
            lap = float(getattr(whole.solid, "overlap_mm3", 0.0))
            if lap > 0:  # MuJoCo's mass is the density times each piece's volume: an overlap counts twice
                out["object_model"] += (f"; pairs of its pieces share {lap:.0f} mm³, which the mass counts more than "
                                        f"once (up to {lap * float(hand.density_kg_m3) * 1e-6:.3g} g too heavy)")
        # the recording draws the object as an outline extruded: a prism's only (a non-prism's pose alone)
        local = (np.asarray(truth.polygon, float) - np.asarray(Polygon(truth.polygon).centroid.coords[0])
                 if solids is None else None)
        return Execution(source=grasp, backend="mujoco", plan=plan, outcome=out, tip_radius_mm=hand.tip_radius_mm,
                         trace=_trace_frames(res) if res.trace is not None else None,
                         trace_object_mm=local, trace_height_mm=float(truth.height_mm))
