# SPDX-License-Identifier: BSD-3-Clause
"""symfilter: complete single-view depth scans into whole objects by reflective symmetry.

The MeshLab-facing API lives here (``apply_filter``, ``run_chain_on_meshset``); the filters are
in :mod:`symfilter.filters`, the framework in :mod:`symfilter.plugin`.
"""

__version__ = "0.1.0"
