// A k-d tree (nanoflann) over a cloud centred on its centroid, searched in float32, so
// georeferenced coordinates are made small first. Internal, header-only. nanoflann rather than
// PCL's FLANN wrapper: that one allocates and enters an OpenMP region on every query (~3 us a
// query here against ~0.3 us), and ICP asks millions of them.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include <nanoflann.hpp>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/cloud/transform.h"

namespace lprnet::detail {

class CentredKdTree {
 public:
  explicit CentredKdTree(const cloud::PointCloud& c) : origin_(cloud::Centroid(c)) {
    points_.points.resize(c.size());
    for (std::size_t i = 0; i < c.size(); ++i) {
      const Eigen::Vector3d d = c.xyz[i] - origin_;
      points_.points[i] = {static_cast<float>(d.x()), static_cast<float>(d.y()),
                           static_cast<float>(d.z())};
    }
    index_ = std::make_unique<Index>(3, points_, nanoflann::KDTreeSingleIndexAdaptorParams(12));
  }
  // The index refers to points_: the tree stays where it was built.
  CentredKdTree(const CentredKdTree&) = delete;
  CentredKdTree& operator=(const CentredKdTree&) = delete;
  /// The origin subtracted from every point.
  const Eigen::Vector3d& origin() const { return origin_; }
  /// Nearest point to a query already in the centred frame; false for an empty tree.
  bool NearestCentred(const Eigen::Vector3d& q, std::size_t* index, float* squared) const {
    if (points_.points.empty()) return false;
    const float query[3] = {static_cast<float>(q.x()), static_cast<float>(q.y()),
                            static_cast<float>(q.z())};
    uint32_t i = 0;
    if (index_->knnSearch(query, 1, &i, squared) < 1) return false;
    *index = i;
    return true;
  }
  /// The k nearest points to a centred query, nearest first; fewer for a small tree.
  std::size_t KNearestCentred(const Eigen::Vector3d& q, std::size_t k, std::vector<uint32_t>* index,
                              std::vector<float>* squared) const {
    index->resize(k);
    squared->resize(k);
    if (points_.points.empty() || k == 0) return 0;
    const float query[3] = {static_cast<float>(q.x()), static_cast<float>(q.y()),
                            static_cast<float>(q.z())};
    const std::size_t n = index_->knnSearch(query, k, index->data(), squared->data());
    index->resize(n);
    squared->resize(n);
    return n;
  }
  /// Point i in the centred frame.
  Eigen::Vector3d Centred(std::size_t i) const {
    const auto& p = points_.points[i];
    return Eigen::Vector3d(p[0], p[1], p[2]);
  }
  std::size_t size() const { return points_.points.size(); }

 private:
  // nanoflann's dataset interface over the centred float copy.
  struct Points {
    std::vector<std::array<float, 3>> points;
    std::size_t kdtree_get_point_count() const { return points.size(); }
    float kdtree_get_pt(std::size_t i, std::size_t dim) const { return points[i][dim]; }
    template <class Box>
    bool kdtree_get_bbox(Box&) const {
      return false;
    }
  };
  using Index = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Points>,
                                                    Points, 3, uint32_t>;
  Eigen::Vector3d origin_;
  Points points_;
  std::unique_ptr<Index> index_;
};

}  // namespace lprnet::detail
