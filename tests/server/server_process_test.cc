// lprnet-server as a process: announces its port, answers health, drains on SIGTERM.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <string>
#include <thread>

#include "lprnet/client/client.h"

namespace {

struct ServerProcess {
  pid_t pid = -1;
  std::string address;

  // Starts the server on an ephemeral port and waits for its "listening on" line.
  static ServerProcess Start() {
    int out[2];
    EXPECT_EQ(pipe(out), 0);
    ServerProcess s;
    s.pid = fork();
    if (s.pid == 0) {
      dup2(out[1], STDOUT_FILENO);
      dup2(out[1], STDERR_FILENO);
      close(out[0]);
      execl(LPRNET_SERVER, LPRNET_SERVER, "--listen", "127.0.0.1:0", static_cast<char*>(nullptr));
      _exit(127);
    }
    close(out[1]);
    FILE* f = fdopen(out[0], "r");
    char line[512];
    const std::regex re("listening on (127\\.0\\.0\\.1:[0-9]+)");
    while (std::fgets(line, sizeof(line), f)) {
      std::cmatch m;
      if (std::regex_search(line, m, re)) {
        s.address = m[1];
        break;
      }
    }
    // Keep draining the server's output in the background so it never blocks on a full pipe.
    std::thread([f] {
      char sink[512];
      while (std::fgets(sink, sizeof(sink), f)) {
      }
      std::fclose(f);
    }).detach();
    return s;
  }
};

TEST(ServerProcess, HealthThenGracefulShutdown) {
  ServerProcess s = ServerProcess::Start();
  ASSERT_FALSE(s.address.empty()) << "server never announced its address";
  lprnet::client::Client client(s.address);
  const auto health = client.Health();
  EXPECT_TRUE(health.serving) << health.detail;

  ASSERT_EQ(kill(s.pid, SIGTERM), 0);
  int status = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(15);
  pid_t done = 0;
  while ((done = waitpid(s.pid, &status, WNOHANG)) == 0 &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_EQ(done, s.pid) << "server did not stop after SIGTERM";
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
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
  ServerProcess s = ServerProcess::Start();
  ASSERT_FALSE(s.address.empty());
  const std::string pair = " --source " + dir + "/photo.las --target " + dir + "/lidar.las --json";
  const auto remote = nlohmann::json::parse(
      Output(std::string(LPRNET_CLIENT) + " --server " + s.address + " register" + pair));
  const auto local = nlohmann::json::parse(Output(std::string(LPRNET_CLI) + " register" + pair));
  kill(s.pid, SIGTERM);
  waitpid(s.pid, nullptr, 0);
  std::filesystem::remove_all(dir);
  std::set<std::string> remote_keys, local_keys;
  for (const auto& [k, v] : remote.items()) remote_keys.insert(k);
  for (const auto& [k, v] : local.items()) local_keys.insert(k);
  EXPECT_EQ(remote_keys, local_keys);
  // The wire carries float32 offsets (a few micrometres of rounding), so the solves agree to
  // far below the survey's precision rather than bit for bit: compare where they send the
  // scene's centre (georeferenced translations are rotation x coordinates).
  const double centre[3] = {500030.0, 5800030.0, 100.0};
  for (int r = 0; r < 3; ++r) {
    double a = remote["transform"][r][3].get<double>(), b = local["transform"][r][3].get<double>();
    for (int c = 0; c < 3; ++c) {
      a += remote["transform"][r][c].get<double>() * centre[c];
      b += local["transform"][r][c].get<double>() * centre[c];
    }
    EXPECT_NEAR(a, b, 0.005) << "row " << r;
  }
  EXPECT_EQ(remote["converged"], local["converged"]);
}

TEST(ServerProcess, UnreachableServerIsNotHealthy) {
  lprnet::client::Client client("127.0.0.1:1");
  const auto health = client.Health("", std::chrono::milliseconds(500));
  EXPECT_FALSE(health.serving);
  EXPECT_FALSE(health.detail.empty());
}

}  // namespace
