// LAZ encode / decode throughput against LAS and against laz-perf's WASM decoder, on 10 M real
// points (tests/data/cross_source/pc.las tiled 45 times), point formats 3 and 7, one thread
// and all cores. Prints a markdown table.
// Run: build/tests/bench/lprnet_laz_bench [--points N] [--no-lazperf]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>

#include "lprnet/io/las.h"

namespace {

using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;

double Seconds(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// pc.las repeated side by side until n points: real spacing, returns, times and colours.
lprnet::cloud::PointCloud Tiled(std::size_t n) {
  const lprnet::cloud::PointCloud tile =
      lprnet::io::ReadLas(std::string(LPRNET_DATA_DIR) + "/cross_source/pc.las");
  lprnet::cloud::PointCloud c;
  for (int k = 0; c.size() < n; ++k) {
    lprnet::cloud::PointCloud t = tile;
    for (auto& p : t.xyz) p.x() += 1000.0 * k;
    for (auto& g : t.gps_time) g += 5000.0 * k;
    c.Append(t);
  }
  c.xyz.resize(n);
  c.intensity.resize(n);
  c.return_number.resize(n);
  c.number_of_returns.resize(n);
  c.classification.resize(n);
  c.flags.resize(n);
  c.scan_angle_deg.resize(n);
  c.user_data.resize(n);
  c.point_source_id.resize(n);
  c.gps_time.resize(n);
  c.rgb.resize(n);
  return c;
}

void SetThreads(unsigned t) { ::setenv("LPRNET_LAZ_THREADS", std::to_string(t).c_str(), 1); }

double Rate(std::size_t n, double s) { return static_cast<double>(n) / s / 1e6; }

// The faster of two runs of f (the first also pays first-touch page faults).
template <typename F>
double Best(F&& f) {
  double best = 1e300;
  for (int run = 0; run < 2; ++run) {
    const auto t0 = Clock::now();
    f();
    best = std::min(best, Seconds(t0));
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  std::size_t n = 10'000'000;
  bool lazperf = true;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--points") && i + 1 < argc) n = std::stoul(argv[++i]);
    if (!std::strcmp(argv[i], "--no-lazperf")) lazperf = false;
  }
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  const lprnet::cloud::PointCloud cloud = Tiled(n);
  const fs::path dir = fs::temp_directory_path() / "lprnet-laz-bench";
  fs::create_directories(dir);
  std::printf(
      "| format | operation | threads | time | M points/s | file |\n|---|---|---|---|---|---|\n");
  for (int pf : {3, 7}) {
    lprnet::io::LasWriteOptions o;
    o.point_format = pf;
    o.scale = {0.01, 0.01, 0.01};
    const std::string las = (dir / ("bench.las")).string();
    const std::string laz = (dir / ("bench.laz")).string();
    lprnet::io::WriteLas(las, cloud, o);
    std::size_t got = 0;
    double s = Best([&] { got = lprnet::io::ReadLas(las).size(); });
    std::printf("| %d | LAS read | 1 | %.0f ms | %.1f | %.0f MB |\n", pf, 1e3 * s, Rate(got, s),
                fs::file_size(las) / 1e6);
    o.compress = true;
    for (unsigned t : {1u, cores}) {
      SetThreads(t);
      s = Best([&] { lprnet::io::WriteLas(laz, cloud, o); });
      std::printf("| %d | LAZ encode (write) | %u | %.0f ms | %.1f | %.1f MB |\n", pf, t, 1e3 * s,
                  Rate(n, s), fs::file_size(laz) / 1e6);
    }
    for (unsigned t : {1u, cores}) {
      SetThreads(t);
      s = Best([&] {
        lprnet::io::LasReader reader(laz);
        std::vector<uint8_t> records;
        got = 0;
        while (std::size_t k = reader.ReadRecords(records, 1u << 20)) got += k;
      });
      std::printf("| %d | LAZ decode (records) | %u | %.0f ms | %.1f | |\n", pf, t, 1e3 * s,
                  Rate(got, s));
      s = Best([&] { got = lprnet::io::ReadLas(laz).size(); });
      std::printf("| %d | LAZ read (to points) | %u | %.0f ms | %.1f | |\n", pf, t, 1e3 * s,
                  Rate(got, s));
    }
    if (lazperf) {
      // laz-perf (WASM in Node): its own timer around open + getPoint, file already in memory.
      const std::string cmd = "LAZPERF_DIR='" LPRNET_LAZPERF_DIR "' node '" LPRNET_SOURCE_DIR
                              "/tests/tools/lazperf_decode.js' '" +
                              laz + "'";
      FILE* p = ::popen(cmd.c_str(), "r");
      unsigned long points = 0;
      int rl = 0, fmt = 0;
      double ms = 0;
      if (p && std::fscanf(p, "%lu %d %d %lf", &points, &rl, &fmt, &ms) == 4 && points == n) {
        std::printf("| %d | laz-perf decode (WASM, Node) | 1 | %.0f ms | %.1f | |\n", pf, ms,
                    Rate(points, ms / 1e3));
      } else {
        std::printf("| %d | laz-perf decode | - | failed | | |\n", pf);
      }
      if (p) ::pclose(p);
    }
  }
  fs::remove_all(dir);
  return 0;
}
