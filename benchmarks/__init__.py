# SPDX-License-Identifier: BSD-3-Clause
"""How well do single-view completions recover whole objects? A benchmark, run as ``python -m benchmarks``.

``cases`` fixes the objects, their tuning/reporting split, the views and the ground truth;
``methods`` holds the baselines and the chain runner; ``runner`` runs and evaluates them in
spawned single-threaded workers; ``report`` writes ``results.md``, ``runs.csv`` and
``summary.json``.
"""
