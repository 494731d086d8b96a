#pragma once
// Atomic output: a file either exists complete at its final path or not at all. Every writer of
// ipress goes through here: the content goes to <path>.tmp, which is renamed onto path when it is
// complete; on any error (or an exception unwinding past an uncommitted AtomicOutput) the
// temporary is removed and path is left as it was.
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace ipress {

/// Writes text to `path` + ".tmp" and renames it onto path. Throws ipress::Error naming the file if
/// it cannot be written or renamed; the temporary file is removed then, and path is untouched.
void write_text_atomic(const std::filesystem::path& path, const std::string& text);
/// The same for bytes.
void write_bytes_atomic(const std::filesystem::path& path, const std::vector<uint8_t>& bytes);
/// The same for a file made of several byte ranges in order (a safetensors header and its
/// tensors), written one after another instead of joined into one buffer first.
void write_pieces_atomic(const std::filesystem::path& path, const std::vector<std::string_view>& pieces);
/// Several files, all or none: every temporary is written before the first rename, and a failure
/// removes all the temporaries (a rename failing midway can leave the earlier files renamed).
void write_texts_atomic(const std::vector<std::pair<std::filesystem::path, std::string>>& files);

/// A file written by someone else (HDF5, a safetensors writer, several steps) under a temporary
/// name: write to tmp(), then commit(). Destroyed uncommitted, it removes tmp().
class AtomicOutput {
 public:
  /// How the temporary is named: <path>.tmp, or (for writers that choose the format from the
  /// extension, such as OpenCV's video writer) dir/<stem>.tmp<extension>.
  enum class TmpName { Suffix, BeforeExtension };
  /// what names the writer in errors ("collect", "write_spectrogram_h5"). Removes a stale tmp().
  AtomicOutput(std::filesystem::path path, std::string what, TmpName naming = TmpName::Suffix);
  ~AtomicOutput();
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  const std::filesystem::path& path() const { return path_; }
  const std::filesystem::path& tmp() const { return tmp_; }
  /// Renames tmp() onto path(). Throws ipress::Error naming both if tmp() is missing or the rename
  /// fails (tmp() is removed then).
  void commit();
  /// Removes tmp() now (idempotent; never throws).
  void discard() noexcept;

 private:
  std::filesystem::path path_, tmp_;
  std::string what_;
  bool done_ = false;
};

}  // namespace ipress
