#include "service_common.h"

#include <fcntl.h>
#include <linux/openat2.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>

#include "lprnet/io/formats.h"
#include "lprnet/preprocess/side.h"

namespace lprnet::server {
namespace fs = std::filesystem;

Shared::Shared(const ServerOptions& o)
    : options(o),
      auth(o.token_file.empty() ? Auth() : Auth::FromFile(o.token_file)),
      metrics(o.metrics_listen),
      registry(o.model_root, o.embedded_model, o.max_resident) {}

RpcLog::RpcLog(Shared& shared, const char* rpc, const grpc::ServerContext& context)
    : shared_(shared), rpc_(rpc), peer_(context.peer()) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "r%06llu",
                static_cast<unsigned long long>(shared.next_request.fetch_add(1)));
  id_ = buf;
}

IdleWatch::IdleWatch(grpc::ServerContext* context, double timeout_s, Slot* slot)
    : context_(context), slot_(slot) {
  if (!(timeout_s > 0)) return;
  const auto timeout = std::chrono::duration<double>(timeout_s);
  thread_ = std::thread([this, timeout] {
    std::unique_lock<std::mutex> lock(mutex_);
    while (!stop_) {
      if (wake_.wait_for(lock, timeout, [this] { return stop_ || touched_; })) {
        touched_ = false;
        continue;
      }
      fired_ = true;
      if (slot_ != nullptr) slot_->Release();
      context_->TryCancel();
      return;
    }
  });
}

void IdleWatch::Touch() {
  std::lock_guard<std::mutex> lock(mutex_);
  touched_ = true;
  wake_.notify_one();
}

void IdleWatch::Stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
    wake_.notify_one();
  }
  if (thread_.joinable()) thread_.join();
}

std::string EscapeForLog(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (const unsigned char c : text) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c < 0x20 || c == 0x7f) {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02x", c);
      out += hex;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out;
}

grpc::Status RpcLog::Done(grpc::Status status) {
  status_ = status;
  return status;
}

RpcLog::~RpcLog() {
  static const char* kCodes[] = {"OK",
                                 "CANCELLED",
                                 "UNKNOWN",
                                 "INVALID_ARGUMENT",
                                 "DEADLINE_EXCEEDED",
                                 "NOT_FOUND",
                                 "ALREADY_EXISTS",
                                 "PERMISSION_DENIED",
                                 "RESOURCE_EXHAUSTED",
                                 "FAILED_PRECONDITION",
                                 "ABORTED",
                                 "OUT_OF_RANGE",
                                 "UNIMPLEMENTED",
                                 "INTERNAL",
                                 "UNAVAILABLE",
                                 "DATA_LOSS",
                                 "UNAUTHENTICATED"};
  const int code = static_cast<int>(status_.error_code());
  const char* name = code >= 0 && code <= 16 ? kCodes[code] : "UNKNOWN";
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  shared_.metrics.Request(rpc_, name, s);
  const auto level = status_.ok() ? spdlog::level::info : spdlog::level::warn;
  if (status_.ok()) {
    spdlog::log(level, "rpc={} id={} peer={} code={} ms={:.1f}{}", rpc_, id_, peer_, name, s * 1000,
                notes_);
  } else {
    spdlog::log(level, "rpc={} id={} peer={} code={} ms={:.1f}{} error=\"{}\"", rpc_, id_, peer_,
                name, s * 1000, notes_, EscapeForLog(status_.error_message()));
  }
}

Slot::Slot(Shared& shared) : shared_(shared) {
  const int now = shared.in_flight.fetch_add(1) + 1;
  ok_ = now <= shared.options.max_concurrent;
  if (!ok_) {
    shared.in_flight.fetch_sub(1);
  } else {
    held_ = true;
    shared.metrics.InFlight(now);
  }
}

Slot::~Slot() { Release(); }

void Slot::Release() {
  if (held_.exchange(false)) shared_.metrics.InFlight(shared_.in_flight.fetch_sub(1) - 1);
}

grpc::Status Slot::Refusal() const {
  return {grpc::StatusCode::RESOURCE_EXHAUSTED,
          std::to_string(shared_.options.max_concurrent) +
              " calls (registrations, evaluations, training uploads) are already running "
              "(--max-concurrent); retry later"};
}

int OpenBeneath(const std::string& root, const std::string& relative) {
  if (relative.empty()) return -1;
  const int dir = ::open(root.c_str(), O_PATH | O_DIRECTORY | O_CLOEXEC);
  if (dir < 0) return -1;
  open_how how{};
  how.flags = O_RDONLY | O_NONBLOCK | O_CLOEXEC;  // non-blocking: a FIFO must not hang us
  how.resolve = RESOLVE_BENEATH | RESOLVE_NO_MAGICLINKS;
  const int fd = static_cast<int>(::syscall(SYS_openat2, dir, relative.c_str(), &how, sizeof how));
  ::close(dir);
  if (fd < 0) return -1;
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    return -1;
  }
  return fd;
}

std::string CloudInput::Open(Shared& shared, const v1::CloudHeader& header, v1::Role role) {
  role_ = role;
  if (header.role() != v1::ROLE_UNSPECIFIED && header.role() != role) {
    return std::string("the ") + wire::RoleName(role) + " header has role " +
           v1::Role_Name(header.role());
  }
  v1::CloudHeader h = header;
  h.set_role(role);
  try {
    if (header.server_path().empty()) {
      if (header.more_server_paths_size() > 0) return "more_server_paths needs a server_path";
      assembler_ = wire::CloudAssembler(h, shared.options.max_points);
      return "";
    }
    streamed_ = false;
    if (shared.options.data_root.empty()) {
      return "this server has no --data-root: clouds must be streamed, not named by path";
    }
    // A bound on the files one request opens (a national block is a few hundred tiles).
    constexpr int kMaxServerFiles = 1024;
    if (header.more_server_paths_size() >= kMaxServerFiles) {
      return "at most " + std::to_string(kMaxServerFiles) + " server files make one cloud (" +
             std::to_string(header.more_server_paths_size() + 1) + " named)";
    }
    std::vector<std::string> names = {header.server_path()};
    names.insert(names.end(), header.more_server_paths().begin(), header.more_server_paths().end());
    for (const std::string& asked : names) {
      io::ReadOptions read;
      read.format = io::FormatFromPath(asked);
      // The kernel resolves the path beneath the root (no "..", absolute name or symlink can
      // leave it); the file is then read through its descriptor, never by name again.
      const int fd = OpenBeneath(shared.options.data_root, asked);
      if (fd < 0) return "server_path '" + asked + "' is not a readable file below the data root";
      const std::string by_fd = "/proc/self/fd/" + std::to_string(fd);
      cloud::PointCloud part;
      try {
        part = io::ReadCloud(by_fd, read);
        preprocess::AppendToSide(file_cloud_, std::move(part), asked);
      } catch (const std::exception& e) {
        ::close(fd);
        // Name the file as the client did, never by a server path.
        std::string why = e.what();
        for (std::size_t at; (at = why.find(by_fd)) != std::string::npos;)
          why.replace(at, by_fd.size(), asked);
        return why;
      }
      ::close(fd);
      if (file_cloud_.size() > shared.options.max_points) {
        return std::string(wire::RoleName(role)) + " cloud exceeds the server's limit of " +
               std::to_string(shared.options.max_points) + " points";
      }
    }
    if (!header.crs().empty()) file_cloud_.crs = wire::CrsFromHeader(h);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

std::string CloudInput::Finish(cloud::PointCloud* out) {
  if (streamed_) {
    if (const std::string why = assembler_.Finish(); !why.empty()) return why;
    *out = assembler_.Take();
  } else {
    *out = std::move(file_cloud_);
  }
  if (out->empty()) return std::string("the ") + wire::RoleName(role_) + " cloud has no points";
  return "";
}

grpc::Status ResolveModel(Shared& shared, const std::string& spec,
                          std::shared_ptr<const LoadedModel>* out) {
  try {
    *out = shared.registry.Resolve(spec);
  } catch (const ModelNotFound& e) {
    return Invalid(e.what());
  }
  return grpc::Status::OK;
}

grpc::Status CheckReady(const Shared& shared) {
  if (shared.ready) return grpc::Status::OK;
  return {grpc::StatusCode::UNAVAILABLE, "the server is still loading its model weights"};
}

}  // namespace lprnet::server
