# SPDX-License-Identifier: BSD-3-Clause
"""symfilter's filters, one module each; importing this package registers them all."""

from symfilter.filters.add_noise import add_noise
from symfilter.filters.denoise import denoise
from symfilter.filters.make_corners import make_corners
from symfilter.filters.mesh import mesh
from symfilter.filters.mirror_complete import mirror_complete
from symfilter.filters.separate import separate
from symfilter.filters.split_planes import split_planes
from symfilter.filters.strip_edges import strip_edges
from symfilter.filters.symmetry_complete import symmetry_complete
from symfilter.filters.voxelize import voxelize

__all__ = ["add_noise", "denoise", "make_corners", "mesh", "mirror_complete", "separate", "split_planes", "strip_edges", "symmetry_complete",
           "voxelize"]
