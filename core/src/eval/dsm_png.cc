// DSM difference heat maps through libpng.
#include <png.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "lprnet/eval/metrics.h"
#include "lprnet/io/atomic_file.h"

namespace lprnet::eval {

namespace {

// libpng writes into memory; the file is then written whole or not at all.
void Append(png_structp png, png_bytep data, png_size_t n) {
  auto* out = static_cast<std::string*>(png_get_io_ptr(png));
  out->append(reinterpret_cast<const char*>(data), n);
}

}  // namespace

void WriteRgbPng(const std::string& path, int width, int height, const std::vector<uint8_t>& rgb) {
  if (width <= 0 || height <= 0 || rgb.size() != static_cast<std::size_t>(width) * height * 3)
    throw std::invalid_argument("WriteRgbPng: image size does not match its pixels");
  std::string bytes;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    throw std::runtime_error("encoding PNG '" + path + "' failed");
  }
  png_set_write_fn(png, &bytes, &Append, nullptr);
  png_set_IHDR(png, info, width, height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int j = 0; j < height; ++j)
    png_write_row(png, &rgb[static_cast<std::size_t>(j) * width * 3]);
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  io::WriteFileAtomically(path, bytes);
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
