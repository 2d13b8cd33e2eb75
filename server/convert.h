// The one place where proto messages meet core settings and results.
#pragma once

#include <google/protobuf/repeated_field.h>

#include <optional>

#include <Eigen/Core>

#include "lprnet/pipeline/bench.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/pipeline/report.h"
#include "lprnet/v1/service.pb.h"

namespace lprnet::server {

/// Core settings from the request's (unset fields keep the CLI's defaults).
pipeline::RegisterSettings ToCore(const v1::RegisterSettings& settings);
/// Verdicts on the wire; VerdictFromProto reads unspecified as good and throws
/// std::invalid_argument on an unknown value.
v1::Verdict VerdictToProto(pipeline::Verdict verdict);
pipeline::Verdict VerdictFromProto(v1::Verdict verdict);
void ToProto(const pipeline::Quality& quality, v1::Quality* out);
/// The response, report_json included.
void ToProto(const pipeline::RegisterResult& result, v1::RegisterResponse* response);
/// Evaluate's answer for a transform / ground truth, report_json included.
void ToProto(const pipeline::PairMetrics& metrics, v1::EvaluateResponse* response);
/// Evaluate's answer for a benchmark: one row per method, report_json included.
void ToProto(const pipeline::BenchResult& bench, v1::EvaluateResponse* response);
/// 16 row-major doubles; empty gives nullopt; another length or a non-finite value throws
/// std::invalid_argument naming `what`.
std::optional<Eigen::Matrix4d> MatrixFromProto(const google::protobuf::RepeatedField<double>& m,
                                               const char* what);
void MatrixToProto(const Eigen::Matrix4d& m, google::protobuf::RepeatedField<double>* out);

}  // namespace lprnet::server
