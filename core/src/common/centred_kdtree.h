// A k-d tree (nanoflann) over a cloud centred on its centroid, searched in float32, so
// georeferenced coordinates are made small first. Internal, header-only. nanoflann rather than
// PCL's FLANN wrapper: that one allocates and enters an OpenMP region on every query (~3 us a
// query here against ~0.3 us), and ICP asks millions of them.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include <nanoflann.hpp>

#include "lprnet/cloud/parallel.h"
#include "lprnet/cloud/point_cloud.h"
#include "lprnet/cloud/transform.h"

namespace lprnet::detail {

// Above kForestPoints the points are split into slabs along x, one tree each, built in
// parallel (a survey block's 10 M-point target took 7 s in one thread); a query searches its
// own slab first and another only while that slab could still hold a nearer point, so the
// answers are those of one tree (up to the order of exact ties).
class CentredKdTree {
 public:
  static constexpr std::size_t kForestPoints = 1000000;

  explicit CentredKdTree(const cloud::PointCloud& c) : origin_(cloud::Centroid(c)) {
    all_.resize(c.size());
    for (std::size_t i = 0; i < c.size(); ++i) {
      const Eigen::Vector3d d = c.xyz[i] - origin_;
      all_[i] = {static_cast<float>(d.x()), static_cast<float>(d.y()), static_cast<float>(d.z())};
    }
    const unsigned threads = cloud::DefaultThreads();
    const std::size_t slabs = c.size() >= kForestPoints && threads > 1 ? std::min(threads, 8u) : 1;
    if (slabs > 1) {
      std::vector<float> xs;  // slab edges from the x quantiles of a strided sample
      for (std::size_t i = 0; i < all_.size(); i += 64) xs.push_back(all_[i][0]);
      std::sort(xs.begin(), xs.end());
      for (std::size_t b = 1; b < slabs; ++b) edges_.push_back(xs[b * xs.size() / slabs]);
    }
    slabs_.resize(edges_.size() + 1);
    std::vector<std::size_t> count(slabs_.size(), 0);
    for (const auto& p : all_) ++count[SlabOf(p[0])];
    for (std::size_t b = 0; b < slabs_.size(); ++b) {
      slabs_[b].points.points.reserve(count[b]);
      slabs_[b].global.reserve(count[b]);
    }
    for (std::size_t i = 0; i < all_.size(); ++i) {
      Slab& slab = slabs_[SlabOf(all_[i][0])];
      slab.points.points.push_back(all_[i]);
      slab.global.push_back(static_cast<uint32_t>(i));
    }
    cloud::ParallelFor(slabs_.size(), threads, [&](std::size_t b) {
      slabs_[b].index = std::make_unique<Index>(3, slabs_[b].points,
                                                nanoflann::KDTreeSingleIndexAdaptorParams(12));
    });
  }
  // The index refers to its points: the tree stays where it was built.
  CentredKdTree(const CentredKdTree&) = delete;
  CentredKdTree& operator=(const CentredKdTree&) = delete;
  /// The origin subtracted from every point.
  const Eigen::Vector3d& origin() const { return origin_; }
  /// Nearest point to a query already in the centred frame; false for an empty tree.
  bool NearestCentred(const Eigen::Vector3d& q, std::size_t* index, float* squared) const {
    if (all_.empty()) return false;
    const float query[3] = {static_cast<float>(q.x()), static_cast<float>(q.y()),
                            static_cast<float>(q.z())};
    bool found = false;
    Visit(query[0], [&](const Slab& slab, float gap) {
      if (found && gap * gap > *squared) return;
      uint32_t i = 0;
      float d = 0;
      if (slab.points.points.empty() || slab.index->knnSearch(query, 1, &i, &d) < 1) return;
      if (!found || d < *squared || (d == *squared && slab.global[i] < *index)) {
        *index = slab.global[i];
        *squared = d;
        found = true;
      }
    });
    return found;
  }
  /// The k nearest points to a centred query, nearest first; fewer for a small tree.
  std::size_t KNearestCentred(const Eigen::Vector3d& q, std::size_t k, std::vector<uint32_t>* index,
                              std::vector<float>* squared) const {
    index->clear();
    squared->clear();
    if (all_.empty() || k == 0) return 0;
    const float query[3] = {static_cast<float>(q.x()), static_cast<float>(q.y()),
                            static_cast<float>(q.z())};
    if (slabs_.size() == 1) {
      index->resize(k);
      squared->resize(k);
      const std::size_t n = slabs_[0].index->knnSearch(query, k, index->data(), squared->data());
      index->resize(n);
      squared->resize(n);
      return n;
    }
    std::vector<std::pair<float, uint32_t>> best;
    std::vector<uint32_t> i(k);
    std::vector<float> d(k);
    Visit(query[0], [&](const Slab& slab, float gap) {
      if (best.size() == k && gap * gap > best.back().first) return;
      if (slab.points.points.empty()) return;
      const std::size_t n = slab.index->knnSearch(query, k, i.data(), d.data());
      for (std::size_t j = 0; j < n; ++j) best.emplace_back(d[j], slab.global[i[j]]);
      std::sort(best.begin(), best.end());
      if (best.size() > k) best.resize(k);
    });
    for (const auto& [dist, g] : best) {
      squared->push_back(dist);
      index->push_back(g);
    }
    return best.size();
  }
  /// Point i in the centred frame.
  Eigen::Vector3d Centred(std::size_t i) const {
    const auto& p = all_[i];
    return Eigen::Vector3d(p[0], p[1], p[2]);
  }
  std::size_t size() const { return all_.size(); }

 private:
  // nanoflann's dataset interface over a centred float copy.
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
  struct Slab {
    Points points;
    std::vector<uint32_t> global;  // index into all_ of each of the slab's points
    std::unique_ptr<Index> index;
  };

  std::size_t SlabOf(float x) const {
    return static_cast<std::size_t>(std::upper_bound(edges_.begin(), edges_.end(), x) -
                                    edges_.begin());
  }
  // The query's own slab, then the others outwards, each with its distance along x from the
  // query (0 for its own); `f` skips those that cannot hold anything nearer.
  template <class F>
  void Visit(float x, F&& f) const {
    const std::size_t own = SlabOf(x);
    f(slabs_[own], 0.0f);
    for (std::size_t step = 1; step < slabs_.size(); ++step) {
      if (own >= step) f(slabs_[own - step], x - edges_[own - step]);
      if (own + step < slabs_.size()) f(slabs_[own + step], edges_[own + step - 1] - x);
    }
  }

  Eigen::Vector3d origin_;
  std::vector<std::array<float, 3>> all_;
  std::vector<float> edges_;  // slab b holds edges_[b - 1] <= x < edges_[b]
  std::vector<Slab> slabs_;
};

}  // namespace lprnet::detail
