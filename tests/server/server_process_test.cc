// lprnet-server as a process: announces its port, answers health, drains on SIGTERM.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>
#include <Eigen/Geometry>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <string>
#include <thread>

#include "lprnet/client/client.h"
#include "lprnet/client/fanout.h"
#include "lprnet/io/formats.h"
#include "lprnet/io/las.h"
#include "lprnet/sim/scene.h"
#include "server/server_process.h"

namespace {

using lprnet::testing::ServerProcess;
namespace fs = std::filesystem;

ServerProcess Start(const std::vector<std::string>& args = {}) {
  return ServerProcess::Start(LPRNET_SERVER, args);
}

// A fresh folder under /tmp, removed at the end.
struct Folder {
  fs::path path = fs::temp_directory_path() /
                  ("lprnet-proc-" + std::to_string(getpid()) + "-" + std::to_string(++count));
  Folder() { fs::create_directories(path); }
  ~Folder() { fs::remove_all(path); }
  static inline int count = 0;
};

TEST(ServerProcess, HealthThenGracefulShutdown) {
  ServerProcess s = Start();
  ASSERT_FALSE(s.address.empty()) << "server never announced its address";
  lprnet::client::Client client(s.address);
  const auto health = client.Health();
  EXPECT_TRUE(health.serving) << health.detail;

  ASSERT_EQ(kill(s.pid, SIGTERM), 0);
  const std::optional<int> status = s.WaitExit(std::chrono::seconds(15));
  ASSERT_TRUE(status) << "server did not stop after SIGTERM";
  EXPECT_TRUE(WIFEXITED(*status) && WEXITSTATUS(*status) == 0);
  EXPECT_FALSE(client.Health("", std::chrono::milliseconds(500)).serving);
}

// Runs a command and returns its standard output.
std::string Output(const std::string& command) {
  std::string out;
  FILE* p = popen(command.c_str(), "r");
  char buf[4096];
  for (std::size_t n; p && (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  if (p) {
    EXPECT_EQ(pclose(p), 0) << command;
  }
  return out;
}

TEST(ServerProcess, ClientRegisterJsonIsTheCliRegisterJson) {
  const std::string dir =
      std::filesystem::temp_directory_path() / ("lprnet-cli-json-" + std::to_string(getpid()));
  Output(std::string(LPRNET_CLI) + " scene --seed 4 --size 60 " + dir + " 2>/dev/null");
  ServerProcess s = Start();
  ASSERT_FALSE(s.address.empty());
  const std::string pair = " --source " + dir + "/photo.las --target " + dir + "/lidar.las --json";
  const auto remote = nlohmann::json::parse(
      Output(std::string(LPRNET_CLIENT) + " --server " + s.address + " register" + pair));
  const auto local = nlohmann::json::parse(Output(std::string(LPRNET_CLI) + " register" + pair));
  // The client uploads LAZ as it uploads LAS (the same records, so the same answer) and writes
  // the fused cloud it receives as LAZ.
  for (const char* name : {"photo", "lidar"}) {
    Output(std::string(LPRNET_CLI) + " convert " + dir + "/" + name + ".las " + dir + "/" + name +
           ".laz 2>/dev/null");
  }
  const auto remote_laz = nlohmann::json::parse(
      Output(std::string(LPRNET_CLIENT) + " --server " + s.address + " register --source " + dir +
             "/photo.laz --target " + dir + "/lidar.laz --json -o " + dir + "/fused.laz"));
  EXPECT_EQ(remote_laz["transform"], remote["transform"]);
  EXPECT_TRUE(lprnet::io::LasReader(dir + "/fused.laz").compressed());
  // A folder of target tiles (issue 13) is read by the client as one cloud.
  std::filesystem::create_directories(dir + "/tiles");
  Output(std::string(LPRNET_CLI) + " convert " + dir + "/lidar.las " + dir +
         "/tiles/w.las --crop 0,0,500029.99,1e8 >/dev/null");
  Output(std::string(LPRNET_CLI) + " convert " + dir + "/lidar.las " + dir +
         "/tiles/e.las --crop 500030,0,1e7,1e8 >/dev/null");
  const auto tiled = nlohmann::json::parse(Output(std::string(LPRNET_CLIENT) + " --server " +
                                                  s.address + " register --source " + dir +
                                                  "/photo.las --target " + dir + "/tiles --json"));
  EXPECT_EQ(tiled["inputs"]["target"].size(), 2u);
  kill(s.pid, SIGTERM);
  s.WaitExit(std::chrono::seconds(20));
  std::filesystem::remove_all(dir);
  std::set<std::string> remote_keys, local_keys;
  for (const auto& [k, v] : remote.items()) remote_keys.insert(k);
  for (const auto& [k, v] : local.items()) local_keys.insert(k);
  EXPECT_EQ(remote_keys, local_keys);
  // The wire carries float32 offsets (a few micrometres of rounding), so the solves agree to
  // far below the survey's precision rather than bit for bit: compare where they send the
  // scene's centre (georeferenced translations are rotation x coordinates).
  const double centre[3] = {500030.0, 5800030.0, 100.0};
  auto moved = [&](const nlohmann::json& j, int r) {
    double v = j["transform"][r][3].get<double>();
    for (int c = 0; c < 3; ++c) v += j["transform"][r][c].get<double>() * centre[c];
    return v;
  };
  for (int r = 0; r < 3; ++r) {
    EXPECT_NEAR(moved(remote, r), moved(local, r), 0.005) << "row " << r;
    EXPECT_NEAR(moved(tiled, r), moved(local, r), 0.01) << "tiles, row " << r;
  }
  EXPECT_EQ(remote["converged"], local["converged"]);
}

// Where a 4x4 transform of a JSON report sends a point.
Eigen::Vector3d Moved(const nlohmann::json& t, const Eigen::Vector3d& p) {
  Eigen::Vector3d out;
  for (int r = 0; r < 3; ++r) {
    out[r] = t[r][3].get<double>();
    for (int c = 0; c < 3; ++c) out[r] += t[r][c].get<double>() * p[c];
  }
  return out;
}

// Issue 13: the cells of a bending block on three replicas, one killed (SIGKILL) once the first
// cells are in: the run completes, the killed replica's cell goes to another, and the field
// equals a single replica's and the local `lprnet register --piecewise` within millimetres.
TEST(ServerProcess, PiecewiseFansOutOverReplicasAndSurvivesOneKilled) {
  Folder dir;
  const std::string d = dir.path.string();
  Output(std::string(LPRNET_CLI) +
         " scene --seed 11 --size 240 --buildings 8 --trees 60 --density 2 --photo-density 1.5 "
         "--doming 1 --drift 3 --max-rotation 3 --max-translation 1 " +
         d + " 2>/dev/null");
  const std::string pair = " --source " + d + "/photo.las --target " + d + "/lidar.las";
  const auto local = nlohmann::json::parse(
      Output(std::string(LPRNET_CLI) + " register --piecewise 80 --json" + pair));
  ASSERT_TRUE(local.contains("piecewise"));
  const auto& local_cells = local["piecewise"]["cells"];
  ASSERT_EQ(local_cells.size(), 9u);

  std::vector<ServerProcess> servers;
  for (int i = 0; i < 3; ++i) {
    servers.push_back(Start());
    ASSERT_FALSE(servers.back().address.empty());
  }
  lprnet::client::FanOutOptions fo;
  fo.connection.addresses.clear();
  for (const auto& s : servers) fo.connection.addresses.push_back(s.address);
  fo.piecewise = lprnet::pipeline::PiecewiseSettings::From({}, 80);
  std::atomic<bool> killed{false};
  fo.progress = [&](std::size_t done, std::size_t) {
    if (done >= 2 && !killed.exchange(true)) servers[1].Kill();
  };
  const lprnet::cloud::PointCloud source = lprnet::io::ReadCloud(d + "/photo.las"),
                                  target = lprnet::io::ReadCloud(d + "/lidar.las");
  const lprnet::client::FanOutResult spread =
      lprnet::client::RegisterPiecewiseFanOut(source, target, fo);
  EXPECT_TRUE(killed);
  for (const auto& why : spread.lost_reasons) std::fprintf(stderr, "lost: %s\n", why.c_str());
  ASSERT_EQ(spread.lost_servers.size(), 1u);
  EXPECT_EQ(spread.lost_servers[0], servers[1].address);
  ASSERT_EQ(spread.result.cells.size(), 9u);
  std::size_t answered = 0;
  for (std::size_t n : spread.cells_per_server) answered += n;
  EXPECT_EQ(answered, 9u);  // every cell answered once, none lost with the killed replica

  // One replica through the command-line client, three cells in flight against its two slots
  // (--max-concurrent 2): the busy answers are sent again, nothing is lost.
  const auto single =
      nlohmann::json::parse(Output(std::string(LPRNET_CLIENT) + " --server " + servers[0].address +
                                   " register --piecewise 80 --in-flight 3 --json" + pair));
  ASSERT_TRUE(single.contains("servers"));
  EXPECT_GT(single["piecewise"]["stage_ms"]["cells"].get<double>(), 0);
  EXPECT_GT(spread.result.ms, 0);
  EXPECT_EQ(single["servers"]["cells"][0], 9);
  EXPECT_EQ(single["piecewise"]["cells"].size(), 9u);
  std::set<std::string> local_keys, single_keys;
  for (const auto& [k, v] : local["piecewise"].items()) local_keys.insert(k);
  for (const auto& [k, v] : single["piecewise"].items()) single_keys.insert(k);
  EXPECT_EQ(local_keys, single_keys);
  for (std::size_t k = 0; k < 9; ++k) {
    const auto& lc = local_cells[k];
    const Eigen::Vector3d centre(lc["centre"][0].get<double>(), lc["centre"][1].get<double>(), 100);
    const Eigen::Vector3d want = Moved(lc["transform"], centre);
    const lprnet::pipeline::CellResult& sc = spread.result.cells[k];
    EXPECT_EQ(lprnet::pipeline::CellStatusName(sc.status), lc["status"].get<std::string>()) << k;
    EXPECT_EQ(single["piecewise"]["cells"][k]["status"], lc["status"]) << k;
    const Eigen::Vector3d got = (sc.transform * centre.homogeneous()).head<3>();
    EXPECT_LT((got - want).norm(), 0.005) << "cell " << k;
    EXPECT_LT((Moved(single["piecewise"]["cells"][k]["transform"], centre) - want).norm(), 0.005)
        << "cell " << k;
  }
  // A similarity: one scale for the block, the cells rigid on top of it, locally and over
  // the replicas alike.
  const std::string sim = " register --piecewise 80 --transform similarity --json" + pair;
  const auto local_sim = nlohmann::json::parse(Output(std::string(LPRNET_CLI) + sim));
  const auto single_sim = nlohmann::json::parse(
      Output(std::string(LPRNET_CLIENT) + " --server " + servers[0].address + sim));
  EXPECT_NEAR(single_sim["scale_ppm"].get<double>(), local_sim["scale_ppm"].get<double>(), 1.0);
  ASSERT_EQ(single_sim["piecewise"]["cells"].size(), local_sim["piecewise"]["cells"].size());
  for (std::size_t k = 0; k < local_sim["piecewise"]["cells"].size(); ++k) {
    const auto& lc = local_sim["piecewise"]["cells"][k];
    const Eigen::Vector3d centre(lc["centre"][0].get<double>(), lc["centre"][1].get<double>(), 100);
    EXPECT_LT((Moved(single_sim["piecewise"]["cells"][k]["transform"], centre) -
               Moved(lc["transform"], centre))
                  .norm(),
              0.005)
        << "cell " << k;
  }
  for (auto& s : servers) {
    if (s.pid > 0) kill(s.pid, SIGTERM);
  }
  for (auto& s : servers) {
    if (s.pid > 0) s.WaitExit(std::chrono::seconds(20));
  }
}

TEST(ServerProcess, UnreachableServerIsNotHealthy) {
  lprnet::client::Client client("127.0.0.1:1");
  const auto health = client.Health("", std::chrono::milliseconds(500));
  EXPECT_FALSE(health.serving);
  EXPECT_FALSE(health.detail.empty());
}

// The small training job of the in-process tests (1 ms-scale steps, checkpoints every ~12).
lprnet::v1::TrainHeader Job(const std::string& name, long steps) {
  lprnet::v1::TrainHeader h;
  h.set_name(name);
  h.set_preset("small");
  h.set_objective("mae");
  h.set_steps(steps);
  h.set_batch(2);
  h.set_seed(4);
  return h;
}

const lprnet::sim::Scene& Scene() {
  static const lprnet::sim::Scene scene = [] {
    lprnet::sim::SceneSettings s;
    s.seed = 3;
    s.size_m = 60;
    return lprnet::sim::MakeScene(s);
  }();
  return scene;
}

lprnet::v1::Job AwaitJob(lprnet::client::Client& c, const std::string& id,
                         const std::function<bool(const lprnet::v1::Job&)>& done) {
  for (int i = 0; i < 1200; ++i) {
    const lprnet::v1::Job j = c.GetJob(id);
    if (done(j)) return j;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ADD_FAILURE() << "job " << id << " never reached the awaited state";
  return c.GetJob(id);
}

std::vector<std::string> Entries(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

// A crash (SIGKILL: the OOM killer, a lost node) in the middle of a job: the restarted server
// resumes it from its checkpoint, writes its one version, and clears what a save cut short left.
TEST(ServerProcess, SigkillMidTrainingResumesWithoutADuplicateVersion) {
  Folder root;
  const std::vector<std::string> args = {"--model-root", root.path.string()};
  std::string id;
  {
    ServerProcess s = Start(args);
    ASSERT_FALSE(s.address.empty());
    lprnet::client::Client c(s.address);
    id = c.Train({Scene().lidar, Scene().photo}, Job("survey", 60)).id();
    AwaitJob(c, id, [](const lprnet::v1::Job& j) { return j.step() >= 12; });
    s.Kill();
  }
  // What a kill during Model::Save leaves: a complete-looking temp folder beside the versions.
  const fs::path leftover = root.path / "survey" / "1.tmp-99999";
  fs::create_directories(leftover);
  fs::copy(LPRNET_DEFAULT_MODEL, leftover, fs::copy_options::recursive);
  ServerProcess s = Start(args);
  ASSERT_FALSE(s.address.empty());
  lprnet::client::Client c(s.address);
  const lprnet::v1::Job done = c.WatchJob(id);
  EXPECT_EQ(done.state(), lprnet::v1::JOB_SUCCEEDED) << done.message();
  EXPECT_EQ(done.step(), 60);
  EXPECT_NE(done.message().find("resumed after a server restart"), std::string::npos)
      << done.message();
  EXPECT_EQ(done.version(), "1");
  EXPECT_EQ(Entries(root.path / "survey"), std::vector<std::string>{"1"});
  int versions = 0;
  for (const auto& m : c.ListModels()) versions += m.name() == "survey";
  EXPECT_EQ(versions, 1);
}

// SIGKILL while SetDefaultModel calls race: DEFAULT always names one whole version, and the
// restarted server serves exactly that one.
TEST(ServerProcess, SigkillDuringSetDefaultLeavesOneValidDefault) {
  Folder root;
  for (const char* v : {"1", "2"}) {
    fs::create_directories(root.path / "m" / v);
    fs::copy(LPRNET_DEFAULT_MODEL, root.path / "m" / v, fs::copy_options::recursive);
  }
  const std::vector<std::string> args = {"--model-root", root.path.string()};
  for (int round = 0; round < 3; ++round) {
    {
      ServerProcess s = Start(args);
      ASSERT_FALSE(s.address.empty());
      std::atomic<bool> stop{false};
      std::atomic<int> calls{0};
      std::thread setter([&] {
        lprnet::client::Client c(s.address);
        for (int i = 0; !stop; ++i) {
          try {
            c.SetDefaultModel("m", i % 2 ? "2" : "1");
            ++calls;
          } catch (const lprnet::client::RpcError&) {
            return;  // the server is gone
          }
        }
      });
      while (calls < 5 + 7 * round) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      s.Kill();
      stop = true;
      setter.join();
    }
    std::string spec;
    std::ifstream(root.path / "DEFAULT") >> spec;
    EXPECT_TRUE(spec == "m/1" || spec == "m/2") << "DEFAULT holds '" << spec << "'";
    ServerProcess s = Start(args);
    ASSERT_FALSE(s.address.empty());
    lprnet::client::Client c(s.address);
    std::vector<std::string> defaults;
    for (const auto& m : c.ListModels())
      if (m.is_default()) defaults.push_back(m.name() + "/" + m.version());
    EXPECT_EQ(defaults, std::vector<std::string>{spec});
    EXPECT_EQ(Entries(root.path), (std::vector<std::string>{".jobs", "DEFAULT", "m"}));
    kill(s.pid, SIGTERM);
    s.WaitExit(std::chrono::seconds(20));
  }
}

// SIGTERM while a registration and a long training step run: the server ends within the
// drain time plus its bound, exit code 0 (a batch-64 step of the paper preset once held it
// ~11 s, a wedged one forever).
TEST(ServerProcess, SigtermEndsTheServerWithinTheDrainWhileWorkRuns) {
  Folder root;
  ServerProcess s = Start({"--model-root", root.path.string(), "--drain-seconds", "1"});
  ASSERT_FALSE(s.address.empty());
  lprnet::client::Client c(s.address);
  lprnet::v1::TrainHeader h = Job("slow", 1000);
  h.set_preset("paper");
  h.set_batch(64);
  const std::string id = c.Train({Scene().lidar, Scene().photo}, h).id();
  AwaitJob(c, id, [](const lprnet::v1::Job& j) { return j.state() == lprnet::v1::JOB_RUNNING; });
  lprnet::sim::SceneSettings big;
  big.seed = 5;
  big.size_m = 240;  // tens of seconds of registration
  const lprnet::sim::Scene scene = lprnet::sim::MakeScene(big);
  std::thread registering([&] {
    try {
      lprnet::client::Client(s.address).Register(scene.photo, scene.lidar);
    } catch (const lprnet::client::RpcError&) {
    }
  });
  std::this_thread::sleep_for(std::chrono::seconds(2));  // both are mid-way
  const auto start = std::chrono::steady_clock::now();
  ASSERT_EQ(kill(s.pid, SIGTERM), 0);
  const std::optional<int> status = s.WaitExit(std::chrono::seconds(30));
  const double took =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  registering.join();
  ASSERT_TRUE(status) << "server still running 30 s after SIGTERM";
  EXPECT_TRUE(WIFEXITED(*status) && WEXITSTATUS(*status) == 0) << *status;
  // Within the drain plus the stated bound (10 s, after which the process would exit 3): the
  // step stops at its micro-batch and the checkpoint is written (under ASan this once took
  // 6.05 s in all; a whole batch-64 step held it ~11 s more before).
  EXPECT_LT(took, 1 + 9.0) << "drain 1 s";
  // The job was checkpointed, not lost: it is queued again for the next start.
  std::ifstream state(root.path / ".jobs" / id / "job.json");
  std::string text((std::istreambuf_iterator<char>(state)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("JOB_RUNNING"), std::string::npos) << text;
}

}  // namespace
