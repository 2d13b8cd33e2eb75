// lprnet-client: command-line client of lprnet-server (health, register, evaluate, train,
// jobs, watch, cancel, models, set-default). Several --server addresses are used round robin.
#include <google/protobuf/util/json_util.h>

#include <unistd.h>
#include <CLI/CLI.hpp>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "lprnet/client/client.h"
#include "lprnet/client/fanout.h"
#include "lprnet/io/atomic_file.h"
#include "lprnet/io/formats.h"
#include "lprnet/pipeline/report.h"
#include "lprnet/preprocess/side.h"

namespace {

using lprnet::client::Client;
using nlohmann::json;

// A 4x4 transform from a text file of 16 numbers or a JSON report with a "transform" key.
Eigen::Matrix4d ReadMatrix(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read " + path);
  std::stringstream text;
  text << in.rdbuf();
  std::vector<double> v;
  const std::string s = text.str();
  if (s.find('{') != std::string::npos) {
    const json report = json::parse(s);  // kept alive: the loop walks into it
    for (const auto& row : report.at("transform"))
      for (const auto& x : row) v.push_back(x.get<double>());
  } else {
    std::stringstream numbers(s);
    for (double x; numbers >> x;) v.push_back(x);
  }
  if (v.size() != 16) throw std::runtime_error(path + ": expected 16 numbers of a 4x4 matrix");
  Eigen::Matrix4d m;
  for (int i = 0; i < 16; ++i) m(i / 4, i % 4) = v[i];
  return m;
}

std::string ToJson(const google::protobuf::Message& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions o;
  o.preserve_proto_field_names = true;
  (void)google::protobuf::util::MessageToJsonString(m, &out, o);
  return out;
}

void WriteAtomically(const std::string& path, const std::string& text) {
  lprnet::io::WriteFileAtomically(path, text + "\n");
}

// "icp-plane" -> METHOD_ICP_PLANE; an unknown name is refused here, before any upload.
template <class E, class ParseFn>
E WireEnum(const std::string& prefix, const std::string& name, const char* flag, ParseFn parse) {
  std::string wire = prefix;
  for (char c : name)
    wire += c == '-' ? '_' : static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  E value{};
  if (name.empty() || !parse(wire, &value) || wire.find("UNSPECIFIED") != std::string::npos)
    throw CLI::ValidationError(std::string(flag) + ": unknown value '" + name + "'");
  return value;
}

void PrintJob(const lprnet::v1::Job& j) {
  std::printf("%s  %-13s %-12s step %lld/%lld  loss %.4f  %s%s\n", j.id().c_str(),
              lprnet::v1::JobState_Name(j.state()).c_str(), j.name().c_str(),
              static_cast<long long>(j.step()), static_cast<long long>(j.steps()), j.loss(),
              j.version().empty() ? "" : ("version " + j.version() + "  ").c_str(),
              j.message().c_str());
}

// A one-line progress bar on stderr.
void Bar(const char* what, double fraction, const std::string& tail) {
  const int width = 30, filled = static_cast<int>(fraction * width + 0.5);
  std::fprintf(stderr, "\r%s [%s%s] %3.0f%% %s   ", what, std::string(filled, '#').c_str(),
               std::string(width - filled, ' ').c_str(), 100 * fraction, tail.c_str());
}

// register --piecewise: the cells fanned out over every address of the connection.
int RegisterPiecewise(const lprnet::preprocess::PairRead& sides,
                      const lprnet::client::RegisterOptions& ro, double cell_m, int in_flight,
                      bool force_crs, const std::string& accept, const std::string& fused,
                      const std::string& report, bool as_json,
                      const lprnet::client::ClientOptions& connection) {
  namespace pipeline = lprnet::pipeline;
  lprnet::client::FanOutOptions fo;
  fo.connection = connection;
  fo.settings = ro.settings;
  fo.model = ro.model;
  fo.in_flight = in_flight;
  pipeline::RegisterSettings local;
  local.unify.force = force_crs;
  fo.piecewise = pipeline::PiecewiseSettings::From(local, cell_m);
  const bool bar = !as_json && isatty(STDERR_FILENO);
  fo.progress = [&](std::size_t done, std::size_t total) {
    if (bar && total > 0)
      Bar("cells", static_cast<double>(done) / total,
          std::to_string(done) + "/" + std::to_string(total));
  };
  const auto& src = sides.source.cloud;
  const auto& dst = sides.target.cloud;
  const lprnet::client::FanOutResult fr = lprnet::client::RegisterPiecewiseFanOut(src, dst, fo);
  if (bar) std::fprintf(stderr, "\n");
  const pipeline::PiecewiseResult& r = fr.result;
  json j = json::parse(fr.global_report_json);
  // The replica solved in the unified frame (metres); the report gives the files' units.
  j["transform"] = pipeline::MatrixJson(r.global.transform);
  j["transform_unrefined"] = pipeline::MatrixJson(r.global.transform_unrefined);
  j["transform_learned"] = pipeline::MatrixJson(r.global.transform_learned);
  j["transform_coarse"] = pipeline::MatrixJson(r.global.transform_coarse);
  std::optional<lprnet::cloud::PointCloud> warped;
  j["piecewise"] = pipeline::PiecewiseReport(src, dst, r, local, &warped);
  j["servers"] = {{"addresses", connection.addresses},
                  {"cells", fr.cells_per_server},
                  {"lost", fr.lost_servers},
                  {"retries", fr.retries}};
  j["inputs"] = {{"source", sides.source.files},
                 {"target", sides.target.files},
                 {"target_skipped", sides.target.skipped}};
  const pipeline::Verdict verdict = r.global.quality.verdict;
  const bool accepted = pipeline::AtLeast(verdict, pipeline::ParseVerdict(accept));
  if (!fused.empty() && accepted && warped) {
    lprnet::io::WriteCloud(fused, pipeline::FuseMoved(*warped, dst),
                           sides.target.las ? &*sides.target.las : nullptr);
    j["output"] = fused;
  } else if (!fused.empty()) {
    j["output_withheld"] = r.global.quality.solved
                               ? std::string("verdict ") + pipeline::VerdictName(verdict) +
                                     " is below --accept " + accept
                               : std::string("nothing was solved");
  }
  if (!report.empty()) WriteAtomically(report, j.dump(2));
  const int status = verdict == pipeline::Verdict::kFailed && accept != "failed" ? 3 : 0;
  if (as_json) {
    std::cout << j.dump() << "\n";
    return status;
  }
  std::printf("verdict of the whole block: %s\n", pipeline::VerdictName(verdict));
  std::printf("piecewise: %s; on %zu servers (%zu lost, %zu cells retried)\n",
              pipeline::PiecewiseSummary(j["piecewise"]).c_str(), connection.addresses.size(),
              fr.lost_servers.size(), fr.retries);
  if (j.contains("output_withheld"))
    std::printf("fused output not written: %s\n", j["output_withheld"].get<std::string>().c_str());
  return status;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"lprnet-client: talk to lprnet-server"};
  std::string servers = "127.0.0.1:50051";
  lprnet::client::ClientOptions o;
  double timeout_s = 600;
  app.add_option("--server", servers, "HOST:PORT of the server; a,b,... for round robin")
      ->capture_default_str();
  app.add_option("--token", o.token, "Bearer token ($LPRNET_TOKEN)")->envname("LPRNET_TOKEN");
  app.add_option("--tls-ca", o.tls_ca, "Verify the server with these PEM roots (TLS)");
  app.add_option("--tls-cert", o.tls_cert, "Client certificate (mutual TLS)");
  app.add_option("--tls-key", o.tls_key, "Client key (mutual TLS)");
  app.add_option("--timeout", timeout_s, "Seconds per call")->capture_default_str();
  app.require_subcommand(1);
  int code = 0;
  const auto connection = [&] {
    o.addresses = lprnet::client::SplitAddresses(servers);
    o.timeout = std::chrono::milliseconds(static_cast<long>(timeout_s * 1000));
    return o;
  };
  const auto make = [&] { return Client(connection()); };

  auto* health = app.add_subcommand("health", "Exit 0 when the server reports SERVING");
  std::string service;
  health->add_option("--service", service, "Service name (default: whole server)");
  health->callback([&] {
    Client client = make();
    const auto r = client.Health(service, o.timeout);
    std::printf("%s\n", r.detail.c_str());
    code = r.serving ? 0 : 1;
  });

  auto* reg = app.add_subcommand("register", "Register SOURCE onto TARGET on the server");
  std::vector<std::string> sources, targets;
  std::string source, target, fused, report, model;
  bool refine = false, no_refine = false, no_learned = false, keep_ground = false;
  bool force_crs = false, as_json = false;
  reg->add_option("--source", sources, "Cloud to move: files or folders, read as one cloud")
      ->required()
      ->expected(1, -1);
  reg->add_option("--target", targets,
                  "Reference cloud: files or folders (tiles); several are read near the source")
      ->required()
      ->expected(1, -1);
  reg->add_option("--model", model, "Model name[/version] on the server (default: its default)");
  reg->add_flag("--refine", refine, "Refine with ICP (default)");
  reg->add_flag("--no-refine", no_refine, "Report the learned solve without refinement");
  reg->add_flag("--no-learned", no_learned, "Skip the learned solve (the default)");
  bool learned = false, no_ground_refine = false, learned_without_ground = false;
  std::string coarse, method, icp_metric;
  reg->add_flag("--learned", learned, "Add the paper's learned solve before ICP");
  reg->add_flag("--no-refine-with-ground", no_ground_refine, "ICP on non-ground points only");
  reg->add_option("--coarse", coarse, "auto | off | fallback");
  reg->add_option("--icp-metric", icp_metric, "plane | point (ICP distances)");
  reg->add_option("--method", method,
                  "lprnet | fmr | pointnetlk | icp | icp-plane | gicp | ndt | fpfh-ransac | "
                  "robust-icp");
  reg->add_flag("--keep-ground", keep_ground, "Do not remove ground before solving");
  reg->add_flag("--learned-without-ground", learned_without_ground,
                "The learned solve sees the non-ground points only, as the paper's");
  double learned_surface = -1;
  reg->add_option("--learned-target-surface", learned_surface,
                  "For surface-model sources the learned solve compares them with the target's "
                  "highest point per cell of this size (m; 0: the whole target; default 0.5)")
      ->check(CLI::Range(0.0, 10.0));
  reg->add_flag("--force-crs", force_crs, "Accept a CRS on one side only");
  double target_surface = 0;
  reg->add_option("--target-surface", target_surface,
                  "Solve against the target's highest point per cell of this size (m; 0: off)");
  std::string surface_match, transform_kind;
  reg->add_option("--transform", transform_kind,
                  "rigid, or similarity: also solve one scale factor (reported as scale, "
                  "scale_ppm)");
  reg->add_option("--surface-match", surface_match,
                  "auto | on | off: match heights against the target's DSM after ICP (auto: "
                  "for sources without intensity or multiple returns)");
  reg->add_option("-o,--output", fused, "Write the fused cloud here (streamed back)");
  reg->add_option("--report", report, "Write the JSON report to this file");
  reg->add_flag("--json", as_json, "Print one JSON object (as lprnet register --json)");
  std::string accept = "good";
  reg->add_option("--accept", accept,
                  "Lowest verdict whose fused cloud is written and that exits 0 (good, "
                  "uncertain, failed); a failed verdict exits 3 unless accepted")
      ->check(CLI::IsMember({"good", "uncertain", "failed"}))
      ->capture_default_str();
  bool require_good = false;
  reg->add_flag("--require-good", require_good,
                "Ask the server to refuse (FAILED_PRECONDITION) any verdict but good");
  double piecewise = 0;
  reg->add_option("--piecewise", piecewise,
                  "Blocks that bend, as lprnet register --piecewise CELL_M, with the cells sent "
                  "to every --server at once (a cell whose server fails goes to another)")
      ->check(CLI::Range(0.0, 1e5));
  int in_flight = 1;
  reg->add_option("--in-flight", in_flight,
                  "--piecewise: cells in flight per --server (a dns:/// name of a headless "
                  "Service balances them over its pods)")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  reg->callback([&] {
    if (refine && no_refine)
      throw CLI::ValidationError("--refine and --no-refine exclude each other");
    lprnet::client::RegisterOptions ro;
    if (no_refine) ro.settings.set_refine(false);
    if (no_learned) ro.settings.set_learned(false);
    if (learned) ro.settings.set_learned(true);
    if (no_ground_refine) ro.settings.set_refine_with_ground(false);
    if (learned_without_ground) ro.settings.set_learned_with_ground(false);
    if (learned_surface >= 0) ro.settings.set_learned_target_surface_m(learned_surface);
    // The wire's enum names are the CLI's names upper-cased behind a prefix.
    if (!coarse.empty())
      ro.settings.set_coarse(WireEnum<lprnet::v1::CoarseMode>("COARSE_", coarse, "--coarse",
                                                              lprnet::v1::CoarseMode_Parse));
    if (!method.empty())
      ro.settings.set_method(
          WireEnum<lprnet::v1::Method>("METHOD_", method, "--method", lprnet::v1::Method_Parse));
    if (!icp_metric.empty())
      ro.settings.set_icp_metric(WireEnum<lprnet::v1::IcpMetric>(
          "ICP_METRIC_", icp_metric, "--icp-metric", lprnet::v1::IcpMetric_Parse));
    if (keep_ground) ro.settings.set_remove_ground(false);
    ro.settings.set_force_crs(force_crs);
    ro.settings.set_require_good(require_good);
    ro.settings.set_target_surface_m(target_surface);
    if (!transform_kind.empty())
      ro.settings.set_transform(WireEnum<lprnet::v1::TransformKind>(
          "TRANSFORM_KIND_", transform_kind, "--transform", lprnet::v1::TransformKind_Parse));
    if (!surface_match.empty())
      ro.settings.set_surface_match(WireEnum<lprnet::v1::SurfaceMatch>(
          "SURFACE_MATCH_", surface_match, "--surface-match", lprnet::v1::SurfaceMatch_Parse));
    ro.settings.set_accept(
        WireEnum<lprnet::v1::Verdict>("VERDICT_", accept, "--accept", lprnet::v1::Verdict_Parse));
    ro.model = model;
    ro.fused = !fused.empty();
    const auto sides = lprnet::preprocess::ReadPair(
        sources, targets, !ro.settings.source_crs().empty() || !ro.settings.target_crs().empty());
    if (piecewise > 0) {
      if (require_good)
        throw CLI::ValidationError("--require-good: cells are judged by their neighbours here");
      code = RegisterPiecewise(sides, ro, piecewise, in_flight, force_crs, accept, fused, report,
                               as_json, connection());
      return;
    }
    Client client = make();
    const auto out = client.Register(sides.source.cloud, sides.target.cloud, ro);
    json j = json::parse(out.response.report_json());
    j["inputs"] = {{"source", sides.source.files},
                   {"target", sides.target.files},
                   {"target_skipped", sides.target.skipped}};
    const auto& q = out.response.quality();
    if (out.fused_received) {
      const auto& meta = sides.target.las;
      lprnet::io::WriteCloud(fused, out.fused, meta ? &*meta : nullptr);
      j["output"] = fused;
    } else if (ro.fused) {
      j["output_withheld"] =
          "verdict " + j["quality"]["verdict"].get<std::string>() + " is below --accept " + accept;
    }
    if (!report.empty()) WriteAtomically(report, j.dump(2));
    // As `lprnet register`: a failed verdict exits 3 unless --accept failed.
    if (q.verdict() == lprnet::v1::VERDICT_FAILED && accept != "failed") code = 3;
    if (as_json) {
      std::cout << j.dump() << "\n";
      return;
    }
    // "0.123 m", or "n/a" where nothing was within the cap.
    const auto metres = [](double v) {
      char t[32];
      std::snprintf(t, sizeof t, std::isfinite(v) ? "%.3f m" : "n/a", v);
      return std::string(t);
    };
    std::printf("verdict: %s", j["quality"]["verdict"].get<std::string>().c_str());
    if (q.solved()) {
      std::printf(
          " (within %.2f m: %.0f %% -> %.0f %%, inlier RMSE %s, overlap %.0f %%, "
          "constraint %.3g, peak %.3f)",
          q.inlier_distance_m(), 100 * q.inliers_before(), 100 * q.inliers_after(),
          metres(q.inlier_rmse_m()).c_str(), 100 * q.overlap(), q.constraint(), q.peak());
    }
    std::printf("\n");
    for (const auto& why : q.reasons()) std::printf("  - %s\n", why.c_str());
    if (j.contains("output_withheld"))
      std::printf("fused output not written: %s\n",
                  j["output_withheld"].get<std::string>().c_str());
    if (!q.solved()) return;
    const std::string model_used = out.response.model().empty()
                                       ? std::string("no model (classical chain)")
                                       : "model " + out.response.model();
    std::printf("transform (source -> target), %s, request %s:\n", model_used.c_str(),
                out.response.request_id().c_str());
    for (const auto& row : j["transform"]) {
      std::printf("  %12.8f %12.8f %12.8f %16.4f\n", row[0].get<double>(), row[1].get<double>(),
                  row[2].get<double>(), row[3].get<double>());
    }
    const auto& r = out.response;
    std::printf(
        "NN-RMSE (1 m cap) of the solved points %s -> %s (%.0f %% -> %.0f %% within 1 m); "
        "%s, %d iterations, %.0f ms on the server\n",
        metres(r.rmse_initial()).c_str(), metres(r.rmse()).c_str(), 100 * r.inliers_initial(),
        100 * r.inliers(), r.converged() ? "converged" : "not converged", r.iterations(), r.ms());
  });

  auto* ev = app.add_subcommand("evaluate",
                                "Metrics of a transform (and errors against --gt), or "
                                "--benchmark N seeded scene pairs");
  std::string transform_file, gt_file, methods;
  uint32_t bench_pairs = 0;
  uint64_t bench_seed = 1;
  ev->add_option("--source", source, "Source cloud");
  ev->add_option("--target", target, "Target cloud");
  ev->add_option("--transform", transform_file, "4x4 file or a register JSON report");
  ev->add_option("--gt", gt_file, "4x4 ground-truth file");
  ev->add_option("--benchmark", bench_pairs, "Run this many generated pairs on the server");
  ev->add_option("--seed", bench_seed, "First scene seed of the benchmark");
  ev->add_option("--methods", methods,
                 "Benchmark methods: default, paper, lprnet-alone, icp, gicp, ... (default: "
                 "default,paper)");
  ev->add_option("--model", model, "Model name[/version] for the benchmark");
  ev->add_flag("--json", as_json, "Print one JSON object");
  ev->callback([&] {
    Client client = make();
    lprnet::v1::EvaluateResponse r;
    if (bench_pairs > 0) {
      lprnet::v1::BenchmarkRequest b;
      b.set_pairs(bench_pairs);
      b.set_seed(bench_seed);
      b.set_model(model);
      for (const auto& m : lprnet::client::SplitAddresses(methods)) b.add_methods(m);
      r = client.Benchmark(b);
    } else {
      if (source.empty() || target.empty())
        throw CLI::ValidationError("--source and --target (or --benchmark N) are needed");
      std::optional<Eigen::Matrix4d> t, gt;
      if (!transform_file.empty()) t = ReadMatrix(transform_file);
      if (!gt_file.empty()) gt = ReadMatrix(gt_file);
      r = client.Evaluate(lprnet::io::ReadCloud(source), lprnet::io::ReadCloud(target), t, gt);
    }
    const json j = json::parse(r.report_json());
    if (as_json) {
      std::cout << j.dump() << "\n";
    } else if (r.rows_size() > 0) {
      std::printf("%-8s %5s %7s %7s %9s %9s %7s %8s\n", "method", "pairs", "strict", "loose",
                  "RRE med", "RTE med", "RMSE-T", "ms");
      for (const auto& row : r.rows()) {
        std::printf("%-8s %5u %6.0f%% %6.0f%% %8.3f° %8.3fm %7.3f %8.0f\n", row.method().c_str(),
                    row.pairs(), 100 * row.strict(), 100 * row.loose(), row.median_rre_deg(),
                    row.median_rte_m(), row.rmse_t(), row.median_ms());
      }
    } else {
      std::printf("NN-RMSE %.3f m", r.nn_rmse_before());
      if (j.contains("after")) std::printf(" -> %.3f m", r.nn_rmse_after());
      std::printf("; DSM difference %.3f m", r.dsm_diff_before());
      if (j.contains("after")) std::printf(" -> %.3f m", r.dsm_diff_after());
      std::printf("\n");
      if (r.has_ground_truth()) {
        std::printf("error against the truth: %.3f deg, %.3f m (strict 1 deg / 0.1 m: %s)\n",
                    r.rre_deg(), r.rte_m(), j["gt"]["strict"].get<bool>() ? "yes" : "no");
      }
    }
  });

  auto* train = app.add_subcommand("train", "Upload clouds and train a new model version");
  std::vector<std::string> data;
  lprnet::v1::TrainHeader th;
  std::string name, base, preset, objective;
  long steps = 0;
  int epochs = 0, batch = 0;
  uint64_t seed = 0;
  bool make_default = false, no_watch = false;
  train->add_option("--data", data, "Training clouds (any supported format)")->required();
  train->add_option("--name", name, "Model name to add a version to")->required();
  train->add_option("--init", base, "Fine-tune from this server model name[/version]");
  train->add_option("--preset", preset, "small | paper (fresh models)");
  train->add_option("--objective", objective,
                    "mae | pose | mae+pose | anchor | mae+anchor | lk (default: the base "
                    "model's, else pose)");
  train->add_option("--steps", steps, "Total steps");
  train->add_option("--epochs", epochs, "Epochs (when --steps is not given)");
  train->add_option("--batch", batch, "Blocks per step");
  train->add_option("--seed", seed, "Seed");
  train->add_flag("--make-default", make_default, "Serve the new version by default");
  train->add_flag("--no-watch", no_watch, "Return once the job is queued");
  train->callback([&] {
    th.set_name(name);
    th.set_base_model(base);
    th.set_preset(preset);
    th.set_objective(objective);
    th.set_steps(steps);
    th.set_epochs(epochs);
    th.set_batch(batch);
    th.set_seed(seed);
    th.set_make_default(make_default);
    std::vector<lprnet::cloud::PointCloud> clouds;
    for (const auto& f : data) clouds.push_back(lprnet::io::ReadCloud(f));
    Client client = make();
    const auto job = client.Train(clouds, th, [](uint64_t sent, uint64_t total) {
      Bar("upload", total ? double(sent) / total : 1.0,
          std::to_string(sent / 1000) + "k/" + std::to_string(total / 1000) + "k points");
    });
    std::fprintf(stderr, "\n");
    PrintJob(job);
    if (no_watch) return;
    const auto last = client.WatchJob(job.id(), [](const lprnet::v1::Job& j) {
      if (j.steps() > 0) {
        char tail[96];
        std::snprintf(tail, sizeof tail, "step %lld/%lld loss %.4f eta %.0fs",
                      static_cast<long long>(j.step()), static_cast<long long>(j.steps()), j.loss(),
                      j.eta_s());
        Bar("train ", double(j.step()) / j.steps(), tail);
      }
    });
    std::fprintf(stderr, "\n");
    PrintJob(last);
    code = last.state() == lprnet::v1::JOB_SUCCEEDED ? 0 : 1;
  });

  std::string job_id;
  auto* jobs = app.add_subcommand("jobs", "List training jobs");
  jobs->add_flag("--json", as_json, "One JSON object per line");
  jobs->callback([&] {
    Client client = make();
    for (const auto& j : client.ListJobs()) {
      if (as_json) {
        std::cout << ToJson(j) << "\n";
      } else {
        PrintJob(j);
      }
    }
  });
  auto* watch = app.add_subcommand("watch", "Follow a job until it ends");
  watch->add_option("JOB", job_id, "Job id")->required();
  watch->callback([&] {
    Client client = make();
    const auto last = client.WatchJob(job_id, [](const lprnet::v1::Job& j) { PrintJob(j); });
    code = last.state() == lprnet::v1::JOB_SUCCEEDED ? 0 : 1;
  });
  auto* cancel = app.add_subcommand("cancel", "Cancel a queued or running job");
  cancel->add_option("JOB", job_id, "Job id")->required();
  cancel->callback([&] {
    Client client = make();
    PrintJob(client.CancelJob(job_id));
  });
  auto* models = app.add_subcommand("models", "List the server's models");
  models->add_flag("--json", as_json, "One JSON object per line");
  models->callback([&] {
    Client client = make();
    for (const auto& m : client.ListModels()) {
      if (as_json) {
        std::cout << ToJson(m) << "\n";
      } else {
        std::printf("%s/%s%s%s  %s %lld steps  %s\n", m.name().c_str(), m.version().c_str(),
                    m.is_default() ? " (default)" : "", m.resident() ? " [resident]" : "",
                    m.objective().c_str(), static_cast<long long>(m.steps()), m.created().c_str());
      }
    }
  });
  auto* set_default = app.add_subcommand("set-default", "Serve NAME[/VERSION] by default");
  std::string spec;
  set_default->add_option("MODEL", spec, "name[/version]")->required();
  set_default->callback([&] {
    Client client = make();
    const auto slash = spec.find('/');
    const auto m = client.SetDefaultModel(spec.substr(0, slash),
                                          slash == std::string::npos ? "" : spec.substr(slash + 1));
    std::printf("default: %s/%s\n", m.name().c_str(), m.version().c_str());
  });

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const lprnet::client::RpcError& e) {
    std::fprintf(stderr, "lprnet-client: server said (code %d): %s\n", e.code, e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lprnet-client: %s\n", e.what());
    return 2;
  }
  return code;
}
