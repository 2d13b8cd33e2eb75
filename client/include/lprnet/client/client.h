// C++ client of lprnet-server: health, registration, evaluation, training jobs and models.
// Calls go round robin over the addresses given; failures throw RpcError.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "lprnet/cloud/point_cloud.h"
#include "lprnet/v1/service.pb.h"

namespace lprnet::client {

/// A failed call: the gRPC status code and the server's message.
struct RpcError : std::runtime_error {
  RpcError(int code, const std::string& message);
  int code;  ///< grpc::StatusCode
};

/// Outcome of a health check.
struct HealthResult {
  bool serving = false;
  std::string detail;  ///< Status name, or the RPC error when the call failed.
};

/// How to reach the servers.
struct ClientOptions {
  std::vector<std::string> addresses = {"127.0.0.1:50051"};  ///< "host:port" or "dns:///..."
  std::string token;                                         ///< Bearer token (empty: none).
  std::string tls_ca;    ///< PEM roots to verify the server; set (or a cert) to use TLS.
  std::string tls_cert;  ///< Client certificate and key for mutual TLS (PEM files).
  std::string tls_key;
  std::chrono::milliseconds timeout = std::chrono::minutes(10);  ///< Per call.
};

/// Registration request options (unset: the server's defaults, as `lprnet register`).
struct RegisterOptions {
  v1::RegisterSettings settings;
  std::string model;   ///< "name[/version]"; empty: the server's default.
  bool fused = false;  ///< Also stream back the fused cloud.
};

/// A registration's answer.
struct RegisterOutcome {
  v1::RegisterResponse response;  ///< response.report_json is the `lprnet register --json` text.
  cloud::PointCloud fused;        ///< With RegisterOptions::fused,
  bool fused_received = false;    ///< when the verdict reached settings.accept.
};

/// Upload / training progress.
using UploadProgress = std::function<void(uint64_t sent, uint64_t total)>;
using JobProgress = std::function<void(const v1::Job& job)>;

class Client {
 public:
  explicit Client(const ClientOptions& options);
  /// Plaintext to one "host:port".
  explicit Client(const std::string& address);
  ~Client();
  /// grpc.health.v1 Check for a service ("" = the whole server).
  HealthResult Health(const std::string& service = "",
                      std::chrono::milliseconds timeout = std::chrono::seconds(5));
  /// Streams both clouds and registers source onto target.
  RegisterOutcome Register(const cloud::PointCloud& source, const cloud::PointCloud& target,
                           const RegisterOptions& options = {});
  /// Metrics of a transform (identity if none) and errors against a ground truth if given.
  v1::EvaluateResponse Evaluate(const cloud::PointCloud& source, const cloud::PointCloud& target,
                                const std::optional<Eigen::Matrix4d>& transform,
                                const std::optional<Eigen::Matrix4d>& ground_truth);
  /// A seeded benchmark run on the server's generated scenes.
  v1::EvaluateResponse Benchmark(const v1::BenchmarkRequest& request);
  /// Uploads the clouds (header.clouds is filled here) and returns the queued job.
  v1::Job Train(const std::vector<cloud::PointCloud>& clouds, v1::TrainHeader header,
                const UploadProgress& progress = {});
  v1::Job GetJob(const std::string& id);
  /// Follows a job until it ends; returns its last state.
  v1::Job WatchJob(const std::string& id, const JobProgress& progress = {});
  v1::Job CancelJob(const std::string& id);
  std::vector<v1::Job> ListJobs();
  std::vector<v1::ModelInfo> ListModels();
  v1::ModelInfo SetDefaultModel(const std::string& name, const std::string& version = "");

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Parses "a:1,b:2" into addresses.
std::vector<std::string> SplitAddresses(const std::string& list);

}  // namespace lprnet::client
