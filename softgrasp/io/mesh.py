"""Read a triangle mesh from a Wavefront OBJ file (``object=mesh object.file=...``): vertices in mm.

Only what a shape needs is read: ``v x y z`` and ``f a b c ...`` lines (1-based or negative
indices, ``a/b/c`` forms; a polygon face is split into a fan of triangles); everything else
(normals, texture coordinates, materials) is ignored, and groups (``o``/``g``) only split the faces
into pieces for :func:`read_obj_pieces`.  A bad line is refused in one line naming the file and the
line.  :func:`write_obj` writes convex pieces (a dataset's ``truth.mesh``, DESIGN §3), one group
each.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from softgrasp.errors import InputError

__all__ = ["read_obj", "read_obj_pieces", "read_obj_groups", "read_obj_whole_and_groups", "write_obj", "convex_piece_mesh", "resolve_mesh", "MESH_DIR",
           "MAX_TRIANGLES"]

#: meshes shipped with softgrasp, found by file name (``object.file=twisted_hex.obj``)
MESH_DIR = Path(__file__).resolve().parent.parent / "meshes"
#: the most triangles a mesh object may have: each is a half-space the renderer tests per ray (its
#: convex hull's facets) and a plane the slicer crosses; past this, simplify it first
MAX_TRIANGLES = 20_000


def resolve_mesh(name: str) -> Path:
    """A mesh file from a path, or from a name among the meshes shipped with softgrasp."""
    p = Path(str(name)).expanduser()
    if p.is_file():
        return p
    cand = MESH_DIR / str(name)
    if cand.is_file():
        return cand
    shipped = sorted(f.name for f in MESH_DIR.glob("*.obj"))
    raise InputError(str(name), f"no such mesh file (and none of that name shipped with softgrasp: "
                                f"{', '.join(shipped) or 'none'})")


def read_obj(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float, triangles (T, 3) int) of an OBJ file."""
    verts, tris, _, _ = _parse_obj(Path(path))
    return verts, tris


def read_obj_pieces(path: str | Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The OBJ file's groups (``o``/``g`` lines; faces before the first group are one piece) as
    (vertices (V, 3), triangles (T, 3) indexing them), each with the vertices its faces use."""
    return [(V, T) for _, V, T in read_obj_groups(path)]


def read_obj_groups(path: str | Path) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """:func:`read_obj_pieces` with each group's label: its ``o``/``g`` line as written (``o piece0``),
    or "the faces before the first o/g line"."""
    return read_obj_whole_and_groups(path)[1]


def read_obj_whole_and_groups(path: str | Path) -> tuple[tuple[np.ndarray, np.ndarray], list]:
    """(:func:`read_obj`, :func:`read_obj_groups`) of one reading of the file."""
    verts, tris, group, label = _parse_obj(Path(path))
    return (verts, tris), _groups(verts, tris, group, label)


def _groups(verts: np.ndarray, tris: np.ndarray, group: np.ndarray, label: dict[int, str]) -> list:
    """Each group's (label, its vertices, its triangles indexing them)."""
    out = []
    for g in dict.fromkeys(group.tolist()):
        t = tris[group == g]
        used, inv = np.unique(t, return_inverse=True)
        out.append((label.get(g, "the faces before the first o/g line"), verts[used], inv.reshape(t.shape)))
    return out


def convex_piece_mesh(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The convex hull of ``vertices`` (V, 3) as (its vertices, triangles turned outward: counter-clockwise
    seen from outside)."""
    from scipy.spatial import ConvexHull

    V = np.asarray(vertices, float)
    h = ConvexHull(V)
    used, inv = np.unique(h.simplices, return_inverse=True)
    T = inv.reshape(h.simplices.shape).copy()
    P = V[used]
    n = np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]])
    flip = np.einsum("ij,ij->i", n, h.equations[:, :3]) < 0  # qhull's facet normals point outward
    T[flip] = T[flip][:, ::-1]
    return P, T


def write_obj(path: str | Path, pieces: list[tuple[np.ndarray, np.ndarray]], comment: str = "") -> None:
    """Write ``pieces`` ((V, 3) vertices, (T, 3) triangles each) as one OBJ file, a group ``o piece<i>``
    each, coordinates to 17 significant digits (exact), atomically."""
    from softgrasp.io.atomic import write_text

    lines = [f"# {c}" for c in comment.splitlines()] if comment else []
    base = 1
    for i, (V, T) in enumerate(pieces):
        V, T = np.asarray(V, float), np.asarray(T, int)
        lines.append(f"o piece{i}")
        lines += ["v " + " ".join(f"{c:.17g}" for c in v) for v in V.tolist()]
        lines += ["f " + " ".join(str(base + k) for k in t) for t in T.tolist()]
        base += len(V)
    write_text(Path(path), "\n".join(lines) + "\n")


def _parse_obj(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[int, str]]:
    """(vertices, triangles, each triangle's group number, each group's o/g line) of an OBJ file, checked."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise InputError(str(path), f"cannot read it: {e.strerror or e}") from None
    verts: list[list[float]] = []
    tris: list[list[int]] = []
    group: list[int] = []
    label: dict[int, str] = {}
    g = 0
    for ln, line in enumerate(text.splitlines(), start=1):
        parts = line.split("#", 1)[0].split()
        if not parts:
            continue
        if parts[0] in ("o", "g") and group and group[-1] == g:
            g += 1  # a new piece (a group line before any face of the current one starts nothing)
        if parts[0] in ("o", "g"):
            label[g] = f"{' '.join(parts)} (line {ln})"  # the last such line before the group's faces
        if parts[0] == "v":
            try:
                xyz = [float(t) for t in parts[1:4]]
            except ValueError:
                raise InputError(str(path), f"a vertex needs three numbers, got {' '.join(parts[1:4])!r}", ln) from None
            if len(xyz) != 3 or not np.all(np.isfinite(xyz)):
                raise InputError(str(path), f"a vertex needs three finite numbers, got {' '.join(parts[1:])!r}", ln)
            verts.append(xyz)
        elif parts[0] == "f":
            idx = []
            for tok in parts[1:]:
                try:
                    k = int(tok.split("/")[0])
                except ValueError:
                    raise InputError(str(path), f"a face index must be an integer, got {tok!r}", ln) from None
                k = k - 1 if k > 0 else len(verts) + k
                if not 0 <= k < len(verts):
                    raise InputError(str(path), f"face index {tok} names no vertex defined above it "
                                                f"({len(verts)} so far)", ln)
                idx.append(k)
            if len(idx) < 3:
                raise InputError(str(path), f"a face needs at least 3 vertices, got {len(idx)}", ln)
            tris += [[idx[0], idx[i], idx[i + 1]] for i in range(1, len(idx) - 1)]
            group += [g] * (len(idx) - 2)
            if len(tris) > MAX_TRIANGLES:
                raise InputError(str(path), f"more than {MAX_TRIANGLES} triangles: simplify the mesh first", ln)
    if len(verts) < 4 or not tris:
        raise InputError(str(path), f"need a closed mesh (at least 4 vertices and a face), got {len(verts)} "
                                    f"vertices and {len(tris)} triangles")
    return np.asarray(verts, float), np.asarray(tris, int), np.asarray(group, int), label
