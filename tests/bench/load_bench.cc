// Load on lprnet-server as its own process over loopback: N clients register small generated
// pairs as fast as they can for a fixed time. Reports the status codes (only OK and the designed
// RESOURCE_EXHAUSTED are allowed: exit 1 otherwise), p50 / p99 latency and the server's peak RSS.
// Usage: lprnet_load_bench [clients=32] [seconds=120] [server args...]
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "lprnet/client/client.h"
#include "lprnet/sim/scene.h"
#include "server/server_process.h"

namespace {

using Clock = std::chrono::steady_clock;

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
}

}  // namespace

int main(int argc, char** argv) {
  using namespace lprnet;
  const int clients = argc > 1 ? std::atoi(argv[1]) : 32;
  const double seconds = argc > 2 ? std::atof(argv[2]) : 120;
  std::vector<std::string> server_args;
  for (int i = 3; i < argc; ++i) server_args.push_back(argv[i]);
  testing::ServerProcess server = testing::ServerProcess::Start(LPRNET_SERVER, server_args);
  if (server.address.empty()) {
    std::fprintf(stderr, "lprnet-server did not start\n");
    return 2;
  }
  sim::SceneSettings s;
  s.seed = 3;
  s.size_m = 60;
  const sim::Scene scene = sim::MakeScene(s);
  const double idle_rss = server.PeakRssMb();

  std::mutex mutex;
  std::vector<double> service_s, to_success_s;
  std::map<std::string, long> codes;
  std::atomic<long> attempts{0};
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  std::vector<std::thread> threads;
  for (int k = 0; k < clients; ++k) {
    threads.emplace_back([&, k] {
      client::Client c(server.address);
      std::mt19937 rng(static_cast<unsigned>(k));
      std::uniform_int_distribution<int> backoff_ms(20, 100);
      auto first_try = Clock::now();
      while (Clock::now() < end) {
        const auto t = Clock::now();
        ++attempts;
        std::string code = "OK";
        try {
          c.Register(scene.photo, scene.lidar);
        } catch (const client::RpcError& e) {
          code = e.code == 8 ? "RESOURCE_EXHAUSTED"
                             : "code " + std::to_string(e.code) + ": " + e.what();
        }
        const auto now = Clock::now();
        std::lock_guard<std::mutex> lock(mutex);
        ++codes[code];
        if (code == "OK") {
          service_s.push_back(std::chrono::duration<double>(now - t).count());
          to_success_s.push_back(std::chrono::duration<double>(now - first_try).count());
          first_try = now;
        } else {
          std::this_thread::sleep_for(std::chrono::milliseconds(backoff_ms(rng)));
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  const double peak_rss = server.PeakRssMb();

  long unexpected = 0;
  std::printf("| measurement | value |\n|---|---|\n");
  std::printf("| clients, duration | %d for %.0f s (%zu points per pair) |\n", clients, seconds,
              scene.photo.size() + scene.lidar.size());
  std::printf("| calls | %ld |\n", attempts.load());
  for (const auto& [code, n] : codes) {
    std::printf("| %s | %ld |\n", code.c_str(), n);
    if (code != "OK" && code != "RESOURCE_EXHAUSTED") unexpected += n;
  }
  std::printf("| registrations/s | %.2f |\n", static_cast<double>(codes["OK"]) / seconds);
  std::printf("| latency of a served call, p50 / p99 | %.2f s / %.2f s |\n",
              Percentile(service_s, 0.5), Percentile(service_s, 0.99));
  std::printf("| time to success with retries, p50 / p99 | %.2f s / %.2f s |\n",
              Percentile(to_success_s, 0.5), Percentile(to_success_s, 0.99));
  std::printf("| server peak RSS (VmHWM): idle / after the load | %.0f MB / %.0f MB |\n", idle_rss,
              peak_rss);
  return unexpected > 0 ? 1 : 0;
}
