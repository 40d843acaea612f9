"""Which faces of each scene mesh the renderer may cull without changing a pixel (docs/CONVENTIONS.md).

The renderer draws surfaces two-sided, as the ray casting of ``camloop compare`` sees them. For a
mesh whose surface is closed and consistently wound that costs time for nothing: along any ray from
a point outside it, the first crossing of a closed surface enters it, through a face seen from its
front, so its back faces are never the first hit and culling them changes nothing; from a point
inside, the first crossing leaves it, through a face seen from behind, and its *front* faces may be
culled instead. Exactly:

- The generalized winding number ``w(p)`` of a closed, consistently wound surface is an integer
  that changes by one across the surface, rising where a ray crosses a face seen from its front. A
  ray starting where ``w`` is at its minimum over space can only rise at its first crossing (front
  face: cull back faces); one starting at the maximum only fall (back face: cull front faces).
- Every connected part of the mesh is taken to be an embedded surface (no self-intersections, as a
  modelled solid's boundary is). When all parts have the same orientation (signed volume), ``w`` is
  0 outside all parts and grows with each outward-wound part containing ``p`` (falls with each
  inward-wound one): the minimum (outward) or the maximum (inward) is the outside, and inside a
  single part is the other extreme.
- A camera sees its scene from its near plane, not its centre: a camera counts as being where its
  centre is only when no surface comes closer to the centre than the near plane's farthest corner.

So per mesh, from every pose of every camera the renderer draws: ``"back"`` when every camera is at
the minimum of ``w``, ``"front"`` when every camera is at its maximum, else ``"none"`` (two-sided; an
open surface, a mesh wound inconsistently, cameras on both sides or too close). A render with this
culling is the two-sided render; ``camloop compare`` still follows what manifest.json records (the
pixels whose analytic hit is a culled side are left out, see :func:`culled_sides`), so a surface that
breaks the assumption (a self-intersecting part) shows there as skipped pixels, never as an error.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import trimesh
from numpy.typing import NDArray

from pipeline.geometry.camera import Intrinsics

__all__ = ["CULL_MODES", "CameraPath", "closed_orientation", "near_plane_radius", "winding_numbers",
           "surface_clearance", "capped_surface", "choose_culling", "culled_sides", "culling_record",
           "recorded_culling"]

CULL_MODES = ("none", "back", "front")
"""Per mesh: draw both sides, cull back faces, cull front faces (the camera is inside)."""
_SIDE = {"none": 0, "back": 1, "front": -1}
_VOLUME_EPS = 1e-12     # relative to the bounding box volume: a flat closed sheet is not a solid
_WINDING_TOL = 0.25     # distance from an integer beyond which a winding number is not trusted
_BRUTE_FORCE_PAIRS = 20_000_000   # camera-triangle pairs beyond which clearances come from a BVH
_CHUNK = 1 << 18        # point-triangle pairs per numpy block (about 50 MB of temporaries)


class CameraPath:
    """The poses of one camera the renderer draws, and the pinhole it draws them with.

    Parameters
    ----------
    T_world_cam : (N, 4, 4) float64
        OpenCV camera poses.
    intrinsics : Intrinsics
        The drawn camera (for a distorted camera, the wider pinhole its lens resampler renders).
    """

    def __init__(self, T_world_cam: NDArray[np.float64], intrinsics: Intrinsics):
        self.T_world_cam = np.asarray(T_world_cam, dtype=np.float64).reshape(-1, 4, 4)
        self.intrinsics = intrinsics


def closed_orientation(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> int:
    """+1 when the surface is closed, consistently wound and every connected part wound outward
    (positive signed volume); -1 when all are wound inward; 0 otherwise (open, inconsistent, mixed).

    Vertices at exactly the same position are one vertex (a glTF file splits them along texture
    seams; see :func:`_welded`).

    Parameters
    ----------
    vertices : (V, 3) float64
        World coordinates (a mirroring pose flips the winding: decide in the frame that is drawn).
    faces : (F, 3) int
    """
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        return 0
    unique, f = _welded(vertices, faces)
    if len(f) == 0:
        return 0
    n = np.int64(len(unique))
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    keys = directed[:, 0] * n + directed[:, 1]
    reverse = directed[:, 1] * n + directed[:, 0]
    keys_sorted = np.sort(keys)
    # Closed and consistently wound: every directed edge once, and its reverse once.
    if np.any(keys_sorted[1:] == keys_sorted[:-1]):
        return 0
    if not np.all(_contains(keys_sorted, reverse)):
        return 0
    labels = _components(f, int(n))
    tri = unique[f] - unique.mean(axis=0)
    volume6 = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))
    per_part = np.bincount(labels[f[:, 0]], weights=volume6)
    extent = np.ptp(unique, axis=0)
    eps = 6.0 * _VOLUME_EPS * max(float(np.prod(extent)), float(np.max(extent)) ** 3)
    if np.all(per_part > eps):
        return 1
    if np.all(per_part < -eps):
        return -1
    return 0


def _contains(sorted_keys: NDArray[np.int64], keys: NDArray[np.int64]) -> NDArray[np.bool_]:
    """(K,) bool: which ``keys`` are in ``sorted_keys`` (sorted, non-empty)."""
    pos = np.minimum(np.searchsorted(sorted_keys, keys), len(sorted_keys) - 1)
    return sorted_keys[pos] == keys


def _welded(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """``(unique (U, 3), faces (F', 3))``: vertices at exactly the same position as one vertex, and
    the triangles left with a repeated vertex dropped (they have no area).

    Only exact equality: vertices that differ in the last bits (the seam of a generated sphere) are
    not shared on the GPU either, and its rasteriser may leave a crack between them."""
    unique, inverse = np.unique(vertices, axis=0, return_inverse=True)
    f = inverse.reshape(-1)[faces]
    return unique, f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]


def _components(faces: NDArray[np.int64], n_vertices: int) -> NDArray[np.int64]:
    """(V,) connected-part label of every vertex (parts joined through the triangles' edges)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rows = np.concatenate([faces[:, 0], faces[:, 1]])
    cols = np.concatenate([faces[:, 1], faces[:, 2]])
    graph = coo_matrix((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(n_vertices, n_vertices))
    return connected_components(graph, directed=False)[1].astype(np.int64)


def near_plane_radius(intrinsics: Intrinsics, znear: float) -> float:
    """Distance from the camera centre to the farthest corner of its near-plane rectangle (metres).

    The image spans pixel coordinates -0.5 .. W - 0.5 (first pixel centre at 0, docs/CONVENTIONS.md).
    """
    dx = max(intrinsics.cx + 0.5, intrinsics.width - 0.5 - intrinsics.cx) / intrinsics.fx
    dy = max(intrinsics.cy + 0.5, intrinsics.height - 0.5 - intrinsics.cy) / intrinsics.fy
    return float(znear) * math.sqrt(1.0 + dx * dx + dy * dy)


def winding_numbers(points: NDArray[np.float64], vertices: NDArray[np.float64],
                    faces: NDArray[np.int64]) -> NDArray[np.float64]:
    """(P,) float64 generalized winding numbers of a triangle mesh at ``points`` (P, 3).

    The sum of the triangles' signed solid angles over 4 pi (Van Oosterom and Strackee 1983): 1
    inside a closed surface wound outward (counter-clockwise seen from outside), 0 outside, -1
    inside one wound inward; fractional near an open surface.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    out = np.zeros(len(points))
    step = max(1, _CHUNK // max(1, len(points)))
    for start in range(0, len(tri), step):
        t = tri[start:start + step]                                   # (T, 3, 3)
        a = t[None, :, 0, :] - points[:, None, :]                      # (P, T, 3)
        b = t[None, :, 1, :] - points[:, None, :]
        c = t[None, :, 2, :] - points[:, None, :]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("ptk,ptk->pt", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ptk,ptk->pt", a, b) * lc + np.einsum("ptk,ptk->pt", b, c) * la
               + np.einsum("ptk,ptk->pt", c, a) * lb)
        out += 2.0 * np.arctan2(det, den).sum(axis=1)
    return out / (4.0 * np.pi)


def surface_clearance(points: NDArray[np.float64], vertices: NDArray[np.float64],
                      faces: NDArray[np.int64]) -> NDArray[np.float64]:
    """(P,) float64 lower bound of the distance from each point (P, 3) to the triangles: the distance
    to the nearest triangle's axis-aligned bounding box (0 inside one)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    out = np.full(len(points), np.inf)
    step = max(1, _CHUNK // max(1, len(tri)))
    for start in range(0, len(points), step):
        p = points[start:start + step, None, :]
        gap = np.maximum(np.maximum(lo[None] - p, p - hi[None]), 0.0)       # (p, F, 3)
        out[start:start + step] = np.sqrt(np.einsum("pfk,pfk->pf", gap, gap).min(axis=1))
    return out


def _camera_regions(centres: NDArray[np.float64], radius: NDArray[np.float64], vertices: NDArray[np.float64],
                    faces: NDArray[np.int64]) -> NDArray[np.float64] | None:
    """(P,) winding number at every camera centre, or None when a surface may come within a camera's
    ``radius`` (its near plane may cut the surface) or a winding number is not near an integer.

    Consecutive centres whose surface-free balls (:func:`surface_clearance`, or the exact distance
    for large inputs) overlap are in one region: the winding number is computed once per run of them.
    """
    if len(centres) * len(faces) <= _BRUTE_FORCE_PAIRS:
        clearance = surface_clearance(centres, vertices, faces)
    else:   # a large mesh and a long trajectory: exact distances through a hierarchy instead
        from pipeline.reconstruct.bvh import TriangleBVH

        clearance = TriangleBVH(vertices, faces).query(centres)[0]
    if np.any(clearance <= radius):
        return None
    gap = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    starts = np.concatenate([[0], np.flatnonzero(gap >= clearance[:-1] + clearance[1:]) + 1])
    w = winding_numbers(centres[starts], vertices, faces)
    if np.any(np.abs(w - np.round(w)) > _WINDING_TOL):
        return None
    run = np.cumsum(np.isin(np.arange(len(centres)), starts)) - 1
    return np.round(w)[run]


def _mesh_culling(vertices: NDArray[np.float64], faces: NDArray[np.int64], centres: NDArray[np.float64],
                  radius: NDArray[np.float64]) -> str:
    """One mesh's mode in :data:`CULL_MODES` for cameras at ``centres`` (P, 3) with near-plane radii.

    An open mesh is decided as its capped surface (:func:`capped_surface`) when no camera can see a
    cap from the side its mode would keep: then a ray's first crossing is never a cap, so it is on
    the mesh itself, and the mesh's culled side is never the first hit (the holes stay unseen).
    """
    if len(centres) == 0:
        return "none"
    vertices, faces, caps = capped_surface(vertices, faces)
    if faces is None:
        return "none"
    surface = np.concatenate([faces, caps])
    sign = closed_orientation(vertices, surface)
    if sign == 0:
        return "none"
    if len(caps) and not (_caps_unseen(vertices[caps], centres, radius, "back")
                          or _caps_unseen(vertices[caps], centres, radius, "front")):
        return "none"      # some camera sees a hole (or a cap edge-on): whatever the mode, not exact
    w = _camera_regions(centres, radius, vertices, surface)
    if w is None:
        return "none"
    mode = "none"
    if np.all(w == 0):
        mode = "back" if sign > 0 else "front"
    # Inside: the other extreme of w only when there is a single part to be inside of.
    elif np.all(w == sign) and _single_part(vertices, surface):
        mode = "front" if sign > 0 else "back"
    if mode != "none" and len(caps) and not _caps_unseen(vertices[caps], centres, radius, mode):
        return "none"
    return mode


def capped_surface(vertices: NDArray[np.float64], faces: NDArray[np.int64]
                   ) -> tuple[NDArray[np.float64], NDArray[np.int64] | None, NDArray[np.int64]]:
    """``(vertices (U, 3), faces (F', 3), caps (C, 3))``: the welded surface (:func:`_welded`) and a fan
    of triangles closing each hole, wound so that surface + caps is consistently wound where the
    surface is; ``faces`` None when the surface is wound inconsistently or its boundary is not a set
    of simple loops (a vertex with two boundary edges leaving it).
    """
    unique, f = _welded(np.asarray(vertices, dtype=np.float64).reshape(-1, 3),
                        np.asarray(faces, dtype=np.int64).reshape(-1, 3))
    none = np.zeros((0, 3), np.int64)
    if len(f) == 0:
        return unique, None, none
    n = np.int64(len(unique))
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    keys = np.sort(directed[:, 0] * n + directed[:, 1])
    if np.any(keys[1:] == keys[:-1]):
        return unique, None, none
    open_edges = directed[~_contains(keys, directed[:, 1] * n + directed[:, 0])]
    if len(open_edges) == 0:
        return unique, f, none
    following = dict(zip(open_edges[:, 0].tolist(), open_edges[:, 1].tolist()))
    if len(following) != len(open_edges):
        return unique, None, none
    caps, apexes = [], []
    while following:
        start, loop = next(iter(following)), []
        vertex = start
        while vertex in following:
            loop.append(vertex)
            vertex = following.pop(vertex)
        if vertex != start:
            return unique, None, none
        # A fan from the loop's centroid (a new vertex): flat where the hole is, whatever its outline.
        # The loop runs along the surface's edges; its caps hold each edge reversed.
        apex = len(unique) + len(apexes)
        apexes.append(unique[loop].mean(axis=0))
        caps += [(apex, loop[(i + 1) % len(loop)], loop[i]) for i in range(len(loop))]
    return (np.concatenate([unique, np.asarray(apexes)]), f,
            np.asarray(caps, dtype=np.int64).reshape(-1, 3))


def _caps_unseen(caps: NDArray[np.float64], centres: NDArray[np.float64], radius: NDArray[np.float64],
                 mode: str) -> bool:
    """Every camera sees every cap (C, 3, 3) from the side ``mode`` culls (beyond its near-plane radius):
    then no cap can be a ray's first crossing. Caps without area are never crossed."""
    normal = np.cross(caps[:, 1] - caps[:, 0], caps[:, 2] - caps[:, 0])
    length = np.linalg.norm(normal, axis=1)
    keep = length > 1e-12 * max(1.0, float(np.max(np.abs(caps)))) ** 2
    if not np.any(keep):
        return True
    normal = normal[keep] / length[keep, None]
    side = np.einsum("pck,ck->pc", centres[:, None, :] - caps[keep][None, :, 0, :], normal)
    if mode == "back":       # the camera behind every cap: caps are back faces, never a first crossing
        return bool(np.all(side < -radius[:, None]))
    return bool(np.all(side > radius[:, None]))


def _single_part(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> bool:
    unique, f = _welded(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64))
    labels = _components(f, len(unique))
    return bool(np.all(labels[f[:, 0]] == labels[f[0, 0]]))


def choose_culling(meshes: Sequence[trimesh.Trimesh], cameras: Sequence[CameraPath], znear: float) -> tuple[str, ...]:
    """Per mesh (world coordinates, scene order), the faces that can be culled for every pose of
    every camera without changing a pixel: a mode of :data:`CULL_MODES` (see the module docstring).

    Parameters
    ----------
    meshes : sequence of trimesh.Trimesh
        In world coordinates (``Scene.world_meshes()``; geometry only is read).
    cameras : sequence of CameraPath
        Every camera the renderer draws, with all its poses.
    znear : float
        The renderer's near plane (metres).
    """
    centres = np.concatenate([c.T_world_cam[:, :3, 3] for c in cameras]) if cameras else np.zeros((0, 3))
    radius = np.concatenate([np.full(len(c.T_world_cam), near_plane_radius(c.intrinsics, znear)) for c in cameras]
                            ) if cameras else np.zeros(0)
    # Slack for the GPU's float32 transforms.
    radius = radius * 1.01 + 1e-6
    return tuple(_mesh_culling(np.asarray(m.vertices), np.asarray(m.faces), centres, radius) for m in meshes)


def culled_sides(modes: Sequence[str], face_instance: NDArray[np.integer]) -> NDArray[np.int8]:
    """(F,) int8 per triangle of a scene's world mesh: 1 its back face is culled, -1 its front face,
    0 both drawn. ``modes`` per scene mesh (:data:`CULL_MODES`), ``face_instance`` (F,) the mesh
    index + 1 of every triangle (``Scene.world_mesh().metadata["face_instance"]``)."""
    table = np.array([0] + [_SIDE[m] for m in modes], dtype=np.int8)
    return table[np.asarray(face_instance, dtype=np.int64)]


def culling_record(modes: Sequence[str], cull_back_faces: bool = False) -> dict[str, object]:
    """manifest.json's ``renderer`` entries for the culling: ``culled_faces`` (per scene mesh, in scene
    order, a mode of :data:`CULL_MODES`) and its summary ``back_faces``: ``"drawn"`` (nothing culled),
    ``"culled"`` (every mesh's back faces, e.g. ``--cull-back-faces``) or ``"per_mesh"``."""
    modes = list(modes)
    if cull_back_faces or (modes and all(m == "back" for m in modes)):
        summary = "culled"
    elif all(m == "none" for m in modes):
        summary = "drawn"
    else:
        summary = "per_mesh"
    return {"back_faces": summary, "culled_faces": modes}


def recorded_culling(renderer: dict, n_meshes: int) -> tuple[str, ...]:
    """The per-mesh modes a manifest's ``renderer`` record gives for a scene of ``n_meshes`` meshes:
    ``culled_faces`` when present (ValueError when it does not fit the scene), else every mesh as
    ``back_faces`` says (``"culled"``: back faces; anything else: none, as camloop wrote before it
    culled per mesh)."""
    modes = renderer.get("culled_faces")
    if modes is None:
        return ("back" if renderer.get("back_faces") == "culled" else "none",) * n_meshes
    if not isinstance(modes, list) or len(modes) != n_meshes or any(m not in CULL_MODES for m in modes):
        raise ValueError(f"culled_faces: must give one of {', '.join(CULL_MODES)} per scene mesh ({n_meshes}), "
                         f"got {modes!r}")
    return tuple(modes)
