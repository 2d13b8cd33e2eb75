// Writes the fuzzers' seed corpora with lprnet's own writer: three points in each LAS point
// format 0-10, and seven points in LAZ (every format; chunks of two points)
// (`lprnet_fuzz_seeds tests/fuzz/corpus tests/fuzz/corpus_laz`).
#include <string>
#include "lprnet/io/las.h"
lprnet::cloud::PointCloud Seed(int pf, int n) {
  lprnet::cloud::PointCloud c;
  for (int i = 0; i < n; ++i) {
    c.xyz.emplace_back(500000 + i, 5800000 + 2 * i, 100 + i * i);
    c.intensity.push_back(static_cast<uint16_t>(1 + 7 * i));
    c.return_number.push_back(static_cast<uint8_t>(1 + i % 2));
    c.number_of_returns.push_back(2);
    c.classification.push_back(static_cast<uint8_t>(i % 3 ? 2 : 6));
    c.flags.push_back(static_cast<uint8_t>(pf >= 6 ? (i % 4) << 4 : i % 2));
    if (pf == 1 || pf >= 3) c.gps_time.push_back(1 + 0.5 * i * (i % 3));
    if (pf == 2 || pf == 3 || pf == 5 || pf == 7 || pf == 8 || pf == 10) {
      c.rgb.push_back({static_cast<uint16_t>(i), static_cast<uint16_t>(2 * i), 300});
    }
    if (pf == 8 || pf == 10) c.nir.push_back(static_cast<uint16_t>(i * 1000));
  }
  if (pf == 4 || pf == 5 || pf == 9 || pf == 10) c.waveform.assign(n * 29, 7);
  return c;
}

int main(int argc, char** argv) {
  for (int pf = 0; pf <= 10; ++pf) {
    lprnet::cloud::PointCloud c = Seed(pf, 3);
    if (pf % 4 == 1) {
      c.crs.epsg = 32633;
    }
    lprnet::io::LasWriteOptions o;
    o.point_format = pf;
    o.version_minor = pf >= 6 ? 4 : (pf >= 4 ? 3 : (pf >= 2 ? 2 : pf));
    if (pf == 6) o.vlrs.push_back({"fuzz", 1, "evlr", {1, 2, 3, 4}, true});
    lprnet::io::WriteLas(std::string(argv[1]) + "/pf" + std::to_string(pf) + ".las", c, o);
  }
  if (argc < 3) return 0;
  for (int pf = 0; pf <= 10; ++pf) {
    lprnet::io::LasWriteOptions o;
    o.point_format = pf;
    o.compress = true;
    o.laz_chunk_size = 2;
    lprnet::cloud::PointCloud c = Seed(pf, 7);
    for (std::size_t i = 0; i < c.waveform.size(); ++i) {  // packets that change
      c.waveform[i] = static_cast<uint8_t>(i / 29 + i % 29);
    }
    lprnet::io::WriteLas(std::string(argv[2]) + "/pf" + std::to_string(pf) + ".laz", c, o);
  }
}
