// Piecewise registration spread over several lprnet-server replicas (issue 13): the client
// unifies and plans the block as `lprnet register --piecewise` does, has one replica solve the
// whole block, sends the cells to all replicas at once (a cell whose replica fails or dies goes
// to another), and combines them into the same field.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "lprnet/client/client.h"
#include "lprnet/pipeline/piecewise.h"

namespace lprnet::client {

struct FanOutOptions {
  ClientOptions connection;  ///< connection.addresses: the replicas, one worker each.
  /// The chain's settings; its CRS overrides and force_crs unify the pair here (with
  /// piecewise.global.unify), and the replicas get clouds already unified.
  v1::RegisterSettings settings;
  std::string model;
  /// The plan: cell size, margin, cell points, whole-block voxel, disagreement bound. Its
  /// `global.unify` unifies the pair here; the chain settings themselves come from `settings`.
  pipeline::PiecewiseSettings piecewise;
  int max_attempts = 3;  ///< Tries per cell (on different replicas when there are several).
  /// Cells in flight per address: a `dns:///` name of a headless Service balances its calls
  /// over the Service's pods, so one such address with as many cells in flight as pods spreads
  /// the block (a worker whose call fails is given up; the others go on).
  int in_flight = 1;
  /// Cells done so far (solved or refused) of all, after each.
  std::function<void(std::size_t done, std::size_t total)> progress;
};

/// What the fan-out did beside the result.
struct FanOutResult {
  pipeline::PiecewiseResult result;
  std::string global_report_json;             ///< The replica's report of the whole-block solve.
  std::vector<std::size_t> cells_per_server;  ///< Cells each address solved or refused.
  std::vector<std::string> lost_servers;      ///< Addresses a call failed on (failed or died),
  std::vector<std::string> lost_reasons;      ///< each with its failing call's status.
  std::size_t retries = 0;                    ///< Cells sent again after a replica failed.
};

/// Runs the piecewise registration on the replicas. Throws RpcError when the whole-block solve
/// fails everywhere or a cell cannot be solved on any replica (nothing is half-written).
FanOutResult RegisterPiecewiseFanOut(const cloud::PointCloud& source,
                                     const cloud::PointCloud& target, const FanOutOptions& options);

/// The chain's result as a replica reported it (transforms, figures, verdict).
pipeline::RegisterResult FromResponse(const v1::RegisterResponse& response);

}  // namespace lprnet::client
