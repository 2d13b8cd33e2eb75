#include "byte_io.h"

#include <unistd.h>

#include <cerrno>
#include <filesystem>

#include "lprnet/io/atomic_file.h"
#include "lprnet/io/error.h"

namespace lprnet::io::detail {

AtomicFile::AtomicFile(const std::string& path)
    : path_(path), temp_(path + ".tmp-" + std::to_string(::getpid())) {
  file_ = std::fopen(temp_.c_str(), "wb");
  if (!file_) {
    throw IoError("cannot create '" + path + "': " + std::strerror(errno));
  }
  std::setvbuf(file_, nullptr, _IOFBF, 1 << 20);
}

AtomicFile::~AtomicFile() {
  if (file_) {
    std::fclose(file_);
    std::remove(temp_.c_str());
  }
}

void AtomicFile::Write(const void* data, std::size_t n) {
  if (n && std::fwrite(data, 1, n, file_) != n) {
    throw IoError("writing '" + path_ + "' failed: " + std::strerror(errno));
  }
}

void AtomicFile::WriteAt(uint64_t offset, const void* data, std::size_t n) {
  const long here = std::ftell(file_);
  if (std::fseek(file_, static_cast<long>(offset), SEEK_SET) != 0) {
    throw IoError("seeking in '" + path_ + "' failed: " + std::strerror(errno));
  }
  Write(data, n);
  std::fseek(file_, here, SEEK_SET);
}

void AtomicFile::Commit() {
  const bool ok = std::fflush(file_) == 0 && ::fsync(::fileno(file_)) == 0;
  const int err = errno;
  std::fclose(file_);
  file_ = nullptr;
  if (!ok) {
    std::remove(temp_.c_str());
    throw IoError("writing '" + path_ + "' failed: " + std::strerror(err));
  }
  std::error_code ec;
  std::filesystem::rename(temp_, path_, ec);
  if (ec) {
    std::remove(temp_.c_str());
    throw IoError("cannot move output into place at '" + path_ + "': " + ec.message());
  }
}

}  // namespace lprnet::io::detail

namespace lprnet::io {

void WriteFileAtomically(const std::string& path, const std::string& contents) {
  detail::AtomicFile out(path);
  out.Write(contents.data(), contents.size());
  out.Commit();
}

}  // namespace lprnet::io
