// The service in-process on 127.0.0.1 port 0: results equal the core's, every bad input gets
// its code, auth / TLS, limits, cancellation, the training job lifecycle across a restart and
// a hot swap under load.
#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "lprnet/client/client.h"
#include "lprnet/cloud/transform.h"
#include "lprnet/eval/metrics.h"
#include "lprnet/io/formats.h"
#include "lprnet/model/model.h"
#include "lprnet/pipeline/register.h"
#include "lprnet/sim/scene.h"
#include "lprnet/v1/service.grpc.pb.h"
#include "lprnet/wire/wire.h"
#include "server.h"
#include "service_common.h"
#include "test_util.h"

namespace lprnet::server {
namespace {

namespace fs = std::filesystem;
using lprnet::testing::TempDir;

const sim::Scene& SmallScene() {
  static const sim::Scene scene = [] {
    sim::SceneSettings s;
    s.seed = 3;
    s.size_m = 60;
    return sim::MakeScene(s);
  }();
  return scene;
}

ServerOptions Options(const TempDir& dir) {
  ServerOptions o;
  o.listen = "127.0.0.1:0";
  o.embedded_model = LPRNET_DEFAULT_MODEL;
  o.model_root = (dir.path() / "models").string();
  return o;
}

// The embedded model as the registry names it: <name>/<version> of its folder.
std::string EmbeddedName() {
  const fs::path dir(LPRNET_DEFAULT_MODEL);
  return dir.parent_path().filename().string() + "/" + dir.filename().string();
}

std::string Address(const Server& s) { return "127.0.0.1:" + std::to_string(s.port()); }

// What the server sees of a cloud: float32 offsets from per-chunk origins.
cloud::PointCloud OverTheWire(const cloud::PointCloud& c) {
  wire::CloudAssembler a(wire::MakeHeader(c, v1::ROLE_SOURCE, "x"), ~std::size_t{0});
  wire::EncodeCloud(c, v1::ROLE_SOURCE, 0, [&](v1::PointChunk& chunk) {
    EXPECT_EQ(a.Add(chunk), "");
    return true;
  });
  return a.Take();
}

// Sends raw messages on Register and returns the status.
grpc::Status RawRegister(const std::string& address, const std::vector<v1::RegisterRequest>& msgs,
                         const std::string& token = "") {
  auto stub =
      v1::Registration::NewStub(grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  v1::RegisterResponse response;
  auto writer = stub->Register(&context, &response);
  for (const auto& m : msgs) {
    if (!writer->Write(m)) break;
  }
  writer->WritesDone();
  return writer->Finish();
}

v1::RegisterRequest HeaderMessage(const cloud::PointCloud& source, const cloud::PointCloud& target,
                                  const std::string& model = "") {
  v1::RegisterRequest r;
  *r.mutable_header()->mutable_source() = wire::MakeHeader(source, v1::ROLE_SOURCE, "s");
  *r.mutable_header()->mutable_target() = wire::MakeHeader(target, v1::ROLE_TARGET, "t");
  r.mutable_header()->set_model(model);
  return r;
}

std::vector<v1::RegisterRequest> ChunkMessages(const cloud::PointCloud& c, v1::Role role) {
  std::vector<v1::RegisterRequest> out;
  wire::EncodeCloud(c, role, 0, [&](v1::PointChunk& chunk) {
    out.emplace_back();
    *out.back().mutable_chunk() = chunk;
    return true;
  });
  return out;
}

std::vector<v1::RegisterRequest> Concat(std::vector<std::vector<v1::RegisterRequest>> parts) {
  std::vector<v1::RegisterRequest> out;
  for (auto& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}

TEST(Service, RegisterEqualsTheInProcessCoreAndFusesEveryPoint) {
  TempDir dir;
  Server server(Options(dir));
  client::Client c(Address(server));
  ASSERT_TRUE(c.Health("lprnet.v1.Registration").serving);
  const auto& scene = SmallScene();
  client::RegisterOptions ro;
  ro.fused = true;
  const auto remote = c.Register(scene.photo, scene.lidar, ro);

  const pipeline::RegisterSettings defaults;
  const auto local =
      pipeline::Register(OverTheWire(scene.photo), OverTheWire(scene.lidar), defaults);
  ASSERT_EQ(remote.response.transform_size(), 16);
  for (int i = 0; i < 16; ++i)
    EXPECT_NEAR(remote.response.transform(i), local.transform(i / 4, i % 4), 1e-6) << i;
  EXPECT_NEAR(remote.response.rmse(), local.rmse, 1e-9);
  EXPECT_EQ(remote.response.model(), "");  // the classical chain uses no model
  EXPECT_EQ(remote.response.method(), v1::METHOD_LPRNET);
  EXPECT_EQ(remote.response.converged(), local.converged);
  EXPECT_EQ(remote.response.iterations(), local.iterations);
  EXPECT_NEAR(remote.response.inliers(), local.inliers, 1e-12);
  // Naming another model changes nothing in a classical registration.
  client::RegisterOptions other = ro;
  other.model = "pointnetlk";
  const auto again = c.Register(scene.photo, scene.lidar, other);
  for (int i = 0; i < 16; ++i) EXPECT_EQ(again.response.transform(i), remote.response.transform(i));
  // The report is the CLI's JSON: the same keys, the same transform.
  const auto j = nlohmann::json::parse(remote.response.report_json());
  for (const char* key : {"transform", "converged", "iterations", "rmse", "ms", "tiles"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_NEAR(j["transform"][0][3].get<double>(), local.transform(0, 3), 1e-6);
  EXPECT_EQ(remote.response.quality().verdict(), v1::VERDICT_GOOD);
  EXPECT_NEAR(remote.response.quality().inliers_after(), local.quality.inliers_after, 1e-12);
  EXPECT_EQ(j["quality"]["verdict"], "good");
  ASSERT_TRUE(remote.fused_received);
  EXPECT_EQ(remote.fused.size(), scene.photo.size() + scene.lidar.size());
  EXPECT_EQ(remote.fused.crs.epsg, scene.lidar.crs.epsg);
  // Georeferenced coordinates survive the float32 wire to well under a millimetre.
  const auto back = OverTheWire(scene.lidar);
  double worst = 0;
  for (std::size_t i = 0; i < back.size(); ++i)
    worst = std::max(worst, (back.xyz[i] - scene.lidar.xyz[i]).cwiseAbs().maxCoeff());
  EXPECT_LT(worst, 1e-4);
  // The scene's photogrammetry has no LiDAR signature: its heights were matched, on both sides.
  EXPECT_TRUE(local.surface_matched);
  EXPECT_EQ(remote.response.surface_matched(), local.surface_matched);
  EXPECT_EQ(j["surface_matched"], true);
}

// The returns per point travel (they tell LiDAR from a surface model), and a LiDAR source's
// heights are not matched against the target's DSM unless asked.
TEST(Service, ReturnsTravelAndALidarSourceIsNotSurfaceMatched) {
  cloud::PointCloud c = SmallScene().lidar;
  c.number_of_returns.assign(c.size(), 1);
  for (std::size_t i = 0; i < c.size(); i += 3) c.number_of_returns[i] = 2;
  EXPECT_EQ(OverTheWire(c).number_of_returns, c.number_of_returns);
  TempDir dir;
  Server server(Options(dir));
  client::Client cl(Address(server));
  cloud::PointCloud source = SmallScene().photo;
  source.number_of_returns.assign(source.size(), 2);
  EXPECT_FALSE(cl.Register(source, SmallScene().lidar, {}).response.surface_matched());
  client::RegisterOptions on;
  on.settings.set_surface_match(v1::SURFACE_MATCH_ON);
  EXPECT_TRUE(cl.Register(source, SmallScene().lidar, on).response.surface_matched());
  // The transform kind travels (issue 13): rigid answers scale 1 exactly, similarity solves one.
  EXPECT_EQ(cl.Register(source, SmallScene().lidar, {}).response.scale(), 1.0);
  client::RegisterOptions similar;
  similar.settings.set_transform(v1::TRANSFORM_KIND_SIMILARITY);
  const auto scaled = cl.Register(source, SmallScene().lidar, similar).response;
  EXPECT_NE(scaled.scale(), 1.0);
  EXPECT_NEAR(scaled.scale(), 1.0, 0.01);
}

// Whether the learned solve sees the ground, and the target's upper surface, travels: its tiles
// hold fewer points without either.
TEST(Service, TheLearnedSolvesGroundSwitchTravels) {
  TempDir dir;
  Server server(Options(dir));
  client::Client cl(Address(server));
  auto tile_points = [&](bool with_ground, double upper_surface_m = 0) {
    client::RegisterOptions o;
    o.settings.set_learned(true);
    o.settings.set_refine(false);
    o.settings.set_learned_target_surface_m(upper_surface_m);
    if (!with_ground) o.settings.set_learned_with_ground(false);
    const auto r = cl.Register(SmallScene().photo, SmallScene().lidar, o).response;
    uint64_t n = 0;
    for (const auto& t : r.tiles()) n += t.target_points();
    return n;
  };
  const uint64_t with = tile_points(true), without = tile_points(false);
  EXPECT_GT(without, 0u);
  EXPECT_GT(with, without);
  // The photogrammetric source is compared with the target's upper surface when asked.
  EXPECT_LT(tile_points(true, 0.5), with);
  client::RegisterOptions bad;
  bad.settings.set_learned_target_surface_m(0.01);
  try {
    cl.Register(SmallScene().photo, SmallScene().lidar, bad);
    ADD_FAILURE() << "a 1 cm upper-surface cell was accepted";
  } catch (const client::RpcError& e) {
    EXPECT_EQ(e.code, grpc::StatusCode::INVALID_ARGUMENT) << e.what();
    EXPECT_NE(std::string(e.what()).find("learned_target_surface_m"), std::string::npos);
  }
}

// COARSE_FALLBACK travels: from a start beyond the learned solve's reach the learned chain's
// result is not good, so the coarse search runs too and the response says so; the same
// request with COARSE_OFF does not search.
TEST(Service, TheCoarseFallbackTravels) {
  TempDir dir;
  Server server(Options(dir));
  client::Client cl(Address(server));
  const sim::Scene& scene = SmallScene();
  cloud::PointCloud far = scene.photo;
  const Eigen::Matrix4d push = cloud::RigidAboutPivot(
      Eigen::Vector3d(0, 0, 1), 40 * M_PI / 180, cloud::Centroid(far), Eigen::Vector3d(6, -4, 0));
  cloud::TransformInPlace(far, push);
  const Eigen::Matrix4d truth = scene.gt * push.inverse();
  auto reg = [&](v1::CoarseMode mode) {
    client::RegisterOptions o;
    o.settings.set_learned(true);
    o.settings.set_coarse(mode);
    return cl.Register(far, scene.lidar, o).response;
  };
  const v1::RegisterResponse off = reg(v1::COARSE_OFF);
  EXPECT_FALSE(off.coarse_searched());
  ASSERT_NE(off.quality().verdict(), v1::VERDICT_GOOD);
  const v1::RegisterResponse fallback = reg(v1::COARSE_FALLBACK);
  EXPECT_TRUE(fallback.coarse_searched());
  EXPECT_EQ(fallback.quality().verdict(), v1::VERDICT_GOOD);
  EXPECT_TRUE(nlohmann::json::parse(fallback.report_json())["coarse_searched"].get<bool>());
  Eigen::Matrix4d t;
  for (int k = 0; k < 16; ++k) t(k / 4, k % 4) = fallback.transform(k);
  EXPECT_LT(eval::RotationErrorDeg(t, truth), 0.5);
  EXPECT_LT(eval::TranslationErrorM(t, truth, cloud::Centroid(far)), 0.2);
}

// A valid request is answered OK whatever its verdict, unless the client asks for good only;
// a fused cloud is streamed back only for the verdict the client accepts.
TEST(Service, AFailedVerdictIsAnAnswerUnlessGoodIsRequired) {
  TempDir dir;
  Server server(Options(dir));
  client::Client c(Address(server));
  const auto oregon = io::ReadCloud(lprnet::testing::DataFile("lidar/autzen_trim.las"));
  const auto indiana = io::ReadCloud(lprnet::testing::DataFile("cross_source/pc.las"));
  client::RegisterOptions ro;
  ro.fused = true;
  const auto out = c.Register(oregon, indiana, ro);
  EXPECT_EQ(out.response.quality().verdict(), v1::VERDICT_FAILED);
  EXPECT_FALSE(out.response.quality().solved());
  EXPECT_EQ(out.response.transform_size(), 0);  // nothing solved: no transform
  ASSERT_GT(out.response.quality().reasons_size(), 0);
  EXPECT_NE(out.response.quality().reasons(0).find("EPSG:32616"), std::string::npos);
  EXPECT_FALSE(out.fused_received);
  ro.fused = false;
  ro.settings.set_require_good(true);
  try {
    c.Register(oregon, indiana, ro);
    ADD_FAILURE() << "require_good accepted a failed verdict";
  } catch (const client::RpcError& e) {
    EXPECT_EQ(e.code, grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_NE(std::string(e.what()).find("footprints do not overlap"), std::string::npos)
        << e.what();
  }
  ro.settings.set_require_good(false);
  ro.settings.set_accept(static_cast<v1::Verdict>(9));
  EXPECT_THROW(c.Register(oregon, indiana, ro), client::RpcError);
}

TEST(Service, EveryBadInputGetsInvalidArgumentWithItsReason) {
  TempDir dir;
  ServerOptions o = Options(dir);
  o.max_points = 200000;
  Server server(o);
  const std::string a = Address(server);
  const auto& scene = SmallScene();
  const auto header = HeaderMessage(scene.photo, scene.lidar);
  const auto source = ChunkMessages(scene.photo, v1::ROLE_SOURCE);
  const auto target = ChunkMessages(scene.lidar, v1::ROLE_TARGET);

  auto expect = [&](const std::vector<v1::RegisterRequest>& msgs, const std::string& words) {
    const grpc::Status s = RawRegister(a, msgs);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << words << ": " << s.error_message();
    EXPECT_NE(s.error_message().find(words), std::string::npos) << s.error_message();
  };
  expect({}, "ended before a header");
  expect({source[0]}, "first message must be the header");
  {
    auto bad = source[0];
    bad.mutable_chunk()->set_role(static_cast<v1::Role>(7));
    expect({header, bad}, "unknown role");
  }
  {
    auto skipped = target[0];
    skipped.mutable_chunk()->set_sequence(1);
    expect(Concat({{header}, {skipped}}), "out of order");
  }
  expect(Concat({{header}, {target[0], target[0]}}), "duplicate");
  {
    auto nan = source[0];
    float value = std::numeric_limits<float>::quiet_NaN();
    nan.mutable_chunk()->mutable_xyz()->replace(12 * 5, 4, reinterpret_cast<char*>(&value), 4);
    expect({header, nan}, "NaN");
  }
  {
    cloud::PointCloud few;
    few.crs = scene.photo.crs;
    few.xyz.assign(scene.photo.xyz.begin(), scene.photo.xyz.begin() + 20);
    expect(Concat({{HeaderMessage(few, scene.lidar)}, ChunkMessages(few, v1::ROLE_SOURCE), target}),
           "registration needs at least 32");
  }
  expect(Concat({{HeaderMessage(scene.photo, scene.lidar, "nosuch")}, source, target}),
         "unknown model 'nosuch'");
  for (const auto& [gates, words] : std::vector<std::pair<std::vector<double>, std::string>>{
           {{2, 1, 0.001}, "each gate must be 0.01..100 m"},
           {{1, 2}, "gates run coarse to fine"},
           {std::vector<double>(13, 1.0), "at most 12 gates"}}) {
    auto h = header;
    for (double g : gates) h.mutable_header()->mutable_settings()->add_icp_gates_m(g);
    expect(Concat({{h}, source, target}), words);
  }
  {
    cloud::PointCloud no_crs = scene.photo;
    no_crs.crs = {};
    expect(
        Concat(
            {{HeaderMessage(no_crs, scene.lidar)}, ChunkMessages(no_crs, v1::ROLE_SOURCE), target}),
        "force_crs");
  }
  {
    auto metric = header;
    metric.mutable_header()->mutable_settings()->set_icp_metric(static_cast<v1::IcpMetric>(7));
    expect(Concat({{metric}, source, target}), "unknown icp_metric 7");
  }
  {
    auto tiles = header;
    tiles.mutable_header()->mutable_settings()->set_tile_size_m(0.02);
    expect(Concat({{tiles}, source, target}), "tile_size_m must be 0 (60 m) or 10..1000 m");
    auto surface = header;
    surface.mutable_header()->mutable_settings()->set_target_surface_m(-1);
    expect(Concat({{surface}, source, target}), "target_surface_m must be 0 (off) or 0.1..10 m");
    auto accept = header;
    accept.mutable_header()->mutable_settings()->set_accept(static_cast<v1::Verdict>(9));
    expect(Concat({{accept}, source, target}), "accept must be a Verdict");
    auto units = HeaderMessage(scene.photo, scene.lidar);
    units.mutable_header()->mutable_source()->set_linear_unit_m(
        std::numeric_limits<double>::infinity());
    expect(Concat({{units}, source, target}), "linear_unit_m must be 0 or 0.001..1000");
  }
  // One absurd point used to crash the server (a raster side overflowing in the coarse search,
  // PCL's NaN assertion): now refused, naming the point, whatever the chain.
  for (double x : {1e4, 1e11, 1e13, 1e308}) {
    cloud::PointCloud far = scene.photo;
    far.xyz[3].x() += x;
    auto h = HeaderMessage(far, scene.lidar);
    if (x > 1e300) {
      h.mutable_header()->mutable_settings()->set_method(v1::METHOD_ICP);
      h.mutable_header()->mutable_settings()->set_coarse(v1::COARSE_OFF);
      h.mutable_header()->mutable_settings()->set_remove_ground(false);
    }
    expect(Concat({{h}, ChunkMessages(far, v1::ROLE_SOURCE), target}),
           x < 1e5     ? "too large an area for the coarse search"
           : x < 1e300 ? "source cloud's point 3"
                       : "NaN or infinite coordinate");  // float32 offsets on the wire
  }
  expect(Concat({{header}, source}), "ended after 0 of the");  // target never sent
  expect(Concat({{header}, {header}}), "second header");
  {
    cloud::PointCloud big = scene.lidar;
    while (big.size() <= o.max_points) big.Append(scene.lidar);
    expect(Concat({{HeaderMessage(scene.photo, big)}, ChunkMessages(big, v1::ROLE_TARGET)}),
           "limit of 200000 points");
  }
  // The service still works after all that.
  EXPECT_TRUE(RawRegister(a, Concat({{header}, source, target})).ok());
}

TEST(Service, ServerFilesOnlyBelowTheDataRoot) {
  TempDir dir;
  ServerOptions o = Options(dir);
  o.data_root = (dir.path() / "data").string();
  fs::create_directories(o.data_root);
  fs::create_directories(dir.path() / "secret");
  io::WriteCloud((dir.path() / "data" / "photo.las").string(), SmallScene().photo);
  io::WriteCloud((dir.path() / "data" / "lidar.las").string(), SmallScene().lidar);
  io::WriteCloud((dir.path() / "secret" / "lidar.las").string(), SmallScene().lidar);
  fs::create_symlink(dir.path() / "secret", dir.path() / "data" / "link");
  Server server(o);
  auto named = [&](const std::string& target_path) {
    v1::RegisterRequest h;
    h.mutable_header()->mutable_source()->set_server_path("photo.las");
    h.mutable_header()->mutable_target()->set_server_path(target_path);
    return RawRegister(Address(server), {h});
  };
  EXPECT_TRUE(named("lidar.las").ok()) << named("lidar.las").error_message();
  // Several files of one cloud (issue 13): server_path plus more_server_paths, each below the
  // root; more paths without a first one, or one outside the root, are refused.
  {
    cloud::PointCloud west = SmallScene().lidar, east = west;
    const double mid = (west.ComputeBounds().min.x() + west.ComputeBounds().max.x()) / 2;
    std::vector<bool> keep(west.size());
    for (std::size_t i = 0; i < keep.size(); ++i) keep[i] = west.xyz[i].x() < mid;
    west.Filter(keep);
    keep.flip();
    east.Filter(keep);
    io::WriteCloud((dir.path() / "data" / "west.las").string(), west);
    io::WriteCloud((dir.path() / "data" / "east.las").string(), east);
    auto tiles = [&](const std::string& first, const std::string& more) {
      v1::RegisterRequest h;
      h.mutable_header()->mutable_source()->set_server_path("photo.las");
      h.mutable_header()->mutable_target()->set_server_path(first);
      h.mutable_header()->mutable_target()->add_more_server_paths(more);
      return RawRegister(Address(server), {h});
    };
    EXPECT_TRUE(tiles("west.las", "east.las").ok())
        << tiles("west.las", "east.las").error_message();
    const grpc::Status outside = tiles("west.las", "../secret/lidar.las");
    EXPECT_EQ(outside.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(outside.error_message().find("is not a readable file below the data root"),
              std::string::npos);
    EXPECT_EQ(tiles("", "east.las").error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    v1::RegisterRequest many;
    many.mutable_header()->mutable_source()->set_server_path("photo.las");
    many.mutable_header()->mutable_target()->set_server_path("west.las");
    for (int i = 0; i < 1024; ++i)
      many.mutable_header()->mutable_target()->add_more_server_paths("east.las");
    const grpc::Status refused = RawRegister(Address(server), {many});
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(refused.error_message().find("at most 1024 server files"), std::string::npos)
        << refused.error_message();
  }
  // A text file outside the root, and a FIFO inside it (a blocking open would hang the call).
  testing::WriteText((dir.path() / "secret" / "leak.csv").string(), "x,y,z\nSECRET-LINE\n");
  ASSERT_EQ(::mkfifo((dir.path() / "data" / "pipe.las").c_str(), 0600), 0);
  // "nonexistent/../link/..." once passed a lexical check and followed the link outside.
  for (const std::string& bad : std::vector<std::string>{
           "../secret/lidar.las", "link/lidar.las", "nonexistent/../link/lidar.las",
           "link/leak.csv", "../secret/missing.las", "pipe.las",
           (dir.path() / "secret" / "lidar.las").string()}) {
    const grpc::Status s = named(bad);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << bad;
    // One answer for every refusal, so nothing outside can be probed; no line of a file
    // outside leaks, and no server path is printed.
    EXPECT_NE(s.error_message().find("is not a readable file below the data root"),
              std::string::npos)
        << bad << ": " << s.error_message();
    EXPECT_EQ(s.error_message().find("SECRET"), std::string::npos) << s.error_message();
    EXPECT_EQ(s.error_message().find(dir.path().string() + "/data"), std::string::npos)
        << s.error_message();
  }
  // A broken file below the root is reported under the name the client gave.
  testing::WriteText((dir.path() / "data" / "broken.las").string(), "not a las file");
  const grpc::Status broken = named("broken.las");
  EXPECT_EQ(broken.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(broken.error_message().find("broken.las"), std::string::npos) << broken.error_message();
  EXPECT_EQ(broken.error_message().find("/proc/"), std::string::npos) << broken.error_message();
}

// Streams that send a header and then nothing, or nothing at all, used to hold both slots (or a
// thread each) for as long as they liked: the server's idle timeout cancels them.
TEST(Service, IdleStreamsAreCancelledAndFreeTheirSlots) {
  TempDir dir;
  ServerOptions o = Options(dir);
  o.max_concurrent = 1;
  o.idle_timeout_s = 0.5;
  Server server(o);
  const std::string a = Address(server);
  auto stub = v1::Registration::NewStub(grpc::CreateChannel(a, grpc::InsecureChannelCredentials()));
  grpc::ClientContext holder;
  v1::RegisterResponse ignored;
  auto writer = stub->Register(&holder, &ignored);
  ASSERT_TRUE(writer->Write(HeaderMessage(SmallScene().photo, SmallScene().lidar)));
  auto training = v1::Training::NewStub(grpc::CreateChannel(a, grpc::InsecureChannelCredentials()));
  grpc::ClientContext silent;
  v1::Job job;
  auto train = training->Train(&silent, &job);  // not even a header
  const auto start = std::chrono::steady_clock::now();
  const grpc::Status held = writer->Finish();
  EXPECT_FALSE(held.ok());
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(10));
  EXPECT_FALSE(train->Finish().ok());
  // The slot is free again: a real registration goes through.
  client::Client c(a);
  EXPECT_NO_THROW(c.Register(SmallScene().photo, SmallScene().lidar));
}

TEST(Service, ConcurrencyLimitRefusesInsteadOfQueueingAndCancellationFreesTheSlot) {
  TempDir dir;
  ServerOptions o = Options(dir);
  o.max_concurrent = 1;
  Server server(o);
  const std::string a = Address(server);
  auto stub = v1::Registration::NewStub(grpc::CreateChannel(a, grpc::InsecureChannelCredentials()));
  // A call that holds its slot: the header arrives, the stream stays open.
  grpc::ClientContext holder;
  v1::RegisterResponse ignored;
  auto writer = stub->Register(&holder, &ignored);
  ASSERT_TRUE(writer->Write(HeaderMessage(SmallScene().photo, SmallScene().lidar)));
  grpc::Status second;
  for (int i = 0; i < 100; ++i) {
    second = RawRegister(a, {});
    if (second.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(second.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << second.error_message();
  holder.TryCancel();
  writer->Finish();
  // The cancelled call gives its slot back.
  grpc::Status after;
  for (int i = 0; i < 100; ++i) {
    after = RawRegister(a, {});
    if (after.error_code() != grpc::StatusCode::RESOURCE_EXHAUSTED) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(after.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << after.error_message();
}

TEST(Service, DeadlineStopsARunningRegistration) {
  TempDir dir;
  ServerOptions o = Options(dir);
  o.max_concurrent = 1;
  Server server(o);
  sim::SceneSettings big;
  big.seed = 5;
  big.size_m = 240;  // many tiles: seconds of work
  const sim::Scene scene = sim::MakeScene(big);
  client::ClientOptions co;
  co.addresses = {Address(server)};
  co.timeout = std::chrono::milliseconds(1500);
  client::Client c(co);
  try {
    c.Register(scene.photo, scene.lidar);
    ADD_FAILURE() << "a 240 m scene registered within 1.5 s";
  } catch (const client::RpcError& e) {
    EXPECT_EQ(e.code, grpc::StatusCode::DEADLINE_EXCEEDED) << e.what();
  }
  // The server stopped the work: its single slot frees long before the solve would end.
  grpc::Status after;
  for (int i = 0; i < 150; ++i) {
    after = RawRegister(Address(server), {});
    if (after.error_code() != grpc::StatusCode::RESOURCE_EXHAUSTED) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(after.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << after.error_message();
}

TEST(Service, TokensAndScopes) {
  TempDir dir;
  ServerOptions o = Options(dir);
  o.token_file = dir.File("tokens");
  lprnet::testing::WriteText(o.token_file, "# test tokens\nreg-token register\nops-token train\n");
  Server server(o);
  const std::string a = Address(server);
  EXPECT_EQ(RawRegister(a, {}).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(RawRegister(a, {}, "wrong").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(RawRegister(a, {}, "ops-token").error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(RawRegister(a, {}, "reg-token").error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  client::ClientOptions co;
  co.addresses = {a};
  co.token = "reg-token";
  EXPECT_THROW(client::Client(co).ListModels(), client::RpcError);
  co.token = "ops-token";
  EXPECT_FALSE(client::Client(co).ListModels().empty());
  // Health needs no token (probes of orchestrators carry none).
  EXPECT_TRUE(client::Client(a).Health().serving);
}

TEST(Service, MutualTlsAcceptsOnlyClientsWithACertificate) {
  TempDir dir;
  ServerOptions o = Options(dir);
  const std::string certs = LPRNET_TEST_CERTS;
  o.tls_cert = certs + "/server.pem";
  o.tls_key = certs + "/server.key";
  o.tls_client_ca = certs + "/ca.pem";
  Server server(o);
  client::ClientOptions co;
  co.addresses = {Address(server)};
  co.timeout = std::chrono::seconds(5);
  co.tls_ca = certs + "/ca.pem";
  co.tls_cert = certs + "/client.pem";
  co.tls_key = certs + "/client.key";
  EXPECT_FALSE(client::Client(co).ListModels().empty());
  co.tls_cert.clear();
  co.tls_key.clear();
  EXPECT_THROW(client::Client(co).ListModels(), client::RpcError);  // no client certificate
  co.tls_ca.clear();
  EXPECT_THROW(client::Client(co).ListModels(), client::RpcError);  // plaintext
}

v1::TrainHeader SmallJob(const std::string& name, long steps) {
  v1::TrainHeader h;
  h.set_name(name);
  h.set_preset("small");
  h.set_objective("mae");
  h.set_steps(steps);
  h.set_batch(2);
  h.set_seed(4);
  return h;
}

v1::Job WaitFor(client::Client& c, const std::string& id,
                const std::function<bool(const v1::Job&)>& done) {
  for (int i = 0; i < 1200; ++i) {
    const v1::Job j = c.GetJob(id);
    if (done(j)) return j;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ADD_FAILURE() << "job " << id << " never reached the awaited state";
  return c.GetJob(id);
}

TEST(Service, TrainJobLifecycleCancelAndResumeAfterRestart) {
  TempDir dir;
  const ServerOptions o = Options(dir);
  const std::vector<cloud::PointCloud> data = {SmallScene().lidar, SmallScene().photo};
  std::string resumed_id;
  {
    Server server(o);
    client::Client c(Address(server));
    // A short job runs to the end and adds version 1, made the default.
    v1::TrainHeader h = SmallJob("survey", 3);
    h.set_make_default(true);
    uint64_t uploaded = 0;
    const v1::Job queued = c.Train(data, h, [&](uint64_t sent, uint64_t) { uploaded = sent; });
    EXPECT_EQ(uploaded, data[0].size() + data[1].size());
    const v1::Job done = c.WatchJob(queued.id());
    EXPECT_EQ(done.state(), v1::JOB_SUCCEEDED) << done.message();
    EXPECT_EQ(done.version(), "1");
    EXPECT_TRUE(fs::exists(dir.path() / "models" / "survey" / "1" / "weights.pt"));
    bool listed_default = false;
    for (const auto& m : c.ListModels())
      listed_default |= m.name() == "survey" && m.version() == "1" && m.is_default();
    EXPECT_TRUE(listed_default);

    // A long job is cancelled while running: no version is written.
    const v1::Job long_job = c.Train(data, SmallJob("survey", 100000));
    WaitFor(c, long_job.id(), [](const v1::Job& j) { return j.step() > 0; });
    c.CancelJob(long_job.id());
    const v1::Job cancelled = c.WatchJob(long_job.id());
    EXPECT_EQ(cancelled.state(), v1::JOB_CANCELLED) << cancelled.message();
    EXPECT_FALSE(fs::exists(dir.path() / "models" / "survey" / "2"));

    // A job past its first checkpoint when the server stops...
    const v1::Job j = c.Train(data, SmallJob("survey", 60));
    resumed_id = j.id();
    WaitFor(c, j.id(), [](const v1::Job& x) { return x.step() >= 12; });
  }  // ...server shut down here
  {
    Server server(o);
    client::Client c(Address(server));
    const v1::Job done = c.WatchJob(resumed_id);
    EXPECT_EQ(done.state(), v1::JOB_SUCCEEDED) << done.message();
    EXPECT_EQ(done.step(), 60);
    EXPECT_NE(done.message().find("resumed after a server restart"), std::string::npos)
        << done.message();
    EXPECT_EQ(done.version(), "2");
    EXPECT_EQ(c.ListJobs().size(), 3u);
    // The learned chain now uses the trained default (the classical one uses no model).
    client::RegisterOptions learned;
    learned.settings.set_learned(true);
    EXPECT_EQ(c.Register(SmallScene().photo, SmallScene().lidar, learned).response.model(),
              "survey/1");
  }
}

TEST(Service, JobsThatCannotRunFailWithTheirReasonAndBadUploadsLeaveNothing) {
  TempDir dir;
  const ServerOptions o = Options(dir);
  // A job whose data vanished while the server was down.
  const fs::path orphan = dir.path() / "models" / ".jobs" / "j000000000000001";
  fs::create_directories(orphan);
  lprnet::testing::WriteText((orphan / "job.json").string(),
                             R"({"id":"j000000000000001","state":"JOB_RUNNING","step":"7"})");
  Server server(o);
  client::Client c(Address(server));
  const v1::Job lost = c.GetJob("j000000000000001");
  EXPECT_EQ(lost.state(), v1::JOB_FAILED);
  EXPECT_NE(lost.message().find("lost its settings or data"), std::string::npos);
  // A step of 2 000 000 blocks never ended and could not be cancelled: settings are bounded.
  for (auto [field, value] : std::vector<std::pair<int, double>>{{0, 2000000}, {1, 1e7}, {2, 5}}) {
    v1::TrainHeader h = SmallJob("bounded", 3);
    if (field == 0) h.set_batch(static_cast<int>(value));
    if (field == 1) h.set_steps(static_cast<long>(value));
    if (field == 2) h.set_learning_rate(value);
    try {
      c.Train({SmallScene().lidar}, h);
      ADD_FAILURE() << "field " << field << " = " << value << " was accepted";
    } catch (const client::RpcError& e) {
      EXPECT_EQ(e.code, grpc::StatusCode::INVALID_ARGUMENT) << e.what();
    }
  }
  // Too little data to train on: the job fails and says why; no model appears.
  cloud::PointCloud tiny;
  tiny.xyz.assign(SmallScene().lidar.xyz.begin(), SmallScene().lidar.xyz.begin() + 100);
  const v1::Job failed = c.WatchJob(c.Train({tiny}, SmallJob("tiny", 3)).id());
  EXPECT_EQ(failed.state(), v1::JOB_FAILED);
  EXPECT_FALSE(failed.message().empty());
  EXPECT_FALSE(fs::exists(dir.path() / "models" / "tiny" / "1"));
  // A broken upload (a chunk for an undeclared cloud) is refused and leaves no job folder.
  const auto folders = [&] {
    return std::distance(fs::directory_iterator(dir.path() / "models" / ".jobs"),
                         fs::directory_iterator());
  };
  const auto before = folders();
  auto stub = v1::Training::NewStub(
      grpc::CreateChannel(Address(server), grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  v1::Job job;
  auto writer = stub->Train(&context, &job);
  v1::TrainRequest r;
  *r.mutable_header() = SmallJob("broken", 3);
  *r.mutable_header()->add_clouds() = wire::MakeHeader(tiny, v1::ROLE_TRAINING, "x");
  writer->Write(r);
  wire::EncodeCloud(tiny, v1::ROLE_TRAINING, 3, [&](v1::PointChunk& chunk) {
    r.Clear();
    *r.mutable_chunk() = chunk;
    return writer->Write(r);
  });
  writer->WritesDone();
  const grpc::Status s = writer->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("the header names 1"), std::string::npos) << s.error_message();
  EXPECT_EQ(folders(), before);
}

// The embedded model is a soft lk model: a fine-tune of it without an objective continues its
// own (and its unrolled steps and surface share); an objective that cannot train the model it
// starts from is refused before the upload, not left to fail in a job.
TEST(Service, AFineTuneContinuesItsBaseModelsObjective) {
  TempDir dir;
  Server server(Options(dir));
  client::Client c(Address(server));
  const std::vector<cloud::PointCloud> data = {SmallScene().lidar, SmallScene().photo};
  v1::TrainHeader h = SmallJob("tuned", 1);
  h.set_base_model(EmbeddedName());
  h.set_batch(1);
  for (const char* objective : {"pose", "mae", "reconstruct"}) {
    h.set_objective(objective);
    try {
      c.Train(data, h);
      ADD_FAILURE() << objective << " was accepted for a soft model";
    } catch (const client::RpcError& e) {
      EXPECT_EQ(e.code, grpc::StatusCode::INVALID_ARGUMENT) << e.what();
      EXPECT_NE(std::string(e.what()).find(objective), std::string::npos) << e.what();
    }
  }
  v1::TrainHeader fresh = SmallJob("fresh", 1);
  fresh.set_objective("lk");  // a fresh model of a preset has own centres
  EXPECT_THROW(c.Train(data, fresh), client::RpcError);
  h.clear_objective();
  const v1::Job done = c.WatchJob(c.Train(data, h).id());
  ASSERT_EQ(done.state(), v1::JOB_SUCCEEDED) << done.message();
  nlohmann::json meta;
  std::ifstream(dir.path() / "models" / "tuned" / "1" / "metadata.json") >> meta;
  const model::ModelMetadata base = model::Model::Load(LPRNET_DEFAULT_MODEL).metadata();
  EXPECT_EQ(meta["objective"], base.objective);
  EXPECT_EQ(meta["unroll_steps"], base.unroll_steps);
  EXPECT_EQ(meta["lk_surface_share"], base.lk_surface_share);
  EXPECT_EQ(base.objective, "lk");
}

TEST(Service, HotSwapDuringConcurrentRegistrationsLosesNoRequest) {
  TempDir dir;
  ServerOptions o = Options(dir);
  o.max_concurrent = 8;
  for (const char* name : {"a", "b"}) {
    fs::create_directories(dir.path() / "models" / name);
    fs::copy(LPRNET_DEFAULT_MODEL, dir.path() / "models" / name / "1");
  }
  Server server(o);
  const std::string a = Address(server);
  std::atomic<int> ok{0}, failed{0};
  std::atomic<bool> stop{false};
  std::set<std::string> served;
  std::mutex m;
  std::vector<std::thread> clients;
  for (int t = 0; t < 3; ++t) {
    clients.emplace_back([&] {
      client::Client c(a);
      client::RegisterOptions ro;
      ro.settings.set_learned(true);  // the weights take part in every request
      for (int k = 0; k < 2; ++k) {
        try {
          const auto r = c.Register(SmallScene().photo, SmallScene().lidar, ro);
          ++ok;
          std::lock_guard<std::mutex> lock(m);
          served.insert(r.response.model());
        } catch (const std::exception&) {
          ++failed;
        }
      }
    });
  }
  std::thread swapper([&] {
    client::Client c(a);
    for (int k = 0; !stop; ++k) {
      c.SetDefaultModel(k % 2 ? "a" : "b", "1");
      std::this_thread::sleep_for(std::chrono::milliseconds(30));
    }
  });
  for (auto& t : clients) t.join();
  stop = true;
  swapper.join();
  EXPECT_EQ(ok, 6);
  EXPECT_EQ(failed, 0);
  for (const auto& s : served) EXPECT_TRUE(s == "a/1" || s == "b/1" || s == EmbeddedName()) << s;
}

TEST(Service, EvaluateScoresATransformAndRunsASeededBenchmark) {
  TempDir dir;
  Server server(Options(dir));
  client::Client c(Address(server));
  const auto& scene = SmallScene();
  const auto truth = c.Evaluate(scene.photo, scene.lidar, scene.gt, scene.gt);
  EXPECT_TRUE(truth.has_ground_truth());
  EXPECT_NEAR(truth.rre_deg(), 0, 1e-6);
  EXPECT_LT(truth.nn_rmse_after(), truth.nn_rmse_before());
  const auto none = c.Evaluate(scene.photo, scene.lidar, std::nullopt, scene.gt);
  EXPECT_GT(none.rre_deg(), 0.5);  // the scene is delivered misaligned
  v1::BenchmarkRequest b;
  b.set_pairs(1);
  b.set_seed(2);
  b.set_scene_size_m(60);
  b.add_methods("icp");
  const auto bench = c.Benchmark(b);
  ASSERT_EQ(bench.rows_size(), 1);
  EXPECT_EQ(bench.rows(0).method(), "icp");
  EXPECT_EQ(bench.rows(0).pairs(), 1u);
  EXPECT_TRUE(nlohmann::json::parse(bench.report_json()).contains("benchmark"));
  b.set_methods(0, "magic");
  try {
    c.Benchmark(b);
    ADD_FAILURE() << "an unknown benchmark method was accepted";
  } catch (const client::RpcError& e) {
    EXPECT_EQ(e.code, grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(std::string(e.what()).find("unknown bench method 'magic'"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace lprnet::server

namespace lprnet::server {
namespace {

TEST(Service, ServingReplicasFollowTheDefaultSetByTheTrainerAndRefuseTraining) {
  TempDir dir;
  fs::create_directories(dir.path() / "models" / "b");
  fs::copy(LPRNET_DEFAULT_MODEL, dir.path() / "models" / "b" / "7");
  Server trainer(Options(dir));
  ServerOptions replica_options = Options(dir);
  replica_options.training = false;
  replica_options.reload_s = 0.05;
  Server replica(replica_options);
  client::Client t(Address(trainer)), r(Address(replica));
  client::RegisterOptions learned;
  learned.settings.set_learned(true);  // only the learned chain uses (and reports) a model
  EXPECT_EQ(r.Register(SmallScene().photo, SmallScene().lidar, learned).response.model(),
            EmbeddedName());
  t.SetDefaultModel("b");
  std::string served;
  for (int i = 0; i < 100 && served != "b/7"; ++i) {
    for (const auto& m : r.ListModels())
      if (m.is_default()) served = m.name() + "/" + m.version();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(served, "b/7");
  try {
    r.Train({SmallScene().lidar}, SmallJob("x", 1));
    ADD_FAILURE() << "a serving replica accepted a training job";
  } catch (const client::RpcError& e) {
    EXPECT_EQ(e.code, grpc::StatusCode::FAILED_PRECONDITION) << e.what();
  }
}

}  // namespace
}  // namespace lprnet::server

namespace lprnet::server {
namespace {

// GET http://127.0.0.1:port/metrics with a bare socket (no HTTP client library needed).
std::string ScrapeMetrics(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    close(fd);
    return "";
  }
  const std::string request = "GET /metrics HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
  if (write(fd, request.data(), request.size()) < 0) return "";
  std::string out;
  char buf[4096];
  for (ssize_t n; (n = read(fd, buf, sizeof buf)) > 0;)
    out.append(buf, static_cast<std::size_t>(n));
  close(fd);
  return out;
}

TEST(Service, PrometheusCountsRequestsAndPoints) {
  TempDir dir;
  ServerOptions o = Options(dir);
  o.metrics_listen = "127.0.0.1:0";
  Server server(o);
  ASSERT_GT(server.metrics_port(), 0);
  client::Client c(Address(server));
  c.ListModels();
  RawRegister(Address(server), {});
  const std::string text = ScrapeMetrics(server.metrics_port());
  EXPECT_NE(text.find(R"(lprnet_requests_total{code="OK",rpc="ListModels"} 1)"), std::string::npos)
      << text;
  EXPECT_NE(text.find(R"(code="INVALID_ARGUMENT",rpc="Register")"), std::string::npos);
  EXPECT_NE(text.find("lprnet_points_ingested_total"), std::string::npos);
  EXPECT_NE(text.find(R"(lprnet_jobs{state="running"} 0)"), std::string::npos);
}

TEST(Service, ClientSpreadsCallsRoundRobinOverServers) {
  TempDir dir;
  ServerOptions a = Options(dir), b = Options(dir);
  a.embedded_model = b.embedded_model = "";
  a.model_root = (dir.path() / "one").string();
  b.model_root = (dir.path() / "two").string();
  for (const auto& [root, name] : {std::pair{a.model_root, "alpha"}, {b.model_root, "beta"}}) {
    fs::create_directories(fs::path(root) / name);
    fs::copy(LPRNET_DEFAULT_MODEL, fs::path(root) / name / "1");
    lprnet::testing::WriteText((fs::path(root) / "DEFAULT").string(), std::string(name) + "/1\n");
  }
  Server sa(a), sb(b);
  client::ClientOptions co;
  co.addresses = {Address(sa), Address(sb)};
  client::Client c(co);
  std::map<std::string, int> answered;
  for (int i = 0; i < 6; ++i) answered[c.ListModels().at(0).name()] += 1;
  EXPECT_EQ(answered["alpha"], 3);
  EXPECT_EQ(answered["beta"], 3);
}

}  // namespace
}  // namespace lprnet::server

namespace lprnet::server {
namespace {

TEST(Service, LearnedVariantsUseTheShippedModelsOfTheirName) {
  TempDir dir;
  Server server(Options(dir));
  client::Client c(Address(server));
  bool listed = false;
  for (const auto& m : c.ListModels()) listed |= m.name() == "pointnetlk" && m.version() == "1";
  EXPECT_TRUE(listed);
  client::RegisterOptions ro;
  ro.settings.set_method(v1::METHOD_FMR);
  const auto r = c.Register(SmallScene().photo, SmallScene().lidar, ro);
  EXPECT_EQ(r.response.model(), "fmr/1");
  EXPECT_GT(r.response.tiles_size(), 0);
}

}  // namespace
}  // namespace lprnet::server

namespace lprnet::server {
namespace {

// An error text carrying a newline (a model spec "x\nrpc=Forged ...") cannot forge a log line.
TEST(Service, ErrorTextsAreEscapedInTheLog) {
  EXPECT_EQ(EscapeForLog("unknown model 'x\nrpc=Forged code=OK'"),
            "unknown model 'x\\x0arpc=Forged code=OK'");
  EXPECT_EQ(EscapeForLog("say \"hi\" \\ \t"), "say \\\"hi\\\" \\\\ \\x09");
}

}  // namespace
}  // namespace lprnet::server

namespace lprnet::server {
namespace {

// The job store after what a power loss or a hang leaves: a 0-byte job.json is kept aside (not
// deleted), a job its server died in twice is failed (not re-queued forever), and a second
// trainer on the same repository is refused.
TEST(Service, JobStoreKeepsDamageAsideFailsRepeatedCrashesAndHasOneTrainer) {
  TempDir dir;
  const fs::path jobs = dir.path() / "models" / ".jobs";
  fs::create_directories(jobs / "j00000000000000a");
  testing::WriteText((jobs / "j00000000000000a" / "job.json").string(), "");
  fs::create_directories(jobs / "j00000000000000b" / "data");
  testing::WriteText((jobs / "j00000000000000b" / "job.json").string(),
                     R"({"id":"j00000000000000b","state":"JOB_RUNNING","name":"crashy",)"
                     R"("created":"2026-12-15T00:00:00Z","attempts":2})");
  testing::WriteText((jobs / "j00000000000000b" / "spec.json").string(), R"({"name":"crashy"})");
  ServerOptions o = Options(dir);
  Server server(o);
  EXPECT_TRUE(fs::exists(jobs / ".damaged" / "j00000000000000a" / "job.json"));
  EXPECT_FALSE(fs::exists(jobs / "j00000000000000a"));
  client::Client c(Address(server));
  const v1::Job crashy = c.GetJob("j00000000000000b");
  EXPECT_EQ(crashy.state(), v1::JOB_FAILED);
  EXPECT_NE(crashy.message().find("not re-queued"), std::string::npos) << crashy.message();
  try {
    Server second(o);
    ADD_FAILURE() << "a second trainer started on the same repository";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("already trains"), std::string::npos) << e.what();
  }
  ServerOptions replica = o;
  replica.training = false;  // serving replicas share the repository freely
  EXPECT_NO_THROW(Server serving(replica));
}

}  // namespace
}  // namespace lprnet::server

namespace lprnet::server {
namespace {

// 50 M points announced with intensity, class and RGB and one chunk sent used to hold ~850 MB:
// memory now follows what arrived (at most twice it, 1 M points to start).
TEST(Service, UploadMemoryFollowsWhatArrivedNotWhatWasAnnounced) {
  cloud::PointCloud c = SmallScene().photo;
  c.xyz.resize(1000);
  c.intensity.assign(1000, 7);
  c.classification.assign(1000, 2);
  c.rgb.assign(1000, {1, 2, 3});
  v1::CloudHeader h = wire::MakeHeader(c, v1::ROLE_SOURCE, "big");
  h.set_expected_points(50'000'000);
  wire::CloudAssembler assembler(h, 60'000'000);
  bool first = true;
  wire::EncodeCloud(c, v1::ROLE_SOURCE, 0, [&](v1::PointChunk& chunk) {
    if (first) {
      EXPECT_EQ(assembler.Add(chunk), "");
    }
    first = false;
    return true;
  });
  EXPECT_LE(assembler.capacity(), std::size_t{1} << 20);
  EXPECT_NE(assembler.Finish().find("ended after 1000 of the 50000000"), std::string::npos)
      << assembler.Finish();
}

}  // namespace
}  // namespace lprnet::server

namespace lprnet::server {
namespace {

// A job's clouds are bounded together (8 announced clouds once held 3.7 GB), and its upload
// takes a concurrency slot like a registration.
TEST(Service, TrainingUploadsAreBoundedAndTakeASlot) {
  TempDir dir;
  ServerOptions o = Options(dir);
  o.max_points = 60000;
  Server server(o);
  client::Client c(Address(server));
  const cloud::PointCloud& lidar = SmallScene().lidar;  // 38 955 points
  ASSERT_LT(lidar.size(), o.max_points);
  try {
    c.Train({lidar, lidar}, SmallJob("twice", 3));
    ADD_FAILURE() << "two clouds above the limit together were accepted";
  } catch (const client::RpcError& e) {
    EXPECT_EQ(e.code, grpc::StatusCode::INVALID_ARGUMENT) << e.what();
    EXPECT_NE(std::string(e.what()).find("together exceed"), std::string::npos) << e.what();
  }
  o.max_concurrent = 0;  // no slot at all
  TempDir other;
  o.model_root = (other.path() / "models").string();
  Server full(o);
  client::Client f(Address(full));
  try {
    f.Train({lidar}, SmallJob("slot", 3));
    ADD_FAILURE() << "a training upload ran without a slot";
  } catch (const client::RpcError& e) {
    EXPECT_EQ(e.code, grpc::StatusCode::RESOURCE_EXHAUSTED) << e.what();
  }
}

}  // namespace
}  // namespace lprnet::server

namespace lprnet::server {
namespace {

// A client that goes away mid-upload (a registration or a training upload) frees its slot,
// and a training upload leaves no job and no folder behind.
TEST(Service, ClientGoneMidUploadFreesItsSlotAndLeavesNothing) {
  TempDir dir;
  ServerOptions o = Options(dir);
  o.max_concurrent = 1;
  Server server(o);
  const std::string a = Address(server);
  auto until_free = [&] {
    grpc::Status after;
    for (int i = 0; i < 100; ++i) {
      after = RawRegister(a, {});
      if (after.error_code() != grpc::StatusCode::RESOURCE_EXHAUSTED) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return after.error_code();
  };
  {
    auto stub =
        v1::Registration::NewStub(grpc::CreateChannel(a, grpc::InsecureChannelCredentials()));
    grpc::ClientContext context;
    v1::RegisterResponse ignored;
    auto writer = stub->Register(&context, &ignored);
    ASSERT_TRUE(writer->Write(HeaderMessage(SmallScene().photo, SmallScene().lidar)));
    const auto chunks = ChunkMessages(SmallScene().photo, v1::ROLE_SOURCE);
    ASSERT_GT(chunks.size(), 0u);
    ASSERT_TRUE(writer->Write(chunks[0]));
    context.TryCancel();
    EXPECT_FALSE(writer->Finish().ok());
  }
  EXPECT_EQ(until_free(), grpc::StatusCode::INVALID_ARGUMENT);
  {
    auto stub = v1::Training::NewStub(grpc::CreateChannel(a, grpc::InsecureChannelCredentials()));
    grpc::ClientContext context;
    v1::Job job;
    auto writer = stub->Train(&context, &job);
    v1::TrainRequest header;
    *header.mutable_header() = SmallJob("gone", 3);
    *header.mutable_header()->add_clouds() =
        wire::MakeHeader(SmallScene().lidar, v1::ROLE_TRAINING, "lidar");
    ASSERT_TRUE(writer->Write(header));
    bool first = true;
    wire::EncodeCloud(SmallScene().lidar, v1::ROLE_TRAINING, 0, [&](v1::PointChunk& chunk) {
      if (!first) return false;
      first = false;
      v1::TrainRequest r;
      *r.mutable_chunk() = chunk;
      return writer->Write(r);
    });
    // The upload is under way (its job folder reserved) when the client leaves.
    auto reserved = [&] {
      for (const auto& e : fs::directory_iterator(dir.path() / "models" / ".jobs"))
        if (e.path().filename().string().front() != '.') return true;
      return false;
    };
    for (int i = 0; i < 200 && !reserved(); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    EXPECT_TRUE(reserved());
    context.TryCancel();
    EXPECT_FALSE(writer->Finish().ok());
  }
  EXPECT_EQ(until_free(), grpc::StatusCode::INVALID_ARGUMENT);
  client::Client c(a);
  EXPECT_TRUE(c.ListJobs().empty());
  for (const auto& e : fs::directory_iterator(dir.path() / "models" / ".jobs"))
    EXPECT_EQ(e.path().filename().string().front(), '.') << e.path();  // .lock only
}

// A version whose weights are damaged is refused with its reason, and the one before keeps
// serving — whether it is named by SetDefaultModel or by a DEFAULT file a replica follows.
TEST(Service, CorruptModelIsRefusedAndThePreviousKeepsServing) {
  TempDir dir;
  const fs::path m = dir.path() / "models" / "m";
  for (const char* v : {"1", "2"}) {
    fs::create_directories(m / v);
    fs::copy(LPRNET_DEFAULT_MODEL, m / v, fs::copy_options::recursive);
  }
  std::vector<uint8_t> weights = testing::ReadBytes((m / "2" / "weights.pt").string());
  weights.resize(weights.size() / 2);  // a copy cut short
  testing::WriteBytes((m / "2" / "weights.pt").string(), weights);
  ServerOptions o = Options(dir);
  o.reload_s = 0.05;
  Server server(o);
  client::Client c(Address(server));
  c.SetDefaultModel("m", "1");
  try {
    c.SetDefaultModel("m", "2");
    ADD_FAILURE() << "a truncated model became the default";
  } catch (const client::RpcError& e) {
    EXPECT_NE(std::string(e.what()).find("does not load"), std::string::npos) << e.what();
  }
  client::RegisterOptions learned;
  learned.settings.set_learned(true);
  EXPECT_EQ(c.Register(SmallScene().photo, SmallScene().lidar, learned).response.model(), "m/1");
  std::string spec;
  std::ifstream(dir.path() / "models" / "DEFAULT") >> spec;
  EXPECT_EQ(spec, "m/1");
  // Another writer points DEFAULT at the damaged version: the reload keeps m/1 serving.
  testing::WriteText((dir.path() / "models" / "DEFAULT").string(), "m/2\n");
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(c.Register(SmallScene().photo, SmallScene().lidar, learned).response.model(), "m/1");
  EXPECT_TRUE(c.Health().serving);
}

// The two instants where a crash could publish a job twice: after training, before the
// rename into the repository; and after the rename, before the final state was written.
TEST(Service, AJobKilledWhilePublishingIsPublishedOnce) {
  TempDir dir;
  const ServerOptions o = Options(dir);
  const fs::path jobs = dir.path() / "models" / ".jobs";
  std::string id;
  {
    Server server(o);
    client::Client c(Address(server));
    const v1::Job done = c.WatchJob(c.Train({SmallScene().lidar}, SmallJob("pub", 3)).id());
    ASSERT_EQ(done.state(), v1::JOB_SUCCEEDED) << done.message();
    ASSERT_EQ(done.version(), "1");
    id = done.id();
  }
  auto set_state = [&](const std::string& version) {
    std::ifstream in(jobs / id / "job.json");
    nlohmann::json j = nlohmann::json::parse(in);
    j["state"] = "JOB_RUNNING";
    j["attempts"] = 1;
    if (version.empty())
      j.erase("version");
    else
      j["version"] = version;
    testing::WriteText((jobs / id / "job.json").string(), j.dump());
  };
  // After the rename: the version is there, the state says running.
  set_state("1");
  {
    Server server(o);
    client::Client c(Address(server));
    const v1::Job j = c.GetJob(id);
    EXPECT_EQ(j.state(), v1::JOB_SUCCEEDED) << j.message();
    EXPECT_EQ(j.version(), "1");
    EXPECT_FALSE(fs::exists(dir.path() / "models" / "pub" / "2"));
  }
  // Before the rename: the trained model still sits in the job's folder.
  fs::rename(dir.path() / "models" / "pub" / "1", jobs / id / "model");
  set_state("");
  {
    Server server(o);
    client::Client c(Address(server));
    const v1::Job j = c.WatchJob(id);
    EXPECT_EQ(j.state(), v1::JOB_SUCCEEDED) << j.message();
    EXPECT_EQ(j.version(), "1");
    EXPECT_NE(j.message().find("before a server restart"), std::string::npos) << j.message();
    EXPECT_TRUE(fs::exists(dir.path() / "models" / "pub" / "1" / "weights.pt"));
    EXPECT_FALSE(fs::exists(dir.path() / "models" / "pub" / "2"));
  }
}

}  // namespace
}  // namespace lprnet::server
