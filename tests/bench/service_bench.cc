// Service benchmarks over loopback (server and clients in one process, 127.0.0.1):
//   ingest   points/s streamed and assembled by the server (Register refused after ingestion)
//   overhead Register through the service vs the in-process call, ~1 M points
//   load     16 concurrent clients registering small scene pairs: throughput, peak RSS
// Usage: lprnet_service_bench [overhead_scene_m=250] [clients=16]
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <thread>
#include <vector>

#include "lprnet/client/client.h"
#include "lprnet/model/model.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/sim/scene.h"
#include "server.h"

namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}
double PeakRssMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss / 1024.0;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace lprnet;
  const double overhead_size = argc > 1 ? std::atof(argv[1]) : 250.0;
  const int clients = argc > 2 ? std::atoi(argv[2]) : 16;
  server::ServerOptions o;
  o.listen = "127.0.0.1:0";
  o.embedded_model = LPRNET_DEFAULT_MODEL;
  o.max_concurrent = clients;
  o.max_points = 100'000'000;
  server::Server srv(o);
  const std::string address = "127.0.0.1:" + std::to_string(srv.port());
  std::printf("| measurement | value |\n|---|---|\n");

  {  // Ingest: a 5 M-point cloud, refused only after it was all received (no CRS on one side).
    sim::SceneSettings s;
    s.size_m = 400;
    s.lidar_density = 30;
    s.make_photo = false;
    const sim::Scene scene = sim::MakeScene(s);
    cloud::PointCloud no_crs = scene.lidar;
    no_crs.crs = {};
    client::Client c(address);
    double best = 0;
    for (int rep = 0; rep < 3; ++rep) {
      const auto t = Clock::now();
      try {
        c.Register(no_crs, scene.lidar);
      } catch (const client::RpcError&) {
      }
      best = std::max(best, 2.0 * scene.lidar.size() / Seconds(t));
    }
    std::printf("| ingest over loopback (%zu points per request, best of 3) | %.1f M points/s |\n",
                2 * scene.lidar.size(), best / 1e6);
  }

  {  // Overhead: the same pair through the service and in process.
    sim::SceneSettings s;
    s.seed = 2;
    s.size_m = overhead_size;
    const sim::Scene scene = sim::MakeScene(s);
    const std::size_t points = scene.photo.size() + scene.lidar.size();
    // Alternated three times, medians reported: on this shared 2-vCPU machine a single pair of
    // runs differed by up to ±25 % in either order.
    const pipeline::RegisterSettings defaults;
    client::Client c(address);
    std::vector<double> locals, remotes;
    for (int round = 0; round < 3; ++round) {
      auto t = Clock::now();
      c.Register(scene.photo, scene.lidar);
      remotes.push_back(Seconds(t));
      t = Clock::now();
      pipeline::Register(scene.photo, scene.lidar, defaults);
      locals.push_back(Seconds(t));
    }
    std::sort(locals.begin(), locals.end());
    std::sort(remotes.begin(), remotes.end());
    const double local = locals[1], remote = remotes[1];
    std::printf("| Register, %.0f m scene (%zu points): in process, median of 3 | %.2f s |\n",
                overhead_size, points, local);
    std::printf("| Register, same pair through the service, median of 3 | %.2f s (%+.1f %%) |\n",
                remote, 100 * (remote - local) / local);
  }

  {  // Load: many clients at once on small pairs.
    sim::SceneSettings s;
    s.seed = 3;
    s.size_m = 60;
    const sim::Scene scene = sim::MakeScene(s);
    std::atomic<int> ok{0};
    const auto t = Clock::now();
    std::vector<std::thread> threads;
    for (int k = 0; k < clients; ++k) {
      threads.emplace_back([&] {
        client::Client c(address);
        try {
          c.Register(scene.photo, scene.lidar);
          ++ok;
        } catch (const std::exception& e) {
          std::fprintf(stderr, "client failed: %s\n", e.what());
        }
      });
    }
    for (auto& th : threads) th.join();
    const double wall = Seconds(t);
    std::printf(
        "| %d concurrent clients, 60 m pairs (%zu points each) | %d ok in %.1f s: %.2f "
        "registrations/s |\n",
        clients, scene.photo.size() + scene.lidar.size(), ok.load(), wall, ok / wall);
    std::printf("| peak RSS of the process (server + clients) | %.0f MB |\n", PeakRssMb());
  }
  return 0;
}
