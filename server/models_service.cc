// The model repository: list, describe, choose the default (loaded before it is switched).
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "services.h"

namespace lprnet::server {
namespace fs = std::filesystem;
namespace {

// A model file's text, or "" when it cannot be read (the listing still shows the model).
std::string ReadOr(const fs::path& path) {
  try {
    return wire::ReadTextFile(path.string());
  } catch (const std::exception&) {
    return "";
  }
}

v1::ModelInfo Describe(Shared& shared, const ModelEntry& e) {
  v1::ModelInfo info;
  info.set_name(e.name);
  info.set_version(e.version);
  const auto d = shared.registry.Default();
  info.set_is_default(d && d->name == e.name && d->version == e.version);
  info.set_resident(shared.registry.Resident(e.name, e.version));
  info.set_config_json(ReadOr(fs::path(e.dir) / "config.json"));
  const auto meta = nlohmann::json::parse(ReadOr(fs::path(e.dir) / "metadata.json"), nullptr,
                                          /*allow_exceptions=*/false);
  if (meta.is_object()) {
    info.set_objective(meta.value("objective", ""));
    info.set_steps(meta.value("steps", 0L));
    info.set_created(meta.value("created", ""));
  }
  if (info.is_default()) info.set_parameters(d->model.ParameterCount());
  return info;
}

}  // namespace

grpc::Status ModelsService::ListModels(grpc::ServerContext* context, const v1::ListModelsRequest*,
                                       v1::ListModelsResponse* response) {
  RpcLog log(shared_, "ListModels", *context);
  if (grpc::Status s = shared_.auth.Check(*context, "train"); !s.ok()) return log.Done(s);
  for (const auto& e : shared_.registry.List()) *response->add_models() = Describe(shared_, e);
  return log.Done(grpc::Status::OK);
}

grpc::Status ModelsService::GetModel(grpc::ServerContext* context, const v1::ModelRef* ref,
                                     v1::ModelInfo* info) {
  RpcLog log(shared_, "GetModel", *context);
  if (grpc::Status s = shared_.auth.Check(*context, "train"); !s.ok()) return log.Done(s);
  const ModelEntry* best = nullptr;
  const auto all = shared_.registry.List();
  for (const auto& e : all) {
    if (e.name == ref->name() && (ref->version().empty() || e.version == ref->version()))
      best = &e;  // List is sorted, so the last match is the highest version
  }
  if (!best) {
    return log.Done(
        {grpc::StatusCode::NOT_FOUND,
         "no model '" + ref->name() + (ref->version().empty() ? "" : "/" + ref->version()) + "'"});
  }
  *info = Describe(shared_, *best);
  return log.Done(grpc::Status::OK);
}

grpc::Status ModelsService::SetDefaultModel(grpc::ServerContext* context, const v1::ModelRef* ref,
                                            v1::ModelInfo* info) {
  RpcLog log(shared_, "SetDefaultModel", *context);
  if (grpc::Status s = shared_.auth.Check(*context, "train"); !s.ok()) return log.Done(s);
  std::shared_ptr<const LoadedModel> m;
  try {
    m = shared_.registry.SetDefault(ref->name(), ref->version());
  } catch (const ModelNotFound& e) {
    return log.Done(Invalid(e.what()));
  } catch (const std::exception& e) {
    return log.Done({grpc::StatusCode::INTERNAL, e.what()});
  }
  log.Note("default=" + m->name + "/" + m->version);
  for (const auto& e : shared_.registry.List()) {
    if (e.name == m->name && e.version == m->version) *info = Describe(shared_, e);
  }
  return log.Done(grpc::Status::OK);
}

}  // namespace lprnet::server
