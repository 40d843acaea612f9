"""Exercise 3.3 #3: which camera parameters change when an image is resized (or cropped)?

Extrinsics: none. Intrinsics, per axis with s = W' / W: fx' = s fx, fy' = s fy, but
cx' = s (cx + 0.5) - 0.5 (likewise cy'): what scales is the image corner (at -0.5 in camloop's pixel
convention, integers at pixel centres), not the first pixel centre. The book's "fx, fy, cx, cy scale
proportionally" (cx' = s cx) is off by 0.5 (1 - s) px (errata E12, differences.md 4). At a fixed
field of view, f_y = H / (2 tan(fov_y / 2)) is proportional to the image height (the book is right
there). Cropping the window [x0, x0 + w) x [y0, y0 + h) moves the origin: cx' = cx - x0, f unchanged.
Measured here on renders: a 640 x 480 depth render reduced by area averaging of 1/z (exact on planes)
against direct renders with each rule's K', the sub-pixel shift fitted on inverse depth.
camloop: ``camera.Intrinsics.resized``, ``Intrinsics.cropped``, ``compare.metrics.estimate_image_shift``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry.camera import Intrinsics
from pipeline.textbook.common import Echo, Page, SectionResult, default_scene, default_view, new_figure, resize_shifts

SECTION = "3.3.3"
TITLE = "Exercise 3.3 #3: resizing and cropping change the intrinsics"
EQUATIONS = ("3.3",)
FIGURES = ("3_3_3_resize.png",)
SCALES = (0.25, 0.5, 0.75)


def run(out_dir: Path, echo: Echo = print) -> SectionResult:
    from pipeline.render.renderer import Renderer

    page = Page(SECTION, TITLE, EQUATIONS, out_dir, echo)
    scene = default_scene()
    hi = scene.camera
    T = default_view()
    measured = {"book": [], "camloop": []}
    for s in SCALES:
        w, h = round(hi.width * s), round(hi.height * s)
        ours = hi.resized(w, h)
        book = Intrinsics(w, h, s * hi.fx, s * hi.fy, s * hi.cx, s * hi.cy)
        page.check(f"s = {s:g}: resized's cx' == s (cx + 0.5) - 0.5", abs(ours.cx - (s * (hi.cx + 0.5) - 0.5)), 1e-12)
        page.check(
            f"s = {s:g}: the book's rule is off by 0.5 (1 - s) px", abs(abs(book.cx - ours.cx) - 0.5 * (1 - s)), 1e-12
        )
        shifts = resize_shifts(s)
        for name, K in (("book", book), ("camloop", ours)):
            shift = np.array(shifts[name])
            measured[name].append(shift)
            page.say(
                f"s = {s:g}, {name} K' (cx' = {K.cx:g}): rendered image shifted by ({shift[0]:.4f}, {shift[1]:.4f}) px"
            )
        page.check(
            f"s = {s:g}: camloop's K' renders in place (max |shift|, px)", np.abs(measured["camloop"][-1]).max(), 0.02
        )
        page.check(
            f"s = {s:g}: the book's K' is off by ~0.5 (1 - s) (max |shift - 0.5 (1 - s)|, px)",
            np.abs(measured["book"][-1] - 0.5 * (1 - s)).max(),
            0.03,
        )
    fov_y = hi.fov_y_deg
    page.check(
        "fixed field of view: fy / H is the same at every size",
        max(
            abs(hi.resized(round(hi.width * s), round(hi.height * s)).fy / round(hi.height * s) - hi.fy / hi.height)
            for s in SCALES
        ),
        1e-12,
    )
    page.say(
        f"fov_y = {fov_y:.4f} deg: fy = H / (2 tan(fov_y / 2)) = {hi.height / (2 * np.tan(np.radians(fov_y) / 2)):.4f}"
    )

    x0, y0, w, h = 200, 120, 256, 192
    crop = hi.cropped(x0, y0, w, h)
    page.say(f"cropped({x0}, {y0}, {w}, {h}): cx' = {crop.cx} = cx - x0, cy' = {crop.cy}, fx unchanged {crop.fx}")
    with Renderer(scene, hi) as renderer:
        full = renderer.render(T).color
    with Renderer(scene, crop) as renderer:
        window = renderer.render(T).color
    diff = np.abs(window.astype(int) - full[y0 : y0 + h, x0 : x0 + w].astype(int)).max(axis=2)
    page.say(
        f"render with the cropped K vs the crop of the full render: {np.count_nonzero(diff)} of {diff.size} pixels "
        f"differ, by at most {diff.max()} grey levels (texture sampling of a different projection)"
    )
    page.check(
        "render with cropped K == crop of the full render (fraction of pixels that differ)",
        np.count_nonzero(diff) / diff.size,
        0.005,
    )

    fig = new_figure(6.5, 3.8)
    ax = fig.subplots()
    s_line = np.linspace(0.2, 1.0, 50)
    ax.plot(s_line, 0.5 * (1 - s_line), color="0.5", ls="--", label="0.5 (1 - s)")
    for name, marker in (("book", "o"), ("camloop", "s")):
        m = np.array(measured[name])
        ax.plot(SCALES, m[:, 0], marker, label=f"{name} K', u shift")
        ax.plot(SCALES, m[:, 1], marker, mfc="none", label=f"{name} K', v shift")
    ax.set(
        xlabel="scale s = W' / W",
        ylabel="measured image shift (px)",
        title="resized renders: where the book's cx' = s cx puts the image",
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    page.figure(fig, FIGURES[0])
    return page.done()
