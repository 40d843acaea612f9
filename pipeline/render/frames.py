"""Frames as units of work: what a worker process or a Ray actor renders, and what it hands back.

A :class:`FrameTask` names one frame of one planned sequence (:class:`pipeline.render.job.RenderPlan`);
it carries the frame's poses and the plan without its trajectory (:func:`worker_plan`: the camera, the
sensor, the options -- a few kB, whatever the sequence's length), so a task is complete on its own: any
worker can take any task, in any order, and a task that is retried (a worker killed, a Ray actor
restarted elsewhere) renders the same bytes again. A worker (:class:`FrameWorker`, one per process)
keeps the renderer of the sequence it rendered last -- tasks come in sequence order, so a worker
switches sequence only at the boundaries.

The worker encodes the PNGs itself (the costly part after rasterising, and it runs in parallel there),
and the files of the frame's ground-truth channels (:mod:`pipeline.render.channels`: normals, the
triangle image the driver's flow pass reads), and either writes them into the sequence folder
(``task.write``: same machine or shared storage) or returns their bytes in :class:`FrameResult` for
the driver to write atomically (:meth:`pipeline.formats.sequence.SequenceWriter.write_encoded`), so a
cluster needs no shared storage.

The scene reaches a worker in one of two ways: loaded from the plan's scene file (a local worker, same
file system), or as the pickled :class:`pipeline.scene.Scene` the driver put into Ray's object store
once (``FrameTask.scene``, an ``ObjectRef``): a node needs neither the scene file nor its meshes.
"""
from __future__ import annotations

import dataclasses
import os
import pickle
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.errors import CamloopError
from pipeline.jobs.executors import Executor, InlineExecutor, LocalExecutor, RayExecutor, available_cores

if TYPE_CHECKING:
    from pipeline.formats.sequence import SequenceWriter
    from pipeline.render.capture import FramePoses
    from pipeline.render.job import RenderPlan
    from pipeline.render.options import RenderOptions
    from pipeline.scene import Scene

__all__ = ["FrameTask", "FrameResult", "FrameWorker", "frame_executor", "frame_tasks", "local_workers",
           "set_render_threads", "init_worker", "init_inline_worker", "close_worker", "render_task", "receive",
           "worker_plan"]


@dataclass(frozen=True)
class FrameTask:
    """One frame to render.

    Attributes
    ----------
    job : int
        Which sequence of the command (0 for ``camloop render``; the item of a batch).
    frame : int
        Frame index in that sequence (it also selects the frame's noise streams).
    poses : FramePoses
        The poses the frame is rendered at (:class:`pipeline.render.capture.FramePoses`: ``T_world_cam``
        of its instant, a blurred exposure's sub-frames, a rolling shutter's row bands).
    plan : RenderPlan
        The sequence's :func:`worker_plan`.
    write : bool
        The worker writes the PNGs into ``plan.out_dir`` itself (True) or returns their bytes (False).
    scene : Any
        None: the worker loads ``plan.scene_path``. Else a Ray ``ObjectRef`` of the pickled Scene.
    """

    job: int
    frame: int
    poses: FramePoses
    plan: RenderPlan
    write: bool = True
    scene: Any = None

    def __repr__(self) -> str:
        return f"frame {self.frame} of {self.plan.out_dir}"


@dataclass(frozen=True)
class FrameResult:
    """A rendered frame: ``files`` are ``(relative path, PNG bytes)`` in write order (colour last), or
    empty when the worker wrote them itself."""

    job: int
    frame: int
    files: tuple[tuple[str, bytes], ...] = ()


def set_render_threads(threads: int) -> None:
    """Before pyrender is imported in a worker: OSMesa, and ``threads`` llvmpipe rasteriser threads.

    A user's own ``LP_NUM_THREADS`` is kept. Workers share the cores, so each gets its share of them
    (llvmpipe would otherwise start one thread per core in every process and they would fight).
    """
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    os.environ.setdefault("LP_NUM_THREADS", str(max(1, int(threads))))


class FrameWorker:
    """Renders :class:`FrameTask` s in one process.

    It keeps the renderer (its GL contexts, textures uploaded, shaders compiled) while the tasks need
    the same one: the next sequence of a batch that differs only in its seed reuses it with the new
    sequence's sensor (the noise seed is read per frame), so a worker loads a scene and sets up its
    contexts once per scene, not once per sequence.
    """

    def __init__(self) -> None:
        self._job: int | None = None
        self._key: tuple | None = None
        self._renderer: Any = None
        self._writer: Any = None

    def render(self, task: FrameTask) -> FrameResult:
        """Render and encode one frame; write it (``task.write``) or return its bytes."""
        if task.job != self._job:
            self._open(task)
        from pipeline.render.job import _render_frame

        args, kwargs = _render_frame(self._renderer, task.plan, task.frame, task.poses)
        files = self._writer.encode_frame(*args, **kwargs)     # a stereo pair's images too (kwargs["stereo"])
        if task.write:
            self._writer.write_encoded(files)
            return FrameResult(task.job, task.frame)
        return FrameResult(task.job, task.frame, tuple(files))

    def _open(self, task: FrameTask) -> None:
        from pipeline.render.job import _renderer, _writer

        plan = task.plan
        key = _renderer_key(task)
        if key == self._key:
            self._renderer.sensor = plan.sensor
        else:
            self.close()
            self._renderer = _renderer(plan, _task_scene(task))
            self._key = key
        self._writer = _writer(plan)
        self._job = task.job

    def close(self) -> None:
        """Release the GL contexts (idempotent)."""
        if self._renderer is not None:
            self._renderer.close()
        self._job, self._key, self._renderer, self._writer = None, None, None, None


def _renderer_key(task: FrameTask) -> tuple:
    """What a renderer is made of: the scene (its file and how it was loaded, or the shared copy), the
    camera, the culling, the sensor but for its noise seed, and the channels."""
    plan = task.plan
    if task.scene is None:
        scene = ("file", str(plan.scene_path), str(plan.options.root),
                 getattr(plan.options, "allow_missing_textures", False))
    else:
        scene = ("shared", task.scene.hex())
    sensor = None if plan.sensor is None else dataclasses.replace(plan.sensor, seed=0)
    # Pickled: the same content gives the same bytes (SensorModel compares by identity, a rig holds arrays).
    return scene, pickle.dumps((plan.intrinsics, plan.culling, sensor, plan.channels))


def _task_scene(task: FrameTask) -> Any:
    if task.scene is None:
        from pipeline.render.job import _load

        return _load(task.plan.scene_path, task.plan.options)
    import ray

    # Unpickled here, not by Ray: Ray would hand out numpy arrays that are read-only views of its
    # object store, and the scene's meshes are ours to use as they are.
    return pickle.loads(ray.get(task.scene))


_WORKER: dict[str, FrameWorker] = {}   # per worker process (set by init_worker)


def init_worker(threads: int) -> None:
    """Initialiser of a worker process (:class:`pipeline.jobs.workers.WorkerPool`)."""
    set_render_threads(threads)
    _WORKER["worker"] = FrameWorker()


def init_inline_worker() -> None:
    """Initialiser when the frames render in the command's own process (its environment left as it is)."""
    _WORKER["worker"] = FrameWorker()


def close_worker() -> None:
    """Release the worker's GL contexts (the command's own process goes on)."""
    worker = _WORKER.pop("worker", None)
    if worker is not None:
        worker.close()


def render_task(task: FrameTask) -> FrameResult:
    """Task function of a worker process: render ``task`` with the process's :class:`FrameWorker`."""
    return _WORKER["worker"].render(task)


# ------------------------------------------------------------------------------------------- the driver

def local_workers(options: RenderOptions, tasks: int) -> int:
    """Worker processes for ``tasks`` frames: ``options.workers`` (None: every core), at most ``tasks``."""
    return max(1, min(options.workers or available_cores(), tasks))


def frame_executor(options: RenderOptions, tasks: int, *, inline: bool = False) -> Executor:
    """Where frames render: Ray actors (``options.ray``) or local processes, the cores shared among them.

    On Ray every actor holds one CPU and renders with one llvmpipe thread; ``options.workers`` actors
    (None: one per CPU of the cluster). Locally ``local_workers`` processes, each with its share of the
    cores as llvmpipe threads (workers x threads = cores); with ``inline``, one worker is this process.
    """
    from pipeline.formats.versions import package_versions

    if options.ray is not None:
        env = {"PYOPENGL_PLATFORM": "osmesa", "LP_NUM_THREADS": "1"}
        return RayExecutor(options.ray, options.workers, init_worker, (1,), render_task, env=env,
                           describe=package_versions)
    workers = local_workers(options, tasks)
    if workers == 1 and inline:
        return InlineExecutor(init_inline_worker, (), render_task, close=close_worker)
    return LocalExecutor(workers, init_worker, (max(1, available_cores() // workers),), render_task)


def frame_tasks(executor: Executor, job: int, plan: RenderPlan, scene: Scene, frames: Iterable[int],
                shared: dict[int, Any] | None = None) -> Iterator[FrameTask]:
    """The tasks of one sequence's ``frames``, for ``executor``: a remote one gets the scene through its
    object store (sent once, with the first task; ``shared`` keeps the handles of the scenes sent, by
    ``id(scene)``, for the next sequence of the same scene) and returns the PNGs' bytes, unless the
    folder is on storage every node shares (``plan.options.shared_storage``: written there, by its
    absolute path); a local one reads the scene file and writes the PNGs itself."""
    shared = {} if shared is None else shared
    from pipeline.render.job import frame_poses

    write = not executor.remote or plan.options.shared_storage
    slim = worker_plan(plan, absolute=executor.remote and write)
    for i in frames:
        handle = None
        if executor.remote:
            if id(scene) not in shared:
                shared[id(scene)] = executor.share(pickle.dumps(scene, protocol=pickle.HIGHEST_PROTOCOL))
            handle = shared[id(scene)]
        yield FrameTask(job, i, frame_poses(plan, i), slim, write=write, scene=handle)


def worker_plan(plan: RenderPlan, absolute: bool = False) -> RenderPlan:
    """The plan as a worker needs it: without the trajectory, the capture poses and the job record (each
    task brings its poses), the folder absolute when a worker elsewhere writes into it."""
    from pipeline.scene import Trajectory

    none = Trajectory(np.empty((0, 4, 4)), np.empty(0))
    return dataclasses.replace(plan, trajectory=none, job={}, poses=None,
                               out_dir=plan.out_dir.resolve() if absolute else plan.out_dir)


def receive(writer: SequenceWriter, result: FrameResult, plan: RenderPlan) -> None:
    """Write a result's PNG bytes into the sequence folder, or check that its worker wrote them there."""
    if result.files:
        writer.write_encoded(list(result.files))
    elif not writer.frame_done(result.frame):
        raise CamloopError(f"frame {result.frame} was written by a Ray worker but is not here; is it the same "
                           "folder on every node? (without --shared-storage the frames come back to this machine)",
                           file=str(plan.out_dir), field="--shared-storage")
