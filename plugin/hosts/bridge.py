# SPDX-License-Identifier: BSD-3-Clause
"""The one entry point MeshLab's symfilter plugin calls, and loading that plugin into pymeshlab.

The plugin (``plugin/hosts/meshlab/``, built by ``tools/meshlab-plugin.sh``) writes the current
layer to a PLY (points, normals, colours, per-vertex attributes, the viewpoint from MeshLab's
camera or the scan's ``comment symfilter viewpoint`` line) and a request (parameter texts, layer
name, the ``meta`` the layer carries), then runs::

    python -m symfilter.plugin.hosts.bridge FILTER REQUEST.json IN.ply OUT_DIR

which runs the one filter through the same engine as ``symfilter run`` and writes the result layers
as ``OUT_DIR/NN.ply`` with ``OUT_DIR/layers.json``. A failure exits 1 with one line on stderr,
which the plugin shows as MeshLab's error message. The Python is the one fixed at build time,
or ``$SYMFILTER_PYTHON``.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

from symfilter.plugin import registry
from symfilter.plugin.engine import Engine
from symfilter.plugin.io import KNOWN_EXTENSIONS, load_scan, one_line, save_ply
from symfilter.plugin.script import _jsonable

#: where tools/meshlab-plugin.sh puts the pymeshlab build (relative to the repository)
PLUGIN_ENV = "SYMFILTER_MESHLAB_PLUGIN"


def bind(name: str, texts: dict[str, str]):
    """A Step for filter ``name`` from parameter texts as MeshLab holds them ("2%", "true", "0.015")."""
    spec = registry.get(name)
    args = {}
    for key, text in texts.items():
        try:
            args[key] = spec.param(key).parse_text(text)
        except ValueError as error:
            raise ValueError(f"{spec.name}: {error}") from None
    return spec.bind(**args)


def run(name: str, request: dict[str, Any], source: Path, out_dir: Path) -> dict[str, Any]:
    """Run filter ``name`` on the layer in ``source``; write the result layers into ``out_dir``."""
    step = bind(name, request.get("params", {}))
    cloud = load_scan(source)
    label = request.get("layer") or cloud.name
    stem, _, suffix = label.rpartition(".")
    # MeshLab labels a loaded layer by its file name; our layers are named by the stem
    name = stem if stem and f".{suffix.lower()}" in KNOWN_EXTENSIONS else label
    cloud = cloud.replace(name=name, meta=request.get("meta") or {})
    if "object" in cloud.attrs and len(cloud) and (cloud.attrs["object"] < 0).all():
        # MeshLab keeps no roles: a layer none of whose points belongs to an object is a scene's support
        # (a table with nothing on it, as separate left it), which per-object filters must leave alone
        cloud = cloud.replace(role="support")
    doc, entries = Engine([step]).run(cloud)  # refuses a layer that lacks what the filter requires
    out_dir.mkdir(parents=True, exist_ok=True)
    layers = []
    for index, layer in enumerate(doc.layers):
        file = f"{index:02d}.ply"
        save_ply(layer, out_dir / file)
        layers.append({"file": file, "name": layer.name, "role": layer.role, "points": len(layer),
                       "meta": _jsonable(dict(layer.meta))})
    listing = {"filter": step.name, "params": {p.name: p.format_text(step.args[p.name]) for p in step.spec.params},
               "layers": layers, "report": entries}
    (out_dir / "layers.json").write_text(json.dumps(listing, indent=1) + "\n")
    return listing


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 4:
        print("usage: python -m symfilter.plugin.hosts.bridge FILTER REQUEST.json IN.ply OUT_DIR", file=sys.stderr)
        return 2
    name, request, source, out_dir = argv
    try:
        listing = run(name, json.loads(Path(request).read_text()), Path(source), Path(out_dir))
    except Exception as error:  # every failure becomes MeshLab's one-line error message
        print(f"symfilter: {one_line(str(error)) or type(error).__name__}", file=sys.stderr)
        return 1
    for entry in listing["report"]:
        for explained in entry.get("explain", []):
            if "accepted" in explained:  # in full: a meshlabserver log shows what was accepted
                print(f"symfilter {entry['filter']}: {explained.get('layer')}: accepted planes "
                      f"{json.dumps(explained['accepted'])}")
            print(f"symfilter {entry['filter']}: {one_line(json.dumps(explained))[:400]}")
    print(f"symfilter {listing['filter']}: " + ", ".join(f"{l['name']} ({l['role']}, {l['points']} points)"
                                                        for l in listing["layers"]))
    return 0


def plugin_path(api: str = "2025") -> Path:
    """The plugin for ``api`` ("2025": pymeshlab): ``$SYMFILTER_MESHLAB_PLUGIN``, else the repository's
    build folder (an editable install), else where ``tools/meshlab-plugin.sh install`` puts it."""
    if api == "2025" and os.environ.get(PLUGIN_ENV):
        return Path(os.environ[PLUGIN_ENV])
    built = Path(__file__).resolve().parents[2] / "build" / "meshlab" / f"b{api}" / "libfilter_symfilter.so"
    if built.is_file() or api != "2025":
        return built
    data = Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")
    installed = data / "symfilter" / "meshlab" / "libfilter_symfilter.so"
    return installed if installed.is_file() else built


_loaded: set[str] = set()


def load_meshlab_plugin(meshset=None, path: str | os.PathLike | None = None):
    """Load symfilter's MeshLab plugin into pymeshlab; return ``meshset`` (a new MeshSet when None).

    Afterwards every filter is ``ms.apply_filter("mirror_complete", voxel_size="2%")`` on any
    MeshSet, and pymeshlab's own ``load_filter_script`` / ``apply_filter_script`` run ``.mlx``
    files that name them. Loading twice is harmless.
    """
    import pymeshlab

    path = Path(path) if path is not None else plugin_path("2025")
    if not path.is_file():
        raise FileNotFoundError(f"no MeshLab plugin at {path}; build it with `bash tools/meshlab-plugin.sh build`")
    if str(path) not in _loaded:
        pymeshlab.load_plugin(str(path))
        _loaded.add(str(path))
    return pymeshlab.MeshSet() if meshset is None else meshset


if __name__ == "__main__":
    sys.exit(main())
