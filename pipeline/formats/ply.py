"""PLY files (Stanford polygon format): point clouds and triangle meshes, binary little-endian.

The writer emits what Open3D, MeshLab, CloudCompare and trimesh all read:

    ply
    format binary_little_endian 1.0
    comment camloop: world frame +Z up, metres
    element vertex N
    property float x            (or double, with double=True)
    property float y
    property float z
    property float nx           (when normals are given)
    property float ny
    property float nz
    property uchar red          (when colours are given)
    property uchar green
    property uchar blue
    element face F              (when faces are given)
    property list uchar int vertex_indices
    end_header

The reader parses the header and reads the body with one structured numpy dtype per element (no
Python loop per vertex). It accepts binary little- and big-endian files and ASCII files, any scalar
property types, and faces whose lists all have the same length (triangles; quads are split in two).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.errors import CamloopError
from pipeline.formats.io import atomic_write_bytes

__all__ = ["PlyData", "encode_ply", "write_ply", "read_ply"]

# PLY scalar type names (both spellings of the spec) -> numpy kinds.
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


@dataclass
class PlyData:
    """The contents of a PLY file.

    Attributes
    ----------
    points : (N, 3) float64
        Vertex positions.
    colors : (N, 3) uint8 or None
        Vertex colours, RGB (an alpha channel in the file is dropped).
    normals : (N, 3) float64 or None
        Vertex normals.
    faces : (F, 3) int64 or None
        Triangles as vertex indices (None for a point cloud).
    """

    points: np.ndarray
    colors: np.ndarray | None = None
    normals: np.ndarray | None = None
    faces: np.ndarray | None = None


def _as_rows(values, name: str, n: int | None, dtype) -> np.ndarray:
    arr = np.asarray(values)
    if arr.ndim != 2 or arr.shape[1] != 3 or (n is not None and arr.shape[0] != n):
        want = f"({n}, 3)" if n is not None else "(N, 3)"
        raise ValueError(f"{name}: must have shape {want}, got shape {arr.shape}")
    return arr.astype(dtype, copy=False)


def encode_ply(points, colors=None, normals=None, faces=None, *, double: bool = False,
               comment: str | None = "camloop: world frame +Z up, metres") -> bytes:
    """The bytes of a binary little-endian PLY (see :func:`write_ply` for the arguments)."""
    points = _as_rows(points, "points", None, np.float64 if double else np.float32)
    n = points.shape[0]
    if not np.isfinite(points).all():
        raise ValueError("points: must be finite")
    fields = [("x", points.dtype), ("y", points.dtype), ("z", points.dtype)]
    columns = [points]
    if normals is not None:
        normals = _as_rows(normals, "normals", n, np.float32)
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
        columns.append(normals)
    if colors is not None:
        colors = np.asarray(colors)
        if colors.dtype != np.uint8:
            if np.issubdtype(colors.dtype, np.floating) and colors.size and colors.max() <= 1.0:
                raise ValueError("colors: must be uint8 0-255 (got floats in [0, 1]; multiply by 255)")
            colors = np.clip(np.rint(colors), 0, 255)
        colors = _as_rows(colors, "colors", n, np.uint8)
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        columns.append(colors)
    vertex = np.empty(n, dtype=np.dtype([(name, np.dtype(t).newbyteorder("<")) for name, t in fields]))
    col = 0
    for block in columns:
        for k in range(3):
            vertex[fields[col][0]] = block[:, k]
            col += 1

    header = ["ply", "format binary_little_endian 1.0"]
    if comment:
        header.append(f"comment {comment}")
    header.append(f"element vertex {n}")
    type_names = {np.dtype("f4"): "float", np.dtype("f8"): "double", np.dtype("u1"): "uchar"}
    for name, t in fields:
        header.append(f"property {type_names[np.dtype(t)]} {name}")
    body = [vertex]  # joined straight from the arrays' buffers: one copy of the payload, not three
    if faces is not None:
        faces = np.asarray(faces)
        if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
            raise ValueError(f"faces: must be an integer (F, 3) array, got shape {faces.shape} "
                             f"dtype {faces.dtype}")
        if faces.size and (faces.min() < 0 or faces.max() >= n):
            raise ValueError(f"faces: indices must be in [0, {n}), got [{faces.min()}, {faces.max()}]")
        face = np.empty(faces.shape[0], dtype=np.dtype([("n", "u1"), ("v", "<i4", (3,))]))
        face["n"] = 3
        face["v"] = faces
        header += [f"element face {faces.shape[0]}", "property list uchar int vertex_indices"]
        body.append(face)
    header.append("end_header")
    return b"".join([("\n".join(header) + "\n").encode("ascii"), *body])


def write_ply(path: str | os.PathLike, points, colors=None, normals=None, faces=None, *,
              double: bool = False) -> Path:
    """Write a point cloud or a triangle mesh as binary little-endian PLY, atomically.

    Parameters
    ----------
    path : str or PathLike
        Target ``.ply`` file.
    points : (N, 3) float
        Vertex positions (metres, in whatever frame the caller uses; camloop writes world).
    colors : (N, 3) uint8, optional
        RGB per vertex (floats 0-255 are rounded; floats in [0, 1] are refused as ambiguous).
    normals : (N, 3) float, optional
        Unit normals per vertex, stored as float32.
    faces : (F, 3) int, optional
        Triangles (vertex indices); omit for a point cloud.
    double : bool
        Store positions as float64 instead of float32 (float32 keeps ~0.1 um at 1 m).

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write_bytes(path, encode_ply(points, colors, normals, faces, double=double))


# ----------------------------------------------------------------------------------- reading

def _parse_header(data: bytes, path: Path) -> tuple[str, list, int]:
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise CamloopError("not a PLY file (no 'ply' magic or no end_header)", file=str(path))
    nl = data.find(b"\n", end)
    body_start = len(data) if nl < 0 else nl + 1
    fmt = None
    elements: list = []  # [name, count, [(prop, dtype) or (prop, count_dtype, item_dtype, 'list')]]
    for raw_line in data[:end].decode("ascii", errors="replace").splitlines()[1:]:
        words = raw_line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            elements.append([words[1], int(words[2]), []])
        elif words[0] == "property" and elements:
            try:
                if words[1] == "list":
                    elements[-1][2].append((words[4], _PLY_TYPES[words[2]], _PLY_TYPES[words[3]]))
                else:
                    elements[-1][2].append((words[2], _PLY_TYPES[words[1]]))
            except (KeyError, IndexError):
                raise CamloopError(f"unsupported PLY property line {raw_line.strip()!r}",
                                   file=str(path)) from None
    if fmt not in ("binary_little_endian", "binary_big_endian", "ascii"):
        raise CamloopError(f"unsupported PLY format {fmt!r}", file=str(path))
    return fmt, elements, body_start


def _read_binary_element(data: bytes, offset: int, count: int, props: list, endian: str,
                         path: Path) -> tuple[dict, int]:
    """One element's columns; a list property must have the same length in every row."""
    fields = []
    for prop in props:
        if len(prop) == 2:
            fields.append((prop[0], endian + prop[1]))
        else:  # list: peek the first row's length, then read all rows with a fixed-size dtype
            probe = np.dtype([(f[0], f[1]) if len(f) == 2 else (f[0], f[1], f[2]) for f in fields])
            first = offset + probe.itemsize
            n_items = int(np.frombuffer(data, endian + prop[1], 1, first)[0]) if count else 0
            fields.append((prop[0] + "__n", endian + prop[1]))
            fields.append((prop[0], endian + prop[2], (n_items,)))
    dtype = np.dtype([f if len(f) == 2 else (f[0], f[1], f[2]) for f in fields])
    if offset + dtype.itemsize * count > len(data):
        raise CamloopError("truncated PLY body (or faces of mixed polygon sizes)", file=str(path))
    rows = np.frombuffer(data, dtype, count, offset)
    for prop in props:
        if len(prop) == 3 and count and (rows[prop[0] + "__n"] != rows[prop[0] + "__n"][0]).any():
            raise CamloopError("PLY faces of mixed polygon sizes are not supported", file=str(path))
    return {name: rows[name] for name in dtype.names}, offset + dtype.itemsize * count


def _read_ascii_elements(text: str, elements: list, path: Path) -> dict:
    lines = [ln for ln in text.split("\n") if ln.strip()]
    out: dict = {}
    pos = 0
    for name, count, props in elements:
        block = lines[pos:pos + count]
        pos += count
        if len(block) < count:
            raise CamloopError(f"truncated ASCII PLY: {name} has {len(block)} of {count} rows", file=str(path))
        table = np.array([ln.split() for ln in block], dtype=np.float64) if count else np.zeros((0, 0))
        cols: dict = {}
        c = 0
        for prop in props:
            if len(prop) == 2:
                cols[prop[0]] = table[:, c].astype(prop[1])
                c += 1
            else:
                k = int(table[0, c]) if count else 0
                cols[prop[0]] = table[:, c + 1:c + 1 + k].astype(np.int64)
                c += 1 + k
        out[name] = cols
    return out


def read_ply(path: str | os.PathLike) -> PlyData:
    """Read a PLY point cloud or mesh (binary or ASCII).

    Returns
    -------
    PlyData
        ``points (N, 3) float64``; ``colors (N, 3) uint8`` when the file has red/green/blue
        (or diffuse_red...); ``normals (N, 3)`` when it has nx/ny/nz; ``faces (F, 3) int64``
        when it has a face element (quads are split into two triangles).

    Raises
    ------
    CamloopError
        Missing file, not a PLY, or a layout this reader does not support (names the file).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise CamloopError("missing file", file=str(path)) from None
    fmt, elements, offset = _parse_header(data, path)
    columns: dict = {}
    if fmt == "ascii":
        columns = _read_ascii_elements(data[offset:].decode("ascii"), elements, path)
    else:
        endian = "<" if fmt == "binary_little_endian" else ">"
        for name, count, props in elements:
            columns[name], offset = _read_binary_element(data, offset, count, props, endian, path)
    vertex = columns.get("vertex")
    if vertex is None or not all(k in vertex for k in "xyz"):
        raise CamloopError("PLY has no vertex element with x, y, z", file=str(path))
    points = np.stack([vertex[k].astype(np.float64) for k in "xyz"], axis=1)
    colors = normals = faces = None
    for names in (("red", "green", "blue"), ("diffuse_red", "diffuse_green", "diffuse_blue")):
        if all(k in vertex for k in names):
            colors = np.stack([vertex[k] for k in names], axis=1)
            if colors.dtype != np.uint8:  # float colours in [0, 1] (some writers) -> uint8
                scale = 255.0 if np.issubdtype(colors.dtype, np.floating) and colors.max(initial=0) <= 1 else 1.0
                colors = np.clip(np.rint(colors * scale), 0, 255).astype(np.uint8)
            break
    if all(k in vertex for k in ("nx", "ny", "nz")):
        normals = np.stack([vertex[k].astype(np.float64) for k in ("nx", "ny", "nz")], axis=1)
    face = columns.get("face")
    if face is not None:
        key = "vertex_indices" if "vertex_indices" in face else ("vertex_index" if "vertex_index" in face else None)
        if key is None:
            raise CamloopError("PLY face element has no vertex_indices list", file=str(path))
        polys = np.asarray(face[key]).astype(np.int64).reshape(len(face[key]), -1)
        if polys.shape[1] == 3:
            faces = polys
        elif polys.shape[1] == 4:  # split quads along their 0-2 diagonal
            faces = np.concatenate([polys[:, [0, 1, 2]], polys[:, [0, 2, 3]]])
        elif polys.shape[0] == 0:
            faces = np.zeros((0, 3), np.int64)
        else:
            raise CamloopError(f"PLY faces with {polys.shape[1]} vertices are not supported", file=str(path))
    return PlyData(points=points, colors=colors, normals=normals, faces=faces)
