#include "lprnet/client/client.h"

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <fstream>
#include <sstream>

#include "grpc/health/v1/health.grpc.pb.h"
#include "lprnet/v1/service.grpc.pb.h"
#include "lprnet/wire/wire.h"

namespace lprnet::client {
namespace {

void Check(const grpc::Status& status) {
  if (!status.ok()) throw RpcError(status.error_code(), status.error_message());
}

void MatrixToProto(const Eigen::Matrix4d& m, google::protobuf::RepeatedField<double>* out) {
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) out->Add(m(r, c));
}

}  // namespace

RpcError::RpcError(int c, const std::string& message) : std::runtime_error(message), code(c) {}

std::vector<std::string> SplitAddresses(const std::string& list) {
  std::vector<std::string> out;
  std::stringstream s(list);
  for (std::string a; std::getline(s, a, ',');) {
    if (!a.empty()) out.push_back(a);
  }
  return out;
}

// One channel per address, picked in turn: client-side round robin that works for any
// mixture of names and literals (a "dns:///" target also balances over its records).
struct Client::Impl {
  ClientOptions options;
  std::vector<std::shared_ptr<grpc::Channel>> channels;
  std::atomic<std::size_t> next{0};

  std::shared_ptr<grpc::Channel> Pick() { return channels[next++ % channels.size()]; }
  void Prepare(grpc::ClientContext& context, std::chrono::milliseconds timeout) const {
    context.set_deadline(std::chrono::system_clock::now() + timeout);
    if (!options.token.empty()) context.AddMetadata("authorization", "Bearer " + options.token);
  }
  void Prepare(grpc::ClientContext& context) const { Prepare(context, options.timeout); }
};

Client::Client(const ClientOptions& options) : impl_(std::make_unique<Impl>()) {
  impl_->options = options;
  if (options.addresses.empty()) throw std::invalid_argument("no server address");
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  if (options.tls_ca.empty() && options.tls_cert.empty()) {
    credentials = grpc::InsecureChannelCredentials();
  } else {
    grpc::SslCredentialsOptions ssl;
    if (!options.tls_ca.empty()) ssl.pem_root_certs = wire::ReadTextFile(options.tls_ca);
    if (!options.tls_cert.empty()) {
      ssl.pem_cert_chain = wire::ReadTextFile(options.tls_cert);
      ssl.pem_private_key = wire::ReadTextFile(options.tls_key);
    }
    credentials = grpc::SslCredentials(ssl);
  }
  grpc::ChannelArguments args;
  args.SetLoadBalancingPolicyName("round_robin");
  args.SetMaxReceiveMessageSize(8 << 20);
  for (const auto& a : options.addresses)
    impl_->channels.push_back(grpc::CreateCustomChannel(a, credentials, args));
}

Client::Client(const std::string& address)
    : Client(ClientOptions{SplitAddresses(address), "", "", "", "", std::chrono::minutes(10)}) {}

Client::~Client() = default;

HealthResult Client::Health(const std::string& service, std::chrono::milliseconds timeout) {
  grpc::ClientContext context;
  impl_->Prepare(context, timeout);
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status =
      grpc::health::v1::Health::NewStub(impl_->Pick())->Check(&context, request, &response);
  if (!status.ok()) return {false, status.error_message()};
  return {response.status() == grpc::health::v1::HealthCheckResponse::SERVING,
          grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status())};
}

namespace {

// Header, then both clouds' chunks; any stream type with Write and WritesDone.
template <typename Request, typename Header, typename Writer>
bool SendPair(Writer& writer, const Header& header, const cloud::PointCloud& source,
              const cloud::PointCloud& target) {
  Request request;
  *request.mutable_header() = header;
  if (!writer.Write(request)) return false;
  for (const auto& [c, role] :
       {std::pair{&source, v1::ROLE_SOURCE}, std::pair{&target, v1::ROLE_TARGET}}) {
    const bool ok = wire::EncodeCloud(*c, role, 0, [&](v1::PointChunk& chunk) {
      request.mutable_chunk()->Swap(&chunk);  // no copy of the payload
      return writer.Write(request);
    });
    if (!ok) return false;
  }
  return writer.WritesDone();
}

}  // namespace

RegisterOutcome Client::Register(const cloud::PointCloud& source, const cloud::PointCloud& target,
                                 const RegisterOptions& options) {
  v1::RegisterHeader header;
  *header.mutable_settings() = options.settings;
  header.set_model(options.model);
  *header.mutable_source() = wire::MakeHeader(source, v1::ROLE_SOURCE, "source");
  *header.mutable_target() = wire::MakeHeader(target, v1::ROLE_TARGET, "target");
  auto stub = v1::Registration::NewStub(impl_->Pick());
  grpc::ClientContext context;
  impl_->Prepare(context);
  RegisterOutcome out;
  if (!options.fused) {
    auto writer = stub->Register(&context, &out.response);
    SendPair<v1::RegisterRequest>(*writer, header, source, target);
    Check(writer->Finish());
    return out;
  }
  auto stream = stub->RegisterFused(&context);
  SendPair<v1::RegisterRequest>(*stream, header, source, target);
  v1::RegisterReply reply;
  wire::CloudAssembler assembler;
  bool have_header = false;
  std::string error;
  while (stream->Read(&reply)) {
    if (reply.has_result()) {
      out.response = reply.result();
    } else if (reply.has_fused_header()) {
      assembler = wire::CloudAssembler(reply.fused_header(), ~std::size_t{0});
      have_header = true;
    } else if (reply.has_fused_chunk() && have_header && error.empty()) {
      error = assembler.Add(reply.fused_chunk());
    }
  }
  Check(stream->Finish());
  if (error.empty() && have_header) error = assembler.Finish();
  // Below settings.accept the server withholds the fused cloud (the result says why).
  if (!have_header) return out;
  if (!error.empty()) throw RpcError(grpc::StatusCode::DATA_LOSS, error);
  out.fused = assembler.Take();
  out.fused_received = true;
  return out;
}

v1::EvaluateResponse Client::Evaluate(const cloud::PointCloud& source,
                                      const cloud::PointCloud& target,
                                      const std::optional<Eigen::Matrix4d>& transform,
                                      const std::optional<Eigen::Matrix4d>& ground_truth) {
  v1::EvaluateHeader header;
  if (transform) MatrixToProto(*transform, header.mutable_transform());
  if (ground_truth) MatrixToProto(*ground_truth, header.mutable_ground_truth());
  *header.mutable_source() = wire::MakeHeader(source, v1::ROLE_SOURCE, "source");
  *header.mutable_target() = wire::MakeHeader(target, v1::ROLE_TARGET, "target");
  grpc::ClientContext context;
  impl_->Prepare(context);
  v1::EvaluateResponse response;
  auto writer = v1::Registration::NewStub(impl_->Pick())->Evaluate(&context, &response);
  SendPair<v1::EvaluateRequest>(*writer, header, source, target);
  Check(writer->Finish());
  return response;
}

v1::EvaluateResponse Client::Benchmark(const v1::BenchmarkRequest& request) {
  v1::EvaluateRequest message;
  *message.mutable_header()->mutable_benchmark() = request;
  grpc::ClientContext context;
  impl_->Prepare(context);
  v1::EvaluateResponse response;
  auto writer = v1::Registration::NewStub(impl_->Pick())->Evaluate(&context, &response);
  writer->Write(message);
  writer->WritesDone();
  Check(writer->Finish());
  return response;
}

v1::Job Client::Train(const std::vector<cloud::PointCloud>& clouds, v1::TrainHeader header,
                      const UploadProgress& progress) {
  header.clear_clouds();
  uint64_t total = 0, sent = 0;
  for (std::size_t i = 0; i < clouds.size(); ++i) {
    *header.add_clouds() =
        wire::MakeHeader(clouds[i], v1::ROLE_TRAINING, "cloud " + std::to_string(i));
    total += clouds[i].size();
  }
  grpc::ClientContext context;
  impl_->Prepare(context);
  v1::Job job;
  auto writer = v1::Training::NewStub(impl_->Pick())->Train(&context, &job);
  v1::TrainRequest request;
  *request.mutable_header() = header;
  bool ok = writer->Write(request);
  for (std::size_t i = 0; ok && i < clouds.size(); ++i) {
    ok = wire::EncodeCloud(clouds[i], v1::ROLE_TRAINING, static_cast<uint32_t>(i),
                           [&](v1::PointChunk& chunk) {
                             request.mutable_chunk()->Swap(&chunk);
                             sent += request.chunk().xyz().size() / 12;
                             if (progress) progress(sent, total);
                             return writer->Write(request);
                           });
  }
  if (ok) writer->WritesDone();
  Check(writer->Finish());
  return job;
}

v1::Job Client::GetJob(const std::string& id) {
  grpc::ClientContext context;
  impl_->Prepare(context);
  v1::JobRef ref;
  ref.set_id(id);
  v1::Job job;
  Check(v1::Training::NewStub(impl_->Pick())->GetJob(&context, ref, &job));
  return job;
}

v1::Job Client::WatchJob(const std::string& id, const JobProgress& progress) {
  grpc::ClientContext context;
  impl_->Prepare(context, std::chrono::hours(72));  // training may run for days
  v1::JobRef ref;
  ref.set_id(id);
  auto reader = v1::Training::NewStub(impl_->Pick())->WatchJob(&context, ref);
  v1::Job job;
  v1::Job last;
  while (reader->Read(&job)) {
    last = job;
    if (progress) progress(job);
  }
  Check(reader->Finish());
  return last;
}

v1::Job Client::CancelJob(const std::string& id) {
  grpc::ClientContext context;
  impl_->Prepare(context);
  v1::JobRef ref;
  ref.set_id(id);
  v1::Job job;
  Check(v1::Training::NewStub(impl_->Pick())->CancelJob(&context, ref, &job));
  return job;
}

std::vector<v1::Job> Client::ListJobs() {
  grpc::ClientContext context;
  impl_->Prepare(context);
  v1::ListJobsResponse response;
  Check(v1::Training::NewStub(impl_->Pick())->ListJobs(&context, {}, &response));
  return {response.jobs().begin(), response.jobs().end()};
}

std::vector<v1::ModelInfo> Client::ListModels() {
  grpc::ClientContext context;
  impl_->Prepare(context);
  v1::ListModelsResponse response;
  Check(v1::Models::NewStub(impl_->Pick())->ListModels(&context, {}, &response));
  return {response.models().begin(), response.models().end()};
}

v1::ModelInfo Client::SetDefaultModel(const std::string& name, const std::string& version) {
  grpc::ClientContext context;
  impl_->Prepare(context);
  v1::ModelRef ref;
  ref.set_name(name);
  ref.set_version(version);
  v1::ModelInfo info;
  Check(v1::Models::NewStub(impl_->Pick())->SetDefaultModel(&context, ref, &info));
  return info;
}

}  // namespace lprnet::client
