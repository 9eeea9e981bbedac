"""Objects of the scene: prisms and columns standing on the table, and solids that are not prisms.

A prism is a cross-section (the same at every height, z from 0 to
``height_mm``) placed at a pose (x, y, yaw) in the world frame, millimetres.
Two views of it are kept:

* ``polygon`` — the cross-section as a CCW polygon in the world frame (curves
  densified finely enough that the chord error is far below a micrometre), with a
  flag per vertex saying whether it is a true corner (an edge of the prism);
* ``pieces`` — convex pieces (half-planes, optionally one ellipse) for the renderer's
  ray casting: a circle's exactly, so it renders as a circle; a polygon's within
  ``SECTION_TOL_MM`` (:func:`convex_pieces`: a 1000-gon renders as ~150 half-planes).

An object that is not a prism (``kind`` frustum, cone, bottle: :mod:`softgrasp.solids`) also
carries its ``solid``: the exact section at any height and the convex polyhedra the renderer
intersects; its ``polygon`` is then its footprint (what it covers seen from above, for culling
and the scene's checks) and :meth:`SceneObject.slice` gives the prism-like object of one slice,
which every 2-D stage and metric uses unchanged.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from softgrasp.errors import ConfigError
from softgrasp.solids import (PARTS_GRID_MM, SOLID_KINDS, bottle_solid, check_profile, frustum_solid, inscribed_sides,
                              hull_excess, mesh_solid, parts_solid)

__all__ = ["ConvexPiece", "SceneObject", "build_object", "convex_pieces", "convex_dent_mm", "polygon_corners",
           "turn_deg", "PAPER_OBJECTS", "CONVEX_TOL_MM", "SECTION_TOL_MM", "CONTACT_TOL_MM",
           "MIN_CORNER_TURN_DEG"]

PAPER_OBJECTS = ("rect_prism", "tri_prism", "circle_column", "half_cylinder")
_CURVE_SEGMENTS = 2048  # chord error 18 mm * (1 - cos(pi/2048)) = 2e-5 mm
_MIN_EDGE_MM = 1e-6  # shorter polygon edges have no direction (their normals would be 0/0)


@dataclass(frozen=True)
class ConvexPiece:
    """A convex 2-D region {p : A p <= b} ∩ optional ellipse {(p-c)^T Q (p-c) <= 1}, world mm."""

    A: np.ndarray  # (E, 2) outward unit normals
    b: np.ndarray  # (E,)
    ellipse_c: np.ndarray | None = None  # (2,)
    ellipse_Q: np.ndarray | None = None  # (2, 2) symmetric positive definite


@dataclass(frozen=True)
class SceneObject:
    """A vertical prism or column: what the simulator renders and metrics compare to."""

    name: str
    polygon: np.ndarray  # (K, 2) CCW, world mm, not closed
    corners: np.ndarray  # (K,) bool: vertex is a true corner of the prism
    pieces: tuple[ConvexPiece, ...]
    height_mm: float
    color_bgr: tuple[int, int, int] = (40, 40, 200)
    meta: dict = field(default_factory=dict)
    solid: Any = None  # softgrasp.solids.Solid for an object that is not a prism, else None
    whole: Any = None  # for a slice (SceneObject.slice of a non-prism): the object it is a slice of

    @property
    def is_prism(self) -> bool:
        return self.solid is None

    def slice(self, z_mm: float) -> "SceneObject":
        """The object's slice at height ``z_mm`` as a prism-like object: its exact section there
        (CCW, world mm) with the section's corners; a prism is its own slice at every height."""
        if self.solid is None:
            return self
        try:
            poly = _ccw(self.solid.section(float(z_mm)))
        except ValueError as e:
            raise ConfigError("capture.heights_mm", f"{self.name}: {e}") from None
        if Polygon(poly).area < 1.0:
            raise ConfigError("capture.heights_mm", f"{self.name} at {float(z_mm):g} mm: its section has "
                                                    f"{Polygon(poly).area:.3g} mm² (at or past its top?)")
        listed = getattr(self.solid, "corners_at", None)  # a recorded object's own flags (solids.ListedSections)
        corners = listed(float(z_mm)) if listed is not None else None
        if corners is None:
            corners = np.zeros(len(poly), bool) if self.solid.circular else polygon_corners(poly)
        pieces = tuple(ConvexPiece(*_halfplanes(p)) for p in convex_pieces(poly))
        return SceneObject(name=self.name, polygon=poly, corners=corners, pieces=pieces, height_mm=self.height_mm,
                           color_bgr=self.color_bgr, meta={**self.meta, "slice_z_mm": float(z_mm)}, whole=self)

    @property
    def shape(self) -> Polygon:
        return Polygon(self.polygon)

    @functools.cached_property
    def _centroid(self) -> np.ndarray:
        c = self.shape.centroid
        return np.array([c.x, c.y])

    @property
    def centroid(self) -> np.ndarray:
        """The footprint's centroid (world mm), computed once (the renderer asks for it in every view);
        a copy, so a caller may change it."""
        return self._centroid.copy()

    @property
    def is_convex(self) -> bool:
        return len(self.pieces) == 1

    def corner_points(self) -> np.ndarray:
        return self.polygon[self.corners]


def _rot(yaw_deg: float) -> np.ndarray:
    a = np.deg2rad(yaw_deg)
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def _halfplanes(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward normals and offsets of a CCW convex polygon's edges."""
    e = np.roll(poly, -1, axis=0) - poly
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.einsum("ij,ij->i", n, poly)


def _ccw(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    area2 = np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)
    return poly if area2 > 0 else poly[::-1]


#: a polygon counts as convex when no vertex lies more than this inside its convex hull, mm.
#: Vertices written to 0.001 mm (three decimals, a CAD export's usual precision) move by at most
#: 0.0005·√2 ≈ 0.0007 mm across any line, so a convex polygon so written has dents of at most
#: twice that, 0.0014 mm (a 1000-gon of radius 30 mm has 0.00007 mm, a 20 000-gon 0.0012 mm);
#: 0.002 mm accepts every such polygon and is 1/5 of SECTION_TOL_MM: below what any camera or
#: fingertip of softgrasp can tell.  A triangle of a non-convex decomposition thinner than
#: this is dropped too (a sliver of (almost) collinear vertices, with no inside).
CONVEX_TOL_MM = 2e-3
#: the cross-section a renderer or MuJoCo gets (:func:`convex_pieces`) lies within this of the
#: exact one (Hausdorff distance), mm.  The closest a camera may come to the object is 20 mm
#: (capture=sim's check); there the paper camera's finest pixel on the grasp plane's image
#: (0.77°, 74 px/rad) spans 0.27 mm, so 0.01 mm is 0.037 px (< 1/20 px, under the 1/16 px of the
#: 16 rays a pixel), 0.004 px from the 200 mm camera circle (tests/test_many_vertices.py).
#: A 1000-gon of radius 30 mm becomes ~150 edges.  Metrics use the exact ``SceneObject.polygon``.
SECTION_TOL_MM = 1e-2
#: the same for the MuJoCo hand's object (execute=mujoco), mm: there a facet's normal is the
#: contact normal, and a facet of a curve of radius r within tol of it turns by at most
#: sqrt(8·tol/r): 0.001 mm keeps the 18 mm column's facets within 0.6° (shapely gives it 257
#: vertices, 0.7° apart; 0.01 mm gave 65, 2.8° apart, and dropped the half-cylinder held across
#: its arc at μ = 0.5, 1.6° inside the friction cone, that the exact section holds).
CONTACT_TOL_MM = 1e-3


#: a polygon vertex whose edges turn by less than this is no corner (a point listed along a straight face)
COLLINEAR_TURN_DEG = 0.01
#: a true corner turns the boundary by at least this, degrees (on the section simplified within
#: ``SECTION_TOL_MM``: :func:`polygon_corners`).  Why 10°: a curve of radius r written as finely as
#: one likes, simplified within tol, turns by at most sqrt(8·tol/r) per vertex, under 10° for every
#: r >= 8·0.01/(10°)² = 2.6 mm, so a curve curving nowhere tighter (a circle, the ellipse object, a
#: 1000-gon of radius 30 mm: 2.9°) has no corners however many vertices it is written with; every regular polygon of up to 35 sides (the
#: 12-gon 30°, the 16-gon 22.5°) keeps all of them.  It is 2 view spacings at n = 72 (the least a
#: corner needs to send the corner filter three views' lines) and no more than the filter's own
#: ``edges.min_turn_deg`` (10°): a turn the filter may call real is a true corner.
MIN_CORNER_TURN_DEG = 10.0


def turn_deg(poly: np.ndarray) -> np.ndarray:
    """(K,) signed turn of a closed polygon's boundary at each vertex, degrees (CCW positive)."""
    p = np.asarray(poly, float)
    a = p - np.roll(p, 1, axis=0)  # the edge into each vertex
    b = np.roll(p, -1, axis=0) - p  # the edge out of it
    return np.rad2deg(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1)))


def polygon_corners(poly: np.ndarray, min_turn_deg: float = MIN_CORNER_TURN_DEG,
                    tol_mm: float = SECTION_TOL_MM) -> np.ndarray:
    """(K,) bool: which vertices of a polygon are true corners (edges of the prism a finger holds
    as an edge): the vertices the section simplified within ``tol_mm`` keeps (Douglas-Peucker,
    topology preserved: a vertex listed along a face, or one of the many of a curve, goes) at which
    that simplified boundary turns by at least ``min_turn_deg`` (:data:`MIN_CORNER_TURN_DEG`).
    Simplifying first makes the answer independent of how finely a shape is written: a corner
    written as a bevel of a few vertices within tol is one corner with the whole turn, and a
    1000-gon of radius 30 mm (0.36° a vertex, 2.9° once simplified) has none.

    >>> polygon_corners(np.array([[0, 0], [20, 0], [40, 0], [40, 40], [0, 40]], float)).tolist()
    [True, False, True, True, True]
    """
    p = np.asarray(poly, float)
    keep = np.arange(len(p))
    if len(p) > 3 and tol_mm > 0:
        simp = np.asarray(Polygon(p).simplify(tol_mm, preserve_topology=True).exterior.coords)[:-1]
        if 3 <= len(simp) < len(p):  # Douglas-Peucker keeps a subset of the vertices, coordinates exact
            index = {(float(x), float(y)): i for i, (x, y) in enumerate(p)}
            found = [index.get((float(x), float(y))) for x, y in simp]
            if None not in found:
                keep = np.sort(np.asarray(found))
    out = np.zeros(len(p), bool)
    turn = np.abs(turn_deg(p[keep]))
    out[keep] = (turn >= COLLINEAR_TURN_DEG) & (turn >= float(min_turn_deg))
    return out


def convex_dent_mm(ring: np.ndarray) -> float:
    """How far the vertex deepest inside the convex hull of the ring (K, 2) lies from the hull's
    boundary, mm (0 for a convex polygon).

    >>> convex_dent_mm(np.array([[0, 0], [4, 0], [4, 4], [2, 3], [0, 4]], float))
    1.0
    """
    shp = Polygon(ring)
    return float(shapely.distance(shp.convex_hull.exterior, shapely.points(np.asarray(ring, float))).max())


def _simplified(ring: np.ndarray, tol_mm: float) -> np.ndarray:
    """The ring with the vertices shapely's topology-preserving Douglas-Peucker drops at
    ``tol_mm``; ``ring`` itself (the same array) when it drops none.  Every dropped vertex lies
    within tol of the chord that replaces it, so the result is within tol of the ring (Hausdorff:
    the ring's chain between two kept vertices projects onto their whole chord)."""
    if len(ring) <= 3 or tol_mm <= 0:
        return ring
    simp = Polygon(ring).simplify(tol_mm, preserve_topology=True)
    pts = np.asarray(simp.exterior.coords)[:-1]
    if len(pts) == len(ring) or len(pts) < 3:
        return ring
    return _ccw(pts)


def convex_pieces(ring: np.ndarray, tol_mm: float = SECTION_TOL_MM) -> list[np.ndarray]:
    """Convex CCW pieces whose union is the simple CCW polygon ``ring`` (K, 2), not closed, to
    within ``tol_mm`` (or the ring's dent, at most ``CONVEX_TOL_MM``, if larger): what renderers
    (``SECTION_TOL_MM``) and the MuJoCo hand (``CONTACT_TOL_MM``) get; metrics keep the exact polygon.

    A convex ring (no vertex more than ``CONVEX_TOL_MM`` inside its hull) gives one piece: its
    hull, simplified; else the simplified ring is cut into triangles: a constrained Delaunay
    triangulation keeps every polygon edge, so the pieces tile it exactly.  (Fewer, larger
    pieces would be faster.)  A ring that nothing simplifies comes back as ``[ring]`` itself
    (the paper's polygons render bit for bit as before).  The one decomposition of a section:
    the renderer's pieces (:func:`build_object`), the MuJoCo hand's object meshes (MuJoCo
    collides a mesh as its convex hull) and the MuJoCo camera's object all come from here.
    """
    ring = np.asarray(ring, float)
    shp = Polygon(ring)
    dent = convex_dent_mm(ring)
    if dent <= CONVEX_TOL_MM:
        hull = shp.convex_hull
        if len(hull.exterior.coords) - 1 < len(ring):  # dented or collinear vertices: the hull's
            ring = _ccw(np.asarray(hull.exterior.coords)[:-1])  # within dent of the ring
        return [_simplified(ring, tol_mm - dent)]
    simp = _simplified(ring, tol_mm)
    tris = shapely.constrained_delaunay_triangles(Polygon(simp))
    # GEOS returns the triangles clockwise
    out = []
    for t in shapely.get_parts(tris):
        tri = np.asarray(orient(t, 1.0).exterior.coords)[:-1]
        longest = np.linalg.norm(tri - np.roll(tri, 1, axis=0), axis=1).max()
        if 2.0 * t.area / longest > CONVEX_TOL_MM:
            out.append(tri)
    return out


def _validate_polygon(verts: np.ndarray, key: str) -> Polygon:
    if verts.ndim != 2 or verts.shape[1] != 2 or len(verts) < 3:
        raise ConfigError(key, f"need at least 3 [x, y] vertices in mm, got shape {verts.shape}")
    if not np.all(np.isfinite(verts)):
        raise ConfigError(key, "vertices must be finite numbers")
    gaps = np.linalg.norm(np.roll(verts, -1, axis=0) - verts, axis=1)
    if gaps.min() < _MIN_EDGE_MM:
        k = int(np.argmin(gaps))
        raise ConfigError(key, f"vertices {k} and {(k + 1) % len(verts)} coincide (closer than "
                               f"{_MIN_EDGE_MM:g} mm): an edge needs a length")
    shp = Polygon(verts)
    if not shp.is_valid or shp.area <= 1e-9 * max(float(np.ptp(verts, axis=0).max()) ** 2, 1e-300):
        raise ConfigError(key, "the vertices do not form a simple polygon of positive area "
                               "(self-intersecting, repeated or collinear points?)")
    if shp.area < 1.0:  # a valid polygon, only too small for the views (1 mm² at 200 mm: under 0.3 px)
        raise ConfigError(key, f"the polygon's area is {shp.area:.3g} mm², under 1 mm²: far below what the views "
                               "can resolve at their distance (give its vertices in mm)")
    return shp


#: object textures a renderer can paint on the object's faces (``object.texture``)
TEXTURES = ("wood", "checker", "print")


def build_object(cfg) -> SceneObject:
    """Build a SceneObject from an ``object`` config node.

    ``cfg`` has ``name``, ``kind`` (polygon | circle | ellipse | half_disk),
    the shape's parameters (``vertices_mm``, ``radius_mm``, ``axes_mm``),
    ``height_mm`` and ``pose`` (``x_mm``, ``y_mm``, ``yaw_deg``); the shape's
    local frame is rotated by yaw about its origin, then moved to (x, y).
    """
    kind = str(cfg.kind)
    height = float(cfg.height_mm)
    if not np.isfinite(height) or height <= 0:
        raise ConfigError("object.height_mm", f"must be > 0, got {cfg.height_mm}")
    t, yaw = np.array([float(cfg.pose.x_mm), float(cfg.pose.y_mm)]), float(cfg.pose.yaw_deg)
    if not np.all(np.isfinite(t)) or not np.isfinite(yaw):  # before cos(yaw): an inf would warn first
        raise ConfigError("object.pose", "x_mm, y_mm and yaw_deg must be finite")
    R = _rot(yaw)

    def place(p: np.ndarray) -> np.ndarray:
        return p @ R.T + t

    th = np.linspace(0.0, 2 * np.pi, _CURVE_SEGMENTS, endpoint=False)
    solid = None  # a prism's
    if kind == "polygon":
        poly = _ccw(place(_vertices(cfg)))
        corners = polygon_corners(poly)
        pieces = [ConvexPiece(*_halfplanes(p)) for p in convex_pieces(poly)]
    elif kind in ("circle", "ellipse"):
        if kind == "circle":
            a = b = float(cfg.radius_mm)
            key = "object.radius_mm"
        else:
            a, b = (float(v) for v in cfg.axes_mm)
            key = "object.axes_mm"
        if not (a > 0 and b > 0 and np.isfinite(a) and np.isfinite(b)):
            raise ConfigError(key, f"must be finite and > 0, got {a:g}" if kind == "circle"
                              else f"must be two finite semi-axes > 0 (mm), got {a:g}, {b:g}")
        local = np.stack([a * np.cos(th), b * np.sin(th)], axis=1)
        poly = place(local)
        corners = np.zeros(len(poly), bool)
        Ql = np.diag([1 / a**2, 1 / b**2])
        pieces = [ConvexPiece(np.zeros((0, 2)), np.zeros(0), t.copy(), R @ Ql @ R.T)]
    elif kind == "half_disk":
        r = float(cfg.radius_mm)
        if not (r > 0 and np.isfinite(r)):
            raise ConfigError("object.radius_mm", f"must be > 0, got {r}")
        arc = np.linspace(0.0, np.pi, _CURVE_SEGMENTS // 2 + 1)
        local = np.stack([r * np.cos(arc), r * np.sin(arc)], axis=1)  # flat face on y = 0
        poly = place(local)
        corners = np.zeros(len(poly), bool)
        corners[[0, -1]] = True
        n_out = R @ np.array([0.0, -1.0])
        Ql = np.eye(2) / r**2
        pieces = [ConvexPiece(n_out[None, :], np.array([n_out @ t]), t.copy(), R @ Ql @ R.T)]
    elif kind in SOLID_KINDS:
        poly, corners, pieces, solid = _solid(cfg, kind, height, t, place)
    else:
        raise ConfigError("object.kind", f"unknown kind {kind!r} (polygon, circle, ellipse, half_disk, "
                                         f"{', '.join(SOLID_KINDS)})")
    if solid is not None:  # a mesh's height is its own; a frustum's or a bottle's is the config's
        height = float(solid.height_mm)
    color = tuple(int(c) for c in cfg.get("color_bgr", (40, 40, 200)))
    if len(color) != 3 or not all(0 <= c <= 255 for c in color):
        raise ConfigError("object.color_bgr", f"need [B, G, R] in 0..255, got {list(color)}")
    # what a renderer other than the project's own needs (capture=mujoco); the ray caster paints color_bgr
    size_key = {"polygon": "object.vertices_mm", "circle": "object.radius_mm", "ellipse": "object.axes_mm",
                "half_disk": "object.radius_mm", "cone": "object.radius_mm", "bottle": "object.profile_mm",
                "frustum": "object.vertices_mm" if cfg.get("vertices_mm") is not None else "object.radius_mm",
                "mesh": "object.file"}
    meta = {"size_key": size_key[kind]}  # the key that sets its size
    texture = cfg.get("texture")
    if texture is not None:
        if str(texture) not in TEXTURES:
            raise ConfigError("object.texture", f"need null or one of {', '.join(TEXTURES)}, got {texture!r}")
        meta["texture"] = str(texture)
    specular = float(cfg.get("specular", 0.3))
    if not 0.0 <= specular <= 1.0:
        raise ConfigError("object.specular", f"must lie in [0, 1], got {specular:g}")
    meta["specular"] = specular
    return SceneObject(name=str(cfg.name), polygon=poly, corners=corners, pieces=tuple(pieces),
                       height_mm=height, color_bgr=color, meta=meta, solid=solid)


def _mesh(cfg, t: np.ndarray, place) -> tuple:
    """``object=mesh``: the OBJ file's vertices (mm, the object's frame, z up) turned by the pose's yaw,
    moved to its (x, y) and set down on the table (lowest point at z = 0); ``object.height_mm`` is the
    mesh's own height then (build_object takes it from the solid).  One group: a convex mesh; several
    (``o``/``g`` lines): the object's convex parts (:func:`softgrasp.solids.parts_solid`)."""
    import shapely
    from shapely.geometry import MultiPoint

    from softgrasp.io.mesh import read_obj_whole_and_groups, resolve_mesh

    if not cfg.get("file"):
        raise ConfigError("object.file", "object=mesh needs a mesh file: object.file=<path.obj> (mm)")
    path = resolve_mesh(str(cfg.file))
    whole, groups = read_obj_whole_and_groups(path)
    z0 = float(whole[0][:, 2].min())
    whole, parts = [[(np.column_stack([place(V[:, :2]), V[:, 2] - z0]), T) for V, T in m]
                    for m in ([whole], [(V, T) for _, V, T in groups])]
    # convex as a whole (however its faces are grouped: an exporter's groups per material; its faces
    # turned either way, as one group's may be): one polyhedron
    vol, excess = hull_excess(*whole[0])
    if len(parts) == 1 or (vol != 0 and abs(excess) <= 1e-6):
        parts = whole
    solid = (mesh_solid(*parts[0], t, what=f"the mesh {path.name}") if len(parts) == 1 else
             parts_solid(parts, t, labels=[f"{path.name}: part {i} ({g[0]})" for i, g in enumerate(groups)]))
    # the footprint, what the object covers seen from above: the union of the parts' shadows
    shadows = [MultiPoint([tuple(p) for p in V[:, :2]]).convex_hull for V, _ in parts]
    foot = shapely.union_all(shadows, grid_size=PARTS_GRID_MM) if len(parts) > 1 else shadows[0]
    if foot.geom_type != "Polygon":  # parts apart in plan view: their common hull
        foot = MultiPoint([tuple(p) for V, _ in parts for p in V[:, :2]]).convex_hull
    poly = _ccw(np.asarray(foot.exterior.coords)[:-1])
    return poly, polygon_corners(poly), (), solid


def _vertices(cfg) -> np.ndarray:
    """``object.vertices_mm`` (K, 2) mm in the shape's local frame, checked: a simple polygon."""
    try:
        verts = np.asarray([[float(x) for x in v] for v in cfg.vertices_mm], dtype=float)
    except (TypeError, ValueError):
        raise ConfigError("object.vertices_mm", f"need a list of [x, y] numbers in mm, got {cfg.vertices_mm}") from None
    _validate_polygon(verts, "object.vertices_mm")
    return verts


def _positive(cfg, key: str) -> float:
    v = cfg.get(key)
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ConfigError(f"object.{key}", f"need a number in mm, got {v!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise ConfigError(f"object.{key}", f"must be > 0, got {v:g}")
    return v


def _solid(cfg, kind: str, height: float, t: np.ndarray, place) -> tuple:
    """(footprint polygon, its corners, no 2-D pieces, the Solid) of a frustum, cone or bottle
    (:mod:`softgrasp.solids`); the footprint is what the object covers seen from above."""
    th = np.linspace(0.0, 2 * np.pi, _CURVE_SEGMENTS, endpoint=False)
    ring = np.stack([np.cos(th), np.sin(th)], axis=1)
    if kind == "mesh":
        return _mesh(cfg, t, place)
    if kind == "bottle":
        profile = check_profile(cfg.get("profile_mm") or [], height)
        solid = bottle_solid(profile, t, SECTION_TOL_MM, _CURVE_SEGMENTS)
        poly = t + float(profile[:, 1].max()) * ring
        return poly, np.zeros(len(poly), bool), (), solid
    top = cfg.get("top_scale")
    if kind == "cone":
        if top not in (None, 0, 0.0):
            raise ConfigError("object.top_scale", f"a cone comes to a point (top_scale 0), got {top}: "
                                                  "use object=frustum for a truncated one")
        top = 0.0
    try:
        top = float(1.0 if top is None else top)
    except (TypeError, ValueError):
        raise ConfigError("object.top_scale", f"need a number, got {top!r}") from None
    if not (np.isfinite(top) and 0.0 <= top <= 4.0):
        raise ConfigError("object.top_scale", f"the top's size over the base's, in [0, 4], got {top:g}")
    circular = kind == "cone" or cfg.get("vertices_mm") is None
    if circular:
        r = _positive(cfg, "radius_mm")
        base = place(r * ring)
        # the renderer's section: the inscribed N-gon within SECTION_TOL_MM of the base circle (smaller above)
        N = inscribed_sides(r, SECTION_TOL_MM)
        a = np.arange(N) * 2 * np.pi / N
        render = [place(r * np.stack([np.cos(a), np.sin(a)], axis=1))]
    else:
        base = _ccw(place(_vertices(cfg)))
        render = convex_pieces(base)

    def section(z: float) -> np.ndarray:
        return t + (1.0 - (1.0 - top) * z / height) * (base - t)

    solid = frustum_solid([_halfplanes(p) for p in render], t, height, top, section, circular,
                          float(np.hypot(*(np.vstack([base, section(height)]) - t).T).max()), kind)
    shape = Polygon(base).union(Polygon(section(height))) if top > 0 else Polygon(base)
    if shape.geom_type != "Polygon":  # a top moved clear of the base (an origin outside it): the hull covers both
        shape = shape.convex_hull
    poly = _ccw(np.asarray(shape.exterior.coords)[:-1])
    return poly, (np.zeros(len(poly), bool) if circular else polygon_corners(poly)), (), solid
