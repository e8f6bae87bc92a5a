# SPDX-License-Identifier: BSD-3-Clause
"""Shared fixtures: samples, golden files (``pytest --regen-goldens``), the shared data folder."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from symfilter.plugin import Cloud

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = Path(__file__).parent / "golden"
SAMPLES = ROOT / "samples"
SHARED_DATA = ROOT.parent / "shared" / "data"

_visited: set[Path] = set()


def summarize(clouds: list[Cloud]) -> dict:
    """Order-free invariants of a filter's output: what the JSON goldens store."""
    points = np.concatenate([c.points for c in clouds]) if clouds else np.empty((0, 3))
    low, high = (points.min(axis=0), points.max(axis=0)) if len(points) else (np.zeros(3), np.zeros(3))
    summary = {
        "parts": len(clouds),
        "names": [c.name for c in clouds],
        "roles": [c.role for c in clouds],
        "points_per_part": [len(c) for c in clouds],
        "faces_per_part": [0 if c.faces is None else len(c.faces) for c in clouds],
        "bbox_min": low.tolist(),
        "bbox_max": high.tolist(),
        "bbox_diag": float(np.linalg.norm(high - low)),
        "centroid": points.mean(axis=0).tolist() if len(points) else [0.0, 0.0, 0.0],
    }
    for key in ("synthesized", "edge"):
        if any(key in c.attrs for c in clouds):
            summary[f"{key}_count"] = int(sum(int(np.sum(c.attrs.get(key, 0))) for c in clouds))
    return summary


def nn_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Hausdorff distance between two point sets (order-free)."""
    if len(a) == 0 or len(b) == 0:
        return 0.0 if len(a) == len(b) else float("inf")
    return float(max(cKDTree(b).query(a)[0].max(), cKDTree(a).query(b)[0].max()))


@dataclass
class Golden:
    regen: bool

    def check(self, name: str, clouds: list[Cloud], rel_tol: float = 1e-6, geometry: bool = False,
              extra: dict | None = None) -> None:
        """Compare with tests/golden/<name>.json (+ .npz points when ``geometry``);
        write them under ``--regen-goldens``, fail if missing."""
        path = GOLDEN / f"{name}.json"
        if self.regen:
            path.parent.mkdir(parents=True, exist_ok=True)
            payload = summarize(clouds) | {"extra": extra or {}}
            path.write_text(json.dumps(payload, indent=1, sort_keys=True) + "\n")
            if geometry:
                points = np.concatenate([c.points for c in clouds])
                np.savez_compressed(path.with_suffix(".npz"), points=points.astype(np.float32))
        elif not path.exists():
            pytest.fail(f"{path.relative_to(ROOT)} is missing: run `pytest --regen-goldens` and review git diff")
        self.compare(name, clouds, rel_tol, geometry, extra)

    def check_text(self, name: str, text: str) -> None:
        """Exact-text golden (catalogue, .mlx): tests/golden/<name>; rewritten under --regen-goldens."""
        path = GOLDEN / name
        if self.regen:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
        elif not path.exists():
            pytest.fail(f"{path.relative_to(ROOT)} is missing: run `pytest --regen-goldens` and review git diff")
        self.compare_text(name, text)

    def compare_text(self, name: str, text: str) -> None:
        path = GOLDEN / name
        _visited.add(path)
        assert text == path.read_text(), f"{name} differs from the golden (regenerate with --regen-goldens)"

    def compare(self, name: str, clouds: list[Cloud], rel_tol: float = 1e-6, geometry: bool = False,
                extra: dict | None = None) -> None:
        """Like :meth:`check` but never writes: what the can-fail tests call."""
        path = GOLDEN / f"{name}.json"
        _visited.add(path)
        expected = json.loads(path.read_text())
        actual = summarize(clouds) | {"extra": extra or {}}
        assert sorted(actual) == sorted(expected), f"{name}: keys differ"
        scale = max(expected["bbox_diag"], 1e-12)  # tolerances follow the object's size
        for key, want in expected.items():
            got = actual[key]
            if isinstance(want, (list, float, int)) and not isinstance(want, bool) and key not in (
                    "names", "roles"):
                assert got == pytest.approx(want, rel=rel_tol, abs=rel_tol * scale), f"{name}: {key}"
            else:
                assert got == want, f"{name}: {key}"
        if geometry:
            npz = path.with_suffix(".npz")
            _visited.add(npz)
            want_points = np.load(npz)["points"].astype(np.float64)
            got_points = np.concatenate([c.points for c in clouds])
            distance = nn_distance(got_points, want_points)
            # float32 storage: allow 1e-6 of the diagonal on top of the stated tolerance
            assert distance <= (rel_tol + 1e-6) * scale, f"{name}: geometry moved by {distance:.3g}"


def pytest_addoption(parser):
    parser.addoption("--regen-goldens", action="store_true",
                     help="Rewrite tests/golden/ from current outputs; review `git diff` before committing.")


@pytest.fixture
def golden(request) -> Golden:
    return Golden(regen=request.config.getoption("--regen-goldens"))


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data folder {SHARED_DATA} is absent")
    return SHARED_DATA


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    """pytest-xdist: a worker's visited goldens join the controller's, which checks for orphans."""
    _visited.update(Path(path) for path in getattr(node, "workeroutput", {}).get("golden_visited", []))


def pytest_sessionfinish(session, exitstatus):
    # Orphan goldens (no test visited them) fail a full run; partial runs (-k, paths) skip the check.
    config = session.config
    if hasattr(config, "workeroutput"):  # a pytest-xdist worker: the controller checks the union
        config.workeroutput["golden_visited"] = sorted(str(path) for path in _visited)
        return
    whole_suite = all(Path(a).resolve() == GOLDEN.parent for a in config.args) or not config.args
    if exitstatus != 0 or config.getoption("--regen-goldens") or not whole_suite:
        return
    if config.option.keyword or config.option.markexpr or getattr(config.option, "lf", False):
        return
    orphans = sorted(p for p in GOLDEN.rglob("*") if p.is_file() and p not in _visited)
    if orphans:
        names = ", ".join(str(p.relative_to(GOLDEN)) for p in orphans)
        print(f"\nunused golden files (delete them or test them): {names}")
        session.exitstatus = 1
