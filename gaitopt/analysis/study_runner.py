"""Running a robustness study: serially, on a Dask ``LocalCluster``, or on an existing
Dask cluster (``dask.distributed``).

The loops are built (compiled, or loaded from the compile cache) before the clock starts:
in this process for a serial run, and on every worker by a warm-up for Dask; the compile
cache takes a file lock per library, so concurrent workers build each library once.
Samples go out in batches; each batch walks every controller on its samples.  Rows come
back in sample order whatever the number of workers or the scheduling, and each sample's
randomness is its own (``SeedSequence([seed, index])``), so the rows do not depend on
either.  ``walks_per_second`` is walks over the wall time of the walking alone.
"""
from __future__ import annotations

import contextlib
import logging
import os
import time
import traceback
from dataclasses import dataclass
from typing import Callable, Sequence

from gaitopt.analysis.robustness import LoopRecipe, walk_batch, warm
from gaitopt.control.spec import Sample
from gaitopt.core.errors import SolverError, SpecError

#: Dask settings of a local cluster's workers: no statistical profiler, slow ticks and
#: monitors (each wakes the worker's event loop, which takes the GIL from the walking
#: thread: 9 % more walks per second on two cores).
QUIET_WORKERS = {"distributed.worker.profile.enabled": False,
                 "distributed.admin.tick.interval": "1s",
                 "distributed.admin.system-monitor.interval": "5s",
                 "distributed.worker.memory.monitor-interval": "5s",
                 # Dask sets MALLOC_TRIM_THRESHOLD_=65536 in its workers, so glibc hands the
                 # small arrays of every control period back to the kernel (14 % slower
                 # walks, most of it system time): keep glibc's default
                 "distributed.nanny.pre-spawn-environ": {"OMP_NUM_THREADS": 1,
                                                         "MKL_NUM_THREADS": 1,
                                                         "OPENBLAS_NUM_THREADS": 1}}

#: The environment variable naming a scheduler when ``--scheduler`` is not given.
SCHEDULER_ENV = "GAITOPT_DASK_SCHEDULER"


@dataclass(frozen=True)
class StudyRun:
    """The rows of a study (sample-major, controllers in the given order) and its timing.

    Attributes:
        rows: one per sample × controller.
        workers: the worker processes that walked.
        executor: ``serial``, ``local-cluster`` or the scheduler's address.
        wall_time_s: the walking's wall time (cluster start and compilation excluded).
        setup_time_s: building the loops and starting the cluster.
        eta: each controller's switching gains as designed [N m] (None for CTC).
    """

    rows: list
    workers: int
    executor: str
    wall_time_s: float
    setup_time_s: float
    eta: dict

    @property
    def walks_per_second(self) -> float:
        return len(self.rows) / self.wall_time_s if self.wall_time_s > 0 else float("inf")


def dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def _batches(samples: Sequence[Sample], size: int) -> list[list[Sample]]:
    return [list(samples[i:i + size]) for i in range(0, len(samples), size)]


def run_serial(recipes: Sequence[LoopRecipe], samples: Sequence[Sample], steps: int,
               batch: int, progress: Callable[[int, int], None] | None = None) -> StudyRun:
    """In this process, one batch after another."""
    t0 = time.perf_counter()
    eta = warm(recipes)
    t1 = time.perf_counter()
    rows: list = []
    total = len(samples) * len(recipes)
    for b in _batches(samples, batch):
        rows.extend(walk_batch(recipes, b, steps))
        if progress:
            progress(len(rows), total)
    return StudyRun(rows, 1, "serial", time.perf_counter() - t1, t1 - t0, eta)


def _client(workers: int, scheduler: str | None):
    """A Dask client on a new LocalCluster or on ``scheduler``; SpecError when the
    scheduler cannot be reached."""
    import logging

    import dask
    from distributed import Client, LocalCluster
    if not logging.getLogger().isEnabledFor(logging.DEBUG):      # quiet unless --verbose:
        for name in ("distributed", "dask"):    # task errors reach us through results
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    if scheduler:
        try:
            with dask.config.set({"distributed.comm.timeouts.connect": "5s"}):
                return Client(scheduler, timeout="5s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise SpecError(f"cannot reach the Dask scheduler at {scheduler} ({exc}); start "
                            "one with `dask scheduler` and workers with `dask worker "
                            f"{scheduler}`, or leave out --scheduler (and "
                            f"${SCHEDULER_ENV}) for a local cluster",
                            key="--scheduler") from None
    # workers start with SIGINT ignored (a Python child keeps an ignored SIGINT): Ctrl-C in a
    # terminal reaches the whole process group, and only this process should act on it
    try:
        with dask.config.set(QUIET_WORKERS), _no_interrupts():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=40)
    except (RuntimeError, OSError, TimeoutError) as exc:   # a worker that cannot start
        raise SolverError(f"could not start a local Dask cluster of {workers} worker "
                          f"processes ({exc}); run serially with --workers 1") from None
    return Client(cluster), cluster


def _is_sync_cancel_bug(record: logging.LogRecord) -> bool:
    """Whether a log record is distributed's ``sync()`` failing to cancel a call that had
    not started: a Ctrl-C in the instant before it assigns ``future`` makes its ``cancel``
    callback raise NameError (distributed 2026.11, ``distributed/utils.py``), which
    tornado logs with a traceback.  Nothing was running, so nothing is lost."""
    exc = record.exc_info[1] if record.exc_info else None
    return (isinstance(exc, NameError) and "'future'" in str(exc)
            and exc.__traceback__ is not None
            and any(f.filename.endswith(("distributed/utils.py", "distributed\\utils.py"))
                    for f in traceback.extract_tb(exc.__traceback__)))


class _SyncCancelBugFilter(logging.Filter):
    """Drops :func:`_is_sync_cancel_bug` records from tornado's callback log: a Ctrl-C must
    end a study with one line, not an upstream traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not _is_sync_cancel_bug(record)


def _quiet_sync_cancel_bug() -> None:
    log = logging.getLogger("tornado.application")
    if not any(isinstance(f, _SyncCancelBugFilter) for f in log.filters):
        log.addFilter(_SyncCancelBugFilter())


def run_dask(recipes: Sequence[LoopRecipe], samples: Sequence[Sample], steps: int,
             batch: int, workers: int, scheduler: str | None = None,
             progress: Callable[[int, int], None] | None = None) -> StudyRun:
    """On Dask: a LocalCluster of ``workers`` processes (one thread each), or the cluster
    at ``scheduler``.  Ctrl-C cancels the outstanding batches and closes the cluster."""
    from distributed import as_completed
    t0 = time.perf_counter()
    _quiet_sync_cancel_bug()
    client, cluster = _client(workers, scheduler)
    futures = []
    try:
        n_workers = len(client.scheduler_info()["workers"])
        if n_workers == 0:
            client.wait_for_workers(1, timeout=60)
            n_workers = len(client.scheduler_info()["workers"])
        eta = next(iter(client.run(warm, list(recipes)).values()))   # each worker builds once
        t1 = time.perf_counter()
        [rec] = client.scatter([list(recipes)], broadcast=True)
        batches = _batches(samples, batch)
        results: list = [None] * len(batches)
        order: dict = {}

        def submit(i: int):
            fut = client.submit(walk_batch, rec, batches[i], steps, pure=False)
            order[fut.key] = i
            futures.append(fut)
            return fut

        # a bounded window of batches in flight: memory and Ctrl-C stay cheap for any size
        window = min(len(batches), 4 * n_workers)
        pending = as_completed([submit(i) for i in range(window)])
        done, total, nxt = 0, len(samples) * len(recipes), window
        for fut in pending:
            rows = fut.result()
            results[order.pop(fut.key)] = rows
            futures.remove(fut)
            if nxt < len(batches):
                pending.add(submit(nxt))
                nxt += 1
            done += len(rows)
            if progress:
                progress(done, total)
        wall = time.perf_counter() - t1
    except BaseException:
        with _no_interrupts():                # a second Ctrl-C must not break the clean-up
            if futures:
                client.cancel(futures)
            _close(client, cluster)
        raise
    _close(client, cluster)
    rows = [r for part in results for r in part]
    return StudyRun(rows, n_workers, scheduler or "local-cluster", wall, t1 - t0, eta)


def _close(client, cluster) -> None:
    client.close()
    if cluster is not None:
        cluster.close()


@contextlib.contextmanager
def _no_interrupts():
    """SIGINT ignored inside (main thread only; elsewhere a no-op)."""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def run_study(recipes: Sequence[LoopRecipe], samples: Sequence[Sample], steps: int, *,
              batch: int = 50, workers: int | None = None, scheduler: str | None = None,
              progress: Callable[[int, int], None] | None = None) -> StudyRun:
    """The study on the executor asked for: ``scheduler`` (or $GAITOPT_DASK_SCHEDULER) →
    that cluster; ``workers == 1`` → serial; otherwise a LocalCluster of ``workers``
    processes (default: one per core), or serial without dask installed (with workers
    unset)."""
    scheduler = scheduler or os.environ.get(SCHEDULER_ENV) or None
    if scheduler is None and workers == 1:
        return run_serial(recipes, samples, steps, batch, progress)
    if not dask_available():
        if scheduler is not None or workers is not None:
            raise SpecError("needs dask.distributed, which is not installed: pip install "
                            "'gaitopt[dask]' (or use --workers 1)",
                            key="--scheduler" if scheduler else "--workers")
        return run_serial(recipes, samples, steps, batch, progress)
    workers = workers or os.cpu_count() or 1
    return run_dask(recipes, samples, steps, batch, workers, scheduler, progress)
