#include "jobs.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <google/protobuf/util/json_util.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "lprnet/io/atomic_file.h"
#include "lprnet/model/train.h"

namespace lprnet::server {
namespace fs = std::filesystem;
namespace {

std::string UtcNow() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string NewId() {
  static std::mt19937_64 rng{std::random_device{}()};
  static std::mutex m;
  std::lock_guard<std::mutex> lock(m);
  char buf[24];
  std::snprintf(buf, sizeof buf, "j%015llx", static_cast<unsigned long long>(rng() >> 4));
  return buf;
}

void WriteAtomically(const fs::path& path, const std::string& text) {
  io::WriteFileAtomically(path.string(), text);
}

template <typename Message>
std::string ToJson(const Message& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  (void)google::protobuf::util::MessageToJsonString(m, &out, options);
  return out;
}

template <typename Message>
bool FromJsonFile(const fs::path& path, Message* m) {
  std::ifstream in(path);
  if (!in) return false;
  std::stringstream text;
  text << in.rdbuf();
  return google::protobuf::util::JsonStringToMessage(text.str(), m).ok();
}

const char* StateLabel(v1::JobState s) {
  switch (s) {
    case v1::JOB_QUEUED:
      return "queued";
    case v1::JOB_RUNNING:
      return "running";
    case v1::JOB_SUCCEEDED:
      return "succeeded";
    case v1::JOB_FAILED:
      return "failed";
    case v1::JOB_CANCELLED:
      return "cancelled";
    default:
      return "unspecified";
  }
}

}  // namespace

bool JobManager::Finished(v1::JobState s) {
  return s == v1::JOB_SUCCEEDED || s == v1::JOB_FAILED || s == v1::JOB_CANCELLED;
}

JobManager::JobManager(ModelRegistry& registry, Metrics& metrics, std::size_t max_jobs)
    : registry_(registry),
      metrics_(metrics),
      max_jobs_(std::max<std::size_t>(1, max_jobs)),
      dir_(registry.root().empty() ? std::string()
                                   : (fs::path(registry.root()) / ".jobs").string()) {
  if (!dir_.empty()) {
    fs::create_directories(dir_);
    lock_fd_ = ::open((fs::path(dir_) / ".lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (lock_fd_ < 0 || ::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0) {
      if (lock_fd_ >= 0) ::close(lock_fd_);
      throw std::runtime_error("another server already trains on the model root " +
                               registry.root() + " (its job store is locked)");
    }
    registry_.RemoveLeftovers();  // only the lock holder writes models, so only it cleans
    Recover();
  }
  worker_ = std::thread([this] { Work(); });
}

JobManager::~JobManager() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
    for (auto& [id, e] : jobs_) e->cancel = true;
  }
  changed_.notify_all();
  worker_.join();
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the lock
}

std::string JobManager::Folder(const std::string& id) const {
  return (fs::path(dir_) / id).string();
}

void JobManager::Recover() {
  for (const auto& d : fs::directory_iterator(dir_)) {
    if (!d.is_directory()) continue;
    if (d.path().filename().string().front() == '.') continue;  // .damaged and the like
    auto e = std::make_unique<Entry>();
    if (!fs::exists(d.path() / "job.json")) {
      // An upload that never became a job (the server died mid-stream): nothing to keep.
      fs::remove_all(d.path());
      continue;
    }
    if (!FromJsonFile(d.path() / "job.json", &e->job)) {
      // A damaged state file (a power loss can leave it empty): kept aside for a person.
      const fs::path aside = fs::path(dir_) / ".damaged" / d.path().filename();
      fs::create_directories(aside.parent_path());
      std::error_code ec;
      fs::rename(d.path(), aside, ec);
      spdlog::error("job store: {} has a damaged job.json; moved to {}{}", d.path().string(),
                    aside.string(), ec ? " failed: " + ec.message() : "");
      continue;
    }
    const bool spec_ok = FromJsonFile(d.path() / "spec.json", &e->header);
    if (!Finished(e->job.state())) {
      if (!spec_ok || !fs::is_directory(d.path() / "data")) {
        e->job.set_state(v1::JOB_FAILED);
        e->job.set_message("lost its settings or data before a server restart");
      } else if (e->job.state() == v1::JOB_RUNNING && !e->job.version().empty() &&
                 !fs::exists(d.path() / "model") &&
                 fs::exists(fs::path(registry_.root()) / e->header.name() / e->job.version() /
                            "weights.pt")) {
        // Killed between publishing its version and recording that: it is done.
        e->job.set_state(v1::JOB_SUCCEEDED);
        e->job.set_message("published as version " + e->job.version() +
                           " just before a server restart");
      } else if (e->job.state() == v1::JOB_RUNNING && e->job.attempts() >= 2) {
        // Its server died (or was killed for hanging) during two runs: it is not retried.
        e->job.set_state(v1::JOB_FAILED);
        e->job.set_message("failed: the server stopped during " +
                           std::to_string(e->job.attempts()) +
                           " runs of it (a crash or a hang); not re-queued");
      } else {
        e->job.set_message(e->job.state() == v1::JOB_RUNNING
                               ? "resumed after a server restart from step " +
                                     std::to_string(e->job.step())
                               : "re-queued after a server restart");
        e->job.set_state(v1::JOB_QUEUED);
        e->recovered = e->job.message();
        queue_.push_back(e->job.id());
      }
      e->job.set_updated(UtcNow());
      Persist(*e);
    }
    jobs_[e->job.id()] = std::move(e);
  }
  std::sort(queue_.begin(), queue_.end(), [&](const std::string& a, const std::string& b) {
    return jobs_[a]->job.created() < jobs_[b]->job.created();
  });
  UpdateGauges();
}

std::string JobManager::Reserve() {
  if (dir_.empty()) throw std::logic_error("training needs the server's --model-root");
  std::lock_guard<std::mutex> lock(mutex_);
  std::size_t active = reserved_;
  for (const auto& [id, e] : jobs_) active += !Finished(e->job.state());
  if (active >= max_jobs_) {
    throw QueueFull("the training queue is full (" + std::to_string(max_jobs_) +
                    " jobs queued or running); try again later");
  }
  const std::string id = NewId();
  fs::create_directories(fs::path(dir_) / id / "data");
  ++reserved_;
  return id;
}

void JobManager::Discard(const std::string& id) {
  std::error_code ec;
  fs::remove_all(fs::path(dir_) / id, ec);
  std::lock_guard<std::mutex> lock(mutex_);
  --reserved_;
}

v1::Job JobManager::Submit(const std::string& id, const v1::TrainHeader& header, uint64_t points) {
  auto e = std::make_unique<Entry>();
  e->header = header;
  e->header.clear_clouds();  // the data lives in the folder now
  e->job.set_id(id);
  e->job.set_state(v1::JOB_QUEUED);
  e->job.set_name(header.name());
  e->job.set_created(UtcNow());
  e->job.set_updated(e->job.created());
  e->job.set_points(points);
  WriteAtomically(fs::path(dir_) / id / "spec.json", ToJson(e->header));
  std::lock_guard<std::mutex> lock(mutex_);
  --reserved_;
  Persist(*e);
  const v1::Job job = e->job;
  jobs_[id] = std::move(e);
  queue_.push_back(id);
  UpdateGauges();
  changed_.notify_all();
  return job;
}

std::optional<v1::Job> JobManager::Get(const std::string& id) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = jobs_.find(id);
  if (it == jobs_.end()) return std::nullopt;
  return it->second->job;
}

std::vector<v1::Job> JobManager::List() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<v1::Job> out;
  for (const auto& [id, e] : jobs_) out.push_back(e->job);
  std::sort(out.begin(), out.end(),
            [](const v1::Job& a, const v1::Job& b) { return a.created() < b.created(); });
  return out;
}

std::optional<v1::Job> JobManager::Cancel(const std::string& id) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = jobs_.find(id);
  if (it == jobs_.end()) return std::nullopt;
  Entry& e = *it->second;
  if (e.job.state() == v1::JOB_QUEUED) {
    queue_.erase(std::remove(queue_.begin(), queue_.end(), id), queue_.end());
    e.job.set_state(v1::JOB_CANCELLED);
    e.job.set_message("cancelled before it started");
    Touch(e);
  } else if (e.job.state() == v1::JOB_RUNNING) {
    e.user_cancelled = true;
    e.cancel = true;  // the trainer stops after its current step
  }
  return e.job;
}

std::optional<v1::Job> JobManager::WaitChange(const std::string& id, uint64_t& revision,
                                              std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  const auto it = jobs_.find(id);
  if (it == jobs_.end()) return std::nullopt;
  const Entry& e = *it->second;
  changed_.wait_for(lock, timeout, [&] { return e.revision != revision || stopping_; });
  revision = e.revision;
  return e.job;
}

void JobManager::Persist(const Entry& e) const {
  WriteAtomically(fs::path(dir_) / e.job.id() / "job.json", ToJson(e.job));
}

void JobManager::Touch(Entry& e) {
  e.job.set_updated(UtcNow());
  ++e.revision;
  Persist(e);
  UpdateGauges();
  changed_.notify_all();
}

void JobManager::UpdateGauges() {
  std::map<std::string, double> counts;
  for (auto s :
       {v1::JOB_QUEUED, v1::JOB_RUNNING, v1::JOB_SUCCEEDED, v1::JOB_FAILED, v1::JOB_CANCELLED}) {
    counts[StateLabel(s)] = 0;
  }
  for (const auto& [id, e] : jobs_) counts[StateLabel(e->job.state())] += 1;
  for (const auto& [state, n] : counts) metrics_.Jobs(state, n);
}

void JobManager::Work() {
  for (;;) {
    std::string id;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      id = queue_.front();
      queue_.pop_front();
      Entry& e = *jobs_[id];
      e.job.set_state(v1::JOB_RUNNING);
      e.job.set_attempts(e.job.attempts() + 1);  // on disk before the run can crash
      Touch(e);
    }
    Run(id);
  }
}

void JobManager::Run(const std::string& id) {
  Entry* e = nullptr;
  v1::TrainHeader h;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    e = jobs_[id].get();
    h = e->header;
  }
  const fs::path folder = fs::path(dir_) / id;
  model::TrainSettings s;
  for (const auto& f : fs::directory_iterator(folder / "data")) s.data.push_back(f.path().string());
  std::sort(s.data.begin(), s.data.end());
  if (!h.preset().empty()) s.preset = h.preset();
  if (!h.objective().empty()) s.objective = h.objective();
  if (h.steps() > 0) s.steps = h.steps();
  if (h.epochs() > 0) s.epochs = h.epochs();
  if (h.batch() > 0) s.batch = h.batch();
  if (h.learning_rate() > 0) s.learning_rate = h.learning_rate();
  if (h.seed() > 0) s.seed = h.seed();
  s.out = (folder / "model").string();
  s.resume = true;  // continues from <out>.checkpoint when an earlier run left one
  s.cancel = &e->cancel;
  auto last_persist = std::chrono::steady_clock::now();
  s.progress = [&](const model::TrainProgress& p) {
    std::lock_guard<std::mutex> lock(mutex_);
    e->job.set_step(p.step);
    e->job.set_steps(p.steps);
    e->job.set_epoch(p.epoch);
    e->job.set_epochs(p.epochs);
    e->job.set_loss(p.loss);
    e->job.set_eta_s(p.eta_s);
    ++e->revision;
    changed_.notify_all();
    // Progress reaches disk about once a second: enough for a restart to report it.
    if (std::chrono::steady_clock::now() - last_persist > std::chrono::seconds(1)) {
      last_persist = std::chrono::steady_clock::now();
      e->job.set_updated(UtcNow());
      Persist(*e);
    }
  };
  v1::JobState state = v1::JOB_FAILED;
  std::string message, version;
  try {
    if (!h.base_model().empty()) s.init = registry_.Resolve(h.base_model())->dir;
    spdlog::info("job={} state=running name={} files={} steps={}", id, h.name(), s.data.size(),
                 s.steps);
    // A run that finished training but died before publishing left a whole model: publish it
    // rather than train again.
    const bool trained_before =
        fs::exists(fs::path(s.out) / "weights.pt") && fs::exists(fs::path(s.out) / "config.json");
    model::TrainResult r;
    if (trained_before) {
      r.steps = e->job.steps();
      spdlog::info("job={} trained before a restart; publishing it", id);
    } else {
      r = model::Train(s);
    }
    if (r.cancelled) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!e->user_cancelled) {
        // Server shutdown: the job stays running on disk and resumes on the next start; a
        // graceful stop is not an attempt that failed.
        e->job.set_attempts(std::max(0, e->job.attempts() - 1));
        e->job.set_message("interrupted by a server shutdown at step " +
                           std::to_string(e->job.step()) + "; resumes on restart");
        Touch(*e);
        return;
      }
      state = v1::JOB_CANCELLED;
      message = "cancelled at step " + std::to_string(e->job.step());
      fs::remove_all(s.out + ".checkpoint");
    } else {
      // The finished model becomes a version by one rename inside the repository. The version
      // is on disk first, so a crash between the rename and the final state is recognised on
      // restart (Recover) instead of training and publishing the job twice.
      const fs::path base = fs::path(registry_.root()) / h.name();
      fs::create_directories(base);
      version = registry_.NextVersion(h.name());
      {
        std::lock_guard<std::mutex> lock(mutex_);
        e->job.set_version(version);
        Touch(*e);
      }
      fs::rename(s.out, base / version);
      state = v1::JOB_SUCCEEDED;
      message = (e->recovered.empty() ? "" : e->recovered + "; ") + "trained " +
                std::to_string(r.steps) + " steps" +
                (trained_before ? " before a server restart"
                                : "; loss " + std::to_string(r.loss_first) + " -> " +
                                      std::to_string(r.loss_last));
      if (h.make_default()) {
        registry_.SetDefault(h.name(), version);
        message += "; now the default model";
      }
    }
  } catch (const std::exception& ex) {
    message = ex.what();
    std::error_code ec;
    fs::remove_all(s.out, ec);
  }
  std::lock_guard<std::mutex> lock(mutex_);
  e->job.set_state(state);
  e->job.set_message(message);
  e->job.set_version(version);
  Touch(*e);
  spdlog::info("job={} state={} version={} message=\"{}\"", id, StateLabel(state), version,
               message);
}

}  // namespace lprnet::server
