// safetensors reader/writer. The reader works on the whole file in memory and checks every
// offset against the data section before touching bytes, so a malformed file is an Error, never
// an out-of-bounds read.
#include "ipress/io/safetensors.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string_view>

#include "ipress/base/atomic_file.h"
#include "ipress/base/error.h"

namespace ipress::io {
namespace {

using nlohmann::json;

constexpr uint64_t kMaxHeaderBytes = 100ull << 20;  // 100 MiB, as the reference implementation
constexpr int64_t kMaxBytes = int64_t(1) << 62;      // bound for numel * size products

struct DTypeInfo {
  DType dtype;
  const char* name;
  size_t size;
};

constexpr DTypeInfo kDTypes[] = {
    {DType::F64, "F64", 8}, {DType::F32, "F32", 4}, {DType::F16, "F16", 2},
    {DType::BF16, "BF16", 2}, {DType::I64, "I64", 8}, {DType::I32, "I32", 4},
    {DType::I16, "I16", 2}, {DType::I8, "I8", 1}, {DType::U8, "U8", 1}, {DType::BOOL, "BOOL", 1},
};

const DTypeInfo& info(DType dtype) {
  for (const auto& d : kDTypes)
    if (d.dtype == dtype) return d;
  throw Error("safetensors: invalid dtype enum value");
}

std::string shape_string(const std::vector<int64_t>& shape) {
  std::ostringstream s;
  s << "(";
  for (size_t i = 0; i < shape.size(); ++i) s << (i ? "," : "") << shape[i];
  s << ")";
  return s.str();
}

// numel of a shape, or -1 if a dimension is negative or the product overflows kMaxBytes / size.
int64_t checked_numel(const std::vector<int64_t>& shape, size_t elem_size) {
  int64_t n = 1;
  for (int64_t d : shape) {
    if (d < 0) return -1;
    if (d != 0 && n > kMaxBytes / int64_t(elem_size) / d) return -1;
    n *= d;
  }
  return n;
}

// A non-negative JSON integer below kMaxBytes, or -1.
int64_t json_index(const json& j) {
  if (j.is_number_unsigned()) {
    const uint64_t v = j.get<uint64_t>();
    return v < uint64_t(kMaxBytes) ? int64_t(v) : -1;
  }
  if (j.is_number_integer()) {
    const int64_t v = j.get<int64_t>();
    return v >= 0 && v < kMaxBytes ? v : -1;
  }
  return -1;
}

uint64_t read_u64_le(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

template <typename T>
T load(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));  // host is little-endian (checked below)
  return v;
}

void check_little_endian() {
  const uint16_t one = 1;
  uint8_t first;
  std::memcpy(&first, &one, 1);
  if (first != 1) throw Error("safetensors: big-endian hosts are not supported");
}

}  // namespace

size_t dtype_size(DType dtype) { return info(dtype).size; }
const char* dtype_name(DType dtype) { return info(dtype).name; }

DType parse_dtype(const std::string& name) {
  for (const auto& d : kDTypes)
    if (name == d.name) return d.dtype;
  throw Error("safetensors: unknown dtype '" + name + "'");
}

float half_to_float(uint16_t h) {
  const uint32_t sign = uint32_t(h & 0x8000u) << 16;
  const uint32_t exponent = (h >> 10) & 0x1fu;
  uint32_t mantissa = h & 0x3ffu;
  uint32_t bits;
  if (exponent == 0x1f) {  // inf / nan
    bits = sign | 0x7f800000u | (mantissa << 13);
  } else if (exponent != 0) {  // normal
    bits = sign | ((exponent + 112u) << 23) | (mantissa << 13);
  } else if (mantissa == 0) {  // signed zero
    bits = sign;
  } else {  // subnormal: renormalise
    int e = -1;
    do {
      ++e;
      mantissa <<= 1;
    } while ((mantissa & 0x400u) == 0);
    bits = sign | uint32_t(112 - e) << 23 | ((mantissa & 0x3ffu) << 13);
  }
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

float bfloat16_to_float(uint16_t b) {
  const uint32_t bits = uint32_t(b) << 16;
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

int64_t SafetensorsEntry::numel() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

bool SafetensorsFile::contains(const std::string& name) const { return entries_.count(name) != 0; }

const SafetensorsEntry& SafetensorsFile::at(const std::string& name) const {
  auto it = entries_.find(name);
  if (it == entries_.end()) throw Error(source + ": no tensor '" + name + "'");
  return it->second;
}

std::vector<std::string> SafetensorsFile::names() const {
  std::vector<std::string> out;
  out.reserve(entries_.size());
  for (const auto& kv : entries_) out.push_back(kv.first);
  return out;
}

FloatArray SafetensorsFile::get_f32(const std::string& name) const {
  const SafetensorsEntry& e = at(name);
  FloatArray out;
  out.shape = e.shape;
  const size_t n = size_t(e.numel());
  out.values.resize(n);
  const uint8_t* p = e.bytes.data();
  switch (e.dtype) {
    case DType::F32:
      if (n) std::memcpy(out.values.data(), p, n * 4);
      break;
    case DType::F16:
      for (size_t i = 0; i < n; ++i) out.values[i] = half_to_float(load<uint16_t>(p + 2 * i));
      break;
    case DType::BF16:
      for (size_t i = 0; i < n; ++i) out.values[i] = bfloat16_to_float(load<uint16_t>(p + 2 * i));
      break;
    case DType::F64:
      for (size_t i = 0; i < n; ++i) out.values[i] = float(load<double>(p + 8 * i));
      break;
    default:
      throw Error(source + ": tensor '" + name + "' has dtype " + dtype_name(e.dtype) +
                  ", expected a floating-point dtype (F32, F16, BF16, F64)");
  }
  return out;
}

std::vector<int64_t> SafetensorsFile::get_i64(const std::string& name) const {
  const SafetensorsEntry& e = at(name);
  const size_t n = size_t(e.numel());
  std::vector<int64_t> out(n);
  const uint8_t* p = e.bytes.data();
  for (size_t i = 0; i < n; ++i) {
    switch (e.dtype) {
      case DType::I64: out[i] = load<int64_t>(p + 8 * i); break;
      case DType::I32: out[i] = load<int32_t>(p + 4 * i); break;
      case DType::I16: out[i] = load<int16_t>(p + 2 * i); break;
      case DType::I8: out[i] = load<int8_t>(p + i); break;
      case DType::U8:
      case DType::BOOL: out[i] = p[i]; break;
      default:
        throw Error(source + ": tensor '" + name + "' has dtype " + dtype_name(e.dtype) +
                    ", expected an integer dtype");
    }
  }
  return out;
}

void SafetensorsFile::add(SafetensorsEntry entry) {
  if (entry.name.empty() || entry.name == "__metadata__")
    throw Error(source + ": invalid tensor name '" + entry.name + "'");
  const int64_t n = checked_numel(entry.shape, dtype_size(entry.dtype));
  if (n < 0)
    throw Error(source + ": tensor '" + entry.name + "' has invalid shape " +
                shape_string(entry.shape));
  if (entry.bytes.size() != size_t(n) * dtype_size(entry.dtype))
    throw Error(source + ": tensor '" + entry.name + "' of shape " + shape_string(entry.shape) +
                " and dtype " + dtype_name(entry.dtype) + " needs " +
                std::to_string(size_t(n) * dtype_size(entry.dtype)) + " bytes, got " +
                std::to_string(entry.bytes.size()));
  std::string key = entry.name;
  entries_[key] = std::move(entry);
}

void SafetensorsFile::add_f32(const std::string& name, const std::vector<int64_t>& shape,
                              const float* values) {
  SafetensorsEntry e;
  e.name = name;
  e.dtype = DType::F32;
  e.shape = shape;
  const int64_t n = checked_numel(shape, 4);
  if (n < 0) throw Error(source + ": tensor '" + name + "' has invalid shape " + shape_string(shape));
  e.bytes.resize(size_t(n) * 4);
  if (n) std::memcpy(e.bytes.data(), values, size_t(n) * 4);
  add(std::move(e));
}

void SafetensorsFile::add_f32(const std::string& name, const std::vector<int64_t>& shape,
                              const std::vector<float>& values) {
  const int64_t n = checked_numel(shape, 4);
  if (n < 0 || size_t(n) != values.size())
    throw Error(source + ": tensor '" + name + "' of shape " + shape_string(shape) + " given " +
                std::to_string(values.size()) + " values");
  add_f32(name, shape, values.data());
}

void SafetensorsFile::add_i64(const std::string& name, const std::vector<int64_t>& shape,
                              const std::vector<int64_t>& values) {
  const int64_t n = checked_numel(shape, 8);
  if (n < 0 || size_t(n) != values.size())
    throw Error(source + ": tensor '" + name + "' of shape " + shape_string(shape) + " given " +
                std::to_string(values.size()) + " values");
  SafetensorsEntry e;
  e.name = name;
  e.dtype = DType::I64;
  e.shape = shape;
  e.bytes.resize(values.size() * 8);
  if (n) std::memcpy(e.bytes.data(), values.data(), values.size() * 8);
  add(std::move(e));
}

namespace {

// The error of a malformed file: names the source and the problem.
struct Malformed {
  const std::string& source;
  Error operator()(const std::string& problem) const {
    return Error(source + ": not a valid safetensors file: " + problem);
  }
};

// The header's JSON object (the length field checked against the limit and the file first).
json parse_header(const uint8_t* data, size_t size, const Malformed& fail) {
  if (size < 8) throw fail("file is " + std::to_string(size) + " bytes, shorter than the 8-byte header length");
  const uint64_t header_len = read_u64_le(data);
  if (header_len > kMaxHeaderBytes)
    throw fail("header length " + std::to_string(header_len) + " exceeds the 100 MiB limit");
  if (header_len > size - 8)
    throw fail("header length " + std::to_string(header_len) + " exceeds the " +
               std::to_string(size - 8) + " bytes after the length field (truncated file?)");
  if (header_len < 2) throw fail("header length " + std::to_string(header_len) + " is too small for a JSON object");
  const char* text = reinterpret_cast<const char*>(data + 8);
  if (text[0] != '{') throw fail("header does not start with '{'");
  json header;
  try {
    header = json::parse(text, text + header_len);
  } catch (const json::exception& e) {
    throw fail(std::string("header is not valid JSON (") + e.what() + ")");
  }
  if (!header.is_object()) throw fail("header is not a JSON object");
  return header;
}

void parse_metadata(const json& value, SafetensorsFile& file, const Malformed& fail) {
  if (!value.is_object()) throw fail("__metadata__ is not an object");
  for (auto m = value.begin(); m != value.end(); ++m) {
    if (!m.value().is_string()) throw fail("__metadata__ value '" + m.key() + "' is not a string");
    file.metadata[m.key()] = m.value().get<std::string>();
  }
}

// Where a tensor's bytes lie in the data section.
struct Span {
  int64_t begin, end;
  std::string name;
};

// One tensor entry: dtype known, shape non-negative and not overflowing, offsets inside the data
// section and exactly the shape's size.
SafetensorsEntry parse_entry(const std::string& key, const json& value, uint64_t data_size, Span& span,
                             const Malformed& fail) {
  const std::string where = "tensor '" + key + "': ";
  if (key.empty()) throw fail("empty tensor name");
  if (!value.is_object()) throw fail(where + "entry is not an object");
  if (!value.contains("dtype") || !value["dtype"].is_string()) throw fail(where + "missing string 'dtype'");
  if (!value.contains("shape") || !value["shape"].is_array()) throw fail(where + "missing array 'shape'");
  if (!value.contains("data_offsets") || !value["data_offsets"].is_array() || value["data_offsets"].size() != 2)
    throw fail(where + "missing 'data_offsets' [begin, end]");
  SafetensorsEntry entry;
  entry.name = key;
  const std::string dtype = value["dtype"].get<std::string>();
  bool known = false;
  for (const auto& d : kDTypes)
    if (dtype == d.name) {
      entry.dtype = d.dtype;
      known = true;
    }
  if (!known) throw fail(where + "unknown dtype '" + dtype + "'");
  for (const json& d : value["shape"]) {
    const int64_t v = json_index(d);
    if (v < 0) throw fail(where + "shape entries must be non-negative integers");
    entry.shape.push_back(v);
  }
  const int64_t begin = json_index(value["data_offsets"][0]);
  const int64_t end = json_index(value["data_offsets"][1]);
  if (begin < 0 || end < 0 || begin > end)
    throw fail(where + "data_offsets must be non-negative integers with begin <= end");
  if (uint64_t(end) > data_size)
    throw fail(where + "data_offsets [" + std::to_string(begin) + ", " + std::to_string(end) + "] lie outside the " +
               std::to_string(data_size) + "-byte data section");
  const size_t elem = dtype_size(entry.dtype);
  const int64_t n = checked_numel(entry.shape, elem);
  if (n < 0) throw fail(where + "shape " + shape_string(entry.shape) + " is too large");
  if (n * int64_t(elem) != end - begin)
    throw fail(where + "shape " + shape_string(entry.shape) + " x " + dtype + " needs " +
               std::to_string(n * int64_t(elem)) + " bytes but data_offsets span " + std::to_string(end - begin));
  span = {begin, end, key};
  return entry;
}

// The tensors must tile [0, data_size): sorted by (begin, end), each starts where the previous
// ended. Equal begins are fine only for empty tensors.
void check_tiling(const std::vector<Span>& spans, uint64_t data_size, const Malformed& fail) {
  std::vector<size_t> order(spans.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return spans[a].begin != spans[b].begin ? spans[a].begin < spans[b].begin : spans[a].end < spans[b].end;
  });
  int64_t cursor = 0;
  const Span* previous = nullptr;
  for (size_t i : order) {
    const Span& s = spans[i];
    if (s.begin < cursor)
      throw fail("tensor '" + s.name + "' [" + std::to_string(s.begin) + ", " + std::to_string(s.end) +
                 "] overlaps tensor '" + previous->name + "'");
    if (s.begin > cursor)
      throw fail("hole in the data section: bytes [" + std::to_string(cursor) + ", " + std::to_string(s.begin) +
                 ") belong to no tensor");
    cursor = s.end;
    previous = &s;
  }
  if (uint64_t(cursor) != data_size)
    throw fail("data section has " + std::to_string(data_size) + " bytes but the tensors cover " +
               std::to_string(cursor) + " (trailing bytes or truncated header entries)");
}

}  // namespace

SafetensorsFile parse_safetensors(const uint8_t* data, size_t size, const std::string& source) {
  check_little_endian();
  const Malformed fail{source};
  const json header = parse_header(data, size, fail);
  const uint64_t header_len = read_u64_le(data);
  const uint64_t data_size = size - 8 - header_len;
  const uint8_t* section = data + 8 + header_len;
  SafetensorsFile file;
  file.source = source;
  std::vector<Span> spans;
  std::vector<SafetensorsEntry> entries;
  for (auto it = header.begin(); it != header.end(); ++it) {
    if (it.key() == "__metadata__") {
      parse_metadata(it.value(), file, fail);
      continue;
    }
    spans.emplace_back();
    entries.push_back(parse_entry(it.key(), it.value(), data_size, spans.back(), fail));
  }
  check_tiling(spans, data_size, fail);
  for (size_t i = 0; i < entries.size(); ++i) {
    entries[i].bytes.assign(section + spans[i].begin, section + spans[i].end);
    file.add(std::move(entries[i]));
  }
  return file;
}

SafetensorsFile read_safetensors(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw Error(path + ": cannot open safetensors file");
  const std::streamoff size = in.tellg();
  if (size < 0) throw Error(path + ": cannot determine the file size");
  std::vector<uint8_t> bytes(static_cast<size_t>(size));
  in.seekg(0);
  if (size > 0 && !in.read(reinterpret_cast<char*>(bytes.data()), size))
    throw Error(path + ": read error");
  return parse_safetensors(bytes.data(), bytes.size(), path);
}

namespace {

// The 8-byte length and the header: compact JSON (keys sorted), space-padded to a multiple of 8.
std::string header_bytes(const SafetensorsFile& file, const std::vector<std::string>& names) {
  check_little_endian();
  json header = json::object();
  if (!file.metadata.empty()) {
    json meta = json::object();
    for (const auto& kv : file.metadata) meta[kv.first] = kv.second;
    header["__metadata__"] = meta;
  }
  uint64_t offset = 0;
  for (const std::string& name : names) {
    const SafetensorsEntry& e = file.at(name);
    header[name] = {{"dtype", dtype_name(e.dtype)},
                    {"shape", e.shape},
                    {"data_offsets", {offset, offset + e.bytes.size()}}};
    offset += e.bytes.size();
  }
  std::string text = header.dump();
  text.append((8 - text.size() % 8) % 8, ' ');
  std::string out(8, '\0');
  const uint64_t n = text.size();
  for (int i = 0; i < 8; ++i) out[size_t(i)] = char(uint8_t(n >> (8 * i)));
  return out + text;
}

}  // namespace

std::vector<uint8_t> serialize_safetensors(const SafetensorsFile& file) {
  const std::vector<std::string> names = file.names();
  const std::string head = header_bytes(file, names);
  size_t total = head.size();
  for (const std::string& name : names) total += file.at(name).bytes.size();
  std::vector<uint8_t> out;
  out.reserve(total);
  out.insert(out.end(), head.begin(), head.end());
  for (const std::string& name : names) {
    const auto& b = file.at(name).bytes;
    out.insert(out.end(), b.begin(), b.end());
  }
  return out;
}

void write_safetensors(const std::string& path, const SafetensorsFile& file) {
  // serialize_safetensors' bytes, written piece by piece (a checkpoint is not copied whole first)
  const std::vector<std::string> names = file.names();
  const std::string head = header_bytes(file, names);
  std::vector<std::string_view> pieces{head};
  for (const std::string& name : names) {
    const auto& b = file.at(name).bytes;
    pieces.emplace_back(reinterpret_cast<const char*>(b.data()), b.size());
  }
  write_pieces_atomic(path, pieces);
}

}  // namespace ipress::io
