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


def _viewpoint(meshset, viewpoint) -> Any:
    """The camera centre (3,) to judge the current mesh from: the one given, else the one
    :class:`MeshSet` read from the file it loaded (a PLY comment, a PCD ``VIEWPOINT``), else None."""
    import numpy as np

    if viewpoint is None:
        viewpoint = getattr(meshset, "_symfilter_viewpoints", {}).get(meshset.current_mesh_id())
    return None if viewpoint is None else np.asarray(viewpoint, dtype=np.float64).reshape(3)


def _current_layer(meshset, viewpoint=None) -> Any:
    """The current mesh as a Cloud (selection, quality, our attributes; pending matrix applied)."""
    from symfilter.plugin.meshlab import MeshLabSession

    session = MeshLabSession.adopt(meshset, _viewpoint(meshset, viewpoint))
    return session.cloud(meshset.current_mesh_id())


def _add_layers(meshset, layers) -> None:
    from symfilter.plugin.meshlab import add_layer

    for cloud in layers:
        add_layer(meshset, cloud)


def apply_filter(meshset, name: str, *, keep_input: bool = True, viewpoint=None, **params: Any) -> list:
    """Apply symfilter filter ``name`` to the current mesh of a ``pymeshlab.MeshSet``.

    Its outputs are added as new layers (the last becomes current), as MeshLab does for filters
    that create layers; with ``keep_input=False`` the input layer is deleted. ``viewpoint`` (3,):
    the camera centre (default: what :class:`MeshSet` read from the loaded file; a plain
    pymeshlab MeshSet knows none, and the completion then assumes the camera at the origin).
    Returns the output Clouds (whose ``meta`` holds what the filter found, e.g. symmetry planes).
    """
    from symfilter.plugin import registry

    spec = registry.get(name)
    step = spec.bind(**params)
    source_id = meshset.current_mesh_id()
    layers = spec.call(_current_layer(meshset, viewpoint), step.args)
    if not keep_input:
        meshset.set_current_mesh(source_id)
        meshset.delete_current_mesh()
    _add_layers(meshset, layers)
    return layers


def run_chain_on_meshset(meshset, chain, *, keep_input: bool = True, viewpoint=None):
    """Run a chain (an .mlx path or a :class:`~symfilter.plugin.mlx.Chain`) on the current mesh.

    By default the final layers are added to ``meshset`` after its own. With
    ``keep_input=False`` the chain runs in place, as pymeshlab's ``apply_filter_script`` does:
    MeshLab built-ins act on the MeshSet itself (its layers, selections, matrices), and where one
    of our filters runs, its outputs replace the layers. ``viewpoint`` as in :func:`apply_filter`.
    Returns the per-filter report entries.
    """
    from symfilter.plugin.cloud import Document
    from symfilter.plugin.meshlab import MeshLabSession
    from symfilter.plugin.mlx import Chain, read_mlx
    from symfilter.plugin.script import run_chain

    if not isinstance(chain, Chain):
        chain = read_mlx(chain)
    if not keep_input:
        session = MeshLabSession.adopt(meshset, _viewpoint(meshset, viewpoint))
        _, entries = run_chain(None, list(chain.steps), session=session)
        return entries
    doc, entries = run_chain(Document([_current_layer(meshset, viewpoint)]), list(chain.steps))
    _add_layers(meshset, doc.layers)
    return entries


def _file_viewpoint(path) -> Any:
    """The viewpoint a scan file records, or None (also when symfilter's reader refuses the file)."""
    from symfilter.plugin.io import ScanError, load_scan

    try:
        return load_scan(path).viewpoint
    except (ScanError, OSError, ValueError):
        return None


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

        def load_new_mesh(self, file_name, *args, **kwargs):
            """pymeshlab's loader; the file's viewpoint (PLY comment, PCD ``VIEWPOINT``) is kept for our filters."""
            super().load_new_mesh(os.fspath(file_name), *args, **kwargs)
            viewpoint = _file_viewpoint(file_name)
            if viewpoint is not None:
                self.__dict__.setdefault("_symfilter_viewpoints", {})[self.current_mesh_id()] = viewpoint

    return MeshSet


def __getattr__(name: str):
    if name == "MeshSet":  # built lazily so `import symfilter` does not import pymeshlab
        cls = _meshset_class()
        globals()["MeshSet"] = cls
        return cls
    raise AttributeError(f"module 'symfilter' has no attribute {name!r}")
