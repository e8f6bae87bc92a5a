# SPDX-License-Identifier: BSD-3-Clause
"""Host applications that run our filters from C++ (MeshLab): the one Python entry point they call."""
