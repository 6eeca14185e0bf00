"""How many cores a job can use, and one function run over many items in worker processes (a progress bar,
results in input order)."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import TypeVar

from vinetrain.core.errors import VinetrainError
from vinetrain.core.progress import track

T = TypeVar("T")
R = TypeVar("R")


# Each worker owns one core: nested OpenMP / BLAS / OpenCV threads would only fight over the same cores (on a
# busy machine a mixture fit runs several times slower with them). The variables reach libraries a worker
# loads later; threadpool_limits and setNumThreads cover those it has loaded already.
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
# A worker's own progress bars would draw over the one bar map_ordered shows for all of them.
_WORKER_ENVIRONMENT = {**dict.fromkeys(_THREAD_VARIABLES, "1"), "VINETRAIN_PROGRESS": "0"}


def _single_threaded() -> None:
    import cv2
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)
    threadpool_limits(1)


@contextlib.contextmanager
def _worker_environment() -> Iterator[None]:
    saved = {name: os.environ.get(name) for name in _WORKER_ENVIRONMENT}
    os.environ.update(_WORKER_ENVIRONMENT)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask where the OS has one)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def check_threads(source: str, threads: int | None, allow_oversubscribe: bool = False,
                  hint: str = "fewer, or unset for the runtime's default") -> None:
    """Refuse, before any work, more compute threads than this process has cores: they would take turns on the
    cores and run several times slower than one per core, without a word (`allow_oversubscribe`: asked for)."""
    if threads is not None and threads > usable_cores() and not allow_oversubscribe:
        raise VinetrainError(f"{source}: threads = {threads} is more than the {usable_cores()} cores here, which "
                             f"would share them and run slower; give {hint}")


def _machine_ticks(stat: Path) -> tuple[int, int]:
    """Clock ticks since boot of all cores together: (busy, all)."""
    fields = [int(v) for v in stat.read_text().splitlines()[0].split()[1:9]]  # guest time is inside user already
    return sum(fields) - fields[3] - fields[4], sum(fields)  # idle and iowait are not busy


def _own_ticks(own_stat: Path) -> int:
    """Clock ticks this process's threads have run (user + system)."""
    fields = own_stat.read_text().rsplit(")", 1)[1].split()  # the command name before it may hold spaces
    return int(fields[11]) + int(fields[12])  # proc(5): utime and stime, fields 14 and 15


def _cores_left(busy_ticks: float, all_ticks: float) -> int:
    usable = usable_cores()
    busy_cores = busy_ticks / max(1.0, all_ticks) * (os.cpu_count() or usable)
    return max(1, min(usable, round((os.cpu_count() or usable) - busy_cores)))


def free_cores(window_s: float = 0.5, stat: Path = Path("/proc/stat"),
               sleep: Callable[[float], None] = time.sleep) -> int:
    """The cores other processes leave idle, measured over `window_s` while this process sleeps; at least 1.

    Two PyTorch threads on a 2-core machine whose other core is taken run far slower than one (measured: 1 img/s
    against 17), since each step waits for the thread that shares its core; on a quiet machine two are faster.
    """
    try:
        busy_before, all_before = _machine_ticks(stat)
        sleep(window_s)
        busy_after, all_after = _machine_ticks(stat)
    except (OSError, ValueError, IndexError):  # no /proc (not Linux): take every usable core
        return usable_cores()
    return _cores_left(busy_after - busy_before, all_after - all_before)


class FreeCores:
    """`free_cores` asked again and again by one job (training, before every epoch): the first answer from a
    window while this process sleeps, each later one from the time since the answer before, while this process
    worked, its own ticks left out of the busy ones.

    Two jobs that start an epoch together each sleep through their window while the other sleeps too, both see
    every core idle and both take every core: two pretraining runs on 2 cores did, and an epoch ran at 2.8 img/s
    instead of 16. Measured while working, each sees the core the other holds.
    """

    def __init__(self, window_s: float = 0.5, stat: Path = Path("/proc/stat"),
                 own_stat: Path = Path("/proc/self/stat"), sleep: Callable[[float], None] = time.sleep) -> None:
        self.window_s, self.stat, self.own_stat, self.sleep = window_s, stat, own_stat, sleep
        self._since: tuple[int, int, int] | None = None  # busy, all and own ticks at the last answer

    def _ticks(self) -> tuple[int, int, int] | None:
        try:
            return (*_machine_ticks(self.stat), _own_ticks(self.own_stat))
        except (OSError, ValueError, IndexError):
            return None

    def __call__(self) -> int:
        now = self._ticks()
        if self._since is None or now is None:
            cores = free_cores(self.window_s, self.stat, self.sleep)
            now = self._ticks()
        else:
            (busy_before, all_before, own_before), (busy_after, all_after, own_after) = self._since, now
            others = max(0, (busy_after - busy_before) - (own_after - own_before))
            cores = _cores_left(others, all_after - all_before)
        self._since = now
        return cores


def check_workers(workers: int) -> int:
    """`workers` if it is at least 1, else the number of usable CPU cores (0 means "all")."""
    if workers < 0:
        raise VinetrainError(f"workers must be 0 (all cores) or positive, got {workers}")
    return workers or usable_cores()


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
    with _worker_environment(), pool:
        futures = {pool.submit(func, item): index for index, item in enumerate(items)}
        try:
            for future in track(as_completed(futures), description, total=len(items)):
                results[futures[future]] = future.result()
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    return results  # type: ignore[return-value]

