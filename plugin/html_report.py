# SPDX-License-Identifier: BSD-3-Clause
"""One self-contained HTML page for a folder of `symfilter run` results: per scan, pictures of the
result (observed grey, synthesized red, the table faint, kept mirror planes translucent) and its
numbers; failed scans, scans where no symmetry was accepted, and completed scans apart.

The page embeds its images (PNG data URIs), needs no network and no script to read; a small script
only sorts the summary table and records how many images decoded (``data-images-decoded`` on
``<body>``, which the tests read back through a headless browser).
"""

from __future__ import annotations

import base64
import html
import json
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Sequence

import numpy as np

#: Records on ``<body data-images-decoded="k/n">`` how many of the page's images decoded (tests read it).
DECODED_SCRIPT = ("<script>window.addEventListener('load',function(){var i=Array.from(document.images);"
                  "document.body.dataset.imagesDecoded=i.filter(function(x){return x.complete&&x.naturalWidth>0})"
                  ".length+'/'+i.length});</script>")
GROUPS = (("failed", "Failed"), ("refused", "No symmetry accepted"), ("completed", "Completed"))
COMPLETION_FILTERS = ("symmetry-complete", "mirror-complete")
#: Where ``symfilter run`` lists the scans that failed (hidden: never a scan's own output name).
FAILURES_FILE = ".symfilter-failures.json"


@dataclass
class ScanEntry:
    """What the page shows of one scan (from its JSON report and result PLY)."""

    stem: str
    group: str
    input: str = ""
    message: str = ""
    points_in: int = 0
    points_out: int = 0
    synthesized: int = 0
    seconds: float | None = None
    stages: list[tuple[str, float]] = field(default_factory=list)
    objects: list[dict[str, Any]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    planes: list[tuple[list[float], float]] = field(default_factory=list)
    mlp: str | None = None
    ply: str | None = None


def read_entry(out_dir: Path, report_path: Path) -> ScanEntry:
    """One scan's entry from ``<stem>.json`` (and its ``.ply``/``.mlp`` beside it)."""
    stem = report_path.stem
    try:
        data = json.loads(report_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as error:
        return ScanEntry(stem, "failed", message=f"unreadable report {report_path.name}: {error}")
    if not isinstance(data, dict):
        return ScanEntry(stem, "failed", message=f"{report_path.name} is not a symfilter report")
    ply = out_dir / f"{stem}.ply"
    mlp = out_dir / f"{stem}.mlp"
    entry = ScanEntry(stem, "refused", input=str(data.get("input", "")), points_in=int(data.get("points_in", 0)),
                      points_out=int(data.get("points_out", 0)), synthesized=int(data.get("synthesized", 0)),
                      seconds=data.get("seconds"), mlp=mlp.name if mlp.is_file() else None,
                      ply=ply.name if ply.is_file() else None)
    for step in data.get("filters", []):
        if "seconds" in step:
            entry.stages.append((str(step.get("filter", "?")), float(step["seconds"])))
        for item in step.get("explain", []):
            entry.warnings += [f"{step.get('filter')}: {w}" for w in item.get("warnings", [])]
            if step.get("filter") in COMPLETION_FILTERS:
                entry.objects.append(_object_summary(step["filter"], item))
                entry.planes += [(p["normal"], float(p["d"])) for p in item.get("accepted", []) if "normal" in p]
    if entry.ply is None:
        entry.group, entry.message = "failed", "incomplete output set: no result PLY"
    elif entry.synthesized > 0:
        entry.group = "completed"
    return entry


def _object_summary(filter_name: str, item: dict[str, Any]) -> dict[str, Any]:
    """The evidence of one object's completion: kept planes and rotation, what was tried."""
    rotation = item.get("rotation") or {}
    candidates = item.get("candidates")
    planes = item.get("planes") if filter_name == "symmetry-complete" else candidates
    judged = planes if isinstance(planes, list) else []
    return {
        "layer": item.get("layer", "?"), "filter": filter_name,
        "candidates": len(candidates) if isinstance(candidates, list) else candidates,
        "points_in": item.get("points_in"), "points_out": item.get("points_out"),
        "rotation": ({k: rotation.get(k) for k in ("residual", "rings_kept", "rings", "violation", "gain")}
                     if rotation.get("accepted") else rotation.get("rejected_because")),
        "judged": [{k: p.get(k) for k in ("support", "consistency", "violation", "gain", "score", "rejected_because")
                    if p.get(k) not in (None, "")} | {"accepted": bool(p.get("accepted"))} for p in judged[:8]],
        "kept": sum(bool(p.get("accepted")) for p in judged),  # all of them: the table shows the first 8
    }


def picture(out_dir: Path, entry: ScanEntry, views: int = 3) -> bytes | None:
    """The PNG of a scan's result, or None when it has no result PLY."""
    from symfilter.plugin.io import load_scan
    from symfilter.plugin.render import render_png

    if entry.ply is None:
        return None
    cloud = load_scan(out_dir / entry.ply)
    synthesized = cloud.attr("synthesized")
    table = cloud.attr("object", 0, np.int32) < 0
    return render_png(cloud.points, synthesized, table, entry.planes, cloud.viewpoint, views=views,
                      title=f"{entry.stem}: {int((synthesized == 0).sum())} observed, {int(synthesized.sum())} added")


def _picture_job(args: tuple[str, ScanEntry, int]) -> bytes | None:
    out_dir, entry, views = args
    try:
        return picture(Path(out_dir), entry, views)
    except Exception:  # a picture that cannot be drawn must not lose the page
        return None


def collect(out_dir: Path, failures: Sequence[tuple[str, str]] = ()) -> list[ScanEntry]:
    """Every scan of ``out_dir`` (one ``<stem>.json`` each) plus ``failures`` [(input, message)]
    (when not given: the last run's, from :data:`FAILURES_FILE`)."""
    out_dir = Path(out_dir)
    entries = [read_entry(out_dir, path) for path in sorted(out_dir.glob("*.json")) if not path.name.startswith(".")]
    recorded = out_dir / FAILURES_FILE
    if not failures and recorded.is_file():
        try:
            failures = [(str(f["input"]), str(f["message"])) for f in json.loads(recorded.read_text("utf-8"))]
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
            failures = []
    done = {e.input for e in entries}
    entries += [ScanEntry(Path(path).stem, "failed", input=path, message=message)
                for path, message in failures if path not in done]
    return entries


def write_report(out_dir: str | os.PathLike, html_path: str | os.PathLike | None = None, *, images: bool = True,
                 views: int = 3, jobs: int = 1, failures: Sequence[tuple[str, str]] = ()) -> Path:
    """Write the page (default ``<out_dir>/report.html``) atomically; returns its path."""
    from symfilter.plugin.io import atomic_write

    out_dir = Path(out_dir)
    target = Path(html_path) if html_path is not None else out_dir / "report.html"
    entries = collect(out_dir, failures)
    pictures: list[bytes | None] = [None] * len(entries)
    if images:
        jobs_list = [(str(out_dir), e, views) for e in entries]
        if jobs > 1 and len(entries) > 1:
            with ProcessPoolExecutor(max_workers=min(jobs, len(entries)), mp_context=get_context("spawn")) as pool:
                pictures = list(pool.map(_picture_job, jobs_list))
        else:
            pictures = [_picture_job(job) for job in jobs_list]
    mlp_prefix = os.path.relpath(out_dir.resolve(), target.resolve().parent)
    atomic_write(target, page(entries, pictures, mlp_prefix).encode("utf-8"))
    return target


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, dict):
        return ", ".join(f"{k} {_fmt(v)}" for k, v in value.items() if v is not None)
    return "-" if value is None else str(value)


def page(entries: Sequence[ScanEntry], pictures: Sequence[bytes | None], mlp_prefix: str = ".") -> str:
    """The HTML text of the report."""
    esc = html.escape
    counts = {g: sum(e.group == g for e in entries) for g, _ in GROUPS}
    seconds = [e.seconds for e in entries if e.seconds is not None]
    rows = "".join(
        f"<tr class='{e.group}'><td><a href='#scan-{esc(e.stem)}'>{esc(e.stem)}</a></td><td>{e.group}</td>"
        f"<td>{e.points_in}</td><td>{e.points_out}</td><td>{e.synthesized}</td><td>{len(e.planes)}</td>"
        f"<td>{'' if e.seconds is None else f'{e.seconds:.3f}'}</td></tr>" for e in entries)
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>symfilter report</title><style>",
        "body{font-family:sans-serif;margin:1.5em;max-width:80em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%}th{cursor:pointer;background:#eee}"
        "tr.failed td{background:#fdd}tr.refused td{background:#ffd}section.scan{border-top:1px solid #999;"
        "margin-top:1em}img{max-width:100%}.warn{color:#a40}.key{color:#555}"
        ".legend span{display:inline-block;width:.8em;height:.8em;margin:0 .3em 0 1em}",
        "</style></head><body>",
        f"<h1>symfilter report</h1><p>{len(entries)} scans: {counts['completed']} completed, "
        f"{counts['refused']} with no symmetry accepted, {counts['failed']} failed."
        + (f" Median {np.median(seconds):.3f} s per scan." if seconds else "") + "</p>",
        "<p class='legend'><span style='background:#737373'></span>observed<span style='background:#d91a1a'></span>"
        "synthesized<span style='background:#bfc7d9'></span>table<span style='background:#2659e6;opacity:.4'></span>"
        "kept mirror plane</p>",
        "<table id='summary'><thead><tr><th>scan</th><th>group</th><th>points in</th><th>points out</th>"
        f"<th>added</th><th>planes</th><th>seconds</th></tr></thead><tbody>{rows}</tbody></table>",
    ]
    for group, title in GROUPS:
        members = [(e, p) for e, p in zip(entries, pictures) if e.group == group]
        if not members:
            continue
        parts.append(f"<h2 id='group-{group}'>{title} ({len(members)})</h2>")
        for entry, png in members:
            parts.append(_section(entry, png, mlp_prefix))
    parts.append(
        "<script>function sortBy(c){var b=document.querySelector('#summary tbody'),r=Array.from(b.rows),"
        "n=r.every(function(x){return x.cells[c].textContent===''||!isNaN(x.cells[c].textContent)});"
        "r.sort(function(a,d){var x=a.cells[c].textContent,y=d.cells[c].textContent;return n?(+x)-(+y):"
        "x.localeCompare(y)});r.forEach(function(x){b.appendChild(x)})}"
        "document.querySelectorAll('#summary th').forEach(function(h,i){h.onclick=function(){sortBy(i)}});</script>")
    parts.append(DECODED_SCRIPT)
    parts.append("</body></html>\n")
    return "\n".join(parts)


def img_tag(png: bytes, alt: str) -> str:
    """An ``<img>`` holding ``png`` itself (a data URI): the page needs no files beside it."""
    return f"<img alt='{html.escape(alt)}' src='data:image/png;base64,{base64.b64encode(png).decode()}'>"


def _section(entry: ScanEntry, png: bytes | None, mlp_prefix: str) -> str:
    esc = html.escape
    out = [f"<section class='scan' id='scan-{esc(entry.stem)}' data-group='{entry.group}'><h3>{esc(entry.stem)}</h3>"]
    if entry.input:
        out.append(f"<p><span class='key'>input</span> {esc(entry.input)}")
        if entry.mlp:
            out.append(f" · <a href='{esc(f'{mlp_prefix}/{entry.mlp}')}'>{esc(entry.mlp)}</a> (MeshLab project)")
        out.append("</p>")
    if entry.message:
        out.append(f"<p class='warn'>{esc(entry.message)}</p>")
    if png is not None:
        out.append(img_tag(png, entry.stem))
    if entry.ply:
        stages = ", ".join(f"{esc(name)} {sec:.3f} s" for name, sec in entry.stages)
        out.append(f"<p><span class='key'>points</span> {entry.points_in} in → {entry.points_out} out "
                   f"({entry.synthesized} synthesized) · <span class='key'>seconds</span> "
                   f"{_fmt(entry.seconds)} ({stages})</p>")
    for obj in entry.objects:
        kept = obj.get("kept", sum(p["accepted"] for p in obj["judged"]))
        out.append(f"<p><span class='key'>{esc(str(obj['layer']))}</span> {esc(obj['filter'])}: "
                   f"{_fmt(obj['candidates'])} candidates, {kept} plane(s) kept; rotation: {esc(_fmt(obj['rotation']))}</p>")
        if obj["judged"]:
            out.append("<table><tr><th>plane</th><th>evidence</th><th>verdict</th></tr>" + "".join(
                f"<tr><td>{i}</td><td>{esc(_fmt({k: v for k, v in p.items() if k not in ('accepted', 'rejected_because')}))}"
                f"</td><td>{'kept' if p['accepted'] else esc(str(p.get('rejected_because', 'not kept')))}</td></tr>"
                for i, p in enumerate(obj["judged"])) + "</table>")
    if entry.warnings:
        out.append("<ul class='warn'>" + "".join(f"<li>{esc(w)}</li>" for w in entry.warnings) + "</ul>")
    out.append("</section>")
    return "".join(out)
