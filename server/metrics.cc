#include "metrics.h"

#include <prometheus/counter.h>
#include <prometheus/exposer.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

namespace lprnet::server {

struct Metrics::Impl {
  std::shared_ptr<prometheus::Registry> registry = std::make_shared<prometheus::Registry>();
  std::unique_ptr<prometheus::Exposer> exposer;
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
    impl_->exposer = std::make_unique<prometheus::Exposer>(listen);
    impl_->exposer->RegisterCollectable(impl_->registry);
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

int Metrics::port() const {
  if (!impl_->exposer) return 0;
  const auto ports = impl_->exposer->GetListeningPorts();
  return ports.empty() ? 0 : ports.front();
}

}  // namespace lprnet::server
