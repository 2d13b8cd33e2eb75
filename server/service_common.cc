#include "service_common.h"

#include <filesystem>

#include "lprnet/io/formats.h"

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
                name, s * 1000, notes_, status_.error_message());
  }
}

Slot::Slot(Shared& shared) : shared_(shared) {
  const int now = shared.in_flight.fetch_add(1) + 1;
  ok_ = now <= shared.options.max_concurrent;
  if (!ok_) {
    shared.in_flight.fetch_sub(1);
  } else {
    shared.metrics.InFlight(now);
  }
}

Slot::~Slot() {
  if (ok_) shared_.metrics.InFlight(shared_.in_flight.fetch_sub(1) - 1);
}

grpc::Status Slot::Refusal() const {
  return {grpc::StatusCode::RESOURCE_EXHAUSTED,
          std::to_string(shared_.options.max_concurrent) +
              " registrations are already running (--max-concurrent); retry later"};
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
      assembler_ = wire::CloudAssembler(h, shared.options.max_points);
      return "";
    }
    streamed_ = false;
    if (shared.options.data_root.empty()) {
      return "this server has no --data-root: clouds must be streamed, not named by path";
    }
    // Canonical paths resolve "..", symlinks and absolute names before the containment check.
    const fs::path root = fs::weakly_canonical(shared.options.data_root);
    const fs::path file = fs::weakly_canonical(root / header.server_path());
    const auto rel = file.lexically_relative(root);
    if (rel.empty() || *rel.begin() == "..") {
      return "server_path '" + header.server_path() + "' is outside the server's data root";
    }
    if (!fs::is_regular_file(file)) return "server_path '" + header.server_path() + "' not found";
    file_cloud_ = io::ReadCloud(file.string());
    if (file_cloud_.size() > shared.options.max_points) {
      return std::string(wire::RoleName(role)) + " cloud exceeds the server's limit of " +
             std::to_string(shared.options.max_points) + " points";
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
