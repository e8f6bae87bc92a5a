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


def _session(meshset, viewpoint=None) -> Any:
    """The MeshSet as a session kept in place: its current mesh is the object layer, seen from
    ``viewpoint`` (3,) when given, else from the one known for that mesh (read from the file
    :class:`MeshSet` loaded it from, or left by one of our filters)."""
    import numpy as np

    from symfilter.plugin.meshlab import MeshLabSession

    if viewpoint is not None:
        viewpoint = np.asarray(viewpoint, dtype=np.float64).reshape(3)
    return MeshLabSession.adopt(meshset, viewpoint)


def _run(meshset, steps, *, keep_input: bool, viewpoint, replace: bool = False) -> Any:
    """Run ``steps`` through the engine on the current mesh. Its outputs become new layers (the
    last current; with ``replace``, instead of the current mesh); with ``keep_input=False`` the
    chain runs in place on the MeshSet."""
    from symfilter.plugin.cloud import Document
    from symfilter.plugin.engine import Engine
    from symfilter.plugin.meshlab import add_layer

    session = _session(meshset, viewpoint)
    engine = Engine(steps)
    if not keep_input:
        return engine.run(None, session=session)
    source_id = meshset.current_mesh_id()
    run = engine.run(Document([session.cloud(source_id)]))
    if replace:
        meshset.set_current_mesh(source_id)
        meshset.delete_current_mesh()
    for cloud in run.layers:
        add_layer(meshset, cloud)
    return run


def apply_filter(meshset, name: str, *, keep_input: bool = True, viewpoint=None, **params: Any) -> list:
    """Apply symfilter filter ``name`` to the current mesh of a ``pymeshlab.MeshSet``.

    Its outputs are added as new layers (the last becomes current), as MeshLab does for filters
    that create layers; with ``keep_input=False`` the input layer is deleted. ``viewpoint`` (3,):
    the camera centre (default: what :class:`MeshSet` read from the loaded file, or what our
    filter that made the current mesh knew; a plain pymeshlab MeshSet's own loads know none, and
    the completion then assumes the camera at the origin). The metadata our filters leave
    (planes, corners, the support plane) stays with the layers they add, so the next filter finds it.
    Returns the output Clouds (whose ``meta`` holds what the filter found, e.g. symmetry planes;
    the filter's report is the entry :func:`run_chain_on_meshset` returns, not part of ``meta``).

    Raises
    ------
    symfilter.plugin.ContractError
        When the current mesh lacks what the filter requires (``make-corners`` on a mesh
        ``split-planes`` did not make).
    """
    from symfilter.plugin import registry

    step = registry.get(name).bind(**params)
    return _run(meshset, [step], keep_input=True, viewpoint=viewpoint, replace=not keep_input).layers


def run_chain_on_meshset(meshset, chain, *, keep_input: bool = True, viewpoint=None):
    """Run a chain (an .mlx path or a :class:`~symfilter.plugin.mlx.Chain`) on the current mesh.

    By default the final layers are added to ``meshset`` after its own. With
    ``keep_input=False`` the chain runs in place, as pymeshlab's ``apply_filter_script`` does:
    MeshLab built-ins act on the MeshSet itself (its layers, selections, matrices), and where one
    of our filters runs, its outputs replace the layers. ``viewpoint`` as in :func:`apply_filter`.
    Returns the per-filter report entries.
    """
    from symfilter.plugin.meshlab import LayerModel
    from symfilter.plugin.mlx import Chain, read_mlx

    if not isinstance(chain, Chain):
        # its mesh ids are those of this MeshSet, not of one loaded scan
        chain = read_mlx(chain, LayerModel.of_meshset(meshset) if not keep_input else None)
    return _run(meshset, chain.steps, keep_input=keep_input, viewpoint=viewpoint).reports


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

        def mesh(self, *args, **params):
            """pymeshlab's ``mesh(id)`` (a mesh of the set); without an id, our ``mesh`` filter
            (``ms.mesh(method="poisson")``), whose name pymeshlab's method would otherwise hide."""
            if args or "id" in params:
                return super().mesh(*args, **params)
            return apply_filter(self, "mesh", **params)

        def load_new_mesh(self, file_name, *args, **kwargs):
            """pymeshlab's loader; the file's viewpoint (PLY comment, PCD ``VIEWPOINT``) is kept for our filters."""
            from symfilter.plugin.meshlab import record_viewpoint

            super().load_new_mesh(os.fspath(file_name), *args, **kwargs)
            viewpoint = _file_viewpoint(file_name)
            if viewpoint is not None:
                record_viewpoint(self, self.current_mesh_id(), viewpoint)

    return MeshSet


def __getattr__(name: str):
    if name == "MeshSet":  # built lazily so `import symfilter` does not import pymeshlab
        cls = _meshset_class()
        globals()["MeshSet"] = cls
        return cls
    raise AttributeError(f"module 'symfilter' has no attribute {name!r}")
