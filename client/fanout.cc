#include "lprnet/client/fanout.h"

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>

namespace lprnet::client {
namespace {

Eigen::Matrix4d Matrix(const google::protobuf::RepeatedField<double>& m) {
  Eigen::Matrix4d out = Eigen::Matrix4d::Identity();
  if (m.size() == 16)
    for (int i = 0; i < 16; ++i) out(i / 4, i % 4) = m[i];
  return out;
}

pipeline::Verdict VerdictOf(v1::Verdict v) {
  switch (v) {
    case v1::VERDICT_GOOD:
      return pipeline::Verdict::kGood;
    case v1::VERDICT_UNCERTAIN:
      return pipeline::Verdict::kUncertain;
    default:
      return pipeline::Verdict::kFailed;
  }
}

// What a replica's status means for the cell it was given.
enum class Outcome {
  kRefused,  // the request itself (too few points after cropping ...): the cell stays empty
  kBusy,     // the replica is at --max-concurrent: send again later
  kLost,     // the replica failed or went away: another one takes the cell
  kFatal     // credentials: no replica will do better
};

Outcome Classify(int code) {
  switch (code) {
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::FAILED_PRECONDITION:
    case grpc::StatusCode::OUT_OF_RANGE:
      return Outcome::kRefused;
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return Outcome::kBusy;
    case grpc::StatusCode::UNAUTHENTICATED:
    case grpc::StatusCode::PERMISSION_DENIED:
      return Outcome::kFatal;
    default:
      return Outcome::kLost;
  }
}

// The chain's settings for clouds the client has already unified (no CRS travels).
v1::RegisterSettings Unified(v1::RegisterSettings s) {
  s.set_force_crs(true);
  s.clear_source_crs();
  s.clear_target_crs();
  s.set_require_good(false);  // a cell's verdict is judged here, against its neighbours
  return s;
}

}  // namespace

pipeline::RegisterResult FromResponse(const v1::RegisterResponse& r) {
  pipeline::RegisterResult out;
  out.transform = Matrix(r.transform());
  out.transform_unrefined = Matrix(r.transform_unrefined());
  out.transform_learned = Matrix(r.transform_learned());
  out.transform_coarse = Matrix(r.transform_coarse());
  out.scale = r.scale();
  out.converged = r.converged();
  out.iterations = r.iterations();
  out.rmse = r.rmse();
  out.rmse_initial = r.rmse_initial();
  out.rmse_unrefined = r.rmse_unrefined();
  out.inliers = r.inliers();
  out.inliers_initial = r.inliers_initial();
  out.reprojected = r.reprojected();
  out.ms = r.ms();
  const v1::Quality& q = r.quality();
  out.quality.solved = q.solved();
  out.quality.verdict = VerdictOf(q.verdict());
  out.quality.reasons.assign(q.reasons().begin(), q.reasons().end());
  for (const auto& [name, ms] : r.stage_ms()) out.stage_ms.emplace_back(name, ms);
  return out;
}

FanOutResult RegisterPiecewiseFanOut(const cloud::PointCloud& source,
                                     const cloud::PointCloud& target, const FanOutOptions& o) {
  const std::vector<std::string>& addresses = o.connection.addresses;
  if (addresses.empty()) throw std::invalid_argument("no server address");
  const pipeline::PiecewiseSettings& ps = o.piecewise;
  const auto started = std::chrono::steady_clock::now();
  auto mark = started;
  std::vector<std::pair<std::string, double>> stages;
  const auto stage = [&](const char* name) {  // the time since the previous mark
    const auto now = std::chrono::steady_clock::now();
    stages.emplace_back(name, std::chrono::duration<double, std::milli>(now - mark).count());
    mark = now;
  };
  const auto finish = [&](pipeline::PiecewiseResult r) {
    r.stage_ms = stages;
    r.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started)
               .count();
    return r;
  };
  // The wire settings' CRS overrides act here: cells and samples travel unified, without one.
  pipeline::RegisterSettings unify = ps.global;
  if (!o.settings.source_crs().empty()) unify.unify.source_crs = o.settings.source_crs();
  if (!o.settings.target_crs().empty()) unify.unify.target_crs = o.settings.target_crs();
  unify.unify.force = unify.unify.force || o.settings.force_crs();
  const pipeline::UnifiedPair pair = pipeline::UnifyPair(source, target, unify);
  stage("unify");
  std::vector<std::unique_ptr<Client>> clients;
  for (const std::string& a : addresses) {
    ClientOptions c = o.connection;
    c.addresses = {a};
    clients.push_back(std::make_unique<Client>(c));
  }
  FanOutResult out;
  out.cells_per_server.assign(addresses.size(), 0);
  std::vector<bool> lost(addresses.size(), false);

  // The whole block on the first replica that answers.
  RegisterOptions whole_options;
  whole_options.settings = Unified(o.settings);
  // As the local piecewise solve: a surface-model block's scale from its heights.
  if (pipeline::WholeBlockSettings(pair, ps).surface_match == pipeline::SurfaceMatch::kOn)
    whole_options.settings.set_surface_match(v1::SURFACE_MATCH_ON);
  whole_options.model = o.model;
  v1::RegisterResponse whole;
  {
    const auto [gs, gt] = pipeline::GlobalClouds(pair, ps);
    std::string last = "no server tried";
    bool got = false;
    for (std::size_t i = 0; i < clients.size() && !got; ++i) {
      try {
        whole = clients[i]->Register(gs, gt, whole_options).response;
        got = true;
      } catch (const RpcError& e) {
        if (Classify(e.code) == Outcome::kRefused || Classify(e.code) == Outcome::kFatal) throw;
        last = addresses[i] + ": " + e.what();
        lost[i] = true;
        out.lost_servers.push_back(addresses[i]);
        out.lost_reasons.push_back(e.what());
      }
    }
    if (!got)
      throw RpcError(grpc::StatusCode::UNAVAILABLE,
                     "the whole-block solve failed on every server (last: " + last + ")");
  }
  stage("global");
  out.global_report_json = whole.report_json();
  pipeline::RegisterResult global = FromResponse(whole);
  if (!global.quality.solved) {
    out.result = finish(pipeline::FinishPiecewise(std::move(global), nullptr, {}, ps, pair.units));
    return out;
  }
  const pipeline::CellPlan plan = pipeline::PlanCellsOf(pair, global.transform, ps);
  stage("plan");
  const std::size_t n = plan.source_members.size();
  std::vector<pipeline::CellSolve> solves(n);
  std::deque<std::size_t> queue;
  std::size_t done = 0;
  for (std::size_t k = 0; k < n; ++k) {
    pipeline::CellSolve& cs = solves[k];
    cs.source_points = plan.source_members[k].size();
    cs.target_points = plan.target_members[k].size();
    if (cs.source_points < ps.min_cell_points || cs.target_points < ps.min_cell_points) {
      cloud::PointCloud unused_s, unused_t;
      pipeline::CellClouds(plan, pair, k, ps, &unused_s, &unused_t, &cs);  // the reason, height
      ++done;
    } else {
      queue.push_back(k);
    }
  }
  if (o.progress) o.progress(done, n);

  RegisterOptions cell_options;
  cell_options.settings = Unified(o.settings);
  cell_options.settings.set_coarse(v1::COARSE_OFF);
  cell_options.settings.set_transform(v1::TRANSFORM_KIND_RIGID);  // on top of the block's scale
  cell_options.settings.clear_icp_gates_m();
  for (double g : ps.cell.icp.max_distance_m) cell_options.settings.add_icp_gates_m(g);
  cell_options.model = o.model;

  std::mutex mu;
  std::condition_variable changed;
  std::vector<int> attempts(n, 0);
  std::size_t pending = queue.size();
  if (o.in_flight < 1 || o.in_flight > 64)
    throw std::invalid_argument("cells in flight per server must be 1..64");
  std::size_t alive = 0;
  for (bool l : lost) alive += l ? 0 : static_cast<std::size_t>(o.in_flight);
  std::string fatal;
  int fatal_code = grpc::StatusCode::UNAVAILABLE;
  const auto worker = [&](std::size_t i) {
    for (;;) {
      std::size_t k;
      {
        std::unique_lock<std::mutex> lock(mu);
        changed.wait(lock, [&] { return !queue.empty() || pending == 0 || !fatal.empty(); });
        if (pending == 0 || !fatal.empty()) return;
        k = queue.front();
        queue.pop_front();
      }
      pipeline::CellSolve cs;
      cloud::PointCloud cell_source, cell_target;
      pipeline::CellClouds(plan, pair, k, ps, &cell_source, &cell_target, &cs);
      try {
        const v1::RegisterResponse r =
            clients[i]->Register(cell_source, cell_target, cell_options).response;
        cs.ran = true;
        cs.result = FromResponse(r);
        cs.ms = r.ms();
      } catch (const RpcError& e) {
        const Outcome what = Classify(e.code);
        std::unique_lock<std::mutex> lock(mu);
        if (what == Outcome::kRefused) {
          cs.reason = e.what();
        } else if (what == Outcome::kBusy) {
          queue.push_back(k);
          lock.unlock();
          changed.notify_all();
          std::this_thread::sleep_for(std::chrono::milliseconds(200));
          continue;
        } else {
          const std::string cell =
              std::to_string(k % plan.grid.nx) + "," + std::to_string(k / plan.grid.nx);
          if (what == Outcome::kFatal) {
            fatal = addresses[i] + ": " + e.what();
            fatal_code = e.code;
          } else if (++attempts[k] >= o.max_attempts) {
            fatal = "cell " + cell + " failed " + std::to_string(attempts[k]) + " times (last on " +
                    addresses[i] + ": " + e.what() + ")";
            fatal_code = e.code;
          } else {
            queue.push_front(k);
            ++out.retries;
          }
          if (!lost[i]) {
            lost[i] = true;
            out.lost_servers.push_back(addresses[i]);
            out.lost_reasons.push_back(std::to_string(e.code) + " " + e.what());
          }
          if (--alive == 0 && fatal.empty())
            fatal = "every server failed; the last, " + addresses[i] + ": " + e.what();
          lock.unlock();
          changed.notify_all();
          return;  // this worker is given up on (the address's others go on)
        }
      }
      {
        std::lock_guard<std::mutex> lock(mu);
        solves[k] = std::move(cs);
        ++out.cells_per_server[i];
        --pending;
        ++done;
        if (o.progress) o.progress(done, n);
      }
      changed.notify_all();
    }
  };
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < clients.size(); ++i)
    for (int w = 0; w < o.in_flight && !lost[i]; ++w) threads.emplace_back(worker, i);
  for (auto& t : threads) t.join();
  if (!fatal.empty()) throw RpcError(fatal_code, fatal);
  stage("cells");
  pipeline::PiecewiseResult combined =
      pipeline::FinishPiecewise(std::move(global), &plan, solves, ps, pair.units);
  stage("combine");
  out.result = finish(std::move(combined));
  return out;
}

}  // namespace lprnet::client
