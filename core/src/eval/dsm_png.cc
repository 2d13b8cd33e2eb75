// DSM difference heat maps through libpng.
#include <png.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "lprnet/eval/metrics.h"

namespace lprnet::eval {

void WriteRgbPng(const std::string& path, int width, int height, const std::vector<uint8_t>& rgb) {
  if (width <= 0 || height <= 0 || rgb.size() != static_cast<std::size_t>(width) * height * 3)
    throw std::invalid_argument("WriteRgbPng: image size does not match its pixels");
  const std::string temp = path + ".tmp-" + std::to_string(::getpid());
  FILE* f = std::fopen(temp.c_str(), "wb");
  if (!f) throw std::runtime_error("cannot create '" + path + "'");
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    std::fclose(f);
    std::remove(temp.c_str());
    throw std::runtime_error("writing PNG '" + path + "' failed");
  }
  png_init_io(png, f);
  png_set_IHDR(png, info, width, height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int j = 0; j < height; ++j)
    png_write_row(png, &rgb[static_cast<std::size_t>(j) * width * 3]);
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  const bool ok = std::fclose(f) == 0;
  if (!ok || std::rename(temp.c_str(), path.c_str()) != 0) {
    std::remove(temp.c_str());
    throw std::runtime_error("cannot write '" + path + "'");
  }
}

void WriteDsmDifferencePng(const std::string& path, const std::vector<DsmGrid>& panels,
                           double clip_m) {
  if (panels.empty()) throw std::invalid_argument("no DSM grid to draw");
  constexpr int kGap = 4;
  int width = 0, height = 0;
  for (const auto& p : panels) {
    width += p.width + (width ? kGap : 0);
    height = std::max(height, p.height);
  }
  if (width <= 0 || height <= 0) throw std::invalid_argument("empty DSM grid");
  std::vector<uint8_t> rgb(static_cast<std::size_t>(width) * height * 3, 255);
  int left = 0;
  for (const auto& p : panels) {
    for (int j = 0; j < p.height; ++j) {
      for (int i = 0; i < p.width; ++i) {
        const double d = p.z[static_cast<std::size_t>(j) * p.width + i];
        // North up: grid row 0 is the southern edge, image row 0 is the top.
        uint8_t* px = &rgb[(static_cast<std::size_t>(height - 1 - j) * width + left + i) * 3];
        if (std::isnan(d)) {
          px[0] = px[1] = px[2] = 160;
          continue;
        }
        const double t = std::clamp(d / clip_m, -1.0, 1.0);
        const auto fade = static_cast<uint8_t>(255 * (1.0 - std::abs(t)));
        px[0] = t < 0 ? fade : 255;
        px[1] = fade;
        px[2] = t > 0 ? fade : 255;
      }
    }
    left += p.width + kGap;
  }
  WriteRgbPng(path, width, height, rgb);
}

}  // namespace lprnet::eval
