# SPDX-License-Identifier: BSD-3-Clause
"""The hostile-input corpus through `symfilter run`: each file gets its exact one-line outcome."""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from symfilter.plugin.io import ScanError, load_scan

sys.path.insert(0, str(Path(__file__).parent))
from hostile_corpus import SAMPLES, write_corpus  # noqa: E402

CHAIN = SAMPLES / "chains" / "thesis.mlx"
SYMFILTER = Path(sys.executable).with_name("symfilter")


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def test_every_hostile_file_gets_its_one_line_outcome(tmp_path):
    corpus = tmp_path / "in"
    cases = write_corpus(corpus)
    before = _digest(corpus)
    good = tmp_path / "good.ply"
    good.write_bytes((SAMPLES / "scans" / "pyramid.ply").read_bytes())
    # the corrupt OBJ first: a failed pymeshlab load once left the process inside its folder
    first = "obj-short_vertex.obj"
    names = [f"in/{first}"] + [f"in/{c.name}" for c in cases if c.name != first] + ["good.ply"]
    try:
        run = subprocess.run([str(SYMFILTER), "run", str(CHAIN), *names, "-o", "out"], cwd=tmp_path,
                             capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        pytest.fail("symfilter run hung on the hostile corpus")
    assert run.returncode == 1, run.stderr[-2000:]
    assert "Traceback" not in run.stderr + run.stdout and "internal error" not in run.stderr

    lines = {}
    for line in run.stderr.splitlines():
        path, _, rest = line.partition(": ")
        assert path not in lines, f"two lines for {path}"
        lines[path] = rest
    assert sorted(lines) == sorted(names)

    table = Counter()
    rows = []
    for case in cases:
        outcome = lines[f"in/{case.name}"]
        stem = Path(case.name).stem
        if case.expect == "ok":
            match = re.fullmatch(r"ok, (\d+) -> (\d+) points, [0-9.]+ s", outcome)
            assert match and int(match[1]) == case.points, (case.name, outcome)
            assert len(load_scan(tmp_path / "out" / f"{stem}.ply")) == int(match[2])
            table[(case.kind, "correct result")] += 1
        else:
            assert outcome.startswith("error: ") and re.search(case.expect, outcome), (case.name, outcome)
            assert not (tmp_path / "out" / f"{stem}.ply").exists()
            table[(case.kind, "clear error")] += 1
        rows.append(f"{case.name:<28} {outcome[:110]}")
    assert lines["good.ply"].startswith("ok, 10486 -> ")
    assert (tmp_path / "out" / "good.ply").is_file() and not (corpus / "out").exists()
    assert _digest(corpus) == before

    kinds = sorted({k for k, _ in table})
    summary = [f"{'kind':<20} {'tried':>5} {'clear error':>11} {'correct result':>14}"]
    summary += [f"{k:<20} {table[(k, 'clear error')] + table[(k, 'correct result')]:>5} "
                f"{table[(k, 'clear error')]:>11} {table[(k, 'correct result')]:>14}" for k in kinds]
    errors = sum(v for (_, o), v in table.items() if o == "clear error")
    summary.append(f"{'all':<20} {len(cases):>5} {errors:>11} {len(cases) - errors:>14}   crashes 0, hangs 0")
    print("\n".join(rows + [""] + summary))


def test_a_failed_meshlab_load_leaves_the_working_directory_alone(tmp_path, monkeypatch):
    corpus = tmp_path / "in"
    write_corpus(corpus)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "good.ply").write_bytes((SAMPLES / "scans" / "pyramid.ply").read_bytes())
    for name in ("obj-short_vertex.obj", "stl_ascii-truncated.stl", "obj-magic.obj"):
        with pytest.raises(ScanError):
            load_scan(Path("in") / name)
        assert os.getcwd() == str(tmp_path)
        assert len(load_scan("good.ply")) == 10486
