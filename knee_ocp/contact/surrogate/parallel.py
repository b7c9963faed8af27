"""Evaluating a design's samples in parallel into a :class:`SampleStore`.

The parent process maps the design's inputs to mesh poses, cuts them into batches, skips the batches
the store already holds, and writes each finished batch as one chunk the moment it comes back. The
workers only evaluate the elastic foundation; the problem (mesh arrays, material) travels to them once.

- ``scheduler=None``: a local pool of ``workers`` spawned processes (default: the CPU count); a worker
  that dies takes its pool down, so the pool is started again (``max_restarts`` times) on the batches
  still missing. ``workers=0`` evaluates in this process.
- ``scheduler="tcp://host:port"`` (or a ``distributed.Client``): a Dask cluster; Dask itself
  reschedules the batches of a worker that dies. The workers need knee_ocp installed, not the files.

Stopping a run at any point loses at most the batches in flight; calling :func:`sample` again with the
same design computes only what is missing.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import time
from dataclasses import dataclass


from knee_ocp.contact.surrogate.problem import evaluate_poses
from knee_ocp.contact.surrogate.sampling import Design
from knee_ocp.contact.surrogate.store import SampleStore
from knee_ocp.errors import InputError

__all__ = ["sample", "SampleRun"]

_WORKER_PROBLEM = None


@dataclass
class SampleRun:
    """What one :func:`sample` call did: ``plan`` number, batches ``n_batches`` in the plan, of which
    ``n_computed`` computed now and ``n_skipped`` found in the store; ``n_restarts`` pool restarts;
    ``seconds`` wall time; ``backend``."""

    plan: int
    n_batches: int
    n_computed: int
    n_skipped: int
    n_restarts: int
    seconds: float
    backend: str


def _init_worker(problem) -> None:
    global _WORKER_PROBLEM
    _WORKER_PROBLEM = problem
    problem.foundation()


def _evaluate_local(poses):
    return evaluate_poses(_WORKER_PROBLEM, poses)


def _evaluate_with(problem, poses):
    return evaluate_poses(problem, poses)


def sample(problem, store: SampleStore, design: Design, batch_size: int = 50, scheduler=None,
           workers: int | None = None, max_restarts: int = 3, progress=None) -> SampleRun:
    """Evaluate the elastic foundation on every point of ``design`` not in ``store`` yet.

    Parameters
    ----------
    problem : ContactProblem; store : SampleStore bound to it; design : Design (inputs (n, 6))
    batch_size : samples per batch (one chunk file each)
    scheduler : None (local processes), a Dask scheduler address "tcp://host:port" or a distributed.Client
    workers : local pool size (None: CPU count; 0: in this process)
    progress : optional callable(n_done_batches, n_batches)
    """
    if batch_size < 1:
        raise InputError(f"batch size must be positive, got {batch_size}")
    start = time.perf_counter()
    plan = store.add_plan(design)
    todo = store.missing(plan, batch_size)
    n_batches = -(-design.n // batch_size)
    n_skipped = n_batches - len(todo)
    poses = {b: problem.poses(design.inputs[b[0]:b[1]]) for b in todo}
    done = [n_skipped]

    def finished(batch, result):
        store.write_chunk(plan, batch[0], design.inputs[batch[0]:batch[1]], poses[batch], result)
        done[0] += 1
        if progress is not None:
            progress(done[0], n_batches)

    restarts = 0
    if not todo:
        backend = "none"
    elif scheduler is not None:
        backend = "dask"
        _run_dask(problem, todo, poses, scheduler, finished)
    elif workers == 0:
        backend = "serial"
        for b in todo:
            finished(b, evaluate_poses(problem, poses[b]))
    else:
        n_workers = workers or os.cpu_count() or 1
        backend = f"processes({n_workers})"
        remaining = list(todo)
        while remaining:
            try:
                _run_pool(problem, remaining, poses, n_workers, finished)
                remaining = []
            except concurrent.futures.process.BrokenProcessPool:
                remaining = store.missing(plan, batch_size)
                restarts += 1
                if restarts > max_restarts:
                    raise InputError(f"the worker processes died {restarts} times; {len(remaining)} batches "
                                     f"of {n_batches} are still missing",
                                     fix="run the same command again to resume (check memory and the "
                                         "meshes)") from None
    return SampleRun(plan, n_batches, len(todo), n_skipped, restarts, time.perf_counter() - start, backend)


def _run_pool(problem, batches, poses, n_workers, finished) -> None:
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=_init_worker,
                                                initargs=(problem,)) as pool:
        futures = {pool.submit(_evaluate_local, poses[b]): b for b in batches}
        for fut in concurrent.futures.as_completed(futures):
            finished(futures[fut], fut.result())


def _run_dask(problem, batches, poses, scheduler, finished) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError("--scheduler needs Dask", fix="pip install 'dask[distributed]'") from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout=30) if own else scheduler
    except OSError as exc:
        raise InputError(f"cannot reach the Dask scheduler {scheduler!r} ({exc})",
                         fix="start one (dask scheduler) and give its tcp://host:port") from None
    try:
        shared = client.scatter(problem, broadcast=True)
        futures = {client.submit(_evaluate_with, shared, poses[b], pure=False, retries=3): b for b in batches}
        for fut in as_completed(list(futures)):
            finished(futures[fut], fut.result())
    finally:
        if own:
            client.close()
