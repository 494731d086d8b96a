#include "ipress/base/atomic_file.h"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <memory>
#include <system_error>

#include "ipress/base/error.h"

namespace ipress {
namespace {

void write_tmp(const AtomicOutput& out, const std::vector<std::string_view>& pieces) {
  std::ofstream f(out.tmp(), std::ios::binary | std::ios::trunc);
  for (const std::string_view piece : pieces)
    if (f && !piece.empty()) f.write(piece.data(), static_cast<std::streamsize>(piece.size()));
  if (f) f.flush();
  if (!f) {
    const int err = errno;
    throw Error(out.path().string() + ": cannot write " + out.tmp().string() + (err ? std::string(": ") + std::strerror(err) : ""));
  }
}

void write_atomic(const std::filesystem::path& path, const std::vector<std::string_view>& pieces) {
  AtomicOutput out(path, path.string());
  write_tmp(out, pieces);
  out.commit();
}

}  // namespace

void write_text_atomic(const std::filesystem::path& path, const std::string& text) { write_atomic(path, {text}); }

void write_bytes_atomic(const std::filesystem::path& path, const std::vector<uint8_t>& bytes) {
  write_atomic(path, {std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size())});
}

void write_pieces_atomic(const std::filesystem::path& path, const std::vector<std::string_view>& pieces) {
  write_atomic(path, pieces);
}

void write_texts_atomic(const std::vector<std::pair<std::filesystem::path, std::string>>& files) {
  std::vector<std::unique_ptr<AtomicOutput>> outs;
  for (const auto& [path, text] : files) {
    outs.push_back(std::make_unique<AtomicOutput>(path, path.string()));
    write_tmp(*outs.back(), {text});
  }
  for (auto& out : outs) out->commit();
}

namespace {
std::filesystem::path tmp_name(const std::filesystem::path& path, AtomicOutput::TmpName naming) {
  if (naming == AtomicOutput::TmpName::Suffix) return path.string() + ".tmp";
  return path.parent_path() / (path.stem().string() + ".tmp" + path.extension().string());
}
}  // namespace

AtomicOutput::AtomicOutput(std::filesystem::path path, std::string what, TmpName naming)
    : path_(std::move(path)), tmp_(tmp_name(path_, naming)), what_(std::move(what)) {
  std::error_code ec;
  std::filesystem::remove(tmp_, ec);
}

AtomicOutput::~AtomicOutput() {
  if (!done_) discard();
}

void AtomicOutput::discard() noexcept {
  std::error_code ec;
  std::filesystem::remove(tmp_, ec);
  done_ = true;
}

void AtomicOutput::commit() {
  if (done_) throw Error(what_ + ": " + path_.string() + ": committed or discarded already");
  std::error_code ec;
  std::filesystem::rename(tmp_, path_, ec);
  if (ec) {
    const std::string why = ec.message();
    discard();
    throw Error(what_ + ": cannot rename " + tmp_.string() + " into place as " + path_.string() + ": " + why);
  }
  done_ = true;
}

}  // namespace ipress
