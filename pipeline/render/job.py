"""The render job: scene file -> RGB-D sequence folder (+ flythrough video), resumable and reproducible.

Used by ``camloop render`` and ``camloop demo``. Everything that can be wrong with the input (options,
scene file, trajectory, resolution, output folder) is checked *before* the output folder is touched, so
bad input leaves nothing behind.

Reproducibility and resume:
- every file is written atomically (temporary name, then rename), so a file that exists is complete;
- a job file ``.camloop-job.json`` records what is being rendered (scene bytes, the recorded options,
  resolved); ``--resume`` refuses to continue a different job, skips the frames whose PNGs exist and
  renders the rest;
- the metadata (TUM lists, camera.json, transforms.json, manifest.json) and the video are written only at
  the end, from the trajectory and the PNGs on disk; the job file is removed last. So a run that was killed
  and resumed ends byte-identical to one that never stopped.

Every frame is drawn by :class:`pipeline.render.renderer.Renderer`. A scene that asks for more than a
pinhole camera gets its :class:`pipeline.render.rig.SensorModel`: camera distortion (render wider,
resample), a ``depth_sensor`` (depth rendered from its own pose ``T_world_cam @ T_color_depth`` and
intrinsics, written to depth_raw/, aligned into colour for depth/), ``noise`` (seeded per frame from
``(seed, frame index)``, so resumed and parallel runs match). Then depth_gt/ holds the exact depth of the
colour camera. A plain scene renders without a sensor, unchanged.

Optional ground-truth channels (``--outputs``, else the scene's ``outputs:``) are written with each
frame (normals, and the frame's triangle-index image in a hidden scratch folder); once every frame is
on disk the flow pass computes the flow of each pair of frames from those images
(:mod:`pipeline.render.channels`), before the metadata.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import CamloopError
from pipeline.formats.io import atomic_write_text
from pipeline.formats.sequence import SequenceWriter
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.rig import DepthRig
from pipeline.progress import progress_bar
from pipeline.render.capture import (
    CapturePoses,
    FramePoses,
    check_capture,
    render_frame,
    rolling_block,
    write_row_poses,
)
from pipeline.render.channels import FlowPass, check_channels, frame_channel_images, remove_scratch
from pipeline.render.exposure import exposure_block
from pipeline.render.options import RenderOptions
from pipeline.render.renderer import DEFAULT_ZFAR, DEFAULT_ZNEAR, Renderer
from pipeline.render.rig import ALIGNMENT, SensorModel
from pipeline.render.stereo import StereoSequenceWriter, check_stereo, finish_right_flow, stereo_images
from pipeline.scene import NOISE_MODELS, HoleFilling, NoiseSpec, Scene, Trajectory, load_scene, trajectory_from_spec
from pipeline.scene.schema_capture import CaptureSpec

JOB_FILE = ".camloop-job.json"
VIDEO_NAME = "flythrough.mp4"
MAX_PIXELS = 8192 * 8192


@dataclass(frozen=True)
class RenderPlan:
    """Everything a render job needs, validated; cheap to pickle to worker processes.

    Attributes
    ----------
    scene_path : Path
        The scene file, absolute.
    out_dir : Path
        The sequence folder.
    options : RenderOptions
    intrinsics : Intrinsics
        The colour camera, after ``--width/--height``.
    trajectory : Trajectory
    job : dict
        The content of the job file (what a resume must match).
    sensor : SensorModel or None
        None: the plain renderer (pinhole camera, no depth sensor, no noise).
    camera_extra : dict or None
        The camera.json blocks that describe the sensor.
    channels : tuple of str
        The optional channels (``--outputs``, else the scene's ``outputs:``; pipeline.render.channels).
    capture : CaptureSpec
        The scene's stereo pair, exposure and rolling shutter (pipeline.render.stereo, pipeline.render.exposure).
    poses : CapturePoses or None
        The poses every frame is rendered at (pipeline.render.capture); None: the trajectory's.
    """

    scene_path: Path
    out_dir: Path
    options: RenderOptions
    intrinsics: Intrinsics
    trajectory: Trajectory
    job: dict
    sensor: SensorModel | None = None
    camera_extra: dict | None = None
    channels: tuple[str, ...] = ()
    capture: CaptureSpec = CaptureSpec()
    poses: CapturePoses | None = None

    @property
    def depth_rig(self) -> DepthRig | None:
        """The colour and depth cameras when the scene has a depth sensor."""
        return self.sensor.rig if self.sensor is not None else None


def _options(options: RenderOptions | None, changes: dict[str, Any]) -> RenderOptions:
    if options is not None and not isinstance(options, RenderOptions):
        raise ValueError(f"options: must be a RenderOptions or None, got {type(options).__name__}")
    if options is None:
        return RenderOptions(**changes)
    return options.replace(**changes) if changes else options


def plan_render(scene_path: str | os.PathLike, out_dir: str | os.PathLike, options: RenderOptions | None = None,
                **changes: Any) -> tuple[RenderPlan, Scene]:
    """Validate the input and build the plan; touches nothing on disk. Raises CamloopError.

    ``changes`` are :class:`RenderOptions` fields, applied to ``options`` (default: the defaults).
    """
    options = _options(options, changes)
    scene_path = Path(scene_path)
    scene = load_scene(scene_path, root=options.root)
    intrinsics = _override_resolution(scene.camera, options.width, options.height)
    trajectory = _trajectory(scene, options, scene_path.name)
    _check_lenses(scene, intrinsics, scene_path.name)
    sensor = _sensor(scene, intrinsics, options.seed)
    check_channels(scene, options.channels(scene.outputs), scene_path.name)
    check_stereo(scene, intrinsics, scene_path.name)
    check_capture(scene, options.channels(scene.outputs), scene_path.name)
    job = {
        **options.recorded(),
        "scene_sha256": hashlib.sha256(scene_path.read_bytes()).hexdigest(),
        "frames": len(trajectory),
        "width": intrinsics.width,
        "height": intrinsics.height,
    }
    out_dir = Path(out_dir)
    _check_out_dir(out_dir, job, overwrite=options.overwrite, resume=options.resume)
    plan = RenderPlan(scene_path.resolve(), out_dir, options, intrinsics, trajectory, job, sensor=sensor,
                      camera_extra=_with_capture(_camera_extra(scene, sensor), scene.capture, intrinsics.height),
                      channels=options.channels(scene.outputs), capture=scene.capture,
                      poses=CapturePoses.plan(trajectory.T_world_cam, trajectory.timestamps, scene.capture,
                                              intrinsics.height))
    return plan, scene


def render_sequence(scene_path: str | os.PathLike, out_dir: str | os.PathLike, options: RenderOptions | None = None,
                    *, progress: bool = False, **changes: Any) -> Path:
    """Render a scene's trajectory into a sequence folder (docs/CONVENTIONS.md layout). Returns out_dir.

    Parameters
    ----------
    scene_path : path of the YAML scene file.
    out_dir : the sequence folder; refused when non-empty unless ``overwrite`` or ``resume``.
    options : RenderOptions, optional
        Default: ``RenderOptions()``.
    progress : show a progress bar on a terminal.
    **changes : RenderOptions fields applied to ``options``, e.g. ``frames=3, video=False``.
    """
    plan, scene = plan_render(scene_path, out_dir, options, **changes)
    out = _start_job(plan)
    writer = _writer(plan)
    n = len(plan.trajectory)
    todo = [i for i in range(n) if not writer.frame_done(i)]
    bar = progress_bar(n, "render", progress, initial=n - len(todo))
    flow = FlowPass(out, plan.channels, plan.intrinsics, plan.trajectory.T_world_cam, scene)
    if todo:
        if plan.options.workers == 1:
            _render_in_process(plan, scene, writer, todo, bar, flow)
        else:
            _render_in_workers(plan, todo, bar)
    bar.close()
    flow.finish(threads=plan.options.workers)
    if plan.capture.stereo is not None:
        finish_right_flow(out, plan.channels, plan.intrinsics, plan.trajectory.T_world_cam, plan.capture.stereo, scene,
                          threads=plan.options.workers)
    write_row_poses(out, plan.trajectory.T_world_cam, plan.trajectory.timestamps, plan.capture,
                    plan.intrinsics.height)
    if plan.options.video:
        _write_video(out, writer, n, plan.trajectory)
    writer.finish(plan.trajectory.timestamps, plan.trajectory.T_world_cam, scene_file=plan.scene_path,
                  scene_text=plan.scene_path.read_text(), seed=plan.options.seed, extra=_manifest_extra(plan))
    remove_scratch(out)
    (out / JOB_FILE).unlink()
    return out


def _manifest_extra(plan: RenderPlan) -> dict[str, Any]:
    """manifest.json's record of the renderer (compare's error budget depends on znear/zfar; culling
    reaches every camera, colour and depth) and of the options as given."""
    return {
        "renderer": {"znear": DEFAULT_ZNEAR, "zfar": DEFAULT_ZFAR,
                     "back_faces": "culled" if plan.options.cull_back_faces else "drawn"},
        "render_options": plan.options.recorded(),
    }


# --------------------------------------------------------------------------------------------- checks

def _override_resolution(camera: Intrinsics, width: int | None, height: int | None) -> Intrinsics:
    """The camera resized by ``--width/--height`` (range-checked by RenderOptions)."""
    if width is None and height is None:
        return camera
    if width is None:
        width = round(camera.width * height / camera.height)
    if height is None:
        height = round(camera.height * width / camera.width)
    if width * height > MAX_PIXELS:
        raise CamloopError(f"{width}x{height} is more than {MAX_PIXELS} pixels", field="--width/--height")
    try:
        return camera.resized(width, height)
    except ValueError as err:
        raise CamloopError(str(err), field="--width/--height") from None


def _trajectory(scene: Scene, options: RenderOptions, file: str) -> Trajectory:
    try:
        return trajectory_from_spec(scene.trajectory, frames=options.frames, seed=options.seed, fps=options.fps)
    except CamloopError:
        raise
    except ValueError as err:
        raise CamloopError(str(err), file=file) from None


def _check_lenses(scene: Scene, intrinsics: Intrinsics, file: str) -> None:
    """Each distorted camera can be resampled (its undistorted footprint fits a render)."""
    from pipeline.render.lens import render_intrinsics

    rig = scene.depth_rig
    for key, intr in (("camera", intrinsics), ("depth_sensor", rig.depth if rig else None)):
        if intr is not None and intr.distortion is not None:
            try:
                render_intrinsics(intr)
            except CamloopError as err:
                raise CamloopError(err.message, file=file, field=f"{key}.{err.field}") from None
            except ValueError as err:
                raise CamloopError(str(err), file=file, field=key) from None


def _check_out_dir(out: Path, job: dict, *, overwrite: bool, resume: bool) -> None:
    if out.exists() and not out.is_dir():
        raise CamloopError("exists and is not a folder", file=str(out))
    if not out.exists() or not any(out.iterdir()):
        return
    job_file = out / JOB_FILE
    if resume:
        if not job_file.exists():
            if (out / "manifest.json").exists():
                raise CamloopError("is a finished sequence; nothing to resume (use --overwrite to redo it)",
                                   file=str(out))
            raise CamloopError("has no unfinished camloop job to resume", file=str(out))
        previous = json.loads(job_file.read_text())
        if previous != job:
            changed = sorted(k for k in set(previous) | set(job) if previous.get(k) != job.get(k))
            raise CamloopError(f"was started with different settings ({', '.join(changed)}); "
                               "resume with the same scene and options, or use --overwrite", file=str(out))
        return
    if overwrite:
        # Only ever delete what camloop made: a sequence (manifest) or an unfinished job.
        if not (job_file.exists() or (out / "manifest.json").exists()):
            raise CamloopError("is not empty and is not a camloop sequence; refusing to overwrite it",
                               file=str(out))
        return
    raise CamloopError("is not empty; use --resume to finish an interrupted job or --overwrite to replace it",
                       file=str(out))


# --------------------------------------------------------------------------------------------- sensor

def _sensor(scene: Scene, intrinsics: Intrinsics, seed: int) -> SensorModel | None:
    """The scene's sensor, or None when a pinhole camera without depth sensor or noise is enough."""
    if intrinsics.distortion is None and scene.depth_rig is None and not scene.noise.enabled:
        return None
    return SensorModel.from_scene(scene, intrinsics, seed)


def _camera_extra(scene: Scene, sensor: SensorModel | None) -> dict | None:
    """The camera.json blocks that describe a depth sensor and noise (None for neither)."""
    if sensor is None or not sensor.measures_extra_depth:
        return None
    extra: dict = {"depth_gt_dir": "depth_gt"}
    if sensor.rig is not None:
        extra["depth_sensor"] = _depth_sensor_block(sensor.rig, scene.depth_sensor.preset, sensor.hole_filling)
    if sensor.noise is not None:
        extra["noise"] = _noise_block(sensor.noise, sensor.seed)
    noisy = " with noise" if sensor.noise is not None else ""
    extra["depth_contents"] = (
        ("depth/: the depth sensor's measurement aligned to rgb" if sensor.rig is not None else
         "depth/: the colour camera's depth") + noisy
        + "; depth_gt/: the exact depth of the colour camera"
        + ("; depth_raw/: the depth sensor's own image" + noisy if sensor.rig is not None else ""))
    return extra


def _with_capture(extra: dict | None, capture: CaptureSpec, height: int) -> dict | None:
    """camera.json's blocks plus ``exposure`` (a blurred sequence) and ``rolling_shutter``."""
    blocks = {"exposure": exposure_block(capture), "rolling_shutter": rolling_block(capture, height)}
    blocks = {k: v for k, v in blocks.items() if v is not None}
    return {**(extra or {}), **blocks} if blocks else extra


def _depth_sensor_block(rig: DepthRig, preset: str | None, hole_filling: HoleFilling | None) -> dict:
    """camera.json ``depth_sensor``: the depth camera's intrinsics, K, pose, folder and processing."""
    block = rig.depth.to_dict()
    block.update({
        "K": (rig.depth.K + 0.0).tolist(),
        "T_color_depth": (np.asarray(rig.T_color_depth) + 0.0).tolist(),
        "depth_raw_dir": "depth_raw",
        "preset": preset,
        "hole_filling": None if hole_filling is None else asdict(hole_filling),
        "alignment": ALIGNMENT,
    })
    return block


def _noise_block(noise: NoiseSpec, seed: int) -> dict:
    """camera.json ``noise``: the seed and the parameters of every model on, in the order applied."""
    models = noise.models()
    return {
        "seed": seed,
        "preset": noise.preset,
        "models": {name: asdict(params) for name, params in models.items()},
        "order": list(models),
        "random_streams": "numpy.random.default_rng([seed, frame, k]), k = 1 + index in ("
                          + ", ".join(NOISE_MODELS) + ")",
    }


# -------------------------------------------------------------------------------------------- rendering

def _start_job(plan: RenderPlan) -> Path:
    """Create (or clear, with --overwrite) the folder and write the job file; returns the folder."""
    out = plan.out_dir
    if plan.options.overwrite and out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / JOB_FILE, json.dumps(plan.job, indent=2, sort_keys=True) + "\n")
    return out


def _writer(plan: RenderPlan) -> SequenceWriter:
    if plan.capture.stereo is not None:
        return StereoSequenceWriter(plan.out_dir, plan.intrinsics, plan.capture.stereo, depth_rig=plan.depth_rig,
                                    camera_extra=plan.camera_extra, channels=plan.channels)
    return SequenceWriter(plan.out_dir, plan.intrinsics, depth_rig=plan.depth_rig, camera_extra=plan.camera_extra,
                          channels=plan.channels)


def _renderer(plan: RenderPlan, scene: Scene) -> Renderer:
    return Renderer(scene, plan.intrinsics, cull_back_faces=plan.options.cull_back_faces, sensor=plan.sensor,
                    outputs=plan.channels)


def _render_frame(renderer: Renderer, plan: RenderPlan, i: int) -> tuple[tuple, dict]:
    """Frame i rendered, as the arguments of ``writer.write_frame``: ``(args, kwargs)``."""
    poses = plan.poses.frame(i) if plan.poses is not None else FramePoses(plan.trajectory.T_world_cam[i])
    result = render_frame(renderer, poses, i)
    kwargs = {"depth_gt": result.depth_gt, "depth_raw": result.depth_raw,
              "channels": frame_channel_images(result, plan.channels)}
    if plan.capture.stereo is not None:
        kwargs["stereo"] = stereo_images(lambda offset: render_frame(renderer, poses, i, offset),
                                         plan.intrinsics.fx, result, plan.capture.stereo,
                                         lambda r: frame_channel_images(r, plan.channels))
    return (i, result.color, result.depth), kwargs


def _render_in_process(plan: RenderPlan, scene: Scene, writer: SequenceWriter, todo: Iterable[int], bar,
                       flow: FlowPass) -> None:
    from concurrent.futures import ThreadPoolExecutor

    # PNG encoding (zlib in OpenCV) releases the GIL: encode frame i on a thread while frame i + 1
    # renders. At most two frames are in flight, so memory stays bounded.
    pending = []
    with _renderer(plan, scene) as renderer, ThreadPoolExecutor(max_workers=1) as io_pool:
        for i in todo:
            args, kwargs = _render_frame(renderer, plan, i)
            pending.append(io_pool.submit(flow.write_frame, writer, *args, **kwargs))
            if len(pending) > 1:
                pending.pop(0).result()
                bar.update(1)
        for future in pending:
            future.result()
            bar.update(1)


_WORKER: dict = {}   # per worker process: its renderer, writer and plan (set by _worker_init)


def _worker_init(plan: RenderPlan) -> None:
    # Each worker process owns one OSMesa context per camera; pyrender is imported here, never in the parent.
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    # One rasteriser thread per worker: the workers themselves are the parallelism (llvmpipe would
    # otherwise start one thread per core in every process and they would fight over the cores).
    os.environ.setdefault("LP_NUM_THREADS", "1")

    scene = load_scene(plan.scene_path, root=plan.options.root)
    _WORKER.update(renderer=_renderer(plan, scene), writer=_writer(plan), plan=plan)


def _worker_render(i: int) -> int:
    args, kwargs = _render_frame(_WORKER["renderer"], _WORKER["plan"], i)
    _WORKER["writer"].write_frame(*args, **kwargs)
    return i


def _render_in_workers(plan: RenderPlan, todo: list[int], bar) -> None:
    import multiprocessing

    # spawn, not fork: a forked GL context is undefined behaviour.
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=plan.options.workers, mp_context=ctx, initializer=_worker_init,
                             initargs=(plan,)) as pool:
        for _ in pool.map(_worker_render, todo, chunksize=1):
            bar.update(1)


def _write_video(out: Path, writer: SequenceWriter, n: int, trajectory: Trajectory) -> None:
    from pipeline.formats.video import robust_max_depth, write_flythrough

    # Read the frames back from disk: the video is a function of the PNGs, so resume cannot change it.
    # One depth colour scale for the whole video, from at most 50 frames.
    max_depth = robust_max_depth(writer.read_depth(i) for i in range(0, n, max(1, n // 50)))
    fps = 1.0 / float(np.median(np.diff(trajectory.timestamps))) if n > 1 else 30.0

    def frames():
        for i in range(n):
            yield writer.read_rgb(i), writer.read_depth(i)

    write_flythrough(out / VIDEO_NAME, frames(), fps=fps, max_depth=max_depth)
