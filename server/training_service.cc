// Train (upload, then an asynchronous job) and the job queries.
#include <filesystem>
#include <regex>

#include "lprnet/io/formats.h"
#include "lprnet/model/train.h"
#include "services.h"

namespace lprnet::server {
namespace fs = std::filesystem;
namespace {

grpc::Status CheckHeader(Shared& shared, const v1::TrainHeader& h) {
  static const std::regex kName("[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}");
  if (!std::regex_match(h.name(), kName)) {
    return Invalid("model name '" + h.name() +
                   "' must be 1-64 letters, digits, '_', '-' or '.', not starting with '.'");
  }
  if (!h.preset().empty() && h.preset() != "small" && h.preset() != "paper")
    return Invalid("unknown preset '" + h.preset() + "' (small, paper)");
  if (h.steps() < 0 || h.steps() > 1000000) return Invalid("steps must be 0..1000000");
  if (h.epochs() < 0 || h.epochs() > 1000) return Invalid("epochs must be 0..1000");
  if (h.batch() < 0 || h.batch() > 64) return Invalid("batch must be 0..64");
  if (h.learning_rate() != 0 && !(h.learning_rate() > 0 && h.learning_rate() <= 1))
    return Invalid("learning_rate must be 0 (default) or in (0, 1]");
  if (h.clouds_size() == 0) return Invalid("the header names no training clouds");
  if (h.clouds_size() > 64) return Invalid("at most 64 training clouds per job");
  // The objective must train the model it starts from, checked now rather than in a failed job.
  model::ModelConfig config = model::ModelConfig::Preset(h.preset().empty() ? "small" : h.preset());
  std::string objective = h.objective().empty() ? "pose" : h.objective();
  if (!h.base_model().empty()) {
    std::shared_ptr<const LoadedModel> base;
    if (grpc::Status s = ResolveModel(shared, h.base_model(), &base); !s.ok()) return s;
    config = base->model.config();
    if (h.objective().empty() && !base->model.metadata().objective.empty())
      objective = base->model.metadata().objective;
  }
  if (const std::string why = model::ObjectiveMismatch(config, objective); !why.empty())
    return Invalid("objective '" + objective + "': " + why);
  return grpc::Status::OK;
}

// Uploads the clouds into the reserved job folder as LAS files.
grpc::Status Upload(Shared& shared, grpc::ServerContext* context,
                    grpc::ServerReader<v1::TrainRequest>* reader, const v1::TrainHeader& h,
                    const std::string& folder, uint64_t* points, IdleWatch& watch) {
  std::vector<CloudInput> inputs(h.clouds_size());
  for (int i = 0; i < h.clouds_size(); ++i) {
    if (std::string why = inputs[i].Open(shared, h.clouds(i), v1::ROLE_TRAINING); !why.empty())
      return Invalid("training cloud " + std::to_string(i) + ": " + why);
  }
  const auto route = [&](const v1::PointChunk& c, std::string* why) -> CloudInput* {
    if (c.role() != v1::ROLE_TRAINING) {
      *why = "chunk " + std::to_string(c.sequence()) + " has role " +
             std::to_string(static_cast<int>(c.role())) + "; training takes ROLE_TRAINING";
      return nullptr;
    }
    if (c.cloud() >= inputs.size()) {
      *why = "chunk for cloud " + std::to_string(c.cloud()) + ", but the header names " +
             std::to_string(inputs.size());
      return nullptr;
    }
    // One job's clouds together, as one registration's cloud: its upload's memory and disk.
    if (*points + c.xyz().size() / 12 > shared.options.max_points) {
      *why = "the training clouds together exceed the server's limit of " +
             std::to_string(shared.options.max_points) + " points";
      return nullptr;
    }
    return &inputs[c.cloud()];
  };
  grpc::Status s = ReadChunks<grpc::ServerReader<v1::TrainRequest>, v1::TrainRequest>(
      shared, context, reader, route, points, watch);
  watch.Stop();
  if (!s.ok()) return s;
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    cloud::PointCloud c;
    if (std::string why = inputs[i].Finish(&c); !why.empty())
      return Invalid("training cloud " + std::to_string(i) + ": " + why);
    char name[32];
    std::snprintf(name, sizeof name, "cloud_%03zu.las", i);
    io::WriteCloud((fs::path(folder) / "data" / name).string(), c);
  }
  return grpc::Status::OK;
}

}  // namespace

grpc::Status TrainingService::Train(grpc::ServerContext* context,
                                    grpc::ServerReader<v1::TrainRequest>* reader, v1::Job* job) {
  RpcLog log(shared_, "Train", *context);
  if (grpc::Status s = shared_.auth.Check(*context, "train"); !s.ok()) return log.Done(s);
  if (!shared_.jobs) {
    return log.Done({grpc::StatusCode::FAILED_PRECONDITION,
                     "this server does not train (no --model-root, or --no-training)"});
  }
  // An upload holds memory and a thread like a registration does: it takes a slot.
  Slot slot(shared_);
  if (!slot.ok()) return log.Done(slot.Refusal());
  IdleWatch watch(context, shared_.options.idle_timeout_s, &slot);
  v1::TrainRequest first;
  if (!reader->Read(&first)) {
    return log.Done(watch.fired() ? grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                                                 "no header within the server's idle timeout")
                                  : Invalid("the stream ended before a header"));
  }
  watch.Touch();
  if (!first.has_header())
    return log.Done(Invalid("the first message must be the header, not a chunk"));
  const v1::TrainHeader& h = first.header();
  if (grpc::Status s = CheckHeader(shared_, h); !s.ok()) return log.Done(s);
  std::string id;
  try {
    id = shared_.jobs->Reserve();
  } catch (const QueueFull& e) {
    return log.Done({grpc::StatusCode::RESOURCE_EXHAUSTED, e.what()});
  }
  uint64_t points = 0;
  grpc::Status s;
  try {
    s = Upload(shared_, context, reader, h, shared_.jobs->Folder(id), &points, watch);
  } catch (const std::exception& e) {
    s = {grpc::StatusCode::INTERNAL, e.what()};
  }
  if (!s.ok()) {
    shared_.jobs->Discard(id);  // nothing of a failed upload stays behind
    return log.Done(s);
  }
  *job = shared_.jobs->Submit(id, h, points);
  log.Note("job=" + id + " name=" + h.name() + " points=" + std::to_string(points));
  return log.Done(grpc::Status::OK);
}

grpc::Status TrainingService::GetJob(grpc::ServerContext* context, const v1::JobRef* ref,
                                     v1::Job* job) {
  RpcLog log(shared_, "GetJob", *context);
  if (grpc::Status s = shared_.auth.Check(*context, "train"); !s.ok()) return log.Done(s);
  const auto found = shared_.jobs ? shared_.jobs->Get(ref->id()) : std::nullopt;
  if (!found) return log.Done({grpc::StatusCode::NOT_FOUND, "no job '" + ref->id() + "'"});
  *job = *found;
  return log.Done(grpc::Status::OK);
}

grpc::Status TrainingService::WatchJob(grpc::ServerContext* context, const v1::JobRef* ref,
                                       grpc::ServerWriter<v1::Job>* writer) {
  RpcLog log(shared_, "WatchJob", *context);
  if (grpc::Status s = shared_.auth.Check(*context, "train"); !s.ok()) return log.Done(s);
  uint64_t revision = ~uint64_t{0};
  for (;;) {
    const auto job =
        shared_.jobs ? shared_.jobs->WaitChange(ref->id(), revision, std::chrono::milliseconds(500))
                     : std::nullopt;
    if (!job) return log.Done({grpc::StatusCode::NOT_FOUND, "no job '" + ref->id() + "'"});
    if (context->IsCancelled()) return log.Done({grpc::StatusCode::CANCELLED, "client left"});
    if (!writer->Write(*job)) return log.Done({grpc::StatusCode::CANCELLED, "client left"});
    if (JobManager::Finished(job->state())) return log.Done(grpc::Status::OK);
  }
}

grpc::Status TrainingService::CancelJob(grpc::ServerContext* context, const v1::JobRef* ref,
                                        v1::Job* job) {
  RpcLog log(shared_, "CancelJob", *context);
  if (grpc::Status s = shared_.auth.Check(*context, "train"); !s.ok()) return log.Done(s);
  const auto found = shared_.jobs ? shared_.jobs->Cancel(ref->id()) : std::nullopt;
  if (!found) return log.Done({grpc::StatusCode::NOT_FOUND, "no job '" + ref->id() + "'"});
  *job = *found;
  return log.Done(grpc::Status::OK);
}

grpc::Status TrainingService::ListJobs(grpc::ServerContext* context, const v1::ListJobsRequest*,
                                       v1::ListJobsResponse* response) {
  RpcLog log(shared_, "ListJobs", *context);
  if (grpc::Status s = shared_.auth.Check(*context, "train"); !s.ok()) return log.Done(s);
  if (shared_.jobs) {
    for (const auto& j : shared_.jobs->List()) *response->add_jobs() = j;
  }
  return log.Done(grpc::Status::OK);
}

}  // namespace lprnet::server
