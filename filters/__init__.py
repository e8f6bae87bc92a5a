# SPDX-License-Identifier: BSD-3-Clause
"""symfilter's filters, one module each; importing this package registers them all."""

from symfilter.filters.add_noise import add_noise
from symfilter.filters.mesh import mesh
from symfilter.filters.mirror_complete import mirror_complete
from symfilter.filters.voxelize import voxelize

__all__ = ["add_noise", "mesh", "mirror_complete", "voxelize"]
