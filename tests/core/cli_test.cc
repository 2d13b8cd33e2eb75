// The `lprnet` CLI contract other tools script against.
#include <gtest/gtest.h>

#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "lprnet/io/formats.h"
#include "lprnet/sim/pairs.h"
#include "test_util.h"

namespace {

struct CliRun {
  int code;
  std::string out, err;
};

// Runs `lprnet ARGS` with optional environment assignments before it.
CliRun RunCli(const std::string& args, const lprnet::testing::TempDir& dir,
              const std::string& env = "") {
  const std::string err_file = dir.File("stderr.txt");
  const std::string cmd = env + " " + std::string(LPRNET_CLI) + " " + args + " 2>" + err_file;
  CliRun r{};
  FILE* p = popen(cmd.c_str(), "r");
  std::array<char, 4096> buf;
  while (std::size_t n = std::fread(buf.data(), 1, buf.size(), p)) r.out.append(buf.data(), n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream e(err_file);
  r.err.assign(std::istreambuf_iterator<char>(e), std::istreambuf_iterator<char>());
  return r;
}

// `lprnet scene ARGS DIR/block`; the register flags for its photogrammetry onto its LiDAR.
std::string SceneFiles(const std::string& args, const lprnet::testing::TempDir& dir) {
  const std::string block = dir.File("block");
  const CliRun scene = RunCli("scene " + args + " " + block, dir);
  EXPECT_EQ(scene.code, 0) << scene.err;
  return " --source " + block + "/photo.las --target " + block + "/lidar.las";
}

// `lprnet bench ARGS --out DIR/NAME --data DATA --json` on the shipped data, which must
// succeed: its JSON.
nlohmann::json BenchJson(const std::string& args, const std::string& name,
                         const lprnet::testing::TempDir& dir) {
  const CliRun r = RunCli("bench " + args + " --out " + dir.File(name) + " --data " +
                              lprnet::testing::DataDir().string() + " --json",
                          dir);
  EXPECT_EQ(r.code, 0) << r.err;
  return nlohmann::json::parse(r.out);
}

TEST(Cli, InfoJsonContract) {
  lprnet::testing::TempDir dir;
  const std::string file = lprnet::testing::DataFile("cross_source/pc.las");
  const CliRun r = RunCli("info --json " + file, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["format"], "las");
  EXPECT_TRUE(j["points"].is_number_integer());
  EXPECT_EQ(j["points"].get<int>(), 222224);
  EXPECT_EQ(j["crs"], "EPSG:32616");
  ASSERT_EQ(j["bbox"]["min"].size(), 3u);
  EXPECT_DOUBLE_EQ(j["bbox"]["min"][0].get<double>(), 626997.0);
  EXPECT_DOUBLE_EQ(j["bbox"]["max"][1].get<double>(), 4323935.89);
}

TEST(Cli, InfoFailsWithOneLineReason) {
  lprnet::testing::TempDir dir;
  // A LAZ file cut short: its chunk table lies past the end.
  std::vector<uint8_t> laz =
      lprnet::testing::ReadBytes(lprnet::testing::DataFile("cross_source/pc.laz"));
  laz.resize(laz.size() / 2);
  lprnet::testing::WriteBytes(dir.File("cut.laz"), laz);
  for (const std::string& bad :
       {dir.File("cut.laz"), dir.File("missing.las"), dir.File("x.unknown")}) {
    const CliRun r = RunCli("info --json " + bad, dir);
    EXPECT_NE(r.code, 0) << bad;
    EXPECT_TRUE(r.out.empty());
    ASSERT_FALSE(r.err.empty());
    EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << "one line expected: " << r.err;
  }
}

TEST(Cli, LazInInfoAndConvert) {
  lprnet::testing::TempDir dir;
  CliRun r = RunCli("info --json " + lprnet::testing::DataFile("cross_source/pc.laz"), dir);
  ASSERT_EQ(r.code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["format"], "laz");
  EXPECT_EQ(j["points"].get<int>(), 222224);
  EXPECT_EQ(j["crs"], "EPSG:32616");
  // LAS -> LAZ -> LAS keeps the records, the scale and the offset.
  const std::string las = lprnet::testing::DataFile("cross_source/pc.las");
  r = RunCli("convert " + las + " " + dir.File("out.laz"), dir);
  ASSERT_EQ(r.code, 0) << r.err;
  r = RunCli("convert " + dir.File("out.laz") + " " + dir.File("back.las"), dir);
  ASSERT_EQ(r.code, 0) << r.err;
  lprnet::io::LasReader a(las), b(dir.File("back.las"));
  std::vector<uint8_t> ra, rb;
  a.ReadRecords(ra, 1u << 20);
  b.ReadRecords(rb, 1u << 20);
  EXPECT_TRUE(ra == rb);
  EXPECT_EQ(a.metadata().header.scale, b.metadata().header.scale);
  EXPECT_EQ(a.metadata().header.offset, b.metadata().header.offset);
  r = RunCli("info --json " + dir.File("out.laz"), dir);
  EXPECT_EQ(nlohmann::json::parse(r.out)["format"], "laz");
  r = RunCli("convert " + las + " " + dir.File("mm.las") + " --scale 0.001", dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(lprnet::io::LasReader(dir.File("mm.las")).metadata().header.scale[0], 0.001);
}

TEST(Cli, ConvertThinsAndCrops) {
  lprnet::testing::TempDir dir;
  const std::string in = lprnet::testing::DataFile("lidar/autzen_trim.las");
  const std::string out = dir.File("thin.ply");
  CliRun r = RunCli("convert " + in + " " + out + " --every 10", dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(lprnet::io::ReadCloud(out).size(), 11000u);
  const std::string cropped = dir.File("crop.las");
  r = RunCli("convert " + in + " " + cropped + " --crop 636000,848900,636600,849500", dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto c = lprnet::io::ReadCloud(cropped);
  ASSERT_GT(c.size(), 0u);
  ASSERT_LT(c.size(), 110000u);
  for (const auto& p : c.xyz) ASSERT_LE(p.x(), 636600.0);
  EXPECT_DOUBLE_EQ(c.crs.linear_unit_m, 0.3048);
  EXPECT_NE(RunCli("convert " + in + " " + dir.File("x.tif"), dir).code, 0);
}

TEST(Cli, DemoRunsOnEmbeddedData) {
  lprnet::testing::TempDir dir;
  const CliRun r = RunCli("demo --json --out " + dir.path().string(), dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_GT(j["lidar"]["points"].get<int>(), 50000);
  EXPECT_EQ(j["lidar"]["crs"], "EPSG:32633");
  EXPECT_GT(j["misalignment"]["rotation_deg"].get<double>(), 0.1);
  EXPECT_LT(j["after"]["dsm_diff"].get<double>(), j["before"]["dsm_diff"].get<double>());
  // The embedded model and the default chain register the sample pair.
  EXPECT_TRUE(j["gt"]["loose"].get<bool>()) << j["gt"].dump();
  EXPECT_EQ(j["register"]["transform"].size(), 4u);
  for (const char* f : {"lidar.las", "photo.las", "gt.txt"}) {
    EXPECT_TRUE(std::filesystem::exists(dir.path() / f)) << f;
  }
}

}  // namespace

namespace {

TEST(Cli, SceneSimulateFilterAndMetrics) {
  lprnet::testing::TempDir dir;
  const std::string scene = dir.File("scene");
  CliRun r = RunCli("scene --seed 2 --size 60 " + scene, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  for (const char* f : {"lidar.las", "photo.las", "gt.txt"}) {
    EXPECT_TRUE(std::filesystem::exists(scene + "/" + f)) << f;
  }
  // Metrics with the truth applied: the after block is better than before, and gt errors vanish.
  r = RunCli("metrics --json --source " + scene + "/photo.las --target " + scene +
                 "/lidar.las --gt " + scene + "/gt.txt --transform " + scene +
                 "/gt.txt --dsm-png " + dir.File("d.png"),
             dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto m = nlohmann::json::parse(r.out);
  EXPECT_LT(m["after"]["dsm_diff"].get<double>(), m["before"]["dsm_diff"].get<double>());
  EXPECT_LT(m["gt"]["rre_deg"].get<double>(), 1e-6);
  EXPECT_TRUE(m["gt"]["strict"].get<bool>());
  EXPECT_TRUE(std::filesystem::exists(dir.File("d.png")));

  const std::string labelled = dir.File("ground.las");
  r = RunCli("filter-ground --json " + scene + "/lidar.las " + labelled, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto g = lprnet::io::ReadCloud(labelled);
  std::size_t ground = 0;
  for (uint8_t c : g.classification) {
    ASSERT_TRUE(c == 1 || c == 2);
    ground += c == 2;
  }
  EXPECT_EQ(nlohmann::json::parse(r.out)["ground"].get<std::size_t>(), ground);

  const std::string pair = dir.File("pair");
  r = RunCli("simulate --protocol hetero --seed 3 " + scene + "/lidar.las " + pair, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  for (const char* f : {"source.las", "target.las", "gt.txt"}) {
    EXPECT_TRUE(std::filesystem::exists(pair + "/" + f)) << f;
  }
  EXPECT_NE(RunCli("simulate --protocol nope x.las " + pair, dir).code, 0);
}

TEST(Cli, SimulateKeepsFileUnits) {
  // autzen_trim is in international feet: the truth is written in feet as well, so applying it
  // to the source in file coordinates aligns it with the target.
  lprnet::testing::TempDir dir;
  const std::string pair = dir.File("pair");
  const CliRun r = RunCli(
      "simulate --seed 5 " + lprnet::testing::DataFile("lidar/autzen_trim.las") + " " + pair, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const CliRun m = RunCli("metrics --json --source " + pair + "/source.las --target " + pair +
                              "/target.las --transform " + pair + "/gt.txt",
                          dir);
  ASSERT_EQ(m.code, 0) << m.err;
  const auto j = nlohmann::json::parse(m.out);
  // 0.1 m noise per axis: nearest neighbours end up a little under 0.17 m away.
  EXPECT_LT(j["after"]["nn_rmse_capped"].get<double>(), 0.25);
  EXPECT_GT(j["before"]["nn_rmse"].get<double>(), j["after"]["nn_rmse"].get<double>());
}

}  // namespace

namespace {

TEST(Cli, TrainEmbedProbeContract) {
  lprnet::testing::TempDir dir;
  const std::string data = lprnet::testing::DataFile("lidar/warsaw_small.las");
  const std::string model = dir.File("model");
  CliRun r = RunCli(
      "train --data " + data + " --objective mae --steps 3 --batch 2 --out " + model + " --json",
      dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto t = nlohmann::json::parse(r.out);
  for (const char* key : {"loss_first", "loss_last", "steps", "out"})
    EXPECT_TRUE(t.contains(key)) << key;
  EXPECT_EQ(t["steps"].get<int>(), 3);
  EXPECT_EQ(t["out"], model);
  for (const char* f : {"config.json", "weights.pt", "metadata.json"}) {
    EXPECT_TRUE(std::filesystem::exists(model + "/" + f)) << f;
  }
  r = RunCli("embed --json --model " + model + " " + data, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto e = nlohmann::json::parse(r.out);
  EXPECT_EQ(e["size"].get<int>(), 192);  // small preset: max and mean of 96-wide tokens
  EXPECT_GT(e["norm"].get<double>(), 0.0);
  r = RunCli("probe --json --model " + model + " " + data, dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto p = nlohmann::json::parse(r.out);
  EXPECT_EQ(p["yaw_deg"].size(), p["mismatch"].size());
  EXPECT_EQ(p["yaw_deg"].front().get<double>(), -30.0);
  EXPECT_EQ(p["yaw_deg"].back().get<double>(), 30.0);
  EXPECT_EQ(p["robust_scale"].get<double>(), 0.0);  // own-centre tokens: nothing to weigh
  EXPECT_NE(RunCli("embed --model " + dir.File("missing") + " " + data, dir).code, 0);
  EXPECT_NE(RunCli("train --data " + data + " --objective nope --out " + model, dir).code, 0);
}

// `lprnet train --init` without an objective fine-tunes the embedded (lk) model with its own
// recipe; a named one that cannot train it is refused, and what is named wins.
TEST(Cli, AFineTuneOfTheDefaultModelContinuesItsRecipe) {
  lprnet::testing::TempDir dir;
  ASSERT_EQ(RunCli("scene --seed 5 --size 60 " + dir.File("s"), dir).code, 0);
  const std::string data = dir.File("s/lidar.las");  // blocks of the 4 096 points it takes
  const std::string init = std::string(LPRNET_SOURCE_DIR) + "/models/default/5";
  const std::string base = "train --json --steps 1 --batch 1 --data " + data + " --init " + init;
  CliRun r = RunCli(base + " --out " + dir.File("m/1"), dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["objective"], "lk");
  nlohmann::json meta, shipped;
  std::ifstream(dir.File("m/1/metadata.json")) >> meta;
  std::ifstream(init + "/metadata.json") >> shipped;
  EXPECT_EQ(meta["unroll_steps"], shipped["unroll_steps"]);
  EXPECT_EQ(meta["lk_surface_share"], shipped["lk_surface_share"]);
  EXPECT_EQ(meta["lk_surface_reference_m"], shipped["lk_surface_reference_m"]);
  nlohmann::json config, shipped_config;  // and it is served as its model is (three levels)
  std::ifstream(dir.File("m/1/config.json")) >> config;
  std::ifstream(init + "/config.json") >> shipped_config;
  EXPECT_EQ(config["solve_levels"], 3);
  EXPECT_EQ(config, shipped_config);
  EXPECT_EQ(shipped["lk_robust_scale"], 1.0);  // trained as the solver weights its tokens
  EXPECT_EQ(meta["lk_robust_scale"], shipped["lk_robust_scale"]);
  r = RunCli(base +
                 " --unroll-steps 1 --lk-surface-share 0.5 --lk-surface-reference 1 "
                 "--lk-robust-scale 2 --out " +
                 dir.File("m/2"),
             dir);
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream(dir.File("m/2/metadata.json")) >> meta;
  EXPECT_EQ(meta["lk_robust_scale"], 2.0);
  EXPECT_EQ(meta["unroll_steps"], 1);
  EXPECT_EQ(meta["lk_surface_share"], 0.5);
  EXPECT_EQ(meta["lk_surface_reference_m"], 1.0);
  r = RunCli(base + " --objective pose --out " + dir.File("m/3"), dir);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("anchored model trains with the anchor or lk"), std::string::npos) << r.err;
}

}  // namespace

namespace {

// Commands that need no network start without the model runtime, and the default chain loads
// neither torch nor PCL nor GDAL (the loader's own log says what it maps); the learned chain does
// load torch, and a broken model path is its error, not the classical chain's.
TEST(Cli, ClassicalCommandsLoadNoTorchPclOrGdal) {
  lprnet::testing::TempDir dir;
  const std::string scene = dir.File("scene");
  ASSERT_EQ(RunCli("scene --seed 4 --size 70 " + scene, dir).code, 0);
  const std::string pair = "--source " + scene + "/photo.las --target " + scene + "/lidar.las";
  const auto loaded = [](const CliRun& r, const char* lib) {
    return r.err.find(lib) != std::string::npos;
  };
  for (const std::string& args :
       {"info --json " + scene + "/lidar.las", "register --json " + pair}) {
    const CliRun r = RunCli(args, dir, "LD_DEBUG=files");
    ASSERT_EQ(r.code, 0) << args;
    for (const char* lib : {"libtorch", "libpcl_", "libgdal", "lprnet-torch"})
      EXPECT_FALSE(loaded(r, lib)) << args << " loaded " << lib;
  }
  const CliRun learned = RunCli("register --json --learned " + pair, dir, "LD_DEBUG=files");
  ASSERT_EQ(learned.code, 0);
  EXPECT_TRUE(loaded(learned, "libtorch"));
  const std::string broken = "LPRNET_DEFAULT_MODEL=" + dir.File("nowhere");
  EXPECT_EQ(RunCli("register --json " + pair, dir, broken).code, 0);
  const CliRun refused = RunCli("register --learned " + pair, dir, broken);
  EXPECT_NE(refused.code, 0);
  EXPECT_NE(refused.err.find("nowhere"), std::string::npos) << refused.err;
}

TEST(Cli, RegisterContractWithTheEmbeddedModel) {
  lprnet::testing::TempDir dir;
  const std::string scene = dir.File("scene");
  ASSERT_EQ(RunCli("scene --seed 4 --size 70 " + scene, dir).code, 0);
  const std::string fused = dir.File("fused.las"), report = dir.File("report.json");
  const CliRun r = RunCli("register --json --source " + scene + "/photo.las --target " + scene +
                              "/lidar.las -o " + fused + " --report " + report,
                          dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["transform"].size(), 4u);
  for (const auto& row : j["transform"]) ASSERT_EQ(row.size(), 4u);
  EXPECT_DOUBLE_EQ(j["transform"][3][3].get<double>(), 1.0);
  for (const char* key : {"converged", "iterations", "rmse", "ms", "tiles"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_TRUE(j["converged"].is_boolean());
  EXPECT_TRUE(j["iterations"].is_number_integer());
  EXPECT_LE(j["rmse"].get<double>(), j["rmse_initial"].get<double>() + 1e-9);
  EXPECT_EQ(j["quality"]["verdict"], "good") << j["quality"].dump();
  for (const char* key :
       {"inliers_before", "inliers_after", "inlier_rmse_m", "overlap", "constraint", "eigenvalues",
        "weakest", "peak", "coarse_margin", "reasons"})
    EXPECT_TRUE(j["quality"].contains(key)) << key;
  EXPECT_EQ(lprnet::io::ReadCloud(fused).size(),
            lprnet::io::ReadCloud(scene + "/photo.las").size() +
                lprnet::io::ReadCloud(scene + "/lidar.las").size());
  EXPECT_TRUE(std::filesystem::exists(report));
  EXPECT_NE(
      RunCli("register --source " + scene + "/photo.las --target " + dir.File("none.las"), dir)
          .code,
      0);
}

// --learned-without-ground gives the learned solve the non-ground points only (the paper's);
// by default its tiles hold the ground too.
TEST(Cli, TheLearnedSolveSeesTheGroundUnlessToldNotTo) {
  lprnet::testing::TempDir dir;
  const std::string scene = dir.File("scene");
  ASSERT_EQ(RunCli("scene --seed 4 --size 70 " + scene, dir).code, 0);
  auto tile_points = [&](const std::string& flag) {
    const CliRun r = RunCli("register --json --learned --no-refine --accept failed --source " +
                                scene + "/photo.las --target " + scene + "/lidar.las" + flag,
                            dir);
    EXPECT_EQ(r.code, 0) << r.err;
    const auto json = nlohmann::json::parse(r.out);
    std::size_t n = 0;
    for (const auto& t : json["tiles"]) n += t["target_points"].get<std::size_t>();
    return n;
  };
  const std::size_t with = tile_points(""), without = tile_points(" --learned-without-ground");
  EXPECT_GT(without, 0u);
  EXPECT_GT(with, without);
}

TEST(Cli, RegisterReadsAndWritesLaz) {
  lprnet::testing::TempDir dir;
  const std::string scene = dir.File("scene");
  ASSERT_EQ(RunCli("scene --seed 4 --size 70 " + scene, dir).code, 0);
  for (const char* name : {"photo", "lidar"}) {
    const std::string las = scene + "/" + name + ".las";
    ASSERT_EQ(RunCli("convert " + las + " " + scene + "/" + name + ".laz", dir).code, 0);
  }
  const CliRun las = RunCli(
      "register --json --source " + scene + "/photo.las --target " + scene + "/lidar.las", dir);
  const CliRun laz = RunCli("register --json --source " + scene + "/photo.laz --target " + scene +
                                "/lidar.laz -o " + dir.File("fused.laz"),
                            dir);
  ASSERT_EQ(las.code, 0) << las.err;
  ASSERT_EQ(laz.code, 0) << laz.err;
  // The same records give the same registration, and the fused cloud comes out as LAZ.
  EXPECT_EQ(nlohmann::json::parse(las.out)["transform"],
            nlohmann::json::parse(laz.out)["transform"]);
  lprnet::io::LasReader fused(dir.File("fused.laz"));
  EXPECT_TRUE(fused.compressed());
  EXPECT_EQ(fused.remaining(), lprnet::io::ReadCloud(scene + "/photo.las").size() +
                                   lprnet::io::ReadCloud(scene + "/lidar.las").size());
}

// Clouds of two states (Oregon, Indiana): refused before solving, exit 3, nothing written.
TEST(Cli, RegisterExitsThreeOnAFailedVerdictAndWithholdsTheOutput) {
  lprnet::testing::TempDir dir;
  const std::string fused = dir.File("fused.las");
  const std::string pair = "--source " + lprnet::testing::DataFile("lidar/autzen_trim.las") +
                           " --target " + lprnet::testing::DataFile("cross_source/pc.las");
  const CliRun r = RunCli("register --json " + pair + " -o " + fused, dir);
  EXPECT_EQ(r.code, 3) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j["transform"].is_null());
  EXPECT_EQ(j["quality"]["verdict"], "failed");
  EXPECT_FALSE(j["quality"]["solved"].get<bool>());
  EXPECT_NE(j["quality"]["reasons"][0].get<std::string>().find("footprints"), std::string::npos);
  EXPECT_FALSE(j.contains("rmse"));  // nothing measured reads like a measurement
  EXPECT_TRUE(j.contains("output_withheld"));
  EXPECT_FALSE(std::filesystem::exists(fused));
  const CliRun text = RunCli("register " + pair, dir);
  EXPECT_EQ(text.code, 3);
  EXPECT_NE(text.out.find("verdict: failed"), std::string::npos) << text.out;
  EXPECT_EQ(RunCli("register --accept failed " + pair, dir).code, 0);
  EXPECT_NE(RunCli("register --accept fine " + pair, dir).code, 0);
}

}  // namespace

namespace {

// Several target files (issue 13): a folder of tiles registers like the one file they were cut
// from; a tile far from the source is not read, and the report lists what was.
TEST(Cli, RegisterReadsAFolderOfTargetTiles) {
  lprnet::testing::TempDir dir;
  const std::string scene = dir.File("scene");
  ASSERT_EQ(RunCli("scene --seed 3 --size 80 " + scene, dir).code, 0);
  lprnet::io::LasMetadata meta;
  const auto lidar = lprnet::io::ReadCloud(scene + "/lidar.las", {}, &meta);
  const double mid = (lidar.ComputeBounds().min.x() + lidar.ComputeBounds().max.x()) / 2;
  std::vector<bool> west(lidar.size());
  for (std::size_t i = 0; i < lidar.size(); ++i) west[i] = lidar.xyz[i].x() < mid;
  auto part = [&](bool w, double shift) {
    auto c = lidar;
    std::vector<bool> keep(west);
    if (!w) keep.flip();
    c.Filter(keep);
    for (auto& p : c.xyz) p.x() += shift;
    return c;
  };
  std::filesystem::create_directories(dir.File("tiles"));
  lprnet::io::WriteCloud(dir.File("tiles/west.las"), part(true, 0), &meta);
  lprnet::io::WriteCloud(dir.File("tiles/east.las"), part(false, 0), &meta);
  lprnet::io::WriteCloud(dir.File("tiles/far.las"), part(true, 8000), &meta);
  const CliRun one = RunCli(
      "register --json --source " + scene + "/photo.las --target " + scene + "/lidar.las", dir);
  const CliRun tiles = RunCli("register --json --source " + scene + "/photo.las --target " +
                                  dir.File("tiles") + " -o " + dir.File("fused.las"),
                              dir);
  ASSERT_EQ(one.code, 0) << one.err;
  ASSERT_EQ(tiles.code, 0) << tiles.err;
  const auto a = nlohmann::json::parse(one.out), b = nlohmann::json::parse(tiles.out);
  EXPECT_EQ(b["inputs"]["target"].size(), 2u);
  ASSERT_EQ(b["inputs"]["target_skipped"].size(), 1u);
  EXPECT_EQ(b["inputs"]["target_skipped"][0], dir.File("tiles/far.las"));
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) {
      EXPECT_NEAR(a["transform"][r][c].get<double>(), b["transform"][r][c].get<double>(),
                  c == 3 ? 0.01 : 1e-4);
    }
  }
  // The fused output holds the tiles read and the source, not the far tile.
  const auto fused = lprnet::io::ReadCloud(dir.File("fused.las"));
  const auto photo = lprnet::io::ReadCloud(scene + "/photo.las");
  EXPECT_EQ(fused.size(), lidar.size() + photo.size());
  // Two files on the source side are one cloud too.
  EXPECT_EQ(RunCli("register --json --source " + scene + "/photo.las " + scene +
                       "/photo.las --target " + scene + "/lidar.las",
                   dir)
                .code,
            0);
}

// The cross-source bench reads its pair as register does (issue 13): the LiDAR as two tiles in
// a folder gives the figures of the single file.
TEST(Cli, CrossBenchReadsTheTargetAsTiles) {
  lprnet::testing::TempDir dir;
  const std::string pc = lprnet::testing::DataFile("cross_source/pc.las");
  std::filesystem::create_directories(dir.File("tiles"));
  ASSERT_EQ(
      RunCli("convert " + pc + " " + dir.File("tiles/w.las") + " --crop 0,0,627150,1e8", dir).code,
      0);
  ASSERT_EQ(
      RunCli("convert " + pc + " " + dir.File("tiles/e.las") + " --crop 627150,0,1e7,1e8", dir)
          .code,
      0);
  const std::string common = "bench --protocol cross --methods default --json --data " +
                             lprnet::testing::DataDir().string() + " --out ";
  const CliRun one = RunCli(common + dir.File("one"), dir);
  const CliRun tiles =
      RunCli(common + dir.File("tiles_out") + " --target " + dir.File("tiles"), dir);
  ASSERT_EQ(one.code, 0) << one.err;
  ASSERT_EQ(tiles.code, 0) << tiles.err;
  const auto a = nlohmann::json::parse(one.out), b = nlohmann::json::parse(tiles.out);
  EXPECT_EQ(a["inputs"]["target"].size(), 1u);
  EXPECT_EQ(b["inputs"]["target"].size(), 2u);
  EXPECT_NEAR(a["cross"][0]["within_1m"].get<double>(), b["cross"][0]["within_1m"].get<double>(),
              0.02);
  EXPECT_NE(RunCli("bench --protocol paper --target " + pc + " --out " + dir.File("x"), dir).code,
            0);
}

// --transform similarity (issue 13): a simulated pair with a scale error is registered with
// its scale, reported as scale / scale_ppm; rigid reports exactly 1. The simulator and the
// bench take --scale-ppm and score the scale.
TEST(Cli, SimilarityRegistrationReportsTheScale) {
  lprnet::testing::TempDir dir;
  const std::string pair = dir.File("pair");
  const CliRun sim =
      RunCli("simulate --protocol paper --seed 2 --max-rotation 5 --scale-ppm 4000 " +
                 lprnet::testing::DataFile("lidar/Haus29_ID04_FWF_V13_amp.las") + " " + pair,
             dir);
  ASSERT_EQ(sim.code, 0) << sim.err;
  std::ifstream gt_file(pair + "/gt.txt");
  Eigen::Matrix4d gt;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) gt_file >> gt(r, c);
  const double truth_ppm = (std::cbrt(gt.topLeftCorner<3, 3>().determinant()) - 1) * 1e6;
  EXPECT_GT(std::abs(truth_ppm), 100.0);
  EXPECT_LT(std::abs(truth_ppm), 4100.0);
  const std::string files = " --source " + pair + "/source.las --target " + pair + "/target.las";
  const CliRun similar = RunCli("register --json --transform similarity" + files, dir);
  const CliRun rigid = RunCli("register --json" + files, dir);
  ASSERT_EQ(similar.code, 0) << similar.err;
  ASSERT_EQ(rigid.code, 0) << rigid.err;
  const auto s = nlohmann::json::parse(similar.out), r = nlohmann::json::parse(rigid.out);
  EXPECT_NEAR(s["scale_ppm"].get<double>(), truth_ppm, 100.0);
  EXPECT_NEAR(s["scale"].get<double>(), 1 + s["scale_ppm"].get<double>() * 1e-6, 1e-12);
  EXPECT_NEAR(r["scale_ppm"].get<double>(), 0.0, 1e-6);
  EXPECT_NE(RunCli("register --json --transform affine" + files, dir).code, 0);
  const CliRun bench = RunCli(
      "bench --protocol paper --pairs 2 --methods default --scale-ppm 3000 "
      "--transform similarity --json --out " +
          dir.File("b") + " --data " + lprnet::testing::DataDir().string(),
      dir);
  ASSERT_EQ(bench.code, 0) << bench.err;
  const auto b = nlohmann::json::parse(bench.out);
  EXPECT_EQ(b["max_scale_ppm"], 3000.0);
  for (const auto& run : b["runs"]) {
    EXPECT_LT(run["scale_error_ppm"].get<double>(), 300.0);
    // The drawn scale and the estimate, signed, beside their difference.
    const double truth = run["true_scale_ppm"].get<double>();
    EXPECT_GT(std::abs(truth), 1.0);
    EXPECT_LE(std::abs(truth), 3000.0 * 1.01);
    EXPECT_NEAR(std::abs(run["scale_ppm"].get<double>() - truth),
                run["scale_error_ppm"].get<double>(), 1e-6);
  }
}

// Issue 13: a photogrammetric block (its samples are not the LiDAR's points) 3 934 ppm too large
// (`scene --scale-ppm`). ICP's matched pairs barely see that scale; the height matching of a
// block wider than a tile solves it: most of the way on 200 m (docs/BENCHMARKS.md has larger
// blocks), where rigid leaves all of it.
TEST(Cli, ABlocksScaleComesFromItsHeights) {
  lprnet::testing::TempDir dir;
  const std::string files = SceneFiles(
      "--seed 6 --size 200 --buildings 10 --trees 60 --density 3 --photo-density 4 "
      "--scale-ppm 4000",
      dir);
  const Eigen::Matrix4d gt = lprnet::sim::ReadTransform(dir.File("block") + "/gt.txt");
  const double truth = std::cbrt(gt.topLeftCorner<3, 3>().determinant());
  ASSERT_GT(std::abs(truth - 1), 3000e-6);
  // Its scaled truth is a transform the tools read (metrics --gt).
  const CliRun scored = RunCli("metrics --json --gt " + dir.File("block") + "/gt.txt" + files, dir);
  EXPECT_EQ(scored.code, 0) << scored.err;
  const CliRun similar = RunCli("register --json --transform similarity" + files, dir);
  ASSERT_EQ(similar.code, 0) << similar.err;
  const auto s = nlohmann::json::parse(similar.out);
  EXPECT_TRUE(s["surface_matched"].get<bool>());
  const double error = (1 + s["scale_ppm"].get<double>() * 1e-6) / truth - 1;
  EXPECT_LT(std::abs(error), 0.3 * std::abs(truth - 1)) << s["scale_ppm"];
  // Piecewise: one scale for the block (from the whole-block solve), each cell rigid on top.
  const CliRun cells =
      RunCli("register --json --transform similarity --piecewise 100" + files, dir);
  ASSERT_EQ(cells.code, 0) << cells.err;
  const auto c = nlohmann::json::parse(cells.out);
  const double shared = c["scale_ppm"].get<double>();
  EXPECT_LT(std::abs((1 + shared * 1e-6) / truth - 1), 0.3 * std::abs(truth - 1)) << shared;
  ASSERT_FALSE(c["piecewise"]["cells"].empty());
  for (const auto& cell : c["piecewise"]["cells"]) {
    Eigen::Matrix4d t;
    for (int i = 0; i < 16; ++i) t(i / 4, i % 4) = cell["transform"][i / 4][i % 4].get<double>();
    EXPECT_NEAR((std::cbrt(t.topLeftCorner<3, 3>().determinant()) - 1) * 1e6, shared, 1.0);
  }
  // The bench's generated scenes carry the scale error too.
  const CliRun bench = RunCli(
      "bench --protocol scene --scene-size 200 --pairs 1 --seed 6 --methods default "
      "--scale-ppm 4000 --transform similarity --json --out " +
          dir.File("b"),
      dir);
  ASSERT_EQ(bench.code, 0) << bench.err;
  const auto run = nlohmann::json::parse(bench.out)["runs"][0];
  EXPECT_GT(std::abs(run["true_scale_ppm"].get<double>()), 100.0);
  EXPECT_LT(run["scale_error_ppm"].get<double>(),
            0.3 * std::abs(run["true_scale_ppm"].get<double>()));
}

// Issue 13: a bending block cell by cell; every cell is reported and -o holds the warped source
// fused with the target.
TEST(Cli, PiecewiseRegistrationReportsEveryCellAndWritesTheWarpedFusion) {
  lprnet::testing::TempDir dir;
  const std::string files = SceneFiles(
      "--seed 5 --size 160 --buildings 4 --trees 30 --density 2 --photo-density 1.5 "
      "--doming 0.5 --drift 2 --max-rotation 2 --max-translation 1",
      dir);
  const std::string block = dir.File("block");
  const std::string fused = dir.File("fused.las");
  const CliRun run = RunCli("register --json --piecewise 80 -o " + fused + files, dir);
  ASSERT_EQ(run.code, 0) << run.err;
  const auto j = nlohmann::json::parse(run.out);
  ASSERT_TRUE(j.contains("piecewise"));
  const auto& p = j["piecewise"];
  EXPECT_EQ(p["grid"]["nx"], 2);
  EXPECT_EQ(p["grid"]["ny"], 2);
  ASSERT_EQ(p["cells"].size(), 4u);
  int counted = 0;
  for (const auto& c : p["cells"]) {
    const std::string status = c["status"];
    EXPECT_TRUE(status == "solved" || status == "rejected" || status == "empty") << status;
    counted += status == "solved";
    EXPECT_EQ(c["transform"].size(), 4u);
    EXPECT_GT(c["source_points"].get<int>(), 0);
  }
  EXPECT_EQ(p["solved"], counted);
  EXPECT_GE(counted, 3);
  EXPECT_LT(p["dsm_median_abs_m"].get<double>(), p["dsm_median_abs_m_rigid"].get<double>());
  EXPECT_EQ(p["dsm_source_cells"], "mean");  // the scene's photogrammetry is a surface model
  EXPECT_EQ(j["output"], fused);
  const auto photo = lprnet::io::ReadCloud(block + "/photo.las");
  const auto lidar = lprnet::io::ReadCloud(block + "/lidar.las");
  EXPECT_EQ(lprnet::io::ReadCloud(fused).size(), photo.size() + lidar.size());
  const CliRun text = RunCli("register --piecewise 80" + files, dir);
  ASSERT_EQ(text.code, 0) << text.err;
  EXPECT_NE(text.out.find("piecewise: 4 cells"), std::string::npos) << text.out;
  EXPECT_NE(RunCli("register --piecewise -5" + files, dir).code, 0);
}

// A seeded mini-bench: the JSON schema scripts rely on, the Markdown and the chart.
TEST(Cli, BenchJsonSchemaIsStable) {
  lprnet::testing::TempDir dir;
  const std::string data = lprnet::testing::DataDir().string();
  lprnet::testing::DataFile("lidar/autzen_trim.las");
  const CliRun r =
      RunCli("bench --protocol paper --pairs 2 --seed 1000 --methods default,icp --out " +
                 dir.File("b") + " --data " + data + " --json",
             dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["protocol"], "paper");
  EXPECT_EQ(j["pairs"], 2);
  ASSERT_EQ(j["methods"].size(), 2u);
  for (const auto& row : j["methods"]) {
    for (const char* key : {"method", "pairs", "strict", "loose", "median_rre_deg", "median_rte_m",
                            "rmse_t", "median_ms"})
      EXPECT_TRUE(row.contains(key)) << key;
    EXPECT_GE(row["strict"].get<double>(), 0.0);
    EXPECT_LE(row["strict"].get<double>(), row["loose"].get<double>());
  }
  EXPECT_EQ(j["runs"].size(), 4u);
  for (const char* f : {"bench.json", "bench.md", "bench.png"})
    EXPECT_TRUE(std::filesystem::exists(dir.path() / "b" / f)) << f;
  // The same seed gives the same result.
  const CliRun again = RunCli(
      "bench --protocol paper --pairs 2 --seed 1000 --methods default,icp "
      "--out " +
          dir.File("c") + " --data " + data + " --json",
      dir);
  const auto k = nlohmann::json::parse(again.out);
  EXPECT_EQ(k["methods"][0]["strict"], j["methods"][0]["strict"]);
  EXPECT_EQ(k["runs"][0]["rre_deg"], j["runs"][0]["rre_deg"]);
  EXPECT_NE(RunCli("bench --protocol nope --out " + dir.File("d"), dir).code, 0);
}

// `start` scores the pairs as simulated: the misalignment the registered rows must reduce.
TEST(Cli, BenchStartScoresTheMisalignmentItself) {
  lprnet::testing::TempDir dir;
  const std::string data = lprnet::testing::DataDir().string();
  const CliRun r =
      RunCli("bench --protocol paper --pairs 2 --seed 1000 --methods start,default --out " +
                 dir.File("b") + " --data " + data + " --json",
             dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["runs"].size(), 4u);
  for (int k = 0; k < 2; ++k) {
    const auto& start = j["runs"][2 * k];
    const auto& registered = j["runs"][2 * k + 1];
    ASSERT_EQ(start["method"], "start");
    EXPECT_EQ(start["ms"].get<double>(), 0.0);
    EXPECT_GT(start["rre_deg"].get<double>() + start["rte_m"].get<double>(), 0.2);
    EXPECT_LT(registered["rre_deg"].get<double>(), start["rre_deg"].get<double>());
    EXPECT_LT(registered["rte_m"].get<double>(), start["rte_m"].get<double>());
    for (const auto* run : {&start, &registered}) {
      const double h = (*run)["rte_horizontal_m"], v = (*run)["rte_vertical_m"];
      EXPECT_NEAR(std::hypot(h, v), (*run)["rte_m"].get<double>(), 1e-9);
    }
  }
}

// --pairs-out writes each pair as `lprnet simulate` does, so one run can be reproduced with
// `lprnet register`: the truth is the misalignment `start` scored, and registering the written
// clouds lands where the bench's own run did (the files hold millimetres, not doubles).
TEST(Cli, BenchWritesItsPairsForRegisterToReproduce) {
  lprnet::testing::TempDir dir;
  const std::string pairs = dir.File("pairs");
  const auto j = BenchJson(
      "--protocol hetero --pairs 2 --seed 1000 --methods start,default --pairs-out " + pairs, "b",
      dir);
  ASSERT_EQ(j["runs"].size(), 4u);
  const auto angle_deg = [](const Eigen::Matrix3d& r) {
    return std::acos(std::clamp((r.trace() - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
  };
  for (int k = 0; k < 2; ++k) {
    const std::string pair = pairs + "/pair_00" + std::to_string(k);
    std::ifstream gt_file(pair + "/gt.txt");
    Eigen::Matrix4d gt;
    for (int i = 0; i < 16; ++i) ASSERT_TRUE(gt_file >> gt(i / 4, i % 4)) << pair;
    EXPECT_NEAR(angle_deg(gt.topLeftCorner<3, 3>()), j["runs"][2 * k]["rre_deg"].get<double>(),
                1e-6);
    const CliRun r = RunCli(
        "register --json --source " + pair + "/source.las --target " + pair + "/target.las", dir);
    ASSERT_EQ(r.code, 0) << r.err;
    const auto reg = nlohmann::json::parse(r.out);
    Eigen::Matrix3d est;
    for (int i = 0; i < 9; ++i) est(i / 3, i % 3) = reg["transform"][i / 3][i % 3].get<double>();
    const double rre = angle_deg(est.transpose() * gt.topLeftCorner<3, 3>());
    EXPECT_NEAR(rre, j["runs"][2 * k + 1]["rre_deg"].get<double>(), 0.05) << pair;
  }
  const CliRun cross = RunCli(
      "bench --protocol cross --methods start --out " + dir.File("c") + " --pairs-out " + pairs,
      dir);
  EXPECT_NE(cross.code, 0);
  EXPECT_NE(cross.err.find("--pairs-out"), std::string::npos) << cross.err;
  const CliRun quality = RunCli(
      "bench --protocol quality --pairs 2 --out " + dir.File("q") + " --pairs-out " + pairs, dir);
  EXPECT_NE(quality.code, 0);
  EXPECT_NE(quality.err.find("--pairs-out"), std::string::npos) << quality.err;
}

// A learned method's runs carry the learned stage's own time and tile count (the per-tile
// cost the benchmarks report), a classical run neither; every registered run its verdict.
TEST(Cli, BenchRunsCarryTheLearnedSolvesTimeAndTiles) {
  lprnet::testing::TempDir dir;
  const auto j =
      BenchJson("--protocol paper --pairs 1 --seed 1000 --methods default,lprnet-alone", "b", dir);
  ASSERT_EQ(j["runs"].size(), 2u);
  EXPECT_FALSE(j["runs"][0].contains("solve_ms"));
  for (const auto& run : j["runs"]) {
    const std::string verdict = run["verdict"];
    EXPECT_TRUE(verdict == "good" || verdict == "uncertain" || verdict == "failed") << verdict;
  }
  const auto& learned = j["runs"][1];
  ASSERT_EQ(learned["method"], "lprnet-alone");
  EXPECT_GE(learned["tiles"].get<int>(), 1);
  EXPECT_GT(learned["solve_ms"].get<double>(), 0.0);
  EXPECT_LT(learned["solve_ms"].get<double>(), learned["ms"].get<double>());
}

// --clouds cuts the pairs from the named files (the user's own), recorded with the result:
// naming the shipped three reproduces the default pairs, one other file gives other pairs.
TEST(Cli, BenchCutsItsPairsFromTheNamedClouds) {
  lprnet::testing::TempDir dir;
  const std::string data = lprnet::testing::DataDir().string();
  auto bench = [&](const std::string& name, const std::string& extra) {
    return BenchJson("--protocol paper --pairs 2 --methods start" + extra, name, dir);
  };
  const std::string autzen = data + "/lidar/autzen_trim.las", pc = data + "/cross_source/pc.las",
                    haus = data + "/lidar/Haus29_ID04_FWF_V13_amp.las";
  const auto shipped = bench("a", "");
  const auto named = bench("b", " --clouds " + autzen + " " + pc + " " + haus);
  const auto other = bench("c", " --clouds " + pc);
  EXPECT_EQ(shipped["clouds"], nlohmann::json({autzen, pc, haus}));
  EXPECT_EQ(other["clouds"], nlohmann::json({pc}));
  ASSERT_EQ(shipped["runs"].size(), 2u);
  ASSERT_EQ(other["runs"].size(), 2u);
  for (int k = 0; k < 2; ++k) {
    EXPECT_EQ(named["runs"][k]["rte_m"], shipped["runs"][k]["rte_m"]) << k;
    // The same seed's misalignment, about another tile's centroid on pair 0 (autzen there).
    EXPECT_EQ(other["runs"][k]["rre_deg"], shipped["runs"][k]["rre_deg"]) << k;
  }
  EXPECT_NE(other["runs"][0]["rte_m"], shipped["runs"][0]["rte_m"]);
  EXPECT_EQ(other["runs"][1]["rte_m"], shipped["runs"][1]["rte_m"]);  // pc.las in both
  const CliRun cross = RunCli(
      "bench --protocol cross --methods start --out " + dir.File("d") + " --clouds " + pc, dir);
  EXPECT_NE(cross.code, 0);
  EXPECT_NE(cross.err.find("--clouds"), std::string::npos) << cross.err;
  const CliRun quality =
      RunCli("bench --protocol quality --pairs 2 --out " + dir.File("e") + " --clouds " + pc, dir);
  EXPECT_NE(quality.code, 0);
  EXPECT_NE(quality.err.find("--clouds"), std::string::npos) << quality.err;
  // A cloud too small to cut a tile from is refused by name, before any pair is made.
  const std::string bunny = data + "/bunny/bun0.pcd";
  const CliRun small = RunCli("bench --protocol paper --pairs 1 --methods start --out " +
                                  dir.File("f") + " --clouds " + bunny,
                              dir);
  EXPECT_NE(small.code, 0);
  EXPECT_NE(small.err.find(bunny + ": 397 points"), std::string::npos) << small.err;
}

// --max-rotation / --max-translation bound the simulated misalignment (a solver's basin) and
// are recorded with the result.
TEST(Cli, BenchMisalignmentRangeBoundsTheStart) {
  lprnet::testing::TempDir dir;
  const auto j =
      BenchJson("--protocol paper --pairs 4 --methods start --max-rotation 2 --max-translation 0.3",
                "b", dir);
  EXPECT_EQ(j["max_rotation_deg"], 2.0);
  EXPECT_EQ(j["max_translation_m"], 0.3);
  ASSERT_EQ(j["runs"].size(), 4u);
  double largest = 0;
  for (const auto& run : j["runs"]) {
    EXPECT_LE(run["rre_deg"].get<double>(), 2.0 + 1e-9);
    largest = std::max(largest, run["rre_deg"].get<double>());
  }
  EXPECT_GT(largest, 0.1);
  std::ifstream md(dir.path() / "b" / "bench.md");
  const std::string text((std::istreambuf_iterator<char>(md)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("up to 2 deg and 0.3 m"), std::string::npos) << text;
  EXPECT_NE(RunCli("bench --protocol paper --max-rotation 120 --out " + dir.File("c"), dir).code,
            0);
}

// The verdict's calibration bench: every kind of pair per seed, halves, the bounds it chose.
TEST(Cli, QualityBenchCalibratesOnOneHalfAndReportsTheOther) {
  lprnet::testing::TempDir dir;
  const CliRun r = RunCli("bench --protocol quality --pairs 2 --out " + dir.File("q") + " --data " +
                              lprnet::testing::DataDir().string() + " --json",
                          dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["protocol"], "quality");
  ASSERT_EQ(j["runs"].size(), 16u);  // paper, hetero, surface and five negative kinds, twice
  int held_out = 0, negatives_good = 0;
  for (const auto& run : j["runs"]) {
    held_out += run["held_out"].get<bool>();
    const bool negative = run["class"].get<std::string>().rfind("negative", 0) == 0;
    negatives_good += negative && run["verdict"] == "good";
    for (const char* key : {"kind", "class", "verdict", "verdict_calibrated", "solved"})
      EXPECT_TRUE(run.contains(key)) << key;
  }
  EXPECT_EQ(held_out, 8);
  EXPECT_EQ(negatives_good, 0);
  for (const char* key : {"good_inliers", "good_margin", "good_constraint"}) {
    EXPECT_TRUE(j["calibrated"][key].is_number()) << key;
    EXPECT_TRUE(j["shipped"][key].is_number()) << key;
  }
  std::ifstream md(dir.path() / "q" / "bench.md");
  const std::string text((std::istreambuf_iterator<char>(md)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("Held-out half"), std::string::npos);
}

}  // namespace

namespace {

// The learned comparison methods run with their shipped shared-MLP models.
TEST(Cli, FmrAndPointNetLkUseTheirShippedModels) {
  lprnet::testing::TempDir dir;
  ASSERT_EQ(RunCli("scene --seed 5 --size 60 " + dir.File("s"), dir).code, 0);
  for (const std::string method : {"fmr", "pointnetlk"}) {
    const CliRun r = RunCli("register --method " + method + " --json --source " +
                                dir.File("s/photo.las") + " --target " + dir.File("s/lidar.las"),
                            dir);
    ASSERT_EQ(r.code, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["method"], method);
    EXPECT_FALSE(j["tiles"].empty()) << method;  // the learned tile solve ran
  }
}

}  // namespace
