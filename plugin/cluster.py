# SPDX-License-Identifier: BSD-3-Clause
"""Running a batch on a dask.distributed cluster: one task per scan, run on its dask worker the
way ``--jobs`` runs it, so the outputs are the same bytes.

A task runs its scan in a forkserver subprocess of the dask worker (a native crash or a hang
costs that scan, not the dask worker, and fails it with the same one line), stages the files in
the batch's staging folder inside the shared output folder and commits them there with the same
renames, the result PLY last. The client only submits, reports progress and collects outcomes, so
inputs, the output folder and the current folder must be seen by every worker at the same path.
"""

from __future__ import annotations

import functools
import logging
import multiprocessing
import os
import secrets
import socket
import threading
from pathlib import Path
from typing import Any, Callable

from symfilter.plugin.batch import (ScanOutcome, WorkCancelled, WorkerPool, _commit, _cpu_count, _Job,
                                    _run_in_workers)
from symfilter.plugin.mlx import Chain, parse_mlx

#: Seconds to reach a scheduler before ``--dask ADDRESS`` gives up (exit 2).
CONNECT_SECONDS = 10.0
#: Times a scan is run again on another dask worker after the one running it died (``--dask local``;
#: a scheduler of your own applies its ``distributed.scheduler.allowed-failures``, 3 by default).
LOCAL_ALLOWED_FAILURES = 1
#: What the scripts that start dask workers import (``dask worker``, ``python -m distributed.cli.dask_worker``
#: as dask-jobqueue runs it): preloaded in the scans' forkserver so a scan's subprocess starts in milliseconds.
_WORKER_MAIN_IMPORTS = ("dask.cli", "distributed.cli.dask_worker")
#: Task states in which a dask worker no longer wants the task's result (the client cancelled it or is gone).
_UNWANTED = ("cancelled", "released", "forgotten")


class ClusterUnavailable(ValueError):
    """dask is not installed, or the scheduler cannot be reached; the message is one line."""


class DaskExecutor:
    """Where :func:`symfilter.plugin.batch.run_batch` sends its scans when given ``executor=``."""

    def __init__(self, client, cluster=None):
        self.client, self.cluster = client, cluster

    @classmethod
    def connect(cls, address: str, workers: int = 1) -> "DaskExecutor":
        """Connect to the scheduler at ``address``, or start a LocalCluster of ``workers``
        single-threaded worker processes for ``address="local"``.

        Raises
        ------
        ClusterUnavailable
            dask.distributed is not installed, or no scheduler answers within :data:`CONNECT_SECONDS`.
        """
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError as error:
            raise ClusterUnavailable(f"--dask needs dask.distributed ({error}); install it with "
                                     "`pip install 'symfilter[dask]'`") from None
        if address == "local":
            workers = max(1, min(workers, _cpu_count()))
            with dask.config.set({"distributed.scheduler.allowed-failures": LOCAL_ALLOWED_FAILURES}):
                # no dashboard: it needs bokeh, and a second batch would warn that its port is taken
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.ERROR)
            return cls(Client(cluster), cluster)
        try:
            client = Client(address, timeout=CONNECT_SECONDS)
        except (OSError, TimeoutError, ValueError) as error:
            reason = " ".join(str(error).split()) or type(error).__name__
            raise ClusterUnavailable(f"cannot reach the dask scheduler at {address}: {reason}") from None
        return cls(client)

    def close(self) -> None:
        """Disconnect (and stop a LocalCluster); the scans' kept subprocesses on the workers end too."""
        try:
            self.client.run(_close_idle_pools)
        except Exception:  # a worker that left or a scheduler gone: its processes end with it
            pass
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def run(self, chain: Chain, todo: list[_Job], stage_root: Path, out_dir: Path, *, timeout: float,
            options: dict[str, Any], on_done: Callable[[_Job, ScanOutcome], None]) -> None:
        """Run every job on the cluster; ``on_done`` gets each outcome, already committed, as it arrives."""
        from distributed import as_completed

        args = (chain.to_mlx(), chain.source, os.getcwd(), options, os.path.abspath(stage_root),
                os.path.abspath(out_dir), timeout)
        batch = secrets.token_hex(4)
        futures = {self.client.submit(_scan_task, *args, job.index, str(job.path), job.stem, pure=False,
                                      key=f"symfilter-{batch}-{job.index}-{job.stem}"): job for job in todo}
        try:
            for future in as_completed(futures):
                job = futures[future]
                on_done(job, _outcome(future, job))
        finally:
            pending = [f for f in futures if not f.done()]
            if pending:  # interrupted: running tasks see the cancel and kill their scan's subprocess
                self.client.cancel(pending, force=True)


def _outcome(future, job: _Job) -> ScanOutcome:
    from distributed import KilledWorker

    try:
        return future.result()
    except KilledWorker as error:
        reason = (f"dask worker died while running it ({error.allowed_failures + 1} tries, "
                  f"last on {error.last_worker.address})")
    except Exception as error:  # the task never ran to its own outcome: name it plainly
        reason = f"dask error: {type(error).__name__}: {' '.join(str(error).split())}"
    return ScanOutcome(str(job.path), job.stem, False, reason)


@functools.lru_cache(maxsize=8)
def _chain(mlx_text: str, source: str) -> Chain:
    return parse_mlx(mlx_text, source)


_POOLS: dict[int, tuple[tuple, WorkerPool]] = {}  # dask worker thread -> the arguments and pool of its last batch
_BUSY: set[int] = set()  # threads running a scan with their pool
_POOLS_LOCK = threading.Lock()


def _pool(key: tuple) -> WorkerPool:
    """This thread's pool for ``key``, marked busy; a pool kept for other arguments (an earlier batch) is closed."""
    thread = threading.get_ident()
    with _POOLS_LOCK:
        _BUSY.add(thread)
        kept = _POOLS.get(thread)
        if kept is not None and kept[0] == key:
            return kept[1]
        _POOLS[thread] = (key, WorkerPool())
    if kept is not None:
        kept[1].close()
    return _POOLS[thread][1]


def _close_idle_pools() -> int:
    """Stop the kept workers of every thread not running a scan (run on each dask worker when a batch ends)."""
    with _POOLS_LOCK:
        idle = [_POOLS.pop(thread)[1] for thread in list(_POOLS) if thread not in _BUSY]
    for pool in idle:
        pool.close()
    return len(idle)


def _allow_children() -> None:
    # A nanny starts dask workers as daemonic processes (distributed.worker.daemon), which
    # multiprocessing forbids to have children. The scan's subprocess must exist for the same
    # isolation as --jobs, and it dies with this worker anyway (PR_SET_PDEATHSIG via its forkserver).
    process = multiprocessing.current_process()
    if process.daemon:
        process.daemon = False


def _wanted() -> bool:
    """False once the client cancelled this task or went away."""
    from distributed import get_worker
    from distributed.worker import thread_state

    task = get_worker().state.tasks.get(thread_state.key)
    return task is not None and task.state not in _UNWANTED


def _scan_task(mlx_text: str, source: str, cwd: str, options: dict[str, Any], stage_root: str, out_dir: str,
               timeout: float, index: int, path: str, stem: str) -> ScanOutcome:
    """One scan on a dask worker: run it in a forkserver subprocess and commit its outputs."""
    for folder, what in ((cwd, "the client's current folder"), (stage_root, "the output folder")):
        if not os.path.isdir(folder):
            return ScanOutcome(path, stem, False, f"dask worker {socket.gethostname()} cannot see {what} "
                               f"{os.path.dirname(folder) if folder == stage_root else folder} (inputs and "
                               "outputs must be on a file system the workers share, at the same path)")
    _allow_children()
    outcomes: list[ScanOutcome] = []

    def on_done(job: _Job, outcome: ScanOutcome) -> None:
        if outcome.ok:
            outcome = _commit(outcome, Path(stage_root) / str(job.index), Path(out_dir))
        outcomes.append(outcome)

    pool = _pool((mlx_text, source, cwd, repr(sorted(options.items()))))
    try:
        _run_in_workers(_chain(mlx_text, source), [_Job(index, Path(path), stem)], Path(stage_root), jobs=1,
                        timeout=timeout, options=options, on_done=on_done, on_stage=None, cwd=cwd,
                        stop=lambda: not _wanted(), preload=_WORKER_MAIN_IMPORTS,
                        pool=pool)
    except WorkCancelled:
        return ScanOutcome(path, stem, False, "cancelled")
    finally:
        with _POOLS_LOCK:
            _BUSY.discard(threading.get_ident())
    return outcomes[0]
