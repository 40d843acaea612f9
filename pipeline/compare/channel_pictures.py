"""Pictures of the ground-truth channels (matplotlib on an Agg canvas, like :mod:`pipeline.compare.pictures`).

One figure per pictured frame, ``channels_000012.png``, one row per channel:

normals
    the file's normals as RGB (``(n + 1) / 2``: x red, y green, z blue, the OpenCV camera frame),
    the ray cast's the same way, and the angle between them (log colour scale, degrees);
flow
    the file's flow in the Middlebury colour coding (:func:`flow_to_color`: hue = direction,
    saturation = length, one scale per row; unknown black), the end-point error against the ray cast
    (log colour scale, pixels), and the validity mask against ray-cast visibility.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from pipeline.compare.channels import FlowArrays, NormalArrays
from pipeline.compare.pictures import _cmap, _figure, _png_bytes

__all__ = ["flow_to_color", "color_wheel", "channels_figure", "channels_picture_name"]

# Baker et al., "A Database and Evaluation Methodology for Optical Flow" (IJCV 2011), the colour wheel of
# the Middlebury flow code (colorcode.cpp): red-yellow 15, yellow-green 6, green-cyan 4, cyan-blue 11,
# blue-magenta 13, magenta-red 6 hues.
_WHEEL_SEGMENTS = ((15, (255, 0, 0), (255, 255, 0)), (6, (255, 255, 0), (0, 255, 0)), (4, (0, 255, 0), (0, 255, 255)),
                   (11, (0, 255, 255), (0, 0, 255)), (13, (0, 0, 255), (255, 0, 255)), (6, (255, 0, 255), (255, 0, 0)))
_MASK_COLOURS = {0: (1.0, 1.0, 1.0), 1: (0.80, 0.80, 0.80), 2: (0.35, 0.35, 0.35), 3: (0.90, 0.38, 0.0),
                 4: (0.0, 0.45, 0.70), 5: (0.94, 0.89, 0.26)}
_MASK_LABELS = {1: "both valid", 2: "both occluded / outside", 3: "only the file valid", 4: "only the ray cast valid",
                5: "left out (edge, boundary band)"}


def color_wheel() -> np.ndarray:
    """(55, 3) float64 RGB in [0, 1]: the Middlebury colour wheel (``makecolorwheel`` of colorcode.cpp:
    each segment ramps one channel by ``floor(255 i / n)``), hue 0 red."""
    rows = []
    for n, start, end in _WHEEL_SEGMENTS:
        ramp = np.floor(255.0 * np.arange(n) / n)[:, None]
        s, e = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
        rows.append(s + np.sign(e - s) * ramp)
    return np.concatenate(rows) / 255.0


def flow_to_color(flow: np.ndarray, max_flow: float | None = None) -> np.ndarray:
    """(H, W, 2) flow -> (H, W, 3) float RGB by the Middlebury colour coding; unknown (> 1e9, NaN) black.

    Direction is the hue (``atan2(-v, -u)`` on the wheel, as the Middlebury code), length the
    saturation, ``max_flow`` (default: the largest known length) full saturation; longer vectors
    are darkened.
    """
    f = np.asarray(flow, dtype=np.float64)
    u, v = f[..., 0], f[..., 1]
    known = np.isfinite(u) & np.isfinite(v) & (np.abs(u) < 1e9) & (np.abs(v) < 1e9)
    u, v = np.where(known, u, 0.0), np.where(known, v, 0.0)
    radius = np.hypot(u, v)
    scale = max_flow if max_flow is not None else (float(radius[known].max()) if known.any() else 1.0)
    scale = max(scale, 1e-12)
    r = radius / scale
    wheel = color_wheel()
    n = len(wheel)
    angle = np.arctan2(-v, -u) / np.pi                          # in [-1, 1]
    fk = (angle + 1.0) / 2.0 * (n - 1)
    k0 = np.floor(fk).astype(int) % n
    k1 = (k0 + 1) % n
    w = (fk - np.floor(fk))[..., None]
    col = (1 - w) * wheel[k0] + w * wheel[k1]
    rr = r[..., None]
    col = np.where(rr <= 1, 1 - rr * (1 - col), col * 0.75)
    col[~known] = 0.0
    return np.clip(col, 0.0, 1.0)


def channels_picture_name(i: int) -> str:
    return f"channels_{i:06d}.png"


def _off(ax) -> None:
    ax.set_xticks([])
    ax.set_yticks([])


def _log_panel(fig, ax, values: np.ndarray, lo: float, label: str, title: str) -> None:
    from matplotlib.colors import LogNorm

    shown = np.where(np.isfinite(values), np.maximum(values, lo), np.nan)
    finite = shown[np.isfinite(shown)]
    hi = max(lo * 100, float(np.percentile(finite, 99.9)) if finite.size else lo * 100)
    im = ax.imshow(shown, cmap=_cmap("magma").with_extremes(bad=(0.93, 0.93, 0.93)), norm=LogNorm(lo, hi),
                   interpolation="nearest")
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, shrink=0.8, pad=0.01).set_label(label)


def _normal_row(fig, axes, channel: str, arrays: NormalArrays, figures) -> None:
    for ax, n, title in ((axes[0], arrays.file, f"{channel}/ (x red, y green, z blue)"),
                         (axes[1], arrays.oracle, "ray cast")):
        ax.imshow(np.clip((n + 1.0) / 2.0, 0, 1) * (np.abs(n).sum(axis=2, keepdims=True) > 0),
                  interpolation="nearest")
        ax.set_title(title, fontsize=9)
    _log_panel(fig, axes[2], arrays.angle_deg, 1e-4, "angle [deg], log",
               f"angle to the ray cast: median {figures.median_deg or 0:.2e}, p99 {figures.p99_deg or 0:.2e} deg")


def _flow_row(fig, axes, channel: str, arrays: FlowArrays, figures) -> None:
    from matplotlib.patches import Patch

    known = np.abs(arrays.oracle[..., 0]) < 1e9
    scale = float(np.hypot(*arrays.oracle[known].T).max()) if known.any() else 1.0
    axes[0].imshow(flow_to_color(arrays.file, scale), interpolation="nearest")
    axes[0].set_title(f"{channel}/ (Middlebury colours, full saturation at {scale:.1f} px)", fontsize=9)
    _log_panel(fig, axes[1], arrays.epe_px, 1e-7, "end-point error [px], log",
               f"EPE: median {figures.epe_median_px or 0:.2e}, p99 {figures.epe_p99_px or 0:.2e} px")
    img = np.zeros(arrays.mask_classes.shape + (3,))
    for k, colour in _MASK_COLOURS.items():
        img[arrays.mask_classes == k] = colour
    axes[2].imshow(img, interpolation="nearest")
    agreement = "n/a" if figures.mask_agreement is None else f"{figures.mask_agreement:.5f}"
    axes[2].set_title(f"{channel}_valid/ vs ray-cast visibility: agreement {agreement}", fontsize=9)
    axes[2].legend(handles=[Patch(color=_MASK_COLOURS[k], label=t) for k, t in _MASK_LABELS.items()],
                   loc="lower right", fontsize=6.5, framealpha=0.85)


def channels_figure(index: int, arrays: Mapping[str, NormalArrays | FlowArrays], figures: Mapping) -> bytes:
    """PNG bytes of one frame's channel picture (module docstring); ``figures`` by channel."""
    names = list(arrays)
    h, w = next(iter(arrays.values())).mask_classes.shape if isinstance(next(iter(arrays.values())), FlowArrays) \
        else next(iter(arrays.values())).edge.shape
    fig = _figure(15.0, len(names) * (15.0 / 3.0) * (h / w) * 1.05 + 0.8)
    axes = np.asarray(fig.subplots(len(names), 3)).reshape(len(names), 3)
    for row, channel in zip(axes, names):
        for ax in row:
            _off(ax)
        if isinstance(arrays[channel], FlowArrays):
            _flow_row(fig, row, channel, arrays[channel], figures[channel])
        else:
            _normal_row(fig, row, channel, arrays[channel], figures[channel])
    fig.suptitle(f"frame {index}: ground-truth channels against the ray cast", fontsize=12, fontweight="bold")
    return _png_bytes(fig)
