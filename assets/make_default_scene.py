"""Build the default scene: a small textured room with a table and objects at different depths.

Run from anywhere (``python assets/make_default_scene.py [OUT_DIR]``); it writes ``assets/default/``
(or OUT_DIR):

    scene.yaml      camera 640x480 (fx = fy = 525, cx = 319.5, cy = 239.5, the TUM / Kinect
                    values), a 5-keyframe flythrough (60 frames at 30 fps), a light rig
    room.glb        floor (wood planks), ceiling (plaster), four walls (bricks, tiles, a
                    painted mural, wallpaper), inward-facing; 5 m x 4 m x 2.6 m
    table.glb       a wooden table (top + four legs)
    shelf.glb       a bookshelf with 36 books of random sizes (vertex colours)
    crate.glb       a cardboard crate (textured box)
    ball.glb        a UV sphere with a colourful equirectangular texture
    can.glb         a cylinder with a striped label
    torus.glb       a torus with rainbow vertex colours
    vase.glb        a surface of revolution with a wave pattern (the densest mesh)

Everything is procedural (numpy -> PIL, textures baked into the .glb with trimesh
``TextureVisuals``): rich, non-repeating texture everywhere, so SLAM front ends find features and
NeRFs have something to fit. The room is closed (a ceiling too), so every pixel of every frame
sees geometry.

Axes: the scene is built in the project's world frame (+Z up, metres) and each .glb is written
+Y up, as the glTF 2.0 spec requires: geometry is rotated -90 degrees about X before export
(``(x, y, z) -> (x, z, -y)``), and the scene loader's default glTF conversion (+90 degrees about X)
brings it back exactly (both matrices are exact 0/1 permutations). Objects are built around their
own origin (base at z = 0) and placed by ``pose`` in scene.yaml.

Deterministic: fixed seeds, no timestamps; rerunning gives the same bytes (same library versions).
Textures are JPEG inside the .glb (trimesh re-encodes JPEG images at PIL's default quality), which
keeps the folder well under 1 MB.
"""
from __future__ import annotations

import io
import math
import sys
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image

OUT = Path(__file__).resolve().parent / "default"
# -90 degrees about X, exactly: world +Z up -> glTF +Y up.
T_YUP_FROM_ZUP = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])
ROOM = (5.0, 4.0, 2.6)          # x, y, z extent; x in [-2.5, 2.5], y in [-2, 2], z in [0, 2.6]


# ----------------------------------------------------------------------------- textures

def _jpeg(rgb: np.ndarray, quality: int = 92) -> Image.Image:
    """An (H, W, 3) float image in [0, 1] as a PIL JPEG image (trimesh keeps JPEG in the .glb)."""
    data = np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(data, "RGB").save(buf, format="JPEG", quality=quality)
    return Image.open(io.BytesIO(buf.getvalue()))


def _grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Texel coordinates in [0, 1): x (H, W) along the width, y (H, W) along the height."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    return x / w, y / h


def _periodic_noise(rng: np.random.Generator, h: int, w: int, octaves: int = 5, base: int = 2) -> np.ndarray:
    """Tileable fractal noise in [0, 1]: a sum of sinusoids with integer frequencies per octave.

    Integer frequencies make the texture exactly periodic over [0, 1)^2, so REPEAT wrapping shows no
    seams; amplitudes halve per octave (1/f noise).
    """
    x, y = _grid(h, w)
    out = np.zeros((h, w))
    for o in range(octaves):
        f = base * 2**o
        for _ in range(6):
            kx, ky = rng.integers(-f, f + 1, size=2)
            out += 0.5**o * np.sin(2 * np.pi * (kx * x + ky * y) + rng.uniform(0, 2 * np.pi))
    out -= out.min()
    return out / max(out.max(), 1e-12)


def wood_planks(rng: np.random.Generator, size: int = 512, planks: int = 4) -> Image.Image:
    """Floor boards along x, ``planks`` per repeat, each with its own tone, grain and end joint."""
    x, y = _grid(size, size)
    noise = _periodic_noise(rng, size, size, octaves=4, base=3)
    row = np.minimum((y * planks).astype(int), planks - 1)
    tone = rng.uniform(0.75, 1.1, planks)[row]
    joint = rng.uniform(0, 1, planks)[row]
    v = y * planks - row                                             # across the plank, [0, 1)
    grain = 0.5 + 0.5 * np.sin(2 * np.pi * (6 * v + 2.5 * noise + 3 * row))
    base = np.array([0.62, 0.42, 0.24])
    rgb = base * (tone * (0.78 + 0.22 * grain))[..., None]
    rgb *= (0.85 + 0.3 * _periodic_noise(rng, size, size, octaves=6, base=8))[..., None]
    dark = (v < 0.02) | (v > 0.98) | (np.abs(((x - joint) % 1.0) - 0.5) > 0.497)
    rgb[dark] *= 0.35
    return _jpeg(rgb)


def bricks(rng: np.random.Generator, size: int = 512, courses: int = 16, per_course: int = 4) -> Image.Image:
    """Running-bond brick wall, mortar lines, per-brick colour."""
    x, y = _grid(size, size)
    course = np.minimum((y * courses).astype(int), courses - 1)
    shifted = (x * per_course + 0.5 * (course % 2)) % per_course
    brick = course * per_course + shifted.astype(int)
    colours = np.stack([rng.uniform(0.5, 0.75, courses * per_course), rng.uniform(0.2, 0.32, courses * per_course),
                        rng.uniform(0.12, 0.2, courses * per_course)], axis=1)
    rgb = colours[brick] * (0.8 + 0.35 * _periodic_noise(rng, size, size, octaves=6, base=8))[..., None]
    fy, fx = y * courses - course, shifted - np.floor(shifted)
    mortar = (fy < 0.08) | (fx < 0.02)
    rgb[mortar] = np.array([0.72, 0.70, 0.66]) * (0.9 + 0.1 * rng.random((int(mortar.sum()), 1)))
    return _jpeg(rgb)


def tiles(rng: np.random.Generator, size: int = 512, n: int = 8) -> Image.Image:
    """Square ceramic tiles from a palette, grout lines, slight glaze variation."""
    x, y = _grid(size, size)
    i, j = (y * n).astype(int), (x * n).astype(int)
    palette = np.array([[0.92, 0.92, 0.88], [0.2, 0.42, 0.65], [0.25, 0.6, 0.58], [0.85, 0.75, 0.45],
                        [0.93, 0.93, 0.93]])
    tile = rng.integers(0, len(palette), (n, n))
    rgb = palette[tile[i, j]] * (0.92 + 0.1 * _periodic_noise(rng, size, size, octaves=4, base=4))[..., None]
    grout = ((y * n) % 1 < 0.04) | ((x * n) % 1 < 0.04)
    rgb[grout] = (0.45, 0.45, 0.43)
    return _jpeg(rgb)


def mural(rng: np.random.Generator, w: int = 1024, h: int = 640, shapes: int = 90) -> Image.Image:
    """A painted wall (covers one whole wall, not tiled): overlapping discs and rectangles."""
    x, y = _grid(h, w)
    x, y = x * (w / h), y                                            # square units
    rgb = np.empty((h, w, 3))
    rgb[:] = (0.9, 0.88, 0.82)
    for _ in range(shapes):
        colour = rng.uniform(0.05, 0.95, 3)
        cx, cy = rng.uniform(0, w / h), rng.uniform(0, 1)
        if rng.random() < 0.5:
            r = rng.uniform(0.02, 0.12)
            mask = (x - cx) ** 2 + (y - cy) ** 2 < r * r
        else:
            a, b = rng.uniform(0.02, 0.15, 2)
            mask = (np.abs(x - cx) < a) & (np.abs(y - cy) < b)
        rgb[mask] = colour
    rgb *= (0.9 + 0.15 * _periodic_noise(rng, h, w, octaves=6, base=6))[..., None]
    return _jpeg(rgb)


def wallpaper(rng: np.random.Generator, size: int = 512) -> Image.Image:
    """Vertical stripes with a repeating motif (diamonds) and irregular print density."""
    x, y = _grid(size, size)
    stripe = (np.floor(x * 12) % 2)[..., None]
    rgb = np.where(stripe > 0, np.array([0.72, 0.78, 0.62]), np.array([0.62, 0.7, 0.55]))
    rgb = np.broadcast_to(rgb, (size, size, 3)).copy()
    motif = (np.abs((x * 6) % 1 - 0.5) + np.abs((y * 6) % 1 - 0.5)) < 0.18
    rgb[motif] = (0.55, 0.25, 0.3)
    rgb *= (0.8 + 0.3 * _periodic_noise(rng, size, size, octaves=5, base=5))[..., None]
    return _jpeg(rgb)


def plaster(rng: np.random.Generator, size: int = 256) -> Image.Image:
    """Off-white ceiling plaster with soft blotches."""
    n = _periodic_noise(rng, size, size, octaves=6, base=3)
    rgb = np.array([0.86, 0.85, 0.82]) * (0.82 + 0.22 * n)[..., None]
    return _jpeg(rgb)


def cardboard(rng: np.random.Generator, size: int = 256) -> Image.Image:
    """Brown cardboard with a border, tape and 'printed' marks (one face of the crate)."""
    x, y = _grid(size, size)
    rgb = np.array([0.66, 0.5, 0.32]) * (0.85 + 0.2 * _periodic_noise(rng, size, size, octaves=5, base=6))[..., None]
    border = (np.minimum(np.minimum(x, 1 - x), np.minimum(y, 1 - y)) < 0.04)
    rgb[border] *= 0.6
    tape = np.abs(x - 0.5) < 0.07
    rgb[tape] = (0.78, 0.7, 0.5)
    for _ in range(14):                                              # 'text' blocks
        cx, cy, a, b = rng.uniform(0.1, 0.9), rng.uniform(0.15, 0.85), rng.uniform(0.01, 0.08), 0.012
        rgb[(np.abs(x - cx) < a) & (np.abs(y - cy) < b) & ~tape] = (0.12, 0.1, 0.08)
    return _jpeg(rgb)


def globe(rng: np.random.Generator, w: int = 512, h: int = 256) -> Image.Image:
    """Equirectangular map for the ball: latitude bands in random hues with spots."""
    x, y = _grid(h, w)
    band = np.minimum((y * 8).astype(int), 7)
    hues = rng.uniform(0.1, 0.95, (8, 3))
    rgb = hues[band] * (0.75 + 0.3 * _periodic_noise(rng, h, w, octaves=4, base=4))[..., None]
    for _ in range(40):
        cx, cy, r = rng.uniform(0, 1), rng.uniform(0.1, 0.9), rng.uniform(0.01, 0.04)
        dx = np.minimum(np.abs(x - cx), 1 - np.abs(x - cx))                # wraps around the seam
        rgb[(dx * 2) ** 2 + (y - cy) ** 2 < r * r] = rng.uniform(0, 1, 3)
    return _jpeg(rgb)


def label(rng: np.random.Generator, w: int = 512, h: int = 128) -> Image.Image:
    """Can label: coloured stripes and a band of marks."""
    x, y = _grid(h, w)
    rgb = np.where((np.floor(y * 6) % 2)[..., None] > 0, np.array([0.85, 0.15, 0.12]), np.array([0.95, 0.95, 0.9]))
    rgb = np.broadcast_to(rgb, (h, w, 3)).copy()
    marks = (np.abs(y - 0.5) < 0.12) & ((np.floor(x * 40) + np.floor(rng.random((1, w)) * 2)) % 3 == 0)
    rgb[marks] = (0.1, 0.1, 0.3)
    return _jpeg(rgb)


def waves(rng: np.random.Generator, size: int = 256) -> Image.Image:
    """Glazed vase: wavy blue-green bands."""
    x, y = _grid(size, size)
    n = _periodic_noise(rng, size, size, octaves=3, base=2)
    t = 0.5 + 0.5 * np.sin(2 * np.pi * (5 * y + 0.6 * np.sin(2 * np.pi * 3 * x) + 0.8 * n))
    rgb = np.array([0.1, 0.3, 0.55]) * (1 - t)[..., None] + np.array([0.3, 0.75, 0.6]) * t[..., None]
    return _jpeg(rgb)


# ----------------------------------------------------------------------------- geometry

def _material(image: Image.Image, roughness: float = 0.85) -> trimesh.visual.material.PBRMaterial:
    return trimesh.visual.material.PBRMaterial(baseColorTexture=image, metallicFactor=0.0, roughnessFactor=roughness)


def _mesh(vertices, faces, normals, uv=None, image=None, colours=None) -> trimesh.Trimesh:
    """A Trimesh with explicit vertex normals, winding made to agree with them."""
    vertices, faces, normals = (np.asarray(a) for a in (vertices, faces, normals))
    tri = vertices[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", face_n, normals[faces].sum(axis=1)) < 0
    faces = np.where(flip[:, None], faces[:, ::-1], faces)
    if image is not None:
        visual = trimesh.visual.TextureVisuals(uv=uv, material=_material(image))
    elif colours is not None:
        visual = trimesh.visual.ColorVisuals(vertex_colors=colours)
    else:
        visual = None
    return trimesh.Trimesh(vertices=vertices, faces=faces, vertex_normals=normals, visual=visual, process=False)


def quad(origin, edge_u, edge_v, normal, image, repeat_m: float | None = None) -> trimesh.Trimesh:
    """A rectangle ``origin + s edge_u + t edge_v`` (s, t in [0, 1]) facing ``normal``.

    UVs span [0, 1] over the rectangle, or (``repeat_m``) one texture repeat per ``repeat_m`` metres.
    """
    o, eu, ev = (np.asarray(a, dtype=np.float64) for a in (origin, edge_u, edge_v))
    vertices = np.array([o, o + eu, o + eu + ev, o + ev])
    su = np.linalg.norm(eu) / repeat_m if repeat_m else 1.0
    sv = np.linalg.norm(ev) / repeat_m if repeat_m else 1.0
    uv = np.array([[0, 0], [su, 0], [su, sv], [0, sv]], dtype=np.float64)
    normals = np.tile(np.asarray(normal, dtype=np.float64), (4, 1))
    return _mesh(vertices, [[0, 1, 2], [0, 2, 3]], normals, uv=uv, image=image)


def box(extents, center=(0, 0, 0), image=None, colour=None, repeat_m: float | None = None) -> trimesh.Trimesh:
    """An axis-aligned box with 24 vertices (flat faces) and per-face UVs, outward normals."""
    ex, c = np.asarray(extents, dtype=np.float64), np.asarray(center, dtype=np.float64)
    parts = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u_axis, v_axis = [a for a in range(3) if a != axis]
            eu, ev = np.zeros(3), np.zeros(3)
            eu[u_axis], ev[v_axis] = ex[u_axis], ex[v_axis]
            origin = c + n * ex[axis] / 2 - eu / 2 - ev / 2
            parts.append((origin, eu, ev, n))
    vertices, faces, normals, uvs = [], [], [], []
    for k, (o, eu, ev, n) in enumerate(parts):
        vertices += [o, o + eu, o + eu + ev, o + ev]
        normals += [n] * 4
        su = np.linalg.norm(eu) / repeat_m if repeat_m else 1.0
        sv = np.linalg.norm(ev) / repeat_m if repeat_m else 1.0
        uvs += [[0, 0], [su, 0], [su, sv], [0, sv]]
        faces += [[4 * k, 4 * k + 1, 4 * k + 2], [4 * k, 4 * k + 2, 4 * k + 3]]
    colours = None if colour is None else np.tile(np.asarray(colour, dtype=np.uint8), (24, 1))
    return _mesh(np.array(vertices), np.array(faces), np.array(normals), uv=np.array(uvs), image=image,
                 colours=colours)


def merge(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """One mesh from parts that share one texture image (or all have vertex colours): one draw call."""
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    vertices = np.concatenate([m.vertices for m in meshes])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets)])
    normals = np.concatenate([m.vertex_normals for m in meshes])
    if meshes[0].visual.kind == "texture":
        image = meshes[0].visual.material.baseColorTexture
        assert all(m.visual.material.baseColorTexture is image for m in meshes), "parts must share the image"
        return _mesh(vertices, faces, normals, uv=np.concatenate([m.visual.uv for m in meshes]), image=image)
    return _mesh(vertices, faces, normals, colours=np.concatenate([m.visual.vertex_colors for m in meshes]))


def _grid_faces(rows: int, cols: int) -> np.ndarray:
    """Two triangles per cell of a (rows + 1) x (cols + 1) vertex grid, row-major."""
    i, j = np.mgrid[0:rows, 0:cols]
    a = (i * (cols + 1) + j).ravel()
    b, c, d = a + 1, a + cols + 2, a + cols + 1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def surface_of_revolution(radius_of_z, z0: float, z1: float, rows: int, cols: int, image) -> trimesh.Trimesh:
    """Lathe ``r(z)`` about +Z (seam duplicated for UVs); normals from the profile's slope."""
    t = np.linspace(0.0, 1.0, rows + 1)
    z = z0 + (z1 - z0) * t
    r = radius_of_z(z)
    dr = np.gradient(r, z)
    phi = np.linspace(0.0, 2 * np.pi, cols + 1)
    cp, sp = np.cos(phi)[None, :], np.sin(phi)[None, :]
    ones = np.ones((rows + 1, cols + 1))
    vertices = np.stack([r[:, None] * cp, r[:, None] * sp, z[:, None] * ones], -1)
    normals = np.stack([cp * ones, sp * ones, -dr[:, None] * ones], -1)       # (dz x dphi) of the lathe
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    uv = np.stack(np.broadcast_arrays(phi[None, :] / (2 * np.pi), t[:, None]), -1)
    return _mesh(vertices.reshape(-1, 3), _grid_faces(rows, cols), normals.reshape(-1, 3),
                 uv=uv.reshape(-1, 2), image=image)


def uv_sphere(radius: float, rows: int, cols: int, image) -> trimesh.Trimesh:
    """Latitude-longitude sphere centred at the origin, equirectangular UVs."""
    theta = np.linspace(0.0, np.pi, rows + 1)[:, None]             # from +Z down
    phi = np.linspace(0.0, 2 * np.pi, cols + 1)[None, :]
    n = np.stack(np.broadcast_arrays(np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)), -1)
    uv = np.stack(np.broadcast_arrays(phi / (2 * np.pi), 1.0 - theta / np.pi), -1)
    return _mesh((radius * n).reshape(-1, 3), _grid_faces(rows, cols), n.reshape(-1, 3), uv=uv.reshape(-1, 2),
                 image=image)


def cylinder(radius: float, height: float, cols: int, side_image, cap_colour) -> list[trimesh.Trimesh]:
    """Open tube (textured label) plus two flat caps (vertex colour); base at z = 0."""
    side = surface_of_revolution(lambda z: np.full_like(z, radius), 0.0, height, 1, cols, side_image)
    caps = []
    phi = np.linspace(0.0, 2 * np.pi, cols, endpoint=False)
    ring = np.stack([radius * np.cos(phi), radius * np.sin(phi), np.zeros(cols)], 1)
    for z, nz in ((0.0, -1.0), (height, 1.0)):
        vertices = np.vstack([[0.0, 0.0, z], ring + [0.0, 0.0, z]])
        faces = np.stack([np.zeros(cols, int), 1 + np.arange(cols), 1 + (np.arange(cols) + 1) % cols], 1)
        normals = np.tile([0.0, 0.0, nz], (cols + 1, 1))
        caps.append(_mesh(vertices, faces, normals, colours=np.tile(cap_colour, (cols + 1, 1))))
    return [side] + caps


def torus(major: float, minor: float, rows: int, cols: int) -> trimesh.Trimesh:
    """Torus about +Z (centre at the origin) with rainbow vertex colours along the major circle."""
    a = np.linspace(0.0, 2 * np.pi, cols + 1)[None, :]               # around the major circle
    b = np.linspace(0.0, 2 * np.pi, rows + 1)[:, None]               # around the tube
    n = np.stack(np.broadcast_arrays(np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)), -1)
    centre = np.stack(np.broadcast_arrays(major * np.cos(a), major * np.sin(a), 0 * a), -1)
    vertices = centre + minor * n
    hue = np.broadcast_to(a / (2 * np.pi), b.shape[:1] + a.shape[1:])
    rgb = 0.5 + 0.5 * np.cos(2 * np.pi * (hue[..., None] + np.array([0.0, 1 / 3, 2 / 3])))
    colours = np.concatenate([np.round(rgb * 255), np.full(hue.shape + (1,), 255)], -1).astype(np.uint8)
    return _mesh(vertices.reshape(-1, 3), _grid_faces(rows, cols), n.reshape(-1, 3), colours=colours.reshape(-1, 4))


# ----------------------------------------------------------------------------- the scene

def build(rng: np.random.Generator) -> dict[str, list[tuple[str, trimesh.Trimesh]]]:
    """Objects (name -> named parts), each in its own +Z-up frame, in metres."""
    X, Y, H = ROOM[0] / 2, ROOM[1] / 2, ROOM[2]
    room = [
        ("floor", quad((-X, -Y, 0), (2 * X, 0, 0), (0, 2 * Y, 0), (0, 0, 1), wood_planks(rng), repeat_m=1.25)),
        ("ceiling", quad((-X, -Y, H), (2 * X, 0, 0), (0, 2 * Y, 0), (0, 0, -1), plaster(rng), repeat_m=1.0)),
        ("wall_north", quad((-X, Y, 0), (2 * X, 0, 0), (0, 0, H), (0, -1, 0), bricks(rng), repeat_m=1.3)),
        ("wall_south", quad((-X, -Y, 0), (2 * X, 0, 0), (0, 0, H), (0, 1, 0), tiles(rng), repeat_m=1.0)),
        ("wall_east", quad((X, -Y, 0), (0, 2 * Y, 0), (0, 0, H), (-1, 0, 0), mural(rng))),
        ("wall_west", quad((-X, -Y, 0), (0, 2 * Y, 0), (0, 0, H), (1, 0, 0), wallpaper(rng), repeat_m=1.2)),
    ]
    oak = wood_planks(rng, size=256, planks=2)
    table = [box((1.4, 0.8, 0.05), (0, 0, 0.725), image=oak, repeat_m=0.7)]
    for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        table.append(box((0.05, 0.05, 0.7), (sx * 0.62, sy * 0.33, 0.35), image=oak, repeat_m=0.7))
    shelf = [box((0.03, 0.35, 1.8), (-0.6, 0, 0.9), colour=(110, 80, 55, 255)),
             box((0.03, 0.35, 1.8), (0.6, 0, 0.9), colour=(110, 80, 55, 255)),
             box((1.2, 0.02, 1.8), (0, 0.165, 0.9), colour=(90, 65, 45, 255))]
    for level in range(4):
        z = 0.02 + level * 0.45
        shelf.append(box((1.17, 0.33, 0.03), (0, 0, z), colour=(125, 92, 62, 255)))
        x = -0.57
        for _ in range(9):                                           # books of random size and colour
            w, h, d = rng.uniform(0.03, 0.08), rng.uniform(0.2, 0.38), rng.uniform(0.18, 0.28)
            colour = np.append(rng.integers(30, 230, 3), 255)
            shelf.append(box((w, d, h), (x + w / 2, -0.02, z + 0.015 + h / 2), colour=colour))
            x += w + rng.uniform(0.002, 0.03)
    crate_face = cardboard(rng)
    crate = [("crate", box((0.45, 0.45, 0.4), (0, 0, 0.2), image=crate_face))]
    ball = [("ball", uv_sphere(0.16, 48, 96, globe(rng)))]
    side, bottom, top = cylinder(0.06, 0.2, 64, label(rng), (180, 180, 185, 255))
    can = [("label", side), ("caps", merge([bottom, top]))]
    ring = [("torus", torus(0.2, 0.06, 48, 120))]
    vase = [("vase", surface_of_revolution(
        lambda z: 0.08 + 0.06 * np.sin(np.pi * z / 0.45) + 0.025 * np.cos(7 * z / 0.45),
        0.0, 0.45, 120, 96, waves(rng)))]
    return {"room": room, "table": [("table", merge(table))], "shelf": [("shelf", merge(shelf))], "crate": crate,
            "ball": ball, "can": can, "torus": ring, "vase": vase}


def export_glb(parts: list[tuple[str, trimesh.Trimesh]]) -> bytes:
    """A glTF binary of the named parts, converted from +Z up to glTF's +Y up."""
    scene = trimesh.Scene()
    for name, mesh in parts:
        # In place: a copy would copy the PIL images too, and a copied image forgets it was a JPEG.
        mesh.apply_transform(T_YUP_FROM_ZUP)
        scene.add_geometry(mesh, geom_name=name, node_name=name)
    return scene.export(file_type="glb", include_normals=True)


def _quat_z(deg: float) -> str:
    """A rotation about +Z as a YAML [w, x, y, z] list."""
    h = math.radians(deg) / 2
    return f"[{math.cos(h):.9f}, 0, 0, {math.sin(h):.9f}]"


SCENE_YAML = """\
# camloop default scene: a small textured room (written by assets/make_default_scene.py; rerun it
# rather than editing by hand). World +Z up, metres; the .glb files are glTF (+Y up) and the loader
# turns them to +Z up. Poses are T_world_mesh, rotations [w, x, y, z].
description: "Textured room 5 x 4 x 2.6 m: table, bookshelf, crate, ball, can, torus, vase"
meshes:
  - {{path: room.glb, name: room}}
  - {{path: table.glb, name: table, pose: {{translation: [0.3, 0.2, 0.0]}}}}
  - {{path: shelf.glb, name: shelf, pose: {{translation: [-0.9, 1.8, 0.0]}}}}
  - {{path: crate.glb, name: crate, pose: {{translation: [-1.4, -0.9, 0.0], rotation_wxyz: {crate_q}}}}}
  - {{path: ball.glb, name: ball, pose: {{translation: [0.65, 0.35, 0.91]}}}}
  - {{path: can.glb, name: can, pose: {{translation: [0.0, 0.05, 0.75]}}}}
  - {{path: torus.glb, name: torus, pose: {{translation: [1.6, -1.1, 0.06]}}}}
  - {{path: vase.glb, name: vase, scale: 1.2, pose: {{translation: [-0.15, 0.4, 0.75], rotation_wxyz: {vase_q}}}}}
camera: {{width: 640, height: 480, fx: 525.0, fy: 525.0, cx: 319.5, cy: 239.5}}
trajectory:
  type: keyframes
  frames: 60
  fps: 30.0
  path: catmull_rom
  keyframes:
    - {{position: [-1.9, -1.5, 1.5], look_at: [0.3, 0.2, 0.8]}}
    - {{position: [-0.2, -1.6, 1.35], look_at: [0.4, 0.3, 0.8]}}
    - {{position: [1.7, -1.4, 1.45], look_at: [0.0, 0.6, 0.7]}}
    - {{position: [2.0, 0.6, 1.6], look_at: [-0.6, 0.6, 0.8]}}
    - {{position: [0.9, 1.2, 1.7], look_at: [-1.2, -1.0, 0.6]}}
ambient: [0.25, 0.25, 0.25]
background: [0.0, 0.0, 0.0, 1.0]
lights:
  - {{type: directional, name: headlight, frame: camera, direction: [0, 0, 1], intensity: 1.5}}
  - {{type: point, name: ceiling_lamp, position: [0.0, 0.0, 2.4], intensity: 12.0}}
  - {{type: directional, name: window, direction: [-0.5, -0.3, -0.8], intensity: 1.5, color: [1.0, 0.96, 0.9]}}
  - {{type: directional, name: fill, direction: [0.6, 0.4, -0.4], intensity: 0.8, color: [0.9, 0.95, 1.0]}}
"""


def main(out: Path = OUT, verbose: bool = True) -> None:
    """Write the scene into ``out`` (default ``assets/default``)."""
    rng = np.random.default_rng(20250101)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    objects = build(rng)
    total = 0
    for name, parts in objects.items():
        data = export_glb(parts)
        (out / f"{name}.glb").write_bytes(data)
        faces = sum(len(m.faces) for _, m in parts)
        total += faces
        if verbose:
            print(f"{name}.glb: {len(parts)} parts, {faces} triangles, {len(data) / 1024:.0f} KiB")
    (out / "scene.yaml").write_text(SCENE_YAML.format(crate_q=_quat_z(25.0), vase_q=_quat_z(40.0)), encoding="utf-8")
    if verbose:
        print(f"total {total} triangles -> {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT)
