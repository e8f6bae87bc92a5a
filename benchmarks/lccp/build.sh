#!/usr/bin/env bash
# Build the PCL LCCP reference driver of `python -m benchmarks.separation` against Debian's libpcl-dev
# (`apt-get install libpcl-dev`; PCL itself is never built here). Usage: build.sh OUT_BINARY
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/../out/lccp_driver}"
mkdir -p "$(dirname "$out")"
flags="$(pkg-config --cflags --libs pcl_segmentation pcl_sample_consensus pcl_octree pcl_kdtree pcl_search pcl_features pcl_common)"
# PCL's headers want Eigen and (for supervoxels) nothing else from VTK
# shellcheck disable=SC2086
g++ -O2 -std=c++17 -o "$out.tmp" "$here/lccp_driver.cpp" $flags -w
mv "$out.tmp" "$out"
echo "$out"
