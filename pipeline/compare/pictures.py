"""Pictures of a comparison (matplotlib, Agg canvas: no display, no global pyplot state).

Per frame (:func:`frame_figure`), four panels:
    projected points on the rendered colour (coloured by ``|z - z_png|`` in mm, occluded points grey),
    a heat map of ``|dz|`` between the depth PNG and the ray cast (log colour scale, colour bar in mm),
    the silhouette disagreement (only the camera model / only the PNG / centre on an edge),
    the z-buffered splat of the projected points (same colour scale as the depth PNG).
Over the sequence (:func:`sequence_figure`): the per-frame figures with their thresholds.
"""
from __future__ import annotations

import io
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from pipeline.compare.figures import FrameMetrics, ShiftFigures, figure_text

if TYPE_CHECKING:
    from pipeline.compare.frame import FramePicture
    from pipeline.compare.options import Tolerances

__all__ = ["encode_png", "frame_figure", "frame_pixels", "sequence_figure"]

# Silhouette classes -> RGB (colour-blind safe: Okabe-Ito orange / blue / yellow on greys).
_SIL_COLOURS = {
    "neither": (1.0, 1.0, 1.0),
    "both": (0.80, 0.80, 0.80),
    "only_model": (0.90, 0.38, 0.0),      # orange: surface in the model, missing from the PNG
    "only_png": (0.0, 0.45, 0.70),        # blue: surface in the PNG, not in the model
    "edge": (0.94, 0.89, 0.26),           # yellow: centre on an edge (left out of the IoU)
}


def _figure(width_in: float, height_in: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _pixels(fig) -> tuple[np.ndarray, float]:
    """The figure drawn once: (H, W, 4) uint8 RGBA and its dpi (savefig would run the constrained layout
    in a draw of its own first)."""
    fig.canvas.draw()
    return np.array(fig.canvas.buffer_rgba()), float(fig.dpi)


def encode_png(rgba: np.ndarray, dpi: float) -> bytes:
    """PNG bytes of a drawn figure (:func:`frame_pixels`): those ``fig.savefig(buf, format="png")``
    writes, without metadata, so the same figures give the same bytes. zlib releases the GIL: this
    may run on another thread while the next figure is drawn."""
    from matplotlib.image import imsave

    buf = io.BytesIO()
    imsave(buf, rgba, format="png", origin="upper", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def _png_bytes(fig) -> bytes:
    return encode_png(*_pixels(fig))


def _mm(x: float | None) -> str:
    return figure_text(x, ".3f", " mm")


def frame_figure(pic: FramePicture, tolerances: Tolerances) -> bytes:
    """PNG bytes of one frame's four-panel picture (``pic.png`` when it is drawn already).

    Parameters
    ----------
    pic : FramePicture
        The frame's colour, figures and arrays (z_analytic, z_rendered, edge, excluded, points, splat).
    tolerances : Tolerances
        Thresholds drawn on the colour bars.
    """
    if pic.png is not None:
        return pic.png
    return encode_png(*frame_pixels(pic, tolerances))


def frame_pixels(pic: FramePicture, tolerances: Tolerances) -> tuple[np.ndarray, float]:
    """One frame's four-panel picture drawn: (H, W, 4) uint8 RGBA and its dpi (:func:`encode_png`)."""
    h, w = pic.arrays.z_analytic.shape
    m = pic.metrics
    fig = _figure(13.0, 13.0 * (h / w) * 0.98 + 0.9)
    axes = fig.subplots(2, 2)
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    status = "agrees" if m.ok else "DISAGREES"
    fig.suptitle(f"frame {pic.index} (t = {m.timestamp:.3f} s): {status}", fontsize=13,
                 color="black" if m.ok else "#b2182b", fontweight="bold")
    _points_panel(fig, axes[0, 0], pic)
    _dz_panel(fig, axes[0, 1], pic)
    _silhouette_panel(axes[1, 0], pic)
    _splat_panel(fig, axes[1, 1], pic)
    return _pixels(fig)


def _points_panel(fig, ax, pic: FramePicture) -> None:
    """Projected points over the rendered colour, coloured by |z - z_png|; those the PNG hides in magenta."""
    from matplotlib.colors import Normalize

    h, w = pic.arrays.z_analytic.shape
    ax.imshow(pic.rgb, interpolation="nearest")
    p = pic.arrays.points
    seen, vis = p.seen, p.visible
    hidden = seen & ~vis
    ax.scatter(p.uv[hidden, 0], p.uv[hidden, 1], s=3, c="#ff00ff", marker="x", linewidths=0.6,
               label="seen by the model, not by the PNG")
    res_mm = np.abs(p.z[vis] - p.z_sampled[vis]) * 1000.0
    vmax = max(0.25, float(np.percentile(res_mm, 99.5)) if res_mm.size else 0.0)
    sc = ax.scatter(p.uv[vis, 0], p.uv[vis, 1], s=2.5, c=res_mm, cmap="viridis",
                    norm=Normalize(0.0, vmax), linewidths=0)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    r = p.figures.residual
    ax.set_title(f"projected surface points on the rendered colour\n{p.figures.n_visible} visible of "
                 f"{p.figures.seen_count} the model sees; |z - z_png|: median {_mm(r.median_mm)}, "
                 f"p99 {_mm(r.p99_mm)}", fontsize=9.5)
    cb = fig.colorbar(sc, ax=ax, shrink=0.85, pad=0.01)
    cb.set_label("|z projected - z PNG(u, v)|  [mm]")
    if hidden.any():
        ax.legend(loc="lower right", fontsize=7.5, framealpha=0.8, markerscale=3)


def _dz_panel(fig, ax, pic: FramePicture) -> None:
    """|dz| heat map (log colour scale: PNG rounding at 0.1 mm and a bug at 10 cm both readable)."""
    from matplotlib.colors import LogNorm

    arrays = pic.arrays
    za, zr = arrays.z_analytic, arrays.z_rendered
    h, w = za.shape
    both = (za > 0) & (zr > 0)
    dz_mm = np.where(both, np.abs(zr - za) * 1000.0, np.nan)
    inner = dz_mm[both & ~arrays.excluded]
    hi = max(1.0, float(np.percentile(inner, 99.9)) if inner.size else 1.0)
    lo = 0.01
    magma = _cmap("magma")
    cmap = magma.with_extremes(bad=(0.93, 0.93, 0.93), under=magma(0.0), over=magma(1.0))
    shown = np.where(both & arrays.edge, np.nan, np.where(dz_mm > 0, dz_mm, lo * 0.99))
    im = ax.imshow(shown, cmap=cmap, norm=LogNorm(lo, hi), interpolation="antialiased")
    edge_both = both & arrays.edge
    if edge_both.any():
        overlay = np.zeros((h, w, 4))
        overlay[edge_both] = (0.0, 0.85, 0.95, 1.0)
        ax.imshow(overlay, interpolation="nearest")
    d = pic.metrics.figures.depth
    ax.set_title(f"|z PNG - z ray cast| where both see a surface (grey: not both)\nmedian {_mm(d.median_mm)}, "
                 f"p99 {_mm(d.p99_mm)} (budget p99 {_mm(d.budget_p99_mm)}), "
                 f"beyond budget: p99 {_mm(d.excess_p99_mm)}", fontsize=9.5)
    cb = fig.colorbar(im, ax=ax, shrink=0.85, pad=0.01, extend="both")
    cb.set_label("|dz| [mm], log (white: PNG rounding; cyan: edge pixel)")
    cb.ax.axhline(0.5 / pic.depth_scale * 1000.0, color="white", lw=1.5)


def _silhouette_panel(ax, pic: FramePicture) -> None:
    """Where only the camera model, only the PNG sees a surface, and the edge pixels among them."""
    from matplotlib.patches import Patch

    arrays = pic.arrays
    ha, hr = arrays.z_analytic > 0, arrays.z_rendered > 0
    img = np.empty(ha.shape + (3,))
    img[:] = _SIL_COLOURS["neither"]
    img[ha & hr] = _SIL_COLOURS["both"]
    img[ha & ~hr] = _SIL_COLOURS["only_model"]
    img[hr & ~ha] = _SIL_COLOURS["only_png"]
    img[arrays.edge & (ha != hr)] = _SIL_COLOURS["edge"]
    ax.imshow(img, interpolation="nearest")
    s = pic.metrics.figures.silhouette
    ax.set_title(f"silhouettes: IoU {s.iou:.5f} (edges left out), {s.iou_all:.5f} (all pixels)\n"
                 f"only the model sees: {s.only_analytic} px, only the PNG: {s.only_rendered} px, "
                 f"{s.only_one_on_edge} of them on an edge", fontsize=9.5)
    handles = [Patch(color=_SIL_COLOURS[k], label=t) for k, t in (
        ("both", "both see a surface"), ("only_model", "only the camera model"),
        ("only_png", "only the depth PNG"), ("edge", "pixel centre on an edge"))]
    ax.legend(handles=handles, loc="lower right", fontsize=7.5, framealpha=0.85)


def _splat_panel(fig, ax, pic: FramePicture) -> None:
    """The z-buffered splat of the projected points, on the depth PNG's colour scale."""
    zr = pic.arrays.z_rendered
    valid = zr[zr > 0]
    dmin, dmax = (float(valid.min()), float(valid.max())) if valid.size else (0.0, 1.0)
    splat = _fill_holes(pic.arrays.splat)
    im = ax.imshow(np.where(splat > 0, splat, np.nan), cmap=_cmap("turbo").with_extremes(bad="black"),
                   vmin=dmin, vmax=max(dmax, dmin + 1e-6), interpolation="antialiased")
    sh = pic.metrics.figures.shift
    ax.set_title(f"z-buffered splat of {pic.arrays.splat_points} projected points (nearest pixel, 1-px holes "
                 f"filled)\nbest-fit displacement of the PNG: du {figure_text(sh.du_px, '+.3f', ' px')}, "
                 f"dv {figure_text(sh.dv_px, '+.3f', ' px')}", fontsize=9.5)
    cb = fig.colorbar(im, ax=ax, shrink=0.85, pad=0.01)
    cb.set_label("z  [m] (colour scale of the depth PNG)")


def _fill_holes(splat: np.ndarray) -> np.ndarray:
    """Empty pixels (0) of a splat take the nearest z of their 3x3 neighbourhood (display only)."""
    from scipy.ndimage import minimum_filter

    filled = minimum_filter(np.where(splat > 0, splat, np.inf), size=3, mode="nearest")
    out = np.where(splat > 0, splat, filled)
    out[~np.isfinite(out)] = 0.0
    return out


def _cmap(name: str):
    import matplotlib

    return matplotlib.colormaps[name]


# Legends beside the axes, where they never hide a curve.
_LEGEND = {"fontsize": 8, "loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0}


def sequence_figure(frames: Sequence[FrameMetrics], tolerances: Tolerances, pooled: ShiftFigures) -> bytes:
    """PNG bytes of the per-frame figures over the sequence, thresholds drawn in red.

    Panels: median and p99 ``|dz|`` (mm, log), ``1 - IoU`` (log), the best-fit displacement (px),
    and the projected points' p99 residual (mm) with their recall.
    """
    idx = np.array([f.frame for f in frames])
    figs = [f.figures for f in frames]

    def series(get) -> np.ndarray:
        return np.array([np.nan if get(f) is None else get(f) for f in figs], dtype=np.float64)

    fig = _figure(13.0, 10.0)
    axes = fig.subplots(4, 1, sharex=True)
    style = {"marker": "o", "ms": 3 if len(frames) < 100 else 0, "lw": 1.2}
    bad = np.array([not f.ok for f in frames])

    floor_mm = 1e-3
    ax = axes[0]
    med = series(lambda f: f.depth.median_mm)
    p99 = series(lambda f: f.depth.p99_mm)
    exc = series(lambda f: f.depth.excess_p99_mm)
    bud = series(lambda f: f.depth.budget_p99_mm)
    ax.plot(idx, np.maximum(med, floor_mm), label="median |dz|", color="#0072b2", **style)
    ax.plot(idx, np.maximum(p99, floor_mm), label="p99 |dz|", color="#56b4e9", **style)
    ax.plot(idx, bud, label="p99 of the error budget", color="grey", ls=":", lw=1.2)
    ax.plot(idx, np.maximum(exc, floor_mm), label="p99 beyond budget (checked)", color="#e69f00", **style)
    ax.axhline(tolerances.depth_p99_mm, color="red", ls="--", lw=1, label="its threshold")
    ax.set_yscale("log")
    ax.set_ylim(floor_mm / 2, None)
    ax.set_ylabel("|z PNG - z ray cast|\n[mm] (0 drawn at 1e-3)")
    ax.legend(**_LEGEND)

    ax = axes[1]
    one_minus = series(lambda f: 1.0 - f.silhouette.iou)
    one_minus_all = series(lambda f: 1.0 - f.silhouette.iou_all)
    floor = 1e-7
    ax.plot(idx, np.maximum(one_minus, floor), label="1 - IoU (edges left out)", color="#009e73", **style)
    ax.plot(idx, np.maximum(one_minus_all, floor), label="1 - IoU (all pixels)", color="#cc79a7", alpha=0.7,
            **style)
    ax.axhline(1.0 - tolerances.iou_min, color="red", ls="--", lw=1, label="threshold")
    ax.set_yscale("log")
    ax.set_ylim(floor / 2, 1.5)
    ax.set_ylabel("silhouette\n1 - IoU")
    ax.legend(**_LEGEND)

    ax = axes[2]
    du = series(lambda f: f.shift.du_px)
    dv = series(lambda f: f.shift.dv_px)
    ax.plot(idx, du, label="du", color="#d55e00", **style)
    ax.plot(idx, dv, label="dv", color="#56b4e9", **style)
    ax.axhspan(-tolerances.shift_px, tolerances.shift_px, color="green", alpha=0.12, label="tolerance")
    ax.axhline(0, color="grey", lw=0.8)
    lim = max(0.25, float(np.nanmax(np.abs(np.concatenate([du, dv])))) * 1.2 if np.isfinite(du).any()
              or np.isfinite(dv).any() else 0.25)
    ax.set_ylim(-lim, lim)
    pooled_text = ", ".join(f"{name} {x:+.4f}" for name, x in (("du", pooled.du_px), ("dv", pooled.dv_px))
                            if x is not None)
    ax.set_ylabel("best-fit\ndisplacement [px]")
    ax.legend(title=f"pooled: {pooled_text or 'n/a'}", title_fontsize=8, **_LEGEND)

    ax = axes[3]
    pr = series(lambda f: f.points.residual.p99_mm)
    pe = series(lambda f: f.points.residual_excess_p99_mm)
    ax.plot(idx, np.maximum(pr, floor_mm), label="p99 |z projected - z PNG|", color="#56b4e9", **style)
    ax.plot(idx, np.maximum(pe, floor_mm), label="p99 beyond budget (checked)", color="#0072b2", **style)
    ax.axhline(tolerances.points_p99_mm, color="red", ls="--", lw=1, label="its threshold")
    ax.set_yscale("log")
    ax.set_ylim(floor_mm / 2, None)
    ax.set_ylabel("projected points\n[mm]")
    ax2 = ax.twinx()
    rec = series(lambda f: f.points.recall)
    ax2.plot(idx, rec, color="#e69f00", lw=1, label="recall (right axis)")
    ax2.set_ylim(0, 1.05)
    ax2.set_ylabel("recall")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], **{**_LEGEND, "bbox_to_anchor": (1.06, 1.0)})
    ax.set_xlabel("frame")
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    for a in axes:
        a.grid(True, which="major", alpha=0.3)
        if bad.any():
            for i in idx[bad]:
                a.axvspan(i - 0.5, i + 0.5, color="red", alpha=0.08, lw=0)
    n_bad = int(bad.sum())
    fig.suptitle(f"{len(frames)} frames: " + ("all agree" if not n_bad else f"{n_bad} disagree (red bands)"),
                 fontsize=12, fontweight="bold", color="black" if not n_bad else "#b2182b")
    return _png_bytes(fig)
