"""Objects that are not prisms: frustums, cones and bottles, sliced exactly at any height.

The scan circle at height z sees the object's *slice* at z (docs/method.md, "Slices"), so an
object that is not a prism is described by two things:

* ``section(z)`` — its exact cross-section at height z (world mm, CCW), for metrics and the
  exact-cone reference of that slice; curves densified as the prisms' are (chord error far
  below a micrometre);
* ``solids`` — convex polyhedra {p : A p <= b} whose union is the object within
  :data:`~softgrasp.objects.SECTION_TOL_MM`, for the ray caster (a circle becomes an inscribed
  N-gon within that tolerance; flat faces are exact).

The kinds (DESIGN §9):

* ``frustum``: the base section (``vertices_mm``, or ``radius_mm`` for a circle) scaled by
  s(z) = 1 − (1 − ``top_scale``)·z / ``height_mm`` about the shape's local origin, then turned
  by the pose's yaw and moved to its (x, y), like every object.  Its faces lean inward by
  atan((1 − top_scale)·b / h) where b is the face's distance from the origin.
* ``cone``: a frustum of a circle with ``top_scale`` 0.
* ``bottle``: a surface of revolution about the pose's (x, y): the radius is linear in z between
  the knots of ``profile_mm`` ([[z, r], ...], z from 0 to ``height_mm``; a smooth shoulder is
  written as several knots).  Between knots it is exactly a truncated cone.

A recorded object (a dataset's ``truth.sections``, docs/formats.md) is known only at the heights
its views were taken at: :class:`ListedSections` gives those sections and refuses any other height.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from softgrasp.errors import ConfigError

__all__ = ["ConvexSolid", "Solid", "frustum_solid", "bottle_solid", "SOLID_KINDS", "inscribed_sides",
           "ListedSections", "listed_sections", "mesh_solid", "parts_solid", "pieces_overlap_mm3"]

SOLID_KINDS = ("frustum", "cone", "bottle", "mesh")


@dataclass(frozen=True)
class ConvexSolid:
    """A convex polyhedron {p : A p <= b}, world mm; [z0, z1] is its height range (for culling rays)."""

    A: np.ndarray  # (E, 3) outward unit normals
    b: np.ndarray  # (E,)
    z0: float
    z1: float


@dataclass(frozen=True)
class Solid:
    """An object's shape in 3-D: its exact section at any height and its convex pieces.

    ``section(z)`` is a callable z → (K, 2) CCW world polygon; ``circular`` says the section is a
    curve (no true corners) rather than a polygon whose corners are its vertices'.
    ``lean_deg(z)`` (optional) is each face's lean from the vertical at z, reported in result.json.
    """

    kind: str
    height_mm: float
    section_fn: object  # z -> (K, 2)
    solids: tuple[ConvexSolid, ...]
    circular: bool
    radius_max_mm: float  # the largest distance of the object from its axis, mm
    axis_mm: np.ndarray  # (2,) the vertical axis sections scale (a frustum) or turn (a bottle) about: the pose's x, y

    @functools.cached_property
    def overlap_mm3(self) -> float:
        """The volume (mm³) pairs of its convex pieces share (:func:`pieces_overlap_mm3`): measured when
        asked (execute=mujoco says what it does to the mass), not each time an object is built."""
        from softgrasp.hardware.mujoco.world import convex_vertices

        return pieces_overlap_mm3(list(self.solids), [convex_vertices(p.A, p.b) for p in self.solids])

    def section(self, z_mm: float) -> np.ndarray:
        if not 0.0 <= float(z_mm) <= self.height_mm:
            raise ValueError(f"height {z_mm:g} mm is outside the object (0 to {self.height_mm:g} mm)")
        return np.asarray(self.section_fn(float(z_mm)), float)


def inscribed_sides(radius_mm: float, tol_mm: float) -> int:
    """Sides of the regular polygon inscribed in a circle of ``radius_mm`` within ``tol_mm`` of it
    (Hausdorff distance r·(1 − cos(π/N)))."""
    return max(8, int(np.ceil(np.pi / np.arccos(max(-1.0, 1.0 - tol_mm / radius_mm)))))


def _slab(z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]), np.array([-z0, z1])


def _normalised(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(A, axis=1)
    return A / n[:, None], b / n


def frustum_solid(pieces_world: list[tuple[np.ndarray, np.ndarray]], origin: np.ndarray, height_mm: float,
                  top_scale: float, section_fn, circular: bool, radius_max_mm: float, kind: str) -> Solid:
    """The frustum of 2-D convex pieces (each its world half-planes a·p <= b at z = 0) scaled by
    s(z) = 1 − (1 − top_scale)·z/h about ``origin`` (world mm): a·(p − o) <= s(z)·(b − a·o) is the
    plane a·p + k·z <= b with k = (1 − top_scale)(b − a·o)/h, one 3-D face per edge."""
    out = []
    shrink = (1.0 - float(top_scale)) / float(height_mm)
    for A2, b2 in pieces_world:
        k = shrink * (b2 - A2 @ origin)
        A3, b3 = _normalised(np.column_stack([A2, k]), b2)
        As, bs = _slab(0.0, height_mm)
        out.append(ConvexSolid(np.vstack([A3, As]), np.concatenate([b3, bs]), 0.0, float(height_mm)))
    return Solid(kind, float(height_mm), section_fn, tuple(out), circular, float(radius_max_mm),
                 np.asarray(origin, float))


def check_profile(profile, height_mm: float) -> np.ndarray:
    """The bottle's knots (K, 2) [z, r] mm, checked: z increasing from 0 to ``height_mm``, r > 0."""
    try:
        p = np.asarray([[float(v) for v in k] for k in profile], float)
    except (TypeError, ValueError):
        raise ConfigError("object.profile_mm", f"need a list of [z, r] numbers in mm, got {profile}") from None
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise ConfigError("object.profile_mm", f"need at least 2 [z, r] knots, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ConfigError("object.profile_mm", "knots must be finite numbers")
    if abs(p[0, 0]) > 1e-9 or abs(p[-1, 0] - height_mm) > 1e-9:
        raise ConfigError("object.profile_mm", f"z must run from 0 (the table) to object.height_mm={height_mm:g}, "
                                               f"got {p[0, 0]:g} to {p[-1, 0]:g}")
    dz = np.diff(p[:, 0])
    if np.any(dz <= 0):
        k = int(np.flatnonzero(dz <= 0)[0]) + 1
        raise ConfigError("object.profile_mm", f"knot {k}: z must increase ({p[k - 1, 0]:g} then {p[k, 0]:g} mm)")
    if np.any(p[:, 1] <= 0):
        k = int(np.flatnonzero(p[:, 1] <= 0)[0])
        raise ConfigError("object.profile_mm", f"knot {k}: the radius must be > 0, got {p[k, 1]:g} mm")
    return p


def bottle_solid(profile: np.ndarray, centre: np.ndarray, tol_mm: float, curve_segments: int) -> Solid:
    """A surface of revolution about ``centre`` (world mm) with radius linear in z between the knots
    (K, 2) of ``profile``: one truncated cone (an inscribed N-gon, N from the largest radius and
    ``tol_mm``) per pair of knots."""
    z, r = profile[:, 0], profile[:, 1]
    N = inscribed_sides(float(r.max()), tol_mm)
    phi = (np.arange(N) + 0.5) * 2 * np.pi / N  # the faces' directions; the vertices at j·2π/N
    u = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    c = np.cos(np.pi / N)  # apothem / circumradius
    solids = []
    for i in range(len(z) - 1):
        slope = (r[i + 1] - r[i]) / (z[i + 1] - z[i])
        # u·(p − centre) <= c·(r_i + slope·(z − z_i))
        A3 = np.column_stack([u, np.full(N, -c * slope)])
        b3 = c * (r[i] - slope * z[i]) + u @ centre
        A3, b3 = _normalised(A3, b3)
        As, bs = _slab(float(z[i]), float(z[i + 1]))
        solids.append(ConvexSolid(np.vstack([A3, As]), np.concatenate([b3, bs]), float(z[i]), float(z[i + 1])))
    th = np.linspace(0.0, 2 * np.pi, curve_segments, endpoint=False)
    ring = np.stack([np.cos(th), np.sin(th)], axis=1)

    def section(zq: float) -> np.ndarray:
        return centre + float(np.interp(zq, z, r)) * ring

    return Solid("bottle", float(z[-1]), section, tuple(solids), True, float(r.max()), np.asarray(centre, float))


def radius_at(profile: np.ndarray, z_mm: float) -> float:
    """The bottle's radius at height z (linear between knots), mm."""
    return float(np.interp(z_mm, profile[:, 0], profile[:, 1]))


#: heights that agree to this many decimals of a mm are one (softgrasp/stages/slices.py's views, a
#: dataset's rows and sections: softgrasp.io.dataset.HEIGHT_DECIMALS)
_HEIGHT_DECIMALS = 3


@dataclass(frozen=True)
class ListedSections:
    """An object known by its sections at listed heights only (a dataset's ``truth.sections``).

    Solid-like for :meth:`softgrasp.objects.SceneObject.slice`: ``section(z)`` is the listed section
    at z (to 0.001 mm), and any other height is refused with a ValueError naming it and the listed
    ones (between them the object is unknown); ``corners_at(z)`` the listed corner flags there (None
    where the dataset gives none: the slice decides them from the polygon).  Nothing to render:
    ``solids`` is empty (a replay's images already hold the object).
    """

    height_mm: float
    z_mm: tuple[float, ...]  # ascending
    polygons: tuple[np.ndarray, ...]  # (K, 2) CCW world mm, one per height
    corners: tuple[np.ndarray | None, ...]  # (K,) bool per height, or None
    kind: str = "sections"
    solids: tuple = ()
    circular: bool = False

    def _at(self, z_mm: float) -> int:
        key = round(float(z_mm), _HEIGHT_DECIMALS)
        for i, z in enumerate(self.z_mm):
            if round(z, _HEIGHT_DECIMALS) == key:
                return i
        raise ValueError(f"no section at {float(z_mm):g} mm: the dataset's truth.sections lists "
                         f"{', '.join(f'{z:g}' for z in self.z_mm)} mm only")

    def section(self, z_mm: float) -> np.ndarray:
        return self.polygons[self._at(z_mm)].copy()

    def corners_at(self, z_mm: float) -> np.ndarray | None:
        c = self.corners[self._at(z_mm)]
        return None if c is None else c.copy()


def listed_sections(height_mm: float, sections) -> ListedSections:
    """A :class:`ListedSections` from (z_mm, (K, 2) polygon, corners or None) triples: each polygon
    ordered counter-clockwise (its corner flags with their vertices), ascending in z; a height twice
    (to 0.001 mm) or outside 0..height_mm is a ValueError."""
    rows = sorted(((float(z), np.asarray(p, float), None if c is None else np.asarray(c, bool))
                   for z, p, c in sections), key=lambda r: r[0])
    keys = [round(z, _HEIGHT_DECIMALS) for z, _, _ in rows]
    if len(set(keys)) != len(keys):
        raise ValueError(f"two sections at one height: {', '.join(f'{z:g}' for z in keys)} mm")
    for z, p, c in rows:
        if not 0.0 <= z <= float(height_mm):
            raise ValueError(f"a section at {z:g} mm is outside the object (0 to {float(height_mm):g} mm)")
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or (c is not None and len(c) != len(p)):
            raise ValueError(f"the section at {z:g} mm: need (K >= 3, 2) vertices and K corner flags")
    out_p, out_c = [], []
    for _, p, c in rows:
        x, y = p[:, 0], p[:, 1]
        ccw = np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) > 0  # SceneObject.slice's own test
        out_p.append(p if ccw else p[::-1].copy())
        out_c.append(c if (c is None or ccw) else c[::-1].copy())
    return ListedSections(float(height_mm), tuple(z for z, _, _ in rows), tuple(out_p), tuple(out_c))


def _mesh_volume(V: np.ndarray, T: np.ndarray) -> float:
    """The signed volume of a closed triangle mesh (mm³; positive when its faces turn outward)."""
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def convex_piece(V: np.ndarray, hull=None) -> ConvexSolid:
    """The convex polyhedron {p : A p <= b} that the points ``V`` (K, 3) span, world mm (scipy's ConvexHull
    of them, or ``hull`` when already made: its facets' outward unit normals and offsets); raises scipy's
    QhullError or ValueError when flat."""
    from scipy.spatial import ConvexHull

    V = np.asarray(V, float)
    eq = (ConvexHull(V) if hull is None else hull).equations  # n·x + d <= 0 inside, n unit
    return ConvexSolid(eq[:, :3].copy(), -eq[:, 3].copy(), float(V[:, 2].min()), float(V[:, 2].max()))


def hull_excess(V: np.ndarray, T: np.ndarray) -> tuple[float, float]:
    """A closed triangle mesh's signed volume (mm³, positive when its faces turn outward) and how much
    more its convex hull holds, as a fraction (0 for a convex mesh; inf when the hull is flat)."""
    from scipy.spatial import ConvexHull, QhullError

    vol = _mesh_volume(V, T)
    try:
        hull = ConvexHull(V).volume
    except (QhullError, ValueError):
        return vol, np.inf
    return vol, (hull / abs(vol) - 1.0) if vol else np.inf


def piece_meshes(solid) -> list[tuple[np.ndarray, np.ndarray]]:
    """A solid's convex pieces (``solid.solids``; none for one known by its sections only) as triangle
    meshes: (vertices (V, 3) world mm, triangles (T, 3) turned outward) each."""
    from softgrasp.hardware.mujoco.world import convex_vertices
    from softgrasp.io.mesh import convex_piece_mesh

    return [convex_piece_mesh(convex_vertices(p.A, p.b)) for p in getattr(solid, "solids", ())]


def _winding_problem(V: np.ndarray, T: np.ndarray) -> str | None:
    """What is wrong with a triangle mesh's faces as a closed surface, or None: in a closed mesh whose faces
    all turn the same way round, every edge is walked once each way.  An edge walked twice the same way has
    two faces turned against each other (the signed volume then cancels: a cube whose faces came from
    scipy's ConvexHull.simplices read as holding 4e16 % less than its hull); an edge walked one way only
    borders a hole.  Vertices at the same point are one (a mesh exported face by face repeats them).
    Vertices are named 1-based, as the OBJ file numbers them."""
    if not len(T):
        return None
    _, first, weld = np.unique(np.round(V, 9), axis=0, return_index=True, return_inverse=True)
    W = weld.reshape(-1)[T]  # each face's vertices as welded points
    d = np.concatenate([W[:, [0, 1]], W[:, [1, 2]], W[:, [2, 0]]])
    _, per_edge = np.unique(np.sort(d, axis=1), axis=0, return_counts=True)
    if (per_edge > 2).any():
        return None  # not one surface (closed pieces touching along an edge or a face): the convexity check says
    pairs, counts = np.unique(d, axis=0, return_counts=True)
    twice = pairs[counts > 1]
    if len(twice):
        a, b = (int(first[v]) + 1 for v in twice[0])
        return (f"has faces turned against their neighbours ({len(twice)} edge(s) walked the same way by two faces, "
                f"the first from vertex {a} to {b}): list every face's vertices the same way round, "
                "counter-clockwise seen from outside")
    have = {tuple(p) for p in pairs.tolist()}
    open_ = [p for p in pairs.tolist() if (p[1], p[0]) not in have]
    if open_:
        a, b = (int(first[v]) + 1 for v in open_[0])
        return (f"is not closed: {len(open_)} edge(s) border one face only (the first from vertex {a} to {b}); "
                "a solid's surface has no holes")
    return None


def _convex_mesh_piece(V: np.ndarray, T: np.ndarray, key: str, what: str = "the mesh"):
    """(its convex polyhedron, its exact section at z as a callable) of a closed convex triangle mesh
    (vertices (V, 3) world mm, triangles (T, 3)); ConfigError under ``key`` naming ``what`` otherwise."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(V)
    except (QhullError, ValueError) as e:
        raise ConfigError(key, f"{what} has no volume (flat or degenerate: {str(e).splitlines()[0]})") from None
    # about the vertices' mean: a closed mesh's volume is the same about any point, an open or misturned
    # one's is not, and about the file's origin a face through it counts for nothing (a box's bottom face
    # missing or turned wrong had passed: the origin was its corner)
    vol = abs(_mesh_volume(V - V.mean(axis=0), T))
    excess = hull.volume / vol - 1.0 if vol > 0 else np.inf
    if not abs(excess) <= 1e-6:
        # why, where the faces say it (a closed mesh with T-junctions, a CAD export's, passes the volume test
        # and is not judged by its edges)
        bad = _winding_problem(np.asarray(V, float), np.asarray(T, int))
        if bad:
            raise ConfigError(key, f"{what} {bad}")
    if not vol > 0:
        raise ConfigError(key, f"{what} encloses no volume (is it closed?)")
    if abs(excess) > 1e-6:
        kind = "not convex, or not closed" if excess > 0 else "not closed (faces missing or doubled)"
        raise ConfigError(key, f"{what} is {kind}: its convex hull holds {100 * excess:+.2f} % of its volume more; "
                               "softgrasp reads a mesh as convex parts, one OBJ group (o or g line) each: split "
                               "it into convex parts (e.g. with a convex decomposition such as CoACD or V-HACD)")
    edges = np.unique(np.sort(np.concatenate([hull.simplices[:, [0, 1]], hull.simplices[:, [1, 2]],
                                              hull.simplices[:, [0, 2]]]), axis=1), axis=0)
    P, Q = V[edges[:, 0]], V[edges[:, 1]]

    def section(z: float) -> np.ndarray:
        """Where the hull's edges cross the plane z, exactly (CCW; empty off the piece)."""
        zp, zq = P[:, 2] - z, Q[:, 2] - z
        cross = (zp * zq <= 0) & (zp != zq)
        t = zp[cross] / (zp[cross] - zq[cross])
        pts = P[cross, :2] + t[:, None] * (Q[cross, :2] - P[cross, :2])
        flat = (zp == 0) & (zq == 0)  # an edge lying in the plane: both ends
        pts = np.vstack([pts, P[flat, :2], Q[flat, :2]])
        try:
            h2 = ConvexHull(pts)
        except (QhullError, ValueError):
            return pts[:0]
        return pts[h2.vertices]  # counter-clockwise for 2-D input

    return convex_piece(V, hull), section


def mesh_solid(V: np.ndarray, T: np.ndarray, axis_mm: np.ndarray, key: str = "object.file",
               what: str = "the mesh") -> Solid:
    """A convex triangle mesh (vertices (V, 3) world mm, standing on the table; triangles (T, 3)) as one
    convex polyhedron: its convex hull's facets are the renderer's half-spaces and its section at z is
    where the hull's edges cross the plane z, exactly.  A mesh that is not convex is refused: the
    renderer intersects convex pieces, and a hull would be another object (:func:`parts_solid` reads
    one given as convex parts).  ``what``: how an error names it (its file)."""
    piece, section = _convex_mesh_piece(V, T, key, what)
    r = float(np.hypot(*(V[:, :2] - axis_mm).T).max())
    return Solid("mesh", piece.z1, section, (piece,), False, r, np.asarray(axis_mm, float))


#: mm: the parts' sections are joined on this grid (their shared faces' crossings, computed from each
#: part's own edges, agree only to rounding; unsnapped, the union keeps slivers between them)
PARTS_GRID_MM = 1e-6


def parts_solid(parts: list[tuple[np.ndarray, np.ndarray]], axis_mm: np.ndarray, key: str = "object.file",
                labels: list[str] | None = None) -> Solid:
    """An object given as convex parts (each (vertices (V, 3) world mm, triangles (T, 3)): one OBJ group
    each, e.g. a convex decomposition of a mesh that is not convex): each part one convex polyhedron for
    the renderers and MuJoCo, the section at z the union of the parts' exact sections (joined on a
    PARTS_GRID_MM grid).  A section is the outer boundary of that union (a hole, such as a cup's inside,
    cannot show on any silhouette and no finger reaches it from outside); one that falls apart into
    separate pieces at a height is refused there (ValueError, which a slice reports naming
    capture.heights_mm): the method grasps one connected slice.  Parts may overlap; the volume pairs of
    them share is ``overlap_mm3`` (MuJoCo's mass counts it more than once: execute says so).
    ``labels``: how an error names each part (its file and OBJ group)."""
    import shapely
    from shapely.geometry import Polygon

    pieces, sections = [], []
    for i, (V, T) in enumerate(parts):
        piece, sec = _convex_mesh_piece(np.asarray(V, float), np.asarray(T, int), key,
                                        labels[i] if labels is not None else f"part {i}")
        pieces.append(piece)
        sections.append(sec)
    z1 = max(p.z1 for p in pieces)

    def section(z: float) -> np.ndarray:
        polys = [Polygon(r) for r in (sec(z) for sec in sections) if len(r) >= 3]
        polys = [q for q in polys if q.area > 0]
        if not polys:
            if 0.0 < z < z1:  # inside the object's height, yet no part there
                raise ValueError(f"at {z:g} mm no part of the mesh is cut (a gap between its parts): "
                                 "choose capture.heights_mm where the object is")
            return np.zeros((0, 2))
        u = shapely.union_all(polys, grid_size=PARTS_GRID_MM)
        if u.geom_type == "MultiPolygon":
            parts_at = sorted((g for g in u.geoms), key=lambda g: -g.area)
            raise ValueError(f"at {z:g} mm the section falls apart into {len(parts_at)} separate pieces ("
                             f"{', '.join(f'{g.area:.0f}' for g in parts_at)} mm²): softgrasp grasps a connected "
                             "slice; choose capture.heights_mm where the parts meet")
        ring = np.asarray(u.exterior.coords, float)[:-1]
        return ring if u.exterior.is_ccw else ring[::-1]

    allv = np.vstack([np.asarray(V, float) for V, _ in parts])
    r = float(np.hypot(*(allv[:, :2] - axis_mm).T).max())
    return Solid("mesh", z1, section, tuple(pieces), False, r, np.asarray(axis_mm, float))


def pieces_overlap_mm3(pieces: list[ConvexSolid], vertices: list[np.ndarray]) -> float:
    """The volume (mm³) that pairs of convex pieces share (each pair's intersection, a convex polyhedron:
    the half-spaces of both about a point deepest inside them, scipy's linprog and
    HalfspaceIntersection); pairs whose bounding boxes do not overlap by 1e-6 mm are skipped.  A shared
    face is no overlap.  ``vertices``: each piece's points (their boxes)."""
    from scipy.optimize import linprog
    from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

    lo = [v.min(axis=0) for v in vertices]
    hi = [v.max(axis=0) for v in vertices]
    total = 0.0
    for i in range(len(pieces)):
        for j in range(i + 1, len(pieces)):
            if np.any(np.minimum(hi[i], hi[j]) - np.maximum(lo[i], lo[j]) <= 1e-6):
                continue
            A = np.vstack([pieces[i].A, pieces[j].A])
            b = np.concatenate([pieces[i].b, pieces[j].b])
            # the largest ball inside both: max r with A x + r |A_k| <= b (the rows are unit normals)
            res = linprog(np.r_[0.0, 0.0, 0.0, -1.0], A_ub=np.column_stack([A, np.ones(len(A))]), b_ub=b,
                          bounds=[(None, None)] * 3 + [(0, None)], method="highs")
            if not res.success or res.x[3] <= 1e-6:
                continue
            try:
                hs = HalfspaceIntersection(np.column_stack([A, -b]), res.x[:3])
                total += float(ConvexHull(hs.intersections).volume)
            except (QhullError, ValueError):
                continue
    return total
