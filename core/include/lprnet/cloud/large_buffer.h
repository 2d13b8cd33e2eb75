// Large buffers backed by transparent huge pages: on a VM a fresh gigabyte in 4 KiB pages costs
// ~250k page faults (about a second), in 2 MiB pages ~500. Survey blocks copy and sort buffers
// of that size in every stage.
#pragma once

#include <cstddef>
#include <vector>

namespace lprnet::cloud {

/// Asks the kernel for huge pages over the whole 2 MiB pages inside [data, data + bytes); call
/// it before the memory is first touched. Does nothing below 8 MiB.
void AdviseHugePages(const void* data, std::size_t bytes);

/// `v` holding n value-initialised elements in fresh, huge-page-advised storage.
template <typename T, typename A>
void ResizeLarge(std::vector<T, A>& v, std::size_t n) {
  std::vector<T, A> fresh;
  fresh.reserve(n);
  AdviseHugePages(fresh.data(), n * sizeof(T));
  fresh.resize(n);
  v.swap(fresh);
}

/// `v` made a copy of `from` in fresh, huge-page-advised storage.
template <typename T, typename A>
void CopyLarge(const std::vector<T, A>& from, std::vector<T, A>& v) {
  std::vector<T, A> fresh;
  fresh.reserve(from.size());
  AdviseHugePages(fresh.data(), from.size() * sizeof(T));
  fresh.assign(from.begin(), from.end());
  v.swap(fresh);
}

}  // namespace lprnet::cloud
