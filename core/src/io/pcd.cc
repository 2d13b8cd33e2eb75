// PCD written by PCL's writer; part of the lprnet-pcl module (common/modules.h). Reading is
// lprnet's own (pcd_reader.cc).
#include <pcl/PCLPointCloud2.h>
#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <filesystem>

#include "../modules/pcl_impl.h"
#include "lprnet/io/error.h"
#include "lprnet/io/formats.h"

namespace lprnet::io {

void WritePcdFile(const std::string& path, const cloud::PointCloud& c) {
  c.CheckConsistent();
  pcl::PCLPointCloud2 pc;
  uint32_t offset = 0;
  auto add = [&](const char* name, uint8_t type, uint32_t size) {
    pcl::PCLPointField f;
    f.name = name;
    f.offset = offset;
    f.datatype = type;
    f.count = 1;
    pc.fields.push_back(f);
    offset += size;
  };
  add("x", pcl::PCLPointField::FLOAT64, 8);
  add("y", pcl::PCLPointField::FLOAT64, 8);
  add("z", pcl::PCLPointField::FLOAT64, 8);
  if (!c.intensity.empty()) add("intensity", pcl::PCLPointField::FLOAT32, 4);
  if (!c.rgb.empty()) add("rgb", pcl::PCLPointField::FLOAT32, 4);  // PCL's packed 8-bit colour
  if (!c.classification.empty()) add("label", pcl::PCLPointField::UINT32, 4);
  pc.point_step = offset;
  pc.width = static_cast<uint32_t>(c.size());
  pc.height = 1;
  pc.is_dense = true;
  pc.row_step = pc.point_step * pc.width;
  pc.data.resize(static_cast<std::size_t>(pc.row_step));
  for (std::size_t i = 0; i < c.size(); ++i) {
    uint8_t* p = pc.data.data() + i * pc.point_step;
    std::memcpy(p, c.xyz[i].data(), 24);
    uint32_t o = 24;
    if (!c.intensity.empty()) {
      const float v = c.intensity[i];
      std::memcpy(p + o, &v, 4);
      o += 4;
    }
    if (!c.rgb.empty()) {
      const uint32_t packed = (uint32_t{c.rgb[i][0]} >> 8) << 16 |
                              (uint32_t{c.rgb[i][1]} >> 8) << 8 | (uint32_t{c.rgb[i][2]} >> 8);
      std::memcpy(p + o, &packed, 4);
      o += 4;
    }
    if (!c.classification.empty()) {
      const uint32_t v = c.classification[i];
      std::memcpy(p + o, &v, 4);
    }
  }
  const std::string temp = path + ".tmp-" + std::to_string(::getpid());
  pcl::PCDWriter writer;
  if (writer.writeBinary(temp, pc) != 0) {
    std::remove(temp.c_str());
    throw IoError("cannot write '" + path + "'");
  }
  std::error_code ec;
  std::filesystem::rename(temp, path, ec);
  if (ec) {
    std::remove(temp.c_str());
    throw IoError("cannot move output into place at '" + path + "': " + ec.message());
  }
}

}  // namespace lprnet::io

namespace lprnet::detail {

void WritePcdWithPcl(const std::string& path, const cloud::PointCloud& cloud) {
  io::WritePcdFile(path, cloud);
}

}  // namespace lprnet::detail
