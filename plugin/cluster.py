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

import json
import logging
import multiprocessing
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from symfilter.plugin.batch import (_STOP_POLL_SECONDS, ScanOutcome, WorkCancelled, WorkerPool, _commit, _cpu_count,
                                    _Job, _run_in_workers)
from symfilter.plugin.mlx import Chain

#: Seconds to reach a scheduler before ``--dask ADDRESS`` gives up (exit 2).
CONNECT_SECONDS = 5.0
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
            # The workers start with SIGINT and SIGHUP ignored (kept across exec): a terminal signals
            # the whole group, and only this process decides, as with --jobs. No dashboard (it needs
            # bokeh); the scheduler's HTTP server on a free loopback port, not on 8787, where a second
            # batch would warn that the port is taken.
            terminal = (signal.SIGINT, signal.SIGHUP)
            previous = {s: signal.signal(s, signal.SIG_IGN) for s in terminal} if _main_thread() else {}
            try:
                with dask.config.set({"distributed.scheduler.allowed-failures": LOCAL_ALLOWED_FAILURES}):
                    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                           scheduler_kwargs={"dashboard": False}, silence_logs=logging.ERROR)
            except Exception as error:
                raise ClusterUnavailable(f"cannot start a dask LocalCluster: {type(error).__name__}: "
                                         f"{' '.join(str(error).split())}") from None
            finally:
                for s, handler in previous.items():
                    signal.signal(s, handler)
            return cls(Client(cluster), cluster)
        try:
            client = Client(address, timeout=CONNECT_SECONDS)
        except Exception as error:  # OSError when nobody answers, ValueError for a bad address, ...; all one line
            reason = " ".join(str(error).split()) or type(error).__name__
            raise ClusterUnavailable(f"cannot reach the dask scheduler at {address}: {reason}") from None
        return cls(client)

    def close(self) -> None:
        """Disconnect (and stop a LocalCluster); the scans' kept subprocesses on the workers end too."""
        try:  # a worker restarting or gone is skipped: its processes end with it
            self.client.run(_close_idle_pools, on_error="ignore")
            if self.cluster is not None:
                self.client.run(_quiet_dask_logs, on_error="ignore")
        except Exception:  # the scheduler is gone
            pass
        self.client.close()
        if self.cluster is not None:
            dask_logs = logging.getLogger("distributed")
            level = dask_logs.level
            dask_logs.setLevel(logging.CRITICAL)  # the scheduler and nannies of our LocalCluster, in this process
            try:
                self.cluster.close()
            finally:
                dask_logs.setLevel(level)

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
            if pending:  # interrupted: running tasks see the cancel, kill their scan's subprocess, commit nothing
                self.client.cancel(pending, force=True)
                self._wait_idle(str(args[4]))

    def _wait_idle(self, stage_root: str, limit: float = 10.0) -> None:
        """Wait until no worker runs a scan of this batch, so none is committed after the client stops."""
        deadline = time.monotonic() + limit
        while time.monotonic() < deadline:
            try:
                if not any(self.client.run(_busy, stage_root, on_error="ignore").values()):
                    return
            except Exception:  # workers gone: nothing of theirs is left to wait for
                return
            time.sleep(_STOP_POLL_SECONDS / 2)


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


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@dataclass(frozen=True)
class _ChainText:
    """A chain as the scans' subprocesses get it (its .mlx and source), not parsed here: parsing a chain
    with MeshLab built-ins loads pymeshlab, which the dask worker process itself never needs."""

    mlx: str
    source: str

    def to_mlx(self) -> str:
        return self.mlx


_POOLS: dict[int, tuple[tuple, WorkerPool]] = {}  # dask worker thread -> the arguments and pool of its last batch
_BUSY: dict[int, str] = {}  # threads running a scan -> its batch's staging folder
_POOLS_LOCK = threading.Lock()


def _pool(key: tuple, stage_root: str) -> WorkerPool:
    """This thread's pool for ``key``, marked busy; a pool kept for other arguments (an earlier batch) is closed."""
    thread = threading.get_ident()
    with _POOLS_LOCK:
        _BUSY[thread] = stage_root
        kept = _POOLS.get(thread)
        if kept is not None and kept[0] == key:
            return kept[1]
        _POOLS[thread] = (key, WorkerPool())
    if kept is not None:
        kept[1].close()
    return _POOLS[thread][1]


def _quiet_dask_logs() -> None:
    """Dask's logs at CRITICAL only (run on each worker of our LocalCluster before it closes): closing
    it races the workers' heartbeats, which dask logs as ERROR tracebacks at exit (seen once on a busy
    machine); while scans run, its ERRORs (a worker that cannot restart) still show."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)


def _close_idle_pools() -> int:
    """Stop the kept workers of every thread not running a scan (run on each dask worker when a batch ends)."""
    with _POOLS_LOCK:
        idle = [_POOLS.pop(thread)[1] for thread in list(_POOLS) if thread not in _BUSY]
    for pool in idle:
        pool.close()
    return len(idle)


def _busy(stage_root: str) -> int:
    """Scans of the batch staging in ``stage_root`` running on this dask worker."""
    with _POOLS_LOCK:
        return sum(root == stage_root for root in _BUSY.values())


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
    # Each attempt stages in a folder of its own: when a dask worker is killed, its scan's subprocess
    # outlives it for a moment and may still write while the scan's retry runs on another worker.
    attempt_root = Path(stage_root) / f"{index}-{secrets.token_hex(4)}"
    try:
        attempt_root.mkdir()
    except OSError as error:
        return ScanOutcome(path, stem, False, f"cannot write in {out_dir}: {error.strerror or error}")
    stage_dir = attempt_root / str(index)

    def on_done(job: _Job, outcome: ScanOutcome) -> None:
        if outcome.ok and _wanted():
            outcome = _commit(outcome, stage_dir, Path(out_dir))
        outcomes.append(outcome)

    pool = _pool((mlx_text, source, cwd, repr(sorted(options.items()))), stage_root)
    try:
        _run_in_workers(_ChainText(mlx_text, source), [_Job(index, Path(path), stem)], attempt_root, jobs=1,
                        timeout=timeout, options=options, on_done=on_done, on_stage=None, cwd=cwd,
                        stop=lambda: not _wanted(), preload=_WORKER_MAIN_IMPORTS, pool=pool)
    except WorkCancelled:
        outcomes.append(ScanOutcome(path, stem, False, "cancelled"))
    finally:
        shutil.rmtree(attempt_root, ignore_errors=True)
        if not _wanted():  # the client stopped and removed the staging folder; a late write may have made it again
            try:
                os.rmdir(stage_root)
            except OSError:
                pass
        with _POOLS_LOCK:
            _BUSY.pop(threading.get_ident(), None)
    return outcomes[0]


def wait_for(predicate: Callable[[], Any], what: str, limit: float = 120.0) -> Any:
    """``predicate()``'s first true value, polled every 50 ms (an OSError counts as not yet);
    RuntimeError naming ``what`` after ``limit`` seconds."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        try:
            value = predicate()
        except OSError:
            value = None
        if value:
            return value
        time.sleep(0.05)
    raise RuntimeError(f"gave up waiting for {what}")


class LocalProcessCluster:
    """A ``dask scheduler`` and ``workers`` ``dask worker --nthreads 1`` processes on localhost,
    each in a session of its own, logs in ``folder`` (the real cluster of the tests and of
    ``benchmarks.dask_scaling``). ``env`` is the scheduler's environment; ``close()`` ends them all."""

    def __init__(self, folder: Path, workers: int = 2, env: dict[str, str] | None = None,
                 limit: float = 120.0):
        self.folder, self.processes = Path(folder), []
        self.folder.mkdir(parents=True, exist_ok=True)
        dask = str(Path(sys.executable).with_name("dask"))
        scheduler_file = self.folder / "scheduler.json"
        self._start([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(scheduler_file)], "scheduler", env or os.environ)
        self.address = json.loads(wait_for(lambda: scheduler_file.is_file() and scheduler_file.read_text(),
                                           "the scheduler file", limit))["address"]
        names = [f"w{i}" for i in range(1, workers + 1)]
        self.workers = [self._start([dask, "worker", self.address, "--nthreads", "1", "--host", "127.0.0.1",
                                     "--no-dashboard", "--name", name, "--local-directory", str(self.folder / name)],
                                    name, os.environ) for name in names]
        for name in names:
            wait_for(lambda: "Registered to:" in (self.folder / f"{name}.log").read_text(),
                     f"worker {name} to register", limit)

    def _start(self, command: list[str], name: str, env) -> subprocess.Popen:
        with open(self.folder / f"{name}.log", "wb") as log:
            process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        self.processes.append(process)
        return process

    def close(self) -> None:
        for process in self.processes:
            try:
                os.killpg(process.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for process in self.processes:
            try:
                process.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
