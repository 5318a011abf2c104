"""Where episodes run: in this process, a local process pool, or a Dask cluster.

Each executor takes episode specs and yields rows as episodes finish (in any order); the
runner stores them. All of them call the same pure function,
:func:`hexftc.campaign.episode.run_episode`, in a process that imported the same code, so the
rows are the same whichever ran them (``wall_s`` and ``worker`` aside).

- :class:`InProcess` (``--jobs 1``): the main process itself, no pool.
- :class:`LocalPool` (``--jobs N``, default all cores): N persistent worker processes
  (``multiprocessing``, *spawn*: a fork of a process holding numba and threads is unsafe),
  each paying the ~1-2 s of imports and companion warm-up once.
- :class:`DaskExecutor` (``--dask local`` or ``--dask tcp://HOST:PORT``): a
  ``dask.distributed`` ``LocalCluster`` of N single-threaded worker processes, or an existing
  scheduler. Before any episode it checks that every worker runs the same hexftc code as this
  process (a digest of the packages' sources), so a cluster with another version fails with
  one line instead of producing different rows.
"""

from __future__ import annotations

import hashlib
import logging
import os
import signal
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

from hexcore.errors import ConfigError

from .episode import run_episode, worker_init

__all__ = ["InProcess", "LocalPool", "DaskExecutor", "make_executor", "code_digest",
           "default_jobs"]

_PACKAGES = ("hexcore", "hexftc", "sitl_plant", "companion", "mission")


def default_jobs() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@lru_cache(maxsize=1)
def code_digest() -> str:
    """sha256 over the sources (.py) and airframes (.toml) of hexftc's packages, as imported."""
    import importlib

    h = hashlib.sha256()
    for name in _PACKAGES:
        root = Path(importlib.import_module(name).__file__).parent
        for p in sorted(root.rglob("*")):
            if p.suffix in (".py", ".toml") and "__pycache__" not in p.parts:
                h.update(str(p.relative_to(root.parent)).encode())
                h.update(p.read_bytes())
    return h.hexdigest()


class InProcess:
    description = "this process (--jobs 1)"
    workers = 1

    def __init__(self, airframes=(), task=run_episode):
        worker_init(airframes, ignore_sigint=False)
        self._task = task

    def run(self, specs: Iterable) -> Iterator[dict]:
        for s in specs:
            yield self._task(s)

    def close(self) -> None:
        pass

    terminate = close


class LocalPool:
    def __init__(self, jobs: int, airframes=(), task=run_episode):
        import multiprocessing as mp

        self._task = task
        self.workers = jobs
        self.description = f"local process pool, {jobs} workers"
        ctx = mp.get_context("spawn")
        self._pool = ctx.Pool(jobs, initializer=worker_init, initargs=(tuple(airframes), True))

    def run(self, specs: Iterable) -> Iterator[dict]:
        yield from self._pool.imap_unordered(self._task, list(specs), chunksize=1)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool.join()
            self._pool = None

    def terminate(self) -> None:
        """Stop now (Ctrl-C): episodes in flight are lost, none was stored half-done."""
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None


@contextmanager
def _no_sigint():
    """Start child processes with Ctrl-C ignored (they inherit it; Python then installs no
    KeyboardInterrupt handler): a terminal's Ctrl-C reaches the whole process group, and only
    the main process is to act on it (it closes the cluster)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _worker_identity(airframes) -> str:
    worker_init(airframes, ignore_sigint=False)
    return code_digest()


class DaskExecutor:
    def __init__(self, address: str, jobs: int, airframes=(), connect_timeout_s: float = 10.0,
                 task=run_episode):
        self._task = task
        try:
            from distributed import Client, LocalCluster
        except ImportError as e:  # pragma: no cover - a dependency of the package
            raise ConfigError(f"--dask: dask.distributed is not installed ({e})") from None
        self._cluster = None
        if address == "local":
            import dask

            # the workers' statistical profiler samples every thread's stack each 10 ms and
            # costs CPU-bound episodes up to half their speed (benchmarks/campaign.py); the
            # nannies hand this configuration to the worker processes
            with dask.config.set({"distributed.worker.profile.enabled": False}), _no_sigint():
                self._cluster = LocalCluster(n_workers=jobs, threads_per_worker=1,
                                             processes=True, dashboard_address=None,
                                             silence_logs=logging.ERROR, host="127.0.0.1")
            self._client = Client(self._cluster)
            self.description = f"Dask LocalCluster, {jobs} workers"
        else:
            try:
                self._client = Client(address, timeout=f"{connect_timeout_s}s")
            except (OSError, TimeoutError) as e:
                raise ConfigError(f"--dask {address}: no Dask scheduler answered "
                                  f"({type(e).__name__}: {e})") from None
            self.description = f"Dask scheduler {address}"
        info = self._client.scheduler_info()
        self.workers = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        if self.workers == 0:
            self._client.wait_for_workers(1, timeout=connect_timeout_s * 3)
            info = self._client.scheduler_info()
            self.workers = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        self.description += f" ({self.workers} worker threads)"
        mine = code_digest()
        theirs = self._client.run(_worker_identity, tuple(airframes))
        for w, d in theirs.items():
            if d != mine:
                self.close()
                raise ConfigError(f"--dask: worker {w} runs other hexftc code than this process "
                                  f"(sources sha256 {d[:12]} vs {mine[:12]}): install the same "
                                  f"version everywhere")
        self._futures = []

    def run(self, specs: Iterable) -> Iterator[dict]:
        from distributed import as_completed

        specs = list(specs)
        if not specs:
            return
        # one task per episode, keyed by its id (the same episode submitted twice is one task)
        prefix = "hexftc-episode" if self._task is run_episode else self._task.__qualname__
        self._futures = self._client.map(self._task, specs,
                                         key=[f"{prefix}-{s.id}" for s in specs])
        for fut in as_completed(self._futures):
            row = fut.result()
            fut.release()
            yield row
        self._futures = []

    def close(self) -> None:
        if self._futures:
            self._client.cancel(self._futures)
            self._futures = []
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    terminate = close


def make_executor(jobs: int | None, dask: str | None, airframes=(), n_tasks: int | None = None,
                  task=run_episode):
    """The executor for ``--jobs``/``--dask``; local workers are no more than ``n_tasks``.
    ``task`` is what each spec is handed to (a module-level function, so that it pickles):
    the campaign's :func:`~hexftc.campaign.episode.run_episode` by default; seed 003's
    reproduction passes its own (``hexftc.seed003.fly_episode``)."""
    jobs = default_jobs() if jobs is None else jobs
    if n_tasks is not None and dask in (None, "local"):
        jobs = max(1, min(jobs, n_tasks))
    if dask is not None:
        return DaskExecutor(dask, jobs, airframes, task=task)
    if jobs == 1:
        return InProcess(airframes, task=task)
    return LocalPool(jobs, airframes, task=task)
