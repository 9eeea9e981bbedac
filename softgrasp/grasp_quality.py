"""Established grasp-quality measures, to report beside the paper's J (docs/method.md step 7).

:func:`ferrari_canny_epsilon` is the Ferrari–Canny ε (Ferrari & Canny, ICRA 1992): the
radius of the largest origin-centred ball inside the grasp wrench space, here its L1
form — the convex hull of the union of all contacts' unit-normal-force wrench sets, i.e.
the wrenches the grasp can resist when the normal forces sum to at most one. ε > 0
exactly when the grasp is in force closure; larger is better.

Contact model (3-D): a soft finger's limit surface, the friction ellipsoid
(|f_t|/μ)² + (τ_n/μ_t)² ≤ f_n² (tangential force f_t, spin moment τ_n about the normal,
torsional coefficient μ_t in mm). It is used exactly: the wrench space's support function
is the maximum over contacts of u·c_i + ‖A_iᵀu‖ (the ellipsoid's image), and ε is its
minimum over unit directions u, found by refining the facet normals of a finely sampled,
inscribed polytope (:func:`inscribed_epsilon`, latitudes × longitudes of the ellipsoid as
GraspIt! samples it), whose own ε is a certified lower bound.

Units: contacts in mm, forces in units of the total normal force (dimensionless);
torques are divided by ONE length L per object (mm), :func:`torque_scale_mm`: the largest
distance from the torque reference point (the centroid) to the object's boundary. With it
every contact's moment arm is at most 1, so a unit force never carries more than a unit
(scaled) torque, and all grasps of one object share the scale: their ε are comparable.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

__all__ = ["ferrari_canny_epsilon", "inscribed_epsilon", "contact_wrenches", "limit_surfaces",
           "soft_contact_torsion_mm", "torque_scale_mm"]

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


def torque_scale_mm(polygon_mm: np.ndarray, centroid_mm: np.ndarray) -> float:
    """The object's torque length scale L (mm): the largest distance from ``centroid_mm`` to its boundary.

    For a polygon that distance is reached at a vertex. Every contact on the boundary then has
    a moment arm |c − p|/L ≤ 1, as GraspIt! scales torques by the object's maximum radius; and
    the scale belongs to the object, not to a grasp, so two grasps of it are compared on one
    scale (a per-grasp scale, its farthest contact, rewards grasps whose contacts are far out).

    Args:
        polygon_mm: (K, 2) vertices of the cross-section the contacts lie on, mm, any frame.
        centroid_mm: (2,) the torque reference point in the same frame, mm.

    >>> torque_scale_mm(np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]), np.zeros(2))
    1.4142135623730951
    """
    V = np.asarray(polygon_mm, float).reshape(-1, 2)
    p = np.asarray(centroid_mm, float).reshape(2)
    if len(V) == 0 or not (np.all(np.isfinite(V)) and np.all(np.isfinite(p))):
        raise ValueError("torque_scale_mm needs finite polygon vertices and a finite centroid")
    return float(np.max(np.linalg.norm(V - p, axis=1)))


def _perp_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents completing the unit normal n (3-D) to a right-handed frame."""
    a = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def _prepare(contacts_mm: np.ndarray, normals_in: np.ndarray, mu: float, planar: bool,
             centroid_mm: np.ndarray, length_scale_mm: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Validated (moment arms (c − p)/L, unit inward normals, L); a grasp-plane grasp lifted to z = 0."""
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
    p = np.asarray(centroid_mm, float).reshape(-1)
    if p.shape == (2,) and c.shape[1] == 3:
        p = np.r_[p, 0.0]
    if p.shape != (c.shape[1],) or not np.all(np.isfinite(p)):
        raise ValueError(f"centroid_mm must be {c.shape[1]} finite coordinates, got {centroid_mm!r}")
    L = float(length_scale_mm)
    if not (math.isfinite(L) and L > 0):
        raise ValueError(f"the torque length scale must be > 0, got {L} mm (see torque_scale_mm)")
    return (c - p) / L, n, L


def _torsion(mu: float, torsional_mu: float | None) -> float:
    mu_t = soft_contact_torsion_mm(mu) if torsional_mu is None else float(torsional_mu)
    if not (math.isfinite(mu_t) and mu_t >= 0):
        raise ValueError(f"torsional_mu must be a finite number ≥ 0 (mm), got {torsional_mu}")
    return mu_t


def limit_surfaces(contacts_mm: np.ndarray, normals_in: np.ndarray, mu: float,
                   torsional_mu: float | None = None, *, centroid_mm: np.ndarray,
                   length_scale_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Each contact's unit-normal-force wrench set, the ellipsoid {c_i + A_i z : ‖z‖ ≤ 1} in 6-D.

    A wrench is [f, τ/L] with τ about ``centroid_mm``. For contact i with inward unit normal
    n_i, tangents t1, t2 and moment arm r_i = (c_i − p)/L: c_i = [n_i, r_i × n_i] is the pure
    normal push, and A_i's columns are μ·[t_k, r_i × t_k] (k = 1, 2) and [0, (μ_t/L)·n_i], so
    z = (f_t1/μ, f_t2/μ, τ_n/μ_t) at f_n = 1 and ‖z‖ ≤ 1 is the soft-finger limit surface
    (|f_t|/μ)² + (τ_n/μ_t)² ≤ f_n². Parameters as :func:`ferrari_canny_epsilon`.

    Returns:
        (C (N, 6), A (N, 6, 3)), dimensionless.
    """
    mu_t = _torsion(mu, torsional_mu)
    r, n, L = _prepare(contacts_mm, normals_in, mu, False, centroid_mm, length_scale_mm)
    C, A = [], []
    for ri, ni in zip(r, n):
        t1, t2 = _perp_basis(ni)
        C.append(np.r_[ni, np.cross(ri, ni)])
        A.append(np.stack([mu * np.r_[t1, np.cross(ri, t1)], mu * np.r_[t2, np.cross(ri, t2)],
                           np.r_[np.zeros(3), (mu_t / L) * ni]], axis=1))
    return np.array(C), np.array(A)


def _unit_sphere_grid(n_lat: int, n_lon: int) -> np.ndarray:
    """Points of the unit sphere on ``n_lat`` latitudes (poles included) × ``n_lon`` longitudes.

    z = (cos λ cos φ, cos λ sin φ, sin λ): z3 is the spin share, so the poles are the pure
    spin moments and the equator the Coulomb cone's edges. Doubling n_lon and taking
    n_lat → 2·n_lat − 1 keeps every earlier point (the samplings are nested).
    """
    if n_lat < 3 or n_lon < 3:
        raise ValueError(f"the limit surface needs n_lat ≥ 3 and n_lon ≥ 3, got {n_lat}, {n_lon}")
    lat = np.linspace(-np.pi / 2, np.pi / 2, n_lat)[1:-1]
    lon = 2 * np.pi * np.arange(n_lon) / n_lon
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    z = np.c_[(np.cos(la) * np.cos(lo)).ravel(), (np.cos(la) * np.sin(lo)).ravel(), np.sin(la).ravel()]
    return np.r_[z, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]]


def contact_wrenches(contacts_mm: np.ndarray, normals_in: np.ndarray, mu: float,
                     torsional_mu: float | None = None, *, centroid_mm: np.ndarray,
                     length_scale_mm: float, planar: bool = False, n_lat: int = 5,
                     n_lon: int = 8) -> np.ndarray:
    """Primitive contact wrenches (M, 3) planar or (M, 6) spatial, unit normal force each.

    Rows are [f, τ/L] with τ = (c − p) × f about the reference point p. Planar: the two exact
    edges n ± μ·t of each contact's friction wedge. Spatial: points of each contact's limit
    surface (:func:`limit_surfaces`) on ``n_lat`` latitudes × ``n_lon`` longitudes; their hull is
    inscribed in the exact wrench space. Parameters as :func:`ferrari_canny_epsilon`.
    """
    if planar:
        r, n, _ = _prepare(contacts_mm, normals_in, mu, True, centroid_mm, length_scale_mm)
        rows = []
        for ri, ni in zip(r, n):
            ti = np.array([-ni[1], ni[0]])
            # In the plane the cone is a wedge: its two edges are exact, no facets needed.
            for s in ((1.0, -1.0) if mu > 0 else (0.0,)):
                f = ni + s * mu * ti
                rows.append(np.r_[f, ri[0] * f[1] - ri[1] * f[0]])
        return np.array(rows)
    C, A = limit_surfaces(contacts_mm, normals_in, mu, torsional_mu, centroid_mm=centroid_mm,
                          length_scale_mm=length_scale_mm)
    z = _unit_sphere_grid(n_lat, n_lon)
    return np.concatenate([c + z @ a.T for c, a in zip(C, A)])


def _hull_epsilon(w: np.ndarray) -> tuple[float, np.ndarray | None]:
    """(distance from the origin to the nearest facet plane of conv(w), negative when outside;
    the facets' unit outward normals), or (0, None) when the hull is flat."""
    dim = w.shape[1]
    if len(w) <= dim or np.linalg.matrix_rank(w - w.mean(axis=0), tol=1e-9) < dim:
        return 0.0, None  # the wrenches span a proper affine subspace: no ball fits
    try:
        hull = ConvexHull(w)
    except QhullError:
        return 0.0, None
    # Facet equations are a·x + b ≤ 0 inside with |a| = 1, so −b is the origin's distance
    # to the facet's hyperplane, positive when the origin is on the inner side.
    return float((-hull.equations[:, -1]).min()), hull.equations[:, :-1]


def inscribed_epsilon(contacts_mm: np.ndarray, normals_in: np.ndarray, mu: float,
                      torsional_mu: float | None = None, *, centroid_mm: np.ndarray,
                      length_scale_mm: float, planar: bool = False, n_lat: int = 5,
                      n_lon: int = 8) -> float:
    """ε of the polytope spanned by :func:`contact_wrenches` (sampled limit surfaces): a lower bound.

    The sampled points lie on the limit surfaces, so their hull is inside the exact wrench
    space and this ε never exceeds :func:`ferrari_canny_epsilon`'s; nested samplings
    (:func:`_unit_sphere_grid`) never lower it. Planar it is exact. Cost grows steeply with the
    sampling (6-D hulls: ~2000 facets at 5 × 8, ~37000 at 9 × 16). Parameters as
    :func:`ferrari_canny_epsilon`.
    """
    w = contact_wrenches(contacts_mm, normals_in, mu, torsional_mu, centroid_mm=centroid_mm,
                         length_scale_mm=length_scale_mm, planar=planar, n_lat=n_lat, n_lon=n_lon)
    eps, _ = _hull_epsilon(w)
    return eps if eps > 1e-12 else 0.0


def _support(C: np.ndarray, A: np.ndarray, U: np.ndarray) -> np.ndarray:
    """h(u) = max_i (u·c_i + ‖A_iᵀu‖): the exact wrench space's support function at rows of U (K, 6)."""
    return np.max(U @ C.T + np.linalg.norm(np.einsum("kd,ndj->knj", U, A), axis=2), axis=1)


def _refine(C: np.ndarray, A: np.ndarray, u0: np.ndarray) -> float:
    """A local minimum of h over the unit sphere from u0: min t s.t. h_i(u) ≤ t ∀ i, ‖u‖ = 1 (SLSQP)."""

    def gaps(x):
        u = x[:6]
        return x[6] - (C @ u + np.linalg.norm(np.einsum("d,ndj->nj", u, A), axis=1))

    def gaps_jac(x):
        u = x[:6]
        v = np.einsum("d,ndj->nj", u, A)  # A_iᵀu
        nv = np.linalg.norm(v, axis=1)
        g = C + np.einsum("ndj,nj->nd", A, v / np.where(nv > 1e-15, nv, np.inf)[:, None])
        return np.c_[-g, np.ones(len(C))]

    x0 = np.r_[u0, _support(C, A, u0[None])[0]]
    from scipy.optimize import minimize  # here: importing scipy.optimize costs ~0.2 s, and only an executed grasp gets here

    res = minimize(lambda x: x[6], x0, jac=lambda x: np.r_[np.zeros(6), 1.0], method="SLSQP",
                   constraints=[{"type": "ineq", "fun": gaps, "jac": gaps_jac},
                                {"type": "eq", "fun": lambda x: x[:6] @ x[:6] - 1.0,
                                 "jac": lambda x: np.r_[2 * x[:6], 0.0]}],
                   options={"ftol": 1e-13, "maxiter": 200})
    u = res.x[:6] / np.linalg.norm(res.x[:6])
    return float(_support(C, A, u[None])[0])  # h at a unit vector: ≥ ε whatever SLSQP reports


def ferrari_canny_epsilon(contacts_mm: np.ndarray, normals_in: np.ndarray, mu: float,
                          torsional_mu: float | None = None, *, centroid_mm: np.ndarray,
                          length_scale_mm: float, planar: bool = False, n_lat: int = 5,
                          n_lon: int = 8, n_starts: int = 6) -> float:
    """Ferrari–Canny ε (L1) of a grasp with soft-finger contacts; 0 if not in force closure.

    Dimension: 3-D by default (6-D wrench space [f, τ/L]): a grasp-plane grasp is lifted
    to z = 0 and the object may be pushed or turned in any direction — this is where
    soft fingers matter, because two point contacts alone can never resist a torque
    about the line joining them; their torsional friction can. With ``planar=True`` it
    is the 2-D measure (wrench space [f_x, f_y, τ_z/L]): the friction cone is the exact
    wedge n ± μ·t and torsional friction does not enter (its axis lies in the plane).

    Contact model (3-D): each contact's wrenches at unit normal force fill its soft-finger
    limit surface (|f_t|/μ)² + (τ_n/μ_t)² ≤ 1 exactly (:func:`limit_surfaces`). ε is the
    minimum over unit directions u of the wrench space's support function
    max_i (u·c_i + ‖A_iᵀu‖): the ``n_starts`` facet normals of the sampled, inscribed
    polytope (``n_lat`` × ``n_lon``, :func:`inscribed_epsilon`) where the exact support is
    lowest are refined to local minima. Every value tried is the support at a unit vector,
    an upper bound of ε, and the polytope's own ε a lower one; on random grasps the
    refinement matched a brute-force search over 10⁵ directions to 1e-12 (tests).

    Torque scaling: τ is taken about ``centroid_mm`` (the object's centroid) and divided by
    ``length_scale_mm``: pass :func:`torque_scale_mm` of the cross-section the contacts lie
    on, one L per object, so ε of two grasps of the object compare.

    Args:
        contacts_mm: (N, 2) grasp-plane or (N, 3) contact points, mm.
        normals_in: inward normals at the contacts (into the object), same shape; need
            not be unit. At a vertex grasped by a soft finger pass the direction the
            finger presses along (docs/method.md step 7).
        mu: Coulomb friction coefficient μ ≥ 0.
        torsional_mu: torsional friction coefficient μ_t in mm (maximal spin moment per
            unit normal force, N·mm/N); default :func:`soft_contact_torsion_mm` (μ, 4 mm
            patch); 0 gives hard point contacts with friction. Ignored when planar.
        centroid_mm: (2,) or (3,) torque reference point, same frame as the contacts, mm.
        length_scale_mm: L, mm (:func:`torque_scale_mm`).
        planar: the 2-D measure instead of the 3-D one.
        n_lat, n_lon: the sampling of the limit surfaces that seeds the search (≥ 3 each).
        n_starts: how many of its facet normals are refined.

    Returns:
        ε ≥ 0 (in units of the total normal force); 0 when the origin is not strictly
        inside the wrench space, including when it is flat (too few contacts).
    """
    if planar:
        return inscribed_epsilon(contacts_mm, normals_in, mu, torsional_mu, centroid_mm=centroid_mm,
                                 length_scale_mm=length_scale_mm, planar=True)
    C, A = limit_surfaces(contacts_mm, normals_in, mu, torsional_mu, centroid_mm=centroid_mm,
                          length_scale_mm=length_scale_mm)
    w = np.concatenate([c + _unit_sphere_grid(n_lat, n_lon) @ a.T for c, a in zip(C, A)])
    _, normals = _hull_epsilon(w)
    if normals is None:
        return 0.0  # the sampled surfaces span the exact wrench space's affine hull: flat
    h = _support(C, A, normals)
    eps = float(h.min())
    for i in np.argsort(h)[: max(int(n_starts), 0)]:
        eps = min(eps, _refine(C, A, normals[i]))
    return eps if eps > 1e-12 else 0.0
