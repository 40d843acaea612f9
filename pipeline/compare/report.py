"""Write a comparison into its folder: report.json (every figure), report.md (shows the pictures), PNGs.

Files (all atomic writes)::

    compare/report.json        CompareReport.to_dict(): verdict, checks, causes, summary, per-frame figures
    compare/report.md          the verdict, the checks table, the named causes, the pictures
    compare/sequence.png       per-frame figures over the sequence
    compare/frame_000012.png   one per pictured frame

Pictures of an earlier run (``frame_*.png`` not written this time) are removed, so the folder
always describes one run.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.formats.io import atomic_write_bytes, atomic_write_text

__all__ = ["write_report", "markdown"]


def _clean(value: Any) -> Any:
    """JSON-safe copy: numpy scalars to Python, NaN/inf to None."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, Path):
        return str(value)
    return value


def frame_picture_name(i: int) -> str:
    return f"frame_{i:06d}.png"


def write_report(report, out_dir: str | Path) -> Path:
    """Write report.json, report.md, sequence.png and the frame pictures into ``out_dir``.

    Parameters
    ----------
    report : CompareReport
    out_dir : str or Path
        Created if missing.

    Returns
    -------
    Path
        report.md.
    """
    import time

    from pipeline.compare.check import Tolerances
    from pipeline.compare.pictures import frame_figure, sequence_figure

    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tol = Tolerances(**report.tolerances)
    files: dict[str, Any] = {"sequence": "sequence.png", "frames": {}}
    atomic_write_bytes(out / "sequence.png", sequence_figure(report.frames, tol, report.summary["displacement_px"]))
    for pic in report.pictures:
        name = frame_picture_name(pic.index)
        atomic_write_bytes(out / name, frame_figure(pic, tol))
        files["frames"][str(pic.index)] = name
    for stale in out.glob("frame_*.png"):
        if stale.name not in files["frames"].values():
            stale.unlink()
    report.picture_files = files
    report.timings_s["pictures"] = time.perf_counter() - t0
    atomic_write_text(out / "report.json",
                      json.dumps(_clean(report.to_dict()), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return atomic_write_text(out / "report.md", markdown(report))


def _num(x: Any, unit: str = "") -> str:
    if x is None:
        return "n/a"
    if unit == "mm":
        return f"{x:.3f} mm"
    if unit == "px":
        return f"{x:+.3f} px"
    return f"{x:.5f}"


def markdown(report) -> str:
    """report.md: verdict, checks, causes, summary figures, pictures, per-frame table."""
    s = report.summary
    lines = [f"# camloop compare: {'agrees' if report.agrees else 'DISAGREES'}", ""]
    lines += [f"- sequence: `{report.sequence}`", f"- scene: `{report.scene}`",
              f"- {s['frames']} frames ({s['frames_ok']} agree), {report.settings['width']}x"
              f"{report.settings['height']}, {report.settings['triangles']} triangles, ray casting: "
              f"{report.settings['backend']}, {s['surface_points']} surface points",
              f"- distortion: {report.settings['distortion'] or 'none'}; depth_scale {report.settings['depth_scale']:g}",
              ""]
    if not report.agrees:
        lines += ["## Why it disagrees", ""]
        lines += [f"- {r}" for r in report.reasons] + [""]
    lines += ["## Checks", "", "| check | worst | threshold | frames failing | result |", "|---|---|---|---|---|"]
    for c in report.checks:
        sign = "<=" if c["kind"] == "max" else ">="
        worst = _num(c["worst"], c["unit"]) if c["unit"] != "px" else (
            "n/a" if c["worst"] is None else f"{c['worst']:.4f} px")
        where = "" if c["worst_frame"] is None else f" (frame {c['worst_frame']})"
        label = c["label"].replace("|", "\\|")
        lines.append(f"| {label} | {worst}{where} | {sign} {c['limit']:g} {c['unit']} | "
                     f"{c['n_failed']} | {'ok' if c['ok'] else '**FAIL**'} |")
    d = s["displacement_px"]
    lines += ["", "## Summary", "",
              f"- median |dz| per frame: median {_num(s['depth_median_mm']['median'], 'mm')}, "
              f"max {_num(s['depth_median_mm']['max'], 'mm')}",
              f"- p99 |dz| per frame: median {_num(s['depth_p99_mm']['median'], 'mm')}, "
              f"max {_num(s['depth_p99_mm']['max'], 'mm')}",
              f"- max |dz|: {_num(s['depth_max_mm']['max'], 'mm')} (edge pixels left out), "
              f"{_num(s['depth_max_mm']['max_including_edges'], 'mm')} with them",
              f"- silhouette IoU: min {_num(s['iou']['min'])} (edge pixels left out), "
              f"min {_num(s['iou_all_pixels']['min'])} over all pixels",
              f"- pixels where only one sees a surface: {s['only_one_sees']['total']}, "
              f"of which {s['only_one_sees']['on_edge']} have their centre on an edge",
              f"- pooled best-fit displacement (du, dv): {_num(d['du_px'], 'px')}, {_num(d['dv_px'], 'px')} "
              f"(+- {_num(d['stderr_u_px'], 'px').lstrip('+')}, {_num(d['stderr_v_px'], 'px').lstrip('+')}; "
              f"{d['pixels']} pixels)",
              f"- projected points: worst p99 |z - z_png| {_num(s['points_p99_mm']['max'], 'mm')}, "
              f"lowest recall {_num(s['points_recall']['min'])}",
              f"- time: {report.timings_s['total_before_writing']:.1f} s before writing the report "
              f"({report.timings_s['per_frame'] * 1000:.0f} ms per frame)", "",
              "Depth of projected points is read from the PNG by bilinear interpolation of 1/z over the four "
              "pixel centres around (u, v) (exact on planes); edge pixels are those whose centre lies within "
              f"{report.tolerances['edge_eps_px']:g} px of a silhouette or occlusion edge.", ""]
    kinds = s.get("kinds")
    if kinds:
        lines += ["## Depth kinds", "", f"Strict checks ran on `{report.settings.get('strict_depth')}`; "
                  f"failed: {', '.join(s.get('failed_kinds') or []) or 'none'}.", ""]
        for name, fig in kinds.items():
            shown = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in fig.items()
                              if v is not None)
            lines.append(f"- {name}: {shown}")
        lines.append("")
    for note in report.settings.get("notes") or []:
        lines += [f"Note: {note}.", ""]
    lines += ["## Over the sequence", "", "![per-frame figures](sequence.png)", ""]
    for i, name in report.picture_files.get("frames", {}).items():
        lines += [f"## Frame {i}", "", f"![frame {i}]({name})", ""]
    lines += ["## Per frame", "", "| frame | median \\|dz\\| | p99 \\|dz\\| | IoU | only one sees (on edge) | du, dv px | "
              "points p99 | recall | ok |", "|---|---|---|---|---|---|---|---|---|"]
    for f in report.frames:
        dd, ss, sh, pp = f["depth"], f["silhouette"], f["shift"], f["points"]
        lines.append(f"| {f['frame']} | {_num(dd['median_mm'], 'mm')} | {_num(dd['p99_mm'], 'mm')} | "
                     f"{_num(ss['iou'])} | {ss['only_analytic'] + ss['only_rendered']} ({ss['only_one_on_edge']}) | "
                     f"{_num(sh['du_px'], 'px')}, {_num(sh['dv_px'], 'px')} | "
                     f"{_num(pp['residual']['p99_mm'], 'mm')} | {_num(pp['recall'])} | "
                     f"{'ok' if f['ok'] else '**no**'} |")
    return "\n".join(lines) + "\n"
