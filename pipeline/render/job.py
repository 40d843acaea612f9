"""The render job: scene file -> RGB-D sequence folder (+ flythrough video), resumable and reproducible.

Used by ``camloop render`` and ``camloop demo``. Everything that can be wrong with the input (scene file,
trajectory, resolution, output folder) is checked *before* the output folder is touched, so bad input
leaves nothing behind.

Reproducibility and resume:
- every file is written atomically (temporary name, then rename), so a file that exists is complete;
- a job file ``.camloop-job.json`` records what is being rendered (scene bytes, overrides, seed); ``--resume``
  refuses to continue a different job, skips the frames whose PNGs exist and renders the rest;
- the metadata (TUM lists, camera.json, transforms.json, manifest.json) and the video are written only at
  the end, from the trajectory and the PNGs on disk; the job file is removed last. So a run that was killed
  and resumed ends byte-identical to one that never stopped.

The sensor (pipeline.render.rig.SensorRenderer) takes over when the scene asks for more than a pinhole camera:
camera distortion (render wider, resample), a ``depth_sensor`` (depth rendered from its own pose
``T_world_cam @ T_color_depth`` and intrinsics, written to depth_raw/, aligned into colour for depth/),
``noise`` (seeded per frame from ``(seed, frame index)``, so resumed and parallel runs match). Then
depth_gt/ holds the exact depth of the colour camera. A plain scene takes the plain path, unchanged.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from pipeline.errors import CamloopError
from pipeline.formats.io import atomic_write_text
from pipeline.formats.sequence import SequenceWriter
from pipeline.geometry.camera import Intrinsics
from pipeline.progress import progress_bar
from pipeline.render.renderer import DEFAULT_ZFAR, DEFAULT_ZNEAR
from pipeline.scene import NOISE_MODELS, Scene, Trajectory, load_scene, trajectory_from_spec

JOB_FILE = ".camloop-job.json"
VIDEO_NAME = "flythrough.mp4"
MAX_PIXELS = 8192 * 8192


@dataclass(frozen=True)
class RenderPlan:
    """Everything a render job needs, validated; cheap to pickle to worker processes."""

    scene_path: Path
    root: Path | None
    out_dir: Path
    intrinsics: Intrinsics
    trajectory: Trajectory
    seed: int
    video: bool
    job: dict
    sensor: bool = False
    depth_sensor: Intrinsics | None = None
    camera_extra: dict | None = None
    cull_back_faces: bool = False


def plan_render(scene_path, out_dir, *, frames=None, fps=None, width=None, height=None, seed=0,
                video=True, overwrite=False, resume=False, root=None,
                cull_back_faces=False) -> tuple[RenderPlan, Scene]:
    """Validate the input and build the plan; touches nothing on disk. Raises CamloopError."""
    scene_path = Path(scene_path)
    scene = load_scene(scene_path, root=root)
    intrinsics = _override_resolution(scene.camera, width, height)
    if frames is not None and not (1 <= int(frames) <= 100_000):
        raise CamloopError(f"must be between 1 and 100000, got {frames}", field="--frames")
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise CamloopError(f"must be > 0, got {fps}", field="--fps")
    try:
        trajectory = trajectory_from_spec(scene.trajectory, frames=frames, seed=seed, fps=fps)
    except CamloopError:
        raise
    except ValueError as err:
        raise CamloopError(str(err), file=scene_path.name) from None

    sensor, camera_extra = _sensor_plan(scene, intrinsics, int(seed), scene_path.name)

    out_dir = Path(out_dir)
    job = {
        "scene_sha256": hashlib.sha256(scene_path.read_bytes()).hexdigest(),
        "frames": len(trajectory),
        "fps": fps,
        "width": intrinsics.width,
        "height": intrinsics.height,
        "seed": int(seed),
        "video": bool(video),
        "cull_back_faces": bool(cull_back_faces),
    }
    _check_out_dir(out_dir, job, overwrite=overwrite, resume=resume)
    plan = RenderPlan(scene_path.resolve(), Path(root).resolve() if root else None, out_dir, intrinsics,
                      trajectory, int(seed), bool(video), job, sensor=sensor,
                      depth_sensor=scene.depth_rig.depth if scene.depth_rig else None,
                      camera_extra=camera_extra, cull_back_faces=bool(cull_back_faces))
    return plan, scene


def _sensor_plan(scene: Scene, intrinsics: Intrinsics, seed: int, file: str) -> tuple[bool, dict | None]:
    """Whether the sensor path is needed, and the camera.json blocks that describe it.

    Checks here, before anything is written, that each distorted camera can be resampled (its
    undistorted footprint fits a render).
    """
    from pipeline.render.lens import render_intrinsics

    ds, noise_on = scene.depth_rig, scene.noise.enabled
    for key, intr in (("camera", intrinsics), ("depth_sensor", ds.depth if ds else None)):
        if intr is not None and intr.distortion is not None:
            try:
                render_intrinsics(intr)
            except CamloopError as err:
                raise CamloopError(err.message, file=file, field=f"{key}.{err.field}") from None
            except ValueError as err:
                raise CamloopError(str(err), file=file, field=key) from None
    sensor = intrinsics.distortion is not None or ds is not None or noise_on
    if ds is None and not noise_on:
        return sensor, None
    extra: dict = {"depth_gt_dir": "depth_gt"}
    if ds is not None:
        block = ds.depth.to_dict()
        hole_filling = scene.depth_sensor.hole_filling
        block.update({
            "K": (ds.depth.K + 0.0).tolist(),
            "T_color_depth": (np.asarray(ds.T_color_depth) + 0.0).tolist(),
            "depth_raw_dir": "depth_raw",
            "preset": scene.depth_sensor.preset,
            "hole_filling": None if hole_filling is None else asdict(hole_filling),
            "alignment": "depth pixels back-projected (depth intrinsics), moved by T_color_depth, projected "
                         "(colour intrinsics), surfel-splatted (each colour pixel takes the depth pixel whose "
                         "plane its ray meets inside that pixel), z-buffered (nearest surface wins); pixels no "
                         "depth pixel reaches are 0 (pipeline.render.rig.align_depth_to_color)",
        })
        extra["depth_sensor"] = block
    if noise_on:
        noise, models = scene.noise, scene.noise.models()
        extra["noise"] = {
            "seed": seed if noise.seed is None else int(noise.seed),
            "preset": noise.preset,
            "models": {name: asdict(params) for name, params in models.items()},
            "order": list(models),
            "random_streams": "numpy.random.default_rng([seed, frame, k]), k = 1 + index in ("
                              + ", ".join(NOISE_MODELS) + ")",
        }
    extra["depth_contents"] = (
        ("depth/: the depth sensor's measurement aligned to rgb" if ds is not None else
         "depth/: the colour camera's depth") + (" with noise" if noise_on else "")
        + "; depth_gt/: the exact depth of the colour camera"
        + (("; depth_raw/: the depth sensor's own image" + (" with noise" if noise_on else "")) if ds else ""))
    return sensor, extra


def render_sequence(scene_path, out_dir, *, frames=None, fps=None, width=None, height=None, seed=0,
                    video=True, workers=1, overwrite=False, resume=False, root=None,
                    progress=False, cull_back_faces=False) -> Path:
    """Render a scene's trajectory into a sequence folder (CONVENTIONS.md layout). Returns out_dir.

    Parameters
    ----------
    scene_path : path of the YAML scene file.
    out_dir : the sequence folder; refused when non-empty unless ``overwrite`` or ``resume``.
    frames, fps : override the trajectory's frame count and frame rate.
    width, height : override the resolution; intrinsics are rescaled exactly (one given: aspect kept).
    seed : seeds the random pose samplers (same seed -> same bytes).
    workers : number of render processes (one OSMesa context each).
    cull_back_faces : cull back faces like stock OpenGL (faster; exact for closed meshes seen from
        outside) instead of drawing two-sided surfaces as ``camloop compare`` ray-casts them.
    """
    if int(workers) < 1:
        raise CamloopError(f"must be >= 1, got {workers}", field="--workers")
    plan, scene = plan_render(scene_path, out_dir, frames=frames, fps=fps, width=width, height=height,
                              seed=seed, video=video, overwrite=overwrite, resume=resume, root=root,
                              cull_back_faces=cull_back_faces)
    out = plan.out_dir
    if overwrite and out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / JOB_FILE, json.dumps(plan.job, indent=2, sort_keys=True) + "\n")

    writer = _writer(plan)
    todo = [i for i in range(len(plan.trajectory)) if not writer.frame_done(i)]
    bar = progress_bar(len(plan.trajectory), "render", progress, initial=len(plan.trajectory) - len(todo))
    if todo:
        if int(workers) == 1:
            _render_in_process(plan, scene, writer, todo, bar)
        else:
            _render_in_workers(plan, todo, int(workers), bar)
    bar.close()

    # What the depth buffer was made with: compare's error budget depends on znear/zfar.
    extra = {"renderer": {"znear": DEFAULT_ZNEAR, "zfar": DEFAULT_ZFAR,
                          "back_faces": "culled" if plan.cull_back_faces else "drawn"}}
    if plan.video:
        _write_video(out, writer, len(plan.trajectory), plan.trajectory)
    writer.finish(plan.trajectory.timestamps, plan.trajectory.T_world_cam, scene_file=plan.scene_path,
                  scene_text=plan.scene_path.read_text(), seed=plan.seed, extra=extra or None)
    (out / JOB_FILE).unlink()
    return out


# --------------------------------------------------------------------------------------------- checks

def _override_resolution(camera: Intrinsics, width, height) -> Intrinsics:
    if width is None and height is None:
        return camera
    for name, value in (("--width", width), ("--height", height)):
        if value is not None and not (1 <= int(value) <= 16384):
            raise CamloopError(f"must be between 1 and 16384, got {value}", field=name)
    if width is None:
        width = round(camera.width * int(height) / camera.height)
    if height is None:
        height = round(camera.height * int(width) / camera.width)
    if int(width) * int(height) > MAX_PIXELS:
        raise CamloopError(f"{width}x{height} is more than {MAX_PIXELS} pixels", field="--width/--height")
    try:
        return camera.resized(int(width), int(height))
    except ValueError as err:
        raise CamloopError(str(err), field="--width/--height") from None


def _check_out_dir(out: Path, job: dict, *, overwrite: bool, resume: bool) -> None:
    if overwrite and resume:
        raise CamloopError("choose one of --overwrite and --resume", field="--resume")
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


# -------------------------------------------------------------------------------------------- rendering

def _writer(plan: RenderPlan) -> SequenceWriter:
    return SequenceWriter(plan.out_dir, plan.intrinsics, depth_sensor=plan.depth_sensor,
                          camera_extra=plan.camera_extra)


class _FrameMaker:
    """Renders frame i of a plan: the plain Renderer for a pinhole camera without depth sensor or
    noise (the default output, unchanged), else the RGB-D sensor of pipeline.render.rig."""

    def __init__(self, plan: RenderPlan, scene: Scene):
        self.plan = plan
        self._sensor = self._renderer = None
        if plan.sensor:
            from pipeline.render.rig import SensorRenderer

            self._sensor = SensorRenderer(scene, plan.intrinsics, seed=plan.seed)
        else:
            from pipeline.render.renderer import Renderer

            self._renderer = Renderer(scene, plan.intrinsics, cull_back_faces=plan.cull_back_faces)

    def render(self, i: int) -> tuple[tuple, dict]:
        """The arguments of ``SequenceWriter.write_frame`` for frame i: ``(args, kwargs)``."""
        T_world_cam = self.plan.trajectory.T_world_cam[i]
        if self._renderer is not None:
            result = self._renderer.render(T_world_cam)
            return (i, result.color, result.depth), {}
        frame = self._sensor.render(T_world_cam, i)
        kwargs = {"depth_gt": frame.depth_gt, "depth_raw": frame.depth_raw} if self._sensor.writes_extra_depth else {}
        return (i, frame.color, frame.depth), kwargs

    def close(self) -> None:
        (self._renderer or self._sensor).close()


def _render_in_process(plan: RenderPlan, scene: Scene, writer: SequenceWriter, todo, bar) -> None:
    from concurrent.futures import ThreadPoolExecutor

    # PNG encoding (zlib in OpenCV) releases the GIL: encode frame i on a thread while frame i + 1
    # renders. At most two frames are in flight, so memory stays bounded.
    pending = []
    maker = _FrameMaker(plan, scene)
    try:
        with ThreadPoolExecutor(max_workers=1) as io_pool:
            for i in todo:
                args, kwargs = maker.render(i)
                pending.append(io_pool.submit(writer.write_frame, *args, **kwargs))
                if len(pending) > 1:
                    pending.pop(0).result()
                    bar.update(1)
            for future in pending:
                future.result()
                bar.update(1)
    finally:
        maker.close()


_WORKER: dict = {}


def _worker_init(plan: RenderPlan) -> None:
    # Each worker process owns one OSMesa context; pyrender is imported here, never in the parent.
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    # One rasteriser thread per worker: the workers themselves are the parallelism (llvmpipe would
    # otherwise start one thread per core in every process and they would fight over the cores).
    os.environ.setdefault("LP_NUM_THREADS", "1")

    scene = load_scene(plan.scene_path, root=plan.root)
    _WORKER["maker"] = _FrameMaker(plan, scene)
    _WORKER["writer"] = _writer(plan)


def _worker_render(i: int) -> int:
    args, kwargs = _WORKER["maker"].render(i)
    _WORKER["writer"].write_frame(*args, **kwargs)
    return i


def _render_in_workers(plan: RenderPlan, todo, workers: int, bar) -> None:
    import multiprocessing

    # spawn, not fork: a forked GL context is undefined behaviour.
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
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
