#include "server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/security/server_credentials.h>

#include <spdlog/spdlog.h>

#include <condition_variable>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "services.h"

namespace lprnet::server {
namespace {

std::shared_ptr<grpc::ServerCredentials> Credentials(const ServerOptions& o) {
  if (o.tls_cert.empty() != o.tls_key.empty())
    throw std::runtime_error("--tls-cert and --tls-key go together");
  if (o.tls_cert.empty()) {
    if (!o.tls_client_ca.empty()) throw std::runtime_error("--tls-client-ca needs --tls-cert");
    return grpc::InsecureServerCredentials();
  }
  grpc::SslServerCredentialsOptions ssl;
  ssl.pem_key_cert_pairs.push_back({wire::ReadTextFile(o.tls_key), wire::ReadTextFile(o.tls_cert)});
  if (!o.tls_client_ca.empty()) {
    ssl.pem_root_certs = wire::ReadTextFile(o.tls_client_ca);
    ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  }
  return grpc::SslServerCredentials(ssl);
}

const char* const kServices[] = {"", "lprnet.v1.Registration", "lprnet.v1.Training",
                                 "lprnet.v1.Models"};

}  // namespace

struct Server::Impl {
  explicit Impl(const ServerOptions& o)
      : shared(o), registration(shared), training(shared), models(shared) {}
  Shared shared;
  RegistrationService registration;
  TrainingService training;
  ModelsService models;
  std::unique_ptr<grpc::Server> server;
  int port = 0;
  std::mutex mutex;
  std::condition_variable stop;
  bool stopping = false;
  std::thread reloader;
};

Server::Server(const ServerOptions& options) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  impl_ = std::make_unique<Impl>(options);
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen, Credentials(options), &impl_->port);
  builder.RegisterService(&impl_->registration);
  builder.RegisterService(&impl_->training);
  builder.RegisterService(&impl_->models);
  impl_->server = builder.BuildAndStart();
  if (!impl_->server || impl_->port == 0)
    throw std::runtime_error("cannot listen on " + options.listen);
  auto* health = impl_->server->GetHealthCheckService();
  for (const char* s : kServices) health->SetServingStatus(s, false);
  try {
    impl_->shared.registry.LoadDefault();
    if (!options.model_root.empty() && options.training) {
      impl_->shared.jobs = std::make_unique<JobManager>(impl_->shared.registry,
                                                        impl_->shared.metrics, options.max_jobs);
    }
  } catch (...) {
    impl_->server->Shutdown();
    throw;
  }
  impl_->shared.ready = true;
  for (const char* s : kServices) health->SetServingStatus(s, true);
  if (!options.model_root.empty() && options.reload_s > 0) {
    // Replicas sharing a repository follow the default another replica (or a training Job) set.
    impl_->reloader = std::thread([this, period = options.reload_s] {
      std::unique_lock<std::mutex> lock(impl_->mutex);
      while (!impl_->stop.wait_for(lock, std::chrono::duration<double>(period),
                                   [&] { return impl_->stopping; })) {
        lock.unlock();
        if (impl_->shared.registry.RefreshDefault()) {
          const auto d = impl_->shared.registry.Default();
          spdlog::info("default model is now {}/{} (changed in the repository)", d->name,
                       d->version);
        }
        lock.lock();
      }
    });
  }
}

Server::~Server() {
  if (impl_ && impl_->reloader.joinable()) {
    {
      std::lock_guard<std::mutex> lock(impl_->mutex);
      impl_->stopping = true;
    }
    impl_->stop.notify_all();
    impl_->reloader.join();
  }
  if (impl_ && impl_->server) {
    impl_->server->Shutdown(std::chrono::system_clock::now());
    impl_->server->Wait();
  }
}

int Server::port() const { return impl_->port; }
int Server::metrics_port() const { return impl_->shared.metrics.port(); }

void Server::Shutdown(double drain_s) {
  auto* health = impl_->server->GetHealthCheckService();
  for (const char* s : kServices) health->SetServingStatus(s, false);
  impl_->server->Shutdown(std::chrono::system_clock::now() +
                          std::chrono::milliseconds(static_cast<long>(drain_s * 1000)));
}

void Server::Wait() { impl_->server->Wait(); }

}  // namespace lprnet::server
