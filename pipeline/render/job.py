"""The render job: scene file -> RGB-D sequence folder (+ flythrough video), resumable and reproducible.

Used by ``camloop render`` and ``camloop demo``. Everything that can be wrong with the input (options,
scene file, trajectory, resolution, output folder) is checked *before* the output folder is touched, so
bad input leaves nothing behind.

Reproducibility and resume:
- the folder's record ``.camloop-owned`` lists every file the job writes before any is written
  (:mod:`pipeline.jobs.ownership`): ``--overwrite`` deletes exactly those; the job holds the folder's
  lock (:mod:`pipeline.jobs.lock`) from start to end, so a second process is refused;
- every file is written atomically (temporary name, then rename), so a file that exists is complete;
  ``--resume`` removes the temporary files an interrupted write left;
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
frame, by whichever process renders it (normals, and the frame's triangle-index image in a hidden
scratch folder); once every frame is on disk the flow pass computes the flow of each pair of frames
from those images (:mod:`pipeline.render.channels`), before the metadata.
"""
from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.checks import available_cores, check_image_size
from pipeline.errors import CamloopError
from pipeline.formats.channels import channel_files
from pipeline.formats.io import atomic_write_text, read_json_object
from pipeline.formats.nerfstudio import POINT_CLOUD_FILE, sample_surface_points
from pipeline.formats.sequence import (
    DEPTH_DIR,
    DEPTH_GT_DIR,
    DEPTH_RAW_DIR,
    MANIFEST,
    RGB_DIR,
    SequenceWriter,
)
from pipeline.geometry.camera import Intrinsics
from pipeline.geometry.rig import DepthRig
from pipeline.jobs import ownership
from pipeline.jobs.executors import ray_connection
from pipeline.jobs.interrupts import check_interrupt
from pipeline.jobs.lock import check_unlocked
from pipeline.progress import progress_bar
from pipeline.render.capture import (
    CapturePoses,
    FramePoses,
    capture_files,
    check_capture,
    render_frame,
    rolling_block,
    write_row_poses,
)
from pipeline.render.channels import FlowPass, check_channels, frame_channel_images, remove_scratch
from pipeline.render.culling import choose_culling, culling_record
from pipeline.render.exposure import exposure_block
from pipeline.render.frames import local_workers
from pipeline.render.job_record import job_difference, job_record
from pipeline.render.options import RenderOptions
from pipeline.render.renderer import DEFAULT_ZFAR, DEFAULT_ZNEAR, Renderer, camera_paths
from pipeline.render.rig import ALIGNMENT, SensorModel
from pipeline.render.stereo import StereoSequenceWriter, check_stereo, finish_right_flow, right_poses, stereo_images
from pipeline.scene import NOISE_MODELS, HoleFilling, NoiseSpec, Scene, Trajectory, load_scene, trajectory_from_spec
from pipeline.scene.schema_capture import CaptureSpec

JOB_FILE = ".camloop-job.json"
VIDEO_NAME = "flythrough.mp4"
METADATA_FILES = ("rgb.txt", "depth.txt", "groundtruth.txt", "associations.txt", "camera.json", "transforms.json",
                  POINT_CLOUD_FILE, "scene.yaml", MANIFEST)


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
    culling : tuple of str
        Per scene mesh, the faces every camera culls (:mod:`pipeline.render.culling`).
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
    culling: tuple[str, ...] = ()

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
                *, scene: Scene | None = None, check_out: bool = True, **changes: Any) -> tuple[RenderPlan, Scene]:
    """Validate the input and build the plan; touches nothing on disk. Raises CamloopError.

    ``changes`` are :class:`RenderOptions` fields, applied to ``options`` (default: the defaults).
    ``scene`` is the scene file already loaded (a batch loads each once); ``check_out=False`` leaves
    the output folder's state to the caller (a batch sorts its sequences into new, partial and done).
    """
    options, note = _options(options, changes).capped_workers()
    if note:
        print(f"camloop: {note}", file=sys.stderr)
    scene_path = Path(scene_path)
    scene = _load(scene_path, options) if scene is None else scene
    intrinsics = _override_resolution(scene.camera, options.width, options.height)
    trajectory = _trajectory(scene, options, str(scene_path))
    _check_lenses(scene, intrinsics, str(scene_path))
    sensor = _sensor(scene, intrinsics, options.seed)
    channels = options.channels(scene.outputs)
    check_channels(scene, channels, str(scene_path))
    check_stereo(scene, intrinsics, str(scene_path))
    check_capture(scene, channels, str(scene_path))
    job = job_record(scene, options, trajectory, intrinsics)
    out_dir = ownership.output_folder(out_dir)
    check_unlocked(out_dir)
    poses = CapturePoses.plan(trajectory.T_world_cam, trajectory.timestamps, scene.capture, intrinsics.height)
    plan = RenderPlan(scene_path.resolve(), out_dir, options, intrinsics, trajectory, job, sensor=sensor,
                      camera_extra=_with_capture(_camera_extra(scene, sensor), scene.capture, intrinsics.height),
                      channels=channels, capture=scene.capture, poses=poses,
                      culling=_culling(scene, intrinsics, sensor, _drawn_poses(poses, scene.capture), options))
    if check_out:
        _check_out_dir(plan, scene)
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
    with ray_connection(plan.options.ray), ownership.locked_output(plan.out_dir) as out:
        start_sequence(plan, scene)
        writer = _writer(plan)
        n = len(plan.trajectory)
        todo = [i for i in range(n) if not writer.frame_done(i)]
        bar = progress_bar(n, "render", progress, initial=n - len(todo))
        flow = _flow_pass(plan, scene)
        if todo:
            if plan.options.ray is None and local_workers(plan.options, len(todo)) == 1:
                _render_in_process(plan, scene, writer, todo, bar, flow)
            else:
                _render_in_workers(plan, scene, todo, bar)
        bar.close()
        finish_sequence(plan, scene, writer, flow)
    return out


def start_sequence(plan: RenderPlan, scene: Scene) -> None:
    """Check the (locked) folder again -- it may have changed since :func:`plan_render` -- then clear it
    (--overwrite) or its temporary files (--resume) and write the record and the job file."""
    _start_job(plan, _check_out_dir(plan, scene))


def finish_sequence(plan: RenderPlan, scene: Scene, writer: SequenceWriter | None = None,
                    flow: FlowPass | None = None) -> None:
    """Every frame is on disk: compute the flow still missing (from the triangle images, on the cores
    here; the right camera's too), write the row poses of a rolling shutter, the video, the scene's point
    cloud and the metadata (manifest.json last), remove the scratch images, then the job file, which
    marks the sequence finished."""
    writer = _writer(plan) if writer is None else writer
    flow = _flow_pass(plan, scene) if flow is None else flow
    n = len(plan.trajectory)
    threads = min(local_workers(plan.options, n), available_cores())   # Ray's workers are not here
    flow.finish(threads=threads)
    if plan.capture.stereo is not None:
        finish_right_flow(plan.out_dir, plan.channels, plan.intrinsics, plan.trajectory.T_world_cam,
                          plan.capture.stereo, scene, threads=threads)
    write_row_poses(plan.out_dir, plan.trajectory.T_world_cam, plan.trajectory.timestamps, plan.capture,
                    plan.intrinsics.height)
    if plan.options.video:
        _write_video(plan.out_dir, writer, n, plan.trajectory)
    cloud = sample_surface_points([(p, m.T_world_mesh) for m in scene.meshes for p in m.parts],
                                  seed=plan.options.seed)
    writer.finish(plan.trajectory.timestamps, plan.trajectory.T_world_cam, scene_file=plan.scene_path,
                  scene_text=plan.scene_path.read_text(), seed=plan.options.seed, extra=_manifest_extra(plan),
                  point_cloud=cloud)
    remove_scratch(plan.out_dir)
    (plan.out_dir / JOB_FILE).unlink()


def _flow_pass(plan: RenderPlan, scene: Scene) -> FlowPass:
    return FlowPass(plan.out_dir, plan.channels, plan.intrinsics, plan.trajectory.T_world_cam, scene)


def _drawn_poses(poses: CapturePoses, capture: CaptureSpec) -> NDArray[np.float64]:
    """(M, 4, 4) every colour-camera pose the job draws: the frames', the motion-blur sub-frames', the
    rolling-shutter bands' and, with a stereo pair, the right camera at each of them (culling must hold
    for all of them)."""
    drawn = [poses.T_world_cam] + [p.reshape(-1, 4, 4) for p in (poses.sub, poses.bands) if p is not None]
    T = np.concatenate(drawn)
    return np.concatenate([T, right_poses(T, capture.stereo)]) if capture.stereo is not None else T


def _culling(scene: Scene, intrinsics: Intrinsics, sensor: SensorModel | None, T_world_cam: NDArray[np.float64],
             options: RenderOptions) -> tuple[str, ...]:
    """Per scene mesh, the faces the job culls: every back face with ``--cull-back-faces``, else those
    that no camera of the trajectory can see first (:func:`pipeline.render.culling.choose_culling`)."""
    if options.cull_back_faces:
        return ("back",) * len(scene.meshes)
    return choose_culling(scene.world_meshes(), camera_paths(intrinsics, sensor, T_world_cam), DEFAULT_ZNEAR)


def _manifest_extra(plan: RenderPlan) -> dict[str, Any]:
    """manifest.json's record of the renderer (compare's error budget depends on znear/zfar; culling
    reaches every camera, colour and depth) and of the options as given."""
    return {
        "renderer": {"znear": DEFAULT_ZNEAR, "zfar": DEFAULT_ZFAR, **culling_record(plan.culling,
                                                                                    plan.options.cull_back_faces)},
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
    check_image_size(width, height, "--width/--height")
    try:
        return camera.resized(width, height)
    except ValueError as err:
        raise CamloopError(str(err), field="--width/--height") from None


def _load(scene_path: Path, options: RenderOptions) -> Scene:
    """The scene file loaded as the options say; the one way the job, its workers and a batch load it."""
    return load_scene(scene_path, root=options.root, allow_missing_textures=options.allow_missing_textures)


def _trajectory(scene: Scene, options: RenderOptions, file: str) -> Trajectory:
    try:
        trajectory = trajectory_from_spec(scene.trajectory, frames=options.frames, seed=options.seed,
                                          fps=options.fps)
    except CamloopError:
        raise
    except ValueError as err:
        raise CamloopError(str(err), file=file) from None
    if options.fps is not None:
        _check_timestamps(trajectory.timestamps, scene.trajectory.t0, options.fps, None, file)
    else:
        _check_timestamps(trajectory.timestamps, scene.trajectory.t0, scene.trajectory.fps, file, file)
    return trajectory


def _check_timestamps(t: np.ndarray, t0: float, fps: float, fps_file: str | None, file: str) -> None:
    """The timestamps ``t0 + i / fps`` (N,) are finite and strictly increasing as the files write them
    (6 decimals), else an error naming the key to change: the frame rate when the step is too small or
    too large (``--fps`` when ``fps_file`` is None, else the scene's ``trajectory.fps``), else the
    scene's ``trajectory.t0``."""
    fps_key = "--fps" if fps_file is None else "trajectory.fps"
    finite = np.isfinite(t)
    if not finite.all():
        i = int(np.argmin(finite))
        if not math.isfinite(i / fps):
            raise CamloopError(f"must give finite timestamps (frame {i} would be at {t[i]} s), got {fps:g}",
                               file=fps_file, field=fps_key)
        raise CamloopError(f"is too large: frame {i} would be at {t[i]} s, got {t0:g}", file=file,
                           field="trajectory.t0")
    # Microseconds find the candidates; the text the files write decides (it rounds the exact value).
    with np.errstate(over="ignore", invalid="ignore"):
        steps = np.diff(np.round(t * 1e6))
    for i in np.flatnonzero(~(steps > 1)).tolist():   # inf - inf is nan: a candidate too
        if f"{t[i]:.6f}" == f"{t[i + 1]:.6f}":
            both = f"frames {i} and {i + 1} would both be at {t[i]:.9g} s"
            if 1.0 / fps < 1e-6:
                raise CamloopError(f"must be at most 1000000 (timestamps have 6 decimals; {both}), got {fps:g}",
                                   file=fps_file, field=fps_key)
            raise CamloopError(f"is too large for timestamps with 6 decimals ({both}), got {t0:g}", file=file,
                               field="trajectory.t0")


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


def _input_files(plan: RenderPlan, scene: Scene) -> list[Path]:
    """The files the job reads (never deleted by --overwrite): the scene file and those it references."""
    return [plan.scene_path, *getattr(scene, "source_files", ())]


def _check_out_dir(plan: RenderPlan, scene: Scene) -> ownership.Record | None:
    """What the folder holds that the job may touch: None when it is missing or vacant, else its record
    (None for an unfinished job of a camloop without records). CamloopError when the job may not start."""
    out, options = plan.out_dir, plan.options
    if ownership.is_vacant(out):
        return None
    job_file = out / JOB_FILE
    if options.resume:
        record = ownership.read_record(out)
        if record is not None and record.kind != "sequence":
            raise CamloopError(f"is a {ownership.KINDS[record.kind]}, not a camloop sequence; nothing to resume",
                               file=str(out))
        if not job_file.exists():
            if (out / MANIFEST).exists():
                raise CamloopError("is a finished sequence; nothing to resume (use --overwrite to redo it)",
                                   file=str(out))
            if record is not None:
                return record    # stopped before its job file: nothing but the record was written
            raise CamloopError("has no unfinished camloop job to resume", file=str(out))
        previous = read_json_object(job_file, hint="; cannot resume from it, render again with --overwrite")
        difference = job_difference(previous, plan.job)
        if difference is not None:
            raise CamloopError(f"cannot resume: {difference}; resume with the same scene and options, "
                               "or use --overwrite", file=str(out))
        return record
    if options.overwrite:
        return ownership.check_replaceable(out, "sequence", _input_files(plan, scene), _job_files(plan))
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

def _job_files(plan: RenderPlan) -> set[str]:
    """Every file the job writes, relative to the sequence folder (the channels' scratch images too)."""
    folders = [RGB_DIR, DEPTH_DIR]
    if plan.sensor is not None and plan.sensor.measures_extra_depth:
        folders.append(DEPTH_GT_DIR)
    if plan.sensor is not None and plan.sensor.rig is not None:
        folders.append(DEPTH_RAW_DIR)
    n = len(plan.trajectory)
    files = {f"{folder}/{i:06d}.png" for folder in folders for i in range(n)}
    files |= set(channel_files(plan.channels, n, scratch=True))   # the scratch too: a stopped job leaves it
    files |= capture_files(n, plan.channels, plan.capture, scratch=True)   # right/, disparity/, row_poses/
    return files | set(METADATA_FILES) | {JOB_FILE} | ({VIDEO_NAME} if plan.options.video else set())


def _start_job(plan: RenderPlan, record: ownership.Record | None) -> None:
    """Clear the folder (--overwrite) or the temporary files of interrupted writes (--resume), then write
    the record and the job file (the folder exists and is locked)."""
    out, files = plan.out_dir, _job_files(plan)
    if plan.options.overwrite and record is not None:
        ownership.clear(out, record)
    elif plan.options.resume:
        ownership.remove_temp_files(out, ownership.Record("sequence", files | (record.files if record else set())))
    ownership.write_record(out, "sequence", files)
    atomic_write_text(out / JOB_FILE, json.dumps(plan.job, indent=2, sort_keys=True) + "\n")


def _writer(plan: RenderPlan) -> SequenceWriter:
    if plan.capture.stereo is not None:
        return StereoSequenceWriter(plan.out_dir, plan.intrinsics, plan.capture.stereo, depth_rig=plan.depth_rig,
                                    camera_extra=plan.camera_extra, channels=plan.channels)
    return SequenceWriter(plan.out_dir, plan.intrinsics, depth_rig=plan.depth_rig, camera_extra=plan.camera_extra,
                          channels=plan.channels)


def _renderer(plan: RenderPlan, scene: Scene) -> Renderer:
    return Renderer(scene, plan.intrinsics, sensor=plan.sensor, culling=plan.culling, outputs=plan.channels)


def frame_poses(plan: RenderPlan, i: int) -> FramePoses:
    """The poses frame ``i`` is rendered at (its instant, a blurred exposure's sub-frames, a rolling
    shutter's bands): what a worker's task carries."""
    return plan.poses.frame(i) if plan.poses is not None else FramePoses(plan.trajectory.T_world_cam[i])


def _render_frame(renderer: Renderer, plan: RenderPlan, i: int, poses: FramePoses | None = None) -> tuple[tuple,
                                                                                                       dict]:
    """Frame i rendered, as the arguments of ``writer.write_frame`` / ``encode_frame``: ``(args, kwargs)``;
    ``poses`` default :func:`frame_poses` (a worker's plan has no trajectory: its task brings them)."""
    poses = frame_poses(plan, i) if poses is None else poses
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
            check_interrupt()
            args, kwargs = _render_frame(renderer, plan, i)
            pending.append(io_pool.submit(flow.write_frame, writer, *args, **kwargs))
            if len(pending) > 1:
                pending.pop(0).result()
                bar.update(1)
        for future in pending:
            future.result()
            bar.update(1)


def _render_in_workers(plan: RenderPlan, scene: Scene, todo: list[int], bar) -> None:
    """Render the frames ``todo`` on worker processes or Ray actors (:mod:`pipeline.render.frames`)."""
    from pipeline.render.frames import frame_executor, frame_tasks, receive

    writer = _writer(plan)
    with frame_executor(plan.options, len(todo)) as executor:
        for result in executor.run(frame_tasks(executor, 0, plan, scene, todo)):
            check_interrupt()
            receive(writer, result, plan)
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
