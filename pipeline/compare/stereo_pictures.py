"""The stereo pair in the compare report: one picture per pictured frame and report.md's section.

``stereo_000012.png``: the file's disparity (the KITTI-style ``magma`` colours, black = no surface),
the true ``fx b / z`` of the ray cast the same way, and the excess of their difference over the error
budget (log colour scale, grey = not compared: edge, clipped or no surface).
"""
from __future__ import annotations

import numpy as np

from pipeline.compare.figures import figure_text
from pipeline.compare.pictures import _cmap, _figure, _png_bytes

__all__ = ["stereo_figure", "stereo_picture_name", "stereo_markdown"]


def stereo_picture_name(i: int) -> str:
    return f"stereo_{i:06d}.png"


def stereo_figure(index: int, arrays, figures) -> bytes:
    """PNG bytes of one frame's stereo picture (module docstring)."""
    from matplotlib.colors import LogNorm

    h, w = arrays.file.shape
    fig = _figure(15.0, (15.0 / 3.0) * (h / w) * 1.05 + 0.9)
    axes = fig.subplots(1, 3)
    hi = float(np.percentile(arrays.oracle[arrays.oracle > 0], 99.5)) if (arrays.oracle > 0).any() else 1.0
    panels = ((axes[0], arrays.file, "disparity/ [px]"), (axes[1], arrays.oracle, "fx b / z, ray cast [px]"))
    for ax, d, title in panels:
        im = ax.imshow(np.where(d > 0, d, np.nan), cmap=_cmap("magma").with_extremes(bad=(0, 0, 0)), vmin=0, vmax=hi,
                       interpolation="nearest")
        ax.set_title(title, fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8, pad=0.01)
    lo = 1e-5
    shown = np.where(np.isfinite(arrays.excess_px), np.maximum(arrays.excess_px, lo), np.nan)
    im = axes[2].imshow(shown, cmap=_cmap("magma").with_extremes(bad=(0.93, 0.93, 0.93)), norm=LogNorm(lo, 1.0),
                        interpolation="nearest")
    axes[2].set_title(f"excess over the budget: median {figures.excess_median_px or 0:.1e}, "
                      f"p99 {figures.excess_p99_px or 0:.1e} px", fontsize=9)
    fig.colorbar(im, ax=axes[2], shrink=0.8, pad=0.01).set_label("px, log")
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"frame {index}: disparity against the ray cast", fontsize=12, fontweight="bold")
    return _png_bytes(fig)


def stereo_markdown(results) -> list[str]:
    """report.md's "Stereo pair" section."""
    s = results.summary()
    return ["## Stereo pair", "",
            f"- baseline {s['baseline_m']:g} m; right camera (right/depth/ against its own ray cast): "
            f"{s['right_frames_ok']} / {s['frames']} frames ok",
            f"- disparity (disparity/ against fx b / z of the left ray cast): {s['disparity_frames_ok']} / "
            f"{s['frames']} frames ok, median |dd| {figure_text(s['disparity_median_px'], '.2e', ' px')}, worst p99 "
            f"{figure_text(s['disparity_p99_px_max'], '.2e', ' px')}",
            "", "The disparity's error budget is the PNG rounding (1/512 px) plus two steps of the depth buffer "
            "carried into d (fx b dz / z^2); edge pixels and clipped disparities are left out.", ""]
