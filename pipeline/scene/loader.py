"""Loading a scene: the validated file's meshes read from disk, placed in the world, as a :class:`Scene`.

:func:`load_scene` reads the YAML (:mod:`pipeline.scene.yaml_io`), validates it into specs
(:mod:`pipeline.scene.schema`; the format: :mod:`pipeline.scene`), then resolves and loads every mesh
file. Every problem is one :class:`pipeline.errors.CamloopError` line naming the file and the key::

    scene.yaml: meshes[1].path: file not found: /abs/x.obj

Up axis
-------
The world is +Z up (docs/CONVENTIONS.md). glTF files (.glb, .gltf) are +Y up by the glTF 2.0
spec, so the loader rotates them +90 degrees about X (``(x, y, z) -> (x, -z, y)``: the file's +Y
becomes +Z) unless the entry says ``up: z``. Other formats have no declared up axis and are taken
as +Z up (``up: z``) unless the entry says ``up: y``. The mesh frame of a :class:`SceneMesh` is
the file's frame after this rotation and the ``scale``: ``p_mesh = diag(scale) R_up p_file``,
and ``p_world = T_world_mesh p_mesh``.

Files a mesh refers to (a .gltf's .bin, an .obj's .mtl and textures) are read through trimesh's
resolver, which (trimesh >= 5) refuses names that leave the mesh file's folder. Each one is recorded
(:mod:`pipeline.scene.mesh_files`): ``Scene.source_files`` lists them with the scene file and the mesh
files, for the render job's fingerprint; one that is missing or a texture image that does not decode
is an error naming it, unless the scene is loaded with ``allow_missing_textures`` (then those parts
render with their material colour).
"""
from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from pipeline.checks import format_literal
from pipeline.errors import CamloopError
from pipeline.formats.channels import channels_from_outputs
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.rig import DepthRig
from pipeline.scene.mesh_files import RecordingResolver, held_image_problems, reference_problems
from pipeline.scene.schema import DEFAULT_AMBIENT, DEFAULT_BACKGROUND, validate_scene_file, validate_trajectory
from pipeline.scene.schema_capture import CaptureSpec
from pipeline.scene.specs import (
    TRAJECTORY_TYPES,
    DepthSensorSpec,
    MeshSpec,
    NoiseSpec,
    SceneLight,
    TrajectorySpec,
    default_lights,
)
from pipeline.scene.yaml_io import read_yaml_mapping

__all__ = ["Scene", "SceneMesh", "load_scene", "GLTF_SUFFIXES", "R_ZUP_FROM_YUP"]

GLTF_SUFFIXES = (".glb", ".gltf")
# +90 degrees about X: a +Y-up file's +Y axis becomes the world's +Z (and +Z becomes -Y).
R_ZUP_FROM_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*://")


# ----------------------------------------------------------------------------- data classes


def _as_transform(T: Any, name: str) -> np.ndarray:
    arr = np.array(T, dtype=np.float64)
    if arr.shape != (4, 4) or not np.isfinite(arr).all() or not np.array_equal(arr[3], [0, 0, 0, 1]):
        raise ValueError(f"{name}: must be a finite (4, 4) homogeneous matrix, got {format_literal(arr)}")
    return arr


@dataclass(eq=False)
class SceneMesh:
    """One mesh of the scene.

    Attributes
    ----------
    name : str
    mesh : trimesh.Trimesh
        Geometry in the mesh frame (the file's frame after the up-axis rotation and the scale),
        with its visuals (texture + UV, vertex colours or material).
    T_world_mesh : (4, 4) float64
        Pose of the mesh frame in the world (``p_world = T_world_mesh p_mesh``).
    parts : tuple of trimesh.Trimesh
        The file's geometries, one per material, in the mesh frame (what the renderer draws, so
        each keeps its own texture); ``(mesh,)`` when the file has one.
    """

    name: str
    mesh: trimesh.Trimesh
    T_world_mesh: np.ndarray = field(default_factory=lambda: np.eye(4))
    parts: tuple = ()

    def __post_init__(self) -> None:
        if not isinstance(self.mesh, trimesh.Trimesh):
            raise ValueError(f"mesh: must be a trimesh.Trimesh, got {type(self.mesh).__name__}")
        self.T_world_mesh = _as_transform(self.T_world_mesh, "T_world_mesh")
        self.parts = tuple(self.parts) if self.parts else (self.mesh,)

    def world_mesh(self) -> trimesh.Trimesh:
        """A copy of :attr:`mesh` transformed into the world, visuals kept."""
        out = self.mesh.copy()
        out.apply_transform(self.T_world_mesh)
        return out


def _colour(value: Any, name: str, sizes: tuple[int, ...], pad_alpha: bool = False) -> np.ndarray:
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.size not in sizes or not np.isfinite(arr).all() or arr.min() < 0 or arr.max() > 1:
        raise ValueError(f"{name}: must be {' or '.join(map(str, sizes))} numbers in [0, 1], "
                         f"got {format_literal(arr)}")
    if pad_alpha and arr.size == 3:
        arr = np.append(arr, 1.0)
    return arr


@dataclass(eq=False, kw_only=True)
class Scene:
    """A loaded scene (the file format: :mod:`pipeline.scene`).

    Attributes
    ----------
    path : pathlib.Path or None
        Absolute path of the scene file (None for :meth:`from_meshes`).
    meshes : list of SceneMesh
    camera : pipeline.geometry.camera.Intrinsics
    trajectory : TrajectorySpec or None
        The ``trajectory:`` section, every default filled in (:mod:`pipeline.scene.specs`).
    lights : list of SceneLight
    background : (4,) float64 RGBA in [0, 1]
    ambient : (3,) float64 RGB in [0, 1]
    raw : dict
        The YAML as loaded (before defaults).
    depth_rig : DepthRig or None
        The colour camera (``camera``) and the depth camera beside it, when the file declares a
        ``depth_sensor`` (else depth comes from the colour camera).
    depth_sensor : DepthSensorSpec or None
        The rest of that section (preset, hole filling); None exactly when ``depth_rig`` is None.
    noise : NoiseSpec
        The ``noise:`` section with its preset expanded; ``NoiseSpec()`` (nothing on) without one.
    source_files : tuple of Path
        Every file the scene was read from, absolute: the scene file, each mesh file and each file a
        mesh referred to (buffers, materials, textures; one that was missing too). Empty for
        :meth:`from_meshes`.
    outputs : tuple of str
        The optional ground-truth channels the ``outputs:`` key asks for
        (:data:`pipeline.formats.channels.CHANNELS`), ``()`` without it.
    capture : CaptureSpec
        ``stereo:``, ``camera.exposure``/``exposure_samples``/``rolling_shutter``
        (:mod:`pipeline.scene.schema_capture`); ``CaptureSpec()`` (nothing) without them.
    """

    meshes: list[SceneMesh]
    camera: Intrinsics
    trajectory: TrajectorySpec | None = None
    lights: list[SceneLight] = field(default_factory=default_lights)
    background: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_BACKGROUND))
    ambient: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_AMBIENT))
    path: Path | None = None
    raw: dict = field(default_factory=dict)
    depth_rig: DepthRig | None = None
    depth_sensor: DepthSensorSpec | None = None
    noise: NoiseSpec = field(default_factory=NoiseSpec)
    source_files: tuple[Path, ...] = ()
    outputs: tuple[str, ...] = ()
    capture: CaptureSpec = field(default_factory=CaptureSpec)

    def __post_init__(self) -> None:
        if not isinstance(self.camera, Intrinsics):
            raise ValueError(f"camera: must be a pipeline.geometry.camera.Intrinsics, got {type(self.camera).__name__}")
        self._check_types()
        if self.depth_rig is not None and self.depth_rig.color != self.camera:
            raise ValueError("depth_rig: its colour camera must be the scene's camera")
        if self.depth_rig is None and self.depth_sensor is not None:
            raise ValueError("depth_sensor: needs a depth_rig (the depth camera it describes)")
        if self.depth_rig is not None and self.depth_sensor is None:
            self.depth_sensor = DepthSensorSpec()
        self.meshes = list(self.meshes)
        if not all(isinstance(m, SceneMesh) for m in self.meshes):
            raise ValueError("meshes: must be SceneMesh objects (use Scene.from_meshes for trimeshes)")
        self.lights = list(self.lights)
        self.source_files = tuple(Path(p) for p in self.source_files)
        try:
            self.outputs = channels_from_outputs(self.outputs)
        except ValueError as err:
            raise ValueError(f"outputs: {err}") from None
        self.background = _colour(self.background, "background", (3, 4), pad_alpha=True)
        self.ambient = _colour(self.ambient, "ambient", (3,))

    def _check_types(self) -> None:
        optional = {"trajectory": tuple(TRAJECTORY_TYPES.values()), "depth_rig": DepthRig,
                    "depth_sensor": DepthSensorSpec}
        for name, kind in optional.items():
            value = getattr(self, name)
            if value is not None and not isinstance(value, kind):
                raise ValueError(f"{name}: must be a {name.replace('_', ' ')} spec (pipeline.scene.specs) or None, "
                                 f"got {type(value).__name__}")
        if not isinstance(self.noise, NoiseSpec):
            raise ValueError(f"noise: must be a NoiseSpec (NoiseSpec() for none), got {type(self.noise).__name__}")

    @classmethod
    def from_meshes(cls, meshes: Sequence[trimesh.Trimesh | SceneMesh], camera: Intrinsics, *,
                    names: Sequence[str] | None = None, trajectory: dict | TrajectorySpec | None = None,
                    lights: Sequence[SceneLight] | None = None, background: Any = DEFAULT_BACKGROUND,
                    ambient: Any = DEFAULT_AMBIENT) -> Scene:
        """A scene from meshes already in the world (tests, re-rendering a reconstruction).

        Parameters
        ----------
        meshes : sequence of trimesh.Trimesh (world coordinates, ``T_world_mesh = I``) or SceneMesh
        camera : Intrinsics
        names : names of the meshes (default ``mesh0``, ``mesh1``, ...)
        trajectory : dict or TrajectorySpec, optional
            A ``trajectory:`` section, validated like the file's
            (:func:`pipeline.scene.schema.validate_trajectory`), or its spec.
        lights : default :func:`pipeline.scene.specs.default_lights`
        """
        items = []
        for i, m in enumerate(meshes):
            if isinstance(m, SceneMesh):
                items.append(m)
            else:
                items.append(SceneMesh(names[i] if names else f"mesh{i}", m, np.eye(4)))
        is_spec = trajectory is None or isinstance(trajectory, tuple(TRAJECTORY_TYPES.values()))
        spec = trajectory if is_spec else validate_trajectory(trajectory)
        return cls(meshes=items, camera=camera, trajectory=spec,
                   lights=default_lights() if lights is None else list(lights),
                   background=background, ambient=ambient)

    def world_meshes(self) -> list[trimesh.Trimesh]:
        """Each mesh transformed into the world (copies, visuals kept), in scene order."""
        return [m.world_mesh() for m in self.meshes]

    def world_mesh(self) -> trimesh.Trimesh:
        """All triangles in the world as one mesh (geometry only, for ray casting).

        ``metadata["face_instance"]`` (F,) uint16 gives each face's mesh index + 1, the label
        the renderer's instance mask uses.
        """
        vertices, faces, labels, offset = [], [], [], 0
        for i, m in enumerate(self.meshes):
            R, t = m.T_world_mesh[:3, :3], m.T_world_mesh[:3, 3]
            vertices.append(np.asarray(m.mesh.vertices, dtype=np.float64) @ R.T + t)
            faces.append(np.asarray(m.mesh.faces, dtype=np.int64) + offset)
            labels.append(np.full(len(m.mesh.faces), i + 1, dtype=np.uint16))
            offset += len(m.mesh.vertices)
        out = trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)
        out.metadata["face_instance"] = np.concatenate(labels)
        return out


# ----------------------------------------------------------------------------- mesh files


def _resolve_mesh_path(entry: MeshSpec, index: int, scene_dir: Path, root: Path | None, file: str) -> Path:
    where = f"meshes[{index}].path"
    raw = entry.path
    if _URL.match(raw):
        raise CamloopError(f"remote URLs are not supported (give a local file), got {raw!r}", file=file, field=where)
    if not raw.strip():
        raise CamloopError("must be a file path, got ''", file=file, field=where)
    candidate = Path(raw)
    if not candidate.is_absolute():
        candidate = scene_dir / candidate
    resolved = candidate.resolve()
    if root is not None and not resolved.is_relative_to(root):
        raise CamloopError(f"outside the allowed root {root}: {resolved}", file=file, field=where)
    if not resolved.exists():
        raise CamloopError(f"file not found: {resolved}", file=file, field=where)
    if not resolved.is_file():
        raise CamloopError(f"not a file: {resolved}", file=file, field=where)
    suffix = resolved.suffix.lower().lstrip(".")
    if suffix not in trimesh.available_formats():
        raise CamloopError(f"not a mesh format trimesh loads ('.{suffix}'; e.g. glb, gltf, obj, ply, stl, off): "
                           f"{resolved}", file=file, field=where)
    return resolved


def _load_parts(path: Path, file: str, where: str, allow_missing_textures: bool
                ) -> tuple[list[trimesh.Trimesh], list[Path]]:
    """The triangle geometries of a mesh file, each with its scene-graph transform applied, and the
    files it referred to (absolute; read or not)."""
    resolver = RecordingResolver(path)
    try:
        loaded = trimesh.load(str(path), force="scene", resolver=resolver)
    except Exception as err:
        problems = reference_problems(path, resolver.references)
        if problems:   # a missing .bin says more than trimesh's error
            _refuse(problems, file, where, hint="")
        detail = " ".join(str(err).split())[:200]
        raise CamloopError(f"cannot load {path} as a mesh ({type(err).__name__}: {detail})",
                           file=file, field=where) from None
    # Before the copies below: they decode the images (and fail on one that does not decode).
    problems = reference_problems(path, resolver.references) + held_image_problems(
        path, list(loaded.geometry.values()), resolver.references, drop=allow_missing_textures)
    if problems and not allow_missing_textures:
        _refuse(problems, file, where)
    parts = []
    for node in loaded.graph.nodes_geometry:
        T_file_geom, geom_name = loaded.graph[node]
        geom = loaded.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        part = geom.copy()
        part.apply_transform(T_file_geom)
        parts.append(part)
    if not parts:
        _check_finite_vertices(path, file, where)   # trimesh drops the faces of non-finite vertices
        raise CamloopError(f"no triangles in {path} (not a mesh file, or empty geometry)", file=file, field=where)
    vertices = np.concatenate([p.vertices for p in parts])
    if not np.isfinite(vertices).all():
        raise CamloopError(f"non-finite vertex coordinates in {path}", file=file, field=where)
    return parts, [ref.path for ref in resolver.references if ref.path is not None]


_ALLOW_HINT = "; render with --allow-missing-textures to go on without it"


def _refuse(problems: list[str], file: str, where: str, hint: str = _ALLOW_HINT) -> None:
    """The first problem with a file a mesh refers to, as the one-line error."""
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    raise CamloopError(f"{problems[0]}{more}{hint}", file=file, field=where)


def _check_finite_vertices(path: Path, file: str, where: str) -> None:
    """An error naming the first non-finite vertex of the file's raw geometry, if it has one."""
    try:
        raw = trimesh.load(str(path), force="scene", process=False)
    except Exception:
        return
    for geom in raw.geometry.values():
        vertices = np.asarray(getattr(geom, "vertices", np.zeros((0, 3))), dtype=np.float64)
        bad = ~np.isfinite(vertices).all(axis=1) if vertices.ndim == 2 else np.zeros(0, bool)
        if bad.any():
            k = int(np.argmax(bad))
            raise CamloopError(f"{path}: vertices must be finite, got vertex {k} = {format_literal(vertices[k])} "
                               f"({int(bad.sum())} of {len(vertices)} are not)", file=file, field=where)


def _has_own_colour(part: trimesh.Trimesh) -> bool:
    visual = part.visual
    if visual.kind == "vertex" or visual.kind == "face":
        return True
    if visual.kind == "texture" and visual.uv is not None:
        mat = getattr(visual, "material", None)
        # PBRMaterial (glTF) keeps the image as baseColorTexture, SimpleMaterial (.mtl) as image.
        return getattr(mat, "baseColorTexture", None) is not None or getattr(mat, "image", None) is not None
    return False


def _concatenate(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """One mesh of all parts; trimesh packs their textures into one atlas (the renderer draws the
    parts themselves). Visuals that cannot be merged are dropped from the merged copy only."""
    try:
        return trimesh.util.concatenate(parts)
    except Exception:
        return trimesh.util.concatenate([trimesh.Trimesh(p.vertices, p.faces, process=False) for p in parts])


def _mesh_name(entry: MeshSpec, path: Path, names: set[str], file: str, where: str) -> str:
    """The entry's name (unique, else an error), or the file stem made unique with ``_1``, ``_2`` ..."""
    if entry.name is not None:
        if entry.name in names:
            raise CamloopError(f"duplicate mesh name {entry.name!r}", file=file, field=where + ".name")
        name = entry.name
    else:
        name, k = path.stem, 1
        while name in names:
            name, k = f"{path.stem}_{k}", k + 1
    names.add(name)
    return name


def _build_mesh(entry: MeshSpec, index: int, path: Path, names: set[str], file: str,
                allow_missing_textures: bool) -> tuple[SceneMesh, list[Path]]:
    """The entry's mesh and the files it referred to."""
    where = f"meshes[{index}]"
    parts, references = _load_parts(path, file, where + ".path", allow_missing_textures)
    up = entry.up or ("y" if path.suffix.lower() in GLTF_SUFFIXES else "z")
    M = np.eye(4)
    M[:3, :3] = np.diag(np.asarray(entry.scale, dtype=np.float64)) @ (R_ZUP_FROM_YUP if up == "y" else np.eye(3))
    # Python floats overflow to inf quietly: the largest scaled coordinate says whether numpy would.
    if float(max(np.abs(p.vertices).max() for p in parts)) * max(entry.scale) == math.inf:
        raise CamloopError(f"makes the vertices of {path} overflow (not finite), got {format_literal(entry.scale)}",
                           file=file, field=where + ".scale")
    if not np.array_equal(M, np.eye(4)):
        for part in parts:
            part.apply_transform(M)
    if entry.color is not None:
        rgba = np.round(np.append(entry.color, 1.0)[:4] * 255).astype(np.uint8)
        for part in parts:
            if not _has_own_colour(part):
                part.visual = trimesh.visual.ColorVisuals(part, vertex_colors=np.tile(rgba, (len(part.vertices), 1)))
    mesh = parts[0] if len(parts) == 1 else _concatenate(parts)
    name = _mesh_name(entry, path, names, file, where)
    return SceneMesh(name, mesh, entry.T_world_mesh, tuple(parts)), references


def load_scene(path: str | Path, root: str | Path | None = None, *, allow_missing_textures: bool = False) -> Scene:
    """Load and validate a scene file (format: :mod:`pipeline.scene`).

    Parameters
    ----------
    path : str or Path
        The YAML scene file; mesh paths inside are relative to its folder.
    root : str or Path, optional
        Confine mesh files to this directory (symlinks resolved before the check).
    allow_missing_textures : bool
        Render the parts whose texture (or other file a mesh refers to) is missing or does not decode
        with their material colour, instead of refusing the scene. Geometry-only users (ray casting)
        pass True.

    Returns
    -------
    Scene

    Raises
    ------
    CamloopError
        ``<path as given>: <key path>: what, got X`` (one line) for anything wrong in the file,
        a mesh that is missing, outside ``root``, remote, or not a mesh, a texture that is missing or
        does not decode.
    """
    path = Path(path)
    file = str(path)
    raw = read_yaml_mapping(path, file)
    spec = validate_scene_file(raw, file)
    scene_dir = path.resolve().parent
    root_dir = None if root is None else Path(root).resolve()
    if root_dir is not None and not root_dir.is_dir():
        raise CamloopError(f"root is not a directory: {root_dir}", file=file)
    resolved = [_resolve_mesh_path(m, i, scene_dir, root_dir, file) for i, m in enumerate(spec.meshes)]
    names: set[str] = set()
    meshes, sources = [], [path.resolve()]
    for i, (entry, mesh_path) in enumerate(zip(spec.meshes, resolved)):
        mesh, references = _build_mesh(entry, i, mesh_path, names, file, allow_missing_textures)
        meshes.append(mesh)
        sources += [mesh_path, *references]
    return Scene(path=path.resolve(), meshes=meshes, camera=spec.camera, trajectory=spec.trajectory,
                 lights=list(spec.lights), background=spec.background, ambient=spec.ambient, raw=raw,
                 depth_rig=spec.depth_rig, depth_sensor=spec.depth_sensor, noise=spec.noise,
                 source_files=tuple(dict.fromkeys(sources)), outputs=spec.outputs, capture=spec.capture)
