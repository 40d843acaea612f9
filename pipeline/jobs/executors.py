"""Where a job's tasks run: local worker processes or Ray actors, behind one small interface.

An executor is a context manager with :meth:`Executor.run`: it hands the items out in the order given,
keeps a bounded number in flight (so the driver's memory stays bounded however many items there are),
and yields each result as it arrives. A worker is set up once with ``init(*init_args)`` and then runs
``task(item)``; both are module-level functions of camloop (pickled by name).

- :class:`InlineExecutor`: this process, one item at a time (one worker: no process to start).
- :class:`LocalExecutor`: ``workers`` processes on this machine (:class:`pipeline.jobs.workers.WorkerPool`:
  spawned, one item in flight each, stopped with the command).
- :class:`RayExecutor`: one Ray actor per worker on a Ray cluster (``address``: a cluster's address,
  ``auto`` for the one this machine is part of, ``local`` to start one for this command). Each actor holds
  ``cpus_per_worker`` CPUs and gets ``env`` before Python starts; :data:`RAY_IN_FLIGHT` items per actor
  are queued so an actor never waits for the driver. An actor that dies (its process killed, its node lost)
  is restarted by Ray, elsewhere if need be, and the items it held are run again (:data:`RAY_RETRIES`
  times); so a task must be deterministic and leave nothing half done, as camloop's frames are.
  Every actor reports ``describe()`` (the package versions) and must match the driver's, so a mixed
  cluster is refused before any work.

Interrupts (Ctrl-C, SIGTERM) stop both: the local processes are killed, the Ray actors too, and a Ray
cluster started by ``local`` is shut down.
"""
from __future__ import annotations

import logging
import os
import signal
import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from types import TracebackType
from typing import Any

from pipeline.checks import available_cores
from pipeline.errors import CamloopError
from pipeline.jobs.workers import WorkerPool

__all__ = ["Executor", "InlineExecutor", "LocalExecutor", "RayExecutor", "ray_connection", "available_cores",
           "RAY_RETRIES", "RAY_START_SECONDS"]

RAY_RETRIES = 3
"""How many times Ray restarts a dead actor and re-runs the items it held, before the job stops."""
RAY_IN_FLIGHT = 2
"""Items queued on each actor: one renders while the next waits, so no actor waits for the driver."""
RAY_START_SECONDS = 300.0
"""How long the actors may take to start (the cluster may be scaling up) before the job gives up."""
_END = object()


class Executor:
    """The interface: ``with executor: for result in executor.run(items): ...``.

    Attributes
    ----------
    workers : int
        How many items run at once.
    remote : bool
        The workers may be on other machines: they cannot read this machine's files nor write into
        its folders (results carry their data; inputs go through :meth:`share`).
    """

    workers: int = 1
    remote: bool = False

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, kind: type | None, value: BaseException | None, tb: TracebackType | None) -> None:
        return None

    def run(self, items: Iterable[Any]) -> Iterator[Any]:
        """Yield ``task(item)`` for every item, in the order they finish."""
        raise NotImplementedError

    def share(self, data: bytes) -> Any:
        """A handle the workers can read ``data`` through (large, read-only, sent once); None when the
        workers read the job's inputs from disk themselves."""
        return None


class InlineExecutor(Executor):
    """This process: ``init(*init_args)`` once, then ``task(item)`` one item at a time; ``close()`` at the end."""

    def __init__(self, init: Callable, init_args: tuple, task: Callable[[Any], Any],
                 close: Callable[[], None] | None = None) -> None:
        self._spec = (init, init_args, task, close)

    def __enter__(self) -> InlineExecutor:
        init, init_args, _, _ = self._spec
        init(*init_args)
        return self

    def __exit__(self, kind: type | None, value: BaseException | None, tb: TracebackType | None) -> None:
        close = self._spec[3]
        if close is not None:
            close()

    def run(self, items: Iterable[Any]) -> Iterator[Any]:
        task = self._spec[2]
        for item in items:
            yield task(item)


class LocalExecutor(Executor):
    """``workers`` processes on this machine, each set up with ``init(*init_args)``, running ``task``."""

    def __init__(self, workers: int, init: Callable, init_args: tuple, task: Callable[[Any], Any]) -> None:
        self.workers = workers
        self._pool = WorkerPool(workers, init, init_args, task)

    def __enter__(self) -> LocalExecutor:
        self._pool.__enter__()
        return self

    def __exit__(self, kind: type | None, value: BaseException | None, tb: TracebackType | None) -> None:
        self._pool.__exit__(kind, value, tb)

    def run(self, items: Iterable[Any]) -> Iterator[Any]:
        yield from self._pool.run(items)


class CamloopRayWorker:
    """A Ray actor running one kind of task (its process shows as ``ray::CamloopRayWorker``)."""

    def __init__(self, init: Callable, init_args: tuple, task: Callable[[Any], Any],
                 describe: Callable[[], dict] | None) -> None:
        init(*init_args)
        self._task = task
        self._describe = describe

    def info(self) -> dict[str, Any]:
        """The actor's process id, host and ``describe()``."""
        import socket

        return {"pid": os.getpid(), "host": socket.gethostname(),
                "describe": self._describe() if self._describe else None}

    def run(self, item: Any) -> Any:
        return self._task(item)


class RayExecutor(Executor):
    """Ray actors on a cluster, each set up with ``init(*init_args)``, running ``task``.

    Parameters
    ----------
    address : str
        ``local`` (start a cluster for this command, with every core here), ``auto`` (the running
        cluster this machine belongs to) or a cluster address (``HOST:6379``, ``ray://HOST:10001``).
    workers : int or None
        Actors; None: as many as the cluster's CPUs hold (at most that many either way).
    init, init_args, task : as for :class:`LocalExecutor`.
    cpus_per_worker : int
        CPUs each actor holds.
    env : dict
        Environment variables of the actors' processes (set before Python starts in them).
    describe : callable or None
        ``describe() -> dict`` run on the driver and on every actor; any difference is refused.
    """

    remote = True

    def __init__(self, address: str, workers: int | None, init: Callable, init_args: tuple,
                 task: Callable[[Any], Any], *, cpus_per_worker: int = 1, env: dict[str, str] | None = None,
                 describe: Callable[[], dict] | None = None) -> None:
        self._address = address
        self._requested = workers
        self._worker_args = (init, init_args, task, describe)
        self._cpus = cpus_per_worker
        self._env = dict(env or {})
        self._actors: list = []
        self._pending: dict[Any, tuple[int, Any]] = {}   # task ref -> (actor index, item)
        self._started_ray = False
        self.workers = 0
        self.pids: list[int] = []

    # -- life cycle
    def __enter__(self) -> RayExecutor:
        import ray

        try:
            if not ray.is_initialized():
                _connect(ray, self._address)
                self._started_ray = True
            self.workers = self._actor_count(ray)
            self._start_actors(ray)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, kind: type | None, value: BaseException | None, tb: TracebackType | None) -> None:
        import ray

        for ref in self._pending:   # stopped early: what is queued is not to be retried
            try:
                ray.cancel(ref)
            except Exception:
                pass
        self._pending = {}
        for actor in self._actors:
            try:
                ray.kill(actor, no_restart=True)
            except Exception:
                pass   # already gone
        self._actors = []
        if self._started_ray:
            self._started_ray = False
            ray.shutdown()

    def _actor_count(self, ray: Any) -> int:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        fit = cpus // self._cpus
        if fit < 1:
            raise CamloopError(f"the Ray cluster has {cpus} CPUs, fewer than the {self._cpus} one worker needs",
                               field="--ray")
        return fit if self._requested is None else min(self._requested, fit)

    def _start_actors(self, ray: Any) -> None:
        init, init_args, task, describe = self._worker_args
        actor_class = ray.remote(CamloopRayWorker).options(
            num_cpus=self._cpus, max_restarts=RAY_RETRIES, max_task_retries=RAY_RETRIES,
            runtime_env={"env_vars": self._env} if self._env else None)
        self._actors = [actor_class.remote(init, init_args, task, describe) for _ in range(self.workers)]
        try:
            infos = ray.get([a.info.remote() for a in self._actors], timeout=RAY_START_SECONDS)
        except ray.exceptions.GetTimeoutError:
            raise CamloopError(f"the Ray workers did not start within {RAY_START_SECONDS:.0f} s (does the cluster "
                               "have the CPUs it reports?)", field="--ray") from None
        except ray.exceptions.RayError as err:
            raise CamloopError(f"a Ray worker could not start: {_first_line(err)}", field="--ray") from None
        self.pids = [info["pid"] for info in infos]
        if describe is not None:
            here = describe()
            for info in infos:
                if info["describe"] != here:
                    diff = sorted(k for k in set(here) | set(info["describe"])
                                  if here.get(k) != info["describe"].get(k))
                    what = ", ".join(f"{k} {info['describe'].get(k)} there, {here.get(k)} here" for k in diff)
                    raise CamloopError(f"the Ray node {info['host']} has other versions ({what}); set up every "
                                       "node from the same requirements.lock", field="--ray")

    def share(self, data: bytes) -> Any:
        import ray

        return ray.put(data)

    # -- work
    def run(self, items: Iterable[Any]) -> Iterator[Any]:
        import ray

        items = iter(items)
        pending = self._pending

        def submit(k: int) -> None:
            item = next(items, _END)
            if item is not _END:
                pending[self._actors[k].run.remote(item)] = (k, item)

        for _ in range(RAY_IN_FLIGHT):
            for k in range(len(self._actors)):
                submit(k)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                k, item = pending.pop(ref)
                result = _result(ray, ref, item)
                del ref
                submit(k)
                yield result


@contextmanager
def ray_connection(address: str | None) -> Iterator[None]:
    """This process connected to the Ray cluster at ``address`` (one started for ``local``) while the
    context is open, then disconnected (that cluster shut down). Nothing for None, or when the process
    is connected already. A job opens it before it touches its output folder: a cluster that cannot
    be reached is refused with one line, like any other bad input."""
    if address is None:
        yield
        return
    import ray

    if ray.is_initialized():
        yield
        return
    _connect(ray, address)
    try:
        yield
    finally:
        ray.shutdown()


def _connect(ray: Any, address: str) -> None:
    # Quiet: an actor's failure comes back as the exception of its task; Ray's own log lines stay in its logs.
    quiet = {"logging_level": logging.WARNING, "log_to_driver": False}
    # ray.init installs its own SIGTERM handler (it aborts the process); camloop's stays in charge.
    handlers = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        if address == "local":
            ray.init(address="local", num_cpus=available_cores(), include_dashboard=False, **quiet)
        else:
            _check_reachable(ray, address)
            ray.init(address=address, **quiet)
    except (ConnectionError, ValueError, RuntimeError, OSError) as err:
        hint = "start one with `ray start --head`, or use --ray local"
        raise CamloopError(f"cannot connect to a Ray cluster at {address!r} ({_first_line(err)}); {hint}",
                           field="--ray") from None
    finally:
        if threading.current_thread() is threading.main_thread():
            for signum, handler in handlers.items():
                if handler is not None:
                    signal.signal(signum, handler)


def _check_reachable(ray: Any, address: str, seconds: float = 5.0) -> None:
    """OSError unless something answers at the cluster's address: ray.init itself retries a dead
    address for minutes, in code that a Ctrl-C does not reach."""
    import socket

    target = address.removeprefix("ray://")
    if target == "auto":
        try:
            from ray._private.services import canonicalize_bootstrap_address
        except ImportError:
            return   # another Ray: let it find the cluster
        target = canonicalize_bootstrap_address("auto")   # ConnectionError when there is none
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"not HOST:PORT: {address}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=seconds).close()
    except OSError as err:
        raise OSError(f"nothing answers at {host}:{port}: {err.strerror or err}") from None


def _result(ray: Any, ref: Any, item: Any) -> Any:
    """``ray.get(ref)``; a task's CamloopError as it was, a lost actor or object as one line."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as err:
        cause = getattr(err, "cause", None)
        if isinstance(cause, CamloopError):
            raise cause from None
        raise RuntimeError(f"on a Ray worker, working on {item!r}:\n{err}") from None
    except ray.exceptions.RayError as err:
        raise CamloopError(f"a Ray worker was lost {RAY_RETRIES + 1} times working on {item!r} "
                           f"({_first_line(err)}); run again with --resume", field="--ray") from None


def _first_line(err: BaseException) -> str:
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    return lines[0][:200] if lines else type(err).__name__
