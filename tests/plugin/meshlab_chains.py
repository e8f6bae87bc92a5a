# SPDX-License-Identifier: BSD-3-Clause
"""MeshLab chains that depend on state MeshLab keeps between filters, recorded by pymeshlab itself.

Each recipe applies pymeshlab filters to a MeshSet holding one input mesh; :func:`record` saves
what pymeshlab recorded (``save_filter_script``) and :func:`reference` replays that script the
way pymeshlab runs it (``load_filter_script`` + ``apply_filter_script``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def select_then_delete(ms):
    ms.compute_selection_by_edge_length(threshold=ms.current_mesh().bounding_box().diagonal() * 0.012)
    ms.meshing_remove_selected_faces()


def translate_freeze_align(ms):
    ms.compute_matrix_from_translation(traslmethod=0, axisx=0.1, axisy=-0.05, axisz=0.2, freeze=False)
    ms.apply_matrix_freeze()
    ms.compute_matrix_by_principal_axis(pointsflag=True, freeze=False)
    ms.apply_matrix_freeze()


def normals_then_poisson(ms):
    ms.compute_normal_for_point_clouds(k=10)
    ms.generate_surface_reconstruction_screened_poisson(depth=5, threads=1)


def cube_catmull_butterfly(ms):
    ms.create_cube()
    ms.meshing_surface_subdivision_catmull_clark()
    ms.meshing_surface_subdivision_butterfly(iterations=2)


def _poisson_disk(ms, samples: int):
    # a point cloud has no surface to sample: MeshLab subsamples its points instead
    ms.generate_sampling_poisson_disk(samplenum=samples, subsample=ms.current_mesh().is_point_cloud())


def sample_delete_then_clean(ms):
    _poisson_disk(ms, 400)
    ms.delete_current_mesh()
    ms.meshing_remove_duplicate_vertices()
    ms.compute_normal_for_point_clouds(k=8)


def aspect_ratio_colorized(ms):
    ms.compute_scalar_by_aspect_ratio_per_face()
    ms.compute_color_from_scalar_per_face()
    ms.compute_selection_by_scalar_per_face(minq=0.0, maxq=0.3)
    ms.meshing_remove_selected_faces()


def sample_then_hausdorff(ms):
    _poisson_disk(ms, 300)
    ms.get_hausdorff_distance(sampledmesh=1, targetmesh=0, savesample=True, samplenum=300)


def copies_deleted_then_hausdorff(ms):
    # deleting the current layer makes current the one now at its place, else the first (not the last)
    for _ in range(3):
        ms.generate_copy_of_current_mesh()
    ms.delete_current_mesh()
    ms.delete_current_mesh()
    ms.get_hausdorff_distance(sampledmesh=1, targetmesh=2, samplenum=300)


#: recipe name -> (recipe, inputs it applies to: "mesh" (the mug) and/or "points" (box.ply))
CHAINS = {
    "select_then_delete": (select_then_delete, ("mesh",)),
    "translate_freeze_align": (translate_freeze_align, ("mesh", "points")),
    "normals_then_poisson": (normals_then_poisson, ("mesh", "points")),
    "cube_catmull_butterfly": (cube_catmull_butterfly, ("mesh",)),
    "sample_delete_then_clean": (sample_delete_then_clean, ("mesh", "points")),
    "aspect_ratio_colorized": (aspect_ratio_colorized, ("mesh",)),
    "sample_then_hausdorff": (sample_then_hausdorff, ("mesh", "points")),
    "copies_deleted_then_hausdorff": (copies_deleted_then_hausdorff, ("points",)),
}


def record(name: str, scan: Path, out: Path) -> Path:
    """The .mlx pymeshlab saves after running recipe ``name`` on ``scan``."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(scan))
    CHAINS[name][0](ms)
    ms.save_filter_script(str(out))
    return out


def reference(script: Path, scan: Path):
    """pymeshlab's own result of ``script`` on ``scan``: the MeshSet after apply_filter_script."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(scan))
    ms.load_filter_script(str(script))
    ms.apply_filter_script()
    return ms


def layers_of(ms) -> list[tuple[np.ndarray, np.ndarray]]:
    """(vertices with the pending matrix applied, faces) of every mesh, in id order."""
    out, mesh_id = [], 0
    while len(out) < ms.mesh_number():
        if ms.mesh_id_exists(mesh_id):
            mesh = ms.mesh(mesh_id)
            out.append((np.array(mesh.transformed_vertex_matrix()), np.array(mesh.face_matrix())))
        mesh_id += 1
    return out
