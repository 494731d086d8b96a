#pragma once
// Atomic text output: a report, log or record either exists complete or not at all.
#include <filesystem>
#include <string>

namespace ipress {

/// Writes text to `path` + ".tmp" and renames it onto path. Throws ipress::Error naming the file if
/// it cannot be written or renamed; the temporary file is removed then, and path is untouched.
void write_text_atomic(const std::filesystem::path& path, const std::string& text);

}  // namespace ipress
