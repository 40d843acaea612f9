"""The comparison's report: :class:`CompareReport`, its one serialiser :func:`to_json`, and the files.

Files (all atomic writes)::

    compare/report.json        report_json(report): verdict, checks, causes, summary, options, per-frame figures
    compare/report.md          the verdict, the checks table, the named causes, the pictures
    compare/sequence.png       per-frame figures over the sequence
    compare/frame_000012.png   one per pictured frame

The folder is camloop's (:mod:`pipeline.jobs.ownership`, kind ``compare``): its record lists the files
of the last run, and only those are ever replaced or removed -- the pictures of an earlier run that were
not written this time go, so the folder always describes one run; a file camloop did not write is never
touched, and a folder that is not empty and not a compare report is refused.
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.compare.figures import Cause, FrameMetrics, SequenceCheck, Settings, Summary, figure_text
from pipeline.compare.frame import FramePicture
from pipeline.compare.options import CompareOptions, Tolerances
from pipeline.formats.io import atomic_write_bytes, atomic_write_text
from pipeline.jobs import ownership
from pipeline.jobs.lock import check_unlocked

__all__ = ["CompareReport", "to_json", "report_json", "write_report", "check_report_folder", "markdown"]

NOTES = {"back_faces_culled": "rendered with faces culled (manifest.json renderer.culled_faces): pixels whose "
                              "analytic hit is a culled side may legitimately show another surface or none; "
                              "they are left out (back_face_pixels)"}
"""report.md's sentence for each token of ``Settings.notes``."""


@dataclass
class CompareReport:
    """Everything ``camloop compare`` found; :func:`report_json` is report.json.

    ``tolerances`` are the resolved ones the checks used; ``options`` the options as given.
    ``timings_s`` (seconds) and ``picture_files`` are completed when the report is written.
    """

    sequence: str
    scene: str
    agrees: bool
    checks: list[SequenceCheck]
    causes: list[Cause]
    frames: list[FrameMetrics]
    summary: Summary
    tolerances: Tolerances
    options: CompareOptions
    settings: Settings
    timings_s: dict[str, float]
    out_dir: Path | None = None
    pictures: list[FramePicture] = field(default_factory=list, repr=False)
    picture_files: dict[str, Any] = field(default_factory=dict)
    channel_pictures: dict[int, tuple[dict, dict]] = field(default_factory=dict, repr=False)
    stereo: Any = field(default=None, repr=False)     # pipeline.compare.stereo_check.StereoResults
    exposure: Any = field(default=None, repr=False)   # pipeline.compare.exposure_check.ExposureResults
    rolling: Any = field(default=None, repr=False)    # pipeline.compare.rolling_check.RollingResults

    @property
    def verdict(self) -> str:
        return "agrees" if self.agrees else "disagrees"

    @property
    def reasons(self) -> list[str]:
        """One line per failed check, then one per named cause."""
        return [c.message for c in self.checks if not c.ok] + [c.message for c in self.causes]


def to_json(value: Any) -> Any:
    """JSON-safe copy of a result: dataclasses to objects (honouring the field metadata ``flatten``,
    ``omit_none`` and ``key`` of :mod:`pipeline.compare.figures`), numpy scalars to Python, NaN/inf to
    None, paths to strings, tuples to lists."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out: dict[str, Any] = {}
        for f in dataclasses.fields(value):
            item = getattr(value, f.name)
            if item is None and f.metadata.get("omit_none"):
                continue
            if f.metadata.get("flatten"):
                out.update(to_json(item))
            else:
                out[f.metadata.get("key", f.name)] = to_json(item)
        return out
    if isinstance(value, Mapping):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_json(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, Path):
        return str(value)
    return value


def report_json(report: CompareReport) -> dict[str, Any]:
    """The content of report.json."""
    return to_json({
        "sequence": report.sequence, "scene": report.scene, "agrees": report.agrees, "verdict": report.verdict,
        "checks": report.checks, "causes": report.causes, "summary": report.summary,
        "tolerances": report.tolerances, "options": report.options, "settings": report.settings,
        "timings_s": report.timings_s, "pictures": report.picture_files, "frames": report.frames,
        **({"stereo": report.stereo.summary()} if report.stereo is not None else {}),
        **({"exposure": report.exposure.summary()} if report.exposure is not None else {}),
        **({"rolling_shutter": report.rolling.summary()} if report.rolling is not None else {}),
    })


def frame_picture_name(i: int) -> str:
    return f"frame_{i:06d}.png"


def check_report_folder(out_dir: str | Path, inputs: Iterable[Path] = ()) -> ownership.Record | None:
    """The record of the report folder (None: missing or empty); CamloopError (one line) when a report
    may not be written there: another process writes it, or it is not empty and not a compare report
    (or it is an input of the comparison, or a symlink)."""
    out = ownership.output_folder(out_dir)
    check_unlocked(out)
    return _report_record(out, inputs)


def _report_record(out: Path, inputs: Iterable[Path] = (), writes: Iterable[str] = ()) -> ownership.Record | None:
    if ownership.is_vacant(out):
        return None
    return ownership.check_replaceable(out, "compare", inputs, writes)


def write_report(report: CompareReport, out_dir: str | Path) -> Path:
    """Write report.json, report.md, sequence.png and the frame pictures into ``out_dir``.

    Parameters
    ----------
    report : CompareReport
    out_dir : str or Path
        Created if missing; refused (CamloopError, nothing written) when it is not empty and not a
        compare report, or holds a file of the same name camloop did not write.

    Returns
    -------
    Path
        report.md.
    """
    from pipeline.compare.channel_pictures import channels_figure, channels_picture_name
    from pipeline.compare.pictures import frame_figure, sequence_figure

    t0 = time.perf_counter()
    out = Path(out_dir)
    tol = report.tolerances
    names = {pic.index: frame_picture_name(pic.index) for pic in report.pictures}
    channel_names = {i: channels_picture_name(i) for i in sorted(report.channel_pictures)}
    stereo_names = _stereo_picture_names(report)
    files = {"sequence.png", "report.json", "report.md", *names.values(), *channel_names.values(),
             *stereo_names.values()}
    with ownership.locked_output(out):
        record = _report_record(out, writes=files)   # again under the lock: the folder may have changed
        earlier = record.files if record is not None else frozenset()
        ownership.write_record(out, "compare", files | earlier)   # covers both runs until the old files go
        atomic_write_bytes(out / "sequence.png", sequence_figure(report.frames, tol, report.summary.displacement_px))
        for pic in report.pictures:
            atomic_write_bytes(out / names[pic.index], frame_figure(pic, tol))
        for i, (arrays, figures) in sorted(report.channel_pictures.items()):
            atomic_write_bytes(out / channel_names[i], channels_figure(i, arrays, figures))
        _write_stereo_pictures(report, out, stereo_names)
        report.picture_files = {"sequence": "sequence.png", "frames": {str(i): n for i, n in names.items()}}
        if channel_names:
            report.picture_files["channels"] = {str(i): n for i, n in channel_names.items()}
        if stereo_names:
            report.picture_files["stereo"] = {str(i): n for i, n in stereo_names.items()}
        report.timings_s["pictures"] = time.perf_counter() - t0
        atomic_write_text(out / "report.json", json.dumps(report_json(report), indent=2, sort_keys=True,
                                                          allow_nan=False) + "\n")
        written = atomic_write_text(out / "report.md", markdown(report))
        if earlier - files:
            ownership.clear(out, ownership.Record("compare", earlier - files))
        ownership.write_record(out, "compare", files)
    return written


def _stereo_picture_names(report: CompareReport) -> dict[int, str]:
    """The stereo pictures' file names by frame ({} without a stereo pair or pictures)."""
    if report.stereo is None or not report.stereo.arrays:
        return {}
    from pipeline.compare.stereo_pictures import stereo_picture_name

    return {i: stereo_picture_name(i) for i in sorted(report.stereo.arrays)}


def _write_stereo_pictures(report: CompareReport, out: Path, names: dict[int, str]) -> None:
    """The stereo pair's pictures (pipeline.compare.stereo_pictures) as ``names``."""
    if not names:
        return
    from pipeline.compare.stereo_pictures import stereo_figure

    for i, name in names.items():
        figures = report.stereo.disparity[i].figures
        atomic_write_bytes(out / name, stereo_figure(i, report.stereo.arrays[i], figures))


def _num(x: Any, unit: str = "") -> str:
    if unit == "mm":
        return figure_text(x, ".3f", " mm")
    if unit == "px":
        return figure_text(x, "+.3f", " px")
    return figure_text(x, ".5f")


def markdown(report: CompareReport) -> str:
    """report.md: verdict, checks, causes, summary figures, pictures, per-frame table."""
    lines = _md_head(report) + _md_checks(report) + _md_summary(report) + _md_kinds(report) + _md_channels(report)
    if report.stereo is not None:
        from pipeline.compare.stereo_pictures import stereo_markdown

        lines += stereo_markdown(report.stereo)
    for note in report.settings.notes:
        lines += [f"Note: {NOTES.get(note, note)}.", ""]
    lines += ["## Over the sequence", "", "![per-frame figures](sequence.png)", ""]
    channel_pictures = report.picture_files.get("channels", {})
    for i, name in report.picture_files.get("frames", {}).items():
        lines += [f"## Frame {i}", "", f"![frame {i}]({name})", ""]
        if i in channel_pictures:
            lines += [f"![frame {i}: ground-truth channels]({channel_pictures[i]})", ""]
        if i in report.picture_files.get("stereo", {}):
            lines += [f"![frame {i}: stereo pair]({report.picture_files['stereo'][i]})", ""]
    return "\n".join(lines + _md_frames(report)) + "\n"


def _md_head(report: CompareReport) -> list[str]:
    s, st = report.summary, report.settings
    lines = [f"# camloop compare: {'agrees' if report.agrees else 'DISAGREES'}", ""]
    lines += [f"- sequence: `{report.sequence}`", f"- scene: `{report.scene}`",
              f"- {s.frames} frames ({s.frames_ok} agree), {st.width}x{st.height}, {st.triangles} triangles, "
              f"ray casting: {st.backend}, {s.surface_points} surface points",
              f"- distortion: {list(st.distortion) or 'none'}; depth_scale {st.depth_scale:g}", ""]
    if not report.agrees:
        lines += ["## Why it disagrees", ""]
        lines += [f"- {r}" for r in report.reasons] + [""]
    return lines


def _md_checks(report: CompareReport) -> list[str]:
    lines = ["## Checks", "", "| check | worst | threshold | frames failing | result |", "|---|---|---|---|---|"]
    for c in report.checks:
        sign = "<=" if c.kind == "max" else ">="
        worst = _num(c.worst, c.unit) if c.unit != "px" else figure_text(c.worst, ".4f", " px")
        where = "" if c.worst_frame is None else f" (frame {c.worst_frame})"
        label = c.label.replace("|", "\\|")
        lines.append(f"| {label} | {worst}{where} | {sign} {c.limit:g} {c.unit} | "
                     f"{c.n_failed} | {'ok' if c.ok else '**FAIL**'} |")
    return lines


def _md_summary(report: CompareReport) -> list[str]:
    s, d = report.summary, report.summary.displacement_px
    return ["", "## Summary", "",
            f"- median |dz| per frame: median {_num(s.depth_median_mm.median, 'mm')}, "
            f"max {_num(s.depth_median_mm.max, 'mm')}",
            f"- p99 |dz| per frame: median {_num(s.depth_p99_mm.median, 'mm')}, max {_num(s.depth_p99_mm.max, 'mm')}",
            f"- max |dz|: {_num(s.depth_max_mm.max, 'mm')} (edge pixels left out), "
            f"{_num(s.depth_max_mm.max_including_edges, 'mm')} with them",
            f"- silhouette IoU: min {_num(s.iou.min)} (edge pixels left out), "
            f"min {_num(s.iou_all_pixels.min)} over all pixels",
            f"- pixels where only one sees a surface: {s.only_one_sees.total}, "
            f"of which {s.only_one_sees.on_edge} have their centre on an edge",
            f"- pooled best-fit displacement (du, dv): {_num(d.du_px, 'px')}, {_num(d.dv_px, 'px')} "
            f"(+- {_num(d.stderr_u_px, 'px').lstrip('+')}, {_num(d.stderr_v_px, 'px').lstrip('+')}; "
            f"{d.pixels} pixels)",
            f"- projected points: worst p99 |z - z_png| {_num(s.points_p99_mm.max, 'mm')}, "
            f"lowest recall {_num(s.points_recall.min)}",
            f"- time: {report.timings_s['total_before_writing']:.1f} s before writing the report "
            f"({report.timings_s['per_frame'] * 1000:.0f} ms per frame)", "",
            "Depth of projected points is read from the PNG by bilinear interpolation of 1/z over the four "
            "pixel centres around (u, v) (exact on planes); edge pixels are those whose centre lies within "
            f"{report.tolerances.edge_eps_px:g} px of a silhouette or occlusion edge.", ""]


def _md_kinds(report: CompareReport) -> list[str]:
    s = report.summary
    if not s.kinds:
        return []
    lines = ["## Depth kinds", "", f"Strict checks ran on `{report.settings.strict_depth}`; "
             f"failed: {', '.join(s.failed_kinds) or 'none'}.", ""]
    for name, fig in s.kinds.items():
        values = ((f.name, getattr(fig, f.name)) for f in dataclasses.fields(fig))
        shown = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in values if v is not None)
        lines.append(f"- {name}: {shown}")
    return lines + [""]


def _md_channels(report: CompareReport) -> list[str]:
    """The ground-truth channels over the sequence (pipeline.compare.channel_check)."""
    channels = report.summary.channels or {}
    if not channels:
        return []
    lines = ["## Ground-truth channels", "", "| channel | frames ok | median | worst p99 | lowest mask agreement |",
             "|---|---|---|---|---|"]
    for name, c in channels.items():
        if c.median_deg is not None or c.p99_deg is not None:
            med, p99, mask = figure_text(c.median_deg, ".5f", " deg"), figure_text(c.p99_deg, ".5f", " deg"), ""
        else:
            med, p99 = figure_text(c.epe_median_px, ".2e", " px"), figure_text(c.epe_p99_px, ".2e", " px")
            mask = figure_text(c.mask_agreement_min, ".5f")
        lines.append(f"| `{name}/` | {c.frames_ok} / {c.frames} | {med} | {p99} | {mask} |")
    return lines + ["", "Normals: the angle to the ray cast's normal (the hit triangle's, facing the camera); flow: "
                        "the end-point error against the ray-cast point projected into the other frame; masks: "
                        "against ray-cast visibility. Edge pixels are left out (and, for masks, points whose "
                        "projection lies nearer an occlusion boundary of the other frame than a pixel centre).", ""]


def _md_frames(report: CompareReport) -> list[str]:
    lines = ["## Per frame", "", "| frame | median \\|dz\\| | p99 \\|dz\\| | IoU | only one sees (on edge) | "
             "du, dv px | points p99 | recall | ok |", "|---|---|---|---|---|---|---|---|---|"]
    for f in report.frames:
        dd, ss, sh, pp = f.figures.depth, f.figures.silhouette, f.figures.shift, f.figures.points
        lines.append(f"| {f.frame} | {_num(dd.median_mm, 'mm')} | {_num(dd.p99_mm, 'mm')} | "
                     f"{_num(ss.iou)} | {ss.only_analytic + ss.only_rendered} ({ss.only_one_on_edge}) | "
                     f"{_num(sh.du_px, 'px')}, {_num(sh.dv_px, 'px')} | "
                     f"{_num(pp.residual.p99_mm, 'mm')} | {_num(pp.recall)} | "
                     f"{'ok' if f.ok else '**no**'} |")
    return lines
