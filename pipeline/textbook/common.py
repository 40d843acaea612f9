"""What every section of the textbook companion shares.

A section module (``ch2_interpolation.py`` for the book's 2.2.4.1, ...) is one function
``run(out_dir, echo) -> SectionResult``: it prints the book's formulas with numbers computed by
camloop, checks each against an independent computation (scipy, OpenCV, or the formula evaluated by
hand) and draws its figures into ``out_dir``. This module holds the pieces they share:

- :class:`Check` and :class:`SectionResult`, what a section returns;
- :class:`Page`, which records one section's printed lines, checks and figures as it goes;
- :func:`new_figure` and :func:`show_images`, matplotlib figures drawn the same way everywhere
  (no pyplot: no global state, nothing opens a window);
- render helpers: :func:`small_camera`, :func:`toy_mesh` (an object whose orientation is easy to
  read), :func:`floor_mesh`, :func:`render_colors` (one renderer, many poses) and
  :func:`default_scene` (the room camloop ships).

Frames and pixels follow docs/CONVENTIONS.md.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib.resources import as_file, files
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from pipeline.geometry.camera import Intrinsics, look_at

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from pipeline.scene import Scene

__all__ = [
    "Check",
    "Echo",
    "SectionResult",
    "Page",
    "new_figure",
    "show_images",
    "small_camera",
    "toy_mesh",
    "floor_mesh",
    "posed",
    "render_colors",
    "render_depths",
    "default_scene",
    "default_view",
    "arrow3d",
    "equation_labels",
    "TOY_VIEW",
    "BACKGROUND",
    "fmt",
    "TABLE_BOX",
    "table_views",
    "render_frames",
    "in_box",
    "area_resize_depth",
    "resize_shifts",
    "mosaic",
]

Echo = Callable[[str], None]

DPI = 100
MAX_FIGURE_INCHES = (9.0, 6.0)  # figures stay within 900 x 600 px

BACKGROUND = (0.92, 0.93, 0.95, 1.0)  # light grey behind the companion's renders (RGBA)

# A camera that sees the toy (about 1 m across) whole from above-front-right, world +Z up.
TOY_VIEW = look_at([2.4, -1.8, 1.5], [0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Check:
    """One comparison of a camloop result with an independent computation.

    ``value`` is what was measured (usually ``max |camloop - reference|``); ``passed`` is
    ``value <= tolerance``, or ``value >= tolerance`` when ``relation`` is ``">="`` (used where the
    point is that something is *off*, e.g. a misprinted formula).
    """

    name: str
    value: float
    tolerance: float
    passed: bool
    relation: str = "<="

    def line(self) -> str:
        """``check  eq. 2.6 vs scipy Slerp: 2.2e-16 <= 1e-12  ok``."""
        verdict = "ok" if self.passed else "FAIL"
        return f"check  {self.name}: {fmt(self.value)} {self.relation} {fmt(self.tolerance)}  {verdict}"


@dataclass(frozen=True)
class SectionResult:
    """What one section printed, checked and drew."""

    section: str  # "2.2.4.1"
    title: str  # "Interpolation"
    equations: tuple[str, ...]  # the book's numbers covered: ("2.3", "2.4", "2.5", "2.6")
    lines: tuple[str, ...]  # everything printed, in order
    checks: tuple[Check, ...]
    figures: tuple[Path, ...]  # PNGs written under out_dir
    seconds: float

    @property
    def failed(self) -> tuple[Check, ...]:
        return tuple(c for c in self.checks if not c.passed)


def equation_labels(equations: Sequence[str]) -> str:
    """``("2.3", "2.4", "Theorem 2.3")`` -> ``"eq. 2.3, eq. 2.4, Theorem 2.3"``."""
    return ", ".join(f"eq. {e}" if e[:1].isdigit() or e[:2] in ("A.", "B.") else e for e in equations)


def fmt(x: float) -> str:
    """A number as the companion prints it: 4 significant digits, scientific below 1e-3."""
    x = float(x)
    if x == 0.0 or not np.isfinite(x):
        return f"{x:g}"
    if abs(x) < 1e-3 or abs(x) >= 1e6:
        return f"{x:.2g}" if abs(x) < 1e-3 else f"{x:.4g}"
    return f"{x:.4g}"


class Page:
    """The notebook page of one section: what it prints, checks and draws, timed.

    Parameters
    ----------
    section, title, equations : the book's number, the section title and the equation numbers
        the section covers (printed in its header).
    out_dir : folder the figures go to (created).
    echo : called with each printed line (``print`` on the command line, ``list.append`` in tests).
    """

    def __init__(
        self, section: str, title: str, equations: Sequence[str], out_dir: str | Path, echo: Echo = print
    ) -> None:
        self.section, self.title, self.equations = section, title, tuple(equations)
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._echo = echo
        self._lines: list[str] = []
        self._checks: list[Check] = []
        self._figures: list[Path] = []
        self._start = time.perf_counter()
        eqs = f"  ({equation_labels(self.equations)})" if self.equations else ""
        self.say(f"== {section} {title}{eqs}")

    def say(self, text: str = "") -> None:
        """Print one line (or several, split at newlines)."""
        for line in str(text).split("\n"):
            self._lines.append(line)
            self._echo(line)

    def matrix(self, name: str, M: ArrayLike, digits: int = 4) -> None:
        """Print ``name = [[...], ...]`` with ``digits`` decimals (one row per line for 2D)."""
        A = np.asarray(M, dtype=np.float64)
        A = np.where(np.abs(A) < 0.5 * 10.0**-digits, 0.0, A)  # no "-0.0000"
        text = np.array2string(A, precision=digits, suppress_small=True, separator=", ", floatmode="maxprec")
        pad = " " * (len(name) + 3)
        self.say(f"{name} = " + text.replace("\n", "\n" + pad))

    def check(self, name: str, value: float, tolerance: float, *, at_least: bool = False) -> Check:
        """Record and print one check: ``value <= tolerance`` (``>=`` with ``at_least``)."""
        value = float(value)
        passed = bool(value >= tolerance) if at_least else bool(value <= tolerance)
        c = Check(name, value, float(tolerance), passed, ">=" if at_least else "<=")
        self._checks.append(c)
        self.say("  " + c.line())
        return c

    def figure(self, fig: Figure, filename: str) -> Path:
        """Save a matplotlib figure as ``out_dir/filename`` (PNG, 100 dpi) and record it."""
        path = self.out_dir / filename
        fig.savefig(path, dpi=DPI)
        self._figures.append(path)
        self.say(f"  figure {path.name}")
        return path

    def done(self) -> SectionResult:
        """The section's result (call once, at the end of ``run``)."""
        return SectionResult(
            self.section,
            self.title,
            self.equations,
            tuple(self._lines),
            tuple(self._checks),
            tuple(self._figures),
            time.perf_counter() - self._start,
        )


# ----------------------------------------------------------------------------- figures


def new_figure(width_in: float = 8.0, height_in: float = 4.0) -> Figure:
    """A matplotlib figure (Agg, no pyplot) of at most 9 x 6 inches (900 x 600 px)."""
    from matplotlib.figure import Figure

    w, h = min(width_in, MAX_FIGURE_INCHES[0]), min(height_in, MAX_FIGURE_INCHES[1])
    return Figure(figsize=(w, h), dpi=DPI, layout="constrained")


def show_images(
    fig: Figure, images: Sequence[NDArray[Any]], titles: Sequence[str], cols: int, fontsize: float = 9
) -> list[Any]:
    """Images in a grid of ``cols`` columns on ``fig``, one title each; returns the axes."""
    rows = -(-len(images) // cols)
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax in axes:
        ax.set_axis_off()
    for ax, image, title in zip(axes, images, titles):
        ax.imshow(image, interpolation="nearest")
        ax.set_title(title, fontsize=fontsize)
    return list(axes)


def mosaic(images: Sequence[NDArray[Any]], cols: int, pad: int = 2, fill: int = 255) -> NDArray[np.uint8]:
    """One (H', W', 3) uint8 image of equal-sized (H, W, 3) images in rows of ``cols``, ``pad`` px apart.

    Many small images drawn as one picture (one matplotlib axis instead of one per image: much faster).
    """
    h, w = images[0].shape[:2]
    rows = -(-len(images) // cols)
    out = np.full((rows * (h + pad) - pad, cols * (w + pad) - pad, 3), fill, np.uint8)
    for k, image in enumerate(images):
        r, c = divmod(k, cols)
        out[r * (h + pad) : r * (h + pad) + h, c * (w + pad) : c * (w + pad) + w] = image
    return out


def arrow3d(
    ax: Any, origin: ArrayLike, vector: ArrayLike, color: str, label: str | None = None, lw: float = 2.0
) -> None:
    """One arrow on a 3D matplotlib axis (``quiver`` with a visible head)."""
    o, v = np.asarray(origin, float), np.asarray(vector, float)
    ax.quiver(*o, *v, color=color, lw=lw, arrow_length_ratio=0.12)
    if label:
        ax.text(*(o + 1.08 * v), label, color=color, fontsize=10)


# ----------------------------------------------------------------------------- rendering


def small_camera(width: int = 320, height: int = 240, fov_x_deg: float = 34.0) -> Intrinsics:
    """A centred pinhole camera for the companion's renders (square pixels)."""
    return Intrinsics.from_fov(width, height, fov_x_deg)


def _coloured_box(extents: Sequence[float], centre: Sequence[float], rgb: Sequence[int]) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(centre)
    box.visual.face_colors = [*rgb, 255]
    return box


@functools.cache
def _toy_parts() -> tuple[trimesh.Trimesh, ...]:
    body = _coloured_box((0.9, 0.16, 0.16), (0.0, 0.0, 0.0), (200, 200, 200))
    nose = trimesh.creation.cone(radius=0.09, height=0.25, sections=24)
    nose.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    nose.apply_translation([0.45, 0.0, 0.0])
    nose.visual.face_colors = [220, 40, 30, 255]
    wing = _coloured_box((0.22, 0.95, 0.04), (0.05, 0.0, 0.0), (40, 170, 60))
    fin = _coloured_box((0.16, 0.04, 0.3), (-0.36, 0.0, 0.17), (40, 80, 220))
    return body, nose, wing, fin


def toy_mesh() -> trimesh.Trimesh:
    """A toy aeroplane about 1 m long centred at the origin: its axes are easy to read in a render.

    Grey body along +x with a red nose at +x, green wings along y, a blue fin up +z (the colours of
    the x, y, z axes). Face colours, so each part renders flat in its colour. A fresh copy each call.
    """
    return trimesh.util.concatenate([p.copy() for p in _toy_parts()])


def posed(mesh: trimesh.Trimesh, T: ArrayLike) -> trimesh.Trimesh:
    """A copy of ``mesh`` moved by the 4x4 ``T`` (rigid, similarity or any affine map)."""
    out = mesh.copy()
    out.apply_transform(np.asarray(T, dtype=np.float64))
    return out


def floor_mesh(size: float = 3.0, squares: int = 6, z: float = -0.6) -> trimesh.Trimesh:
    """A square chequered floor at height ``z`` (a reference that shows motion and scale)."""
    step = size / squares
    tiles = []
    for i in range(squares):
        for j in range(squares):
            shade = 150 if (i + j) % 2 else 95
            centre = (-size / 2 + (i + 0.5) * step, -size / 2 + (j + 0.5) * step, z - 0.005)
            tiles.append(_coloured_box((step, step, 0.01), centre, (shade, shade, shade)))
    return trimesh.util.concatenate(tiles)


def render_colors(
    meshes: Sequence[trimesh.Trimesh],
    intrinsics: Intrinsics,
    poses: Sequence[NDArray[np.float64]] | NDArray[np.float64],
) -> list[NDArray[np.uint8]]:
    """(H, W, 3) uint8 colour images of world-frame ``meshes`` seen from each ``T_world_cam``."""
    from pipeline.render.renderer import Renderer
    from pipeline.scene import Scene

    scene = Scene.from_meshes(list(meshes), intrinsics, background=BACKGROUND)
    with Renderer(scene, intrinsics) as renderer:
        return [renderer.render(T).color for T in poses]


def render_depths(
    scene: Scene, intrinsics: Intrinsics, poses: Sequence[NDArray[np.float64]] | NDArray[np.float64]
) -> list[NDArray[np.float32]]:
    """(H, W) float32 depth (z, metres, 0 = nothing) of ``scene`` from each ``T_world_cam``."""
    from pipeline.render.renderer import Renderer

    with Renderer(scene, intrinsics) as renderer:
        return [renderer.render_depth(T) for T in poses]


@functools.cache
def default_scene() -> Scene:
    """camloop's default room (package data ``pipeline/assets/default``), loaded once."""
    from pipeline.scene.loader import load_scene

    with as_file(files("pipeline.assets").joinpath("default")) as folder:
        return load_scene(Path(folder) / "scene.yaml")


def default_view() -> NDArray[np.float64]:
    """The default scene's first keyframe pose ``T_world_cam`` (the table, the ball, the vase)."""
    return look_at([-1.9, -1.5, 1.5], [0.3, 0.2, 0.8])


# The table of the default room and what stands on it (world metres): chapter 4's region of interest.
TABLE_BOX = (np.array([-0.6, -0.45, 0.03]), np.array([1.2, 0.95, 1.3]))


def table_views(n: int = 4) -> NDArray[np.float64]:
    """(n, 4, 4) poses ``T_world_cam`` on an arc in front of the default room's table, looking at it."""
    target = np.array([0.3, 0.25, 0.75])
    phis = np.radians(np.linspace(215.0, 325.0, n))
    eyes = target + np.stack([2.0 * np.cos(phis), 2.0 * np.sin(phis), np.full(n, 0.8)], axis=1)
    return np.stack([look_at(eye, target) for eye in eyes])


def render_frames(
    scene: Scene, intrinsics: Intrinsics, poses: NDArray[np.float64]
) -> tuple[NDArray[np.float32], NDArray[np.uint8]]:
    """((F, H, W) float32 depth, (F, H, W, 3) uint8 colour) of ``scene`` from each pose, one renderer."""
    from pipeline.render.renderer import Renderer

    with Renderer(scene, intrinsics) as renderer:
        frames = [renderer.render(T) for T in poses]
    return np.stack([f.depth for f in frames]), np.stack([f.color for f in frames])


def in_box(points: NDArray[np.float64], box: tuple[NDArray[np.float64], NDArray[np.float64]]) -> NDArray[np.bool_]:
    """(N,) bool: the points (N, 3) inside the axis-aligned ``box`` (lo, hi)."""
    return np.all((points >= box[0]) & (points <= box[1]), axis=1)


def area_resize_depth(depth: NDArray[Any], width: int, height: int) -> NDArray[np.float64]:
    """Depth reduced by area averaging of 1/z (exact on planes: 1/z is affine in the pixels there);
    0 where any source pixel under an output pixel is empty."""
    import cv2

    inv = np.where(depth > 0, 1.0 / np.where(depth > 0, depth, 1.0), 0.0)
    inv_small = cv2.resize(inv, (width, height), interpolation=cv2.INTER_AREA)
    cover = cv2.resize((depth > 0).astype(np.float64), (width, height), interpolation=cv2.INTER_AREA)
    ok = cover > 1 - 1e-9
    return np.where(ok, 1.0 / np.where(ok, inv_small, 1.0), 0.0)


@functools.cache
def resize_shifts(scale: float) -> dict[str, tuple[float, float]]:
    """Measured image shift (du, dv) in px of renders with the book's and camloop's resized K'.

    The default room from :func:`default_view` at 640 x 480, reduced by ``scale`` with
    :func:`area_resize_depth`, against direct renders at the small size with each K'
    (``"book"``: every parameter times s; ``"camloop"``: ``Intrinsics.resized``), fitted by
    ``compare.metrics.estimate_image_shift``. Cached: exercise 3.3 #3, the errata and the
    differences page share one measurement per scale.
    """
    from pipeline.compare.metrics import estimate_image_shift
    from pipeline.render.renderer import Renderer

    scene = default_scene()
    hi, T = scene.camera, default_view()
    w, h = round(hi.width * scale), round(hi.height * scale)
    cameras = {
        "book": Intrinsics(w, h, scale * hi.fx, scale * hi.fy, scale * hi.cx, scale * hi.cy),
        "camloop": hi.resized(w, h),
    }
    with Renderer(scene, hi) as renderer:
        reduced = area_resize_depth(renderer.render_depth(T).astype(np.float64), w, h)
    out = {}
    for name, K in cameras.items():
        with Renderer(scene, K) as renderer:
            shift = estimate_image_shift(reduced, renderer.render_depth(T).astype(np.float64)).displacement
        out[name] = (float(shift[0]), float(shift[1]))
    return out
