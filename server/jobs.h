// Asynchronous training jobs: one bounded worker, state and checkpoints on disk under
// <model root>/.jobs/<id>/, so a restart resumes a running job from its last checkpoint (or
// reports it failed with the reason) instead of losing it.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "lprnet/v1/service.pb.h"
#include "metrics.h"
#include "model_registry.h"

namespace lprnet::server {

/// Thrown when the queue is full.
struct QueueFull : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class JobManager {
 public:
  /// max_jobs bounds queued + running jobs; the worker starts at once and picks up jobs left
  /// queued or running by an earlier server. Throws std::runtime_error when another server
  /// already trains on this repository (the job store is locked).
  JobManager(ModelRegistry& registry, Metrics& metrics, std::size_t max_jobs);
  /// Stops the worker; a running job is checkpointed and stays "running" on disk.
  ~JobManager();
  /// A fresh job folder for an upload (data/ inside it); the caller fills it, then Submit()s
  /// or Discard()s it. Throws QueueFull when no slot is free.
  std::string Reserve();
  void Discard(const std::string& id);
  /// Queues a reserved job; header's clouds are already in <folder>/data.
  v1::Job Submit(const std::string& id, const v1::TrainHeader& header, uint64_t points);
  std::optional<v1::Job> Get(const std::string& id) const;
  /// Cancels a queued or running job (a finished one is returned unchanged).
  std::optional<v1::Job> Cancel(const std::string& id);
  std::vector<v1::Job> List() const;
  /// Waits until the job's revision passes `revision` or the timeout; returns the job then.
  std::optional<v1::Job> WaitChange(const std::string& id, uint64_t& revision,
                                    std::chrono::milliseconds timeout) const;
  std::string Folder(const std::string& id) const;
  static bool Finished(v1::JobState state);

 private:
  struct Entry {
    v1::Job job;
    v1::TrainHeader header;
    uint64_t revision = 0;
    std::atomic<bool> cancel{false};
    bool user_cancelled = false;
    std::string recovered;  // how a restart found it, kept for the final message
  };
  void Recover();
  void Work();
  void Run(const std::string& id);
  void Persist(const Entry& e) const;  // caller holds mutex_
  void Touch(Entry& e);                // caller holds mutex_
  void UpdateGauges();                 // caller holds mutex_

  ModelRegistry& registry_;
  Metrics& metrics_;
  std::size_t max_jobs_;
  std::string dir_;
  int lock_fd_ = -1;  // flock on <dir>/.lock: one trainer per repository
  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  std::map<std::string, std::unique_ptr<Entry>> jobs_;
  std::deque<std::string> queue_;
  std::size_t reserved_ = 0;
  bool stopping_ = false;
  std::thread worker_;
};

}  // namespace lprnet::server
