#include "lprnet/model/model.h"

#include <fcntl.h>

#include <malloc.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "lprnet/model/repository.h"
#include "model_impl.h"

namespace lprnet::model {
namespace {

namespace fs = std::filesystem;

std::string ReadText(const fs::path& p) {
  std::ifstream in(p);
  if (!in) throw std::runtime_error("model: cannot read '" + p.string() + "'");
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void WriteText(const fs::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary);
  out << text;
  out.close();  // a full disk shows at the flush
  if (!out) throw std::runtime_error("model: cannot write '" + p.string() + "'");
}

// Data on disk before the rename that publishes it (a power loss must not publish zeros).
void SyncToDisk(const fs::path& p) {
  const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC);
  const bool ok = fd >= 0 && ::fsync(fd) == 0;
  if (fd >= 0) ::close(fd);
  if (!ok) throw std::runtime_error("model: cannot sync '" + p.string() + "' to disk");
}

nlohmann::json MetadataJson(const ModelMetadata& m) {
  nlohmann::json j = {
      {"name", m.name},           {"version", m.version},   {"objective", m.objective},
      {"steps", m.steps},         {"epochs", m.epochs},     {"loss_first", m.loss_first},
      {"loss_last", m.loss_last}, {"data", m.data_summary}, {"created", m.created}};
  if (m.unroll_steps > 0) j["unroll_steps"] = m.unroll_steps;
  if (m.lk_surface_share >= 0) j["lk_surface_share"] = m.lk_surface_share;
  if (m.lk_surface_reference_m > 0) j["lk_surface_reference_m"] = m.lk_surface_reference_m;
  if (m.view_noise_m >= 0) j["view_noise_m"] = m.view_noise_m;
  if (m.view_occlusion_max >= 0) j["view_occlusion_max"] = m.view_occlusion_max;
  if (m.lk_reach > 0) j["lk_reach"] = m.lk_reach;
  if (m.lk_robust_scale > 0) j["lk_robust_scale"] = m.lk_robust_scale;
  return j;
}

ModelMetadata MetadataFromJson(const nlohmann::json& j) {
  ModelMetadata m;
  m.name = j.value("name", "");
  m.version = j.value("version", "");
  m.objective = j.value("objective", "");
  m.unroll_steps = j.value("unroll_steps", 0);
  m.lk_surface_share = j.value("lk_surface_share", -1.0);
  m.lk_surface_reference_m = j.value("lk_surface_reference_m", -1.0);
  m.view_noise_m = j.value("view_noise_m", -1.0);
  m.view_occlusion_max = j.value("view_occlusion_max", -1.0);
  m.lk_reach = j.value("lk_reach", -1.0);
  m.lk_robust_scale = j.value("lk_robust_scale", -1.0);
  m.steps = j.value("steps", 0L);
  m.epochs = j.value("epochs", 0);
  m.loss_first = j.value("loss_first", 0.0);
  m.loss_last = j.value("loss_last", 0.0);
  m.data_summary = j.value("data", "");
  m.created = j.value("created", "");
  return m;
}

Eigen::VectorXf Row(const torch::Tensor& t, int64_t i) {
  const torch::Tensor r = t[i].contiguous();
  return Eigen::Map<const Eigen::VectorXf>(r.data_ptr<float>(), r.numel());
}

}  // namespace

Model Model::Create(const ModelConfig& config, uint64_t seed) {
  config.Validate();
  // torch allocates and frees large buffers every pass; glibc would hand them back to the
  // kernel each time and take page faults to get them again (a fifth of training time here).
  static const bool tuned = [] {
    mallopt(M_MMAP_THRESHOLD, 256 << 20);
    mallopt(M_TRIM_THRESHOLD, 512 << 20);
    return true;
  }();
  (void)tuned;
  torch::manual_seed(seed);
  Model m;
  m.impl_ = std::make_shared<Impl>();
  m.impl_->config = config;
  m.impl_->net = detail::LprNet(config);
  m.impl_->net->eval();
  return m;
}

Model Model::Load(const std::string& dir) {
  const fs::path d(dir);
  if (!fs::is_directory(d))
    throw std::runtime_error("model: '" + dir + "' is not a model directory");
  const ModelConfig config = ModelConfig::FromJson(ReadText(d / "config.json"));
  Model m = Create(config, 0);
  try {
    torch::load(m.impl_->net, (d / "weights.pt").string());
  } catch (const c10::Error& e) {
    throw std::runtime_error("model: weights in '" + dir + "' do not load: " +
                             std::string(e.what_without_backtrace()).substr(0, 200));
  }
  m.impl_->net->eval();
  if (fs::exists(d / "metadata.json")) {
    try {
      m.impl_->metadata = MetadataFromJson(nlohmann::json::parse(ReadText(d / "metadata.json")));
    } catch (const nlohmann::json::exception& e) {
      throw std::runtime_error("model: metadata.json in '" + dir + "' is not valid JSON");
    }
  }
  return m;
}

Model Model::LoadFromRepository(const std::string& root, const std::string& name,
                                const std::string& version) {
  const fs::path base = fs::path(root) / name;
  if (!fs::is_directory(base))
    throw std::runtime_error("model '" + name + "' not found under " + root);
  const std::string chosen = version == "latest" ? LatestVersion(base.string()) : version;
  if (chosen.empty()) throw std::runtime_error("model '" + name + "' has no versions");
  return Load((base / chosen).string());
}

void Model::Save(const std::string& dir, const ModelMetadata& metadata) const {
  const fs::path target(dir);
  const fs::path temp = target.string() + ".tmp-" + std::to_string(::getpid());
  fs::remove_all(temp);
  fs::create_directories(temp);
  try {
    WriteText(temp / "config.json", impl_->config.ToJson() + "\n");
    WriteText(temp / "metadata.json", MetadataJson(metadata).dump(2) + "\n");
    // Serialised in memory, then written by us: torch's file writer throws from a destructor
    // when the disk fills (std::terminate, found by a test with a file-size limit).
    std::ostringstream weights;
    torch::save(impl_->net, weights);
    WriteText(temp / "weights.pt", weights.str());
    for (const char* f : {"config.json", "metadata.json", "weights.pt"}) SyncToDisk(temp / f);
    SyncToDisk(temp);
    // Swap into place: the old directory (if any) survives until the new one is complete.
    const fs::path old = target.string() + ".old-" + std::to_string(::getpid());
    if (target.has_parent_path()) fs::create_directories(target.parent_path());
    if (fs::exists(target)) fs::rename(target, old);
    fs::rename(temp, target);
    fs::remove_all(old);
  } catch (...) {
    fs::remove_all(temp);
    throw;
  }
  impl_->metadata = metadata;
}

const ModelConfig& Model::config() const { return impl_->config; }
const ModelMetadata& Model::metadata() const { return impl_->metadata; }
void Model::set_metadata(const ModelMetadata& metadata) { impl_->metadata = metadata; }
std::size_t Model::FeatureSize() const {
  return (impl_->config.pooling == "max+mean" ? 2 : 1) *
         static_cast<std::size_t>(impl_->config.width);
}

patch::GroupSettings Model::Grouping() const {
  patch::GroupSettings g;
  g.input_points = static_cast<std::size_t>(impl_->config.input_points);
  g.groups = static_cast<std::size_t>(impl_->config.groups);
  g.group_size = static_cast<std::size_t>(impl_->config.group_size);
  g.scales = static_cast<std::size_t>(impl_->config.scales);
  const std::string& name = impl_->config.grouping;
  g.grouping = name == "knn"    ? patch::Grouping::kKnn
               : name == "ball" ? patch::Grouping::kBall
               : name == "soft" ? patch::Grouping::kSoft
                                : patch::Grouping::kMsFps;
  g.soft_radius = static_cast<float>(impl_->config.soft_radius);
  g.levels = static_cast<std::size_t>(impl_->config.levels);
  g.ball_radius = static_cast<float>(impl_->config.ball_radius_m / impl_->config.scale_m);
  return g;
}

std::vector<Eigen::VectorXf> Model::Features(const std::vector<patch::PatchSet>& blocks) const {
  torch::NoGradGuard no_grad;
  const torch::Tensor f = impl_->net->Feature(detail::ToBatch(blocks));
  std::vector<Eigen::VectorXf> out;
  for (int64_t i = 0; i < f.size(0); ++i) out.push_back(Row(f, i));
  return out;
}

std::vector<Eigen::VectorXf> Model::TokenFeatures(const std::vector<patch::PatchSet>& blocks,
                                                  const std::vector<uint8_t>& ignored) const {
  torch::NoGradGuard no_grad;
  detail::Batch batch = detail::ToBatch(blocks);
  if (!ignored.empty() && !blocks.empty()) {
    if (ignored.size() != blocks[0].groups)
      throw std::invalid_argument("one ignored flag per token is needed");
    // A copy (from_blob borrows), as bool; one row shared by every block.
    const torch::Tensor flags =
        torch::from_blob(const_cast<uint8_t*>(ignored.data()),
                         {static_cast<int64_t>(ignored.size())}, torch::kUInt8)
            .to(torch::kBool);
    batch.ignored = flags.unsqueeze(0).expand({static_cast<int64_t>(blocks.size()), -1});
  }
  const torch::Tensor t = impl_->net->Tokens(batch).flatten(1);
  std::vector<Eigen::VectorXf> out;
  for (int64_t i = 0; i < t.size(0); ++i) out.push_back(Row(t, i));
  return out;
}

std::vector<Eigen::VectorXf> Model::CompareFeatures(const std::vector<patch::PatchSet>& blocks,
                                                    const std::vector<uint8_t>& ignored) const {
  return impl_->config.centres == "anchored" ? TokenFeatures(blocks, ignored) : Features(blocks);
}

std::vector<Eigen::VectorXf> Model::FeaturesUnderMotions(
    const patch::PatchSet& block, const std::vector<Eigen::Matrix4f>& motions) const {
  torch::NoGradGuard no_grad;
  const auto n = static_cast<int64_t>(motions.size());
  detail::Batch one = detail::ToBatch({block});
  detail::Batch many{one.centres.expand({n, -1, -1}), one.relative.expand({n, -1, -1, -1}),
                     torch::Tensor(), torch::Tensor()};
  torch::Tensor r = torch::empty({n, 3, 3}), t = torch::empty({n, 3});
  for (int64_t i = 0; i < n; ++i) {
    const Eigen::Matrix4f& m = motions[static_cast<std::size_t>(i)];
    for (int a = 0; a < 3; ++a) {
      t[i][a] = m(a, 3);
      for (int b = 0; b < 3; ++b) r[i][a][b] = m(a, b);
    }
  }
  const torch::Tensor f = impl_->net->Feature(detail::MoveBatch(many, r, t));
  std::vector<Eigen::VectorXf> out;
  for (int64_t i = 0; i < n; ++i) out.push_back(Row(f, i));
  return out;
}

std::size_t Model::ParameterCount() const {
  std::size_t n = 0;
  for (const auto& p : impl_->net->parameters()) n += static_cast<std::size_t>(p.numel());
  return n;
}

}  // namespace lprnet::model
