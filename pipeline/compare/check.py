"""Compare a sequence on disk with the camera model and the scene: :func:`compare_sequence`.

It reads the sequence (``pipeline.formats.sequence.read_sequence``) and the scene it was rendered from,
computes every figure in memory, and only then writes ``SEQ_DIR/compare/`` (report.json, report.md,
pictures), so bad input (a CamloopError) leaves nothing behind.

Per frame (:func:`~pipeline.compare.frame.compare_frame`)
    1. analytic depth: one ray per pixel centre (:class:`~pipeline.compare.raycast.DepthCaster`);
    2. depth figures on pixels where both see a surface: median, p99, max ``|dz|``; silhouette IoU and
       the pixels where only one sees a surface; edge pixels (centre on an edge) counted apart;
    3. best-fit sub-pixel displacement of the rendered image (names half-pixel and whole-pixel shifts);
    4. projected surface points: ``camera.project``, z-test against the depth PNG, residual of z;
    5. with an RGB-D sensor, the aligned and raw depth (:mod:`pipeline.compare.sensor_check`);
    6. the ground-truth channels (normals, flow and its masks: :mod:`pipeline.compare.channel_check`);
    7. a stereo pair: the right camera and the disparity (:mod:`pipeline.compare.stereo_check`);
    8. motion blur: rgb/ against the mean of sharp sub-frame renders (:mod:`pipeline.compare.exposure_check`);
    9. a rolling shutter: every row against the ray cast at its own pose (:mod:`pipeline.compare.rolling_check`),
       in place of 1.-4. and of 6. (whose single pose per image does not hold).
Verdict (:mod:`pipeline.compare.verdict`)
    every check of :class:`~pipeline.compare.options.Tolerances` holds on every frame (and the pooled
    displacement is small).
Causes (:mod:`pipeline.compare.causes`)
    when it fails, the classic bugs are tested by name.
"""
from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numba
import numpy as np
import trimesh

from pipeline.compare.causes import find_causes
from pipeline.compare.channel_causes import channel_causes
from pipeline.compare.channel_check import ChannelCheck, ChannelResults
from pipeline.compare.exposure_check import compare_exposure
from pipeline.compare.figures import FrameMetrics, Planes, SequenceCheck, Settings
from pipeline.compare.frame import FrameArrays, FrameContext, FramePicture, compare_frame
from pipeline.compare.metrics import ShiftEstimate, combine_shift_estimates
from pipeline.compare.options import CompareOptions, check_memory, resolve_tolerances
from pipeline.compare.raycast import DepthCaster
from pipeline.compare.report import CompareReport, check_report_folder, write_report
from pipeline.compare.rolling_check import compare_rolling
from pipeline.compare.sampling import sample_surface
from pipeline.compare.sensor_check import SensorCheck
from pipeline.compare.stereo_check import compare_stereo
from pipeline.compare.summary import kind_summaries, summarize
from pipeline.compare.threads import thread_count, thread_pool
from pipeline.compare.verdict import CHECKS, SENSOR_CHECKS, Verdict, frame_checks, sequence_checks
from pipeline.errors import CamloopError
from pipeline.formats.channels import ChannelFiles
from pipeline.formats.sequence import Sequence
from pipeline.progress import progress_bar

__all__ = ["compare_sequence", "COMPARE_DIR"]

COMPARE_DIR = "compare"
_DENSE_POINTS_PER_PIXEL = 12     # the splat picture shows the nearest surface everywhere
_DENSE_POINTS_MAX = 4_000_000


def compare_sequence(seq_dir: str | Path, options: CompareOptions | None = None, **changes: Any) -> CompareReport:
    """Check a sequence folder against the analytic camera model and the scene's meshes.

    Parameters
    ----------
    seq_dir : str or Path
        A sequence folder (docs/CONVENTIONS.md layout).
    options : CompareOptions, optional
        Default ``CompareOptions()``.
    **changes
        Fields of :class:`~pipeline.compare.options.CompareOptions` to change
        (``compare_sequence(seq, pictures=0, write=False)``).

    Returns
    -------
    CompareReport
        ``agrees`` is the verdict; ``checks`` / ``causes`` say why.

    Raises
    ------
    CamloopError
        Bad input (not a sequence, missing or wrong-type frame, no scene, bad option); nothing is
        written then.
    """
    options = dataclasses.replace(options or CompareOptions(), **changes)
    t_start = time.perf_counter()
    run = _open(seq_dir, options)
    t_setup = time.perf_counter()
    frames, shifts, raw_shifts, kept = _compare_frames(run, options.progress)
    rolling = compare_rolling(run.seq, run.ctx)
    channel_check, channels = _compare_channels(run, options.progress) if rolling is None else (None, None)
    stereo = compare_stereo(run.seq, run.ctx, run.picture_set)
    exposure = compare_exposure(run.seq, run.scene_path)
    t_frames = time.perf_counter()

    pooled = combine_shift_estimates(shifts)
    strict, checks, failed_kinds = _verdicts(run, frames, pooled, raw_shifts)
    if rolling is not None:     # one pose per image does not hold: the row-wise checks replace the strict ones
        strict, checks, failed_kinds = Verdict(), [], []
        frames = [dataclasses.replace(f, ok=rolling.frame_ok[f.frame]) for f in frames]
    if channels is not None:
        frames = _with_channels(frames, channels)
        checks += channels.checks
        failed_kinds += channels.failed
    for extra in (rolling, stereo, exposure):
        if extra is not None:
            checks += extra.checks
            failed_kinds += extra.failed
    agrees = not failed_kinds
    causes = find_causes(frames, pooled, strict, run.ctx, run.seq.T_world_cam, run.load_strict, run.mesh)
    if channels is not None:
        causes += channel_causes(channel_check, channels)
    causes += [c for extra in (rolling, stereo, exposure) if extra is not None for c in extra.causes]
    if not agrees and run.picture_set:
        worst = strict.worst.get("iou", next(iter(strict.worst.values()), None))
        if worst is not None and worst not in kept:    # the worst failing frame always gets a picture
            kept[worst] = FramePicture(index=worst, rgb=run.seq.load_rgb(worst), metrics=frames[worst],
                                       depth_scale=run.seq.depth_scale,
                                       arrays=compare_frame(run.ctx, run.seq.T_world_cam[worst],
                                                            run.load_strict(worst), keep_arrays=True).arrays)
    pictures = [kept[i] for i in sorted(kept)]
    t_end = time.perf_counter()

    summary = summarize(frames, pooled, run.ctx.caster.backend, len(run.ctx.points_world), run.strict_kind,
                        failed_kinds)
    if run.sensor is not None:
        summary = dataclasses.replace(summary, kinds=kind_summaries(frames))
    if channels is not None:
        summary = dataclasses.replace(summary, channels=channels.summary)
    report = CompareReport(
        sequence=str(run.seq.root), scene=str(run.scene_path), agrees=agrees, checks=checks, causes=causes,
        frames=frames, summary=summary, tolerances=run.ctx.tolerances, options=options,
        settings=_settings(run, options, sorted(kept)),
        timings_s={"setup": t_setup - t_start, "frames": t_frames - t_setup,
                   "per_frame": (t_frames - t_setup) / len(frames), "causes_and_pictures_data": t_end - t_frames},
        out_dir=run.out if options.write else None, pictures=pictures,
        channel_pictures=_channel_pictures(channels), stereo=stereo, exposure=exposure,
        rolling=rolling)
    report.timings_s["total_before_writing"] = time.perf_counter() - t_start
    if options.write:
        write_report(report, run.out)
    report.timings_s["total"] = time.perf_counter() - t_start
    return report


# --------------------------------------------------------------------------------------------- set-up

@dataclass(frozen=True)
class _Run:
    """One comparison, set up: the sequence, the scene, the strict context and the sensor checks."""

    seq: Sequence
    scene_path: Path
    mesh: trimesh.Trimesh
    ctx: FrameContext
    planes_from: str
    back_faces: str
    strict_kind: str                       # "gt" (depth_gt/ of a sensor sequence) or "depth"
    load_strict: Callable[[int], np.ndarray]
    sensor: SensorCheck | None
    out: Path
    picture_set: frozenset[int]


def _open(seq_dir: str | Path, options: CompareOptions) -> _Run:
    """Read and check everything the comparison needs (CamloopError on bad input; nothing written)."""
    from pipeline.formats.sequence import read_sequence

    seq = read_sequence(seq_dir)
    if len(seq) == 0:
        raise CamloopError("has no frames", file=str(seq.root))
    check_memory(options, len(seq), seq.intrinsics.width, seq.intrinsics.height)
    scene_path, mesh, n_meshes = _load_scene_mesh(seq, options.scene)
    renderer = (seq.manifest or {}).get("renderer")
    renderer = renderer if isinstance(renderer, dict) else {}
    tol, planes_from = resolve_tolerances(options.tolerances, renderer, seq.intrinsics.distortion is not None,
                                          seq.root / "manifest.json")
    has_gt = bool(seq.depth_gt_paths)
    try:
        caster = DepthCaster(mesh, seq.intrinsics, backend=options.backend)
    except ValueError as err:
        raise CamloopError(str(err), field="--backend") from None
    out = options.out_dir if options.out_dir is not None else seq.root / COMPARE_DIR
    if options.write:
        check_report_folder(out, [seq.root, scene_path])
    make_pictures = options.write and options.pictures > 0
    intr = seq.intrinsics
    dense = (_sample_surface(mesh, min(_DENSE_POINTS_MAX, _DENSE_POINTS_PER_PIXEL * intr.width * intr.height),
                             options.seed + 1) if make_pictures else None)
    sides = _culled_sides(renderer, n_meshes, mesh, seq.root / "manifest.json")
    ctx = FrameContext(caster=caster, points_world=_sample_surface(mesh, options.points, options.seed),
                       tolerances=tol, depth_scale=seq.depth_scale, ignore_back_faces=sides is not None,
                       splat_points=dense, culled_sides=sides)
    return _Run(seq=seq, scene_path=scene_path, mesh=mesh, ctx=ctx, planes_from=planes_from,
                back_faces=renderer.get("back_faces", "drawn"), strict_kind="gt" if has_gt else "depth",
                load_strict=seq.load_depth_gt if has_gt else seq.load_depth,
                sensor=SensorCheck(seq, mesh, ctx) if has_gt else None, out=out,
                picture_set=frozenset(_picture_indices(len(seq), options.pictures) if make_pictures else ()))


def _sample_surface(mesh: trimesh.Trimesh, count: int, seed: int) -> np.ndarray:
    """(count, 3) float64 area-weighted surface samples (seeded)."""
    if count <= 0:
        return np.zeros((0, 3))
    return sample_surface(mesh, int(count), seed)       # trimesh.sample.sample_surface's points, faster


def _culled_sides(renderer: dict, n_meshes: int, mesh: trimesh.Trimesh, manifest: Path) -> np.ndarray | None:
    """(F,) int8 side culled per triangle of ``mesh`` as manifest.json's renderer record gives it
    (:func:`pipeline.render.culling.culled_sides`), None when nothing was culled."""
    from pipeline.render.culling import culled_sides, recorded_culling

    try:
        modes = recorded_culling(renderer, n_meshes)
    except ValueError as err:
        raise CamloopError(f"renderer.{err}", file=str(manifest)) from None
    sides = culled_sides(modes, mesh.metadata["face_instance"])
    return sides if np.any(sides) else None


def _load_scene_mesh(seq: Sequence, scene_path: Path | None) -> tuple[Path, trimesh.Trimesh, int]:
    from pipeline.scene import load_scene

    if scene_path is None:
        if seq.scene_file is None:
            raise CamloopError("records no scene_file; pass --scene PATH", file=str(seq.root / "manifest.json"))
        scene_path = seq.scene_file
        if not Path(scene_path).is_file():
            raise CamloopError(f"scene_file {scene_path} does not exist; pass --scene PATH",
                               file=str(seq.root / "manifest.json"))
    scene_path = Path(scene_path)
    if not scene_path.is_file():
        raise CamloopError("no such scene file", file=str(scene_path))
    scene = load_scene(scene_path, allow_missing_textures=True)
    mesh = scene.world_mesh()   # geometry only
    if mesh is None or len(mesh.faces) == 0:
        raise CamloopError("the scene has no triangles to compare against", file=str(scene_path))
    return scene_path, mesh, len(scene.meshes)


def _picture_indices(n: int, pictures: int) -> list[int]:
    """``pictures`` frames spread evenly over ``n`` (first and last included)."""
    if pictures <= 0 or n == 0:
        return []
    if pictures >= n:
        return list(range(n))
    return sorted({int(round(x)) for x in np.linspace(0, n - 1, pictures)})


# --------------------------------------------------------------------------------------------- frames

def _compare_frames(run: _Run, progress: bool) -> tuple[list[FrameMetrics], list[ShiftEstimate],
                                                        list[ShiftEstimate], dict[int, FramePicture]]:
    """Every frame: its metrics, its displacement estimates (strict, raw) and the pictured frames'
    pictures. The pictured frames come first and their pictures are drawn here while the worker
    threads go on with the other frames; the lists are in frame order."""
    n = len(run.seq)
    order = sorted(run.picture_set) + [i for i in range(n) if i not in run.picture_set]
    results: dict[int, tuple[FrameMetrics, ShiftEstimate, ShiftEstimate | None]] = {}
    kept: dict[int, FramePicture] = {}
    encoded: dict[int, Future[bytes]] = {}
    bar = progress_bar(n, "compare", progress)
    for i, (metrics, shift, raw_shift, arrays) in zip(order, _each_frame(run, order)):
        results[i] = (metrics, shift, raw_shift)
        if arrays is not None:
            kept[i], encoded[i] = _drawn_picture(run, i, metrics, arrays)
        bar.update(1)
    bar.close()
    kept = {i: dataclasses.replace(pic, png=encoded[i].result()) for i, pic in kept.items()}
    frames = [results[i][0] for i in range(n)]
    shifts = [results[i][1] for i in range(n)]
    raw_shifts = [results[i][2] for i in range(n) if results[i][2] is not None]
    return frames, shifts, raw_shifts, kept


def _drawn_picture(run: _Run, i: int, metrics: FrameMetrics, arrays: FrameArrays) -> tuple[FramePicture,
                                                                                            Future[bytes]]:
    """Frame ``i``'s picture drawn here and its PNG encoded on a worker thread."""
    from pipeline.compare.pictures import encode_png, frame_pixels

    pic = FramePicture(index=i, rgb=run.seq.load_rgb(i), metrics=metrics, depth_scale=run.seq.depth_scale,
                       arrays=arrays)
    return pic, thread_pool().submit(encode_png, *frame_pixels(pic, run.ctx.tolerances))


def _each_frame(run: _Run, order: list[int]) -> Iterator[tuple[FrameMetrics, ShiftEstimate, ShiftEstimate | None,
                                                                FrameArrays | None]]:
    """:func:`_compare_one` of the frames ``order``, in that order. Frames are independent: one per
    worker thread (``numba.get_num_threads()`` of them), each casting single-threaded (numba's thread
    count is per thread); the kernels and numpy release the GIL."""
    workers = thread_count(len(order), 2)
    if workers == 1:
        yield from (_compare_one(run, i) for i in order)
        return
    pool = ThreadPoolExecutor(workers, thread_name_prefix="camloop-frame", initializer=numba.set_num_threads,
                              initargs=(1,))
    try:
        yield from pool.map(partial(_compare_one, run), order)
    finally:                                  # a bad frame stops the rest
        pool.shutdown(cancel_futures=True)


def _compare_one(run: _Run, i: int) -> tuple[FrameMetrics, ShiftEstimate, ShiftEstimate | None,
                                             FrameArrays | None]:
    seq, ctx = run.seq, run.ctx
    T = seq.T_world_cam[i]
    analytic = ctx.caster.cast_with_faces(T)
    result = compare_frame(ctx, T, run.load_strict(i), analytic=analytic, keep_arrays=i in run.picture_set)
    checks = frame_checks(result.figures, ctx.tolerances)
    aligned = raw = raw_shift = None
    if run.sensor is not None:
        aligned = run.sensor.aligned(T, analytic, seq.load_depth(i))
        if run.sensor.has_raw:
            raw, raw_shift = run.sensor.raw(T, seq.load_depth_raw(i))
    ok = all(c.ok for c in checks.values()) and all(k.ok for k in (aligned, raw) if k is not None)
    metrics = FrameMetrics(frame=i, timestamp=float(seq.timestamps[i]), figures=result.figures, checks=checks,
                           ok=ok, aligned=aligned, raw=raw)
    return metrics, result.shift, raw_shift, result.arrays


# --------------------------------------------------------------------------------------------- verdict

def _verdicts(run: _Run, frames: list[FrameMetrics], pooled: ShiftEstimate,
              raw_shifts: list[ShiftEstimate]) -> tuple[Verdict, list[SequenceCheck], list[str]]:
    """The strict verdict, every check over the sequence, and the depth kinds that failed."""
    tol = run.ctx.tolerances
    strict = sequence_checks(frames, pooled, tol, depth_kind=run.strict_kind)
    checks = list(strict.checks)
    failed_kinds = [run.strict_kind] if strict.failed else []
    sensor = run.sensor
    if sensor is not None:
        aligned = sequence_checks(frames, None, tol, SENSOR_CHECKS, key="aligned", depth_kind="aligned")
        checks += aligned.checks
        failed_kinds += ["aligned"] if aligned.failed else []
        if sensor.has_raw:
            pooled_raw = combine_shift_estimates(raw_shifts) if raw_shifts else None
            raw = sequence_checks(frames, pooled_raw, sensor.raw_tol, SENSOR_CHECKS if sensor.noisy else CHECKS,
                                  key="raw", depth_kind="raw")
            checks += raw.checks
            failed_kinds += ["raw"] if raw.failed else []
    return strict, checks, failed_kinds


def _settings(run: _Run, options: CompareOptions, pictured: list[int]) -> Settings:
    seq, tol = run.seq, run.ctx.tolerances
    return Settings(
        backend=run.ctx.caster.backend, points=options.points, pictures=tuple(pictured), seed=options.seed,
        width=seq.intrinsics.width, height=seq.intrinsics.height,
        distortion=tuple(seq.intrinsics.distortion or ()), depth_scale=seq.depth_scale,
        triangles=run.ctx.caster.n_triangles,
        planes=Planes(znear_m=tol.znear_m, zfar_m=tol.zfar_m, from_=run.planes_from),
        back_faces=run.back_faces, notes=("back_faces_culled",) if run.ctx.ignore_back_faces else (),
        strict_depth="depth_gt/" if run.strict_kind == "gt" else "depth/",
        sensor=None if run.sensor is None else run.sensor.settings(),
        channels=ChannelFiles.from_camera(seq.root, len(seq), seq.camera).channels)


# --------------------------------------------------------------------------------------------- channels

def _compare_channels(run: _Run, progress: bool) -> tuple[ChannelCheck | None, ChannelResults | None]:
    """The ground-truth channels of every frame (pipeline.compare.channel_check); (None, None) without."""
    check = ChannelCheck(run.seq, run.ctx.caster, run.ctx.tolerances, run.scene_path)
    if not check.channels:
        return None, None
    bar = progress_bar(len(run.seq), "channels", progress)
    results = check.run(run.picture_set, bar)
    bar.close()
    return check, results


def _with_channels(frames: list[FrameMetrics], channels: ChannelResults) -> list[FrameMetrics]:
    """Each frame with its channels' figures; its verdict includes theirs."""
    out = []
    for f in frames:
        mine = {c: by_frame[f.frame] for c, by_frame in channels.frames.items() if f.frame in by_frame}
        out.append(dataclasses.replace(f, channels=mine or None, ok=f.ok and all(c.ok for c in mine.values())))
    return out


def _channel_pictures(channels: ChannelResults | None) -> dict[int, tuple[dict, dict]]:
    """Pictured frame -> (channel arrays, channel figures)."""
    if channels is None:
        return {}
    return {i: (arrays, {c: channels.frames[c][i].figures for c in arrays}) for i, arrays in channels.arrays.items()}
