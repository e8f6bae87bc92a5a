# SPDX-License-Identifier: BSD-3-Clause
"""``worst.html``: the ten worst reporting-half scans of each method, side by side, as pictures.

A method's prediction is drawn against its input scan: points within one scan spacing of an
observed point grey (what the camera saw, kept), the others red (what the method added), the
table faint. The worst are those of lowest F@1% (clean and noisy together); each is run again
here, in this process, because the benchmark keeps no predictions.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from symfilter.plugin.html_report import DECODED_SCRIPT, img_tag

WORST = 10


def _prediction_picture(method, case, facts: dict) -> bytes:
    from benchmarks.methods import MethodInput, run_method
    from benchmarks.runner import _load
    from symfilter.plugin.render import render_png

    data = _load(facts)
    try:
        predicted = np.asarray(run_method(method, MethodInput(data["points"], data["labels"], np.zeros(3), case)).points,
                               dtype=np.float64).reshape(-1, 3)
    except Exception:  # the table says it failed; the picture shows the scan alone
        predicted = np.empty((0, 3))
    observed = data["points"][data["labels"] == 0]
    table = data["points"][data["labels"] != 0]
    spacing = float(np.median(cKDTree(observed).query(observed, k=2)[0][:, 1])) if len(observed) > 1 else 0.0
    added = (cKDTree(observed).query(predicted)[0] > spacing) if len(predicted) and len(observed) else np.ones(len(predicted), bool)
    points = np.vstack([table, observed, predicted[added]])
    synthesized = np.r_[np.zeros(len(table) + len(observed), np.uint8), np.ones(int(added.sum()), np.uint8)]
    is_table = np.r_[np.ones(len(table), bool), np.zeros(len(observed) + int(added.sum()), bool)]
    return render_png(points, synthesized, is_table, viewpoint=np.zeros(3), views=2, width_px=380)


def write_worst_page(result, out: Path, log: Callable[[str], None] = print, worst: int = WORST) -> Path | None:
    """Write ``out/worst.html`` for the reporting half of ``result`` (None when it has no reporting rows)."""
    from benchmarks.cases import prepare_case

    rows = [r for r in result.rows if r["half"] == "reporting"]
    if not rows:
        return None
    cases = {c.id: c for c in result.cases}
    cases_dir = str(Path(result.config.out) / "cases")
    columns: list[tuple[str, list[tuple[dict, bytes]]]] = []
    for method in result.methods:
        mine = sorted((r for r in rows if r["method"] == method.name), key=lambda r: (r["fscore"], r["case"]))[:worst]
        cells = []
        for row in mine:
            case = cases[row["case"]]
            cells.append((row, _prediction_picture(method, case, prepare_case(case, cases_dir))))
        columns.append((method.name, cells))
        log(f"  worst.html: {method.name} drawn")
    target = Path(out) / "worst.html"
    target.write_text(_page(columns), encoding="utf-8")
    log(f"wrote {target}")
    return target


def _page(columns: Sequence[tuple[str, list[tuple[dict, bytes]]]]) -> str:
    esc = html.escape
    head = "".join(f"<th>{esc(name)}</th>" for name, _ in columns)
    depth = max((len(cells) for _, cells in columns), default=0)
    body = []
    for rank in range(depth):
        cells = []
        for _, column in columns:
            if rank >= len(column):
                cells.append("<td></td>")
                continue
            row, png = column[rank]
            cells.append(f"<td>{img_tag(png, row['case'])}<br>{esc(row['case'])}<br>F@1% {row['fscore']:.3f} · P {row['precision']:.2f} · "
                         f"unseen R {row['unseen_recall']:.2f}{'' if row['status'] == 'ok' else ' · ' + esc(row['status'])}</td>")
        body.append(f"<tr><th>{rank + 1}</th>{''.join(cells)}</tr>")
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>symfilter benchmark: worst scans</title>"
            "<style>body{font-family:sans-serif}td{vertical-align:top;font-size:75%;border-top:1px solid #ccc}"
            "img{width:380px}</style></head><body><h1>Worst reporting-half scans per method (lowest F@1%)</h1>"
            "<p>grey: within one scan spacing of an observed point; red: added by the method; blue-grey: table.</p>"
            f"<table><tr><th></th>{head}</tr>{''.join(body)}</table>{DECODED_SCRIPT}</body></html>\n")
