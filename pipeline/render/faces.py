"""Which triangle the rasteriser drew at each pixel centre: the scene's triangle table and the face-ID pass.

:class:`SceneTriangles` holds every triangle of a scene in the world, in the face order of
:meth:`pipeline.scene.Scene.world_mesh` (scene meshes in order, each mesh's parts in order), with
its unit face normal, its plane offset and the shading normals at its corners. :class:`FaceView`
draws the scene through pyrender a second time with a shader that writes each fragment's triangle
index (``gl_PrimitiveID`` plus the mesh's first index, 24-bit RGB; patch 5 of
:mod:`pipeline.render.pyrender_patches`), no lighting, no blending, back faces as the colour pass has
them. Its geometry is the colour pass's: the same mesh-frame vertices under the same node matrix
``T_world_mesh``, so the GPU computes the same clip coordinates and covers the same pixels (the
depth buffers of the two passes are bit-identical). The surface channels
(:mod:`pipeline.render.surface`) are then exact: the triangle comes from the rasteriser, the
geometry from float64 arithmetic on that triangle.
"""
from __future__ import annotations

import itertools
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from pipeline.geometry import conventions as _conventions
from pipeline.geometry.camera import Intrinsics
from pipeline.scene import Scene

__all__ = ["SceneTriangles", "FaceView", "MAX_FACES"]

MAX_FACES = (1 << 24) - 1
"""Triangle indices travel as 24-bit colours (index + 1; 0 = background)."""


def _unit_rows(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 3) rows scaled to unit length; zero rows (degenerate triangles) stay zero."""
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(norm > 0, v / norm, 0.0)


def _part_table(part: trimesh.Trimesh, T_world_mesh: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """One part's world corners (F, 3, 3) and corner shading normals (F, 3, 3), unit.

    Normals transform with the inverse transpose of the mesh's linear part (scale included). Parts
    coloured per face are drawn flat (pyrender cannot interpolate their colours), so their shading
    normal is the face normal.
    """
    L, t = T_world_mesh[:3, :3], T_world_mesh[:3, 3]
    faces = np.asarray(part.faces, dtype=np.int64)
    corners = (np.asarray(part.vertices, dtype=np.float64) @ L.T + t)[faces]
    face_n = _unit_rows(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]))
    if part.visual.kind == "face":
        return corners, np.repeat(face_n[:, None, :], 3, axis=1)
    vertex_n = _unit_rows(np.asarray(part.vertex_normals, dtype=np.float64) @ np.linalg.inv(L))
    return corners, vertex_n[faces]


def _part_neighbours(part: trimesh.Trimesh) -> NDArray[np.int64]:
    """(F, 3) the triangles sharing an edge with each triangle of a part (its own indices), -1 padded."""
    out = np.full((len(part.faces), 3), -1, dtype=np.int64)
    pairs = np.asarray(part.face_adjacency, dtype=np.int64).reshape(-1, 2)
    pairs = np.concatenate([pairs, pairs[:, ::-1]])
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    start = np.searchsorted(pairs[:, 0], pairs[:, 0], side="left")
    slot = np.arange(len(pairs)) - start
    keep = slot < 3                                   # non-manifold edges: the first three neighbours
    out[pairs[keep, 0], slot[keep]] = pairs[keep, 1]
    return out


@dataclass(frozen=True, eq=False)
class SceneTriangles:
    """Every triangle of a scene in the world, indexed like the face-ID pass and ``Scene.world_mesh()``.

    Attributes
    ----------
    corners : (F, 3, 3) float64
        Vertices a, b, c of each triangle, world metres.
    normals : (F, 3) float64
        Unit ``(b - a) x (c - a)`` (the winding's side; zero for a degenerate triangle).
    offsets : (F,) float64
        ``n . a``: the plane is ``n . p = offset``.
    corner_normals : (F, 3, 3) float64
        Unit shading normals at a, b, c (the vertex normals pyrender lights with), world frame.
    mesh_first_face : (M + 1,) int64
        Index of each scene mesh's first triangle (and F at the end).
    neighbours : (F, 3) int64
        The triangles sharing an edge with each one (within its part), -1 where there are fewer.
    """

    corners: NDArray[np.float64]
    normals: NDArray[np.float64]
    offsets: NDArray[np.float64]
    corner_normals: NDArray[np.float64]
    mesh_first_face: NDArray[np.int64]
    neighbours: NDArray[np.int64]

    @classmethod
    def from_scene(cls, scene: Scene) -> SceneTriangles:
        """The triangle table of a loaded scene (meshes, then each mesh's parts, in order)."""
        corners, shading, neighbours, first, offset = [], [], [], [0], 0
        for mesh in scene.meshes:
            for part in mesh.parts:
                c, n = _part_table(part, mesh.T_world_mesh)
                corners.append(c)
                shading.append(n)
                nb = _part_neighbours(part)
                neighbours.append(np.where(nb >= 0, nb + offset, -1))
                offset += len(part.faces)
            first.append(first[-1] + sum(len(p.faces) for p in mesh.parts))
        corner_arr = np.concatenate(corners)
        if len(corner_arr) > MAX_FACES:
            raise ValueError(f"scene: at most {MAX_FACES} triangles for the surface channels, got {len(corner_arr)}")
        normals = _unit_rows(np.cross(corner_arr[:, 1] - corner_arr[:, 0], corner_arr[:, 2] - corner_arr[:, 0]))
        offsets = np.einsum("ij,ij->i", normals, corner_arr[:, 0])
        return cls(corners=corner_arr, normals=normals, offsets=offsets, corner_normals=np.concatenate(shading),
                   mesh_first_face=np.asarray(first, dtype=np.int64), neighbours=np.concatenate(neighbours))

    def __len__(self) -> int:
        return len(self.normals)


class FaceView:
    """The face-ID pass of one pinhole camera: its own pyrender scene and GL context.

    Parameters
    ----------
    scene : Scene
    intrinsics : Intrinsics
        Drawn as a pinhole camera (the colour view's render camera).
    znear, zfar : float
        The colour view's clipping planes (the same clip coordinates, the same coverage).
    culling : tuple of str
        Per scene mesh, the faces culled (``"back"``, ``"front"``, ``"none"``): as the colour view, so that
        the same triangle wins where two surfaces coincide.
    """

    def __init__(self, scene: Scene, intrinsics: Intrinsics, *, znear: float, zfar: float,
                 culling: tuple[str, ...]):
        cam_params = _conventions.pyrender_camera_params(intrinsics)
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        import pyrender  # lazy, as in pipeline.render.renderer

        from pipeline.render import pyrender_patches

        self._pyrender = pyrender
        self._patches = pyrender_patches
        self.culling = tuple(culling)
        self._cull_of: dict[int, str] = {}
        self.intrinsics = intrinsics
        self._way = pyrender_patches.culling_way(self.culling)
        node_class = pyrender_patches.ordered_node_class(pyrender)
        order = itertools.count()
        self._pr_scene = pyrender.Scene(bg_color=np.zeros(4), ambient_light=np.zeros(3))
        self._seg_node_map: dict[Any, tuple[int, int, int]] = {}
        first = 0
        for mesh in scene.meshes:
            # One primitive per scene mesh (a draw call costs milliseconds on OSMesa): its parts'
            # mesh-frame vertices, concatenated in part order, as the colour pass has them.
            vertices = np.concatenate([np.asarray(p.vertices, dtype=np.float32) for p in mesh.parts])
            sizes = np.cumsum([0] + [len(p.vertices) for p in mesh.parts[:-1]])
            faces = np.concatenate([np.asarray(p.faces) + s for p, s in zip(mesh.parts, sizes)])
            primitive = pyrender.Primitive(positions=vertices, indices=faces.astype(np.uint32), mode=4)
            self._cull_of[id(primitive)] = self.culling[len(self._seg_node_map)]
            node = node_class(next(order), matrix=mesh.T_world_mesh, mesh=pyrender.Mesh(primitives=[primitive]))
            self._pr_scene.add_node(node)
            self._seg_node_map[node] = (first & 0xFF, (first >> 8) & 0xFF, (first >> 16) & 0xFF)
            first += len(faces)
        self._camera_node = node_class(next(order), matrix=np.eye(4),
                                       camera=pyrender.IntrinsicsCamera(znear=znear, zfar=zfar, **cam_params))
        self._pr_scene.add_node(self._camera_node)
        flags = pyrender.RenderFlags.SEG
        self._flags = flags | pyrender.RenderFlags.SKIP_CULL_FACES if self._way == "two-sided" else flags
        self._offscreen = pyrender.OffscreenRenderer(viewport_width=intrinsics.width,
                                                     viewport_height=intrinsics.height)
        pyrender_patches.install(self._offscreen)
        pyrender_patches.use_face_index_shader(self._offscreen)

    @property
    def closed(self) -> bool:
        return self._offscreen is None

    def faces(self, T_world_cam: NDArray[np.float64]) -> NDArray[np.int32]:
        """(H, W) int32: the triangle drawn at each pixel centre (:class:`SceneTriangles` index), -1 = none.

        ``T_world_cam`` is a validated (4, 4) OpenCV pose.
        """
        self._pr_scene.set_pose(self._camera_node, _conventions.opengl_from_opencv(T_world_cam))
        draw = self._patches.read_color_rgba
        with self._patches.culled_as(self._pyrender, self._offscreen, self._way, self._cull_of):
            rgba = draw(self._offscreen, self._pr_scene, self._flags, self._seg_node_map)
        ids = np.ascontiguousarray(rgba).view("<u4")[..., 0] & 0xFFFFFF
        return ids.astype(np.int32) - 1

    def close(self) -> None:
        if self._offscreen is not None:
            self._offscreen.delete()
            self._offscreen = None
