#include "metrics.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <poll.h>
#include <prometheus/counter.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cstring>
#include <stdexcept>
#include <thread>

namespace lprnet::server {

namespace {

// Serves GET /metrics in the Prometheus text format. prometheus-cpp's own exposer (civetweb)
// cannot be used in this process: civetweb starts its threads with a small fixed stack, and
// libtorch's thread-local storage does not fit in it (pthread_create fails), so the HTTP side
// is this small loop over one listening socket; the metrics and their serialisation stay
// prometheus-cpp's.
class MetricsHttp {
 public:
  MetricsHttp(const std::string& listen, std::shared_ptr<prometheus::Registry> registry)
      : registry_(std::move(registry)) {
    const auto colon = listen.rfind(':');
    if (colon == std::string::npos) throw std::runtime_error("--metrics-listen needs HOST:PORT");
    std::string host = listen.substr(0, colon);
    if (host.size() > 1 && host.front() == '[') host = host.substr(1, host.size() - 2);
    addrinfo hints{}, *found = nullptr;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE;
    if (getaddrinfo(host.empty() ? nullptr : host.c_str(), listen.substr(colon + 1).c_str(), &hints,
                    &found) != 0 ||
        !found) {
      throw std::runtime_error("cannot resolve metrics address " + listen);
    }
    fd_ = socket(found->ai_family, SOCK_STREAM | SOCK_CLOEXEC, 0);
    const int one = 1;
    setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    const bool ok =
        fd_ >= 0 && bind(fd_, found->ai_addr, found->ai_addrlen) == 0 && listen_socket(fd_) == 0;
    freeaddrinfo(found);
    if (!ok) {
      if (fd_ >= 0) close(fd_);
      throw std::runtime_error("cannot listen for metrics on " + listen + ": " +
                               std::strerror(errno));
    }
    sockaddr_storage bound{};
    socklen_t len = sizeof bound;
    getsockname(fd_, reinterpret_cast<sockaddr*>(&bound), &len);
    port_ = ntohs(bound.ss_family == AF_INET6 ? reinterpret_cast<sockaddr_in6*>(&bound)->sin6_port
                                              : reinterpret_cast<sockaddr_in*>(&bound)->sin_port);
    thread_ = std::thread([this] { Serve(); });
  }
  ~MetricsHttp() {
    stop_ = true;
    thread_.join();
    close(fd_);
  }
  int port() const { return port_; }

 private:
  static int listen_socket(int fd) { return ::listen(fd, 16); }

  void Serve() {
    while (!stop_) {
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 200) <= 0) continue;
      const int client = accept4(fd_, nullptr, nullptr, SOCK_CLOEXEC);
      if (client < 0) continue;
      timeval timeout{2, 0};  // a stalled scraper cannot hold the loop
      setsockopt(client, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
      setsockopt(client, SOL_SOCKET, SO_SNDTIMEO, &timeout, sizeof timeout);
      std::string request;
      char buf[2048];
      while (request.find("\r\n\r\n") == std::string::npos && request.size() < 16384) {
        const ssize_t n = read(client, buf, sizeof buf);
        if (n <= 0) break;
        request.append(buf, static_cast<std::size_t>(n));
      }
      const bool wanted = request.rfind("GET /metrics", 0) == 0;
      const std::string body =
          wanted ? prometheus::TextSerializer().Serialize(registry_->Collect()) : "not found\n";
      const std::string response =
          std::string(wanted ? "HTTP/1.0 200 OK\r\n" : "HTTP/1.0 404 Not Found\r\n") +
          "Content-Type: text/plain; version=0.0.4\r\nContent-Length: " +
          std::to_string(body.size()) + "\r\nConnection: close\r\n\r\n" + body;
      for (std::size_t sent = 0; sent < response.size();) {
        const ssize_t n =
            send(client, response.data() + sent, response.size() - sent, MSG_NOSIGNAL);
        if (n <= 0) break;
        sent += static_cast<std::size_t>(n);
      }
      close(client);
    }
  }

  std::shared_ptr<prometheus::Registry> registry_;
  int fd_ = -1;
  int port_ = 0;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace

struct Metrics::Impl {
  std::shared_ptr<prometheus::Registry> registry = std::make_shared<prometheus::Registry>();
  std::unique_ptr<MetricsHttp> exposer;
  prometheus::Family<prometheus::Counter>* requests = nullptr;
  prometheus::Family<prometheus::Histogram>* latency = nullptr;
  prometheus::Counter* points = nullptr;
  prometheus::Family<prometheus::Gauge>* jobs = nullptr;
  prometheus::Gauge* inflight = nullptr;
};

Metrics::Metrics(const std::string& listen) : impl_(std::make_unique<Impl>()) {
  auto& r = *impl_->registry;
  impl_->requests = &prometheus::BuildCounter()
                         .Name("lprnet_requests_total")
                         .Help("Finished RPCs by method and status code")
                         .Register(r);
  impl_->latency = &prometheus::BuildHistogram()
                        .Name("lprnet_request_duration_seconds")
                        .Help("RPC duration by method")
                        .Register(r);
  impl_->points = &prometheus::BuildCounter()
                       .Name("lprnet_points_ingested_total")
                       .Help("Points received in streamed chunks")
                       .Register(r)
                       .Add({});
  impl_->jobs =
      &prometheus::BuildGauge().Name("lprnet_jobs").Help("Training jobs by state").Register(r);
  impl_->inflight = &prometheus::BuildGauge()
                         .Name("lprnet_registrations_in_flight")
                         .Help("Registrations being served now")
                         .Register(r)
                         .Add({});
  if (!listen.empty()) {
    impl_->exposer = std::make_unique<MetricsHttp>(listen, impl_->registry);
  }
}

Metrics::~Metrics() = default;

void Metrics::Request(const std::string& rpc, const std::string& code, double seconds) {
  impl_->requests->Add({{"rpc", rpc}, {"code", code}}).Increment();
  impl_->latency
      ->Add({{"rpc", rpc}},
            prometheus::Histogram::BucketBoundaries{0.01, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30})
      .Observe(seconds);
}

void Metrics::PointsIngested(double points) { impl_->points->Increment(points); }

void Metrics::Jobs(const std::string& state, double count) {
  impl_->jobs->Add({{"state", state}}).Set(count);
}

void Metrics::InFlight(double registrations) { impl_->inflight->Set(registrations); }

int Metrics::port() const { return impl_->exposer ? impl_->exposer->port() : 0; }

}  // namespace lprnet::server
