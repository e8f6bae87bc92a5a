# SPDX-License-Identifier: BSD-3-Clause
"""Running a chain over many scans: discovery, unique output names, isolated workers, output sets
committed all together, resume, reports.

Every scan runs in a worker process (also with one job), so a native crash, a hang or the OS
killing a worker costs that scan only. A worker stages a scan's files in a hidden folder inside
the output folder; the main process moves them into place with renames, the result PLY last, so a
``STEM.ply`` marks a complete output set.
"""

from __future__ import annotations

import errno
import hashlib
import itertools
import json
import os
import re
import resource
import secrets
import shutil
import signal
import stat
import sys
import tempfile
import threading
import time
import warnings
from collections import deque
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Iterable
from xml.sax.saxutils import quoteattr

import numpy as np

from symfilter.plugin.cloud import Cloud, Document
from symfilter.plugin.engine import Engine, result_cloud  # noqa: F401  (result_cloud: importable from here)
from symfilter.plugin.io import (DEFAULT_MAX_FILE_MB, DEFAULT_MAX_POINTS, DEPTH_SUFFIX, ScanError, frame_files,
                                 is_depth_frame, is_depth_png, is_scan_file, load_scan, ply_bytes, safe_name,
                                 shown_path)
from symfilter.plugin.mlx import Chain, parse_mlx
from symfilter.plugin.script import FilterError

TIMING_KEYS = ("seconds", "peak_memory_mb")
DEFAULT_TIMEOUT = 600.0
STAGING_PREFIX = ".symfilter-staging-"
WORKER_NAME = "symfilter-work"
#: Signals that come from outside the scan (OOM killer, an operator): the scan is retried once.
_EXTERNAL_SIGNALS = (signal.SIGKILL, signal.SIGTERM)
#: Consecutive workers that die before they are ready, after which the batch gives up on workers.
_MAX_START_FAILURES = 3
#: Seconds a new worker may take to report ready (it forks from a preloaded server: milliseconds).
_START_SECONDS = 120.0


class OutputCollision(ValueError):
    """Two inputs would write the same output name."""


class BatchInterrupted(Exception):
    """SIGINT, SIGTERM or SIGHUP stopped the batch; ``outcomes`` holds the scans finished before it."""

    def __init__(self, signum: int, outcomes: list["ScanOutcome"]):
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum, self.outcomes = signum, outcomes


def discover(inputs: Iterable[str | os.PathLike], camera: dict[str, float] | None = None) -> list[Path]:
    """Files among ``inputs`` (folders recursed: known extensions and RGB-D depth images; with
    intrinsics in ``camera``, every 16-bit greyscale PNG but ``NAME-color.png``), sorted, without repeats."""
    found: list[Path] = []
    for item in map(Path, inputs):
        if item.is_dir():
            found += sorted(p for p in item.rglob("*") if p.is_file() and is_scan_file(p, camera)
                            and not _colour_png(p)
                            and not any(part.startswith(".") for part in p.relative_to(item).parts))
        else:
            found.append(item)
    unique, seen = [], set()
    for path in found:
        key = path.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(path)
    return unique


def _colour_png(path: Path) -> bool:
    """A PNG found by ``--intrinsics`` that is no depth image (not 16-bit greyscale: a TUM dataset's
    rgb/ beside its depth/); a ``NAME-depth.png`` is always tried, so a bad one fails loudly."""
    name = path.name.lower()
    return name.endswith(".png") and not name.endswith(DEPTH_SUFFIX) and not is_depth_png(path)


def output_names(stem: str) -> tuple[str, ...]:
    """The names one scan owns in the output folder: the layer folder and three files."""
    return (stem, f"{stem}.ply", f"{stem}.mlp", f"{stem}.json")


def output_stems(paths: list[Path]) -> list[str]:
    """One output name per scan that no other scan of the batch can share.

    A stem unique in the batch (compared case-insensitively, as some file systems do) is kept as
    it is; scans sharing a stem (``a/x/scan.ply`` and ``b/x/scan.ply``, ``box.ply`` and ``box.pcd``)
    each get ``-`` and 8 hex digits of the SHA-256 of their path relative to the group's common
    folder, which does not depend on how that folder was spelled on the command line.

    Raises
    ------
    OutputCollision
        If two scans would still write one name (a file called ``box-1a2b3c4d.ply`` next to two
        ``box`` scans, or ``box`` and ``box.ply.ply``).
    """
    groups: dict[str, list[int]] = {}
    for index, path in enumerate(paths):
        groups.setdefault(path.stem.casefold(), []).append(index)
    stems = [safe_name(p.stem) for p in paths]  # a non-UTF-8 name must still fit a JSON, an .mlp and a PLY header
    for members in groups.values():
        if len(members) == 1:
            continue
        absolute = [os.path.abspath(paths[i]) for i in members]
        common = os.path.commonpath(absolute)
        for i, full in zip(members, absolute):
            relative = Path(os.path.relpath(full, common)).as_posix()
            stems[i] = f"{safe_name(paths[i].stem)}-{hashlib.sha256(os.fsencode(relative)).hexdigest()[:8]}"
    owner: dict[str, int] = {}
    for index, stem in enumerate(stems):
        if stem.startswith(STAGING_PREFIX) or not stem.strip(". "):
            raise OutputCollision(f"{paths[index]}: cannot name outputs after {stem!r}; rename the file")
        for name in output_names(stem):
            other = owner.setdefault(name.casefold(), index)
            if other != index:
                raise OutputCollision(f"{paths[other]} and {paths[index]} would both write {name}; rename one")
    return stems


def file_sha256(path: str | os.PathLike) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def input_sha256(path: str | os.PathLike, camera: dict[str, float] | None = None) -> str:
    """The input's hash: its file's, and for a depth frame also its camera_params.json's and colour
    image's (a changed intrinsic or colour must run the frame again under --resume)."""
    digest = file_sha256(path)
    if not is_depth_frame(Path(path), camera):
        return digest
    parts = [digest] + [f"{companion.name} {file_sha256(companion)}" for companion in frame_files(Path(path))]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def chain_sha256(chain: Chain) -> str:
    """The hash of the chain as the workers run it (its canonical .mlx, not the file's spelling)."""
    return hashlib.sha256(chain.to_mlx().encode()).hexdigest()


def _layer_file(index: int, name: str) -> str:
    # the index keeps names unique, so a long layer name can be cut to stay within NAME_MAX
    return f"{index:02d}-{re.sub(r'[^A-Za-z0-9_.-]+', '_', name)[:200]}.ply"


#: Colour of the synthesized points in the project's layer files (MeshLab draws vertex colours).
SYNTHESIZED_RGB = (0.85, 0.1, 0.1)


def project_layers(doc: Document) -> list[Cloud]:
    """The layers of the MeshLab project: each object layer that got synthesized points is split
    into its observed points and ``NAME-synthesized`` (drawn red), so MeshLab shows what was added
    at a glance and either can be hidden; the merged result PLY keeps every point's own colour."""
    layers = []
    for layer in doc.layers:
        added = layer.attr("synthesized") > 0
        if layer.role != "object" or not added.any() or added.all() or layer.faces is not None and len(layer.faces):
            layers.append(layer)
            continue
        synthesized = layer.select(added)
        layers += [layer.select(~added), synthesized.replace(
            name=f"{layer.name}-synthesized", colors=np.tile(SYNTHESIZED_RGB, (len(synthesized), 1)))]
    return layers


def project_xml(stem: str, doc: Document) -> str:
    """A MeshLab project (.mlp) listing every layer file (:func:`project_layers`); aux layers start hidden."""
    lines = ["<!DOCTYPE MeshLabDocument>", "<MeshLabProject>", " <MeshGroup>"]
    for index, layer in enumerate(project_layers(doc)):
        filename = f"{stem}/{_layer_file(index, layer.name)}"
        visible = "0" if layer.role == "aux" and not layer.name.endswith(("-corners", "-mirrors")) else "1"
        lines += [f"  <MLMesh visible=\"{visible}\" label={quoteattr(layer.name)} filename={quoteattr(filename)}>",
                  "   <MLMatrix44>", "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1 ", "</MLMatrix44>", "  </MLMesh>"]
    lines += [" </MeshGroup>", " <RasterGroup/>", "</MeshLabProject>", ""]
    return "\n".join(lines)


@dataclass
class ScanOutcome:
    path: str
    stem: str
    ok: bool
    message: str = ""
    points_in: int = 0
    points_out: int = 0
    seconds: float = 0.0
    skipped: bool = False  # --resume found its complete outputs
    attempts: int = 1      # 2 when its first worker was killed from outside
    notices: tuple[str, ...] = ()  # one line each from a filter that left the scan as it was (no table, ...)


class OutputError(OSError):
    """Outputs that cannot be written; the message is one line naming the output."""


def build_outputs(path: Path, stem: str, chain: Chain, *, chain_hash: str | None = None, reproducible: bool = False,
                  max_file_mb: float = DEFAULT_MAX_FILE_MB, max_points: int = DEFAULT_MAX_POINTS,
                  camera: dict[str, float] | None = None,
                  progress: Callable[[int, Any], None] | None = None) -> tuple[ScanOutcome, dict[str, bytes] | None]:
    """Load one scan and run the chain; return its outcome and every output file's bytes (None on failure).
    ``camera``: depth-image intrinsics and scale given on the command line (see :func:`load_scan`).

    Warnings raised on the way (numpy on a degenerate cloud, ...) go into the JSON report under
    ``warnings`` instead of the terminal.
    """
    start = time.perf_counter()

    def failed(message: str) -> tuple[ScanOutcome, None]:
        return ScanOutcome(str(path), stem, False, message, seconds=time.perf_counter() - start), None

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.simplefilter("ignore", PendingDeprecationWarning)
            cloud = load_scan(path, max_file_mb=max_file_mb, max_points=max_points, camera=camera)
            input_hash = input_sha256(path, camera)
            run = Engine(chain).run(Document([cloud.replace(name=stem)], source=str(path)), progress=progress)
            doc, entries, result = run.document, run.reports, run.result()
        payload = {  # everything is serialised before anything is written
            f"{stem}/{_layer_file(i, layer.name)}": ply_bytes(layer) for i, layer in enumerate(project_layers(doc))}
        report = {
            "input": str(path), "input_sha256": input_hash, "chain": chain.source,
            "chain_sha256": chain_hash or chain_sha256(chain), "points_in": len(cloud),
            "dropped_nonfinite": int(cloud.meta.get("dropped_nonfinite", 0)),
            "viewpoint": None if doc.viewpoint is None else doc.viewpoint.tolist(),
            "points_out": len(result), "synthesized": int(result.attrs["synthesized"].sum()),
            "filters": entries, "seconds": round(time.perf_counter() - start, 4),
            "peak_memory_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        }
        if _camera_of(path, camera):
            report["camera_options"] = camera
        if caught:
            report["warnings"] = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
        if reproducible:
            report = _without_timings(report)
        payload[f"{stem}.mlp"] = project_xml(stem, doc).encode()
        payload[f"{stem}.json"] = (json.dumps(report, indent=1, sort_keys=True, allow_nan=False) + "\n").encode()
        payload[f"{stem}.ply"] = ply_bytes(result)
    except (ScanError, FilterError) as error:
        return failed(str(error))
    except MemoryError:
        return failed("out of memory")
    except OSError as error:
        return failed(f"cannot read: {error.strerror or error}")
    except Exception as error:  # a bug must not stop the batch; name it plainly
        return failed(f"internal error: {type(error).__name__}: {error}")
    notices = tuple(item["notice"] for entry in entries for item in entry.get("explain", []) if item.get("notice"))
    return ScanOutcome(str(path), stem, True, "ok", len(cloud), len(result), time.perf_counter() - start,
                       notices=notices), payload


def stage_outputs(payload: dict[str, bytes], stage_dir: Path) -> None:
    """Write the output files under ``stage_dir`` (a private folder inside the output folder)."""
    for relative, data in payload.items():
        target = stage_dir / relative
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            with open(target, "xb") as stream:
                stream.write(data)
        except OSError as error:
            raise OutputError(error.errno, f"cannot write {relative}: {error.strerror or error}") from None


def stage_scan(path: Path, stem: str, chain: Chain, stage_dir: Path, **options: Any) -> ScanOutcome:
    """Build one scan's outputs and write them to ``stage_dir``; a failure is an outcome, not an exception."""
    outcome, payload = build_outputs(path, stem, chain, **options)
    if payload is None:
        return outcome
    try:
        stage_outputs(payload, stage_dir)
    except OutputError as error:
        return replace(outcome, ok=False, message=error.strerror, points_in=0, points_out=0)
    return outcome


def commit_outputs(stage_dir: Path, out_dir: Path, stem: str) -> None:
    """Move a staged output set into ``out_dir`` with renames, the result PLY last.

    The old set is moved aside first, its PLY first, and the new PLY lands last, so at every instant
    either a complete set stands under ``STEM.ply`` or no ``STEM.ply`` does; when a rename fails the
    old set is put back. The layer folder is replaced whole: no old layer file survives a rerun with
    a shorter chain.
    """
    layers, ply, mlp, report = (out_dir / name for name in output_names(stem))
    for target in (ply, mlp, report):
        if target.is_dir() and not target.is_symlink():
            raise OutputError(errno.EISDIR, f"cannot write {target.name}: a folder of that name is in the way")
    if (layers.exists() or layers.is_symlink()) and not (layers.is_dir() and not layers.is_symlink()):
        raise OutputError(errno.ENOTDIR, f"cannot write {stem}/: a file of that name is in the way")
    previous = stage_dir / ".previous"  # the old set, moved aside whole, back in place if a rename fails
    moved: list[Path] = []
    installed: list[Path] = []
    step = ply.name
    try:
        previous.mkdir()
        for target in (ply, layers, mlp, report):  # the PLY first: no complete set is marked from here on
            if target.exists() or target.is_symlink():
                step = target.name
                os.rename(target, previous / target.name)
                moved.append(target)
        step = f"{stem}/"
        if (stage_dir / stem).is_dir():
            os.rename(stage_dir / stem, layers)
        else:  # a chain that left no layer still gets its (empty) folder: the set is always four
            layers.mkdir()
        installed.append(layers)
        for target in (mlp, report, ply):
            step = target.name
            os.replace(stage_dir / target.name, target)
            installed.append(target)
    except OSError as error:
        _put_back(moved, installed, previous)
        raise OutputError(error.errno, f"cannot write {step}: {error.strerror or error}") from None


def _put_back(moved: list[Path], installed: list[Path], previous: Path) -> None:
    """After a failed commit: take out what was installed of the new set and rename the old one back,
    its PLY last, as far as the file system lets us (a rerun that fails keeps the result it found)."""
    for target in installed:
        try:
            shutil.rmtree(target) if target.is_dir() and not target.is_symlink() else target.unlink()
        except OSError:
            pass
    for target in sorted(moved, key=lambda path: path.suffix == ".ply"):
        try:
            os.rename(previous / target.name, target)
        except OSError:
            pass


def _commit(outcome: ScanOutcome, stage_dir: Path, out_dir: Path) -> ScanOutcome:
    """Commit with SIGINT, SIGTERM and SIGHUP held back, so an interrupt never splits a set (a few renames)."""
    held = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        commit_outputs(stage_dir, out_dir, outcome.stem)
    except OutputError as error:
        return replace(outcome, ok=False, message=error.strerror, points_in=0, points_out=0)
    finally:
        shutil.rmtree(stage_dir, ignore_errors=True)
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    return outcome


def process_scan(path: Path, stem: str, chain: Chain, out_dir: Path, **options: Any) -> ScanOutcome:
    """Load one scan, run the chain in this process and write its output set (nothing if it fails)."""
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        stage_dir = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}-", dir=out_dir))
    except OSError as error:
        return ScanOutcome(str(path), stem, False, f"cannot write in {out_dir}: {error.strerror or error}")
    try:
        outcome = stage_scan(Path(path), stem, chain, stage_dir, **options)
        return _commit(outcome, stage_dir, out_dir) if outcome.ok else outcome
    finally:
        shutil.rmtree(stage_dir, ignore_errors=True)


def _without_timings(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def _camera_of(path: Path, camera: dict[str, float] | None) -> dict[str, float] | None:
    """The camera options that shape ``path``'s cloud: ``camera`` for a depth image, None otherwise."""
    return camera if camera and is_depth_frame(path, camera) else None


def completed_outcome(path: Path, stem: str, out_dir: Path, chain_hash: str,
                      camera: dict[str, float] | None = None) -> ScanOutcome | None:
    """The outcome of an earlier run if its complete output set matches this input, chain and camera options."""
    import defusedxml.ElementTree as SafeET

    layers, ply, mlp, report_path = (out_dir / name for name in output_names(stem))
    try:
        if not (layers.is_dir() and ply.is_file() and mlp.is_file() and report_path.is_file()):
            return None
        report = json.loads(report_path.read_text())
        if report.get("chain_sha256") != chain_hash or report.get("input_sha256") != input_sha256(path, camera):
            return None
        if (report.get("camera_options") or None) != _camera_of(path, camera):
            return None
        listed = [mesh.get("filename", "") for mesh in SafeET.fromstring(mlp.read_bytes()).iter("MLMesh")]
        if not listed or not all((out_dir / name).is_file() for name in listed):
            return None
        return ScanOutcome(str(path), stem, True, "up to date", int(report.get("points_in", 0)),
                           int(report.get("points_out", 0)), skipped=True)
    except Exception:  # an unreadable or foreign file means "not done": the scan runs again
        return None


def sweep_stale_staging(out_dir: Path) -> None:
    """Remove staging folders left by runs that died (their process no longer exists)."""
    for entry in out_dir.glob(STAGING_PREFIX + "*"):
        if entry.is_dir() and _owner_gone(entry.name, STAGING_PREFIX):
            shutil.rmtree(entry, ignore_errors=True)


def _owner_gone(name: str, prefix: str) -> bool:
    """Whether a folder named ``prefix`` + PID + ``-...`` was made by a process that no longer runs (False
    for any other name, for this process, and for a PID no process can have)."""
    match = re.match(re.escape(prefix) + r"(\d{1,10})-", name, re.ASCII)
    if match is None or int(match.group(1)) == os.getpid():
        return False
    try:
        return not _alive(int(match.group(1)))
    except OverflowError:
        return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


# --- isolated workers -------------------------------------------------------------------------
_CONTEXT = None


def _pidfd(pid: int) -> int | None:
    """A pidfd of the worker ``pid`` (readable once it exits), or None where the system has none."""
    try:
        return os.pidfd_open(pid)
    except (AttributeError, OSError):  # not Linux >= 5.3, or the worker already exited and was reaped
        return None


def _exited(pidfd: int, seconds: float | None) -> bool:
    """Whether the process of ``pidfd`` exits within ``seconds`` (None: wait for it)."""
    from multiprocessing.connection import wait  # poll-based: no select() limit on fd numbers

    return bool(wait([pidfd], seconds))


def _context(preload: tuple[str, ...] = ()):
    """The forkserver context: a clean server preloads the heavy modules once, workers fork from it.

    open3d and pymeshlab are not fork-safe after use, so workers never fork from this process; a
    forkserver worker starts in milliseconds instead of the ~1.5 s a spawned one spends importing.
    ``preload`` adds modules the first call's process needs in its workers: each worker re-runs
    the main script before its first job (Python 3.11 cannot preload ``__main__``), and under
    ``dask worker`` that script imports dask (0.25 s per worker unless the server has it).
    """
    global _CONTEXT
    if _CONTEXT is None:
        import multiprocessing

        _CONTEXT = multiprocessing.get_context("forkserver")
        _CONTEXT.set_forkserver_preload(["symfilter.plugin.batch", "symfilter.filters", "pymeshlab", "open3d",
                                         *preload])
    return _CONTEXT


def _become_worker(log_path: str) -> None:
    for name in ("SIGINT", "SIGHUP"):  # a terminal signals the whole group; the main process decides
        signal.signal(getattr(signal, name), signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a file size limit becomes an EFBIG error, not a kill
    try:  # a native crash ends the worker at once: no core file of a 300 MB process to write first
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    except (ValueError, OSError):
        pass
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG: die with the forkserver (and so the batch)
        libc.prctl(15, ctypes.c_char_p(WORKER_NAME.encode()), 0, 0, 0)  # PR_SET_NAME, shown by ps and top
    except (OSError, AttributeError):
        pass
    os.environ["LIBC_FATAL_STDERR_"] = "1"  # glibc's "free(): invalid pointer" to stderr, i.e. the log
    try:
        fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
    except OSError:
        fd = os.open(os.devnull, os.O_WRONLY)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


def _worker_main(conn, mlx_text: str, source: str, cwd: str, options: dict[str, Any], log_path: str) -> None:
    _become_worker(log_path)
    try:
        chain = parse_mlx(mlx_text, source)
    except Exception as error:
        conn.send(("broken", f"{type(error).__name__}: {error}"))
        return
    conn.send(("ready",))
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        index, path, stem, stage_dir, stages = job
        os.chdir(cwd)  # a reader that changed directory must not move the next scan
        progress = (lambda i, step: conn.send(("stage", index, i, step.name))) if stages else None
        outcome = stage_scan(Path(path), stem, chain, Path(stage_dir), progress=progress, **options)
        try:
            conn.send(("done", index, outcome))
        except OSError:
            return


@dataclass
class _Job:
    index: int
    path: Path
    stem: str
    attempts: int = 0


class _Worker:
    """One worker process and the job it is on."""

    def __init__(self, ctx, args: tuple, log_path: Path):
        self.conn, child = ctx.Pipe()
        self.log_path = log_path
        self.process = ctx.Process(target=_worker_main, args=(child, *args, str(log_path)), name=WORKER_NAME,
                                   daemon=True)
        self.process.start()
        child.close()
        self.pidfd = _pidfd(self.process.pid)
        self.ready = False
        self.job: _Job | None = None
        self.started = None
        self.deadline = time.monotonic() + _START_SECONDS  # until it reports ready
        self.log_offset = 0

    def dispatch(self, job: _Job, stage_dir: Path, stages: bool, timeout: float) -> None:
        job.attempts += 1
        self.job, self.started = job, time.monotonic()
        self.deadline = self.started + timeout if timeout > 0 else None
        try:
            self.log_offset = self.log_path.stat().st_size
        except OSError:
            self.log_offset = 0
        self.conn.send((job.index, str(job.path), job.stem, str(stage_dir), stages))

    def last_words(self) -> str:
        """The last line the worker wrote to stderr during its job (glibc's abort message, ...)."""
        try:
            with open(self.log_path, "rb") as stream:
                stream.seek(self.log_offset)
                tail = stream.read()[-4096:].decode(errors="replace")
        except OSError:
            return ""
        lines = [line.strip() for line in tail.splitlines() if line.strip()]
        return lines[-1][:160] if lines else ""

    def running(self) -> bool:
        """Whether the process has not yet exited. The forkserver reports a worker's exit, and when the
        forkserver itself dies first (SIGHUP to the group) it reports every worker gone while they may
        still run for a moment; the worker's own pidfd does not."""
        if self.pidfd is None:
            return self.process.is_alive()
        return not _exited(self.pidfd, 0)

    def kill(self) -> None:
        """SIGKILL the worker (through its pidfd: never another process that took its pid)."""
        if self.pidfd is None:
            self.process.kill()
            return
        try:
            signal.pidfd_send_signal(self.pidfd, signal.SIGKILL)
        except ProcessLookupError:
            pass

    def _exited_within(self, seconds: float | None) -> bool:
        if self.pidfd is None:
            self.process.join(seconds)
            return not self.process.is_alive()
        return _exited(self.pidfd, seconds)

    def stop(self, kill: bool) -> None:
        """End the worker and return only once it has exited, so it writes nothing after this."""
        if self.running():
            if kill:
                self.kill()
            else:
                try:
                    self.conn.send(None)
                except OSError:
                    pass
            if not self._exited_within(5):
                self.kill()
                self._exited_within(None)
        self.process.join(5)  # the forkserver's report of the exit code (at once if it died)
        self.conn.close()
        if self.pidfd is not None:
            os.close(self.pidfd)
            self.pidfd = None


class _Interrupted(BaseException):
    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class _SignalGuard:
    """Turn SIGINT, SIGTERM and SIGHUP into _Interrupted in the main thread; a second signal is ignored
    while the batch cleans up."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __enter__(self):
        self.previous = {}
        if threading.current_thread() is threading.main_thread():
            self.previous = {s: signal.signal(s, self._handler) for s in self.SIGNALS}
        return self

    def _handler(self, signum, frame):
        for s in self.SIGNALS:
            signal.signal(s, signal.SIG_IGN)
        raise _Interrupted(signum)

    def __exit__(self, *exc):
        for s, handler in self.previous.items():
            signal.signal(s, handler)
        return False


#: Worker log folders in the temporary directory: ``symfilter-logs-PID-RANDOM``, PID the process that made it.
LOGS_PREFIX = "symfilter-logs-"


def worker_logs_dir() -> Path:
    """A new folder for the worker logs of this process, after removing those of processes that are gone
    (a batch killed with SIGKILL never reaches its cleanup)."""
    remove_stale_logs()
    return Path(tempfile.mkdtemp(prefix=f"{LOGS_PREFIX}{os.getpid()}-"))


def remove_stale_logs(root: str | os.PathLike | None = None) -> list[Path]:
    """Remove our log folders in ``root`` (the temporary directory) whose process no longer runs; returns them.
    Only real folders named ``LOGS_PREFIX`` + PID + ``-`` and owned by this user are touched."""
    removed = []
    for folder in Path(root or tempfile.gettempdir()).glob(f"{LOGS_PREFIX}*-*"):
        try:
            info = folder.lstat()
        except OSError:  # vanished meanwhile
            continue
        if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or not _owner_gone(folder.name, LOGS_PREFIX):
            continue
        shutil.rmtree(folder, ignore_errors=True)
        if not folder.exists():
            removed.append(folder)
    return removed


class WorkerPool:
    """Idle workers kept from one call of :func:`_run_in_workers` to the next with the same chain,
    folder and options (a dask worker's scans), so each scan does not start a process of its own."""

    def __init__(self):
        self.workers: list[_Worker] = []
        self.logs = worker_logs_dir()

    def close(self) -> None:
        for worker in self.workers:
            worker.stop(kill=False)
        self.workers.clear()
        shutil.rmtree(self.logs, ignore_errors=True)


class WorkCancelled(Exception):
    """The caller's ``stop`` check said the batch is over: the workers were killed mid-scan."""


_WORKER_IDS = itertools.count(1)  # log file names, unique also across the calls that share a pool
#: Seconds between two ``stop`` checks while scans run.
_STOP_POLL_SECONDS = 0.5


def _run_in_workers(chain: Chain, todo: list[_Job], stage_root: Path, *, jobs: int, timeout: float,
                    options: dict[str, Any], on_done: Callable[[_Job, ScanOutcome], None],
                    on_stage: Callable[[_Job, int, str], None] | None, cwd: str | None = None,
                    stop: Callable[[], bool] | None = None, preload: tuple[str, ...] = (),
                    pool: WorkerPool | None = None) -> None:
    """Run ``todo`` in ``jobs`` forkserver workers that resolve relative paths against ``cwd``
    (default: this process's); ``stop`` returning True kills them and raises :class:`WorkCancelled`;
    ``preload``: more modules for a forkserver not started yet (:func:`_context`); ``pool``: start
    from its idle workers and leave the idle ones there (it must always get the same arguments)."""
    ctx = _context(preload)
    logs = worker_logs_dir() if pool is None else pool.logs
    args = (chain.to_mlx(), chain.source, os.getcwd() if cwd is None else cwd, options)
    pending, workers, busy = deque(todo), [] if pool is None else pool.workers, {}
    for worker in [w for w in workers if not w.running()]:  # died while idle
        workers.remove(worker)
        worker.stop(kill=True)
    start_failures, start_words = 0, ""
    from multiprocessing.connection import wait

    def stage_dir(job: _Job) -> Path:
        return stage_root / str(job.index)

    def dispatch(worker: _Worker) -> None:
        job = pending.popleft()
        shutil.rmtree(stage_dir(job), ignore_errors=True)
        try:
            worker.dispatch(job, stage_dir(job), on_stage is not None, timeout)
        except OSError:  # the worker died before it took the job (its pipe is broken): the job never ran
            job.attempts -= 1
            worker.job, worker.deadline = None, None
            pending.appendleft(job)
            raise

    def finish(worker: _Worker, outcome: ScanOutcome) -> None:
        job, worker.job, worker.deadline = worker.job, None, None
        try:
            if pending and worker.running():
                dispatch(worker)  # keep the worker busy before the main process commits and reports
        finally:  # a worker killed right after its last result must not take that result with it
            on_done(job, replace(outcome, attempts=job.attempts))

    def bury(worker: _Worker, reason: str | None = None) -> None:
        nonlocal start_failures, start_words
        worker.process.join(30)  # its pipe closes before it is reaped; on a loaded machine that takes a while
        code = worker.process.exitcode
        workers.remove(worker)
        worker.stop(kill=True)
        job = worker.job
        if not worker.ready:
            start_failures += 1
            start_words = worker.last_words() or start_words
        if job is None:
            return
        shutil.rmtree(stage_dir(job), ignore_errors=True)
        seconds = time.monotonic() - worker.started
        if reason is None:
            reason = f"worker died (signal {-code})" if code is not None and code < 0 else \
                f"worker exited with status {code}"
            if code is not None and -code in _EXTERNAL_SIGNALS and job.attempts < 2:
                pending.appendleft(job)  # killed from outside (OOM killer, operator): once more, in a new worker
                return
            words = worker.last_words()
            reason += f": {words}" if words else ""
        worker.job = None
        on_done(job, ScanOutcome(str(job.path), job.stem, False, reason, seconds=seconds, attempts=job.attempts))

    try:
        while pending or any(w.job is not None for w in workers):
            if start_failures >= _MAX_START_FAILURES:
                while pending:
                    job = pending.popleft()
                    on_done(job, ScanOutcome(str(job.path), job.stem, False, "cannot start a worker process"
                                             + (f": {start_words}" if start_words else "")))
            wanted = min(jobs, len(pending) + sum(w.job is not None for w in workers))
            while len(workers) < wanted:
                workers.append(_Worker(ctx, args, logs / f"worker-{next(_WORKER_IDS)}.log"))
            for worker in workers:
                if worker.ready and worker.job is None and pending:
                    try:
                        dispatch(worker)
                    except OSError:
                        pass  # it died while idle: buried below, its job back in the queue
            if not workers:
                continue  # nothing to wait for: start workers, or end when the start failures failed all
            deadlines = [w.deadline for w in workers if w.deadline is not None]
            wait_for = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
            if stop is not None:
                if stop():
                    raise WorkCancelled()
                wait_for = _STOP_POLL_SECONDS if wait_for is None else min(wait_for, _STOP_POLL_SECONDS)
            wait([w.conn for w in workers] + [w.process.sentinel for w in workers], wait_for)
            for worker in list(workers):
                alive = True
                try:
                    while worker.conn.poll():
                        message = worker.conn.recv()
                        if message[0] == "ready":
                            worker.ready, worker.deadline, start_failures = True, None, 0
                        elif message[0] == "stage" and on_stage is not None and worker.job is not None:
                            on_stage(worker.job, message[2], message[3])
                        elif message[0] == "done" and worker.job is not None and message[1] == worker.job.index:
                            finish(worker, message[2])
                        elif message[0] == "broken":
                            start_failures, start_words = _MAX_START_FAILURES, message[1]
                except (EOFError, OSError):
                    alive = False
                if not alive or not worker.running():
                    bury(worker)
                elif worker.deadline is not None and time.monotonic() >= worker.deadline:
                    worker.kill()
                    bury(worker, f"timed out after {timeout:g} s")  # or, before ready, a start failure
    finally:
        interrupted = sys.exc_info()[0] is not None
        for worker in list(workers):
            if pool is not None and not interrupted and worker.job is None and worker.running():
                continue
            workers.remove(worker)
            worker.stop(kill=interrupted)
        if pool is None:
            shutil.rmtree(logs, ignore_errors=True)


def run_batch(chain: Chain, paths: list[Path], out_dir: Path, *, jobs: int = 1, timeout: float = DEFAULT_TIMEOUT,
              resume: bool = False, report: Callable[[str], None] | None = None, executor: Any = None,
              **options: Any) -> list[ScanOutcome]:
    """Process every scan in worker processes; return one outcome per scan in input order.

    Parameters
    ----------
    jobs
        Worker processes, capped at the scans to run and the CPUs available.
    timeout
        Seconds a scan may take before its worker is killed (0: no limit).
    resume
        Skip scans whose complete output set records the same input and chain hashes (and ``camera``
        options).
    executor
        Where the scans run instead of local workers (``jobs`` is then unused): an object whose
        ``run(chain, todo, stage_root, out_dir, timeout=, options=, on_done=)`` stages and commits
        each scan itself and passes every outcome to ``on_done``, such as
        :class:`symfilter.plugin.cluster.DaskExecutor`.

    Raises
    ------
    OutputCollision, ValueError
        Before anything is written: two scans would share an output name, or an input lies inside
        the output folder.
    BatchInterrupted
        On SIGINT/SIGTERM, after the workers are stopped and the staging folder is removed.
    """
    out_dir = Path(out_dir)
    for path in paths:
        if path.resolve().is_relative_to(out_dir.resolve()):
            raise ValueError(f"{path}: input lies inside the output folder {out_dir}; choose another -o")
    stems = output_stems(paths)
    progress = _Progress(len(paths), report)
    chain_hash = chain_sha256(chain)
    outcomes: dict[int, ScanOutcome] = {}
    todo = []
    for index, (path, stem) in enumerate(zip(paths, stems)):
        done = completed_outcome(path, stem, out_dir, chain_hash, options.get("camera")) if resume else None
        if done is None:
            todo.append(_Job(index, path, stem))
        else:
            outcomes[index] = done
            progress.done(done)
    ordered = lambda: [outcomes[i] for i in sorted(outcomes)]  # noqa: E731
    if not todo:
        return ordered()

    def on_committed(job: _Job, outcome: ScanOutcome) -> None:
        outcomes[job.index] = outcome
        progress.done(outcome)

    def on_done(job: _Job, outcome: ScanOutcome) -> None:
        if outcome.ok:
            outcome = _commit(outcome, stage_root / str(job.index), out_dir)
        on_committed(job, outcome)

    def on_stage(job: _Job, step_index: int, name: str) -> None:
        progress.stage(job.path, step_index, len(chain), name)

    options = {**options, "chain_hash": chain_hash}
    workers = max(1, min(jobs, len(todo), _cpu_count()))
    stage_root = out_dir / f"{STAGING_PREFIX}{os.getpid()}-{secrets.token_hex(4)}"
    try:
        with _SignalGuard():
            try:
                out_dir.mkdir(parents=True, exist_ok=True)
                sweep_stale_staging(out_dir)
                stage_root.mkdir()
            except OSError as error:
                for job in todo:
                    on_done(job, ScanOutcome(str(job.path), job.stem, False,
                                             f"cannot write in {out_dir}: {error.strerror or error}"))
                return ordered()
            try:
                if executor is not None:
                    executor.run(chain, todo, stage_root, out_dir, timeout=timeout, options=options,
                                 on_done=on_committed)
                else:
                    _run_in_workers(chain, todo, stage_root, jobs=workers, timeout=timeout, options=options,
                                    on_done=on_done, on_stage=on_stage if progress.tty else None)
            finally:
                shutil.rmtree(stage_root, ignore_errors=True)
    except _Interrupted as interrupt:
        raise BatchInterrupted(interrupt.signum, ordered()) from None
    return ordered()


class _Progress:
    """A one-line progress bar on a terminal; plain lines otherwise."""

    def __init__(self, total: int, report: Callable[[str], None] | None):
        self.total, self.finished, self.report = total, 0, report
        self.tty = report is None and sys.stderr.isatty()

    def _emit(self, text: str, final: bool) -> None:
        if self.report is not None:
            if final:
                self.report(text)
        elif self.tty:
            sys.stderr.write("\r\033[K" + text + ("\n" if final else ""))
            sys.stderr.flush()
        elif final:
            print(text, file=sys.stderr)

    def bar(self) -> str:
        width = 20
        filled = width * self.finished // max(self.total, 1)
        return f"[{'#' * filled}{'.' * (width - filled)}] {self.finished}/{self.total}"

    def stage(self, path: Path, step_index: int, steps: int, name: str) -> None:
        if self.tty:
            self._emit(f"{self.bar()} {path.name}: {name} ({step_index + 1}/{steps})", False)

    def done(self, outcome: ScanOutcome) -> None:
        self.finished += 1
        shown = shown_path(outcome.path)
        if outcome.skipped:
            text = f"{shown}: skipped, outputs up to date"
        elif outcome.ok:
            text = f"{shown}: ok, {outcome.points_in} -> {outcome.points_out} points, {outcome.seconds:.2f} s"
        else:
            text = f"{shown}: error: {outcome.message}"
        self._emit(f"{self.bar()} {text}" if self.tty else text, True)
        for notice in outcome.notices:
            self._emit(notice, True)


def summary_table(outcomes: list[ScanOutcome]) -> str:
    """A plain-text table: one row per scan."""
    rows = [("scan", "status", "points in", "points out", "seconds")]
    for o in outcomes:
        status = "skipped" if o.skipped else "ok" if o.ok else "FAILED"
        rows.append((shown_path(o.stem), status, str(o.points_in) if o.ok else "-",
                     str(o.points_out) if o.ok else "-", "-" if o.skipped else f"{o.seconds:.2f}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    failed = sum(not o.ok for o in outcomes)
    skipped = sum(o.skipped for o in outcomes)
    retried = sum(o.attempts > 1 for o in outcomes)
    line = f"{len(outcomes) - failed - skipped} ok, {failed} failed"
    line += f", {skipped} skipped (outputs up to date)" if skipped else ""
    line += f"; {retried} retried in a new worker after theirs was killed" if retried else ""
    lines.append(line)
    return "\n".join(lines)
