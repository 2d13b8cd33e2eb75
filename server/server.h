// lprnet-server as a library: the gRPC services over one resident model registry and job
// manager, built from ServerOptions; main.cc and the tests both start it this way.
#pragma once

#include <cstddef>
#include <memory>
#include <string>

namespace lprnet::server {

/// Everything lprnet-server's flags set.
struct ServerOptions {
  std::string listen = "0.0.0.0:50051";  ///< Port 0 picks a free one.
  std::string model_root;                ///< <root>/<name>/<version>/; training needs it.
  std::string embedded_model;            ///< The model shipped with the binary.
  std::string data_root;          ///< Clients may name server files only below it (empty: none).
  std::string metrics_listen;     ///< HOST:PORT for Prometheus (empty: not exposed).
  std::string token_file;         ///< Bearer tokens and scopes (empty: no auth).
  std::string tls_cert, tls_key;  ///< PEM files; both empty: plaintext.
  std::string tls_client_ca;      ///< PEM roots: clients must present a certificate they sign.
  std::size_t max_points = 50'000'000;  ///< Per cloud.
  int max_concurrent = 2;               ///< Registrations / evaluations at once.
  std::size_t max_jobs = 4;             ///< Training jobs queued or running.
  std::size_t max_resident = 4;         ///< Model versions kept in memory.
  bool training = true;  ///< false: a serving replica (Train refused; the repository read-only).
  double reload_s = 10;  ///< How often <root>/DEFAULT is re-read (0: never).
  /// An upload stream silent this long (no header, no chunk) is cancelled, freeing its slot and
  /// thread (0: never).
  double idle_timeout_s = 30;
};

class Server {
 public:
  /// Binds, loads the default model (health says NOT_SERVING meanwhile), then serves; throws
  /// std::runtime_error when it cannot listen or load.
  explicit Server(const ServerOptions& options);
  ~Server();
  /// The port actually bound.
  int port() const;
  /// The Prometheus port actually bound (0 when not exposed).
  int metrics_port() const;
  /// Stops accepting, lets in-flight calls finish for up to drain_s seconds, then cancels.
  void Shutdown(double drain_s);
  /// Blocks until Shutdown has completed.
  void Wait();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace lprnet::server
