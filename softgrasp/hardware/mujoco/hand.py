"""Physics execution of a planned two-finger grasp in MuJoCo (step 8, "execute").

The scene is built with MuJoCo's model-building API (:class:`mujoco.MjSpec`), never
from an XML template: a table, the object as the true prism (its cross-section
extruded into a mesh, its mass from a density; an object that is not a prism as its
convex pieces, ``solids_mm``) and a hand of two fingers with round
soft tips carried by an actuated wrist. The hand then runs the paper's sequence: above
the centroid → open wider than d → descend to the grasp plane with the closing
direction along the planned line → close with a force limit → lift → hold, and the
result says whether the object was lifted and held.

Frames and units
----------------
- Inputs and outputs are in the world frame of docs/frames.md: millimetres, x east,
  y north, z up, table top at z = 0; angles in degrees.
- Inside MuJoCo everything is SI (metres, kilograms, seconds, newtons): MuJoCo's
  default solver tolerances and contact softness assume SI magnitudes, so the
  conversion happens once, at the boundary (``_MM``).
- The hand frame (body ``wrist``): origin in the grasp plane between the two
  fingertip centres, x along the closing line (from contact 1 to contact 2), z up.

Contact model (docs/physics.md, measured in a MuJoCo 4.0.1 prototype)
------------------------------------------------------------------
Elliptic friction cones, ``condim`` 4 (torsional friction: a soft tip's contact patch
resists spin about the normal) and ``impratio`` 10 (reduces the creep of MuJoCo's soft
constraints, which otherwise lets a friction-held grasp slide at any μ). Measured
here: impratio 10 alone still leaves a *torsional* creep that turns the face–face
grasp about its closing line by ~9° a second at every μ, so ``noslip_iterations`` (10)
is on by default; with it the face–face grasp of the 67 mm triangle holds exactly from
μ = tan 22.5° (0.41–0.42) and the vertex–face grasp from μ = weight/(2·grip) (0.05–0.06),
the Coulomb limits. The wrist is driven through joints and position actuators, not
mocap: mocap motion carries no velocity into the contact, so it cannot lift an object
by friction.

MuJoCo's warning handler is process-wide: :func:`simulate_grasp` swaps it for the
duration of a run, so run simulations in separate processes, not threads.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import mujoco
import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from softgrasp.errors import ConfigError, StageError
from softgrasp.grasp_quality import DEFAULT_PATCH_RADIUS_MM, soft_contact_torsion_mm
from softgrasp.hardware.mujoco import world
from softgrasp.objects import CONTACT_TOL_MM, convex_pieces

__all__ = [
    "MujocoHandConfig",
    "GraspExecution",
    "TraceFrame",
    "ContactSample",
    "simulate_grasp",
    "soft_contact_torsion_mm",
    "tip_centres_mm",
]

_MM = 1e-3  # metres per millimetre

# Hand build (not physics knobs a user tunes, so not in the config). Masses are
# plausible for a light gripper; the hand is gravity-compensated, so they only set the
# inertia the position servos have to move.
_TIP_MASS_KG = 0.02
_LINK_MASS_KG = 0.02
_PALM_MASS_KG = 0.3
_LINK_RADIUS_FRAC = 0.45  # finger link radius / tip radius: < 1 so a vertical face
#                           touched by the tip is never touched by the link above it
_PALM_HALF_THICK_MM = 5.0
_PALM_HALF_WIDTH_MM = 12.0

_ARM_ARMATURE = 0.01  # kg (slides) / kg·m² (yaw): reflected motor inertia of the arm
_FINGER_ARMATURE = 0.05  # kg: reflected inertia of the finger drive (a geared motor)

# Servo gains. Stiff enough that lifting the object sags the wrist by < 0.1 mm
# (0.15 kg · g / 2e4 N/m). The position gain is integrated explicitly (implicitfast
# treats only the damping implicitly), so every gain is capped at ω·dt ≤ 0.6 for the
# inertia it drives: a larger timestep gives softer servos instead of a blow-up.
_KP_XYZ = 2.0e4  # N/m
_KP_YAW = 50.0  # N·m/rad
_OMEGA_DT_MAX = 0.6
_GRIP_LAG_MM = 5.0  # the closing servo saturates at grip_force_n after this much lag
_GRIP_SQUEEZE_MM = 12.0  # closing target goes this far past the planned contacts, per
#                         finger, before it steps on to the saturating target
_CLOSE_SPEED_MM_S = 60.0  # per finger: a gentle touch (a real gripper closes this slow)

#: the sequence's phases besides close and hold (settle 0.15, open 0.2, align 0.3, descend 0.6,
#: grip 0.3, lift 0.6 s: see _phases)
_FIXED_PHASES_S = 2.15
#: the physics' step budget: (sequence + hold_s) / timestep_s.  A step with the fingers on the
#: object (elliptic cones, noslip) costs ~1 ms here (a 30 s hold, 16 000 steps, took 25 s), so
#: 20 000 steps is ~20-30 s of a run's 60 s; the default is ~1 800 (1 s hold, 2 ms steps)
MAX_STEPS = 20_000
#: object densities of real solids, kg/m³: aerogel (~0.16) to osmium (22 590); below ~1e-6 kg
#: MuJoCo refuses the body ("mass and inertia ... larger than mjMINVAL")
DENSITY_RANGE = (0.1, 25_000.0)
#: the smallest fingertip, mm (a soft gel tip; MuJoCo needs the tip's inertia above mjMINVAL)
TIP_RADIUS_MIN_MM = 1.0
#: the longest move of a fixed-duration phase (lift, clearance over the object's top), mm
TRAVEL_MAX_MM = 1000.0
#: noslip passes a step: 10 remove the creep (§7); MuJoCo's main solver defaults to 100 iterations
NOSLIP_MAX = 100

_WARNINGS_FATAL = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_INERTIA,
)
#: MuJoCo's arena (contacts and constraints) overflowed: data.warning[w].number counts it
_WARNINGS_ARENA = (mujoco.mjtWarning.mjWARN_CONTACTFULL, mujoco.mjtWarning.mjWARN_CNSTRFULL)


@dataclass
class MujocoHandConfig:
    """Physics and hand parameters of the MuJoCo execution (config group ``execute``).

    Lengths in mm, forces in N, times in s, density in kg/m³, angles in degrees.
    """

    friction: float = 1.0
    """μ_f, sliding friction between fingertip and object (dimensionless)."""
    tip_radius_mm: float = 9.0
    """Radius of each spherical soft fingertip."""
    grip_force_n: float = 15.0
    """Force limit of the closing actuator: the normal load each finger applies."""
    solref_timeconst_s: float = 0.01
    """Fingertip contact softness (MuJoCo solref time constant). §7: 0.01–0.02 holds a
    15 N grip on an edge, 0.03 is so soft the tip sinks ~ a tip radius and fails."""
    solref_dampratio: float = 1.0
    """Fingertip contact damping ratio (MuJoCo solref[1]); 1 = critically damped."""
    condim: int = 4
    """Contact dimensionality: 4 adds torsional friction (soft finger), 6 adds rolling."""
    impratio: float = 10.0
    """Friction-to-normal impedance ratio; ≥ 10 suppresses frictional creep (§7)."""
    cone: Literal["elliptic", "pyramidal"] = "elliptic"
    """Friction cone model; §7: pyramidal makes the face–face grasp fail at every μ."""
    noslip_iterations: int = 10
    """MuJoCo noslip post-processing iterations (0 = off). On by default: MuJoCo's
    soft friction lets a held object creep at a rate set by the regulariser, not by μ.
    With impratio 10 alone, torsional creep turns the face–face grasp ~13° about the
    closing line in a 1 s hold at every μ (51° in 3 s), though the load is < 10 % of
    the torsional friction limit; noslip removes that creep and leaves Coulomb
    friction (tests/hardware/test_mujoco_hand.py shows both)."""
    timestep_s: float = 0.002
    """Integration step, in (0, 0.005] s; with ``hold_s`` within the step budget
    (:data:`MAX_STEPS`: (2.15 s + close + hold_s) / timestep_s ≤ 20 000)."""
    density_kg_m3: float = 500.0
    """Object density, in [0.1, 25 000] kg/m³ (real solids). 500 kg/m³ is dry softwood or a dense foam block: the 67 mm
    triangular prism then weighs 0.155 kg, so weight/(2·grip) = 0.05, the §7 prototype's
    low-friction limit of the vertex grasp; a solid plastic (1200) would triple it."""
    torsional_patch_radius_mm: float = DEFAULT_PATCH_RADIUS_MM
    """Contact patch radius of the soft tip for torsional friction (see
    :func:`soft_contact_torsion_mm`); about what a 9 mm gel tip shows under 15 N."""
    table_friction: float = 0.5
    """Friction between the object and the table (wood on wood)."""
    open_margin_mm: float = 15.0
    """Each finger opens this far beyond its planned contact: aperture = d + 2·margin."""
    lift_mm: float = 50.0
    """How far the wrist lifts after closing."""
    hold_s: float = 1.0
    """How long the lifted object is held before success is judged; within the step budget
    (:data:`MAX_STEPS`), ~37 s at the default 2 ms step."""
    clearance_mm: float = 30.0
    """Fingertips hover this far above the object's top before descending."""
    max_aperture_mm: float = 150.0
    """Largest gap between the fingertip surfaces the hand can open to."""
    finger_length_mm: float = 120.0
    """Tip centre to palm underside; the palm must clear the object's top."""
    max_slip_mm: float = 5.0
    """Success: the object moves less than this relative to the fingers."""
    max_rotation_deg: float = 10.0
    """Success: the object turns less than this relative to the fingers."""
    vertex_tol_mm: float = 0.5
    """A contact this close to a polygon vertex counts as a vertex contact."""
    contact_tol_mm: float = 1.0
    """A planned contact must lie this close to the object's boundary when its normal
    is taken from the cross-section."""

    def duration_s(self) -> float:
        """The simulated sequence's length, s: the fixed phases, the close and the hold."""
        return _FIXED_PHASES_S + (self.open_margin_mm + _GRIP_SQUEEZE_MM) / _CLOSE_SPEED_MM_S + self.hold_s

    def steps(self) -> float:
        """Physics steps the sequence takes (checked against :data:`MAX_STEPS`)."""
        n = self.duration_s() / self.timestep_s
        return math.ceil(n) if n < 1e15 else n

    def validate(self) -> "MujocoHandConfig":
        """Raise :class:`ConfigError` (key ``execute.<field>``) on an unusable value."""

        def need(ok: bool, key: str, msg: str) -> None:
            if not ok:
                raise ConfigError(f"execute.{key}", msg)

        for name in (
            "friction", "tip_radius_mm", "grip_force_n", "solref_timeconst_s",
            "solref_dampratio", "impratio", "timestep_s", "density_kg_m3",
            "torsional_patch_radius_mm", "table_friction", "open_margin_mm", "lift_mm",
            "hold_s", "clearance_mm", "max_aperture_mm", "finger_length_mm",
            "max_slip_mm", "max_rotation_deg", "vertex_tol_mm", "contact_tol_mm",
        ):
            v = getattr(self, name)
            need(isinstance(v, (int, float)) and math.isfinite(v), name,
                 f"must be a finite number, got {v!r}")
        need(self.friction > 0, "friction",
             f"μ_f must be > 0 (a frictionless finger cannot lift anything), got {self.friction}")
        # a 0.02 kg tip sphere's inertia 0.4·m·r² must exceed MuJoCo's mjMINVAL (1e-15): r > ~1e-4 mm;
        # a gel fingertip under 1 mm is no soft finger (tip_radius_mm=1e-9 was MuJoCo's build error)
        need(self.tip_radius_mm >= TIP_RADIUS_MIN_MM, "tip_radius_mm",
             f"must be >= {TIP_RADIUS_MIN_MM:g} mm, got {self.tip_radius_mm}")
        need(self.grip_force_n > 0, "grip_force_n", f"must be > 0, got {self.grip_force_n}")
        # Above 5 ms the capped servos get too soft to track the sequence.
        need(0 < self.timestep_s <= 0.005, "timestep_s",
             f"must be in (0, 0.005] s, got {self.timestep_s}")
        # MuJoCo's soft contacts are only resolved if the constraint time constant spans
        # at least two steps; below that it silently clamps and the tips go stiff/unstable.
        need(self.solref_timeconst_s >= 2 * self.timestep_s, "solref_timeconst_s",
             f"must be ≥ 2 × timestep_s = {2 * self.timestep_s:g} s, got {self.solref_timeconst_s}")
        need(self.solref_dampratio > 0, "solref_dampratio",
             f"must be > 0, got {self.solref_dampratio}")
        need(self.condim in (1, 3, 4, 6), "condim",
             f"must be one of 1, 3, 4, 6 (MuJoCo contact dimensionality), got {self.condim}")
        need(self.impratio >= 1, "impratio", f"must be ≥ 1, got {self.impratio}")
        need(self.cone in ("elliptic", "pyramidal"), "cone",
             f"must be 'elliptic' or 'pyramidal', got {self.cone!r}")
        # each noslip iteration is a pass over the contacts in every step: 10 removes the creep
        # (§7), MuJoCo's own solver defaults to 100 iterations; 1e9 would never finish a step
        need(isinstance(self.noslip_iterations, int) and 0 <= self.noslip_iterations <= NOSLIP_MAX,
             "noslip_iterations", f"must be an integer in [0, {NOSLIP_MAX}], got {self.noslip_iterations!r}")
        lo, hi = DENSITY_RANGE
        need(lo <= self.density_kg_m3 <= hi, "density_kg_m3",
             f"must lie in [{lo:g}, {hi:g}] kg/m³ (real solids, aerogel to osmium), got {self.density_kg_m3:g}")
        need(self.torsional_patch_radius_mm >= 0, "torsional_patch_radius_mm",
             f"must be ≥ 0, got {self.torsional_patch_radius_mm}")
        need(self.table_friction > 0, "table_friction", f"must be > 0, got {self.table_friction}")
        need(self.open_margin_mm > 0, "open_margin_mm", f"must be > 0, got {self.open_margin_mm}")
        need(self.lift_mm > self.max_slip_mm, "lift_mm",
             f"must exceed max_slip_mm = {self.max_slip_mm} (else a dropped object "
             f"passes), got {self.lift_mm}")
        need(self.hold_s >= 0, "hold_s", f"must be ≥ 0, got {self.hold_s}")
        steps = self.steps()
        if steps > MAX_STEPS:
            # blame the key whose default would restore the budget
            close_s = self.duration_s() - self.hold_s - _FIXED_PHASES_S
            if self.duration_s() / 0.002 <= MAX_STEPS:
                key = "timestep_s"
            else:
                key = "hold_s" if self.hold_s >= close_s else "open_margin_mm"
            need(False, key, f"the simulation would take {steps:.3g} steps ((fixed phases {_FIXED_PHASES_S:g} s + close "
                             f"{close_s:.3g} s (execute.open_margin_mm) + hold_s {self.hold_s:g} s) / timestep_s "
                             f"{self.timestep_s:g} s), above the budget of {MAX_STEPS} (~1 ms a step): raise "
                             f"execute.timestep_s or shorten execute.{key if key != 'timestep_s' else 'hold_s'}")
        need(self.clearance_mm > 0, "clearance_mm",
             f"must be > 0, got {self.clearance_mm}")
        # the lift and the descent from above the object are fixed 0.6 s phases (min-jerk: peak
        # speed 1.875 x distance / 0.6 s, 3 m/s for 1 m): farther than TRAVEL_MAX_MM, the servos
        # chase targets no arm follows and the simulation goes unstable
        for key in ("lift_mm", "clearance_mm"):
            need(getattr(self, key) <= TRAVEL_MAX_MM, key,
                 f"must be at most {TRAVEL_MAX_MM:g} mm (a fixed 0.6 s move: 3 m/s at 1 m), got {getattr(self, key):g}")
        need(self.max_aperture_mm > 0, "max_aperture_mm", f"must be > 0, got {self.max_aperture_mm}")
        need(self.finger_length_mm > self.tip_radius_mm, "finger_length_mm",
             f"must exceed tip_radius_mm = {self.tip_radius_mm}, got {self.finger_length_mm}")
        need(self.max_slip_mm > 0, "max_slip_mm", f"must be > 0, got {self.max_slip_mm}")
        need(0 < self.max_rotation_deg < 180, "max_rotation_deg",
             f"must be in (0, 180), got {self.max_rotation_deg}")
        need(self.vertex_tol_mm >= 0, "vertex_tol_mm", f"must be ≥ 0, got {self.vertex_tol_mm}")
        need(self.contact_tol_mm > 0, "contact_tol_mm", f"must be > 0, got {self.contact_tol_mm}")
        return self


@dataclass
class ContactSample:
    """One fingertip/link–object or hand–table contact at a trace instant (world frame)."""

    pos_mm: np.ndarray
    """(3,) contact point, mm."""
    normal: np.ndarray
    """(3,) unit contact normal, pointing from ``geom1`` to ``geom2``."""
    force_n: np.ndarray
    """(3,) contact force on ``geom2`` in the world frame, N."""
    geom1: str
    geom2: str


@dataclass
class TraceFrame:
    """One ~50 Hz sample of the simulation for 3-D logging (world frame, mm)."""

    t_s: float
    phase: str
    object_pos_mm: np.ndarray
    """(3,) object body origin: the cross-section centroid at table height, mm."""
    object_quat_wxyz: np.ndarray
    """(4,) object orientation, scalar first."""
    tip_pos_mm: np.ndarray
    """(2, 3) fingertip sphere centres, mm."""
    wrist_pos_mm: np.ndarray
    """(3,) hand-frame origin, mm."""
    wrist_yaw_deg: float
    contacts: list[ContactSample] = field(default_factory=list)


@dataclass
class GraspExecution:
    """Outcome of one simulated grasp. Lengths in mm, forces in N, angles in degrees."""

    success: bool
    """Lifted and held: rose with the hand, turned and slipped less than the limits."""
    reason: str
    """Why it failed (or, on success, the numbers that passed)."""
    lift_mm: float
    """Rise of the object's grasp-plane centroid from its rest height, end of hold."""
    slip_mm: float
    """Largest displacement of that point relative to the hand during lift and hold."""
    rotation_deg: float
    """Largest rotation of the object relative to the hand during lift and hold."""
    peak_contact_force_n: list[float]
    """Peak total normal force on each finger (tip and link) over close, lift and hold."""
    collision_on_descent: bool
    """A hand geom touched the object or the table before the close phase."""
    collision_detail: list[str]
    """One line per first touch (phase, time, geoms, point) before the close phase."""
    aperture_mm: float
    """Gap between the fingertip surfaces when open, along the closing line."""
    d_mm: float
    """Planned contact distance |c2 − c1|."""
    closed_gap_mm: float
    """Gap between the fingertip surfaces after closing (before the lift)."""
    finger_offset_mm: float
    """Lateral offset between the two fingers' closing paths (0 for a parallel jaw);
    needed when the two face normals are not symmetric about the closing line."""
    max_penetration_mm: float
    """Deepest fingertip–object penetration (soft-contact sink) seen."""
    object_mass_kg: float
    sim_time_s: float
    wall_time_ms: float
    trace: list[TraceFrame] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe values (plain floats, bools, strings, lists), without the trace."""
        out: dict[str, Any] = {}
        # field by field: asdict(self) deep-copied the whole trace (hundreds of frames) to throw it away
        for k, v in ((f.name, getattr(self, f.name)) for f in fields(self) if f.name != "trace"):
            if isinstance(v, (bool, np.bool_)):
                out[k] = bool(v)
            elif isinstance(v, (float, int, np.floating, np.integer)):
                out[k] = float(v) if math.isfinite(float(v)) else None
            elif isinstance(v, list):
                out[k] = [float(x) if isinstance(x, (float, np.floating)) else x for x in v]
            else:
                out[k] = v
        return out


# --------------------------------------------------------------------------- geometry


def _as_polygon(cross_section_mm: np.ndarray) -> Polygon:
    cs = np.asarray(cross_section_mm, dtype=float)
    if cs.ndim != 2 or cs.shape[1] != 2 or cs.shape[0] < 3:
        raise StageError("execute", f"cross_section_mm must be a (K≥3, 2) array, got shape {cs.shape}")
    if not np.all(np.isfinite(cs)):
        raise StageError("execute", "cross_section_mm holds a non-finite coordinate")
    poly = Polygon(cs)
    if not poly.is_valid or poly.area <= 0:
        raise StageError("execute", "cross_section_mm is not a valid simple polygon "
                         f"({shapely.is_valid_reason(poly)})")
    # CCW is the convention (docs/formats.md); tolerate a CW input rather than mirror the mesh.
    return orient(poly, 1.0)


def _ring(poly: Polygon) -> np.ndarray:
    """Exterior vertices, CCW, without the closing duplicate, collinear points dropped."""
    pts = np.asarray(poly.exterior.coords)[:-1]
    keep = []
    n = len(pts)
    for i in range(n):
        a, b, c = pts[i - 1], pts[i], pts[(i + 1) % n]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if abs(cross) > 1e-9 * max(1.0, np.linalg.norm(c - a)) ** 2:
            keep.append(i)
    return pts[keep]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _outward_normals(ring: np.ndarray) -> np.ndarray:
    """Outward unit normal of edge i (from vertex i to i+1) of a CCW ring."""
    e = np.roll(ring, -1, axis=0) - ring
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _angle_in_arc(a: float, lo: float, hi: float) -> bool:
    """Is angle a within the CCW arc from lo to hi (radians)?"""
    span = (hi - lo) % (2 * math.pi)
    return (a - lo) % (2 * math.pi) <= span + 1e-12


def _contact_normal(ring: np.ndarray, c: np.ndarray, out_dir: np.ndarray,
                    cfg: MujocoHandConfig, which: str) -> np.ndarray:
    """Outward unit normal the fingertip must press along to touch the boundary at c.

    On a face it is the face normal. At a vertex (within ``vertex_tol_mm``) the normal
    is an interval spanned by the two adjacent face normals; a sphere whose centre sits
    at c + r·n touches c for any n in it, so we use the closing-line direction
    ``out_dir`` (docs/method.md step 7: a soft finger envelops the edge) clamped into it.
    """
    normals = _outward_normals(ring)
    k = len(ring)
    dv = np.linalg.norm(ring - c, axis=1)
    iv = int(np.argmin(dv))
    if dv[iv] <= cfg.vertex_tol_mm:
        n_prev, n_next = normals[iv - 1], normals[iv]  # edges (iv-1 → iv) and (iv → iv+1)
        lo, hi = math.atan2(n_prev[1], n_prev[0]), math.atan2(n_next[1], n_next[0])
        a = math.atan2(out_dir[1], out_dir[0])
        if _angle_in_arc(a, lo, hi) and (hi - lo) % (2 * math.pi) < math.pi:
            return _unit(out_dir)
        # Outside the cone (or a reflex vertex): the tip would touch a face first;
        # press along the closer face normal so the contact is still at c.
        return n_prev if np.dot(n_prev, out_dir) >= np.dot(n_next, out_dir) else n_next
    # Nearest edge by point–segment distance.
    best, best_d = 0, math.inf
    for i in range(k):
        p, q = ring[i], ring[(i + 1) % k]
        t = np.clip(np.dot(c - p, q - p) / np.dot(q - p, q - p), 0.0, 1.0)
        d = float(np.linalg.norm(p + t * (q - p) - c))
        if d < best_d:
            best, best_d = i, d
    if best_d > cfg.contact_tol_mm:
        raise StageError("execute", f"planned contact {which} = ({c[0]:.2f}, {c[1]:.2f}) mm lies "
                         f"{best_d:.2f} mm from the object's boundary (tolerance "
                         f"{cfg.contact_tol_mm} mm): pass the planner's normals as "
                         "contact_normals_out")
    return normals[best]


def tip_centres_mm(contacts_mm: np.ndarray, normals_out: np.ndarray,
                   tip_radius_mm: float) -> np.ndarray:
    """Fingertip sphere centres (2, 2) in mm that put the *contact points* on the plan.

    A sphere touching a surface has its centre one radius out along the surface's
    outward normal from the contact point (docs/physics.md), so t_i = c_i + r·n_i.
    """
    return np.asarray(contacts_mm, float) + tip_radius_mm * np.asarray(normals_out, float)


# ------------------------------------------------------------------------ scene build


@dataclass
class _Plan:
    centroid: np.ndarray  # (2,) mm
    u: np.ndarray  # (2,) closing direction, contact 1 → contact 2
    v: np.ndarray  # (2,) lateral, u rotated +90°
    origin: np.ndarray  # (2,) hand origin in the grasp plane, mm
    yaw: float  # rad
    half_span_mm: float  # D/2: axial distance hand origin → each planned tip centre
    lateral_mm: tuple[float, float]  # each finger's lateral offset in the hand frame
    d_mm: float
    aperture_mm: float


def _plan(poly: Polygon, contacts: np.ndarray, normals: np.ndarray | None,
          cfg: MujocoHandConfig) -> _Plan:
    c1, c2 = contacts
    d = float(np.linalg.norm(c2 - c1))
    if d < 1e-6:
        raise StageError("execute", "the two planned contacts coincide")
    u = (c2 - c1) / d
    v = np.array([-u[1], u[0]])
    if normals is None:
        ring = _ring(poly)
        n1 = _contact_normal(ring, c1, -u, cfg, "c1")
        n2 = _contact_normal(ring, c2, u, cfg, "c2")
    else:
        n1, n2 = _unit(normals[0]), _unit(normals[1])
    # Each finger closes along ±u; it can only press on a surface that faces it.
    for name, n, s in (("c1", n1, -1.0), ("c2", n2, 1.0)):
        if s * float(np.dot(n, u)) < 0.1:
            raise StageError("execute", f"the surface at {name} is (nearly) parallel to or facing "
                             f"away from the closing line (angle {math.degrees(math.acos(np.clip(s * np.dot(n, u), -1, 1))):.1f}° "
                             "from it): a finger closing along the line cannot press on it")
    t1, t2 = tip_centres_mm(contacts, np.stack([n1, n2]), cfg.tip_radius_mm)
    a1, a2 = float(t1 @ u), float(t2 @ u)
    e1, e2 = float(t1 @ v), float(t2 @ v)
    span = a2 - a1
    r = cfg.tip_radius_mm
    if span <= 2 * r:
        raise StageError("execute", f"the planned tip centres are {span:.1f} mm apart along the "
                         f"closing line, less than two tip radii ({2 * r} mm): the tips would overlap")
    aperture = span - 2 * r + 2 * cfg.open_margin_mm
    if aperture > cfg.max_aperture_mm:
        raise StageError("execute", f"the grasp needs an aperture of {aperture:.1f} mm "
                         f"(d = {d:.1f} mm + 2 × open_margin {cfg.open_margin_mm} mm), more than "
                         f"the hand's max_aperture_mm = {cfg.max_aperture_mm}")
    em = 0.5 * (e1 + e2)
    origin = 0.5 * (a1 + a2) * u + em * v
    cen = np.asarray(poly.centroid.coords[0])
    return _Plan(centroid=cen, u=u, v=v, origin=origin, yaw=math.atan2(u[1], u[0]),
                 half_span_mm=0.5 * span, lateral_mm=(e1 - em, e2 - em), d_mm=d,
                 aperture_mm=aperture)


def grip_kp(cfg: MujocoHandConfig) -> float:
    """Position gain (N/m) of the closing servo on the aperture tendon (q1 + q2).

    grip_force_n / 5 mm, so the force limit is reached after a few mm of lag, capped at
    ω·dt ≤ 0.6 for stability. Each finger moves at half the tendon's rate, so the tendon
    sees an inertia of 2 · (m_f + armature) / 4 = (m_f + armature) / 2.
    """
    m_tendon = 0.5 * (_TIP_MASS_KG + _LINK_MASS_KG + _FINGER_ARMATURE)
    return min(cfg.grip_force_n / (_GRIP_LAG_MM * _MM),
               m_tendon * (_OMEGA_DT_MAX / cfg.timestep_s) ** 2)


def _build(poly: Polygon, height_mm: float, plan: _Plan, cfg: MujocoHandConfig,
           solids_mm: list[np.ndarray] | None = None) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.modelname = "softgrasp_execute"
    opt = spec.option
    opt.timestep = cfg.timestep_s
    opt.cone = (mujoco.mjtCone.mjCONE_ELLIPTIC if cfg.cone == "elliptic"
                else mujoco.mjtCone.mjCONE_PYRAMIDAL)
    opt.impratio = cfg.impratio
    opt.noslip_iterations = cfg.noslip_iterations
    # implicitfast integrates the servos' velocity gains implicitly: stiff wrist servos
    # stay stable at 2 ms without shrinking the step.
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON

    w2 = (_OMEGA_DT_MAX / cfg.timestep_s) ** 2  # largest stable ω² for the explicit gain
    m_finger = _TIP_MASS_KG + _LINK_MASS_KG
    m_hand = _PALM_MASS_KG + 2 * m_finger

    wb = spec.worldbody
    # --- the table and the true prism, body frame at the section centroid on the table: the
    # same builder as the MuJoCo camera's world (softgrasp/hardware/mujoco/world.py)
    world.add_table(spec, cfg.table_friction)
    if solids_mm is None:
        world.add_object(spec, convex_pieces(_ring(poly), CONTACT_TOL_MM), height_mm, plan.centroid,
                         density=cfg.density_kg_m3, friction=cfg.table_friction)
    else:  # not a prism: its true convex pieces, the body frame at the grasp slice's centroid on the table
        world.add_solid_object(spec, solids_mm, plan.centroid, density=cfg.density_kg_m3, friction=cfg.table_friction)

    # --- hand: wrist with x, y, z slides and a yaw hinge, each with a position servo.
    wrist = wb.add_body(name="wrist", gravcomp=1.0)
    for name, jtype, axis in (("arm_x", mujoco.mjtJoint.mjJNT_SLIDE, [1, 0, 0]),
                              ("arm_y", mujoco.mjtJoint.mjJNT_SLIDE, [0, 1, 0]),
                              ("arm_z", mujoco.mjtJoint.mjJNT_SLIDE, [0, 0, 1]),
                              ("arm_yaw", mujoco.mjtJoint.mjJNT_HINGE, [0, 0, 1])):
        wrist.add_joint(name=name, type=jtype, axis=axis, armature=_ARM_ARMATURE)
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        if name == "arm_yaw":  # hand inertia about z is tiny next to the armature
            kp = min(_KP_YAW, _ARM_ARMATURE * w2)
        else:
            kp = min(_KP_XYZ, (m_hand + _ARM_ARMATURE) * w2)
        act.set_to_position(kp=kp, dampratio=1.0)
    r = cfg.tip_radius_mm
    lf = cfg.finger_length_mm
    half_palm = plan.half_span_mm + cfg.open_margin_mm + r + 5.0
    wrist.add_geom(name="palm", type=mujoco.mjtGeom.mjGEOM_BOX,
                   pos=[0, 0, (lf + _PALM_HALF_THICK_MM) * _MM],
                   size=[half_palm * _MM, _PALM_HALF_WIDTH_MM * _MM, _PALM_HALF_THICK_MM * _MM],
                   mass=_PALM_MASS_KG, rgba=[0.3, 0.3, 0.35, 1])

    mu_t = soft_contact_torsion_mm(cfg.friction, cfg.torsional_patch_radius_mm) * _MM
    solref = [cfg.solref_timeconst_s, cfg.solref_dampratio]
    travel_max = cfg.open_margin_mm + plan.half_span_mm - r - 0.5  # tips never meet
    for k, sign in ((1, 1.0), (2, -1.0)):
        # Finger k sits open: margin beyond its planned tip centre, closes along sign·x.
        x0 = -sign * (plan.half_span_mm + cfg.open_margin_mm)
        f = wrist.add_body(name=f"finger{k}", pos=[x0 * _MM, plan.lateral_mm[k - 1] * _MM, 0.0],
                           gravcomp=1.0)
        f.add_joint(name=f"finger{k}_slide", type=mujoco.mjtJoint.mjJNT_SLIDE,
                    axis=[sign, 0, 0], range=[0.0, travel_max * _MM],
                    limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=0.5,
                    armature=_FINGER_ARMATURE)
        common = dict(friction=[cfg.friction, mu_t, 0.0], condim=cfg.condim, solref=solref,
                      priority=1)
        f.add_geom(name=f"tip{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r * _MM, 0, 0],
                   mass=_TIP_MASS_KG, rgba=[0.2, 0.5, 0.9, 1], **common)
        f.add_geom(name=f"link{k}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                   fromto=[0, 0, 0, 0, 0, lf * _MM],
                   size=[_LINK_RADIUS_FRAC * r * _MM, 0, 0], mass=_LINK_MASS_KG,
                   rgba=[0.4, 0.4, 0.45, 1], **common)
    spec.add_exclude(bodyname1="finger1", bodyname2="finger2")
    # One closing actuator on the sum of the two finger travels: a position servo whose
    # force limit is the grip force, so each finger pushes with exactly grip_force_n once
    # the servo saturates (tendon moment arm 1 on each joint). The joint equality keeps
    # the jaws symmetric about the wrist, like a rack-and-pinion parallel gripper.
    ten = spec.add_tendon(name="aperture")
    ten.wrap_joint("finger1_slide", 1.0)
    ten.wrap_joint("finger2_slide", 1.0)
    grip = spec.add_actuator(name="grip", target="aperture", trntype=mujoco.mjtTrn.mjTRN_TENDON)
    grip.set_to_position(kp=grip_kp(cfg), dampratio=1.0)
    grip.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    grip.forcerange = [-cfg.grip_force_n, cfg.grip_force_n]
    spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="finger1_slide", name2="finger2_slide",
                      objtype=mujoco.mjtObj.mjOBJ_JOINT,
                      data=[0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], solref=[max(0.01, 2 * cfg.timestep_s), 1.0])
    return spec


# ------------------------------------------------------------------------ simulation


def _min_jerk(s: float) -> float:
    """Smooth 0→1 profile with zero velocity and acceleration at both ends."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


def _quat_angle_deg(q_rel: np.ndarray) -> float:
    return math.degrees(2 * math.acos(min(1.0, abs(float(q_rel[0])))))


def _check_stable(model: mujoco.MjModel, data: mujoco.MjData, t: float, messages: list[str] | None = None) -> None:
    """Raise StageError if MuJoCo flagged instability or the state is not finite; a full arena
    (too many contacts: an object of many convex pieces) is named as such, not as instability.

    ``t`` is the time the caller expects (MuJoCo resets the data, time included, when
    it detects a bad acceleration, so ``data.time`` itself cannot be trusted then);
    ``messages`` are MuJoCo warning texts caught since the last check.
    """
    hint = ("; try a smaller execute.timestep_s, a larger execute.solref_timeconst_s or execute.solref_dampratio, "
            "a smaller execute.grip_force_n, or check the object's mass (execute.density_kg_m3, object.height_mm)")
    for w in _WARNINGS_ARENA:  # not an instability: too many contacts for MuJoCo's memory
        if data.warning[w].number > 0:
            n_obj = sum(1 for g in range(model.ngeom) if model.geom_bodyid[g] == model.body("object").id)
            raise StageError("execute", f"MuJoCo's arena ({data.narena / 2**20:.0f} MB) is full at t ≈ {t:.3f} s "
                             f"({w.name}, not an instability: {data.ncon} contacts, the object's {n_obj} convex "
                             "pieces on the table): give the object fewer concave vertices (object.vertices_mm; "
                             "a convex section is one piece)")
    for w in _WARNINGS_FATAL:
        if data.warning[w].number > 0:
            raise StageError("execute", f"the simulation became unstable at t ≈ {t:.3f} s "
                             f"(MuJoCo warning {w.name}){hint}")
    if messages:
        raise StageError("execute", f"the simulation became unstable at t ≈ {t:.3f} s "
                         f"(MuJoCo: {messages[0].strip()}){hint}")
    if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
        raise StageError("execute", f"the simulation state became non-finite at t ≈ {t:.3f} s{hint}")


def simulate_grasp(cross_section_mm: np.ndarray, height_mm: float, contacts_mm: np.ndarray,
                   grasp_plane_z_mm: float, cfg: MujocoHandConfig,
                   record_trace: bool = False,
                   contact_normals_out: np.ndarray | None = None,
                   solids_mm: list[np.ndarray] | None = None) -> GraspExecution:
    """Execute a planned two-finger grasp in MuJoCo and judge whether it lifts and holds.

    Args:
        cross_section_mm: (K, 2) CCW polygon of the object's cross-section, world frame,
            mm (a circle comes as a fine polygon). The object is this section extruded
            from the table (z = 0) to ``height_mm``; a non-convex section is split into
            convex pieces (MuJoCo collides meshes as their convex hulls).
        height_mm: prism height, mm.
        contacts_mm: (2, 2) planned contact points c1, c2 in the grasp plane, world mm.
            The closing line runs from c1 to c2.
        grasp_plane_z_mm: height of the grasp plane above the table, mm; the fingertip
            centres close in it.
        cfg: physics and hand parameters (validated here).
        record_trace: keep ~50 Hz frames (object pose, tips, contacts) for 3-D logging.
        contact_normals_out: optional (2, 2) outward unit normals at the contacts from the
            planner (the visual hull's); by default they come from ``cross_section_mm``
            (the face normal, or at a vertex the closing-line direction).
        solids_mm: optional: an object that is not a prism (a frustum, a bottle), as the
            (V_k, 3) vertices (world mm) of each of its convex pieces, whose union is the
            object (:func:`softgrasp.hardware.mujoco.world.convex_vertices` of each
            ``Solid.solids``). MuJoCo then simulates these pieces; ``cross_section_mm`` is the
            object's section at the grasp plane (the hand aims at its centroid, its normals
            are the contacts' default ones, and slip and lift are measured at its centroid in
            the grasp plane) and ``height_mm`` the object's full height (the hover clears it).

    Returns:
        The :class:`GraspExecution`. A failed grasp is a result, not an error.

    Raises:
        ConfigError: a config value is unusable (e.g. ``execute.friction`` ≤ 0).
        StageError: ``('execute', …)`` bad geometry, an aperture the hand cannot reach,
            or an unstable simulation; never a silent success.
    """
    wall0 = time.perf_counter()
    cfg.validate()
    poly, contacts, normals = _checked_inputs(cross_section_mm, height_mm, contacts_mm, grasp_plane_z_mm,
                                              contact_normals_out)
    solids = None if solids_mm is None else _checked_solids(solids_mm)
    plan = _plan(poly, contacts, normals, cfg)
    scene = _Scene.compile(_build(poly, height_mm, plan, cfg, solids))
    p_hover, phases, t_end = _phases(plan, cfg, height_mm, grasp_plane_z_mm)
    scene.start_at(p_hover)
    watch = _Watch(scene, plan, grasp_plane_z_mm * _MM)
    trace: list[TraceFrame] | None = [] if record_trace else None
    _run(scene, phases, t_end, watch, cfg, trace)
    return _judge(scene, watch, plan, cfg, trace, wall0)


def _checked_inputs(cross_section_mm: np.ndarray, height_mm: float, contacts_mm: np.ndarray,
                    grasp_plane_z_mm: float, contact_normals_out: np.ndarray | None
                    ) -> tuple[Polygon, np.ndarray, np.ndarray | None]:
    """The section as a CCW polygon, the contacts and the planner's normals (or None) as
    arrays; StageError on a bad shape, a non-finite value or a grasp plane outside the object."""
    poly = _as_polygon(cross_section_mm)
    contacts = np.asarray(contacts_mm, dtype=float)
    if contacts.shape != (2, 2) or not np.all(np.isfinite(contacts)):
        raise StageError("execute", f"contacts_mm must be a finite (2, 2) array, got shape {contacts.shape}")
    if not (math.isfinite(height_mm) and height_mm > 0):
        raise StageError("execute", f"height_mm must be > 0, got {height_mm}")
    if not (math.isfinite(grasp_plane_z_mm) and 0 < grasp_plane_z_mm < height_mm):
        raise StageError("execute", f"grasp_plane_z_mm = {grasp_plane_z_mm} is not inside the "
                         f"object (0, {height_mm}) mm")
    normals = None
    if contact_normals_out is not None:
        normals = np.asarray(contact_normals_out, dtype=float)
        if normals.shape != (2, 2) or not np.all(np.isfinite(normals)) or \
                np.any(np.linalg.norm(normals, axis=1) < 1e-9):
            raise StageError("execute", "contact_normals_out must be a finite (2, 2) array of "
                             "non-zero vectors")
    return poly, contacts, normals


def _checked_solids(solids_mm) -> list[np.ndarray]:
    """The convex pieces' vertex sets as (V >= 4, 3) finite arrays; StageError otherwise."""
    out = [np.asarray(v, dtype=float) for v in solids_mm]
    if not out:
        raise StageError("execute", "solids_mm is empty: the object needs at least one convex piece")
    for k, v in enumerate(out):
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4 or not np.all(np.isfinite(v)):
            raise StageError("execute", f"solids_mm[{k}] must be a finite (V >= 4, 3) array of vertices in mm, "
                             f"got shape {v.shape}")
    return out


@dataclass
class _Scene:
    """The compiled scene, its state, and the ids of the bodies, geoms and joints the run reads."""

    model: mujoco.MjModel
    data: mujoco.MjData
    obj_bid: int
    wrist_bid: int
    table_g: int
    tip_g: tuple[int, int]
    finger_of: dict[int, int]  # tip and link geom → finger index 0/1
    hand_g: set[int]  # every hand geom: tips, links, palm
    obj_g: set[int]  # the object's convex pieces
    qadr: dict[str, int]  # joint name → its qpos address

    @classmethod
    def compile(cls, spec: mujoco.MjSpec) -> "_Scene":
        """Compile the spec and look up the ids; StageError naming MuJoCo's complaint."""
        try:
            model = spec.compile()
        except Exception as exc:  # MuJoCo's compiler error names the element
            text = " ".join(str(exc).split())
            if "mass and inertia" in text:
                text += (" (the object is too light: execute.density_kg_m3, or the object's size)" if "'object'" in text
                         else " (a part of the hand is too small: execute.tip_radius_mm)")
            raise StageError("execute", f"MuJoCo could not build the scene: {text}") from exc

        def gid(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)

        obj_bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
        finger_of = {gid("tip1"): 0, gid("link1"): 0, gid("tip2"): 1, gid("link2"): 1}
        return cls(
            model=model, data=mujoco.MjData(model), obj_bid=obj_bid,
            wrist_bid=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "wrist"),
            table_g=gid("table"), tip_g=(gid("tip1"), gid("tip2")), finger_of=finger_of,
            hand_g=set(finger_of) | {gid("palm")},
            obj_g={g for g in range(model.ngeom) if model.geom_bodyid[g] == obj_bid},
            qadr={n: model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                  for n in ("arm_x", "arm_y", "arm_z", "arm_yaw", "finger1_slide", "finger2_slide")})

    def geom_name(self, g: int) -> str:
        return mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g)

    def start_at(self, target: np.ndarray) -> None:
        """Reset to the hand at ``target`` [x, y, z, yaw, aperture travel] (SI), servos at rest there."""
        model, data, q = self.model, self.data, self.qadr
        mujoco.mj_resetData(model, data)
        data.qpos[q["arm_x"]], data.qpos[q["arm_y"]] = target[0], target[1]
        data.qpos[q["arm_z"]], data.qpos[q["arm_yaw"]] = target[2], target[3]
        data.qpos[q["finger1_slide"]] = data.qpos[q["finger2_slide"]] = 0.5 * target[4]
        messages: list[str] = []  # MuJoCo's warnings (a full arena already here) go to the error, not stdout
        prev_handler = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(messages.append)
        try:
            mujoco.mj_forward(model, data)
        finally:
            mujoco.set_mju_user_warning(prev_handler)
        _check_stable(model, data, 0.0, messages)

    def aperture_travel(self) -> float:
        """Summed travel of the two fingers from open, m."""
        return self.data.qpos[self.qadr["finger1_slide"]] + self.data.qpos[self.qadr["finger2_slide"]]


@dataclass(frozen=True)
class _Phase:
    """One segment of the sequence: targets go from ``start`` to ``target`` over [t0, t1) s."""

    name: str
    t0: float
    t1: float
    start: np.ndarray  # [x, y, z (tip centre), yaw, aperture travel], SI
    target: np.ndarray


def _phases(plan: _Plan, cfg: MujocoHandConfig, height_mm: float, grasp_plane_z_mm: float
            ) -> tuple[np.ndarray, list[_Phase], float]:
    """The hover pose the run starts from, the phases after it, and the sequence's end time (s).

    Targets are wrist/aperture [x, y, z (tip centre), yaw, travel] in SI, interpolated
    between waypoints: settle → open → align → descend → close → grip → lift → hold.
    """
    r = cfg.tip_radius_mm
    hover_z = (height_mm + cfg.clearance_mm + r) * _MM
    grasp_z = grasp_plane_z_mm * _MM
    cen = plan.centroid * _MM
    org = plan.origin * _MM
    pre = 2 * cfg.open_margin_mm * _MM  # fingers at the planned spacing while hovering
    squeeze = 2 * (cfg.open_margin_mm + _GRIP_SQUEEZE_MM) * _MM
    close_s = (cfg.open_margin_mm + _GRIP_SQUEEZE_MM) / _CLOSE_SPEED_MM_S
    # Then on to a target whose error alone saturates the servo at grip_force_n, so the
    # grip equals the force limit whatever the gain cap (doubled for margin).
    saturate = squeeze + 2 * cfg.grip_force_n / grip_kp(cfg)
    p_hover = np.array([cen[0], cen[1], hover_z, plan.yaw, pre])
    waypoints = [
        ("settle", 0.15, p_hover),
        ("open", 0.2, np.array([cen[0], cen[1], hover_z, plan.yaw, 0.0])),
        ("align", 0.3, np.array([org[0], org[1], hover_z, plan.yaw, 0.0])),
        ("descend", 0.6, np.array([org[0], org[1], grasp_z, plan.yaw, 0.0])),
        ("close", close_s, np.array([org[0], org[1], grasp_z, plan.yaw, squeeze])),
        ("grip", 0.3, np.array([org[0], org[1], grasp_z, plan.yaw, saturate])),
        ("lift", 0.6, np.array([org[0], org[1], grasp_z + cfg.lift_mm * _MM, plan.yaw, saturate])),
        ("hold", cfg.hold_s, np.array([org[0], org[1], grasp_z + cfg.lift_mm * _MM, plan.yaw, saturate])),
    ]
    assert abs(sum(w[1] for w in waypoints) - (cfg.duration_s())) < 1e-9  # the step budget counts these
    phases, t0, prev = [], 0.0, p_hover
    for name, dur, target in waypoints:
        phases.append(_Phase(name, t0, t0 + dur, prev, target))
        t0 += dur
        prev = target
    return p_hover, phases, sum(w[1] for w in waypoints)


# Close at constant speed (a ramp, not min-jerk) so the touch speed is known.
_LINEAR_PHASES = frozenset({"close", "grip"})
_BEFORE_CLOSE = frozenset({"settle", "open", "align", "descend"})
_IN_GRASP = frozenset({"close", "grip", "lift", "hold"})


def _control(phase: _Phase, t: float) -> np.ndarray:
    """The servo targets at time t within ``phase``."""
    s = (t - phase.t0) / max(phase.t1 - phase.t0, 1e-9)
    s = min(max(s, 0.0), 1.0) if phase.name in _LINEAR_PHASES else _min_jerk(s)
    return phase.start + s * (phase.target - phase.start)


class _Watch:
    """What the run measures as it goes: approach collisions, finger forces, tip
    penetration, and the object's slip and turn relative to the hand from the lift on."""

    def __init__(self, scene: _Scene, plan: _Plan, grasp_z: float):
        self.scene, self.plan = scene, plan
        self.grasp_pt_local = np.array([0.0, 0.0, grasp_z])  # object frame: section centroid, grasp plane
        self.z_rest = float(self.obj_grasp_pt()[2])  # re-read once the object has settled, at the close
        self.closing = False
        self.peak = [0.0, 0.0]
        self.max_pen = 0.0
        self.collisions: list[str] = []
        self.seen_pairs: set[tuple[int, int]] = set()
        self.ref_p: np.ndarray | None = None
        self.ref_q: np.ndarray | None = None
        self.slip = self.rot = 0.0
        self.closed_gap = float("nan")
        self._f6 = np.zeros(6)

    def obj_grasp_pt(self) -> np.ndarray:
        """The object's grasp-plane centroid, world frame, m."""
        d, b = self.scene.data, self.scene.obj_bid
        return d.xpos[b] + d.xmat[b].reshape(3, 3) @ self.grasp_pt_local

    def rel_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Object grasp point (mm) and orientation, both in the hand frame."""
        d, w = self.scene.data, self.scene.wrist_bid
        rw = d.xmat[w].reshape(3, 3)
        p = rw.T @ (self.obj_grasp_pt() - d.xpos[w]) / _MM
        q = np.empty(4)
        qw_inv = np.empty(4)
        mujoco.mju_negQuat(qw_inv, d.xquat[w])
        mujoco.mju_mulQuat(q, qw_inv, d.xquat[self.scene.obj_bid])
        return p, q

    def after_step(self, phase: str) -> None:
        """Everything one step shows, in the phase it ran in."""
        if phase == "close" and not self.closing:  # the object has settled on the table
            self.closing = True
            self.z_rest = float(self.obj_grasp_pt()[2])
        self._contacts(phase)
        if phase == "lift" and self.ref_p is None:
            self.ref_p, self.ref_q = self.rel_pose()
            self.closed_gap = self.plan.aperture_mm - self.scene.aperture_travel() / _MM
        if self.ref_p is not None:
            self._track_hold()

    def _contacts(self, phase: str) -> None:
        """First touches of the hand before the close; finger forces and tip sink during the grasp."""
        sc = self.scene
        model, data, hand_g, obj_g = sc.model, sc.data, sc.hand_g, sc.obj_g
        before_close = phase in _BEFORE_CLOSE
        in_grasp = phase in _IN_GRASP
        tot = [0.0, 0.0]  # this step's total normal force on each finger (tip + link)
        for i in range(data.ncon):
            con = data.contact[i]
            g1, g2 = int(con.geom1), int(con.geom2)
            if g1 not in hand_g and g2 not in hand_g:
                continue
            hg, other = (g1, g2) if g1 in hand_g else (g2, g1)
            if before_close and (other in obj_g or other == sc.table_g) and (hg, other) not in self.seen_pairs:
                # Report each hand/obstacle pair once, at its first touch.
                self.seen_pairs.add((hg, other))
                p = con.pos / _MM
                self.collisions.append(
                    f"{phase} t={data.time:.3f} s: {sc.geom_name(hg)} touched {sc.geom_name(other)} at "
                    f"({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) mm")
            if in_grasp and other in obj_g and hg in sc.finger_of:
                mujoco.mj_contactForce(model, data, i, self._f6)
                tot[sc.finger_of[hg]] += float(self._f6[0])
                if hg in sc.tip_g:
                    self.max_pen = max(self.max_pen, -float(con.dist) / _MM)
        self.peak = [max(self.peak[0], tot[0]), max(self.peak[1], tot[1])]

    def _track_hold(self) -> None:
        """The largest slip (mm) and turn (deg) of the object relative to the hand since the lift began."""
        p, q = self.rel_pose()
        self.slip = max(self.slip, float(np.linalg.norm(p - self.ref_p)))
        qd = np.empty(4)
        qinv = np.empty(4)
        mujoco.mju_negQuat(qinv, self.ref_q)
        mujoco.mju_mulQuat(qd, qinv, q)
        self.rot = max(self.rot, _quat_angle_deg(qd))


def _run(scene: _Scene, phases: list[_Phase], t_end: float, watch: _Watch, cfg: MujocoHandConfig,
         trace: list[TraceFrame] | None) -> None:
    """Step the whole sequence, feeding ``watch`` and ``trace``; StageError when it goes unstable.

    MuJoCo reports instability through its warning callback (and otherwise prints to
    stdout and appends to MUJOCO_LOG.TXT in the working directory): the texts are caught
    for the error instead, and whatever handler was installed before is restored.
    """
    model, data = scene.model, scene.data
    n_steps = int(math.ceil(t_end / cfg.timestep_s))
    trace_every = max(1, int(round(0.02 / cfg.timestep_s)))  # ~50 Hz
    wi = 0
    messages: list[str] = []
    prev_handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        for step in range(n_steps):
            t = step * cfg.timestep_s  # not data.time: MuJoCo resets it on a blow-up
            while wi < len(phases) - 1 and t >= phases[wi].t1:
                wi += 1
            phase = phases[wi]
            data.ctrl[:] = _control(phase, t)
            mujoco.mj_step(model, data)
            if messages:  # MuJoCo warned (and may have reset the data): stop now
                _check_stable(model, data, t, messages)
            watch.after_step(phase.name)
            if step % trace_every == 0 or step == n_steps - 1:
                _check_stable(model, data, t, messages)
                if trace is not None:
                    trace.append(_frame(scene, phase.name))
        _check_stable(model, data, t_end, messages)
    finally:
        mujoco.set_mju_user_warning(prev_handler)


def _judge(scene: _Scene, watch: _Watch, plan: _Plan, cfg: MujocoHandConfig,
           trace: list[TraceFrame] | None, wall0: float) -> GraspExecution:
    """Lifted and held? The object must rise with the hand, and slip and turn less than the limits."""
    if watch.max_pen >= cfg.tip_radius_mm:
        # the soft contact lets a tip sink into the object (the gel's deformation: 0.9 mm at the default 15 N,
        # 3.7 mm with solref 0.02); as deep as its own radius, its centre is inside the object and the hold
        # the simulation reports is no grasp (1000 N: 23 mm into a 33 mm prism, "held")
        raise StageError("execute", f"the simulation is not physical: a fingertip sank {watch.max_pen:.1f} mm into the "
                                    f"object, as deep as its own {cfg.tip_radius_mm:g} mm radius or deeper (grip "
                                    f"{cfg.grip_force_n:g} N against the tip softness solref "
                                    f"{cfg.solref_timeconst_s:g} s): try a smaller execute.grip_force_n or "
                                    "execute.solref_timeconst_s")
    lift = float(watch.obj_grasp_pt()[2]) - watch.z_rest
    lift /= _MM
    slip, rot, peak, collisions = watch.slip, watch.rot, watch.peak, watch.collisions
    reasons = []
    if max(peak) <= 0.0:
        reasons.append("the fingers never touched the object while closing")
    if lift < cfg.lift_mm - cfg.max_slip_mm:
        reasons.append(f"object rose {lift:.1f} mm of the hand's {cfg.lift_mm:g} mm")
    if slip >= cfg.max_slip_mm:
        reasons.append(f"object slipped {slip:.1f} mm relative to the fingers (limit {cfg.max_slip_mm:g})")
    if rot >= cfg.max_rotation_deg:
        reasons.append(f"object turned {rot:.1f}° relative to the fingers (limit {cfg.max_rotation_deg:g})")
    success = not reasons
    reason = ("held: " if success else "") + "; ".join(
        reasons or [f"lift {lift:.1f} mm, slip {slip:.2f} mm, rotation {rot:.2f}°"])
    if collisions:
        reason += f"; approach collided ({len(collisions)} contact(s) before closing)"
    return GraspExecution(
        success=success, reason=reason, lift_mm=lift, slip_mm=slip, rotation_deg=rot,
        peak_contact_force_n=[float(peak[0]), float(peak[1])],
        collision_on_descent=bool(collisions), collision_detail=collisions,
        aperture_mm=plan.aperture_mm, d_mm=plan.d_mm, closed_gap_mm=watch.closed_gap,
        finger_offset_mm=abs(plan.lateral_mm[1] - plan.lateral_mm[0]),
        max_penetration_mm=watch.max_pen, object_mass_kg=float(scene.model.body_mass[scene.obj_bid]),
        sim_time_s=float(scene.data.time), wall_time_ms=(time.perf_counter() - wall0) * 1e3, trace=trace)


def _frame(scene: _Scene, phase: str) -> TraceFrame:
    """The trace sample of this instant: poses, tips, and every contact of the hand or the object."""
    model, data, hand_g, obj_g = scene.model, scene.data, scene.hand_g, scene.obj_g
    f6 = np.zeros(6)
    contacts = []
    for i in range(data.ncon):
        con = data.contact[i]
        g1, g2 = int(con.geom1), int(con.geom2)
        if not (g1 in hand_g or g2 in hand_g or g1 in obj_g or g2 in obj_g):
            continue
        mujoco.mj_contactForce(model, data, i, f6)
        frame = con.frame.reshape(3, 3)  # rows: normal, tangent 1, tangent 2 (world)
        contacts.append(ContactSample(
            pos_mm=con.pos / _MM, normal=frame[0].copy(), force_n=frame.T @ f6[:3],
            geom1=scene.geom_name(g1), geom2=scene.geom_name(g2)))
    tip_g = scene.tip_g
    return TraceFrame(
        t_s=float(data.time), phase=phase,
        object_pos_mm=data.xpos[scene.obj_bid] / _MM, object_quat_wxyz=data.xquat[scene.obj_bid].copy(),
        tip_pos_mm=np.stack([data.geom_xpos[tip_g[0]], data.geom_xpos[tip_g[1]]]) / _MM,
        wrist_pos_mm=data.xpos[scene.wrist_bid] / _MM,
        wrist_yaw_deg=math.degrees(float(data.qpos[scene.qadr["arm_yaw"]])), contacts=contacts)
