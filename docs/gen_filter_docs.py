# SPDX-License-Identifier: BSD-3-Clause
"""Write docs/filters/<name>.md for every registered filter, from its one declaration.

    python docs/gen_filter_docs.py          # rewrite the pages
"""

from __future__ import annotations

from pathlib import Path

from symfilter.plugin import registry
from symfilter.plugin.mlx import write_mlx

DOCS = Path(__file__).resolve().parent / "filters"


def render(spec) -> str:
    lines = [f"# {spec.name}", "", f"**{spec.label}** (MeshLab-style label used in `.mlx`) · category "
             f"*{spec.category}* · Python `symfilter.filters.{spec.python_name}()`", "", spec.summary, "",
             "| parameter | type | default | range / choices | unit | meaning |", "|---|---|---|---|---|---|"]
    for p in spec.params:
        info = p.to_dict()
        bounds = f"[{p.range[0]:g}, {p.range[1]:g}]" if p.range else ", ".join(p.choices or ()) or "-"
        lines.append(f"| `{p.name}` | {info['type']} | `{info['default']}` | {bounds} | {p.unit or '-'} | {p.doc} |")
    body = spec.doc.strip().split("\n", 1)[1].strip() if "\n" in spec.doc.strip() else ""
    lines += ["", "## Data flow", "", "What every object layer must carry when it runs (`symfilter check` and `symfilter run` "
              "refuse a chain in which no filter before it provides it), reads when present, and leaves for the "
              "filters after it:", "", "| requires | uses when present | provides | provides when found |",
              "|---|---|---|---|",
              "| " + " | ".join(", ".join(f"`{k}`" for k in keys) or "-" for keys in (
                  spec.contract.requires, spec.contract.uses, spec.contract.provides, spec.contract.may_provide)) + " |"]
    lines += ["", body, "", "## In a filter script (defaults)", "", "```xml", write_mlx([spec.bind()]).strip(), "```",
              "", "## On the command line", "", f"`symfilter chain -o chain.mlx {spec.name} "
              + " ".join(f"--{p.name.replace('_', '-')} {p.format_text(p.default) if p.type is not bool else ''}".strip()
                         if p.type is not bool else f"--{p.name.replace('_', '-')}" for p in spec.params[:2]) + "`", ""]
    return "\n".join(lines)


def pages() -> dict[str, str]:
    return {f"{spec.name}.md": render(spec) for spec in registry.specs()}


if __name__ == "__main__":
    DOCS.mkdir(parents=True, exist_ok=True)
    for stale in DOCS.glob("*.md"):
        stale.unlink()
    for name, text in pages().items():
        (DOCS / name).write_text(text)
    print(f"wrote {len(pages())} pages to {DOCS}")
