# SPDX-License-Identifier: BSD-3-Clause
"""`symfilter run` under real faults: native crashes, killed and hung workers, signals, unwritable
and full output folders, colliding names, --resume. Scans are tiny and made here from a seed."""

from __future__ import annotations

import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from symfilter.cli import main
from symfilter.plugin import Cloud
from symfilter.plugin.batch import (LOGS_PREFIX, STAGING_PREFIX, WORKER_NAME, OutputCollision, output_stems,
                                    remove_stale_logs, sweep_stale_staging)
from symfilter.plugin.io import ply_bytes, save_ply
from symfilter.plugin.html_report import FAILURES_FILE

from batch_inputs import HULL, SLOW, SLOW_POINTS, blob, coincident, crashing_scans

VOXELIZE = '<FilterScript><filter name="Voxelize"/></FilterScript>'
CLI = [sys.executable, "-c", "import sys; from symfilter.cli import main; sys.exit(main())"]


def _chain(tmp_path: Path, text: str, name: str = "chain.mlx") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _run(*args: str):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def _errors(text: str) -> list[str]:
    return [line for line in text.splitlines() if ": error: " in line]


def _state(folder: Path) -> dict[str, tuple[int, int, str]]:
    """Every path under ``folder`` with inode, mtime and content hash: any write changes it."""
    state = {}
    for path in sorted(folder.rglob("*")):  # the run's failure record included: a resume must not rewrite it
        info = path.stat()
        digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else "dir"
        state[str(path.relative_to(folder))] = (info.st_ino, info.st_mtime_ns, digest)
    return state


def _assert_whole_sets(out: Path) -> set[str]:
    """Each stem's .ply, .mlp, .json and layer folder are there together or not at all; no staging."""
    assert not [p for p in out.iterdir() if p.name.startswith(STAGING_PREFIX)]
    assert not list(out.rglob("*.tmp"))
    stems = {p.stem for p in out.glob("*.ply")}
    for stem in stems:
        assert (out / f"{stem}.mlp").is_file() and (out / f"{stem}.json").is_file() and (out / stem).is_dir(), stem
        listed = [line.split('filename="')[1].split('"')[0] for line in (out / f"{stem}.mlp").read_text().splitlines()
                  if 'filename="' in line]
        assert sorted(listed) == sorted(f"{stem}/{p.name}" for p in (out / stem).iterdir())
    others = {p.name.rsplit(".", 1)[0] if p.is_file() else p.name for p in out.iterdir() if p.name != FAILURES_FILE}
    assert others == stems, others - stems  # no .json, .mlp or layer folder without its .ply
    return stems


# --- processes --------------------------------------------------------------------------------
def _processes() -> dict[int, tuple[str, int, float]]:
    """pid -> (name, parent pid, CPU seconds) of every process, from /proc."""
    table, tick = {}, os.sysconf("SC_CLK_TCK")
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            text = (entry / "stat").read_text()
        except OSError:
            continue
        name, fields = text[text.index("(") + 1:text.rindex(")")], text[text.rindex(")") + 2:].split()
        if fields[0] != "Z":
            table[int(entry.name)] = (name, int(fields[1]), (int(fields[11]) + int(fields[12])) / tick)
    return table


def _descendants(root: int) -> dict[int, tuple[str, int, float]]:
    table = _processes()
    found, frontier = {}, {root}
    while frontier:
        children = {pid for pid, (_, parent, _) in table.items() if parent in frontier and pid not in found}
        found.update({pid: table[pid] for pid in children})
        frontier = children
    return found


def _workers(root: int) -> dict[int, float]:
    return {pid: cpu for pid, (name, _, cpu) in _descendants(root).items() if name == WORKER_NAME}


def _wait_for(predicate, what: str, limit: float = 60.0):
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"gave up waiting for {what}")


def _busy_worker(root: int, cpu_seconds: float = 0.3, exclude: set[int] = frozenset()) -> int:
    """A worker that has spent ``cpu_seconds`` of CPU, i.e. is deep inside a slow scan."""
    def find():
        return next((pid for pid, cpu in _workers(root).items() if cpu >= cpu_seconds and pid not in exclude), None)
    return _wait_for(find, "a busy worker")


def _gone(pids) -> bool:
    return not set(pids) & set(_processes())


class _Batch:
    """`symfilter run` in its own process (and session), stderr read line by line."""

    def __init__(self, *args: str, preexec_fn=None):
        self.process = subprocess.Popen([*CLI, "run", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True, start_new_session=True, preexec_fn=preexec_fn)
        self.lines: list[str] = []

    def read_until(self, predicate) -> str:
        for line in self.process.stderr:
            self.lines.append(line.rstrip("\n"))
            if predicate(self.lines[-1]):
                return self.lines[-1]
        raise AssertionError(f"batch ended before the expected line; stderr: {self.lines}")

    def finish(self) -> tuple[int, str, str]:
        stdout, stderr = self.process.communicate(timeout=120)
        self.lines += stderr.splitlines()
        return self.process.returncode, stdout, "\n".join(self.lines)


# --- isolation ----------------------------------------------------------------------------------
def test_native_crash_in_a_builtin_fails_only_that_scan(tmp_path):
    rng = np.random.default_rng(11)
    scans = tmp_path / "scans"
    scans.mkdir()
    for i in range(3):
        blob(scans / f"good{i}.ply", rng)
        coincident(scans / f"line{i}.ply", rng)
    out = tmp_path / "out"
    result = _run("run", "--jobs", "2", str(_chain(tmp_path, HULL)), str(scans), "-o", str(out))
    assert result.exit_code == 1
    errors = _errors(result.stderr)
    assert len(errors) == 3 and all("line" in e and ": error: worker died (signal " in e for e in errors), errors
    assert all(int(e.split("signal ")[1].split(")")[0]) in (signal.SIGSEGV, signal.SIGABRT) for e in errors)
    assert "3 ok, 3 failed" in result.stdout
    assert _assert_whole_sets(out) == {"good0", "good1", "good2"}


def test_a_hung_scan_times_out_and_the_batch_goes_on(tmp_path):
    rng = np.random.default_rng(12)
    blob(tmp_path / "a_quick.ply", rng)
    blob(tmp_path / "b_slow.ply", rng, SLOW_POINTS * 4)
    blob(tmp_path / "c_quick.ply", rng)
    out = tmp_path / "out"
    result = _run("run", "--timeout", "0.5", str(_chain(tmp_path, SLOW)), str(tmp_path / "a_quick.ply"),
                  str(tmp_path / "b_slow.ply"), str(tmp_path / "c_quick.ply"), "-o", str(out))
    assert result.exit_code == 1
    assert _errors(result.stderr) == [f"{tmp_path / 'b_slow.ply'}: error: timed out after 0.5 s"]
    assert _assert_whole_sets(out) == {"a_quick", "c_quick"}


def test_a_worker_killed_from_outside_is_replaced_and_its_scan_retried_once(tmp_path):
    rng = np.random.default_rng(13)
    names = ["a.ply", "b_slow.ply", "c.ply", "d_slow.ply", "e.ply"]
    for name in names:
        blob(tmp_path / name, rng, SLOW_POINTS if "slow" in name else 40)
    out = tmp_path / "out"
    batch = _Batch(str(_chain(tmp_path, SLOW)), *[str(tmp_path / n) for n in names], "-o", str(out))
    root = batch.process.pid
    batch.read_until(lambda line: line.startswith(str(tmp_path / "a.ply")))
    os.kill(_busy_worker(root), signal.SIGKILL)  # on b: retried in a new worker
    batch.read_until(lambda line: line.startswith(str(tmp_path / "c.ply")))
    first = _busy_worker(root)
    os.kill(first, signal.SIGKILL)  # on d, then on d's retry: d fails
    os.kill(_busy_worker(root, exclude={first}), signal.SIGKILL)
    code, stdout, stderr = batch.finish()
    assert code == 1
    assert _errors(stderr) == [f"{tmp_path / 'd_slow.ply'}: error: worker died (signal 9)"]
    assert "4 ok, 1 failed; 2 retried in a new worker after theirs was killed" in stdout
    assert _assert_whole_sets(out) == {"a", "b_slow", "c", "e"}


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_an_interrupt_stops_workers_leaves_whole_sets_and_exits_130(tmp_path, signum):
    rng = np.random.default_rng(14)
    scans = tmp_path / "scans"
    scans.mkdir()
    for i in range(6):
        blob(scans / f"s{i}.ply", rng, SLOW_POINTS // 2)
    out = tmp_path / "out"
    batch = _Batch("--jobs", "2", str(_chain(tmp_path, SLOW)), str(scans), "-o", str(out))
    batch.read_until(lambda line: ": ok, " in line)
    _busy_worker(batch.process.pid, 0.1)
    helpers = set(_descendants(batch.process.pid))  # workers, forkserver, resource tracker
    assert len(set(_workers(batch.process.pid)) & helpers) == 2
    if signum != signal.SIGTERM:
        os.killpg(batch.process.pid, signum)  # what ^C or a closed terminal does: the whole process group
    else:
        os.kill(batch.process.pid, signum)  # the main process only
    code, stdout, stderr = batch.finish()
    assert code == 130
    assert f"interrupted by {signal.Signals(signum).name}" in stderr and "Traceback" not in stderr
    assert len(_assert_whole_sets(out)) < 6
    _wait_for(lambda: _gone(helpers), "workers to exit", 10)


def test_stopping_a_worker_waits_for_its_exit_even_when_the_forkserver_says_it_is_gone():
    """A SIGHUP to the group kills the forkserver too; it then reports every worker gone (its sentinels
    close) while they may still be writing into the staging folder the batch is about to remove (CI
    left ``.symfilter-staging-*`` behind once). ``stop`` must kill by the worker's own pidfd and wait."""
    import symfilter.plugin.batch as batch_module

    still_running = subprocess.Popen(["sleep", "60"])

    class ForkserverGone:  # what a forkserver-started Process says once its forkserver died
        pid = still_running.pid
        exitcode = 255

        def is_alive(self):
            return False

        def join(self, timeout=None):
            pass

        def kill(self):
            pass

    worker = batch_module._Worker.__new__(batch_module._Worker)
    worker.process, worker.conn = ForkserverGone(), type("Conn", (), {"close": lambda self: None})()
    worker.pidfd = batch_module._pidfd(still_running.pid)
    assert worker.pidfd is not None, "this test needs os.pidfd_open (Linux >= 5.3)"
    try:
        assert worker.running()
        worker.stop(kill=True)
        assert still_running.poll() is not None or still_running.wait(0.5) == -signal.SIGKILL
        assert worker.pidfd is None
    finally:
        still_running.kill()
        still_running.wait()


def test_a_worker_killed_just_after_its_result_loses_neither_that_result_nor_the_next_scan(tmp_path, monkeypatch):
    # the main process hands a worker its next scan as soon as it reports one; a worker killed in
    # between broke that send, and the result it had just reported was never counted (179 of 180)
    from symfilter.plugin import batch as batch_module

    rng = np.random.default_rng(16)
    for i in range(4):
        blob(tmp_path / f"s{i}.ply", rng)
    original, calls = batch_module._Worker.dispatch, []

    def dispatch_to_a_dead_worker_once(worker, *args):
        calls.append(worker.job)
        if len(calls) == 2:  # the second scan, sent right after the first one's result
            worker.process.kill()
            worker.process.join(30)
        return original(worker, *args)

    monkeypatch.setattr(batch_module._Worker, "dispatch", dispatch_to_a_dead_worker_once)
    out = tmp_path / "out"
    result = _run("run", "--jobs", "1", str(_chain(tmp_path, VOXELIZE)), *[str(tmp_path / f"s{i}.ply") for i in range(4)],
                  "-o", str(out))
    assert len(calls) == 5  # one send failed; its scan went to the next worker
    assert result.exit_code == 0 and "4 ok, 0 failed" in result.output and "retried" not in result.output
    assert len(_assert_whole_sets(out)) == 4


def test_workers_die_with_a_killed_batch_and_the_next_run_sweeps_its_staging(tmp_path):
    rng = np.random.default_rng(15)
    for i in range(3):
        blob(tmp_path / f"s{i}.ply", rng, SLOW_POINTS)
    out = tmp_path / "out"
    chain = _chain(tmp_path, SLOW)
    batch = _Batch("--jobs", "64", str(chain), *[str(tmp_path / f"s{i}.ply") for i in range(3)], "-o", str(out))
    _busy_worker(batch.process.pid, 0.1)
    assert 1 <= len(_workers(batch.process.pid)) <= min(3, len(os.sched_getaffinity(0)))  # --jobs is capped
    helpers = set(_descendants(batch.process.pid))
    os.kill(batch.process.pid, signal.SIGKILL)
    batch.finish()
    _wait_for(lambda: _gone(helpers), "orphaned workers to exit", 10)
    assert [p.name for p in out.iterdir() if p.name.startswith(STAGING_PREFIX)]  # nobody could clean up
    logs = list(Path(tempfile.gettempdir()).glob(f"{LOGS_PREFIX}{batch.process.pid}-*"))
    assert len(logs) == 1  # nor remove its workers' logs
    result = _run("run", str(_chain(tmp_path, VOXELIZE, "v.mlx")), str(tmp_path / "s0.ply"), "-o", str(out))
    assert result.exit_code == 0
    assert _assert_whole_sets(out) == {"s0"}
    assert not logs[0].exists()


def test_only_the_log_folders_of_processes_that_are_gone_are_removed(tmp_path):
    ended = subprocess.Popen([sys.executable, "-c", "pass"])
    ended.wait()
    folders = {name: tmp_path / f"{LOGS_PREFIX}{name}" for name in
               (f"{ended.pid}-abc", f"{os.getpid()}-def", f"{os.getppid()}-ghi", "xyz_12", "12x-jkl", "²-mno",
                "9" * 30 + "-pqr")}
    for folder in folders.values():
        folder.mkdir()
        (folder / "worker-1.log").write_text("log")
    target = tmp_path / "elsewhere"
    target.mkdir()
    (tmp_path / f"{LOGS_PREFIX}{ended.pid}-link").symlink_to(target)  # a link is not our folder
    (tmp_path / f"{LOGS_PREFIX}{ended.pid}-file").write_text("not a folder")
    others = []
    if os.geteuid() == 0:  # as root a folder can be given to another user: not ours, so kept
        others = [tmp_path / f"{LOGS_PREFIX}{ended.pid}-nobody"]
        others[0].mkdir()
        os.chown(others[0], 65534, 65534)
    assert remove_stale_logs(tmp_path) == [folders[f"{ended.pid}-abc"]]
    kept = sorted(f.name for n, f in folders.items() if n != f"{ended.pid}-abc")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [*kept, "elsewhere", f"{LOGS_PREFIX}{ended.pid}-link", f"{LOGS_PREFIX}{ended.pid}-file", *(o.name for o in others)])
    assert target.is_dir()


def test_workers_that_cannot_start_fail_the_scans_instead_of_hanging(tmp_path):
    # a script without the `if __name__ == "__main__"` guard: every worker re-runs it and dies starting
    blob(tmp_path / "a.ply", np.random.default_rng(26))
    script = tmp_path / "unguarded.py"
    script.write_text(
        "from pathlib import Path\n"
        "from symfilter.plugin.batch import run_batch\n"
        "from symfilter.plugin.mlx import parse_mlx\n"
        f"outcomes = run_batch(parse_mlx({VOXELIZE!r}), [Path({str(tmp_path / 'a.ply')!r})], "
        f"Path({str(tmp_path / 'out')!r}), report=print)\n")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"{tmp_path / 'a.ply'}: error: cannot start a worker process")
    assert not list((tmp_path / "out").iterdir())


# --- writing ------------------------------------------------------------------------------------
def test_paths_taken_by_files_or_folders_fail_one_scan_each(tmp_path):
    rng = np.random.default_rng(16)
    for name in ("a", "b", "c"):
        blob(tmp_path / f"{name}.ply", rng)
    out = tmp_path / "out"
    (out / "a.ply").mkdir(parents=True)  # a folder where a result goes
    (out / "b").write_text("a file where the layer folder goes")
    result = _run("run", str(_chain(tmp_path, VOXELIZE)), *[str(tmp_path / f"{n}.ply") for n in "abc"], "-o", str(out))
    assert result.exit_code == 1
    errors = _errors(result.stderr)
    assert errors == [f"{tmp_path / 'a.ply'}: error: cannot write a.ply: a folder of that name is in the way",
                      f"{tmp_path / 'b.ply'}: error: cannot write b/: a file of that name is in the way"]
    assert (out / "c.ply").is_file() and (out / "b").read_text().startswith("a file")
    assert not (out / "b.ply").exists() and not (out / "a.json").exists()


def test_an_output_folder_that_cannot_be_made_fails_every_scan_in_one_line(tmp_path):
    rng = np.random.default_rng(17)
    blob(tmp_path / "a.ply", rng)
    blob(tmp_path / "b.ply", rng)
    (tmp_path / "file").write_text("")
    out = tmp_path / "file" / "out"
    result = _run("run", str(_chain(tmp_path, VOXELIZE)), str(tmp_path / "a.ply"), str(tmp_path / "b.ply"), "-o", str(out))
    assert result.exit_code == 1
    assert _errors(result.stderr) == [f"{tmp_path / n}: error: cannot write in {out}: Not a directory" for n in ("a.ply", "b.ply")]
    assert "Traceback" not in result.stderr + result.stdout


def test_a_read_only_output_folder_fails_every_scan_in_one_line(tmp_path):
    """As an unprivileged user (root ignores permissions: as root, the CLI runs as `nobody`)."""
    as_root = os.geteuid() == 0
    if as_root and shutil.which("setpriv") is None:
        pytest.skip("running as root without setpriv to become an unprivileged user")
    folder = Path(tempfile.mkdtemp(prefix="sf-ro-", dir="/tmp")) if as_root else tmp_path
    try:
        folder.chmod(0o755)
        blob(folder / "a.ply", np.random.default_rng(18))
        (folder / "a.ply").chmod(0o644)
        chain = _chain(folder, VOXELIZE)
        chain.chmod(0o644)
        out = folder / "out"
        out.mkdir()
        out.chmod(0o555)
        command = [sys.executable, "-c", "from symfilter.cli import main; main()", "run", str(chain),
                   str(folder / "a.ply"), "-o", str(out)]
        if as_root:
            home = folder / "home"
            home.mkdir(mode=0o777)
            home.chmod(0o777)
            command = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", *command]
            env = {**os.environ, "HOME": str(home)}
        else:
            env = dict(os.environ)
        result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env, cwd=folder)
        assert result.returncode == 1, result.stderr
        assert _errors(result.stderr) == [f"{folder / 'a.ply'}: error: cannot write in {out}: Permission denied"]
        assert not list(out.iterdir())
    finally:
        if as_root:
            (folder / "out").chmod(0o755)
            shutil.rmtree(folder, ignore_errors=True)


def test_a_full_disk_fails_the_scan_that_does_not_fit(tmp_path):
    rng = np.random.default_rng(19)
    blob(tmp_path / "big.ply", rng, 5000)  # 5000 points * 3 doubles: over the limit
    blob(tmp_path / "small.ply", rng)
    out = tmp_path / "out"
    limit = 64 * 1024

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))  # `ulimit -f 64`: writes past it fail

    batch = _Batch(str(_chain(tmp_path, VOXELIZE)), str(tmp_path / "big.ply"), str(tmp_path / "small.ply"),
                   "-o", str(out), preexec_fn=small_files)
    code, stdout, stderr = batch.finish()
    assert code == 1, stderr
    errors = _errors(stderr)
    assert len(errors) == 1 and errors[0].startswith(f"{tmp_path / 'big.ply'}: error: cannot write big/")
    assert errors[0].endswith("File too large")
    assert "1 ok, 1 failed" in stdout
    assert _assert_whole_sets(out) == {"small"}


def test_long_stems_fit_up_to_the_file_name_limit(tmp_path):
    rng = np.random.default_rng(20)
    fits, too_long = "f" * 250, "t" * 251  # 250 + ".json" = 255 bytes, the usual NAME_MAX
    for stem in (fits, too_long):  # written directly: save_ply's temporary name would be too long
        (tmp_path / f"{stem}.ply").write_bytes(ply_bytes(Cloud(rng.normal(size=(40, 3)))))
    out = tmp_path / "out"
    result = _run("run", str(_chain(tmp_path, VOXELIZE)), str(tmp_path), "-o", str(out))
    assert result.exit_code == 1
    errors = _errors(result.stderr)
    assert len(errors) == 1 and too_long in errors[0] and errors[0].endswith("File name too long")
    assert _assert_whole_sets(out) == {fits}


def test_a_rerun_replaces_the_whole_layer_folder(tmp_path):
    blob(tmp_path / "a.ply", np.random.default_rng(21))
    out = tmp_path / "out"
    chain = str(_chain(tmp_path, VOXELIZE))
    assert _run("run", chain, str(tmp_path / "a.ply"), "-o", str(out)).exit_code == 0
    (out / "a" / "07-from-a-longer-chain.ply").write_bytes(b"stale")
    assert _run("run", chain, str(tmp_path / "a.ply"), "-o", str(out)).exit_code == 0
    assert _assert_whole_sets(out) == {"a"}


# --- names --------------------------------------------------------------------------------------
def test_output_stems_never_collide(tmp_path):
    def stems(*names):
        return output_stems([tmp_path / n for n in names])

    assert stems("x/box.ply", "x/cylinder.pcd") == ["box", "cylinder"]  # the common case is unchanged
    shared = stems("a/x/scan.ply", "b/x/scan.ply")
    assert len(set(shared)) == 2 and all(s.startswith("scan-") and len(s) == 13 for s in shared)
    typed = stems("box.ply", "box.pcd", "box_ply.xyz")
    assert typed[2] == "box_ply" and len(set(typed)) == 3
    assert len({s.casefold() for s in stems("Box.ply", "box.ply")}) == 2  # case-insensitive file systems
    # the suffix depends on the path below the shared folder, not on how that folder is spelled
    assert stems("a/x/scan.ply", "b/x/scan.ply") == output_stems([Path("/elsewhere/a/x/scan.ply"),
                                                                   Path("/elsewhere/b/x/scan.ply")])
    clash = shared[0] + ".ply"
    with pytest.raises(OutputCollision, match="would both write"):
        stems("a/x/scan.ply", "b/x/scan.ply", clash)
    with pytest.raises(OutputCollision, match="box.ply"):
        stems("box.ply", "box.ply.ply")


def test_colliding_inputs_get_separate_outputs_or_are_refused_before_any_work(tmp_path):
    rng = np.random.default_rng(22)
    for relative in ("a/x/scan.ply", "b/x/scan.ply"):
        (tmp_path / relative).parent.mkdir(parents=True, exist_ok=True)
        blob(tmp_path / relative, rng)
    out = tmp_path / "out"
    chain = str(_chain(tmp_path, VOXELIZE))
    result = _run("run", chain, str(tmp_path / "a"), str(tmp_path / "b"), "-o", str(out))
    assert result.exit_code == 0
    stems = _assert_whole_sets(out)
    assert len(stems) == 2
    inputs = {json.loads((out / f"{s}.json").read_text())["input"] for s in stems}
    assert inputs == {str(tmp_path / "a/x/scan.ply"), str(tmp_path / "b/x/scan.ply")}
    clash = tmp_path / "c" / f"{sorted(stems)[0]}.ply"
    clash.parent.mkdir()
    blob(clash, rng)
    refused = _run("run", chain, str(tmp_path / "a"), str(tmp_path / "b"), str(clash), "-o", str(tmp_path / "o2"))
    assert refused.exit_code == 2
    assert refused.stderr.count("\n") == 1 and "would both write" in refused.stderr
    assert not (tmp_path / "o2").exists()


# --- resume -------------------------------------------------------------------------------------
def test_resume_skips_complete_matching_outputs_and_writes_nothing_for_them(tmp_path):
    rng = np.random.default_rng(23)
    scans = tmp_path / "scans"
    scans.mkdir()
    for i in range(4):
        blob(scans / f"s{i}.ply", rng)
    out = tmp_path / "out"
    chain = _chain(tmp_path, VOXELIZE)
    assert _run("run", "--reproducible", str(chain), str(scans), "-o", str(out)).exit_code == 0
    report = json.loads((out / "s0.json").read_text())
    assert report["input_sha256"] == hashlib.sha256((scans / "s0.ply").read_bytes()).hexdigest()
    assert len(report["chain_sha256"]) == 64
    before = _state(out)
    again = _run("run", "--resume", "--reproducible", str(chain), str(scans), "-o", str(out))
    assert again.exit_code == 0 and "0 ok, 0 failed, 4 skipped (outputs up to date)" in again.stdout
    assert _state(out) == before
    blob(scans / "s1.ply", rng)  # new content
    (out / "s2.ply").unlink()  # an incomplete set
    partly = _run("run", "--resume", "--reproducible", str(chain), str(scans), "-o", str(out))
    assert "2 ok, 0 failed, 2 skipped" in partly.stdout
    after = _state(out)
    assert {k for k in after if after[k] != before.get(k)} == {
        "s1.ply", "s1.json", "s1.mlp", "s1", "s1/00-s1.ply", "s2.ply", "s2.json", "s2.mlp", "s2", "s2/00-s2.ply"}
    other = _chain(tmp_path, VOXELIZE.replace("<filter", '<filter name="Add Noise"/><filter'), "other.mlx")
    assert "4 ok" in _run("run", "--resume", str(other), str(scans), "-o", str(out)).stdout  # a new chain runs all


# --- small things ---------------------------------------------------------------------------------
def test_a_fifo_input_is_refused_in_one_line(tmp_path):
    fifo = tmp_path / "scan.ply"
    os.mkfifo(fifo)
    result = _run("run", str(_chain(tmp_path, VOXELIZE)), str(fifo), "-o", str(tmp_path / "out"))
    assert result.exit_code == 2
    assert result.stderr == f"symfilter: error: {fifo}: not a regular file or folder (a FIFO); give scans as files\n"


def test_report_on_a_malformed_json_says_so_in_one_line(tmp_path):
    blob(tmp_path / "a.ply", np.random.default_rng(24))
    out = tmp_path / "out"
    assert _run("run", str(_chain(tmp_path, VOXELIZE)), str(tmp_path / "a.ply"), "-o", str(out)).exit_code == 0
    (out / "broken.json").write_text("{not json")
    (out / "broken.ply").write_bytes(b"")
    (out / "list.json").write_text("[1, 2]")
    (out / "list.ply").write_bytes(b"")
    (out / "orphan.json").write_text("{}")  # no .ply: an incomplete set is not listed
    result = _run("report", str(out))
    assert result.exit_code == 1
    assert result.stderr.splitlines() == [f"symfilter: error: {out / 'broken.json'}: not a symfilter report (invalid JSON)",
                                          f"symfilter: error: {out / 'list.json'}: not a symfilter report (not an object)"]
    assert [row.split()[0] for row in result.stdout.splitlines()[1:]] == ["a"]


def test_chain_output_under_a_file_is_one_line(tmp_path):
    (tmp_path / "file").write_text("")
    result = _run("chain", "-o", str(tmp_path / "file" / "x.mlx"), "voxelize")
    assert result.exit_code == 2
    assert result.stderr == (f"symfilter: error: cannot write {tmp_path / 'file' / 'x.mlx'}: "
                             f"{tmp_path / 'file'} is a file, not a folder\n")


def test_warnings_inside_a_scan_go_to_its_report_not_the_terminal(tmp_path):
    # coordinates near 1e200 overflow numpy in the thesis chain's plane search
    save_ply(Cloud(np.random.default_rng(25).normal(size=(100, 3)) * 1e200), tmp_path / "huge.ply")
    thesis = Path(__file__).resolve().parents[2] / "samples" / "chains" / "thesis.mlx"
    out = tmp_path / "out"
    result = _run("run", str(thesis), str(tmp_path / "huge.ply"), "-o", str(out))
    assert "Warning" not in result.stderr + result.stdout
    if result.exit_code == 0:  # a reader with a coordinate range may refuse the scan instead
        warned = json.loads((out / "huge.json").read_text())["warnings"]
        assert any(w.startswith("RuntimeWarning: overflow") for w in warned), warned
    else:
        assert len(_errors(result.stderr)) == 1


def test_help_documents_the_exit_codes():
    text = " ".join(_run("run", "--help").stdout.split())
    assert "0 all scans ok" in text and "1 some scans failed" in text and "2 bad chain or usage" in text
    assert "130 interrupted" in text and "--timeout" in text and "--resume" in text


# --- acceptance -----------------------------------------------------------------------------------
def test_200_scans_with_native_crashes_and_a_killed_worker_then_resume(tmp_path):
    scans, crashing = crashing_scans(tmp_path, 200, 20, np.random.default_rng(2024))
    out = tmp_path / "out"
    chain = str(_chain(tmp_path, HULL))
    batch = _Batch("--jobs", "2", "--reproducible", chain, str(scans), "-o", str(out))
    seen = 0

    def counted(line: str) -> bool:
        nonlocal seen
        seen += 1
        return seen == 40

    batch.read_until(counted)
    killed = None
    while killed is None:
        pid = next(iter(_wait_for(lambda: _workers(batch.process.pid), "a worker")))
        try:
            os.kill(pid, signal.SIGKILL)
            killed = pid
        except ProcessLookupError:  # it just crashed on a collinear scan and is being replaced
            pass
    code, stdout, stderr = batch.finish()
    assert code == 1
    errors = _errors(stderr)
    assert len(errors) == 20 and all(": error: worker died (signal " in e for e in errors)
    assert {int(e.split("scan")[-1][:3]) for e in errors} == crashing
    assert stdout.splitlines()[-2].startswith("180 ok, 20 failed")
    assert len(_assert_whole_sets(out)) == 180
    before = _state(out)
    again = _run("run", "--resume", "--jobs", "2", "--reproducible", chain, str(scans), "-o", str(out))
    assert again.exit_code == 1
    assert len(_errors(again.stderr)) == 20 and again.stderr.count("skipped, outputs up to date") == 180
    assert "0 ok, 20 failed, 180 skipped (outputs up to date)" in again.stdout
    assert _state(out) == before


def test_a_staging_folder_with_a_pid_no_process_can_have_is_left_alone(tmp_path):
    ended = subprocess.Popen([sys.executable, "-c", "pass"])
    ended.wait()
    for name in (f"{ended.pid}-a", "9" * 30 + "-b", f"{os.getpid()}-c"):
        (tmp_path / f"{STAGING_PREFIX}{name}").mkdir()
    sweep_stale_staging(tmp_path)  # a 30-digit pid raised OverflowError in os.kill before
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{STAGING_PREFIX}{n}" for n in sorted(("9" * 30 + "-b", f"{os.getpid()}-c"))]
