# SPDX-License-Identifier: BSD-3-Clause
"""benchmarks/chain_speed.py: the chain timed alone, on scans it is given (no timing asserted)."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # dash installs an unrelated top-level ``benchmarks`` package
    sys.path.insert(0, str(ROOT))
chain_speed = importlib.import_module("benchmarks.chain_speed")


def test_best_seconds_runs_the_chain_once_per_repeat_and_keeps_the_fastest(monkeypatch):
    from symfilter.plugin.io import load_scan

    runs = []
    engine_run = importlib.import_module("symfilter.plugin.engine").Engine.run

    def counted(self, doc, **kwargs):
        runs.append(len(doc) if hasattr(doc, "__len__") else 0)
        return engine_run(self, doc, **kwargs)

    monkeypatch.setattr("symfilter.plugin.engine.Engine.run", counted)
    scans = [load_scan(ROOT / "samples" / "scans" / f"{name}.ply").points for name in ("box", "cylinder")]
    times = chain_speed.best_seconds(ROOT / "samples" / "chains" / "symfilter.mlx", scans, repeat=2)
    assert len(times) == 2 and all(np.isfinite(t) and t > 0 for t in times) and len(runs) == 4


def test_floating_scans_picks_the_floating_cases_in_the_size_range(tmp_path):
    (tmp_path / "cases").mkdir()
    rows = [("a", "False", 5000), ("b", "True", 5000), ("c", "False", 100), ("a", "False", 5000)]
    with (tmp_path / "results.csv").open("w") as out:
        out.write("case,table,n_input\n" + "".join(f"{c},{t},{n}\n" for c, t, n in rows))
    np.savez(tmp_path / "cases" / "a.npz", points=np.zeros((3, 3)))
    names, scans = chain_speed.floating_scans(tmp_path / "results.csv", tmp_path / "cases", 3000, 8000)
    assert names == ["a"] and scans[0].shape == (3, 3)
