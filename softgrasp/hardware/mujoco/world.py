"""The MuJoCo world that both the camera (``capture=mujoco``) and the grasp (``execute=mujoco``) use.

One builder for what is in the room, so the scene the camera sees is the scene the hand acts
in: the table (a plane, its top at z = 0), the object as its true cross-section extruded into
convex mesh pieces (:func:`add_object`) or, for an object that is not a prism (a frustum, a
bottle, a mesh: softgrasp/solids.py), its convex polyhedra as they are (:func:`add_solid_object`;
the execution's only: the camera's world builds prisms), and, for the camera, the room around
them (:func:`add_room`: floor, four walls, ceiling, lights with shadows, optional clutter on the
table).  The execution adds its hand (softgrasp/hardware/mujoco/hand.py); the camera adds the
omnidirectional camera on a visual hand (softgrasp/hardware/mujoco/omni.py).

Frames and units: world frame of docs/frames.md (x east, y north, z up, table top z = 0);
arguments in millimetres and degrees, MuJoCo inside in SI (``MM`` converts once).

Geom groups (what the background pass hides): 0 the room and the clutter, 1 the hand and
the arm, 2 the object.  Room, walls and the visual hand do not collide (contype 0), so adding
them changes nothing in the physics of a grasp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Sequence

import mujoco
import numpy as np

__all__ = ["WorldLook", "MM", "OBJECT_GROUP", "new_spec", "add_table", "add_object", "add_solid_object",
           "convex_vertices", "add_room", "prism_mesh", "texture_image"]

MM = 1e-3  # metres per millimetre: MuJoCo works in SI
ROOM_GROUP, HAND_GROUP, OBJECT_GROUP = 0, 1, 2


@dataclass
class WorldLook:
    """How the world looks to a renderer (config ``capture.world``; physics ignores all of it).

    Colours are [B, G, R] 0..255 like every colour in softgrasp.
    """

    wall: Literal["plain", "stripes", "checker"] = "plain"
    """The walls: a plain paint, vertical stripes (15 cm, three colours) or a 20 cm checker."""
    wall_bgr: Sequence[int] = (150, 165, 175)
    """The plain wall's colour (a warm off-white); stripes and checker vary around it."""
    room_half_mm: float = 1200.0
    """Half the side of the square room; the table is in its middle."""
    table_half_mm: float = 700.0
    """Half the side of the square table top."""
    shadows: bool = True
    """The key light casts shadows (the object's on the table, the hand's)."""
    clutter: int = 0
    """Boxes and cylinders placed on the table outside the camera's circle (seeded)."""
    clutter_seed: int = 0


def new_spec(name: str) -> mujoco.MjSpec:
    """An empty MjSpec in SI units."""
    spec = mujoco.MjSpec()
    spec.modelname = name
    return spec


def add_table(spec: mujoco.MjSpec, friction: float, look: WorldLook | None = None) -> None:
    """The table top: a plane at z = 0 (collides as an infinite plane; drawn as a square)."""
    half = (look.table_half_mm if look else 1000.0) * MM
    kw = {}
    if look is not None:
        kw["material"] = _material(spec, "table", texture_image("checker", (135, 140, 140), cells=2,
                                                                 other_bgr=(95, 100, 100)),
                                   texrepeat=(2 * half / 0.08, 2 * half / 0.08))
    spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[half, half, 0.01],
                            friction=[friction, 0.005, 0.0001], rgba=[0.6, 0.6, 0.6, 1], **kw)


def prism_mesh(ring_m: np.ndarray, height_m: float) -> tuple[list[float], list[int]]:
    """Vertices and outward-wound triangles of a convex prism over a CCW ring (metres)."""
    k = len(ring_m)
    verts = np.concatenate([np.c_[ring_m, np.zeros(k)], np.c_[ring_m, np.full(k, height_m)]])
    faces: list[int] = []
    for i in range(1, k - 1):
        faces += [0, i + 1, i]  # bottom cap, facing down
        faces += [k, k + i, k + i + 1]  # top cap, facing up
    for i in range(k):
        j = (i + 1) % k
        faces += [i, j, k + j, i, k + j, k + i]  # side quad, normal = edge × z (outward)
    return verts.ravel().tolist(), faces


def _prism_texcoords(ring_m: np.ndarray, height_m: float, tile_m: float, s0: float
                     ) -> tuple[list[float], list[int], float]:
    """Texture coordinates of :func:`prism_mesh`'s faces: sides unrolled along the perimeter
    (s, from ``s0``) and up the height (t), caps by x, y; one texture tile is ``tile_m``.

    Returns (texcoords (2 per entry), an index per face corner, the perimeter's end s)."""
    k = len(ring_m)
    uv: list[float] = []
    idx: list[int] = []

    def add(s: float, t: float) -> int:
        uv.extend((s, t))
        return len(uv) // 2 - 1

    cap = [add(x / tile_m, y / tile_m) for x, y in ring_m]
    for i in range(1, k - 1):
        idx += [cap[0], cap[i + 1], cap[i]]
        idx += [cap[0], cap[i], cap[i + 1]]
    s = s0
    for i in range(k):
        j = (i + 1) % k
        s1 = s + float(np.linalg.norm(ring_m[j] - ring_m[i])) / tile_m
        a, b = add(s, 0.0), add(s1, 0.0)
        c, d = add(s1, height_m / tile_m), add(s, height_m / tile_m)
        idx += [a, b, c, a, c, d]
        s = s1
    return uv, idx, s


def add_object(spec: mujoco.MjSpec, pieces_mm: Sequence[np.ndarray], height_mm: float, centroid_mm: np.ndarray,
               *, density: float, friction: float, free: bool = True, color_bgr: Sequence[int] = (40, 40, 200),
               texture: str | None = None, specular: float = 0.3, look: bool = False) -> mujoco.MjsBody:
    """The object: one body at the cross-section's centroid on the table, a convex mesh per piece.

    ``pieces_mm`` are CCW convex rings in world mm (the cross-section's convex decomposition,
    :func:`softgrasp.objects.convex_pieces`: simplified within a stated tolerance, so a polygon of
    many vertices is few mesh vertices; a piece per triangle of a non-convex one).
    With ``look`` the pieces get a material (``color_bgr``, ``texture``: None, ``"wood"``,
    ``"checker"`` or ``"print"``, ``specular`` highlights) and texture coordinates; the physics
    (mesh, density, friction) is the same either way.
    """
    cen = np.asarray(centroid_mm, float)
    body = spec.worldbody.add_body(name="object", pos=[cen[0] * MM, cen[1] * MM, 0.0])
    if free:
        body.add_freejoint(name="object_free")
    mat = None
    if look:
        img = texture_image(texture or "flat", color_bgr)
        mat = _material(spec, "object", img, specular=specular, shininess=0.6, texrepeat=(1.0, 1.0))
    s = 0.0
    rgba = [c / 255.0 for c in reversed(list(color_bgr))] + [1.0]
    for i, piece in enumerate(pieces_mm):
        ring = (np.asarray(piece, float) - cen) * MM
        verts, faces = prism_mesh(ring, height_mm * MM)
        mesh = spec.add_mesh(name=f"object_mesh{i}", uservert=verts, userface=faces)
        if look:
            uv, fidx, s = _prism_texcoords(ring, height_mm * MM, 0.06, s)
            mesh.usertexcoord = uv
            mesh.userfacetexcoord = fidx
        # Friction here only matters against the table: fingertip geoms have priority,
        # so tip–object contacts use exactly the tip's μ_f, condim and solref.
        kw = {"material": mat, "rgba": [1, 1, 1, 1]} if mat else {"rgba": rgba}
        body.add_geom(name=f"object{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"object_mesh{i}",
                      density=density, friction=[friction, 0.005, 0.0001], group=OBJECT_GROUP, **kw)
    return body


def convex_vertices(A: np.ndarray, b: np.ndarray, tol_mm: float = 1e-6) -> np.ndarray:
    """The vertices (V, 3) of the bounded convex polyhedron {p : A p <= b} (mm), each once.

    The interior point qhull needs is the Chebyshev centre (the centre of the largest ball inside,
    a linear programme); a vertex where more than three planes meet (a cone's apex) comes out of
    the intersection once per plane triple and is merged within ``tol_mm``.  ValueError when the
    polyhedron is empty, flat or unbounded.
    """
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection

    A, b = np.asarray(A, float), np.asarray(b, float)
    norm = np.linalg.norm(A, axis=1)
    # max r  s.t.  a_i·c + r |a_i| <= b_i
    lp = linprog(np.r_[0.0, 0.0, 0.0, -1.0], A_ub=np.column_stack([A, norm]), b_ub=b,
                 bounds=[(None, None)] * 3 + [(0.0, None)], method="highs")
    if lp.status != 0 or lp.x[3] <= 1e-9:
        raise ValueError(f"the polyhedron has no interior ({lp.message if lp.status else 'inradius 0'})")
    hs = HalfspaceIntersection(np.column_stack([A, -b]), lp.x[:3])
    pts = hs.intersections[np.all(np.isfinite(hs.intersections), axis=1)]
    keep = np.empty((0, 3))
    for p in pts:  # a few hundred points at most (a bottle's 131-gon piece): pairwise is cheap
        if not len(keep) or np.min(np.linalg.norm(keep - p, axis=1)) > tol_mm:
            keep = np.vstack([keep, p])
    return keep


def _wrapped_texcoords(verts_m: np.ndarray, faces: np.ndarray, tile_m: float) -> tuple[list[float], list[int]]:
    """Texture coordinates of a convex piece's triangles (``verts_m`` (V, 3) about the object's vertical
    axis, metres): the surface unrolled round the axis (s: arc length at the piece's mean radius, so a
    bottle's pieces each keep their own scale) and up it (t: height), one texture tile ``tile_m``; each face corner its own entry, so a triangle across
    the unrolling's seam (at -x) takes its corners' angles from one side of it.  Returns (texcoords, 2
    per entry; an index per face corner)."""
    ang = np.arctan2(verts_m[:, 1], verts_m[:, 0])
    r = float(np.mean(np.hypot(verts_m[:, 0], verts_m[:, 1]))) or tile_m
    a = ang[faces]  # (T, 3)
    seam = a.max(axis=1) - a.min(axis=1) > np.pi  # corners on both sides of ±π
    a = np.where(seam[:, None] & (a < 0), a + 2 * np.pi, a)
    st = np.stack([a * r / tile_m, verts_m[faces, 2] / tile_m], axis=2)  # (T, 3, 2)
    return st.ravel().tolist(), list(range(3 * len(faces)))


def add_solid_object(spec: mujoco.MjSpec, vertex_sets_mm: Sequence[np.ndarray], origin_mm: np.ndarray, *,
                     density: float, friction: float, free: bool = True, color_bgr: Sequence[int] | None = None,
                     specular: float = 0.3, texture: str | None = None) -> mujoco.MjsBody:
    """An object that is not a prism: one body at ``origin_mm`` (x, y) on the table, one convex mesh
    per piece from its 3-D vertices (world mm, e.g. :func:`convex_vertices` of each of
    ``Solid.solids``).  MuJoCo builds each mesh as the convex hull of its vertices, which is the
    piece itself; its mass is ``density`` × the pieces' volume, as :func:`add_object`'s.
    With ``color_bgr`` (the camera's world) the pieces get a material of that colour with
    ``specular`` highlights; with ``texture`` too (``"wood"``, ``"checker"``, ``"print"``) that
    texture, wrapped round the vertical axis through ``origin_mm`` (:func:`_wrapped_texcoords`;
    each piece is then given as its triangles, the convex hull's, turned outward).
    """
    o = np.array([float(origin_mm[0]), float(origin_mm[1]), 0.0])
    body = spec.worldbody.add_body(name="object", pos=(o * MM).tolist())
    if free:
        body.add_freejoint(name="object_free")
    look: dict = {"rgba": [200 / 255, 40 / 255, 40 / 255, 1.0]}
    if color_bgr is not None and texture:
        _material(spec, "object", texture_image(texture, color_bgr), specular=float(specular), shininess=0.6)
        look = {"material": "object", "rgba": [1, 1, 1, 1]}
    elif color_bgr is not None:  # the geom's rgba (not the default) overrides the material's colour
        spec.add_material(name="object", specular=float(specular), shininess=0.6)
        look = {"material": "object", "rgba": [c / 255.0 for c in reversed(list(color_bgr))] + [1.0]}
    for i, v in enumerate(vertex_sets_mm):
        verts = (np.asarray(v, float) - o) * MM
        if color_bgr is not None and texture:
            from softgrasp.io.mesh import convex_piece_mesh

            P, T = convex_piece_mesh(verts)
            mesh = spec.add_mesh(name=f"object_mesh{i}", uservert=P.ravel().tolist(), userface=T.ravel().tolist())
            mesh.usertexcoord, mesh.userfacetexcoord = _wrapped_texcoords(P, T, 0.06)
        else:
            spec.add_mesh(name=f"object_mesh{i}", uservert=verts.ravel().tolist())
        # as add_object's: the fingertips' priority gives tip–object contacts the tip's μ_f and condim
        body.add_geom(name=f"object{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"object_mesh{i}",
                      density=density, friction=[friction, 0.005, 0.0001], group=OBJECT_GROUP, **look)
    return body


def add_room(spec: mujoco.MjSpec, look: WorldLook, keep_out_mm: float) -> None:
    """Floor, four walls, ceiling, lights and clutter around the table (visual only: contype 0).

    ``keep_out_mm``: no clutter within this distance of the origin (the camera's circle).
    """
    wb = spec.worldbody
    vis = dict(contype=0, conaffinity=0, group=ROOM_GROUP)
    R = look.room_half_mm * MM
    floor_z, ceil_z = -0.75, 1.75  # the table top stands 75 cm above the floor
    floor = _material(spec, "floor", texture_image("flat", (60, 70, 75)))
    wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0, 0, floor_z], size=[R, R, 0.01],
                material=floor, **vis)
    wall_img = {"plain": texture_image("flat", look.wall_bgr),
                "stripes": texture_image("stripes", look.wall_bgr),
                "checker": texture_image("checker", look.wall_bgr, cells=2)}[look.wall]
    h = 0.5 * (ceil_z - floor_z)
    tile = 0.3 if look.wall == "stripes" else 0.4  # metres of wall per texture repeat
    wall = _material(spec, "wall", wall_img, texrepeat=(2 * R / tile, 2 * h / tile))
    for k, (x, y, yaw) in enumerate(((0, R, 0), (0, -R, 0), (R, 0, 90), (-R, 0, 90))):
        q = [math.cos(math.radians(yaw) / 2), 0, 0, math.sin(math.radians(yaw) / 2)]
        wb.add_geom(name=f"wall{k}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[x, y, floor_z + h], quat=q,
                    size=[R, 0.01, h], material=wall, **vis)
    ceiling = _material(spec, "ceiling", texture_image("flat", (225, 225, 225)))
    spec.material(ceiling).emission = 0.5  # a lit ceiling: the lights below it cannot reach it
    wb.add_geom(name="ceiling", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, ceil_z], size=[R, R, 0.01],
                material=ceiling, **vis)
    # a key light from above and to one side (shadows), a fill light, dim ambient
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.headlight.diffuse = [0.0, 0.0, 0.0]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    key = wb.add_light(name="key", pos=[0.4, -0.3, 1.6], dir=[-0.25, 0.19, -1.0], castshadow=bool(look.shadows),
                       type=mujoco.mjtLightType.mjLIGHT_SPOT, cutoff=80.0, exponent=1.0)
    key.diffuse, key.specular = [0.6, 0.6, 0.6], [0.5, 0.5, 0.5]
    fill = wb.add_light(name="fill", pos=[-0.8, 0.6, 1.2], dir=[0.6, -0.45, -0.7], castshadow=False,
                        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    fill.diffuse, fill.specular = [0.25, 0.25, 0.25], [0.0, 0.0, 0.0]
    spec.visual.quality.shadowsize = 1024
    rng = np.random.default_rng([int(look.clutter_seed), 7])
    cols = np.array([[60, 140, 200], [170, 120, 60], [80, 160, 90], [200, 200, 200], [50, 50, 50]])
    for i in range(int(look.clutter)):
        r = rng.uniform(keep_out_mm + 60.0, look.table_half_mm - 60.0) * MM
        a = rng.uniform(0, 2 * math.pi)
        size = rng.uniform(15.0, 45.0, 3) * MM
        c = cols[i % len(cols)]
        kind = mujoco.mjtGeom.mjGEOM_BOX if i % 2 == 0 else mujoco.mjtGeom.mjGEOM_CYLINDER
        wb.add_geom(name=f"clutter{i}", type=kind, pos=[r * math.cos(a), r * math.sin(a), size[2]],
                    size=size.tolist(), rgba=[c[2] / 255, c[1] / 255, c[0] / 255, 1], group=ROOM_GROUP)


def texture_image(kind: str, bgr: Sequence[int], cells: int = 2, other_bgr: Sequence[int] | None = None,
                  size: int = 256, seed: int = 0) -> np.ndarray:
    """A (size, size, 3) uint8 RGB texture: ``flat``, ``stripes`` (vertical, three colours),
    ``checker`` (cells × cells), ``wood`` (grain along t on ``bgr``) or ``print`` (coloured
    blocks, like a printed box).  MuJoCo textures are RGB; softgrasp colours are BGR."""
    base = np.asarray(bgr, float)[::-1]  # RGB
    u = (np.arange(size) + 0.5) / size
    if kind == "flat":
        img = np.broadcast_to(base, (size, size, 3))
    elif kind == "stripes":  # hard edges: a background edge near a silhouette is the hard case
        cols = np.stack([base, base * [0.8, 0.92, 0.85], np.minimum(base * 1.15, 255)])
        img = np.broadcast_to(cols[(np.floor(u * 3)).astype(int) % 3][None, :, :], (size, size, 3))
    elif kind == "checker":
        other = np.asarray(other_bgr, float)[::-1] if other_bgr is not None else base * 0.7
        k = (np.floor(u * cells)[:, None] + np.floor(u * cells)[None, :]).astype(int) % 2
        img = np.where(k[..., None] == 0, base, other)
    elif kind == "wood":  # rings: brightness varies along s with a slow wander along t
        rng = np.random.default_rng(seed)
        s, t = np.meshgrid(u, u)
        wander = 0.03 * np.sin(2 * np.pi * (t * 2 + rng.uniform()))
        grain = 0.5 + 0.5 * np.sin(2 * np.pi * (s + wander) * 9.0)
        img = base * (0.82 + 0.18 * grain[..., None])
    elif kind == "print":
        rng = np.random.default_rng(seed)
        pal = np.array([base, [230, 230, 230], [40, 40, 40], [30, 120, 200], [230, 190, 40]], float)
        blocks = rng.integers(0, len(pal), (8, 8))
        idx = blocks[(np.floor(u * 8)).astype(int)[:, None], (np.floor(u * 8)).astype(int)[None, :]]
        img = pal[idx]
    else:
        raise ValueError(f"texture: need flat, stripes, checker, wood or print, got {kind!r}")
    return np.ascontiguousarray(np.clip(np.rint(img), 0, 255).astype(np.uint8))


def _material(spec: mujoco.MjSpec, name: str, rgb: np.ndarray, specular: float = 0.1, shininess: float = 0.2,
              texrepeat: tuple[float, float] = (1.0, 1.0)) -> str:
    """A material named ``name`` over the RGB image ``rgb`` (a 2-D texture); returns its name."""
    h, w = rgb.shape[:2]
    tex = spec.add_texture(name=f"{name}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D, width=w, height=h, nchannel=3)
    tex.data = rgb.tobytes()
    mat = spec.add_material(name=name, specular=float(specular), shininess=float(shininess),
                            texrepeat=list(texrepeat))
    mat.textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = tex.name
    return name
