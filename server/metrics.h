// Prometheus metrics of the service, exposed on their own port (prometheus-cpp).
#pragma once

#include <memory>
#include <string>

namespace lprnet::server {

class Metrics {
 public:
  /// listen empty: metrics are counted but not exposed.
  explicit Metrics(const std::string& listen);
  ~Metrics();
  /// One finished RPC: its status code name and duration.
  void Request(const std::string& rpc, const std::string& code, double seconds);
  void PointsIngested(double points);
  /// Current number of jobs in a state ("queued", "running", ...).
  void Jobs(const std::string& state, double count);
  void InFlight(double registrations);
  /// Port the exposer bound (0 when not exposed).
  int port() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace lprnet::server
