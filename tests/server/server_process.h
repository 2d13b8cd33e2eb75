// lprnet-server as a child process, for the tests and the load benchmark: started on an
// ephemeral port, its output drained, stopped by any signal, its peak memory read from /proc.
#pragma once

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <optional>
#include <regex>
#include <string>
#include <thread>
#include <vector>

namespace lprnet::testing {

struct ServerProcess {
  pid_t pid = -1;
  std::string address;  ///< "127.0.0.1:PORT", empty if it never announced one.

  /// Starts `binary --listen 127.0.0.1:0 args...` and waits for its "listening on" line.
  static ServerProcess Start(const std::string& binary, const std::vector<std::string>& args = {}) {
    int out[2];
    if (pipe(out) != 0) return {};
    ServerProcess s;
    s.pid = fork();
    if (s.pid == 0) {
      dup2(out[1], STDOUT_FILENO);
      dup2(out[1], STDERR_FILENO);
      close(out[0]);
      std::vector<std::string> all = {binary, "--listen", "127.0.0.1:0"};
      all.insert(all.end(), args.begin(), args.end());
      std::vector<char*> argv;
      for (auto& a : all) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(binary.c_str(), argv.data());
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

  /// Waits up to timeout for the process to end; its wait status, or nothing if it still runs.
  std::optional<int> WaitExit(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    int status = 0;
    while (std::chrono::steady_clock::now() < deadline) {
      if (waitpid(pid, &status, WNOHANG) == pid) {
        pid = -1;
        return status;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return std::nullopt;
  }

  /// SIGKILL and reap (what a crash, the OOM killer or a node loss does).
  void Kill() {
    if (pid <= 0) return;
    ::kill(pid, SIGKILL);
    waitpid(pid, nullptr, 0);
    pid = -1;
  }

  /// Peak resident memory of the running process (VmHWM), MB; 0 if unknown.
  double PeakRssMb() const {
    std::ifstream status("/proc/" + std::to_string(pid) + "/status");
    for (std::string line; std::getline(status, line);) {
      if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
    }
    return 0;
  }

  ~ServerProcess() { Kill(); }
  ServerProcess() = default;
  ServerProcess(ServerProcess&& o) noexcept : pid(o.pid), address(std::move(o.address)) {
    o.pid = -1;
  }
  ServerProcess& operator=(ServerProcess&& o) noexcept {
    std::swap(pid, o.pid);
    std::swap(address, o.address);
    return *this;
  }
};

}  // namespace lprnet::testing
