// The peer for `robot-agent perceive`: PCL's plain tabletop pipeline, as
// PCL's tutorials build it. Passthrough to the sensor's range (z <= 1.4 m in
// the camera frame), optionally a 1 cm voxel grid, the dominant plane by
// RANSAC (SACSegmentation, 1 cm, 1000 iterations), the points off it
// (ExtractIndices), then Euclidean clusters (2.5 cm, at least 100 points;
// at least 10 after the voxel grid). Prints one JSON line: the median time
// of each stage over the runs, and every cluster's centroid and size.
//
// Build (Debian's libpcl-dev):
//   g++ -O2 -std=c++17 bench-peers/pcl_tabletop.cpp -o /tmp/pcl_tabletop \
//     $(pkg-config --cflags --libs pcl_segmentation pcl_filters pcl_io)
// Run: /tmp/pcl_tabletop FILE.pcd [voxel_m] [runs]
#include <pcl/filters/extract_indices.h>
#include <pcl/filters/passthrough.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

using Cloud = pcl::PointCloud<pcl::PointXYZ>;
using Clock = std::chrono::steady_clock;

static double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

static double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s FILE.pcd [voxel_m] [runs]\n", argv[0]);
    return 2;
  }
  const double voxel = argc > 2 ? std::atof(argv[2]) : 0.0;
  const int runs = argc > 3 ? std::atoi(argv[3]) : 5;
  Cloud::Ptr input(new Cloud);
  if (pcl::io::loadPCDFile(argv[1], *input) != 0) return 1;
  std::vector<double> t_range, t_voxel, t_plane, t_clusters, t_total;
  std::vector<pcl::PointIndices> clusters;
  Cloud::Ptr off(new Cloud);
  for (int run = 0; run < runs; ++run) {
    auto start = Clock::now();
    auto t = Clock::now();
    Cloud::Ptr ranged(new Cloud);
    pcl::PassThrough<pcl::PointXYZ> pass;
    pass.setInputCloud(input);
    pass.setFilterFieldName("z");
    pass.setFilterLimits(0.0, 1.4);
    pass.filter(*ranged);
    t_range.push_back(ms_since(t));
    t = Clock::now();
    Cloud::Ptr cloud = ranged;
    if (voxel > 0.0) {
      Cloud::Ptr down(new Cloud);
      pcl::VoxelGrid<pcl::PointXYZ> grid;
      grid.setInputCloud(ranged);
      grid.setLeafSize(voxel, voxel, voxel);
      grid.filter(*down);
      cloud = down;
    }
    t_voxel.push_back(ms_since(t));
    t = Clock::now();
    pcl::SACSegmentation<pcl::PointXYZ> seg;
    seg.setOptimizeCoefficients(true);
    seg.setModelType(pcl::SACMODEL_PLANE);
    seg.setMethodType(pcl::SAC_RANSAC);
    seg.setMaxIterations(1000);
    seg.setDistanceThreshold(0.01);
    seg.setInputCloud(cloud);
    pcl::PointIndices::Ptr inliers(new pcl::PointIndices);
    pcl::ModelCoefficients coefficients;
    seg.segment(*inliers, coefficients);
    pcl::ExtractIndices<pcl::PointXYZ> extract;
    extract.setInputCloud(cloud);
    extract.setIndices(inliers);
    extract.setNegative(true);
    off.reset(new Cloud);
    extract.filter(*off);
    t_plane.push_back(ms_since(t));
    t = Clock::now();
    pcl::search::KdTree<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
    tree->setInputCloud(off);
    pcl::EuclideanClusterExtraction<pcl::PointXYZ> ec;
    ec.setClusterTolerance(0.025);
    ec.setMinClusterSize(voxel > 0.0 ? 10 : 100);
    ec.setMaxClusterSize(10000000);
    ec.setSearchMethod(tree);
    ec.setInputCloud(off);
    clusters.clear();
    ec.extract(clusters);
    t_clusters.push_back(ms_since(t));
    t_total.push_back(ms_since(start));
  }
  std::printf("{\"file\":\"%s\",\"voxel_m\":%g,\"runs\":%d,\"ms_range\":%.2f,\"ms_voxel\":%.2f,\"ms_plane\":%.2f,\"ms_clusters\":%.2f,\"ms_total\":%.2f,\"clusters\":[",
              argv[1], voxel, runs, median(t_range), median(t_voxel), median(t_plane), median(t_clusters), median(t_total));
  for (size_t i = 0; i < clusters.size(); ++i) {
    double c[3] = {0, 0, 0};
    for (int idx : clusters[i].indices) {
      c[0] += (*off)[idx].x;
      c[1] += (*off)[idx].y;
      c[2] += (*off)[idx].z;
    }
    const double n = clusters[i].indices.size();
    std::printf("%s{\"points\":%zu,\"centroid\":[%.3f,%.3f,%.3f]}", i ? "," : "", clusters[i].indices.size(), c[0] / n, c[1] / n, c[2] / n);
  }
  std::printf("]}\n");
  return 0;
}
