"""Analytic depth: one ray per pixel centre through the camera model, cast against the scene's triangles.

The ray of pixel ``(u, v)`` is ``d_cam = (x, y, 1)`` with ``(x, y)`` the undistorted normalized
coordinates: the row of :func:`pipeline.geometry.conventions.pixel_rays` (lens distortion undone exactly
as ``pipeline.geometry.camera`` does it), rotated to the world by ``T_world_cam``: ``d_world = R d_cam``,
from the camera centre ``o = t``.

Which triangle a ray hits first comes from one of two paths:

whole frames of a pinhole camera
    :class:`~pipeline.compare.scan.FrameScan`: every pixel ray leaves one centre through a regular
    grid, so the exact float64 ray-triangle test (three edge functions per pixel) is scan-converted
    triangle by triangle, nearest hit per pixel kept; no traversal, no float32.
any other rays (lens distortion, sub-pixel positions, another camera's rays)
    embree (``embreex``, float32, the fast path; the rays split into one block per thread, embreex
    releases the GIL while it casts) or trimesh's pure-numpy ``ray_triangle`` intersector (the
    fallback).

The depth itself is then computed in float64 on that triangle's plane (ray-plane intersection):

    s = n . (a - o) / (n . d_world),     z = s * d_cam_z = s

because ``d_cam`` has unit z: the ray parameter *is* the depth along the optical axis
(docs/CONVENTIONS.md "Depth"), not the distance along the ray (that would be ``s * |d_cam|``). Both paths
evaluate it with the same operations (:meth:`DepthCaster.plane_depth`): the same triangle gives the
same z to the bit. On the ray path float32 only decides which triangle is hit, which matters only for
rays that graze an edge to within ~1e-7 of the scene size.
"""
from __future__ import annotations

import threading
from typing import Any

import numba
import numpy as np
import trimesh

from pipeline.compare.scan import FrameScan, scan_layout
from pipeline.compare.threads import thread_count, thread_pool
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
    """``v @ R.T`` for (N, 3) rows, elementwise (the sums in the order :func:`_world_dirs_f32` uses)."""
    out = np.empty((len(v), 3))
    for k in range(3):
        np.multiply(v[:, 0], R[k, 0], out=out[:, k])
        out[:, k] += v[:, 1] * R[k, 1]
        out[:, k] += v[:, 2] * R[k, 2]
    return out


@numba.njit(cache=True, nogil=True)
def _world_dirs_f32(dirs_cam: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(N, 3) float32 ``R d`` of (N, 3) float64 rows, summed in float64 and rounded once."""
    out = np.empty(dirs_cam.shape, dtype=np.float32)
    for i in range(dirs_cam.shape[0]):
        x, y, z = dirs_cam[i, 0], dirs_cam[i, 1], dirs_cam[i, 2]
        for k in range(3):
            out[i, k] = np.float32(x * R[k, 0] + y * R[k, 1] + z * R[k, 2])
    return out


_RAYS_PER_THREAD = 1 << 14       # fewer rays than this per thread: one call costs less than the hand-off


def _ray_blocks(n: int) -> list[slice]:
    """Contiguous blocks of ``n`` rays, one per thread."""
    threads = thread_count(n, _RAYS_PER_THREAD)
    edges = np.linspace(0, n, threads + 1).astype(int)
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]


def _check_pose(T_world_cam: Any) -> np.ndarray:
    T = np.asarray(T_world_cam, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"T_world_cam: must be a finite (4, 4) matrix, got shape {T.shape}")
    return T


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

    Whole frames of a pinhole camera (:meth:`cast`, :meth:`cast_with_faces`) are scan-converted
    (:mod:`pipeline.compare.scan`) whatever the back end; the back end casts every other ray
    (:meth:`cast_dirs`, :meth:`cast_uv`, frames of a camera with lens distortion). The ``trimesh``
    back end is slow where rays cross large boxes (inside a room it tests every ray against nearly
    every triangle: ~60 rays/s on 45k triangles); it exists for machines without embreex.

    A caster may be used from several threads at once (compare casts its frames on worker threads);
    each cast splits its own work over ``numba.get_num_threads()`` threads, a per-thread setting.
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
        self._scan = None
        if scan_layout(self._dirs_cam, intrinsics.width, intrinsics.height) is not None:
            self._scan = FrameScan(mesh.vertices, mesh.faces, self._normals, self._offsets, self._dirs_cam,
                                   intrinsics.width, intrinsics.height)

        if backend == "embree":
            from embreex import rtcore_scene
            from embreex.mesh_construction import TriangleMesh

            # float32 geometry centred on the mesh: keeps the f32 grid fine where the triangles are.
            self._origin = np.asarray(mesh.bounds, dtype=np.float64).mean(axis=0)
            self._embree = rtcore_scene.EmbreeScene()
            TriangleMesh(scene=self._embree,
                         vertices=(np.asarray(mesh.vertices, dtype=np.float64) - self._origin).astype(np.float32),
                         indices=np.asarray(mesh.faces, dtype=np.int32))
            # The first cast commits the scene; done here so that threads never race to commit it.
            self._embree.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))
        else:
            from trimesh.ray.ray_triangle import RayMeshIntersector

            self._intersector = RayMeshIntersector(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False))
            self._intersector_lock = threading.Lock()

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
    def _first_triangle(self, origin_world: np.ndarray, R: np.ndarray, dirs_cam: np.ndarray) -> np.ndarray:
        """(N,) int64 index of the first triangle each ray ``o + s R d`` hits, -1 for a miss."""
        if self.backend == "embree":
            dirs = _world_dirs_f32(dirs_cam, R)
            origins = np.empty_like(dirs)
            origins[:] = (origin_world - self._origin).astype(np.float32)
            blocks = _ray_blocks(len(dirs))
            if len(blocks) == 1:
                return self._embree.run(origins, dirs).astype(np.int64)
            out = np.empty(len(dirs), dtype=np.int64)

            def run(block: slice) -> None:
                out[block] = self._embree.run(origins[block], dirs[block])

            for _ in thread_pool().map(run, blocks):
                pass
            return out
        dirs_world = _rotate_rows(dirs_cam, R)
        # trimesh's pure intersector pairs every ray with every triangle whose box meets the ray's
        # box: inside a room that is all of them, ~140 bytes each. Chunks keep that under ~300 MB.
        chunk = max(1, int(2e6 // self.n_triangles))
        out = np.empty(len(dirs_world), dtype=np.int64)
        with self._intersector_lock:         # its R-tree (libspatialindex) is not thread-safe
            for start in range(0, len(dirs_world), chunk):
                d = dirs_world[start:start + chunk]
                out[start:start + chunk] = self._intersector.intersects_first(np.broadcast_to(origin_world, d.shape),
                                                                              d)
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
        T = _check_pose(T_world_cam)
        dirs_cam = np.asarray(dirs_cam, dtype=np.float64)
        if dirs_cam.ndim != 2 or dirs_cam.shape[1] != 3:
            raise ValueError(f"dirs_cam: must have shape (N, 3), got shape {dirs_cam.shape}")
        R, origin = T[:3, :3], T[:3, 3]
        face = self._first_triangle(origin, np.ascontiguousarray(R), np.ascontiguousarray(dirs_cam))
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
        # The planes of the rays' triangles in the camera frame (n_cam = R^T n, offset_cam = n . a - n . o),
        # then the ray parameter; FrameScan computes every plane with the same operations.
        nx, ny, nz = (col[f] for col in self._normal_cols)
        n_cam = [nx * R[0, k] + ny * R[1, k] + nz * R[2, k] for k in range(3)]   # R^T n, per column
        offset_cam = self._offsets[f] - (nx * origin[0] + ny * origin[1] + nz * origin[2])
        denom = n_cam[0] * d[:, 0] + n_cam[1] * d[:, 1] + n_cam[2] * d[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            return offset_cam / denom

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
        if self._scan is not None:
            T = _check_pose(T_world_cam)
            z, face = self._scan.cast(T[:3, :3], T[:3, 3])
        else:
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
