"""Where the study's runs execute: this machine's processes, or a Ray cluster.

Both backends take a function and an iterable of jobs and yield results as they
finish, in any order, with at most ``in_flight`` jobs handed out at a time: the task
stream is consumed lazily, so memory stays bounded whatever the study's size.
The study puts the rows back into task order (results.Journal), so every backend
writes the same results.csv.

* ``local`` (default): serial with one worker, else a process pool whose workers
  keep their compiled objects across the runs they are given.  The workers come
  from a fork server (a clean process started once), not from forking the caller:
  a caller with threads (an rclpy node's DDS threads, a test session) hands a
  plain fork locks and thread state that can crash the child, and a pool whose
  worker died would wait for its lost job forever.  A dead worker is therefore
  detected and raised as ``WorkerDied`` instead.
* ``ray``: Ray tasks on a local Ray instance (``--workers`` CPUs) or an existing
  cluster (``--address``); Ray reuses worker processes, which keep their compiled
  objects the same way.  Ray is an optional dependency (``pip install ray``).  A
  local instance is guarded: if the driver dies, even by SIGKILL, a watchdog kills
  the Ray processes it started within a second.

Rows do not depend on which worker ran which run: every run starts from fresh
solver objects (``BarrierQP.reset``) and ProxSuite's portable build
(core/portable.py), so ``--workers 1``, ``--workers 2``, ``--backend ray`` and a
kill + resume write byte-identical results.csv files.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import signal
import subprocess
import sys
from typing import Callable, Iterable, Iterator

BACKENDS = ('local', 'ray')
_END = object()


class BackendError(RuntimeError):
    """A backend could not start (e.g. Ray not installed, cluster unreachable)."""


class WorkerDied(RuntimeError):
    """A pool worker ended mid-study (e.g. a crash in native code); its job is lost."""


#: How often (s) the pool's workers are checked for life while waiting for a result.
LIVENESS_PERIOD = 1.0


def _context():
    if not sys.platform.startswith('linux'):
        return mp.get_context('spawn')
    ctx = mp.get_context('forkserver')
    ctx.set_forkserver_preload(['herding_ros.study.tasks'])  # imported once, by the server
    return ctx


class LocalBackend:
    """Serial, or a process pool of ``workers``."""

    def __init__(self, workers: int = 1) -> None:
        self.workers = int(workers)

    def map_unordered(self, fn: Callable, jobs: Iterable, in_flight: int) -> Iterator:
        if self.workers <= 1:
            for job in jobs:
                yield fn(job)
            return
        pool = _context().Pool(self.workers, initializer=_worker_signals)
        try:
            yield from _bounded(pool, fn, iter(jobs), in_flight)
            pool.close()
        finally:
            pool.terminate()
            pool.join()

    def close(self) -> None:
        pass


def _worker_signals() -> None:
    """Workers leave Ctrl-C to the main process, which saves the finished runs and stops
    them; SIGTERM (how the pool stops a worker) must kill, whatever handler was forked."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _bounded(pool, fn: Callable, jobs: Iterator, in_flight: int) -> Iterator:
    """apply_async with at most ``in_flight`` jobs in flight; results as they finish."""
    done: queue.Queue = queue.Queue()
    inflight = 0

    def submit() -> bool:
        nonlocal inflight
        job = next(jobs, _END)
        if job is _END:
            return False
        pool.apply_async(fn, (job,), callback=done.put, error_callback=done.put)
        inflight += 1
        return True

    workers = _worker_pids(pool)
    while inflight < in_flight and submit():
        pass
    while inflight:
        try:
            result = done.get(timeout=LIVENESS_PERIOD)
        except queue.Empty:
            if _worker_pids(pool) != workers:  # the pool replaced a dead worker
                raise WorkerDied(
                    'a study worker process died (see the system log for a '
                    'crash); the runs finished so far are kept'
                ) from None
            continue
        inflight -= 1
        if isinstance(result, BaseException):
            raise result
        yield result
        submit()


def _worker_pids(pool) -> set[int]:
    """The pool's worker processes (multiprocessing keeps them in ``_pool``; without
    ``maxtasksperchild`` a worker is only ever replaced when it died)."""
    return {p.pid for p in pool._pool}


class RayBackend:
    """Ray tasks: a local instance with ``workers`` CPUs, or the cluster at ``address``."""

    def __init__(self, workers: int = 1, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise BackendError('--backend ray needs Ray: pip install "ray>=2.9"') from None
        self.ray = ray
        try:
            if address:
                ray.init(address=address, log_to_driver=False, ignore_reinit_error=True)
            else:
                ray.init(
                    num_cpus=int(workers),
                    include_dashboard=False,
                    log_to_driver=False,
                    ignore_reinit_error=True,
                )
        except Exception as exc:  # noqa: BLE001 - Ray raises many kinds; report one line
            raise BackendError(f'Ray could not start ({type(exc).__name__}: {exc})') from None
        self._call = ray.remote(_call)
        self._guard = None if address else _guard_local_ray(ray)

    def map_unordered(self, fn: Callable, jobs: Iterable, in_flight: int) -> Iterator:
        ray, pending = self.ray, []
        for job in jobs:
            if len(pending) >= in_flight:
                ready, pending = ray.wait(pending, num_returns=1)
                yield from ray.get(ready)
            pending.append(self._call.remote(fn, job))
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield from ray.get(ready)

    def close(self) -> None:
        self.ray.shutdown()
        if self._guard is not None:
            self._guard.stand_down()


#: The watchdog's program: wait for the driver's end of a pipe; EOF (the driver died, even
#: by kill -9) means kill the Ray processes it started and their children; a byte means
#: the driver shut Ray down itself.
_WATCHDOG = """
import os, select, signal, sys

def table():
    out = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                with open(f'/proc/{entry}/stat') as fh:
                    fields = fh.read().rsplit(')', 1)[1].split()
                out[int(entry)] = (int(fields[1]), fields[19])     # parent, start time
            except (OSError, ValueError, IndexError):
                pass
    return out

def below(roots, procs):
    found, grew = set(roots), True
    while grew:
        more = {p for p, (pp, _) in procs.items() if pp in found} - found
        found |= more
        grew = bool(more)
    return found

roots = {int(p) for p in sys.argv[1:]}
seen = {}
while True:
    # Every process ever seen below Ray's own, with its start time: a child orphaned
    # when its parent dies first is still known, and a reused pid is not mistaken for it.
    procs = table()
    seen.update({p: procs[p][1] for p in below(roots, procs) if p in procs})
    if select.select([0], [], [], 0.5)[0]:
        break
if os.read(0, 1):
    sys.exit(0)
procs = table()
for pid, start in seen.items():
    if pid in procs and procs[pid][1] == start:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
"""


class _RayGuard:
    """A small process that ends the local Ray instance when this driver dies.

    Ray's own processes (GCS, raylet, workers) outlived a driver killed with
    SIGKILL by half a minute and more; no handler runs in a killed process, but
    the kernel closes its pipes, and the guard is waiting on one.
    """

    def __init__(self, pids: list[int]) -> None:
        read, self._write = os.pipe()
        try:
            self.process = subprocess.Popen(
                [sys.executable, '-c', _WATCHDOG, *map(str, pids)],
                stdin=read,
                start_new_session=True,
            )
        finally:
            os.close(read)

    def stand_down(self) -> None:
        """Ray was shut down cleanly: the guard leaves without killing anything."""
        try:
            os.write(self._write, b'x')
            os.close(self._write)
        except OSError:
            pass
        self.process.wait()


def _guard_local_ray(ray) -> _RayGuard | None:
    """Guard the Ray processes ``ray.init`` started here (Linux: /proc), else None."""
    if not sys.platform.startswith('linux'):
        return None
    node = getattr(getattr(ray, '_private', None), 'worker', None)
    node = getattr(node, '_global_node', None)
    if node is None:
        return None
    pids = [
        info.process.pid
        for infos in node.all_processes.values()
        for info in infos
        if getattr(info, 'process', None) is not None
    ]
    return _RayGuard(pids) if pids else None


def _call(fn: Callable, job):
    return fn(job)


def make_backend(name: str, workers: int = 1, address: str | None = None):
    """The backend ``name`` ('local' or 'ray'); BackendError when it cannot start."""
    if name == 'local':
        if address:
            raise BackendError('--address is for --backend ray')
        return LocalBackend(workers)
    if name == 'ray':
        return RayBackend(workers, address)
    raise BackendError(f'--backend must be one of {", ".join(BACKENDS)}, got {name!r}')


def map_in_order(worker: Callable, jobs: list, workers: int = 1, progress=None) -> list:
    """``worker(job) -> (index, result)`` over a list of jobs, results in index order.

    For small job lists (the oracle's); ``progress(done)`` after each.
    """
    results: list = [None] * len(jobs)
    backend = LocalBackend(workers)
    for done, (i, result) in enumerate(backend.map_unordered(worker, jobs, 4 * workers), 1):
        results[i] = result
        if progress is not None:
            progress(done)
    return results
