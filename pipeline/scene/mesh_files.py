"""The files behind a mesh entry: what trimesh read (for the job's fingerprint) and whether its textures are whole.

trimesh reads the files a mesh refers to (a .gltf's .bin buffers and images, an .obj's .mtl and its
textures) through a resolver, and when one is missing or cannot be decoded it logs a debug line and
goes on without it: the mesh renders untextured without a word. :class:`RecordingResolver` is trimesh's
own file resolver (names confined to the mesh file's folder) that also records every file it was
asked for; :func:`reference_problems` then names each one that was missing or is an image that does
not decode, and each image embedded in a glTF file (.glb's binary chunk, ``data:`` URIs) that does not.
"""
from __future__ import annotations

import base64
import binascii
import io
import json
import os
import stat
import struct
from dataclasses import dataclass
from pathlib import Path

import trimesh

__all__ = ["Reference", "RecordingResolver", "reference_problems", "held_image_problems", "TEXTURE_ATTRIBUTES"]

TEXTURE_ATTRIBUTES = ("image", "baseColorTexture", "metallicRoughnessTexture", "normalTexture",
                      "occlusionTexture", "emissiveTexture")
"""Material attributes that hold a texture image (trimesh's SimpleMaterial and PBRMaterial)."""


@dataclass(frozen=True)
class Reference:
    """A file a mesh file referred to.

    Attributes
    ----------
    name : str
        As written in the mesh file.
    path : Path or None
        Absolute path it resolved to (None: it leaves the mesh file's folder).
    data : bytes or None
        Its bytes; None when it could not be read.
    problem : str or None
        Why it could not be read (``file not found``, ...), None when it was.
    """

    name: str
    path: Path | None
    data: bytes | None
    problem: str | None = None


class RecordingResolver(trimesh.resolvers.FilePathResolver):
    """trimesh's FilePathResolver (same look-up), recording each file asked for in :attr:`references`."""

    def __init__(self, source: str | os.PathLike, references: list[Reference] | None = None) -> None:
        super().__init__(str(source))
        self.references: list[Reference] = [] if references is None else references

    def namespaced(self, namespace: str) -> RecordingResolver:
        return RecordingResolver(os.path.join(self.parent, namespace), self.references)

    def get(self, name: str) -> bytes:
        for candidate in (name.strip(), name.strip().lstrip("/"), os.path.split(name)[-1]):
            try:
                path = self.absolute(candidate)
            except ValueError:
                continue
            if path.exists():
                return self._read(name, path)
        try:
            path = self.absolute(name)
        except ValueError:
            self.references.append(Reference(name, None, None, "leaves the mesh file's folder"))
            raise
        self.references.append(Reference(name, path, None, "file not found"))
        raise FileNotFoundError(name)

    def _read(self, name: str, path: Path) -> bytes:
        # A FIFO or a device would block or never end: only regular files are read.
        if not stat.S_ISREG(path.stat().st_mode):
            self.references.append(Reference(name, path, None, "not a regular file"))
            raise OSError(f"not a regular file: {path}")
        try:
            data = path.read_bytes()
        except OSError as err:
            self.references.append(Reference(name, path, None, err.strerror or type(err).__name__))
            raise
        self.references.append(Reference(name, path, data))
        return data


def _image_suffixes() -> frozenset[str]:
    from PIL import Image

    return frozenset(Image.registered_extensions())


def _why(err: Exception) -> str:
    from PIL import Image

    if isinstance(err, Image.UnidentifiedImageError):
        return "cannot be decoded (not an image format Pillow reads)"
    detail = " ".join(str(err).split())[:120]
    return f"cannot be decoded ({detail or type(err).__name__})"


def _open_problem(data: bytes) -> str | None:
    """None when Pillow opens ``data`` as an image (its header: what trimesh needs to keep it), else why
    not. The pixels are decoded by :func:`held_image_problems`, once, on the images trimesh keeps."""
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)):
            pass
    except Exception as err:   # Pillow raises many kinds (OSError, SyntaxError, ValueError, ...)
        return _why(err)
    return None


def reference_problems(mesh_path: Path, references: list[Reference]) -> list[str]:
    """One line for each referenced file that is missing or unreadable, each referenced image (by
    suffix) that is not an image, and each texture image embedded in a glTF file that is not, e.g.
    ``texture /abs/wood.png: file not found (box.obj refers to it)`` (trimesh drops those silently)."""
    suffixes = _image_suffixes()
    problems = []
    for ref in references:
        is_image = Path(ref.name).suffix.lower() in suffixes
        what = f"{'texture' if is_image else 'file'} {ref.path if ref.path is not None else repr(ref.name)}"
        problem = ref.problem if ref.problem is not None or not is_image else _open_problem(ref.data)
        if problem is not None:
            problems.append(f"{what}: {problem} ({mesh_path.name} refers to it)")
    if mesh_path.suffix.lower() in (".glb", ".gltf"):
        problems += [f"{mesh_path}: {what}: {problem}" for what, problem in _embedded_image_problems(mesh_path)]
    return problems


def _embedded_image_problems(path: Path) -> list[tuple[str, str]]:
    """``(which image, problem)`` for each texture image stored inside a glTF file (binary chunk,
    ``data:`` URIs) that Pillow cannot open."""
    try:
        header, binary = _gltf_parts(path.read_bytes(), path.suffix.lower() == ".glb")
        used = {t.get("source") for t in header.get("textures", [])}
        images = header.get("images", [])
        views = header.get("bufferViews", [])
        buffers = header.get("buffers", [])
    except (ValueError, KeyError, TypeError, AttributeError, struct.error, OSError):
        return []   # not glTF as this reader understands it: trimesh's own load decides
    problems = []
    for i, image in enumerate(images):
        if i not in used or not isinstance(image, dict):
            continue
        what = f"embedded texture image {i}" + (f" {image['name']!r}" if isinstance(image.get("name"), str) else "")
        if image.get("mimeType") == "image/ktx2":
            problems.append((what, "is a KTX2 texture, which cannot be read"))
            continue
        try:
            blob = _embedded_blob(image, views, buffers, binary, path.parent)
        except (ValueError, KeyError, TypeError, IndexError, binascii.Error, OSError):
            problems.append((what, "its data cannot be found in the file"))
            continue
        problem = None if blob is None else _open_problem(blob)
        if problem is not None:
            problems.append((what, problem))
    return problems


def _gltf_parts(data: bytes, is_glb: bool) -> tuple[dict, bytes | None]:
    """The JSON header and the binary chunk (None for .gltf) of a glTF file."""
    if not is_glb:
        return json.loads(data), None
    magic, _, _ = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF":
        raise ValueError("not a glb")
    json_len, _ = struct.unpack_from("<II", data, 12)
    header = json.loads(data[20:20 + json_len])
    binary = None
    if len(data) >= 28 + json_len:
        bin_len, _ = struct.unpack_from("<II", data, 20 + json_len)
        binary = data[28 + json_len:28 + json_len + bin_len]
    return header, binary


def _data_uri(uri: str) -> bytes:
    return base64.b64decode(uri[uri.index("base64,") + 7:])


def _embedded_blob(image: dict, views: list, buffers: list, binary: bytes | None, folder: Path) -> bytes | None:
    """The bytes of an image stored in a buffer or a ``data:`` URI; None for an image file of its own
    (the resolver reads and records those)."""
    uri = image.get("uri")
    if isinstance(uri, str):
        return _data_uri(uri) if uri.startswith("data:") else None
    view = views[image["bufferView"]]
    buffer = buffers[view.get("buffer", 0)]
    buffer_uri = buffer.get("uri")
    if buffer_uri is None:
        data = binary                       # a .glb's binary chunk
    elif buffer_uri.startswith("data:"):
        data = _data_uri(buffer_uri)
    else:
        file = (folder / buffer_uri).resolve()
        if not file.is_relative_to(folder.resolve()) or not file.is_file():
            return None                     # trimesh's resolver refuses it (and the load says so)
        data = file.read_bytes()
    if data is None:
        return None
    start = int(view.get("byteOffset", 0))
    return data[start:start + int(view["byteLength"])]


def held_image_problems(mesh_path: Path, geometries: list, references: list[Reference], drop: bool) -> list[str]:
    """One line for each texture image trimesh kept that does not decode (a truncated file); with
    ``drop`` such images are removed from their materials, which then render with their colour.

    Decoding here costs nothing extra: copying a mesh (and rendering it) decodes its images anyway.
    """
    paths = {ref.name: ref.path for ref in references}
    problems = []
    for geometry in geometries:
        material = getattr(getattr(geometry, "visual", None), "material", None)
        for attr in TEXTURE_ATTRIBUTES:
            image = getattr(material, attr, None)
            if image is None or not hasattr(image, "load"):
                continue
            try:
                image.load()
            except Exception as err:   # Pillow raises many kinds
                name = image.info.get("file_path")   # as the .mtl wrote it; glTF images have none
                problems.append(f"texture {paths.get(name) or name}: {_why(err)} ({mesh_path.name} refers to it)"
                                if name else f"{mesh_path}: a texture image: {_why(err)}")
                if drop:
                    setattr(material, attr, None)
    return problems
