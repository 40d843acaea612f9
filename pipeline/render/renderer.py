"""The frame renderer: pyrender on OSMesa (CPU, no display) -> colour, z-depth and instance masks per pose.

:class:`Renderer` is the one frame renderer. Its plain case is a pinhole camera -- no lens, no depth
sensor, no noise -- drawn by one ``pyrender.OffscreenRenderer`` (one GL context) and one
``pyrender.Scene``; rendering a frame only moves the camera node (and the lights attached to the
camera). With a :class:`pipeline.render.rig.SensorModel` it is an RGB-D sensor: a second GL context
draws the depth camera, and the lens (:mod:`pipeline.render.lens`), noise (:mod:`pipeline.render.noise`),
alignment and hole filling (:mod:`pipeline.render.rig`) follow. Culling and segmentation apply to every
camera it draws. Use it as a context manager, or call :meth:`Renderer.close`, to release the GL contexts.

Conventions
-----------
- Poses are OpenCV camera poses ``T_world_cam`` (+X right, +Y down, +Z forward), world +Z up.
  The OpenGL boundary is crossed in one place, :meth:`_CameraView._place` (and the intrinsics in
  :class:`_CameraView`), through :func:`pipeline.geometry.conventions.opengl_from_opencv` and
  :func:`pipeline.geometry.conventions.pyrender_camera_params` (principal point + 0.5: pyrender's
  pixel origin is the image corner, ours the first pixel centre).
- ``depth`` is z along the optical axis in metres (float32), 0 where nothing was hit. It comes
  from a 24-bit depth buffer: with near/far planes n, f the quantisation step at depth z is
  ``dz = z^2 (f - n) / (n f) 2^-24`` (2.4e-5 m at z = 2 m for n = 0.01, f = 100; 2.4e-6 m for
  n = 0.1); the rendered depth is within four steps of the exact surface (measured: 1.3 steps
  for fronto-parallel planes, 3.5 for steeply tilted ones), see :func:`depth_resolution`. The GPU
  transforms vertices in float32, which adds a few 1e-7 of the coordinates' magnitude (keep the
  scene near the origin). Raise ``znear`` when the camera never comes closer, for finer depth.
- Lights: pyrender's PBR shading (point, spot, directional lights; ``Scene.ambient``); a light
  with ``frame == "camera"`` is re-posed with the camera every frame. Shadows are off.
- ``instance`` (with ``segmentation=True``) is uint16: 0 = background, ``i + 1`` = scene mesh i.
- ``outputs`` (:data:`pipeline.formats.channels.CHANNELS`) add a face-ID pass
  (:class:`pipeline.render.faces.FaceView`): ``face`` is the triangle drawn at each pixel centre
  (:class:`~pipeline.render.faces.SceneTriangles` index, -1 = none; through a lens, the triangle the
  pixel's own ray meets, :func:`pipeline.render.surface.resolve_faces`), and ``normal`` /
  ``normal_shading`` follow from it exactly (:mod:`pipeline.render.surface`). Flow needs two frames:
  the render job computes it from the ``face`` images (:mod:`pipeline.render.channels`).
- Without a sensor only the pinhole part of the camera is rendered; with one, distortion is applied
  by resampling a wider render (docs/CONVENTIONS.md). Skew cannot be rendered (ValueError).
- Surfaces are two-sided (back-face culling off in every pass), like the ray casting the project
  uses as ground truth: an open surface (a wall, a leaf) is seen and labelled from both sides,
  identically in the colour, depth and instance passes, and lit from both sides with its own normal
  (:mod:`pipeline.render.pyrender_patches`, patches 2 and 3). ``culling`` may cull a side per mesh
  in every pass (patch 7); :mod:`pipeline.render.culling` chooses the sides no camera sees first,
  and the render job culls those.
- Colour is deterministic, run to run and process to process (OSMesa software rasterisation,
  no multisampling, pyrender's node order pinned: patch 4). Textures and vertex colours are kept
  (``pyrender.Mesh.from_trimesh``); both are taken as sRGB (vertex colours are linearised like
  texels, so they show as authored); meshes without visuals are light grey.

pyrender (and so OpenGL) is imported lazily, inside :class:`Renderer`, after
``os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")``: a parent process may import this module
and start worker processes that each create their own OSMesa context.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from pipeline.checks import check_intrinsics
from pipeline.formats.channels import NORMAL, NORMAL_SHADING, channels_from_outputs, needs_faces
from pipeline.formats.io import linear_to_srgb, srgb_to_linear
from pipeline.geometry import conventions as _conventions
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.transforms import check_rigid_transform
from pipeline.render.faces import FaceView, SceneTriangles
from pipeline.render.lens import LensResampler
from pipeline.render.noise import apply_noise
from pipeline.render.rig import SensorModel, align_depth_to_color, fill_holes
from pipeline.render.surface import geometric_normals, resolve_faces, shading_normals
from pipeline.scene import Scene, SceneLight

__all__ = ["Renderer", "RenderResult", "camera_paths", "depth_resolution", "DEFAULT_ZNEAR", "DEFAULT_ZFAR"]

DEFAULT_ZNEAR = 0.01
DEFAULT_ZFAR = 100.0
_DEPTH_BITS = 24
_UNTEXTURED_RGBA = (0.7, 0.7, 0.7, 1.0)


@dataclass
class RenderResult:
    """One rendered frame.

    Attributes
    ----------
    color : (H, W, 3) uint8
        RGB.
    depth : (H, W) float32
        z along the optical axis in metres; 0 = no surface.
    instance : (H, W) uint16 or None
        0 = background, ``i + 1`` = scene mesh i; None unless the renderer was made with
        ``segmentation=True``.
    depth_gt : (H, W) float32 or None
        With a sensor whose depth is measured (a depth camera or noise): the colour camera's exact
        depth, registered to ``color`` (``depth`` is then the measurement); else None.
    depth_raw : (H_d, W_d) float32 or None
        With a depth camera: its own image (its intrinsics and pose, noisy), before alignment.
    face : (H, W) int32 or None
        With any ``outputs``: the triangle at each pixel centre (``Renderer.triangles`` index), -1 = none.
    normal, normal_shading : (H, W, 3) float32 or None
        When asked for: unit geometric / shading normals in the camera frame (OpenCV axes), facing
        the camera; 0 where there is no surface.
    """

    color: np.ndarray
    depth: np.ndarray
    instance: np.ndarray | None = None
    depth_gt: np.ndarray | None = None
    depth_raw: np.ndarray | None = None
    face: np.ndarray | None = None
    normal: np.ndarray | None = None
    normal_shading: np.ndarray | None = None


def depth_resolution(z: Any, znear: float = DEFAULT_ZNEAR, zfar: float = DEFAULT_ZFAR) -> np.ndarray:
    """Quantisation step of the renderer's depth at depth ``z``: ``z^2 (f - n) / (n f) 2^-24``.

    The 24-bit depth buffer stores ``d = f (z - n) / ((f - n) z)`` in steps of ``2^-24``;
    ``dz = (dd/dz)^-1 2^-24``. The rendered depth is within four steps of the true one (the
    rasteriser's float32 interpolation adds about as much again as the quantisation).

    Parameters
    ----------
    z : float or (...) array
        Depth in metres.
    znear, zfar : float
        The renderer's near and far planes.

    Returns
    -------
    dz : (...) float64, metres
    """
    z = np.asarray(z, dtype=np.float64)
    return z * z * (zfar - znear) / (znear * zfar) * 2.0**-_DEPTH_BITS


def _light_pose(position: np.ndarray | None, direction: np.ndarray | None) -> np.ndarray:
    """(4, 4) pose of a pyrender light node: pyrender lights shine along the node's -Z axis."""
    T = np.eye(4)
    if position is not None:
        T[:3, 3] = position
    if direction is None:
        return T
    z_axis = -np.asarray(direction, dtype=np.float64)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z_axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x_axis = np.cross(helper, z_axis)
    x_axis /= np.linalg.norm(x_axis)
    T[:3, 0] = x_axis
    T[:3, 1] = np.cross(z_axis, x_axis)
    T[:3, 2] = z_axis
    return T


def _texture_image(part: trimesh.Trimesh) -> Any:
    visual = part.visual
    if visual.kind != "texture" or visual.uv is None:
        return None
    material = getattr(visual, "material", None)
    # PBRMaterial (glTF) keeps it as baseColorTexture, SimpleMaterial (.obj/.mtl) as image.
    image = getattr(material, "baseColorTexture", None)
    return image if image is not None else getattr(material, "image", None)


def _merge_untextured(parts: Sequence[trimesh.Trimesh]) -> list[trimesh.Trimesh]:
    """Textured parts as they are, plus all untextured parts merged into one vertex-coloured mesh.

    Every primitive costs a draw call, and on OSMesa each costs milliseconds whatever its size;
    a file with many small single-colour parts (a bookshelf, an .obj with a material per part)
    renders as fast as one mesh this way. Parts coloured per face keep their own primitive
    (pyrender draws those flat).
    """
    keep, plain = [], []
    for part in parts:
        if _texture_image(part) is not None or part.visual.kind == "face":
            keep.append(part)
        else:
            plain.append(part)
    if len(plain) <= 1:
        return keep + plain
    coloured = []
    for part in plain:
        if part.visual.kind == "vertex":
            colours = part.visual.vertex_colors
        else:
            # A material colour is linear (glTF baseColorFactor); vertex colours are sRGB (and are
            # linearised for pyrender below), so encode it as sRGB to keep its look.
            material = getattr(part.visual, "material", None)
            rgba = getattr(material, "main_color", None) if part.visual.defined else None
            linear = np.asarray(_UNTEXTURED_RGBA) if rgba is None else np.asarray(rgba, dtype=np.float64) / 255.0
            encoded = np.append(linear_to_srgb(linear[:3]), linear[3:4] if linear.size > 3 else 1.0)
            colours = np.tile(np.round(encoded * 255).astype(np.uint8), (len(part.vertices), 1))
        coloured.append(trimesh.Trimesh(part.vertices, part.faces, vertex_normals=part.vertex_normals,
                                        vertex_colors=colours, process=False))
    return keep + [trimesh.util.concatenate(coloured)]


def _pyrender_light(pyrender: Any, light: SceneLight) -> Any:
    if light.type == "directional":
        return pyrender.DirectionalLight(color=light.color, intensity=light.intensity, name=light.name)
    if light.type == "point":
        return pyrender.PointLight(color=light.color, intensity=light.intensity, range=light.range, name=light.name)
    return pyrender.SpotLight(color=light.color, intensity=light.intensity, range=light.range, name=light.name,
                              innerConeAngle=light.inner_cone, outerConeAngle=light.outer_cone)


def _mesh_primitives(pyrender: Any, scene_mesh: Any, default_material: Any, double_sided: bool) -> list:
    """The pyrender primitives of one scene mesh (untextured parts merged, vertex colours linearised)."""
    primitives = []
    for part in _merge_untextured(scene_mesh.parts):
        material = None if part.visual.defined else default_material
        # pyrender cannot interpolate per-face colours: those parts are drawn flat.
        smooth = part.visual.kind != "face"
        for primitive in pyrender.Mesh.from_trimesh(part, material=material, smooth=smooth).primitives:
            primitive.material.doubleSided = double_sided
            if primitive.color_0 is not None:
                # Vertex colours (PLY scans, trimesh) are sRGB bytes, but pyrender multiplies
                # them into its linear result before the display gamma: linearise them, as
                # it does texture texels, so they show as authored instead of washed out.
                colour = primitive.color_0.astype(np.float64)
                colour[:, :3] = srgb_to_linear(colour[:, :3])
                primitive.color_0 = colour.astype(np.float32)
            primitives.append(primitive)
    return primitives


class _CameraView:
    """One pinhole camera's pyrender scene and GL context: the drawing unit of :class:`Renderer`.

    ``intrinsics`` is drawn as a pinhole camera (its distortion, if any, is the caller's business).
    """

    def __init__(self, scene: Scene, intrinsics: Intrinsics, *, segmentation: bool, znear: float, zfar: float,
                 culling: tuple[str, ...]):
        cam_params = _conventions.pyrender_camera_params(intrinsics)   # OpenCV -> pyrender principal point
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        import pyrender  # lazy: OpenGL picks its platform at import (see module docstring)

        from pipeline.render import pyrender_patches

        self._pyrender = pyrender
        self._patches = pyrender_patches
        self.segmentation = segmentation
        # Three ways to draw: stock pyrender culling everything (all "back"), two-sided everywhere
        # (patch 3), or each mesh as it was given (patch 7).
        self._way = pyrender_patches.culling_way(culling)
        self._cull_of: dict[int, str] = {}
        node_class = pyrender_patches.ordered_node_class(pyrender)
        order = itertools.count()   # insertion index = node hash: the same set order in every process

        self._pr_scene = pyrender.Scene(bg_color=np.asarray(scene.background, dtype=np.float64),
                                        ambient_light=np.asarray(scene.ambient, dtype=np.float64))

        def add_node(pose: np.ndarray, **content: Any) -> Any:
            node = node_class(next(order), matrix=pose, **content)
            self._pr_scene.add_node(node)
            return node

        default_material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=_UNTEXTURED_RGBA, metallicFactor=0.0, roughnessFactor=0.8)
        mesh_nodes = []
        for scene_mesh, mode in zip(scene.meshes, culling, strict=True):
            primitives = _mesh_primitives(pyrender, scene_mesh, default_material, mode == "none")
            self._cull_of.update((id(p), mode) for p in primitives)
            mesh_nodes.append(add_node(scene_mesh.T_world_mesh, name=scene_mesh.name,
                                       mesh=pyrender.Mesh(primitives=primitives, name=scene_mesh.name)))
        # Instance i + 1 encoded in the segmentation colour as (low byte, high byte, 0).
        self._seg_node_map = {node: ((i + 1) & 0xFF, (i + 1) >> 8, 0) for i, node in enumerate(mesh_nodes)}
        self._camera_lights: list[tuple[Any, np.ndarray]] = []   # (node, T_cam_light)
        for light in scene.lights:
            T_light = _light_pose(light.position, light.direction)
            node = add_node(T_light, light=_pyrender_light(pyrender, light))
            if light.frame == "camera":
                self._camera_lights.append((node, T_light))
        self._camera_node = add_node(np.eye(4), camera=pyrender.IntrinsicsCamera(znear=znear, zfar=zfar,
                                                                                 **cam_params))
        self._flags = pyrender.RenderFlags.SKIP_CULL_FACES if self._way == "two-sided" else pyrender.RenderFlags.NONE
        self._offscreen = pyrender.OffscreenRenderer(viewport_width=intrinsics.width,
                                                     viewport_height=intrinsics.height)
        pyrender_patches.install(self._offscreen)

    @property
    def closed(self) -> bool:
        return self._offscreen is None

    def _place(self, T_world_cam: np.ndarray) -> None:
        """The camera (and camera-attached lights) at the validated OpenCV pose ``T_world_cam``."""
        self._pr_scene.set_pose(self._camera_node, _conventions.opengl_from_opencv(T_world_cam))
        for node, T_cam_light in self._camera_lights:
            self._pr_scene.set_pose(node, T_world_cam @ T_cam_light)   # lights have no camera-axis convention

    def _draw(self, flags: Any, **kwargs: Any) -> Any:
        """One pyrender pass, with culling as this view wants it in every pass."""
        with self._patches.culled_as(self._pyrender, self._offscreen, self._way, self._cull_of):
            return self._offscreen.render(self._pr_scene, flags=flags, **kwargs)

    def frame(self, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(color (H, W, 3) uint8, depth (H, W) float32, instance (H, W) uint16 or None)``."""
        self._place(T_world_cam)
        color, depth = self._draw(self._flags)
        instance = None
        if self.segmentation:
            seg, _ = self._draw(self._flags | self._pyrender.RenderFlags.SEG, seg_node_map=self._seg_node_map)
            instance = seg[..., 0].astype(np.uint16) | (seg[..., 1].astype(np.uint16) << 8)
        return (np.ascontiguousarray(color[..., :3], dtype=np.uint8), np.ascontiguousarray(depth, dtype=np.float32),
                instance)

    def depth(self, T_world_cam: np.ndarray) -> np.ndarray:
        """Depth only (no shading; faster): (H, W) float32."""
        self._place(T_world_cam)
        depth = self._draw(self._flags | self._pyrender.RenderFlags.DEPTH_ONLY)
        return np.ascontiguousarray(depth, dtype=np.float32)

    def close(self) -> None:
        if self._offscreen is not None:
            self._offscreen.delete()
            self._offscreen = None


class Renderer:
    """The frame renderer: colour, depth and instance masks of a scene from OpenCV camera poses.

    Its plain case (``sensor=None``) is a pinhole camera: no lens, no depth sensor, no noise; a
    camera's distortion is then ignored (the pinhole part is drawn). With a
    :class:`pipeline.render.rig.SensorModel` every stage of the RGB-D sensor runs: distorted cameras
    are rendered wider and resampled, depth is measured by the rig's depth camera and aligned to
    colour, noise is added, holes are filled. Back-face culling and segmentation apply to every camera
    the renderer draws. See the module docstring for the conventions.

    Parameters
    ----------
    scene_or_meshes : Scene or sequence of trimesh.Trimesh
        A :class:`pipeline.scene.Scene` (its meshes at their ``T_world_mesh``, its lights, ambient
        and background), or meshes already in world coordinates (default lights).
    intrinsics : Intrinsics, optional
        The (colour) camera: image size and K; default: the scene's camera.
    segmentation : bool
        Also render the instance mask (a second, unlit pass per frame; resampled nearest through
        the lens).
    znear, zfar : float
        Clipping planes in metres (0 < znear < zfar), of every camera; see :func:`depth_resolution`.
    culling : str or sequence of str, optional
        The faces to cull in every pass of every camera, one mode for every mesh or one per scene mesh:
        ``"none"`` (default: two-sided, as the ray casting of ``camloop compare`` sees surfaces),
        ``"back"`` (stock pyrender/OpenGL culling: faster, exact for closed meshes seen from outside,
        holes where an open surface or a mesh's inside is seen from behind) or ``"front"``
        (:data:`pipeline.render.culling.CULL_MODES`); ``choose_culling`` over :func:`camera_paths` gives
        the modes that change no pixel for given poses.
    sensor : SensorModel, optional
        The RGB-D sensor's stages; its rig's colour camera must be ``intrinsics``.
    outputs : sequence of str
        Optional channels (:data:`pipeline.formats.channels.OUTPUT_NAMES`): any adds ``face``;
        ``normal`` and ``normal_shading`` add those images to every :class:`RenderResult`.

    Examples
    --------
    >>> with Renderer(scene, scene.camera) as renderer:          # doctest: +SKIP
    ...     frame = renderer.render(T_world_cam)
    """

    def __init__(self, scene_or_meshes: Scene | Sequence[trimesh.Trimesh], intrinsics: Intrinsics | None = None,
                 segmentation: bool = False, znear: float = DEFAULT_ZNEAR, zfar: float = DEFAULT_ZFAR,
                 culling: str | Sequence[str] | None = None, sensor: SensorModel | None = None,
                 outputs: Sequence[str] = ()):
        scene = _as_scene(scene_or_meshes, intrinsics)
        intr = check_intrinsics(scene.camera if intrinsics is None else intrinsics)
        znear, zfar = float(znear), float(zfar)
        if not (math.isfinite(znear) and znear > 0):
            raise ValueError(f"znear: must be > 0, got {znear}")
        if not (math.isfinite(zfar) and zfar > znear):
            raise ValueError(f"zfar: must be finite and > znear ({znear}), got {zfar}")
        if sensor is not None and not isinstance(sensor, SensorModel):
            raise ValueError(f"sensor: must be a pipeline.render.rig.SensorModel or None, got {type(sensor).__name__}")
        if sensor is not None and sensor.rig is not None and sensor.rig.color != intr:
            raise ValueError("sensor.rig.color: must be the renderer's camera (use DepthRig.with_color)")
        _conventions.pyrender_camera_params(intr)                 # no skew: fail before any GL work
        self.scene = scene
        self.intrinsics = intr
        self.segmentation = bool(segmentation)
        self.znear, self.zfar = znear, zfar
        self.culling = _check_culling(culling, len(scene.meshes))
        self.sensor = sensor
        self.rig = sensor.rig if sensor is not None else None
        self._color_lens = _lens_for(intr) if sensor is not None else None
        self._depth_lens = _lens_for(self.rig.depth) if self.rig is not None else None
        self._views: list[_CameraView] = []
        self._color_view = self._view(self._color_lens.render if self._color_lens else intr, self.segmentation)
        self._depth_view = None
        if self.rig is not None:
            self._depth_view = self._view(self._depth_lens.render if self._depth_lens else self.rig.depth, False)
        try:
            self.outputs = channels_from_outputs(outputs)
        except ValueError as err:
            raise ValueError(f"outputs: {err}") from None
        self.triangles = SceneTriangles.from_scene(scene) if needs_faces(self.outputs) else None
        self._face_view = None
        if self.triangles is not None:
            self._face_view = FaceView(scene, self._color_lens.render if self._color_lens else intr, znear=znear,
                                       zfar=zfar, culling=self.culling)
            self._views.append(self._face_view)

    @property
    def image_intrinsics(self) -> Intrinsics:
        """The camera the images are in: ``intrinsics``, or its pinhole part without a sensor."""
        if self.sensor is None and self.intrinsics.distortion is not None:
            return dataclasses.replace(self.intrinsics, distortion=None)
        return self.intrinsics

    def _view(self, intrinsics: Intrinsics, segmentation: bool) -> _CameraView:
        view = _CameraView(self.scene, intrinsics, segmentation=segmentation, znear=self.znear, zfar=self.zfar,
                           culling=self.culling)
        self._views.append(view)
        return view

    def _check_pose(self, T_world_cam: Any) -> np.ndarray:
        T = check_rigid_transform(T_world_cam, "T_world_cam")
        if T.shape != (4, 4):
            raise ValueError(f"T_world_cam: must have shape (4, 4), got shape {T.shape}")
        if self._color_view.closed:
            raise RuntimeError("Renderer: used after close()")
        return T

    # -- rendering
    def render(self, T_world_cam: Any, frame: int = 0) -> RenderResult:
        """Render one frame from the (colour) camera pose ``T_world_cam`` (4, 4), OpenCV axes.

        ``frame`` selects the noise streams (``noise_rng(seed, frame, model)``), so frames can be
        rendered in any order and in any process.

        Returns
        -------
        RenderResult
            ``color``, ``depth``, ``instance``; with a sensor also ``depth_gt`` and ``depth_raw``.
        """
        T = self._check_pose(T_world_cam)
        color, depth, instance = self._color_view.frame(T)
        surface = self._surface(T)
        if self.sensor is None:
            return RenderResult(color=color, depth=depth, instance=instance, **surface)
        if self._color_lens is not None:
            color, depth = self._color_lens.color(color), self._color_lens.depth(depth)
            instance = None if instance is None else self._color_lens.labels(instance)
        return self._measure(T, frame, RenderResult(color=color, depth=depth, instance=instance, **surface))

    def _surface(self, T_world_cam: np.ndarray) -> dict[str, np.ndarray]:
        """The face image and the normals asked for (RenderResult fields); {} without outputs."""
        if self._face_view is None:
            return {}
        faces = self._face_view.faces(T_world_cam)
        if self._color_lens is not None:
            faces = resolve_faces(faces, self._color_lens.map_x, self._color_lens.map_y, self.triangles,
                                  T_world_cam, self.intrinsics)
        out = {"face": faces}
        if NORMAL in self.outputs:
            out["normal"] = geometric_normals(faces, self.triangles, T_world_cam)
        if NORMAL_SHADING in self.outputs:
            out["normal_shading"] = shading_normals(faces, self.triangles, T_world_cam, self.image_intrinsics)
        return out

    def _measure(self, T_world_cam: np.ndarray, frame: int, exact: RenderResult) -> RenderResult:
        """The sensor's depth for a frame whose colour camera image is ``exact``."""
        sensor = self.sensor
        if self.rig is None:
            clean, sensor_color, intr = exact.depth, exact.color, self.intrinsics
        else:
            T_world_depth = T_world_cam @ self.rig.T_color_depth
            if sensor.depth_camera_needs_color:
                sensor_color, clean, _ = self._depth_view.frame(T_world_depth)
            else:
                clean, sensor_color = self._depth_view.depth(T_world_depth), None
            if self._depth_lens is not None:
                clean = self._depth_lens.depth(clean)
                sensor_color = None if sensor_color is None else self._depth_lens.color(sensor_color)
            intr = self.rig.depth
        raw = clean if sensor.noise is None else apply_noise(clean, sensor.noise, intr, seed=sensor.seed,
                                                             frame=frame, color=sensor_color)
        raw = np.asarray(raw, dtype=np.float32)
        depth_gt = np.asarray(exact.depth, dtype=np.float32) if sensor.measures_extra_depth else None
        if self.rig is None:
            return dataclasses.replace(exact, depth=raw, depth_gt=depth_gt)
        aligned = align_depth_to_color(raw, self.rig.depth, self.rig.color, self.rig.T_color_depth)
        if (hf := sensor.hole_filling) is not None:
            aligned = fill_holes(aligned, hf.mode, hf.size, hf.iterations)
        return dataclasses.replace(exact, depth=aligned, depth_gt=depth_gt, depth_raw=raw)

    def render_depth(self, T_world_cam: Any) -> np.ndarray:
        """The (colour) camera's exact depth only (no shading; faster): (H, W) float32 z in metres, 0 = nothing."""
        depth = self._color_view.depth(self._check_pose(T_world_cam))
        return depth if self._color_lens is None else self._color_lens.depth(depth)

    # -- life cycle
    def close(self) -> None:
        """Release the GL contexts (idempotent)."""
        for view in getattr(self, "_views", ()):
            view.close()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _as_scene(scene_or_meshes: Any, intrinsics: Intrinsics | None) -> Scene:
    if isinstance(scene_or_meshes, Scene):
        scene = scene_or_meshes
    elif isinstance(scene_or_meshes, trimesh.Trimesh):
        raise ValueError("scene_or_meshes: pass a Scene or a list of trimesh.Trimesh, got one Trimesh")
    else:
        meshes = list(scene_or_meshes)
        if not all(isinstance(m, trimesh.Trimesh) for m in meshes):
            bad = next(type(m).__name__ for m in meshes if not isinstance(m, trimesh.Trimesh))
            raise ValueError(f"scene_or_meshes: must be a Scene or a list of trimesh.Trimesh, got a {bad}")
        if intrinsics is None:
            raise ValueError("intrinsics: required when rendering a list of meshes")
        scene = Scene.from_meshes(meshes, intrinsics)
    if len(scene.meshes) > 0xFFFF:
        raise ValueError(f"scene_or_meshes: at most 65535 meshes (uint16 instance ids), got {len(scene.meshes)}")
    return scene


def _check_culling(culling: str | Sequence[str] | None, n_meshes: int) -> tuple[str, ...]:
    from pipeline.render.culling import CULL_MODES

    if culling is None:
        return ("none",) * n_meshes
    modes = tuple(culling) if not isinstance(culling, str) else (culling,) * n_meshes
    if len(modes) != n_meshes or any(m not in CULL_MODES for m in modes):
        raise ValueError(f"culling: must give one of {', '.join(CULL_MODES)} per scene mesh ({n_meshes}), "
                         f"got {list(modes)!r}")
    return modes


def camera_paths(intrinsics: Intrinsics, sensor: SensorModel | None, T_world_cam: Any) -> list:
    """The cameras a :class:`Renderer` with this colour camera and sensor draws, over the colour poses
    ``T_world_cam`` (N, 4, 4): a list of :class:`pipeline.render.culling.CameraPath` (the colour
    camera, then the depth camera at ``T_world_cam @ T_color_depth``), each with the pinhole it is
    drawn with (a distorted camera's wider render)."""
    from pipeline.render.culling import CameraPath
    from pipeline.render.lens import render_intrinsics

    def drawn(intr: Intrinsics) -> Intrinsics:
        return render_intrinsics(intr) if sensor is not None and intr.distortion is not None else intr

    poses = np.asarray(T_world_cam, dtype=np.float64).reshape(-1, 4, 4)
    paths = [CameraPath(poses, drawn(intrinsics))]
    if sensor is not None and sensor.rig is not None:
        paths.append(CameraPath(poses @ np.asarray(sensor.rig.T_color_depth, dtype=np.float64),
                                drawn(sensor.rig.depth)))
    return paths


def _lens_for(intrinsics: Intrinsics) -> LensResampler | None:
    return LensResampler.for_camera(intrinsics) if intrinsics.distortion is not None else None
