# SPDX-License-Identifier: BSD-3-Clause
"""The sample chains built in Python; `python samples/chains/chains.py` rewrites the .mlx files.

Each chain exists twice (here and as .mlx); tests/test_chains_parity.py checks they agree.
"""

from __future__ import annotations

import sys
from pathlib import Path

from symfilter.plugin import registry, rel
from symfilter.plugin.meshlab import MeshLabStep
from symfilter.plugin.mlx import Chain, chain_of

HERE = Path(__file__).resolve().parent


def _step(name: str, **args):
    return registry.get(name).bind(**args)


def thesis_stages(mirror: dict) -> list:
    """The thesis's pipeline and parameters (voxel 0.1, RANSAC 0.015, accept 2.0)."""
    return [_step("voxelize", voxel_size=0.1), _step("strip-edges"), _step("split-planes", distance=0.015),
            _step("make-corners"), _step("mirror-complete", voxel_size=0.1, accept_score=2.0, **mirror)]


#: separate's settings for real tabletop frames, chosen on the tuning half of benchmarks/separation.py
TABLETOP = dict(split="convexity", min_cluster_size=220)

IMPROVED = dict(score="visibility", max_free_space=0.02, plane_bisectors=True, refine_planes=True, mirror_source="input",
                output_voxel_factor=0.0)


def chains() -> dict[str, Chain]:
    return {
        "thesis": chain_of(*thesis_stages({"score": "visibility"})),
        "thesis-verbatim": chain_of(*thesis_stages({"score": "sum", "drop_occluding": False})),
        "thesis-mesh": chain_of(*thesis_stages({"score": "visibility"}), _step("mesh", method="naive")),
        "scene": chain_of(_step("separate"), *thesis_stages({"score": "visibility", "fill_bottom": True})),
        "symfilter": chain_of(_step("symmetry-complete")),
        "symfilter-table": chain_of(_step("separate"), _step("symmetry-complete")),
        "corners": chain_of(_step("strip-edges"), _step("split-planes", distance=0.015), _step("make-corners"),
                            _step("mirror-complete", voxel_size=0.1, **IMPROVED)),
        "scene-kinect": chain_of(_step("separate"), _step("voxelize", voxel_size=rel(0.01)), _step("strip-edges"),
                                 _step("split-planes", distance=rel(0.02)), _step("make-corners"),
                                 _step("mirror-complete", voxel_size=rel(0.03), **IMPROVED)),
        "relative": chain_of(_step("voxelize", voxel_size=rel(0.037)), _step("strip-edges"),
                             _step("split-planes", distance=rel(0.0055)), _step("make-corners"),
                             _step("mirror-complete", voxel_size=rel(0.037), score="visibility"),
                             _step("mesh", method="poisson")),
        "tabletop": chain_of(_step("separate", **TABLETOP)),
        # other objects may hide parts of each one: an empty silhouette pixel is no evidence there
        # whole objects for completion: a cup's inner wall joins its outer wall (mOSD labels them apart)
        "tabletop-complete": chain_of(_step("separate", **TABLETOP, join_revolved=True),
                                      _step("symmetry-complete", silhouette_free=False, fill_bottom=True)),
        "mixed-meshlab": chain_of(
            "Remove Duplicate Vertices", _step("voxelize", voxel_size=rel(0.02)),
            MeshLabStep.from_mlx("Compute normals for point sets", [  # Param attributes as MeshLab writes them
                {"name": "K", "type": "RichInt", "value": "12"},
                {"name": "smoothIter", "type": "RichInt", "value": "0"},
                {"name": "flipFlag", "type": "RichBool", "value": "false"},
                {"name": "viewPos", "type": "RichPosition", "x": "0", "y": "0", "z": "0"}]),
            _step("add-noise", noise=rel(0.002), seed=1)),
    }


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE
    for name, chain in chains().items():
        (out / f"{name}.mlx").write_text(chain.to_mlx())
        print(f"wrote {out / name}.mlx ({len(chain)} filters)")
