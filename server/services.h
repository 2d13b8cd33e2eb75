// The gRPC services (one implementation file each), over the shared server state.
#pragma once

#include "lprnet/v1/service.grpc.pb.h"
#include "service_common.h"

namespace lprnet::server {

class RegistrationService final : public v1::Registration::Service {
 public:
  explicit RegistrationService(Shared& shared) : shared_(shared) {}
  grpc::Status Register(grpc::ServerContext* context,
                        grpc::ServerReader<v1::RegisterRequest>* reader,
                        v1::RegisterResponse* response) override;
  grpc::Status RegisterFused(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::RegisterReply, v1::RegisterRequest>* stream) override;
  grpc::Status Evaluate(grpc::ServerContext* context,
                        grpc::ServerReader<v1::EvaluateRequest>* reader,
                        v1::EvaluateResponse* response) override;

 private:
  Shared& shared_;
};

class TrainingService final : public v1::Training::Service {
 public:
  explicit TrainingService(Shared& shared) : shared_(shared) {}
  grpc::Status Train(grpc::ServerContext* context, grpc::ServerReader<v1::TrainRequest>* reader,
                     v1::Job* job) override;
  grpc::Status GetJob(grpc::ServerContext* context, const v1::JobRef* ref, v1::Job* job) override;
  grpc::Status WatchJob(grpc::ServerContext* context, const v1::JobRef* ref,
                        grpc::ServerWriter<v1::Job>* writer) override;
  grpc::Status CancelJob(grpc::ServerContext* context, const v1::JobRef* ref,
                         v1::Job* job) override;
  grpc::Status ListJobs(grpc::ServerContext* context, const v1::ListJobsRequest* request,
                        v1::ListJobsResponse* response) override;

 private:
  Shared& shared_;
};

class ModelsService final : public v1::Models::Service {
 public:
  explicit ModelsService(Shared& shared) : shared_(shared) {}
  grpc::Status ListModels(grpc::ServerContext* context, const v1::ListModelsRequest* request,
                          v1::ListModelsResponse* response) override;
  grpc::Status GetModel(grpc::ServerContext* context, const v1::ModelRef* ref,
                        v1::ModelInfo* info) override;
  grpc::Status SetDefaultModel(grpc::ServerContext* context, const v1::ModelRef* ref,
                               v1::ModelInfo* info) override;

 private:
  Shared& shared_;
};

}  // namespace lprnet::server
