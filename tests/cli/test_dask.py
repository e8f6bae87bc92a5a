# SPDX-License-Identifier: BSD-3-Clause
"""`symfilter run --dask` against a real scheduler and two worker processes started here with
`dask scheduler` / `dask worker` on localhost: the same bytes, one-line failures, failure record,
exit codes and --resume as `--jobs 2`; a dask worker killed mid-scan costs a retry, not the batch."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from symfilter.plugin.batch import STAGING_PREFIX, WORKER_NAME
from symfilter.plugin.cluster import LocalProcessCluster, wait_for
from symfilter.plugin.html_report import FAILURES_FILE
from symfilter.plugin.io import save_ply
from symfilter.plugin import Cloud

from batch_inputs import HULL, SLOW, SLOW_POINTS, crashing_scans

ROOT = Path(__file__).parents[2]
CLI = [sys.executable, "-c", "import sys; from symfilter.cli import main; sys.exit(main())"]


class _Cluster(LocalProcessCluster):
    """The scheduler and two single-threaded workers, and the scan subprocesses they run."""

    def __init__(self, folder: Path):
        # a worker lost mid-scan: the scan runs once more elsewhere (like a killed --jobs worker), then fails
        super().__init__(folder, 2, {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1"}, limit=90.0)

    def scan_subprocesses(self) -> dict[int, int]:
        """pid of each scan subprocess -> pid of the dask worker process it runs for."""
        table = {}
        for entry in Path("/proc").iterdir():
            try:
                stat = (entry / "stat").read_text()
            except (OSError, ValueError):
                continue
            table[int(entry.name) if entry.name.isdigit() else -1] = (
                stat[stat.index("(") + 1:stat.rindex(")")], int(stat[stat.rindex(")") + 2:].split()[1]))
        ours = {process.pid for process in self.workers}  # the `dask worker` (nanny) processes started here
        found = {}
        for pid, (name, parent) in table.items():
            if name == WORKER_NAME:
                worker = table.get(parent, ("", 0))[1]  # scan subprocess <- forkserver <- dask worker process
                if table.get(worker, ("", 0))[1] in ours:  # <- nanny: not another test run's cluster
                    found[pid] = worker
        return found


def _wait_for(predicate, what: str, limit: float = 90.0):
    return wait_for(predicate, what, limit)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    running = _Cluster(tmp_path_factory.mktemp("dask"))
    try:
        yield running
    finally:
        running.close()


def _run(*args: str, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, "run", *args], capture_output=True, text=True, timeout=300, env=env)


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _lines(text: str) -> list[str]:
    """Per-scan lines and the summary without the seconds (they differ between any two runs)."""
    return sorted(" ".join(line.split(",")[:2]) if ": ok," in line else " ".join(line.split()[:4])
                  for line in text.splitlines() if line.strip() and not line.startswith("results in "))


def test_samples_give_the_bytes_of_jobs_2(tmp_path, cluster):
    chain = str(ROOT / "samples/chains/symfilter.mlx")
    local = _run("--jobs", "2", "--reproducible", chain, str(ROOT / "samples/scans"), "-o", str(tmp_path / "local"))
    dask = _run("--dask", cluster.address, "--reproducible", chain, str(ROOT / "samples/scans"),
                "-o", str(tmp_path / "dask"))
    assert local.returncode == dask.returncode == 0, dask.stderr
    assert len(_digest(tmp_path / "local")) > 5 * 4
    assert _digest(tmp_path / "dask") == _digest(tmp_path / "local")
    assert _lines(dask.stderr) == _lines(local.stderr) and len(dask.stderr.splitlines()) == 5  # nothing from dask
    assert _lines(dask.stdout) == _lines(local.stdout)


def test_200_scans_with_native_crashes_give_the_bytes_failures_and_resume_of_jobs_2(tmp_path, cluster):
    scans, crashing = crashing_scans(tmp_path, 200, 6, np.random.default_rng(10))
    chain = tmp_path / "hull.mlx"
    chain.write_text(HULL)
    local = _run("--jobs", "2", "--reproducible", str(chain), str(scans), "-o", str(tmp_path / "local"))
    dask = _run("--dask", cluster.address, "--reproducible", str(chain), str(scans), "-o", str(tmp_path / "dask"))
    assert local.returncode == dask.returncode == 1
    errors = [line for line in dask.stderr.splitlines() if ": error: " in line]
    assert len(errors) == 6 and all(": error: worker died (signal 11)" in e for e in errors)
    assert {int(e.split("scan")[-1][:3]) for e in errors} == crashing
    assert _lines(dask.stderr) == _lines(local.stderr)
    assert "194 ok, 6 failed" in dask.stdout
    outputs = _digest(tmp_path / "dask")
    assert FAILURES_FILE in outputs and sum("/" not in name and name.endswith(".ply") for name in outputs) == 194
    assert outputs == _digest(tmp_path / "local")
    assert not [p for p in (tmp_path / "dask").iterdir() if p.name.startswith(STAGING_PREFIX)]

    before = {str(p): (p.stat().st_ino, p.stat().st_mtime_ns) for p in (tmp_path / "dask").rglob("*")}
    again = _run("--dask", cluster.address, "--resume", "--reproducible", str(chain), str(scans),
                 "-o", str(tmp_path / "dask"))
    assert again.returncode == 1 and again.stderr.count("skipped, outputs up to date") == 194
    assert "0 ok, 6 failed, 194 skipped (outputs up to date)" in again.stdout
    assert {str(p): (p.stat().st_ino, p.stat().st_mtime_ns) for p in (tmp_path / "dask").rglob("*")} == before


def _slow_batch(folder: Path, count: int, seed: int) -> tuple[Path, Path]:
    """``count`` scans of SLOW_POINTS random points and the SLOW chain (about a second per scan)."""
    rng = np.random.default_rng(seed)
    scans = folder / "scans"
    scans.mkdir()
    for i in range(count):
        save_ply(Cloud(rng.normal(size=(SLOW_POINTS, 3))), scans / f"slow{i}.ply")
    chain = folder / "slow.mlx"
    chain.write_text(SLOW)
    return scans, chain


def test_a_dask_worker_killed_mid_scan_costs_that_scan_a_retry(tmp_path, cluster):
    scans, chain = _slow_batch(tmp_path, 3, seed=11)
    batch = subprocess.Popen([*CLI, "run", "--dask", cluster.address, "--reproducible", str(chain), str(scans),
                              "-o", str(tmp_path / "dask")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    dask_worker = _wait_for(lambda: next(iter(cluster.scan_subprocesses().values()), None), "a scan subprocess")
    os.kill(dask_worker, signal.SIGKILL)  # the dask worker process itself; its nanny starts another
    stdout, stderr = batch.communicate(timeout=240)
    assert batch.returncode == 0, stderr
    assert "3 ok, 0 failed" in stdout and stderr.count(": ok, 12000 -> 12000 points") == 3
    outputs = _digest(tmp_path / "dask")
    assert sorted(name for name in outputs if "/" not in name) == sorted(
        f"slow{i}{ext}" for i in range(3) for ext in (".ply", ".mlp", ".json"))


def test_an_interrupted_client_cancels_the_scans_keeps_whole_sets_and_exits_130(tmp_path, cluster):
    scans, chain = _slow_batch(tmp_path, 6, seed=12)
    out = tmp_path / "dask"
    before = set(cluster.scan_subprocesses())  # idle ones a worker kept from an earlier batch, if any
    batch = subprocess.Popen([*CLI, "run", "--dask", cluster.address, str(chain), str(scans), "-o", str(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    _wait_for(lambda: len(set(cluster.scan_subprocesses()) - before) == 2, "both workers on a scan of this batch")
    os.killpg(batch.pid, signal.SIGINT)
    stdout, stderr = batch.communicate(timeout=120)
    assert batch.returncode == 130, stderr
    assert "symfilter: interrupted by SIGINT" in stderr and "Traceback" not in stderr
    _wait_for(lambda: not set(cluster.scan_subprocesses()) - before, "the cancelled scans' subprocesses to end", 10)
    time.sleep(1)  # a scan committed after the client stopped would show now
    finished = {line.split(":")[0] for line in stderr.splitlines() if ": ok," in line}
    written = {p.name for p in out.iterdir()}
    assert written == {f"{Path(f).stem}{ext}" for f in finished for ext in ("", ".ply", ".mlp", ".json")}


def test_dask_local_starts_its_own_cluster_of_jobs_processes(tmp_path):
    chain = str(ROOT / "samples/chains/thesis.mlx")
    inputs = [str(ROOT / "samples/scans/box.ply"), str(ROOT / "samples/scans/house.ply")]
    local = _run("--jobs", "2", "--reproducible", chain, *inputs, "-o", str(tmp_path / "local"))
    dask = _run("--dask", "local", "--jobs", "2", "--reproducible", chain, *inputs, "-o", str(tmp_path / "dask"))
    assert local.returncode == dask.returncode == 0, dask.stderr
    assert _digest(tmp_path / "dask") == _digest(tmp_path / "local")
    assert _lines(dask.stderr) == _lines(local.stderr) and len(dask.stderr.splitlines()) == 2, dask.stderr  # no dask noise


def test_closing_our_local_cluster_quiets_dask_but_its_errors_show_while_scans_run():
    # closing a LocalCluster races its workers' heartbeats, which dask logs as ERROR tracebacks (once
    # on a busy machine); the race cannot be forced, so a worker plugin logs such an ERROR itself as its
    # worker closes, and the worker logs one while the batch runs
    code = ("import logging\n"
            "from distributed import WorkerPlugin\n"
            "from symfilter.plugin.cluster import DaskExecutor\n"
            "def shout(when):\n"
            "    logging.getLogger('distributed.worker').error('a dask ERROR %s', when)\n"
            "class ShoutAtTeardown(WorkerPlugin):\n"
            "    def teardown(self, worker):\n"
            "        shout('at close')\n"
            "executor = DaskExecutor.connect('local', 1)\n"
            "executor.client.register_plugin(ShoutAtTeardown())\n"
            "executor.client.run(shout, 'while scans run')\n"
            "executor.close()\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "a dask ERROR while scans run" in done.stderr and "a dask ERROR at close" not in done.stderr


def test_an_unreachable_scheduler_exits_2_in_one_line_before_anything_is_written(tmp_path):
    import socket

    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    start = time.monotonic()
    result = _run("--dask", f"tcp://127.0.0.1:{port}", str(ROOT / "samples/chains/thesis.mlx"),
                  str(ROOT / "samples/scans/box.ply"), "-o", str(tmp_path / "out"))
    assert result.returncode == 2 and time.monotonic() - start < 30
    assert result.stderr.splitlines() == [
        f"symfilter: error: cannot reach the dask scheduler at tcp://127.0.0.1:{port}: "
        f"Timed out trying to connect to tcp://127.0.0.1:{port} after 5 s"]
    assert not (tmp_path / "out").exists()


def test_without_dask_installed_the_option_exits_2_in_one_line(tmp_path):
    blocked = [sys.executable, "-c", "import sys; sys.modules['distributed'] = None; "  # import distributed fails
               "from symfilter.cli import main; sys.exit(main())"]
    result = subprocess.run([*blocked, "run", "--dask", "local", str(ROOT / "samples/chains/thesis.mlx"),
                             str(ROOT / "samples/scans/box.ply"), "-o", str(tmp_path / "out")],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert len(result.stderr.splitlines()) == 1 and "--dask needs dask.distributed" in result.stderr
    assert "pip install 'symfilter[dask]'" in result.stderr and not (tmp_path / "out").exists()


def test_jobs_with_a_scheduler_address_is_a_usage_error(tmp_path, cluster):
    result = _run("--dask", cluster.address, "--jobs", "2", str(ROOT / "samples/chains/thesis.mlx"),
                  str(ROOT / "samples/scans/box.ply"), "-o", str(tmp_path / "out"))
    assert result.returncode == 2 and "--jobs is for local workers and --dask local" in result.stderr
    assert not (tmp_path / "out").exists()


def test_help_documents_dask():
    text = " ".join(subprocess.run([*CLI, "run", "--help"], capture_output=True, text=True).stdout.split())
    assert "--dask ADDRESS" in text and "tcp://HOST:8786" in text and "`local`" in text
