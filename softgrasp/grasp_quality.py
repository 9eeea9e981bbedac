"""Established grasp-quality measures, to report beside the paper's J (docs/method.md step 7).

:func:`ferrari_canny_epsilon` is the Ferrari–Canny ε (Ferrari & Canny, ICRA 1992): the
radius of the largest origin-centred ball inside the grasp wrench space, here its L1
form — the convex hull of the union of all contacts' unit-normal-force wrenches, i.e.
the wrenches the grasp can resist when the normal forces sum to at most one. ε > 0
exactly when the grasp is in force closure; larger is better.

Units: contacts in mm, forces in units of the total normal force (dimensionless);
torques are divided by a characteristic length L (mm) so force and torque are
commensurate and ε does not change with the object's size or the choice of unit.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

__all__ = ["ferrari_canny_epsilon", "contact_wrenches", "soft_contact_torsion_mm"]

DEFAULT_PATCH_RADIUS_MM = 4.0
"""Contact patch radius of a 9 mm gel fingertip under ~15 N (used when no torsional
coefficient is given)."""


def soft_contact_torsion_mm(mu: float, patch_radius_mm: float = DEFAULT_PATCH_RADIUS_MM) -> float:
    """Torsional friction coefficient of a soft fingertip, in mm (N·mm per N of normal load).

    A circular contact patch of radius a under a Hertzian pressure distribution resists
    spin about its normal up to τ = (3π/16)·μ·a·N (Johnson, *Contact Mechanics*, §7).
    MuJoCo's torsional friction coefficient is exactly this length, so the same number
    feeds the simulation (:mod:`softgrasp.hardware.mujoco.hand`) and ε here.
    """
    return 3.0 * math.pi / 16.0 * mu * patch_radius_mm


def _perp_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents completing the unit normal n (3-D) to a right-handed frame."""
    a = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def _prepare(contacts_mm: np.ndarray, normals_in: np.ndarray, mu: float, planar: bool,
             centroid_mm: np.ndarray | None, length_scale_mm: float | None
             ) -> tuple[np.ndarray, np.ndarray, float]:
    c = np.asarray(contacts_mm, dtype=float)
    n = np.asarray(normals_in, dtype=float)
    if c.ndim != 2 or c.shape[0] < 1 or c.shape[1] not in (2, 3):
        raise ValueError(f"contacts_mm must be an (N, 2) or (N, 3) array, got shape {c.shape}")
    if n.shape != c.shape:
        raise ValueError(f"normals_in must have the shape of contacts_mm {c.shape}, got {n.shape}")
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(n))):
        raise ValueError("contacts_mm and normals_in must be finite")
    if not (math.isfinite(mu) and mu >= 0):
        raise ValueError(f"mu must be a finite number ≥ 0, got {mu}")
    norms = np.linalg.norm(n, axis=1)
    if np.any(norms < 1e-12):
        raise ValueError("normals_in holds a zero vector")
    n = n / norms[:, None]
    if planar:
        if c.shape[1] == 3:
            if np.any(np.abs(n[:, 2]) > 1e-9):
                raise ValueError("planar ε needs normals in the plane (z component 0)")
            c, n = c[:, :2], n[:, :2]
    elif c.shape[1] == 2:  # a grasp-plane grasp: lift it to 3-D at z = 0
        c = np.c_[c, np.zeros(len(c))]
        n = np.c_[n, np.zeros(len(n))]
    p = c.mean(axis=0) if centroid_mm is None else np.asarray(centroid_mm, float)[: c.shape[1]]
    if p.shape != (c.shape[1],) and not (c.shape[1] == 3 and p.shape == (2,)):
        raise ValueError(f"centroid_mm must have {c.shape[1]} coordinates, got {p.shape}")
    if p.shape == (2,) and c.shape[1] == 3:
        p = np.r_[p, 0.0]
    r = c - p
    L = float(np.max(np.linalg.norm(r, axis=1))) if length_scale_mm is None else float(length_scale_mm)
    if not (math.isfinite(L) and L > 0):
        raise ValueError(f"the torque length scale must be > 0, got {L} mm "
                         "(all contacts at the centroid?)")
    return r / L, n, L


def contact_wrenches(contacts_mm: np.ndarray, normals_in: np.ndarray, mu: float,
                     torsional_mu: float | None = None, n_facets: int = 8, *,
                     planar: bool = False, centroid_mm: np.ndarray | None = None,
                     length_scale_mm: float | None = None) -> np.ndarray:
    """Primitive contact wrenches (M, 3) planar or (M, 6) spatial, unit normal force each.

    Rows are [f, τ/L] with τ = (c − p) × f about the reference point p. See
    :func:`ferrari_canny_epsilon` for the contact model and the parameters.
    """
    if torsional_mu is None:
        torsional_mu = soft_contact_torsion_mm(mu)
    if not (math.isfinite(torsional_mu) and torsional_mu >= 0):
        raise ValueError(f"torsional_mu must be a finite number ≥ 0 (mm), got {torsional_mu}")
    r, n, L = _prepare(contacts_mm, normals_in, mu, planar, centroid_mm, length_scale_mm)
    rows: list[np.ndarray] = []
    if planar:
        for ri, ni in zip(r, n):
            ti = np.array([-ni[1], ni[0]])
            # In the plane the cone is a wedge: its two edges are exact, no facets needed.
            for s in ((1.0, -1.0) if mu > 0 else (0.0,)):
                f = ni + s * mu * ti
                rows.append(np.r_[f, ri[0] * f[1] - ri[1] * f[0]])
        return np.array(rows)
    if n_facets < 3:
        raise ValueError(f"n_facets must be ≥ 3 to span a 3-D friction cone, got {n_facets}")
    phis = 2 * math.pi * np.arange(n_facets) / n_facets
    for ri, ni in zip(r, n):
        t1, t2 = _perp_basis(ni)
        edges = [ni + mu * (math.cos(a) * t1 + math.sin(a) * t2) for a in phis] if mu > 0 else [ni]
        for f in edges:
            rows.append(np.r_[f, np.cross(ri, f)])
        # Soft finger: the normal force may carry a spin moment up to ±torsional_mu·f_n
        # about the normal. Taking the hull of these and the cone edges linearises the
        # limit surface (|f_t|/μ)² + (τ_n/μ_t)² ≤ f_n² from inside: a conservative ε.
        if torsional_mu > 0:
            for s in (1.0, -1.0):
                rows.append(np.r_[ni, np.cross(ri, ni) + s * (torsional_mu / L) * ni])
    return np.array(rows)


def ferrari_canny_epsilon(contacts_mm: np.ndarray, normals_in: np.ndarray, mu: float,
                          torsional_mu: float | None = None, n_facets: int = 8, *,
                          planar: bool = False, centroid_mm: np.ndarray | None = None,
                          length_scale_mm: float | None = None) -> float:
    """Ferrari–Canny ε (L1) of a grasp with soft-finger contacts; 0 if not in force closure.

    Dimension: 3-D by default (6-D wrench space [f, τ/L]): a grasp-plane grasp is lifted
    to z = 0 and the object may be pushed or turned in any direction — this is where
    soft fingers matter, because two point contacts alone can never resist a torque
    about the line joining them; their torsional friction can. With ``planar=True`` it
    is the 2-D measure (wrench space [f_x, f_y, τ_z/L]): the friction cone is the exact
    wedge n ± μ·t and torsional friction does not enter (its axis lies in the plane).

    Contact model: each contact i presses along its inward unit normal n_i; the
    Coulomb cone is linearised with ``n_facets`` edges n_i + μ(cos φ t1 + sin φ t2)
    inscribed in it (so ε is conservative); a soft finger adds the two wrenches of a
    pure normal force with a spin moment ±``torsional_mu``·n_i. Every primitive wrench
    has unit normal force.

    Torque scaling: τ is taken about ``centroid_mm`` (default the mean of the contacts;
    pass the object's centroid) and divided by ``length_scale_mm`` (default the largest
    distance from that point to a contact), so ε is dimensionless and scale-invariant.

    Args:
        contacts_mm: (N, 2) grasp-plane or (N, 3) contact points, mm.
        normals_in: inward normals at the contacts (into the object), same shape; need
            not be unit. At a vertex grasped by a soft finger pass the direction the
            finger presses along (docs/method.md step 7).
        mu: Coulomb friction coefficient μ ≥ 0.
        torsional_mu: torsional friction coefficient in mm (maximal spin moment per
            unit normal force, N·mm/N); default :func:`soft_contact_torsion_mm` (μ, 4 mm
            patch); 0 gives hard point contacts with friction. Ignored when planar.
        n_facets: edges of the linearised 3-D friction cone (≥ 3).
        planar: the 2-D measure instead of the 3-D one.
        centroid_mm: torque reference point, mm.
        length_scale_mm: L, mm.

    Returns:
        ε ≥ 0 (in units of the total normal force); 0 when the origin is not strictly
        inside the wrench hull, including when the hull is flat (too few contacts).
    """
    w = contact_wrenches(contacts_mm, normals_in, mu, torsional_mu, n_facets, planar=planar,
                         centroid_mm=centroid_mm, length_scale_mm=length_scale_mm)
    dim = w.shape[1]
    if len(w) <= dim or np.linalg.matrix_rank(w, tol=1e-9) < dim:
        return 0.0  # the wrenches span a proper subspace: no ball fits, no force closure
    try:
        hull = ConvexHull(w)
    except QhullError:
        return 0.0
    # Facet equations are a·x + b ≤ 0 inside with |a| = 1, so −b is the origin's distance
    # to the facet's hyperplane, positive when the origin is on the inner side.
    dist = -hull.equations[:, -1]
    eps = float(dist.min())
    return eps if eps > 1e-12 else 0.0
