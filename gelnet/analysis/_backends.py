"""Frame backends of multi-frame analyses: serial, processes (:class:`FramePool`) and dask.

:func:`map_frames` applies a picklable per-frame *worker* ``worker(frame, context, index) -> result``
(``index`` is the frame's index in the source) to the selected frames of a
:class:`~gelnet.analysis.base.FrameSource`, and returns the results in the order of the selection:

- ``backend="serial"``: in this process, one frame at a time;
- ``backend="processes"``: in a fresh :class:`FramePool` of ``n_jobs`` worker
  processes (fork-server start method, spawn where there is none), closed afterwards;
  ``backend=FramePool(...)``: on that pool's warm workers, across many analyses. The
  context is pickled once to a temporary file that each worker loads once. A source
  that is a file (a path, or a Trajectory opened from a path by gelnet's GSD reader,
  whose options are known) is opened by each worker, which keeps it open between
  tasks; in-memory sources send the frames themselves, chunk by chunk;
- ``backend="dask"``: one ``dask.delayed`` task per chunk of frames, computed with
  ``dask.compute`` (the active distributed Client if there is one, else dask's
  default scheduler, or ``dask_scheduler=``). dask is optional
  (``pip install 'gelnet[dask]'``) and imported only here.

A tqdm progress bar is shown with ``progress=True`` (updated per chunk in the parallel backends).
:class:`gelnet.analysis.FrameAnalysis` is the way in for analyses; this module is its engine room.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from .._validation import check_choice, check_int
from ..errors import InvalidInputError
from ..lib.optional import require
from ..frame import Frame

if TYPE_CHECKING:  # annotations only (base imports this module)
    from .base import FrameSource

__all__ = ["FramePool", "map_frames", "BACKENDS", "LAST_RUN"]

BACKENDS = ("serial", "processes", "dask")

# ---------------------------------------------------------------------- execution
#
# Process backend, in numbers (docs/yielding.md, "Process backend"): a worker costs ~0.1 s of CPU to start
# (python + numpy + gelnet) plus ~0.4 s the first time it runs a numba kernel (numba import and LLVM set-up, even
# with the kernel in the disk cache); a 16k-particle frame costs 3-8 ms. So: workers start from a fork server that
# has gelnet imported (no per-worker imports; workers leave with os._exit, no slow interpreter teardown); the
# per-analysis context is written once to a temporary pickle file that each worker loads once (not in the process
# start-up arguments: a large payload there makes the parent's pipe write wait for each child's imports, one child
# after the other); each worker keeps its file open across tasks; and a FramePool keeps warm workers for many
# analyses.

_WORKER_STATE: dict = {}


def _limit_threads(threads):
    """Keep numba's and BLAS's own threads from oversubscribing the cores (one process per core)."""
    if threads is None:
        return
    import sys

    if "numba" in sys.modules:  # forked from a warm fork server, or numba imported by the caller's main module
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    else:
        # read by numba at import: setting the variable does not start numba's threading layer
        cur = os.environ.get("NUMBA_NUM_THREADS")
        if cur is None or not cur.isdigit() or int(cur) > threads:
            os.environ["NUMBA_NUM_THREADS"] = str(threads)
    try:
        from threadpoolctl import threadpool_limits

        _WORKER_STATE["limits"] = threadpool_limits(threads)
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        pass


def _tune_malloc() -> None:
    """Keep freed memory in the worker's heap (glibc): no page faults on each frame's large temporaries.

    With glibc's defaults, arrays above the (adaptive) mmap threshold are mapped and unmapped, and the heap top is
    returned to the system past the trim threshold, so every frame faults its ~MB-sized numpy temporaries in again
    (measured: ~30 % of bond survival's CPU is such system time). Workers are gelnet's own processes, so they raise
    both thresholds (32 MiB / 256 MiB); the caller's process is left alone (set ``MALLOC_MMAP_THRESHOLD_`` and
    ``MALLOC_TRIM_THRESHOLD_`` in the environment for the same effect there). Skipped when those are set, and
    off glibc.
    """
    import sys

    if not sys.platform.startswith("linux") or "MALLOC_MMAP_THRESHOLD_" in os.environ or "MALLOC_TRIM_THRESHOLD_" in os.environ:
        return
    try:
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        return
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
    mallopt(M_MMAP_THRESHOLD, 32 << 20)
    mallopt(M_TRIM_THRESHOLD, 256 << 20)


def _init_worker(threads):
    import time

    _WORKER_STATE.clear()
    _WORKER_STATE.update(token=None, context=None, spec_key=None, traj=None, boot_cpu=time.process_time())
    _limit_threads(threads)
    _tune_malloc()


def _open_spec(spec):
    from .. import io as gio

    path, fmt, options, indices = spec
    traj = gio.open(path, format=fmt, **options)
    if indices is not None:
        traj = traj[np.asarray(indices)]
    return traj


def _close_worker_file():
    traj = _WORKER_STATE.get("traj")
    if traj is not None:
        traj.close()
        _WORKER_STATE["traj"] = None


def _spec_key(spec):
    path, fmt, options, indices = spec
    return (path, fmt, repr(sorted(options.items())), None if indices is None else np.asarray(indices).tobytes())


def _worker_traj(spec):
    """The worker's open trajectory for ``spec`` (opened once, kept across tasks and analyses)."""
    key = _spec_key(spec)
    if _WORKER_STATE.get("spec_key") != key or _WORKER_STATE.get("traj") is None:
        _close_worker_file()
        if not _WORKER_STATE.get("atexit"):
            import atexit

            atexit.register(_close_worker_file)  # close before interpreter teardown (gsd handles, signal hooks)
            _WORKER_STATE["atexit"] = True
        _WORKER_STATE["traj"] = _open_spec(spec)
        _WORKER_STATE["spec_key"] = key
    return _WORKER_STATE["traj"]


def _run_chunk(job, indices, frames):
    """Pool task: run the worker over a chunk (frames given, or read from the worker's own open file).

    ``job`` is ``(token, context_path, worker, spec)``: the context is loaded from its pickle file the first time
    this process sees ``token``. Returns ``(results, stats)``; stats are this task's CPU seconds, the worker's
    CPU seconds before its first task (start-up, reported once) and the context loading time.
    """
    import time

    token, ctx_path, worker, spec = job
    c0 = time.process_time()
    stats = {"boot_cpu": 0.0, "load_cpu": 0.0, "pid": os.getpid()}
    if "token" not in _WORKER_STATE:  # a pool without our initialiser (not used by gelnet; keeps the task safe)
        _init_worker(None)
    if not _WORKER_STATE.get("reported"):
        stats["boot_cpu"] = _WORKER_STATE["boot_cpu"]
        _WORKER_STATE["reported"] = True
    if _WORKER_STATE["token"] != token:
        import pickle

        with open(ctx_path, "rb") as fh:
            _WORKER_STATE["context"] = pickle.load(fh)
        _WORKER_STATE["token"] = token
        stats["load_cpu"] = time.process_time() - c0
    context = _WORKER_STATE["context"]
    if frames is None:
        traj = _worker_traj(spec)
        out = [worker(traj[int(k)], context, int(k)) for k in indices]
    else:
        out = [worker(f, context, int(k)) for f, k in zip(frames, indices)]
    stats["task_cpu"] = time.process_time() - c0
    return out, stats


def _run_chunk_standalone(worker, context, spec, indices, frames):
    """dask task: like :func:`_run_chunk` without pool state (opens the file per task)."""
    if frames is None:
        traj = _open_spec(spec)
        try:
            frames = [traj[int(k)] for k in indices]
        finally:
            traj.close()
    return [worker(f, context, int(k)) for f, k in zip(frames, indices)]


def _chunks(indices: np.ndarray, n_jobs: int, chunk_size: int | None) -> list[np.ndarray]:
    """Contiguous blocks of the selection (default about 4 per worker: balance against per-task cost)."""
    n = len(indices)
    if chunk_size is None:
        chunk_size = max(1, math.ceil(n / (4 * n_jobs)))
    return [indices[a : a + chunk_size] for a in range(0, n, chunk_size)]


START_METHODS = ("forkserver", "spawn")
#: Modules the fork server imports once for all its workers; the last one loads the D²min kernel (numba import and
#: LLVM set-up, ~0.5 s of CPU that each worker would otherwise pay on its first frame).
_PRELOAD = ("numpy", "gelnet.analysis", "gelnet.io", "gsd.hoomd", "gelnet.yielding", "gelnet.yielding._preload")


def _mp_context(start_method: str):
    import multiprocessing as mp

    if start_method == "forkserver" and "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        # the fork server imports gelnet once; the workers forked from it start in milliseconds. Only effective
        # before the server starts (then it is shared by every forkserver pool of this process); keep others' list.
        from multiprocessing import forkserver

        current = list(getattr(forkserver._forkserver, "_preload_modules", ["__main__"]))
        wanted = current + [m for m in _PRELOAD if m not in current]
        ctx.set_forkserver_preload(wanted)
        return ctx
    return mp.get_context("spawn")  # never fork: numba's threading layer and BLAS threads are not fork-safe


class FramePool:
    """Worker processes for multi-frame analyses, reusable across analyses.

    Pass it as ``backend=`` to any trajectory analysis (``d2min_series``,
    ``bond_survival``, ``bond_breaks``, ``bond_orientation``, ``bond_strain``) to run it
    on these workers; ``backend="processes"`` builds a fresh pool for one call instead.
    A warm pool skips the start-up of each worker (about 0.1 s of CPU, plus about
    0.4 s the first time a worker runs a numba kernel, e.g. D²min's), which matters
    when the analyses themselves take seconds. Each worker keeps the trajectory file
    open between tasks and loads each analysis's reference data once.

    Parameters
    ----------
    n_jobs : int, optional
        Worker processes (default ``os.cpu_count()``).
    start_method : {"forkserver", "spawn"}
        ``"forkserver"`` (default where available: workers are forked from a server
        process that has gelnet imported, so they start in milliseconds and exit
        without a slow interpreter teardown) or ``"spawn"`` (a fresh interpreter per
        worker). Never plain fork (numba's threading layer is not fork-safe).
    threads : int, optional
        numba and BLAS threads per worker (default ``os.cpu_count() // n_jobs``, at least 1).
    chunk_size : int, optional
        Frames per task (default: the selection in about 4 contiguous blocks per
        worker; a task costs ~1 ms, a 16k-particle frame 3-8 ms).

    Attributes
    ----------
    n_jobs, start_method, threads : as given
    chunk_size : int or None
        May be changed between analyses.
    closed : bool

    Examples
    --------
    >>> from gelnet.yielding import FramePool, d2min_series, bond_survival  # doctest: +SKIP
    >>> with FramePool(n_jobs=2) as pool:  # doctest: +SKIP
    ...     d2 = d2min_series("shear.gsd", cutoff=4.5, backend=pool)
    ...     surv = bond_survival("shear.gsd", backend=pool)
    """

    def __init__(
        self,
        n_jobs: int | None = None,
        *,
        start_method: str = "forkserver",
        threads: int | None = None,
        chunk_size: int | None = None,
    ):
        func = "FramePool"
        if n_jobs is None:
            n_jobs = os.cpu_count() or 1
        self.n_jobs = check_int(n_jobs, "n_jobs", func, low=1)
        self.start_method = check_choice(start_method, "start_method", func, START_METHODS)
        if threads is None:
            threads = max(1, (os.cpu_count() or 1) // self.n_jobs)
        self.threads = check_int(threads, "threads", func, low=1)
        self.chunk_size = None if chunk_size is None else check_int(chunk_size, "chunk_size", func, low=1)
        from concurrent.futures import ProcessPoolExecutor

        self._executor = ProcessPoolExecutor(
            max_workers=self.n_jobs, mp_context=_mp_context(self.start_method), initializer=_init_worker,
            initargs=(self.threads,),
        )
        self._seen_pids: set = set()
        self.closed = False

    def submit(self, fn, *args):
        if self.closed:
            raise InvalidInputError("This FramePool is closed; create a new one.")
        return self._executor.submit(fn, *args)

    def close(self) -> None:
        """Stop the workers (idempotent)."""
        if not self.closed:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self.closed = True

    def __enter__(self) -> "FramePool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        return f"FramePool(n_jobs={self.n_jobs}, start_method={self.start_method!r}, {state})"


#: Statistics of the last process-backend run of this process (for benchmarks): see :func:`_run_on_pool`.
LAST_RUN: dict = {}


def _run_on_pool(pool: FramePool, worker, source, chunks, context, bar) -> list:
    """Run the chunks on ``pool``; results in chunk order. Fills :data:`LAST_RUN`."""
    import pickle
    import tempfile
    import time
    import uuid
    from concurrent.futures import FIRST_EXCEPTION, wait

    t0 = time.perf_counter()
    spec = source.spec
    fd, ctx_path = tempfile.mkstemp(prefix="gelnet-context-", suffix=".pkl")
    futures = {}
    try:
        with os.fdopen(fd, "wb") as fh:
            pickle.dump(context, fh, protocol=pickle.HIGHEST_PROTOCOL)
        ctx_bytes = os.path.getsize(ctx_path)
        job = (uuid.uuid4().hex, ctx_path, worker, spec)
        for c, chunk in enumerate(chunks):
            frames = None if spec is not None else [source[k] for k in chunk]
            futures[pool.submit(_run_chunk, job, chunk, frames)] = c
        results: list = [None] * len(chunks)
        stats = []
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_EXCEPTION)
            for fut in done:
                c = futures[fut]
                results[c], st = fut.result()
                stats.append(st)
                if bar is not None:
                    bar.update(len(chunks[c]))
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise
    finally:
        try:
            os.remove(ctx_path)
        except OSError:  # pragma: no cover
            pass
    new = {st["pid"] for st in stats} - pool._seen_pids
    pool._seen_pids |= new
    LAST_RUN.clear()
    LAST_RUN.update(
        wall=time.perf_counter() - t0, tasks=len(chunks), workers=len({st["pid"] for st in stats}),
        new_workers=len(new), context_bytes=ctx_bytes,
        task_cpu=sum(st["task_cpu"] for st in stats), load_cpu=sum(st["load_cpu"] for st in stats),
        boot_cpu=sum(st["boot_cpu"] for st in stats),
    )
    return [r for chunk in results for r in chunk]


def map_frames(
    worker: Callable[[Frame, Any, int], Any],
    source: FrameSource,
    indices: np.ndarray,
    context: Any = None,
    *,
    backend: str | FramePool = "serial",
    n_jobs: int | None = None,
    progress: bool = False,
    desc: str | None = None,
    func: str = "map_frames",
    chunk_size: int | None = None,
    dask_scheduler: Any = None,
) -> list:
    """Apply ``worker(frame, context, index)`` to the selected frames of ``source``; results in selection order.

    Parameters
    ----------
    worker : callable
        A module-level (picklable) function of a Frame, the context and the frame's index in the source.
    source : FrameSource
    indices : (n,) int array
        Frame indices into ``source``.
    context : picklable object
        Data every call needs (reference arrays); loaded once per worker process.
    backend : {"serial", "processes", "dask"} or FramePool
        ``"processes"`` runs on a fresh :class:`FramePool` of ``n_jobs`` workers,
        closed afterwards; a FramePool runs on that pool's (warm) workers.
    n_jobs : int, optional
        Worker processes for "processes" (default ``os.cpu_count()``).
    progress : bool
        Show a tqdm progress bar.
    chunk_size : int, optional
        Frames per task in the parallel backends (default: about 4 contiguous blocks per worker).
    dask_scheduler : optional
        Passed to ``dask.compute(scheduler=...)``.
    """
    pool = backend if isinstance(backend, FramePool) else None
    if pool is not None:
        if pool.closed:
            raise InvalidInputError(f"The FramePool given as 'backend' to {func} is closed; create a new one.")
        backend = "processes"
    check_choice(backend, "backend", func, BACKENDS)
    indices = np.asarray(indices, dtype=np.int64)
    if n_jobs is None:
        n_jobs = pool.n_jobs if pool is not None else (os.cpu_count() or 1)
    n_jobs = check_int(n_jobs, "n_jobs", func, low=1)
    if chunk_size is not None:
        chunk_size = check_int(chunk_size, "chunk_size", func, low=1)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(indices), desc=desc or func, unit="frame")
    try:
        if backend == "serial":
            out = []
            for k in indices:
                out.append(worker(source[k], context, int(k)))
                if bar is not None:
                    bar.update(1)
            return out
        if backend == "processes":
            if pool is not None:
                chunks = _chunks(indices, pool.n_jobs, chunk_size or pool.chunk_size)
                return _run_on_pool(pool, worker, source, chunks, context, bar)
            n_jobs = min(n_jobs, len(indices))  # no idle workers to start
            with FramePool(n_jobs) as fresh:
                return _run_on_pool(fresh, worker, source, _chunks(indices, n_jobs, chunk_size), context, bar)
        # dask
        dask = require("dask", "dask", f"The 'dask' backend of {func}", extra="dask",
                       hint="Or use backend='processes'.")
        chunks = _chunks(indices, n_jobs, chunk_size)
        spec = source.spec
        ctx = dask.delayed(context, traverse=False)
        tasks = []
        for chunk in chunks:
            frames = None if spec is not None else [source[k] for k in chunk]
            tasks.append(dask.delayed(_run_chunk_standalone, pure=False)(worker, ctx, spec, chunk, frames))
        kwargs = {} if dask_scheduler is None else {"scheduler": dask_scheduler}
        computed = dask.compute(*tasks, **kwargs)
        if bar is not None:
            bar.update(len(indices))
        return [r for chunk in computed for r in chunk]
    finally:
        if bar is not None:
            bar.close()
