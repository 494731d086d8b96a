// safetensors: round trip, interop with the Python fixture writer/reader, and rejection of
// malformed files with an ipress::Error (never a crash or an out-of-bounds read).
#include "ipress/io/safetensors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <unistd.h>

#include "ipress/base/error.h"

namespace fs = std::filesystem;
using namespace ipress::io;

namespace {

std::vector<uint8_t> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// A file built from a header text and a data section, as a malformed-file generator.
std::vector<uint8_t> raw_file(const std::string& header, size_t data_bytes, uint64_t claimed_len = ~0ull) {
  const uint64_t n = claimed_len == ~0ull ? header.size() : claimed_len;
  std::vector<uint8_t> out;
  for (int i = 0; i < 8; ++i) out.push_back(uint8_t(n >> (8 * i)));
  out.insert(out.end(), header.begin(), header.end());
  out.resize(out.size() + data_bytes, 0);
  return out;
}

std::string error_of(const std::vector<uint8_t>& bytes) {
  try {
    parse_safetensors(bytes.data(), bytes.size(), "bad.safetensors");
  } catch (const ipress::Error& e) {
    return e.what();
  }
  return "";
}

// The file whose bytes are committed as tests/fixtures/core_safetensors_cpp.safetensors and read
// back by scripts/golden/core.py (which checks the same closed-form values).
SafetensorsFile cpp_interop_file() {
  SafetensorsFile f;
  std::vector<float> w(30);
  for (int i = 0; i < 30; ++i) w[i] = float(i * 0.25 - 3.0);
  f.add_f32("weight", {2, 3, 5}, w);
  f.add_f32("bias", {4}, std::vector<float>{1.5f, -2.0f, 0.0f, 1e-8f});
  f.add_i64("step", {1}, {1234567890123});
  f.metadata["model"] = "{\"layers\":2}";
  f.metadata["writer"] = "ipress";
  return f;
}

}  // namespace

TEST(Safetensors, RoundTripThroughFile) {
  const fs::path dir = fs::temp_directory_path() / ("ipress_st_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "rt.safetensors").string();
  SafetensorsFile f = cpp_interop_file();
  f.add_f32("empty", {0, 7}, std::vector<float>{});
  f.add_f32("scalar", {}, std::vector<float>{3.25f});
  write_safetensors(path, f);
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  const std::vector<uint8_t> bytes = read_bytes(path);
  EXPECT_EQ(bytes, serialize_safetensors(f));  // the file is written piece by piece: the same bytes
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | bytes[i];
  EXPECT_EQ(n % 8, 0u) << "header must be padded to a multiple of 8";

  const SafetensorsFile g = read_safetensors(path);
  EXPECT_EQ(g.names(), f.names());
  EXPECT_EQ(g.metadata, f.metadata);
  for (const std::string& name : f.names()) {
    EXPECT_EQ(g.at(name).dtype, f.at(name).dtype) << name;
    EXPECT_EQ(g.at(name).shape, f.at(name).shape) << name;
    EXPECT_EQ(g.at(name).bytes, f.at(name).bytes) << name;
  }
  const FloatArray w = g.get_f32("weight");
  EXPECT_EQ(w.shape, (std::vector<int64_t>{2, 3, 5}));
  EXPECT_FLOAT_EQ(w.values[29], 29 * 0.25f - 3.0f);
  EXPECT_EQ(g.get_i64("step"), (std::vector<int64_t>{1234567890123}));
  EXPECT_EQ(g.get_f32("scalar").values, (std::vector<float>{3.25f}));
  EXPECT_TRUE(g.get_f32("empty").values.empty());
  fs::remove_all(dir);
}

TEST(Safetensors, CppFileMatchesCommittedFixtureReadByPython) {
  // scripts/golden/core.py reads the committed file with the Python reader and checks its values;
  // here we check that the writer still produces exactly those bytes.
  const std::string path = std::string(IPRESS_FIXTURES_DIR) + "/core_safetensors_cpp.safetensors";
  const std::vector<uint8_t> now = serialize_safetensors(cpp_interop_file());
  if (std::getenv("IPRESS_UPDATE_FIXTURES")) write_safetensors(path, cpp_interop_file());
  ASSERT_TRUE(fs::exists(path)) << path;
  EXPECT_EQ(read_bytes(path), now);
}

TEST(Safetensors, ReadsFileWrittenByPython) {
  const SafetensorsFile f =
      read_safetensors(std::string(IPRESS_FIXTURES_DIR) + "/core_safetensors_python.safetensors");
  EXPECT_EQ(f.metadata.at("writer"), "scripts/golden/safetensors_io.py");
  const FloatArray a = f.get_f32("f32");
  ASSERT_EQ(a.shape, (std::vector<int64_t>{3, 4}));
  for (int i = 0; i < 12; ++i) EXPECT_EQ(a.values[i], i * 0.5f - 1.0f);

  // F16 (normals, the largest, the smallest normal and subnormals) and BF16 convert exactly.
  const FloatArray h = f.get_f32("f16"), h_ref = f.get_f32("f16_as_f32");
  EXPECT_EQ(f.at("f16").dtype, DType::F16);
  ASSERT_EQ(h.shape, (std::vector<int64_t>{2, 4}));
  EXPECT_EQ(h.values, h_ref.values);
  EXPECT_EQ(h.values[4], 65504.0f);
  EXPECT_EQ(h.values[6], std::ldexp(1.0f, -24));
  const FloatArray b = f.get_f32("bf16"), b_ref = f.get_f32("bf16_as_f32");
  EXPECT_EQ(f.at("bf16").dtype, DType::BF16);
  ASSERT_EQ(b.values.size(), 6u);
  for (size_t i = 0; i < b.values.size(); ++i) EXPECT_EQ(b.values[i], b_ref.values[i]) << i;
  EXPECT_TRUE(std::signbit(b.values[4]));

  EXPECT_EQ(f.get_i64("i64"), (std::vector<int64_t>{-3, 0, 7, int64_t(1) << 40}));
  EXPECT_EQ(f.get_i64("u8"), (std::vector<int64_t>{0, 255, 7}));
  EXPECT_EQ(f.get_f32("empty").shape, (std::vector<int64_t>{0, 3}));
  EXPECT_EQ(f.get_f32("scalar").values, (std::vector<float>{42.0f}));
  EXPECT_THROW(f.get_f32("i64"), ipress::Error);
  EXPECT_THROW(f.get_i64("f32"), ipress::Error);
  EXPECT_THROW(f.at("missing"), ipress::Error);
}

TEST(Safetensors, HalfConversionClosedForms) {
  EXPECT_EQ(half_to_float(0x3c00), 1.0f);
  EXPECT_EQ(half_to_float(0xc000), -2.0f);
  EXPECT_EQ(half_to_float(0x7bff), 65504.0f);
  EXPECT_EQ(half_to_float(0x0001), std::ldexp(1.0f, -24));
  EXPECT_EQ(half_to_float(0x03ff), std::ldexp(1023.0f, -24));
  EXPECT_TRUE(std::isinf(half_to_float(0x7c00)));
  EXPECT_TRUE(std::isnan(half_to_float(0x7e00)));
  EXPECT_EQ(bfloat16_to_float(0x3f80), 1.0f);
  EXPECT_EQ(bfloat16_to_float(0xc060), -3.5f);
}

TEST(Safetensors, RejectsMalformedFiles) {
  const std::string good_entry = R"("a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]})";
  // Sanity: the generator makes a valid file.
  EXPECT_EQ(error_of(raw_file("{" + good_entry + "}", 8)), "");

  struct Case {
    const char* what;
    std::vector<uint8_t> bytes;
    const char* expected;  // a fragment of the message
  };
  std::vector<Case> cases = {
      {"truncated length", {1, 2, 3}, "shorter than the 8-byte"},
      {"empty file", {}, "shorter than the 8-byte"},
      {"huge length", raw_file("{}", 0, 1ull << 40), "exceeds the 100 MiB"},
      {"length beyond file", raw_file("{" + good_entry + "}", 8, 500), "truncated"},
      {"bad json", raw_file("{\"a\":{\"dtype\":", 0), "not valid JSON"},
      {"not an object", raw_file("[1,2]   ", 0), "does not start with"},
      {"unknown dtype", raw_file(R"({"a":{"dtype":"F13","shape":[2],"data_offsets":[0,8]}})", 8), "unknown dtype"},
      {"dtype not string", raw_file(R"({"a":{"dtype":4,"shape":[2],"data_offsets":[0,8]}})", 8), "dtype"},
      {"shape/bytes mismatch", raw_file(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", 8), "needs 12 bytes"},
      {"negative dim", raw_file(R"({"a":{"dtype":"F32","shape":[-2],"data_offsets":[0,8]}})", 8), "non-negative"},
      {"huge shape", raw_file(R"({"a":{"dtype":"F32","shape":[4611686018427387000,4],"data_offsets":[0,8]}})", 8), "too large"},
      {"offsets outside", raw_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[8,16]}})", 8), "outside"},
      {"begin > end", raw_file(R"({"a":{"dtype":"F32","shape":[0],"data_offsets":[8,0]}})", 8), "begin <= end"},
      {"overlap", raw_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                           R"("b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})", 12), "overlaps"},
      {"hole", raw_file(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})", 8), "hole"},
      {"trailing bytes", raw_file("{" + good_entry + "}", 12), "trailing"},
      {"bad metadata", raw_file(R"({"__metadata__":{"k":3}})", 0), "not a string"},
      {"missing offsets", raw_file(R"({"a":{"dtype":"F32","shape":[2]}})", 8), "data_offsets"},
      {"float offsets", raw_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0.0,8.0]}})", 8), "data_offsets"},
  };
  for (const Case& c : cases) {
    const std::string msg = error_of(c.bytes);
    EXPECT_NE(msg.find("bad.safetensors"), std::string::npos) << c.what << ": " << msg;
    EXPECT_NE(msg.find(c.expected), std::string::npos) << c.what << ": '" << msg << "'";
  }
}

TEST(Safetensors, EveryTruncationOfAValidFileIsRejected) {
  // Cutting a valid file anywhere must give an Error (run under IPRESS_SANITIZE to also prove
  // that no byte past the buffer is read).
  const std::vector<uint8_t> full = serialize_safetensors(cpp_interop_file());
  for (size_t len = 0; len < full.size(); ++len) {
    std::vector<uint8_t> cut(full.begin(), full.begin() + long(len));
    EXPECT_NE(error_of(cut), "") << "length " << len;
  }
  EXPECT_EQ(error_of(full), "");
}

TEST(Safetensors, MissingFileAndWriterMisuse) {
  EXPECT_THROW(read_safetensors("/nonexistent/x.safetensors"), ipress::Error);
  SafetensorsFile f;
  EXPECT_THROW(f.add_f32("x", {2, 2}, std::vector<float>{1, 2, 3}), ipress::Error);
  EXPECT_THROW(f.add_f32("__metadata__", {1}, std::vector<float>{1}), ipress::Error);
  EXPECT_THROW(parse_dtype("F8"), ipress::Error);
  EXPECT_THROW(write_safetensors("/nonexistent/dir/x.safetensors", cpp_interop_file()), ipress::Error);
}

TEST(Safetensors, HalfConversionExhaustive) {
  // Every finite half against the closed form (-1)^s * (e == 0 ? m 2^-24 : (1024 + m) 2^(e-25)).
  for (uint32_t h = 0; h < 65536; ++h) {
    const uint32_t e = (h >> 10) & 0x1f, m = h & 0x3ff;
    const float f = half_to_float(uint16_t(h));
    if (e == 31) {
      EXPECT_TRUE(m == 0 ? std::isinf(f) : std::isnan(f)) << h;
      continue;
    }
    const double magnitude = e == 0 ? std::ldexp(double(m), -24) : std::ldexp(double(1024 + m), int(e) - 25);
    const double expected = (h & 0x8000) ? -magnitude : magnitude;
    ASSERT_EQ(double(f), expected) << "half bits " << h;
    ASSERT_EQ(std::signbit(f), (h & 0x8000) != 0) << h;
  }
}
