# SPDX-License-Identifier: BSD-3-Clause
"""symfilter: complete single-view depth scans into whole objects by reflective symmetry.

For people who script pymeshlab: apply our filters to a ``pymeshlab.MeshSet`` and run whole
``.mlx`` chains (ours and MeshLab's mixed) on it::

    import pymeshlab, symfilter
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh("scan.ply")
    symfilter.apply_filter(ms, "voxelize", voxel_size="1%")
    symfilter.run_chain_on_meshset(ms, "samples/chains/thesis.mlx")

or use :class:`MeshSet`, a ``pymeshlab.MeshSet`` with our filters as methods
(``ms.voxelize(voxel_size=0.1)``). The filters themselves are plain functions on
:class:`~symfilter.plugin.Cloud` in :mod:`symfilter.filters`; the framework is :mod:`symfilter.plugin`.
"""

from __future__ import annotations

import os
from typing import Any

__version__ = "0.1.0"

__all__ = ["MeshSet", "apply_filter", "load", "run_chain_on_meshset", "__version__"]


def load(path: str | os.PathLike):
    """Read a scan (PLY, PCD, XYZ, PTS, OBJ, OFF, STL, E57, ...) into a Cloud."""
    from symfilter.plugin.io import load_scan

    return load_scan(path)


def _current_layer(meshset) -> Any:
    from symfilter.plugin.cloud import Cloud
    from symfilter.plugin.io import KNOWN_EXTENSIONS
    from symfilter.plugin.meshlab import SCALAR_ATTRS, _read_scalar

    mesh = meshset.current_mesh()
    label = mesh.label() or "layer"
    # pymeshlab labels a loaded mesh by its file name; our layers are named by the stem
    name = label.rsplit(".", 1)[0] if "." + label.rsplit(".", 1)[-1].lower() in KNOWN_EXTENSIONS else label
    cloud = Cloud.from_meshlab(mesh, name=name)
    attrs = {}
    for key in SCALAR_ATTRS:
        values = _read_scalar(mesh, key)
        if values is not None and len(values) == len(cloud):
            attrs[key] = values.astype("uint8" if key in ("synthesized", "edge") else "int32")
    viewpoint = getattr(meshset, "_symfilter_viewpoint", None)
    return cloud.replace(attrs=attrs, viewpoint=viewpoint)


def _add_layers(meshset, layers) -> None:
    from symfilter.plugin.meshlab import add_layer

    for cloud in layers:
        add_layer(meshset, cloud)


def apply_filter(meshset, name: str, *, keep_input: bool = True, **params: Any) -> list:
    """Apply symfilter filter ``name`` to the current mesh of a ``pymeshlab.MeshSet``.

    Its outputs are added as new layers (the last becomes current), as MeshLab does for filters
    that create layers; with ``keep_input=False`` the input layer is deleted. Returns the output
    Clouds (whose ``meta`` holds what the filter found, e.g. symmetry planes).
    """
    from symfilter.plugin import registry

    spec = registry.get(name)
    step = spec.bind(**params)
    source_id = meshset.current_mesh_id()
    layers = spec.call(_current_layer(meshset), step.args)
    if not keep_input:
        meshset.set_current_mesh(source_id)
        meshset.delete_current_mesh()
    _add_layers(meshset, layers)
    return layers


def run_chain_on_meshset(meshset, chain, *, keep_input: bool = True):
    """Run a chain (an .mlx path or a :class:`~symfilter.plugin.mlx.Chain`) on the current mesh.

    The final layers are added to ``meshset``; returns the per-filter report entries.
    """
    from symfilter.plugin.cloud import Document
    from symfilter.plugin.mlx import Chain, read_mlx
    from symfilter.plugin.script import run_chain

    if not isinstance(chain, Chain):
        chain = read_mlx(chain)
    source_id = meshset.current_mesh_id()
    doc, entries = run_chain(Document([_current_layer(meshset)]), list(chain.steps))
    if not keep_input:
        meshset.set_current_mesh(source_id)
        meshset.delete_current_mesh()
    _add_layers(meshset, doc.layers)
    return entries


def _meshset_class():
    import pymeshlab

    from symfilter.plugin import registry

    class MeshSet(pymeshlab.MeshSet):
        """A ``pymeshlab.MeshSet`` whose methods include symfilter's filters (``ms.voxelize(...)``)."""

        def __getattr__(self, attribute: str):
            spec = registry.find(attribute) if not attribute.startswith("_") else None
            if spec is None or attribute != spec.python_name:
                raise AttributeError(attribute)
            return lambda **params: apply_filter(self, spec.name, **params)

        def __dir__(self):
            return sorted(set(super().__dir__()) | {s.python_name for s in registry.specs()})

        def run_chain(self, chain, **options):
            return run_chain_on_meshset(self, chain, **options)

    return MeshSet


def __getattr__(name: str):
    if name == "MeshSet":  # built lazily so `import symfilter` does not import pymeshlab
        cls = _meshset_class()
        globals()["MeshSet"] = cls
        return cls
    raise AttributeError(f"module 'symfilter' has no attribute {name!r}")
