// The parsers that read by path get each input as a file in a private folder (/dev/shm when it
// exists), rewritten in place for every run.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

namespace lprnet::fuzz {

/// Writes the input to a per-process file with the given extension; returns its path.
inline std::string AsFile(const uint8_t* data, std::size_t size, const char* extension) {
  static const std::string path = std::string(access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp") +
                                  "/lprnet-fuzz-" + std::to_string(::getpid()) + extension;
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return path;
  if (size) std::fwrite(data, 1, size, f);
  std::fclose(f);
  return path;
}

}  // namespace lprnet::fuzz
