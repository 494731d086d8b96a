#pragma once
// safetensors files on raw buffers (no Tensor dependency): the weights format of ipress and of
// the Python fixtures. Layout: u64 little-endian header length N, N bytes of UTF-8 JSON
// {"__metadata__": {str: str}, name: {"dtype", "shape", "data_offsets": [begin, end]}, ...},
// then the data section: raw little-endian row-major tensors, offsets relative to its start.
//
// What the reader accepts (everything else throws ipress::Error naming the file and the problem;
// it never reads outside the file's bytes):
//   - file >= 8 bytes; 2 <= N <= 100 MiB and N <= file size - 8; the header is a JSON object
//     (trailing spaces allowed, as writers pad it to a multiple of 8);
//   - __metadata__, if present, is an object of string values;
//   - every other key is a tensor with a known dtype, a shape of non-negative integers and
//     data_offsets [begin, end] with begin <= end, end - begin == numel * dtype size;
//   - the tensors tile the data section exactly, as the format requires: sorted by offset they
//     are contiguous from 0 to the end of the file (no overlaps, no holes, no trailing bytes).
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace ipress::io {

enum class DType { F64, F32, F16, BF16, I64, I32, I16, I8, U8, BOOL };

/// Bytes per element of a dtype.
size_t dtype_size(DType dtype);
/// Its name in the format ("F32", "BF16", ...).
const char* dtype_name(DType dtype);
/// Parses a format name; throws ipress::Error for an unknown one.
DType parse_dtype(const std::string& name);

/// One tensor: its raw little-endian bytes, exactly numel * dtype_size(dtype) of them.
struct SafetensorsEntry {
  std::string name;
  DType dtype = DType::F32;
  std::vector<int64_t> shape;
  std::vector<uint8_t> bytes;

  int64_t numel() const;
};

/// A float32 view of a tensor: values row-major with its shape.
struct FloatArray {
  std::vector<float> values;
  std::vector<int64_t> shape;
};

/// The content of one file (or one to be written): tensors by name plus the metadata map.
class SafetensorsFile {
 public:
  /// Used in error messages ("<source>: no tensor 'x'"); read_safetensors sets it to the path.
  std::string source = "safetensors";
  std::map<std::string, std::string> metadata;

  bool contains(const std::string& name) const;
  /// Throws ipress::Error naming the source and the tensor if it is absent.
  const SafetensorsEntry& at(const std::string& name) const;
  /// Tensor names in sorted order.
  std::vector<std::string> names() const;
  size_t size() const { return entries_.size(); }

  /// Values as float32: F32 as is, F16 and BF16 converted exactly, F64 rounded. Integer dtypes
  /// throw (use get_i64).
  FloatArray get_f32(const std::string& name) const;
  /// Integer tensors (I64, I32, I16, I8, U8, BOOL) widened to int64.
  std::vector<int64_t> get_i64(const std::string& name) const;

  /// Adds (or replaces) a tensor. Throws if the name is empty or "__metadata__", a dimension is
  /// negative, or bytes.size() != numel * dtype size.
  void add(SafetensorsEntry entry);
  /// Adds a float32 tensor copied from values (numel elements).
  void add_f32(const std::string& name, const std::vector<int64_t>& shape, const float* values);
  void add_f32(const std::string& name, const std::vector<int64_t>& shape,
               const std::vector<float>& values);
  void add_i64(const std::string& name, const std::vector<int64_t>& shape,
               const std::vector<int64_t>& values);

 private:
  std::map<std::string, SafetensorsEntry> entries_;
};

/// Reads and validates a whole file (see the rules above).
SafetensorsFile read_safetensors(const std::string& path);
/// The same on bytes in memory; `source` names them in error messages.
SafetensorsFile parse_safetensors(const uint8_t* data, size_t size, const std::string& source);

/// Serialises: compact JSON header (keys sorted) space-padded to a multiple of 8, tensors in
/// sorted name order.
std::vector<uint8_t> serialize_safetensors(const SafetensorsFile& file);
/// Writes serialize_safetensors(file) to "<path>.tmp", then renames it to path (so a reader never
/// sees a partial file). Throws ipress::Error naming the path on any I/O failure.
void write_safetensors(const std::string& path, const SafetensorsFile& file);

/// IEEE half / bfloat16 bit patterns to float (exact).
float half_to_float(uint16_t bits);
float bfloat16_to_float(uint16_t bits);

}  // namespace ipress::io
