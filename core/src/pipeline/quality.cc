#include "lprnet/pipeline/quality.h"

#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace lprnet::pipeline {
namespace {

std::string Figure(const char* what, double value, const char* op, double bound) {
  char text[160];
  std::snprintf(text, sizeof text, "%s %.3g %s %.3g", what, value, op, bound);
  return text;
}

}  // namespace

const char* VerdictName(Verdict v) {
  switch (v) {
    case Verdict::kGood:
      return "good";
    case Verdict::kUncertain:
      return "uncertain";
    case Verdict::kFailed:
      return "failed";
  }
  return "?";
}

Verdict ParseVerdict(const std::string& name) {
  for (Verdict v : {Verdict::kGood, Verdict::kUncertain, Verdict::kFailed})
    if (name == VerdictName(v)) return v;
  throw std::invalid_argument("verdict must be one of good, uncertain, failed, not '" + name + "'");
}

bool AtLeast(Verdict v, Verdict floor) { return static_cast<int>(v) <= static_cast<int>(floor); }

Verdict VerdictOf(const Quality& q, const QualitySettings& s) {
  if (!q.solved || q.inliers_after < s.failed_inliers || q.overlap < s.failed_overlap)
    return Verdict::kFailed;
  const bool good = q.inliers_after >= s.good_inliers && q.overlap >= s.good_overlap &&
                    q.inlier_rmse_m <= s.good_rmse_m && q.constraint >= s.good_constraint &&
                    q.peak >= s.good_peak &&
                    (std::isnan(q.coarse_margin) || q.coarse_margin >= s.good_margin);
  return good ? Verdict::kGood : Verdict::kUncertain;
}

void Judge(Quality& q, const QualitySettings& s) {
  if (!q.solved) {
    q.verdict = Verdict::kFailed;
    return;
  }
  std::vector<std::string> failed, doubtful;
  if (q.inliers_after < s.failed_inliers) {
    failed.push_back(Figure("inlier share", q.inliers_after, "<", s.failed_inliers));
  } else if (q.inliers_after < s.good_inliers) {
    doubtful.push_back(Figure("inlier share", q.inliers_after, "<", s.good_inliers));
  }
  if (q.overlap < s.failed_overlap) {
    failed.push_back(Figure("overlap", q.overlap, "<", s.failed_overlap));
  } else if (q.overlap < s.good_overlap) {
    doubtful.push_back(Figure("overlap", q.overlap, "<", s.good_overlap));
  }
  if (!(q.inlier_rmse_m <= s.good_rmse_m))
    doubtful.push_back(Figure("inlier RMSE (m)", q.inlier_rmse_m, ">", s.good_rmse_m));
  if (!(q.constraint >= s.good_constraint)) {
    doubtful.push_back(Figure("pose constraint", q.constraint, "<", s.good_constraint) +
                       " (weakest: " + q.weakest + ")");
  }
  if (!(q.peak >= s.good_peak))
    doubtful.push_back(Figure("peak", q.peak, "<", s.good_peak) +
                       " (the fit barely changes when the pose moves)");
  if (!std::isnan(q.coarse_margin) && q.coarse_margin < s.good_margin)
    doubtful.push_back(Figure("coarse margin", q.coarse_margin, "<", s.good_margin));
  q.verdict = VerdictOf(q, s);
  q.reasons.insert(q.reasons.end(), failed.begin(), failed.end());
  q.reasons.insert(q.reasons.end(), doubtful.begin(), doubtful.end());
}

}  // namespace lprnet::pipeline
