// Small files (reports, job state, the DEFAULT pointer) written whole or not at all.
#pragma once

#include <string>

namespace lprnet::io {

/// Writes `contents` to a temporary file beside `path`, fsyncs it and renames it into place:
/// readers see the old file or the new one, never a part. Throws io::IoError with the reason.
void WriteFileAtomically(const std::string& path, const std::string& contents);

}  // namespace lprnet::io
