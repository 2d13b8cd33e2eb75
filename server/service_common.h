// State the three services share, and the helpers every handler uses (request log line and
// metrics, status mapping, cloud ingestion). Internal to the server.
#pragma once

#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "auth.h"
#include "jobs.h"
#include "lprnet/cloud/point_cloud.h"
#include "lprnet/v1/service.grpc.pb.h"
#include "lprnet/wire/wire.h"
#include "metrics.h"
#include "model_registry.h"
#include "server.h"

namespace lprnet::server {

struct Shared {
  explicit Shared(const ServerOptions& o);
  ServerOptions options;
  Auth auth;
  Metrics metrics;
  ModelRegistry registry;
  std::unique_ptr<JobManager> jobs;
  std::atomic<bool> ready{false};
  std::atomic<int> in_flight{0};
  std::atomic<uint64_t> next_request{1};
};

/// One structured log line and the metrics of an RPC, written when it ends.
class RpcLog {
 public:
  RpcLog(Shared& shared, const char* rpc, const grpc::ServerContext& context);
  ~RpcLog();
  const std::string& id() const { return id_; }
  /// Records the outcome and returns it (so handlers can `return log.Done(status)`).
  grpc::Status Done(grpc::Status status);
  /// Extra "key=value" fields for the line.
  void Note(const std::string& field) { notes_ += " " + field; }

 private:
  Shared& shared_;
  const char* rpc_;
  std::string id_, peer_, notes_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  grpc::Status status_{grpc::StatusCode::UNKNOWN, "handler ended without a status"};
};

/// INVALID_ARGUMENT with a message.
inline grpc::Status Invalid(const std::string& message) {
  return {grpc::StatusCode::INVALID_ARGUMENT, message};
}

/// Takes a concurrency slot for the life of the object, or reports RESOURCE_EXHAUSTED.
class Slot {
 public:
  explicit Slot(Shared& shared);
  ~Slot();
  bool ok() const { return ok_; }
  grpc::Status Refusal() const;
  /// Gives the slot back early (once; thread-safe): a call cancelled by the server frees its
  /// slot before the client hears of it, so the client's next call finds it free.
  void Release();

 private:
  Shared& shared_;
  bool ok_ = false;
  std::atomic<bool> held_{false};
};

/// One cloud of a request, either streamed or read from a file under the data root.
/// Opens `relative` read-only beneath `root` (openat2 with RESOLVE_BENEATH: no "..", absolute
/// path or symlink leaves the root); -1 unless it is a regular file there.
int OpenBeneath(const std::string& root, const std::string& relative);

/// Text safe inside a quoted log field: quotes and backslashes escaped, control characters
/// (a newline would forge a log line) as \xNN.
std::string EscapeForLog(const std::string& text);

class CloudInput {
 public:
  /// Checks the header (role, CRS, server path); "" or the reason.
  std::string Open(Shared& shared, const v1::CloudHeader& header, v1::Role role);
  bool streamed() const { return streamed_; }
  wire::CloudAssembler& assembler() { return assembler_; }
  /// The cloud once the stream ended; "" or the reason.
  std::string Finish(cloud::PointCloud* out);

 private:
  bool streamed_ = true;
  v1::Role role_ = v1::ROLE_UNSPECIFIED;
  wire::CloudAssembler assembler_;
  cloud::PointCloud file_cloud_;
};

/// Cancels the call when its client sends nothing for timeout_s (0: never) until Stop(): an
/// idle upload must not hold a slot and a thread for as long as it likes. The slot, if given,
/// is released before the cancellation is sent.
class IdleWatch {
 public:
  IdleWatch(grpc::ServerContext* context, double timeout_s, Slot* slot = nullptr);
  ~IdleWatch() { Stop(); }
  IdleWatch(const IdleWatch&) = delete;
  IdleWatch& operator=(const IdleWatch&) = delete;
  /// A message arrived.
  void Touch();
  /// Ingestion is over (what follows is the server's own work).
  void Stop();
  /// It cancelled the call.
  bool fired() const { return fired_; }

 private:
  grpc::ServerContext* context_;
  Slot* slot_;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool touched_ = false, stop_ = false;
  std::atomic<bool> fired_{false};
  std::thread thread_;
};

/// Reads chunks for the given clouds (indexed by role, or by PointChunk.cloud for training)
/// until the client closes the stream. Returns OK or the status to end the call with.
template <typename Stream, typename Request>
grpc::Status ReadChunks(
    Shared& shared, grpc::ServerContext* context, Stream* stream,
    const std::function<CloudInput*(const v1::PointChunk&, std::string*)>& route, uint64_t* points,
    IdleWatch& watch) {
  Request request;
  uint64_t next_log = 5'000'000;
  while (stream->Read(&request)) {
    watch.Touch();
    if (request.has_header()) return Invalid("a second header arrived; send exactly one, first");
    if (!request.has_chunk()) return Invalid("a message with neither header nor chunk arrived");
    const v1::PointChunk& chunk = request.chunk();
    std::string why;
    CloudInput* input = route(chunk, &why);
    if (!input) return Invalid(why);
    if (!input->streamed()) {
      return Invalid(std::string("chunks arrived for the ") + wire::RoleName(chunk.role()) +
                     " cloud, which the header reads from a server file");
    }
    why = input->assembler().Add(chunk);
    if (!why.empty()) return Invalid(why);
    const uint64_t n = chunk.xyz().size() / 12;
    *points += n;
    shared.metrics.PointsIngested(static_cast<double>(n));
    if (*points >= next_log) {
      spdlog::info("upload: {} M points received", *points / 1'000'000);
      next_log += 5'000'000;
    }
  }
  if (watch.fired()) {
    return {grpc::StatusCode::DEADLINE_EXCEEDED,
            "the upload stalled: no message within the server's idle timeout"};
  }
  if (context->IsCancelled()) {
    return {grpc::StatusCode::CANCELLED, "the client cancelled or the deadline passed mid-upload"};
  }
  return grpc::Status::OK;
}

/// Resolves a model spec; INVALID_ARGUMENT naming it when unknown.
grpc::Status ResolveModel(Shared& shared, const std::string& spec,
                          std::shared_ptr<const LoadedModel>* out);

/// UNAVAILABLE until the default weights are loaded.
grpc::Status CheckReady(const Shared& shared);

}  // namespace lprnet::server
