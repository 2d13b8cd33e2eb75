// lprnet-server: the gRPC front end. Serves Registration, Training and Models with the weights
// resident, grpc.health.v1 and reflection; logs "listening on HOST:PORT" once ready, drains
// gracefully on SIGTERM / SIGINT.
#include <signal.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <thread>

#include "server.h"

namespace {

// Replaces the port of "host:port" with the one the server actually bound (for port 0).
std::string WithPort(const std::string& listen, int port) {
  const auto colon = listen.rfind(':');
  return (colon == std::string::npos ? listen : listen.substr(0, colon)) + ":" +
         std::to_string(port);
}

}  // namespace

// Seconds past --drain-seconds after which a SIGTERM ends the process whatever still runs.
constexpr double kStopBoundS = 10;

int main(int argc, char** argv) {
  CLI::App app{"lprnet-server: point-cloud registration over gRPC"};
  lprnet::server::ServerOptions o;
  const char* env_model = std::getenv("LPRNET_DEFAULT_MODEL");
  o.embedded_model = env_model && *env_model ? env_model : LPRNET_DEFAULT_MODEL;
  double drain_s = 10.0;
  std::string log_level = "info";
  app.add_option("--listen", o.listen, "HOST:PORT to serve on (port 0 picks a free one)")
      ->capture_default_str();
  app.add_option("--model-root", o.model_root,
                 "Model repository <root>/<name>/<version>/ (training writes there)");
  app.add_option("--embedded-model", o.embedded_model, "The built-in default model directory")
      ->capture_default_str();
  app.add_option("--data-root", o.data_root, "Clients may name server files below this folder");
  app.add_option("--metrics-listen", o.metrics_listen, "HOST:PORT for Prometheus /metrics");
  app.add_option("--token-file", o.token_file,
                 "Bearer tokens: '<token> register|train[,..]' per line");
  app.add_option("--tls-cert", o.tls_cert, "Server certificate (PEM)");
  app.add_option("--tls-key", o.tls_key, "Server private key (PEM)");
  app.add_option("--tls-client-ca", o.tls_client_ca,
                 "Require client certificates signed by these roots (mutual TLS)");
  app.add_option("--max-points", o.max_points, "Largest cloud accepted")->capture_default_str();
  app.add_option("--max-concurrent", o.max_concurrent, "Registrations served at once")
      ->capture_default_str();
  app.add_option("--idle-timeout", o.idle_timeout_s,
                 "Cancel an upload stream silent for this many seconds (0: never)")
      ->capture_default_str();
  app.add_option("--max-jobs", o.max_jobs, "Training jobs queued or running")
      ->capture_default_str();
  bool no_training = false;
  app.add_flag("--no-training", no_training,
               "Serving replica: refuse Train, only read the model repository");
  app.add_option("--reload-seconds", o.reload_s,
                 "Re-read <model-root>/DEFAULT this often (0: never)")
      ->capture_default_str();
  app.add_option("--drain-seconds", drain_s, "Grace period for in-flight calls on shutdown")
      ->capture_default_str();
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error");
  CLI11_PARSE(app, argc, argv);
  o.training = !no_training;
  spdlog::set_level(spdlog::level::from_str(log_level));

  // Signals are taken by a dedicated thread with sigwait, so no handler runs inside gRPC.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  std::unique_ptr<lprnet::server::Server> server;
  try {
    server = std::make_unique<lprnet::server::Server>(o);
  } catch (const std::exception& e) {
    spdlog::error("cannot start: {}", e.what());
    return 1;
  }
  if (server->metrics_port() > 0) {
    spdlog::info("metrics on {}", WithPort(o.metrics_listen, server->metrics_port()));
  }
  spdlog::info("listening on {}", WithPort(o.listen, server->port()));

  std::thread waiter([&] {
    int sig = 0;
    sigwait(&signals, &sig);
    spdlog::info("signal {}: draining (up to {} s)", sig, drain_s);
    // Calls still running after the drain are cancelled and every stage checks for that, and
    // a training job stops within a micro-batch; should anything still hold on, the process
    // ends anyway: an orchestrator's SIGKILL would come next, and the job store survives it.
    std::thread([drain_s] {
      std::this_thread::sleep_for(std::chrono::duration<double>(drain_s + kStopBoundS));
      spdlog::error("still not stopped {} s after the drain; exiting", kStopBoundS);
      spdlog::shutdown();
      std::_Exit(3);
    }).detach();
    server->Shutdown(drain_s);
  });
  server->Wait();
  waiter.join();
  server.reset();  // stops the job worker (a running job is checkpointed)
  spdlog::info("stopped");
  return 0;
}
