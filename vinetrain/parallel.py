"""Run one function over many items in worker processes, with a progress bar and results in input order."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import TypeVar

from vinetrain.errors import VinetrainError
from vinetrain.progress import track

T = TypeVar("T")
R = TypeVar("R")


# Each worker owns one core: nested OpenMP / BLAS / OpenCV threads would only fight over the same cores (on a
# busy machine a mixture fit runs several times slower with them). The variables reach libraries a worker
# loads later; threadpool_limits and setNumThreads cover those it has loaded already.
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _single_threaded() -> None:
    import cv2
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)
    threadpool_limits(1)


@contextlib.contextmanager
def _one_thread_per_worker() -> Iterator[None]:
    saved = {name: os.environ.get(name) for name in _THREAD_VARIABLES}
    os.environ.update(dict.fromkeys(_THREAD_VARIABLES, "1"))
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def check_workers(workers: int) -> int:
    """`workers` if it is at least 1, else the number of usable CPU cores (0 means "all")."""
    if workers < 0:
        raise VinetrainError(f"workers must be 0 (all cores) or positive, got {workers}")
    if workers:
        return workers
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def map_ordered(func: Callable[[T], R], items: Sequence[T], workers: int, description: str) -> list[R]:
    """[func(item) for item in items], over `workers` processes (in this process when 1).

    The first exception raised by any item cancels the items not yet started and is re-raised here.
    `func` must be importable (a module-level function) because workers are spawned, not forked: a fork
    would copy this process's thread pools in whatever state they were in. A script that calls this with
    several workers therefore needs the usual `if __name__ == "__main__":` guard.
    """
    workers = min(check_workers(workers), max(1, len(items)))
    if workers == 1:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(1):
            return [func(item) for item in track(items, description, total=len(items))]
    results: list[R | None] = [None] * len(items)
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_single_threaded)
    with _one_thread_per_worker(), pool:
        futures = {pool.submit(func, item): index for index, item in enumerate(items)}
        try:
            for future in track(as_completed(futures), description, total=len(items)):
                results[futures[future]] = future.result()
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    return results  # type: ignore[return-value]

