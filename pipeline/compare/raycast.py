"""Analytic depth: one ray per pixel centre through the camera model, cast against the scene's triangles.

The ray of pixel ``(u, v)`` is ``d_cam = (x, y, 1)`` with ``(x, y)`` the undistorted normalized
coordinates: the row of :func:`pipeline.geometry.conventions.pixel_rays` (lens distortion undone exactly
as ``pipeline.geometry.camera`` does it), rotated to the world by ``T_world_cam``: ``d_world = R d_cam``,
from the camera centre ``o = t``.

Which triangle a ray hits first comes from embree (``embreex``, float32, the fast path) or from
trimesh's pure-numpy ``ray_triangle`` intersector (the fallback). The depth itself is then computed in
float64 on that triangle's plane (ray-plane intersection):

    s = n . (a - o) / (n . d_world),     z = s * d_cam_z = s

because ``d_cam`` has unit z: the ray parameter *is* the depth along the optical axis
(docs/CONVENTIONS.md "Depth"), not the distance along the ray (that would be ``s * |d_cam|``). float32
only decides which triangle is hit, which matters only for rays that graze an edge to within ~1e-7 of
the scene size.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import trimesh

from pipeline.geometry.camera import Intrinsics, unproject
from pipeline.geometry.conventions import pixel_rays

__all__ = ["BACKENDS", "DepthCaster", "available_backends"]

BACKENDS = ("auto", "embree", "trimesh")
"""Ray-casting back ends: ``embree`` (embreex), ``trimesh`` (pure numpy), ``auto`` (embree if installed)."""


def available_backends() -> tuple[str, ...]:
    """The back ends that work here: ``("embree", "trimesh")`` or ``("trimesh",)``."""
    try:
        import embreex  # noqa: F401
    except ImportError:
        return ("trimesh",)
    return ("embree", "trimesh")


def _castable(rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rays ``(x, y, 1)`` (NaN rows where the distortion has no inverse) -> the same rays with those rows
    ``(0, 0, 1)`` (castable; their hits are discarded) and the (N,) bool mask of the valid rows."""
    valid = np.isfinite(rays).all(axis=1)
    if not valid.all():
        rays = rays.copy()
        rays[~valid] = (0.0, 0.0, 1.0)
    return rays, valid


def _rotate_rows(v: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``v @ R.T`` for (N, 3) rows, elementwise: a (N, 3) x (3, 3) product gains nothing from BLAS
    threads, and this is the hot path of every frame."""
    out = np.empty((len(v), 3))
    for k in range(3):
        np.multiply(v[:, 0], R[k, 0], out=out[:, k])
        out[:, k] += v[:, 1] * R[k, 1]
        out[:, k] += v[:, 2] * R[k, 2]
    return out


class DepthCaster:
    """Exact z per pixel of a triangle mesh seen by a camera (ray casting, float64 depth).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The scene's triangles in world coordinates (e.g. ``Scene.world_mesh()``).
    intrinsics : Intrinsics
        The camera model; rays go through every pixel centre (``pixel_grid``), undistorted.
    backend : {"auto", "embree", "trimesh"}
        Which intersector picks the first triangle hit; ``auto`` = embree when ``embreex`` imports.

    Attributes
    ----------
    dirs_cam : (H * W, 3) float64, read-only
        The pixel rays ``(x, y, 1)`` (row-major, ``dirs_cam[v * W + u]``); ``(0, 0, 1)`` where the
        distortion has no inverse (see ``dirs_valid``).
    dirs_valid : (H * W,) bool, read-only
        False where :func:`~pipeline.geometry.conventions.pixel_rays` has no ray: those pixels never hit.
    face_normals : (F, 3) float64, read-only
        Unnormalised triangle normals ``(b - a) x (c - a)`` (the winding's side; length twice the area).

    Notes
    -----
    Triangles are two-sided (a ray hits a triangle from either side), like pyrender with
    back-face culling off. Degenerate (zero-area) triangles are never hit.

    The ``trimesh`` back end is slow where rays cross large boxes (inside a room it tests every ray
    against nearly every triangle: ~60 rays/s on 45k triangles); it exists for machines without
    embreex and for small images. ``embree`` casts a VGA frame in ~40 ms.
    """

    def __init__(self, mesh: trimesh.Trimesh, intrinsics: Intrinsics, backend: str = "auto"):
        if not isinstance(mesh, trimesh.Trimesh):
            raise ValueError(f"mesh: must be a trimesh.Trimesh, got {type(mesh).__name__}")
        if len(mesh.faces) == 0:
            raise ValueError("mesh: has no triangles, got 0 faces")
        if not isinstance(intrinsics, Intrinsics):
            raise ValueError(f"intrinsics: must be an Intrinsics, got {type(intrinsics).__name__}")
        if backend not in BACKENDS:
            raise ValueError(f"backend: must be one of {BACKENDS}, got {backend!r}")
        if backend == "auto":
            backend = available_backends()[0]
        elif backend not in available_backends():
            raise ValueError(f"backend: {backend!r} is not available here (embreex does not import)")
        self.backend = backend
        self.intrinsics = intrinsics
        self.n_triangles = int(len(mesh.faces))

        triangles = np.asarray(mesh.triangles, dtype=np.float64)            # (F, 3, 3)
        # Unnormalised plane normals: n . (p - a) = 0 on the triangle's plane.
        self._normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
        self._offsets = np.einsum("ij,ij->i", self._normals, triangles[:, 0])   # n . a
        self._normal_cols = np.ascontiguousarray(self._normals.T)                # (3, F)
        self._normals.setflags(write=False)
        self._dirs_cam, self._dirs_valid = _castable(pixel_rays(intrinsics))
        self._dirs_cam.setflags(write=False)
        self._dirs_valid.setflags(write=False)

        if backend == "embree":
            from embreex import rtcore_scene
            from embreex.mesh_construction import TriangleMesh

            # float32 geometry centred on the mesh: keeps the f32 grid fine where the triangles are.
            self._origin = np.asarray(mesh.bounds, dtype=np.float64).mean(axis=0)
            self._embree = rtcore_scene.EmbreeScene()
            TriangleMesh(scene=self._embree,
                         vertices=(np.asarray(mesh.vertices, dtype=np.float64) - self._origin).astype(np.float32),
                         indices=np.asarray(mesh.faces, dtype=np.int32))
        else:
            from trimesh.ray.ray_triangle import RayMeshIntersector

            self._intersector = RayMeshIntersector(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False))

    @property
    def dirs_cam(self) -> np.ndarray:
        return self._dirs_cam

    @property
    def dirs_valid(self) -> np.ndarray:
        return self._dirs_valid

    @property
    def face_normals(self) -> np.ndarray:
        return self._normals

    # ------------------------------------------------------------------------------------------ casting
    def _first_triangle(self, origin_world: np.ndarray, dirs_world: np.ndarray) -> np.ndarray:
        """(N,) int64 index of the first triangle each ray hits, -1 for a miss."""
        if self.backend == "embree":
            origins = np.broadcast_to((origin_world - self._origin).astype(np.float32), dirs_world.shape)
            return self._embree.run(np.ascontiguousarray(origins), dirs_world.astype(np.float32)).astype(np.int64)
        # trimesh's pure intersector pairs every ray with every triangle whose box meets the ray's
        # box: inside a room that is all of them, ~140 bytes each. Chunks keep that under ~300 MB.
        chunk = max(1, int(2e6 // self.n_triangles))
        out = np.empty(len(dirs_world), dtype=np.int64)
        for start in range(0, len(dirs_world), chunk):
            d = dirs_world[start:start + chunk]
            out[start:start + chunk] = self._intersector.intersects_first(np.broadcast_to(origin_world, d.shape), d)
        return out

    def cast_dirs(self, T_world_cam: Any, dirs_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Depth along the optical axis of rays with unit-z camera directions.

        Parameters
        ----------
        T_world_cam : (4, 4) float64
            Camera pose (OpenCV axes).
        dirs_cam : (N, 3) float64
            Ray directions ``(x, y, 1)`` in the camera frame (e.g. rows of :attr:`dirs_cam`).

        Returns
        -------
        z : (N,) float64
            z of the first surface hit, metres; 0 where the ray hits nothing.
        face : (N,) int64
            Index of the triangle hit (into ``mesh.faces``), -1 for a miss.
        """
        T = np.asarray(T_world_cam, dtype=np.float64)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError(f"T_world_cam: must be a finite (4, 4) matrix, got shape {T.shape}")
        dirs_cam = np.asarray(dirs_cam, dtype=np.float64)
        if dirs_cam.ndim != 2 or dirs_cam.shape[1] != 3:
            raise ValueError(f"dirs_cam: must have shape (N, 3), got shape {dirs_cam.shape}")
        R, origin = T[:3, :3], T[:3, 3]
        face = self._first_triangle(origin, _rotate_rows(dirs_cam, R))
        z = np.zeros(len(dirs_cam))
        hit = np.flatnonzero(face >= 0)
        if hit.size:
            s = self.plane_depth(T, face[hit], dirs_cam[hit])
            good = np.isfinite(s) & (s > 0)
            z[hit[good]] = s[good]
            face[hit[~good]] = -1
        return z, face

    def plane_depth(self, T_world_cam: Any, faces: np.ndarray, dirs_cam: np.ndarray) -> np.ndarray:
        """z where each ray meets the *plane* of a given triangle (float64, ray-plane intersection).

        Parameters
        ----------
        T_world_cam : (4, 4) float64
        faces : (N,) int
            Triangle indices.
        dirs_cam : (N, 3) float64
            Unit-z ray directions in the camera frame.

        Returns
        -------
        z : (N,) float64
            ``s = offset_cam / (n_cam . d_cam)`` with the plane in the camera frame
            (``n_cam = R^T n``, ``offset_cam = n . (a - o)``); inf or negative where the ray is
            parallel to or points away from the plane.
        """
        T = np.asarray(T_world_cam, dtype=np.float64)
        R, origin = T[:3, :3], T[:3, 3]
        f = np.asarray(faces, dtype=np.int64)
        d = np.asarray(dirs_cam, dtype=np.float64)
        # Every plane in the camera frame first (F is small next to the ray count), then one
        # contiguous gather per coefficient: n_cam = R^T n, offset_cam = n . a - n . o.
        nx, ny, nz = self._normal_cols
        n_cam = [nx * R[0, k] + ny * R[1, k] + nz * R[2, k] for k in range(3)]   # R^T n, per column
        offset_cam = self._offsets - (nx * origin[0] + ny * origin[1] + nz * origin[2])
        denom = n_cam[0][f] * d[:, 0] + n_cam[1][f] * d[:, 1] + n_cam[2][f] * d[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            return offset_cam[f] / denom

    def cast(self, T_world_cam: Any) -> np.ndarray:
        """Analytic depth image: z of the first surface through every pixel centre.

        Parameters
        ----------
        T_world_cam : (4, 4) float64
            Camera pose (camera-to-world, OpenCV axes).

        Returns
        -------
        depth : (H, W) float64
            z along the optical axis in metres, 0 = no surface (or a pixel whose distortion has no
            inverse).
        """
        return self.cast_with_faces(T_world_cam)[0]

    def cast_with_faces(self, T_world_cam: Any) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`cast` plus the triangle seen at each pixel: ``(depth (H, W) float64, face (H, W) int64)``,
        face -1 where nothing is hit."""
        z, face = self.cast_dirs(T_world_cam, self._dirs_cam)
        z[~self._dirs_valid] = 0.0
        face[~self._dirs_valid] = -1
        shape = (self.intrinsics.height, self.intrinsics.width)
        return z.reshape(shape), face.reshape(shape)

    def cast_uv(self, T_world_cam: Any, uv: Any) -> tuple[np.ndarray, np.ndarray]:
        """z of the first surface through arbitrary (sub-)pixel positions.

        Parameters
        ----------
        T_world_cam : (4, 4) float64
        uv : (N, 2) float64
            Pixel coordinates (integers at pixel centres).

        Returns
        -------
        z : (N,) float64
            0 where nothing is hit.
        face : (N,) int64
            Triangle hit, -1 for a miss.
        """
        # Sub-pixel positions have no row in the pixel-ray table: undistort them one by one.
        dirs, valid = _castable(unproject(uv, 1.0, self.intrinsics))
        z, face = self.cast_dirs(T_world_cam, dirs)
        z[~valid] = 0.0
        face[~valid] = -1
        return z, face
