"""Rendering: pyrender on OSMesa (CPU, no display) -> colour, z-depth and instance masks per pose.

One :class:`Renderer` holds one ``pyrender.OffscreenRenderer`` (one GL context) and one
``pyrender.Scene``; rendering a frame only moves the camera node (and the lights attached to the
camera). Use it as a context manager, or call :meth:`Renderer.close`, to release the GL context.

Conventions
-----------
- Poses are OpenCV camera poses ``T_world_cam`` (+X right, +Y down, +Z forward), world +Z up.
  The OpenGL boundary is crossed in one place, :meth:`Renderer._camera_node_pose` (and the
  intrinsics in :meth:`Renderer.__init__`), through :func:`pipeline.geometry.conventions.opengl_from_opencv`
  and :func:`pipeline.geometry.conventions.pyrender_camera_params` (principal point + 0.5: pyrender's pixel
  origin is the image corner, ours the first pixel centre).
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
- Only the pinhole part of the camera is rendered (distortion is applied afterwards by the
  depth-sensor/distortion stage, CONVENTIONS.md); skew cannot be rendered (ValueError).
- Surfaces are two-sided (back-face culling off in every pass, see
  :func:`_install_culling_switch`), like the ray casting the project uses as ground truth: an
  open surface (a wall, a leaf) is seen and labelled from both sides, identically in the colour,
  depth and instance passes, and lit from both sides with its own normal (see
  :func:`_two_sided_lighting`).
- Colour is deterministic, run to run and process to process (OSMesa software rasterisation,
  no multisampling, pyrender's node order pinned, see :func:`_add_node`). Textures and vertex
  colours are kept (``pyrender.Mesh.from_trimesh``); both are taken as sRGB (vertex colours are
  linearised like texels, so they show as authored); meshes without visuals are light grey.

pyrender (and so OpenGL) is imported lazily, inside :class:`Renderer`, after
``os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")``: a parent process may import this module
and start worker processes that each create their own OSMesa context.
"""
from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from pipeline.geometry import conventions as _conventions
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.transforms import check_rigid_transform
from pipeline.scene import Scene, SceneLight

__all__ = ["Renderer", "RenderResult", "depth_resolution", "DEFAULT_ZNEAR", "DEFAULT_ZFAR"]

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
    """

    color: np.ndarray
    depth: np.ndarray
    instance: np.ndarray | None = None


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


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] -> linear (IEC 61966-2-1), the inverse of the display curve."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear values in [0, 1] -> sRGB encoding (IEC 61966-2-1)."""
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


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
            encoded = np.append(_linear_to_srgb(linear[:3]), linear[3:4] if linear.size > 3 else 1.0)
            colours = np.tile(np.round(encoded * 255).astype(np.uint8), (len(part.vertices), 1))
        coloured.append(trimesh.Trimesh(part.vertices, part.faces, vertex_normals=part.vertex_normals,
                                        vertex_colors=colours, process=False))
    return keep + [trimesh.util.concatenate(coloured)]


_CULLING = {"allowed": True}   # set per pass by Renderer: False while a two-sided renderer draws


def _install_culling_switch(pyrender: Any) -> None:
    """Let a two-sided Renderer keep ``GL_CULL_FACE`` off in every pyrender pass (installed once).

    pyrender enables back-face culling in its depth-only and segmentation passes whatever the
    flags and materials say, so a surface seen from behind (an open wall, a scan with holes) would
    vanish there but not in colour. While a two-sided renderer draws, the switch is filtered out of
    pyrender's ``glEnable`` calls. (Uploading every triangle with both windings does the same with
    stock pyrender, at 1.5x the render time: llvmpipe's vertex stage is single-threaded.)
    """
    module = pyrender.renderer
    if getattr(module, "_camloop_culling_switch", False):
        return
    from OpenGL.GL import GL_CULL_FACE

    gl_enable = module.glEnable

    def glEnable(cap):
        if cap != GL_CULL_FACE or _CULLING["allowed"]:
            gl_enable(cap)

    module.glEnable = glEnable
    module._camloop_culling_switch = True


_FRONT_NORMAL_LINE = "vec3 n = normalize(get_normal());"


def _two_sided_lighting(offscreen: Any, pyrender: Any) -> None:
    """Shade the back of a surface with its own (negated) normal: two-sided lighting.

    pyrender's fragment shader lights every fragment with the front face's normal, so with
    culling off the back of an open surface would show only the ambient term. The renderer's
    shader cache is pointed at a copy of pyrender's own shaders (made from the installed files
    at run time, nothing vendored) whose ``mesh.frag`` flips the normal where ``gl_FrontFacing``
    is false. Left alone, with stock shaders, if the line to patch is not found.
    """
    import hashlib
    import tempfile
    from pathlib import Path

    cache = getattr(getattr(offscreen, "_renderer", None), "_program_cache", None)
    source = Path(pyrender.__file__).parent / "shaders"
    if cache is None or not (source / "mesh.frag").is_file():
        return
    mesh_frag = (source / "mesh.frag").read_text()
    if _FRONT_NORMAL_LINE not in mesh_frag:
        return
    patched = mesh_frag.replace(_FRONT_NORMAL_LINE, _FRONT_NORMAL_LINE + " if (!gl_FrontFacing) n = -n;")
    digest = hashlib.sha256(patched.encode()).hexdigest()[:16]
    target = Path(tempfile.gettempdir()) / f"camloop-shaders-{digest}"
    target.mkdir(exist_ok=True)
    for shader in source.iterdir():
        if shader.is_file() and not (target / shader.name).exists():
            text = patched if shader.name == "mesh.frag" else shader.read_text()
            tmp = target / f".{shader.name}.{os.getpid()}"
            tmp.write_text(text)
            os.replace(tmp, target / shader.name)       # atomic: worker processes may race here
    cache.shader_dir = str(target)


def _stabilise_program_cache(offscreen: Any) -> None:
    """Make pyrender reuse its compiled shader programs (a workaround for a pyrender bug on OSMesa).

    pyrender keys its program cache by ``OpenGL.contextdata.getContext()``, which on OSMesa is a new
    ctypes pointer object at every call (equal hashes, never ``==``): every draw call compiled and
    linked its shaders again, about 3 ms each, and kept the new program forever (a GL leak growing
    with every frame). One cache belongs to one renderer and one context, so the context can be
    left out of the key.
    """
    cache = getattr(getattr(offscreen, "_renderer", None), "_program_cache", None)
    if cache is None or not hasattr(cache, "get_program"):
        return                                   # another pyrender layout: leave it alone
    original = cache.get_program
    programs: dict[tuple, Any] = {}

    def get_program(vertex_shader, fragment_shader, geometry_shader=None, defines=None):
        key = (vertex_shader, fragment_shader, geometry_shader, tuple(sorted((defines or {}).items())))
        if key not in programs:
            programs[key] = original(vertex_shader, fragment_shader, geometry_shader, defines)
        return programs[key]

    cache.get_program = get_program


def _add_node(pr_scene: Any, pyrender: Any, order: int, pose: np.ndarray, **content: Any) -> Any:
    """Add a pyrender node whose hash is ``order``, so pyrender's node sets iterate the same way
    in every process.

    pyrender keeps nodes in sets, and a plain node hashes by its memory address: the lights were
    then summed in the shader in an order that changed from process to process, and a few pixels
    per frame differed by one grey level between two runs (float addition is not associative).
    Small integer hashes make the set order a function of the insertion order alone.
    """
    node = _ordered_node_class(pyrender)(matrix=pose, **content)
    node._camloop_order = order
    pr_scene.add_node(node)
    return node


_ORDERED_NODE: dict[int, type] = {}


def _ordered_node_class(pyrender: Any) -> type:
    if id(pyrender) not in _ORDERED_NODE:
        class OrderedNode(pyrender.Node):
            __eq__ = object.__eq__

            def __hash__(self) -> int:
                return self._camloop_order

        _ORDERED_NODE[id(pyrender)] = OrderedNode
    return _ORDERED_NODE[id(pyrender)]


class Renderer:
    """Render a scene from OpenCV camera poses (see the module docstring for conventions).

    Parameters
    ----------
    scene_or_meshes : Scene or sequence of trimesh.Trimesh
        A :class:`pipeline.scene.Scene` (its meshes at their ``T_world_mesh``, its lights, ambient
        and background), or meshes already in world coordinates (default lights).
    intrinsics : Intrinsics, optional
        The camera (image size and K); default: the scene's camera.
    segmentation : bool
        Also render the instance mask (a second, unlit pass per frame).
    znear, zfar : float
        Clipping planes in metres (0 < znear < zfar); see :func:`depth_resolution`.
    cull_back_faces : bool
        False (default): surfaces are two-sided, as the ray casting of ``camloop compare`` sees
        them. True: back faces are culled like stock pyrender/OpenGL, which is faster (about 1.3x
        here) and exact for closed meshes seen from outside, but shows holes where an open
        surface or the inside of a mesh is seen from behind.

    Examples
    --------
    >>> with Renderer(scene, scene.camera) as renderer:          # doctest: +SKIP
    ...     frame = renderer.render(T_world_cam)
    """

    def __init__(self, scene_or_meshes: Scene | Sequence[trimesh.Trimesh], intrinsics: Intrinsics | None = None,
                 segmentation: bool = False, znear: float = DEFAULT_ZNEAR, zfar: float = DEFAULT_ZFAR,
                 cull_back_faces: bool = False):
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
        intr = scene.camera if intrinsics is None else intrinsics
        if not isinstance(intr, Intrinsics):
            raise ValueError(f"intrinsics: must be a pipeline.geometry.camera.Intrinsics, got {type(intr).__name__}")
        znear, zfar = float(znear), float(zfar)
        if not (math.isfinite(znear) and znear > 0):
            raise ValueError(f"znear: must be > 0, got {znear}")
        if not (math.isfinite(zfar) and zfar > znear):
            raise ValueError(f"zfar: must be finite and > znear ({znear}), got {zfar}")
        cam_params = _conventions.pyrender_camera_params(intr)   # OpenCV -> pyrender principal point

        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        import pyrender  # lazy: OpenGL picks its platform at import (see module docstring)

        self._pyrender = pyrender
        self.scene = scene
        self.cull_back_faces = bool(cull_back_faces)
        self.intrinsics = intr
        self.segmentation = bool(segmentation)
        self.znear, self.zfar = znear, zfar

        self._pr_scene = pyrender.Scene(bg_color=np.asarray(scene.background, dtype=np.float64),
                                        ambient_light=np.asarray(scene.ambient, dtype=np.float64))
        default_material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=_UNTEXTURED_RGBA, metallicFactor=0.0, roughnessFactor=0.8)
        self._mesh_nodes = []
        for scene_mesh in scene.meshes:
            primitives = []
            for part in _merge_untextured(scene_mesh.parts):
                material = None if part.visual.defined else default_material
                # pyrender cannot interpolate per-face colours: those parts are drawn flat.
                smooth = part.visual.kind != "face"
                for primitive in pyrender.Mesh.from_trimesh(part, material=material, smooth=smooth).primitives:
                    primitive.material.doubleSided = not self.cull_back_faces
                    if primitive.color_0 is not None:
                        # Vertex colours (PLY scans, trimesh) are sRGB bytes, but pyrender multiplies
                        # them into its linear result before the display gamma: linearise them, as
                        # it does texture texels, so they show as authored instead of washed out.
                        colour = primitive.color_0.astype(np.float64)
                        colour[:, :3] = _srgb_to_linear(colour[:, :3])
                        primitive.color_0 = colour.astype(np.float32)
                    primitives.append(primitive)
            node = _add_node(self._pr_scene, pyrender, len(self._mesh_nodes), scene_mesh.T_world_mesh,
                             mesh=pyrender.Mesh(primitives=primitives, name=scene_mesh.name), name=scene_mesh.name)
            self._mesh_nodes.append(node)
        # Instance i + 1 encoded in the segmentation colour as (low byte, high byte, 0).
        self._seg_node_map = {node: ((i + 1) & 0xFF, (i + 1) >> 8, 0) for i, node in enumerate(self._mesh_nodes)}

        self._camera_lights: list[tuple[Any, np.ndarray]] = []   # (node, T_cam_light)
        for k, light in enumerate(scene.lights):
            node = _add_node(self._pr_scene, pyrender, len(self._mesh_nodes) + k,
                             _light_pose(light.position, light.direction), light=self._pyrender_light(light))
            if light.frame == "camera":
                self._camera_lights.append((node, _light_pose(light.position, light.direction)))

        self._camera_node = _add_node(self._pr_scene, pyrender, len(self._mesh_nodes) + len(scene.lights), np.eye(4),
                                      camera=pyrender.IntrinsicsCamera(znear=znear, zfar=zfar, **cam_params))
        _install_culling_switch(pyrender)
        self._flags = pyrender.RenderFlags.NONE if self.cull_back_faces else pyrender.RenderFlags.SKIP_CULL_FACES
        self._renderer = pyrender.OffscreenRenderer(viewport_width=intr.width, viewport_height=intr.height)
        _stabilise_program_cache(self._renderer)
        _two_sided_lighting(self._renderer, pyrender)

    # -- set-up helpers
    def _pyrender_light(self, light: SceneLight) -> Any:
        pr = self._pyrender
        if light.type == "directional":
            return pr.DirectionalLight(color=light.color, intensity=light.intensity, name=light.name)
        if light.type == "point":
            return pr.PointLight(color=light.color, intensity=light.intensity, range=light.range, name=light.name)
        return pr.SpotLight(color=light.color, intensity=light.intensity, range=light.range, name=light.name,
                            innerConeAngle=light.inner_cone, outerConeAngle=light.outer_cone)

    def _camera_node_pose(self, T_world_cam: Any) -> np.ndarray:
        """Place the camera (and camera-attached lights) at the OpenCV pose ``T_world_cam``."""
        T = check_rigid_transform(T_world_cam, "T_world_cam")
        if T.shape != (4, 4):
            raise ValueError(f"T_world_cam: must have shape (4, 4), got shape {T.shape}")
        if self._renderer is None:
            raise RuntimeError("Renderer: used after close()")
        self._pr_scene.set_pose(self._camera_node, _conventions.opengl_from_opencv(T))
        for node, T_cam_light in self._camera_lights:
            self._pr_scene.set_pose(node, T @ T_cam_light)   # lights have no camera-axis convention
        return T

    # -- rendering
    def _draw(self, flags: Any, **kwargs: Any) -> Any:
        """One pyrender pass, with back-face culling as this renderer wants it."""
        _CULLING["allowed"] = self.cull_back_faces
        try:
            return self._renderer.render(self._pr_scene, flags=flags, **kwargs)
        finally:
            _CULLING["allowed"] = True

    def render(self, T_world_cam: Any) -> RenderResult:
        """Render one frame from the camera pose ``T_world_cam`` (4, 4), OpenCV axes.

        Returns
        -------
        RenderResult
            ``color`` (H, W, 3) uint8, ``depth`` (H, W) float32 z in metres (0 = nothing),
            ``instance`` (H, W) uint16 or None.
        """
        self._camera_node_pose(T_world_cam)
        color, depth = self._draw(self._flags)
        instance = None
        if self.segmentation:
            seg, _ = self._draw(self._flags | self._pyrender.RenderFlags.SEG, seg_node_map=self._seg_node_map)
            instance = seg[..., 0].astype(np.uint16) | (seg[..., 1].astype(np.uint16) << 8)
        return RenderResult(color=np.ascontiguousarray(color[..., :3], dtype=np.uint8),
                            depth=np.ascontiguousarray(depth, dtype=np.float32),
                            instance=instance)

    def render_depth(self, T_world_cam: Any) -> np.ndarray:
        """Depth only (no shading; faster): (H, W) float32 z in metres, 0 = nothing."""
        self._camera_node_pose(T_world_cam)
        depth = self._draw(self._flags | self._pyrender.RenderFlags.DEPTH_ONLY)
        return np.ascontiguousarray(depth, dtype=np.float32)

    # -- life cycle
    def close(self) -> None:
        """Release the GL context (idempotent)."""
        if getattr(self, "_renderer", None) is not None:
            self._renderer.delete()
            self._renderer = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
