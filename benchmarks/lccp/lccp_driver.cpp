// SPDX-License-Identifier: BSD-3-Clause
// PCL's LCCP (Stein et al., CVPR 2014) as a reference row of `python -m benchmarks.separation`:
// the dominant plane out by RANSAC, supervoxels, LCCP, one label per input point.
//
//   lccp_driver IN.bin OUT.bin voxel seed color spatial normal concavity_deg smoothness k_factor
//               min_segment_size sanity(0|1) plane_distance
//
// IN.bin: uint64 n, then n x 3 float32 xyz (metres, camera frame), then n x 3 uint8 rgb.
// OUT.bin: n int32 labels (-1: the plane or no segment), then float64 seconds of the segmentation
// alone (plane, supervoxels, LCCP; not the file I/O). Points at z <= 0 (behind the camera) get -1.
// Built by benchmarks/lccp/build.sh against Debian's libpcl-dev; the benchmark skips it, with the
// reason, where PCL is absent.
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <vector>

#include <pcl/ModelCoefficients.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/segmentation/lccp_segmentation.h>
#include <pcl/segmentation/sac_segmentation.h>
#include <pcl/segmentation/supervoxel_clustering.h>

using PointT = pcl::PointXYZRGBA;

int main(int argc, char** argv) {
  if (argc != 14) {
    std::fprintf(stderr, "usage: %s IN.bin OUT.bin voxel seed color spatial normal concavity_deg smoothness "
                         "k_factor min_segment_size sanity plane_distance\n", argv[0]);
    return 2;
  }
  const float voxel = std::atof(argv[3]), seed = std::atof(argv[4]), color = std::atof(argv[5]);
  const float spatial = std::atof(argv[6]), normal = std::atof(argv[7]), concavity = std::atof(argv[8]);
  const float smoothness = std::atof(argv[9]);
  const unsigned k_factor = std::atoi(argv[10]), min_segment = std::atoi(argv[11]);
  const bool sanity = std::atoi(argv[12]) != 0;
  const double plane_distance = std::atof(argv[13]);

  std::FILE* in = std::fopen(argv[1], "rb");
  if (!in) { std::perror(argv[1]); return 1; }
  std::uint64_t n = 0;
  if (std::fread(&n, sizeof n, 1, in) != 1) { std::fprintf(stderr, "%s: no point count\n", argv[1]); return 1; }
  std::vector<float> xyz(3 * n);
  std::vector<std::uint8_t> rgb(3 * n);
  if (std::fread(xyz.data(), sizeof(float), 3 * n, in) != 3 * n ||
      std::fread(rgb.data(), 1, 3 * n, in) != 3 * n) {
    std::fprintf(stderr, "%s: truncated\n", argv[1]);
    return 1;
  }
  std::fclose(in);

  const auto start = std::chrono::steady_clock::now();
  pcl::PointCloud<PointT>::Ptr cloud(new pcl::PointCloud<PointT>);
  cloud->resize(n);
  for (std::uint64_t i = 0; i < n; ++i) {
    PointT& p = (*cloud)[i];
    p.x = xyz[3 * i]; p.y = xyz[3 * i + 1]; p.z = xyz[3 * i + 2];
    p.r = rgb[3 * i]; p.g = rgb[3 * i + 1]; p.b = rgb[3 * i + 2]; p.a = 255;
  }

  // the same rule for every method of the table: the dominant plane out, RANSAC at plane_distance
  pcl::SACSegmentation<PointT> plane;  // not random: PCL seeds its sampler with a constant
  plane.setOptimizeCoefficients(true);
  plane.setModelType(pcl::SACMODEL_PLANE);
  plane.setMethodType(pcl::SAC_RANSAC);
  plane.setDistanceThreshold(plane_distance);
  plane.setMaxIterations(1000);
  plane.setInputCloud(cloud);
  pcl::PointIndices inliers;
  pcl::ModelCoefficients coefficients;
  plane.segment(inliers, coefficients);
  std::vector<char> on_plane(n, 0);
  for (int i : inliers.indices) on_plane[i] = 1;
  pcl::PointCloud<PointT>::Ptr rest(new pcl::PointCloud<PointT>);
  std::vector<std::uint64_t> rest_index;
  for (std::uint64_t i = 0; i < n; ++i)  // supervoxels' camera transform needs z > 0 (PCL aborts otherwise)
    if (!on_plane[i] && (*cloud)[i].z > 0.0f) { rest->push_back((*cloud)[i]); rest_index.push_back(i); }

  std::vector<std::int32_t> labels(n, -1);
  if (!rest->empty()) {
    pcl::SupervoxelClustering<PointT> supervoxels(voxel, seed);
    supervoxels.setUseSingleCameraTransform(true);  // camera at the origin, as the scans are
    supervoxels.setInputCloud(rest);
    supervoxels.setColorImportance(color);
    supervoxels.setSpatialImportance(spatial);
    supervoxels.setNormalImportance(normal);
    std::map<std::uint32_t, pcl::Supervoxel<PointT>::Ptr> clusters;
    supervoxels.extract(clusters);
    std::multimap<std::uint32_t, std::uint32_t> adjacency;
    supervoxels.getSupervoxelAdjacency(adjacency);

    pcl::LCCPSegmentation<PointT> lccp;
    lccp.setConcavityToleranceThreshold(concavity);
    lccp.setSanityCheck(sanity);
    lccp.setSmoothnessCheck(true, voxel, seed, smoothness);
    lccp.setKFactor(k_factor);
    lccp.setMinSegmentSize(min_segment);
    lccp.setInputSupervoxels(clusters, adjacency);
    lccp.segment();
    pcl::PointCloud<pcl::PointXYZL>::Ptr labelled = supervoxels.getLabeledCloud();  // one per point of `rest`
    lccp.relabelCloud(*labelled);
    for (std::size_t j = 0; j < labelled->size() && j < rest_index.size(); ++j) {
      const std::uint32_t label = (*labelled)[j].label;
      labels[rest_index[j]] = label == 0 ? -1 : static_cast<std::int32_t>(label);
    }
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  std::FILE* out = std::fopen(argv[2], "wb");
  if (!out) { std::perror(argv[2]); return 1; }
  const bool written = std::fwrite(labels.data(), sizeof(std::int32_t), n, out) == n &&
                       std::fwrite(&seconds, sizeof seconds, 1, out) == 1;
  if (std::fclose(out) != 0 || !written) { std::fprintf(stderr, "%s: write failed\n", argv[2]); return 1; }
  return 0;
}
