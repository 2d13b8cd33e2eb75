// Helpers shared by the test suites: data location and scratch folders.
#pragma once

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Core>

#include <Eigen/LU>
#include "lprnet/cloud/point_cloud.h"
#include "lprnet/cloud/transform.h"
#include "lprnet/sim/scene.h"

namespace lprnet::testing {

/// A registration case with its answer.
struct KnownPair {
  cloud::PointCloud source, target;
  Eigen::Matrix4d truth = Eigen::Matrix4d::Identity();  ///< Maps source onto target.
};

/// A generated 80 m scene (LiDAR + photogrammetry) at UTM 32N coordinates.
inline sim::Scene UtmScene(uint64_t seed) {
  sim::SceneSettings s;
  s.seed = seed;
  s.size_m = 80;
  s.origin_x = 600000;
  s.origin_y = 5000000;
  s.epsg = 32632;
  return sim::MakeScene(s);
}

/// A 40 m generated scene at UTM magnitude and a copy of it moved about a tilted axis.
inline KnownPair MovedScene(double degrees, const Eigen::Vector3d& shift) {
  sim::SceneSettings s;
  s.seed = 8;
  s.size_m = 40;
  s.make_photo = false;
  KnownPair m;
  m.target = sim::MakeScene(s).lidar;
  m.source = m.target;
  const Eigen::Matrix4d motion =
      cloud::RigidAboutPivot(Eigen::Vector3d(0.2, 0.1, 1).normalized(),
                             degrees * 3.14159265358979 / 180, cloud::Centroid(m.target), shift);
  cloud::TransformInPlace(m.source, motion);
  m.truth = motion.inverse();
  return m;
}

/// The real-data folder (tests/data); LPRNET_DATA_DIR in the environment overrides the build
/// default.
inline std::filesystem::path DataDir() {
  const char* env = std::getenv("LPRNET_DATA_DIR");
  return std::filesystem::path(env && *env ? env : LPRNET_DATA_DIR);
}

/// Path of a data file; fails the test (not skips) when it is missing.
inline std::string DataFile(const std::string& relative) {
  const auto p = DataDir() / relative;
  EXPECT_TRUE(std::filesystem::exists(p))
      << "missing test data " << p << " (tests/data in the repository, or LPRNET_DATA_DIR)";
  return p.string();
}

/// A fresh scratch folder removed when the object dies.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::temp_directory_path() /
            ("lprnet-test-" + std::to_string(::getpid()) + "-" +
             (info ? Sanitise(info->name()) : std::string("x")));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  std::string File(const std::string& name) const { return (path_ / name).string(); }
  const std::filesystem::path& path() const { return path_; }

 private:
  // Parameterised test names contain '/'.
  static std::string Sanitise(std::string s) {
    for (char& ch : s) {
      if (ch == '/') ch = '_';
    }
    return s;
  }
  std::filesystem::path path_;
};

inline void WriteBytes(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
}

inline void WriteText(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

inline std::vector<uint8_t> ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>((std::istreambuf_iterator<char>(in)),
                              std::istreambuf_iterator<char>());
}

}  // namespace lprnet::testing
