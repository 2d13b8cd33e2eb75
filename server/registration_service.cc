// Register, RegisterFused and Evaluate: ingest two clouds, run the core, answer.
#include <thread>

#include "convert.h"
#include "lprnet/io/crs.h"
#include "lprnet/pipeline/bench.h"
#include "lprnet/pipeline/report.h"
#include "services.h"

namespace lprnet::server {
namespace {

// Both clouds of a request, ingested.
struct Pair {
  cloud::PointCloud source, target;
  uint64_t points = 0;
};

template <typename Stream, typename Request>
grpc::Status IngestPair(Shared& shared, grpc::ServerContext* context, Stream* stream,
                        const v1::CloudHeader& source_header, const v1::CloudHeader& target_header,
                        Pair* pair, IdleWatch& watch) {
  CloudInput source, target;
  if (std::string why = source.Open(shared, source_header, v1::ROLE_SOURCE); !why.empty())
    return Invalid(why);
  if (std::string why = target.Open(shared, target_header, v1::ROLE_TARGET); !why.empty())
    return Invalid(why);
  const auto route = [&](const v1::PointChunk& c, std::string* why) -> CloudInput* {
    if (c.role() == v1::ROLE_SOURCE) return &source;
    if (c.role() == v1::ROLE_TARGET) return &target;
    *why = "chunk " + std::to_string(c.sequence()) + " has unknown role " +
           std::to_string(static_cast<int>(c.role())) + " (ROLE_SOURCE or ROLE_TARGET)";
    return nullptr;
  };
  grpc::Status status =
      ReadChunks<Stream, Request>(shared, context, stream, route, &pair->points, watch);
  watch.Stop();
  if (!status.ok()) return status;
  if (std::string why = source.Finish(&pair->source); !why.empty()) return Invalid(why);
  if (std::string why = target.Finish(&pair->target); !why.empty()) return Invalid(why);
  return grpc::Status::OK;
}

// A CRS on one side only is refused unless forced (the core would refuse it too, later and
// less clearly).
grpc::Status CheckCrs(const cloud::PointCloud& source, const cloud::PointCloud& target,
                      bool force) {
  if (!force && source.crs.Empty() != target.crs.Empty()) {
    return Invalid(std::string("the ") + (source.crs.Empty() ? "target" : "source") +
                   " cloud has a CRS and the other has none; set force_crs to register anyway");
  }
  return grpc::Status::OK;
}

// Runs fn with settings.cancel raised as soon as the client leaves or the deadline passes.
template <typename Fn>
grpc::Status WithCancellation(grpc::ServerContext* context, std::atomic<bool>& cancel, Fn fn) {
  std::atomic<bool> done{false};
  std::thread watcher([&] {
    while (!done) {
      if (context->IsCancelled() || std::chrono::system_clock::now() > context->deadline()) {
        cancel = true;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  grpc::Status status = grpc::Status::OK;
  try {
    fn();
  } catch (const pipeline::Cancelled&) {
    status = std::chrono::system_clock::now() > context->deadline()
                 ? grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "deadline passed")
                 : grpc::Status(grpc::StatusCode::CANCELLED, "cancelled by the client");
  } catch (const std::invalid_argument& e) {
    status = Invalid(e.what());
  } catch (const std::exception& e) {
    status = {grpc::StatusCode::INTERNAL, e.what()};
  }
  done = true;
  watcher.join();
  return status;
}

// Reads the header and both clouds, then registers. The common part of Register and
// RegisterFused.
template <typename Stream, typename Request>
grpc::Status DoRegister(Shared& shared, grpc::ServerContext* context, Stream* stream, RpcLog& log,
                        v1::RegisterResponse* response, Pair* pair,
                        pipeline::RegisterSettings* settings, Slot* slot,
                        pipeline::Verdict* accept = nullptr) {
  if (grpc::Status s = shared.auth.Check(*context, "register"); !s.ok()) return s;
  if (grpc::Status s = CheckReady(shared); !s.ok()) return s;
  IdleWatch watch(context, shared.options.idle_timeout_s, slot);
  Request first;
  if (!stream->Read(&first)) {
    return watch.fired() ? grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                                        "no header within the server's idle timeout")
                         : Invalid("the stream ended before a header");
  }
  watch.Touch();
  if (!first.has_header()) return Invalid("the first message must be the header, not a chunk");
  const v1::RegisterHeader& header = first.header();
  try {
    *settings = ToCore(header.settings());
    const pipeline::Verdict floor = VerdictFromProto(header.settings().accept());
    if (accept) *accept = floor;
  } catch (const std::invalid_argument& e) {
    return Invalid(e.what());
  }
  // Only a learned chain uses a model: fmr / pointnetlk the repository's model of that name
  // unless one is named, the learned stage the named one or the default. A classical chain's
  // result never depends on which model is loaded.
  std::shared_ptr<const LoadedModel> model;
  const bool learned = pipeline::IsLearnedVariant(settings->method) ||
                       (settings->learned && settings->method == pipeline::Method::kLprnet);
  if (learned || !header.model().empty()) {  // a named model must exist, used or not
    std::string spec = header.model();
    if (spec.empty() && pipeline::IsLearnedVariant(settings->method))
      spec = pipeline::MethodName(settings->method);
    if (grpc::Status s = ResolveModel(shared, spec, &model); !s.ok()) return s;
    if (!learned) model = nullptr;
  }
  if (grpc::Status s = IngestPair<Stream, Request>(shared, context, stream, header.source(),
                                                   header.target(), pair, watch);
      !s.ok()) {
    return s;
  }
  if (model) log.Note("model=" + model->name + "/" + model->version);
  log.Note("source_points=" + std::to_string(pair->source.size()));
  log.Note("target_points=" + std::to_string(pair->target.size()));
  for (const auto* c : {&pair->source, &pair->target}) {
    if (c->size() < settings->min_points) {
      return Invalid(std::string("the ") + (c == &pair->source ? "source" : "target") +
                     " cloud has " + std::to_string(c->size()) +
                     " points; registration needs at least " +
                     std::to_string(settings->min_points));
    }
  }
  try {
    if (!settings->unify.source_crs.empty())
      pair->source.crs = io::CrsFromUserString(settings->unify.source_crs);
    if (!settings->unify.target_crs.empty())
      pair->target.crs = io::CrsFromUserString(settings->unify.target_crs);
  } catch (const std::exception& e) {
    return Invalid(e.what());
  }
  if (grpc::Status s = CheckCrs(pair->source, pair->target, settings->unify.force); !s.ok())
    return s;
  std::atomic<bool> cancel{false};
  settings->cancel = &cancel;
  pipeline::RegisterResult result;
  grpc::Status status = WithCancellation(context, cancel, [&] {
    result = pipeline::Register(pair->source, pair->target, *settings,
                                model ? model->solver.get() : nullptr);
  });
  settings->cancel = nullptr;
  if (!status.ok()) return status;
  ToProto(result, response);
  if (model) response->set_model(model->name + "/" + model->version);
  response->set_request_id(log.id());
  log.Note(std::string("verdict=") + pipeline::VerdictName(result.quality.verdict));
  if (result.quality.solved) log.Note("rmse=" + std::to_string(result.rmse));
  if (header.settings().require_good() && result.quality.verdict != pipeline::Verdict::kGood) {
    std::string why;
    for (const auto& r : result.quality.reasons) why += (why.empty() ? "" : "; ") + r;
    return {grpc::StatusCode::FAILED_PRECONDITION,
            std::string("registration verdict is ") +
                pipeline::VerdictName(result.quality.verdict) + " (require_good): " + why};
  }
  return grpc::Status::OK;
}

}  // namespace

grpc::Status RegistrationService::Register(grpc::ServerContext* context,
                                           grpc::ServerReader<v1::RegisterRequest>* reader,
                                           v1::RegisterResponse* response) {
  RpcLog log(shared_, "Register", *context);
  Slot slot(shared_);
  if (!slot.ok()) return log.Done(slot.Refusal());
  Pair pair;
  pipeline::RegisterSettings settings;
  return log.Done(DoRegister<grpc::ServerReader<v1::RegisterRequest>, v1::RegisterRequest>(
      shared_, context, reader, log, response, &pair, &settings, &slot));
}

grpc::Status RegistrationService::RegisterFused(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::RegisterReply, v1::RegisterRequest>* stream) {
  using Stream = grpc::ServerReaderWriter<v1::RegisterReply, v1::RegisterRequest>;
  RpcLog log(shared_, "RegisterFused", *context);
  Slot slot(shared_);
  if (!slot.ok()) return log.Done(slot.Refusal());
  Pair pair;
  pipeline::RegisterSettings settings;
  v1::RegisterReply reply;
  pipeline::Verdict accept = pipeline::Verdict::kGood;
  grpc::Status s = DoRegister<Stream, v1::RegisterRequest>(
      shared_, context, stream, log, reply.mutable_result(), &pair, &settings, &slot, &accept);
  if (!s.ok()) return log.Done(s);
  const v1::Quality& quality = reply.result().quality();
  const bool fuse =
      quality.solved() && pipeline::AtLeast(VerdictFromProto(quality.verdict()), accept);
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();
  for (int i = 0; fuse && i < 16; ++i) transform(i / 4, i % 4) = reply.result().transform(i);
  if (!stream->Write(reply)) return log.Done({grpc::StatusCode::CANCELLED, "client went away"});
  if (!fuse) {
    log.Note("fused=withheld");
    return log.Done(grpc::Status::OK);
  }
  cloud::PointCloud fused;
  try {
    fused = pipeline::Fuse(pair.source, pair.target, transform, settings);
  } catch (const std::exception& e) {
    return log.Done(Invalid(e.what()));
  }
  reply.Clear();
  *reply.mutable_fused_header() = wire::MakeHeader(fused, v1::ROLE_TARGET, "fused");
  if (!stream->Write(reply)) return log.Done({grpc::StatusCode::CANCELLED, "client went away"});
  const bool sent = wire::EncodeCloud(fused, v1::ROLE_TARGET, 0, [&](v1::PointChunk& c) {
    reply.mutable_fused_chunk()->Swap(&c);
    return !context->IsCancelled() && stream->Write(reply);
  });
  log.Note("fused_points=" + std::to_string(fused.size()));
  if (!sent) return log.Done({grpc::StatusCode::CANCELLED, "client went away"});
  return log.Done(grpc::Status::OK);
}

grpc::Status RegistrationService::Evaluate(grpc::ServerContext* context,
                                           grpc::ServerReader<v1::EvaluateRequest>* reader,
                                           v1::EvaluateResponse* response) {
  using Reader = grpc::ServerReader<v1::EvaluateRequest>;
  RpcLog log(shared_, "Evaluate", *context);
  if (grpc::Status s = shared_.auth.Check(*context, "register"); !s.ok()) return log.Done(s);
  if (grpc::Status s = CheckReady(shared_); !s.ok()) return log.Done(s);
  Slot slot(shared_);
  if (!slot.ok()) return log.Done(slot.Refusal());
  response->set_request_id(log.id());
  IdleWatch watch(context, shared_.options.idle_timeout_s, &slot);
  v1::EvaluateRequest first;
  if (!reader->Read(&first)) {
    return log.Done(watch.fired() ? grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                                                 "no header within the server's idle timeout")
                                  : Invalid("the stream ended before a header"));
  }
  watch.Touch();
  if (!first.has_header())
    return log.Done(Invalid("the first message must be the header, not a chunk"));
  const v1::EvaluateHeader& h = first.header();

  if (h.has_benchmark()) {
    watch.Stop();  // no clouds follow
    const v1::BenchmarkRequest& b = h.benchmark();
    if (b.pairs() < 1 || b.pairs() > 64) return log.Done(Invalid("benchmark pairs must be 1..64"));
    std::vector<std::string> methods(b.methods().begin(), b.methods().end());
    if (methods.empty()) methods = {"default", "paper"};
    // RunBench refuses unknown methods (INVALID_ARGUMENT) before any work and asks for the
    // model of each learned method: the named (or default) one, or fmr / pointnetlk.
    std::atomic<bool> cancel{false};
    pipeline::BenchOptions bo;
    bo.protocol = "scene";
    bo.methods = methods;
    bo.pairs = static_cast<int>(b.pairs());
    bo.seed = b.seed() > 0 ? b.seed() : 1;
    if (b.methods_size() > 16) return log.Done(Invalid("at most 16 benchmark methods"));
    if (b.scene_size_m() != 0 && !(b.scene_size_m() >= 20 && b.scene_size_m() <= 500))
      return log.Done(Invalid("scene_size_m must be 0 (100 m) or 20..500 m"));
    if (b.scene_size_m() > 0) bo.scene_size_m = b.scene_size_m();
    bo.cancel = &cancel;
    std::vector<std::shared_ptr<const LoadedModel>> held;  // resident while the bench runs
    bo.solver = [&](pipeline::Method m) {
      const std::string spec = pipeline::IsLearnedVariant(m) ? pipeline::MethodName(m) : b.model();
      std::shared_ptr<const LoadedModel> model;
      if (grpc::Status s = ResolveModel(shared_, spec, &model); !s.ok())
        throw std::invalid_argument(s.error_message());
      held.push_back(model);
      return model->solver;
    };
    grpc::Status s =
        WithCancellation(context, cancel, [&] { ToProto(pipeline::RunBench(bo), response); });
    if (!s.ok()) return log.Done(s);
    log.Note("benchmark_pairs=" + std::to_string(b.pairs()));
    return log.Done(grpc::Status::OK);
  }

  pipeline::MetricsSettings ms;
  try {
    ms.transform = MatrixFromProto(h.transform(), "transform");
    ms.gt = MatrixFromProto(h.ground_truth(), "ground_truth");
  } catch (const std::invalid_argument& e) {
    return log.Done(Invalid(e.what()));
  }
  if (h.dsm_cell_m() != 0 && !(h.dsm_cell_m() >= 0.1 && h.dsm_cell_m() <= 100))
    return log.Done(Invalid("dsm_cell_m must be 0 (1 m) or 0.1..100 m"));
  if (h.dsm_cell_m() > 0) ms.cell = h.dsm_cell_m();
  ms.unify.force = h.force_crs();
  Pair pair;
  if (grpc::Status s = IngestPair<Reader, v1::EvaluateRequest>(shared_, context, reader, h.source(),
                                                               h.target(), &pair, watch);
      !s.ok()) {
    return log.Done(s);
  }
  if (grpc::Status s = CheckCrs(pair.source, pair.target, ms.unify.force); !s.ok())
    return log.Done(s);
  std::atomic<bool> cancel{false};
  grpc::Status s = WithCancellation(context, cancel, [&] {
    ToProto(pipeline::ComputeMetrics(pair.source, pair.target, ms), response);
  });
  if (!s.ok()) return log.Done(s);
  log.Note("source_points=" + std::to_string(pair.source.size()));
  return log.Done(grpc::Status::OK);
}

}  // namespace lprnet::server
