#pragma once
// A small RAII layer over the HDF5 C API (Debian's libhdf5 1.10, thread-safe build): files, groups,
// n-d datasets (optionally chunked + shuffle + gzip), attributes (string, number, string list, JSON
// text) and reading back, whole or as a range of rows along the first dimension.
//
// Every handle closes itself; objects are movable, not copyable. Failures throw ipress::Error with
// the file name, the object path and what went wrong ("demos.h5: /data/demo_3/actions: dataset not
// found"); HDF5's own error printing is switched off. Strings are UTF-8: scalar string attributes
// are variable-length (h5py reads str), string-list datasets/attributes are fixed-length (numpy "S",
// as robomimic writes its masks).
#include <cstdint>
#include <string>
#include <vector>

namespace ipress::data::h5 {

enum class DType { U8, I32, I64, F32, F64, String, Other };
std::string dtype_name(DType t);

template <typename T>
struct DTypeOf;  // DTypeOf<float>::value == DType::F32, ...
template <> struct DTypeOf<uint8_t> { static constexpr DType value = DType::U8; };
template <> struct DTypeOf<int32_t> { static constexpr DType value = DType::I32; };
template <> struct DTypeOf<int64_t> { static constexpr DType value = DType::I64; };
template <> struct DTypeOf<float> { static constexpr DType value = DType::F32; };
template <> struct DTypeOf<double> { static constexpr DType value = DType::F64; };

/// How a dataset is stored. chunk empty = contiguous (no compression possible); gzip_level 0 = off.
struct DatasetOptions {
  std::vector<uint64_t> chunk;
  int gzip_level = 0;  // 1..9
  bool shuffle = false;
};

/// An open HDF5 object id (file, group, dataset, ...), closed on destruction.
class Handle {
 public:
  Handle() = default;
  Handle(int64_t id, int kind) : id_(id), kind_(kind) {}
  ~Handle();
  Handle(Handle&& o) noexcept : id_(o.id_), kind_(o.kind_) { o.id_ = -1; }
  Handle& operator=(Handle&& o) noexcept;
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  int64_t id() const { return id_; }
  bool valid() const { return id_ >= 0; }
  /// Gives up ownership: the caller closes the id.
  int64_t release() {
    const int64_t i = id_;
    id_ = -1;
    return i;
  }

 private:
  int64_t id_ = -1;
  int kind_ = 0;  // which H5*close to call
};

/// Something that carries attributes: a group (or file root) or a dataset.
class Node {
 public:
  const std::string& file_name() const { return file_; }
  const std::string& path() const { return path_; }  // "/data/demo_0"
  int64_t id() const { return handle_.id(); }

  bool has_attr(const std::string& name) const;
  std::vector<std::string> attr_names() const;
  /// Overwrites an existing attribute of the same name.
  void set_attr(const std::string& name, const std::string& value);
  void set_attr(const std::string& name, const char* value) { set_attr(name, std::string(value)); }
  void set_attr(const std::string& name, double value);
  void set_attr(const std::string& name, int64_t value);
  void set_attr(const std::string& name, int value) { set_attr(name, static_cast<int64_t>(value)); }
  void set_attr(const std::string& name, uint64_t value);  // stored as uint64 (seeds)
  void set_attr(const std::string& name, bool value);  // stored as uint8 0/1 (numpy bool-compatible)
  void set_attr(const std::string& name, const std::vector<std::string>& values);
  /// Readers throw ipress::Error naming the file, object and attribute if it is missing or of
  /// another kind (numbers convert between integer and float types).
  std::string attr_string(const std::string& name) const;
  double attr_double(const std::string& name) const;
  int64_t attr_int(const std::string& name) const;
  uint64_t attr_uint(const std::string& name) const;
  bool attr_bool(const std::string& name) const;
  std::vector<std::string> attr_strings(const std::string& name) const;

 protected:
  Node() = default;
  Node(Handle h, std::string file, std::string path)
      : handle_(std::move(h)), file_(std::move(file)), path_(std::move(path)) {}
  std::string where() const { return file_ + ": " + path_; }
  Handle handle_;
  std::string file_, path_;
};

class Dataset : public Node {
 public:
  std::vector<uint64_t> shape() const;
  DType dtype() const;
  uint64_t num_elements() const;
  /// The whole dataset converted to T (HDF5 converts between numeric types).
  template <typename T>
  std::vector<T> read() const;
  /// Rows [row, row + count) of the first dimension, all of the others.
  template <typename T>
  std::vector<T> read_rows(uint64_t row, uint64_t count) const;
  /// A dataset of strings (fixed or variable length).
  std::vector<std::string> read_strings() const;

 private:
  friend class Group;
  using Node::Node;
  /// ipress::Error when the stored number type's bit fields do not fit its size, or a compact
  /// dataset holds fewer bytes than its dataspace needs (a corrupt file).
  void check_numbers() const;
};

class Group : public Node {
 public:
  Group() = default;
  /// True if a link of that name (may be a relative path "obs/wrist_rgb") exists.
  bool exists(const std::string& name) const;
  bool is_group(const std::string& name) const;
  bool is_dataset(const std::string& name) const;
  /// Names of the direct children, in HDF5's name order.
  std::vector<std::string> children() const;

  Group create_group(const std::string& name);
  /// Opens an existing group or creates it.
  Group require_group(const std::string& name);
  Group open_group(const std::string& name) const;
  Dataset open_dataset(const std::string& name) const;

  /// data holds prod(shape) elements, row-major. Throws if the name exists.
  template <typename T>
  Dataset write_dataset(const std::string& name, const T* data, const std::vector<uint64_t>& shape,
                        const DatasetOptions& options = {});
  template <typename T>
  Dataset write_dataset(const std::string& name, const std::vector<T>& data, const std::vector<uint64_t>& shape,
                        const DatasetOptions& options = {}) {
    check_size(name, data.size(), shape);
    return write_dataset<T>(name, data.data(), shape, options);
  }
  /// 1-d dataset of fixed-length strings (numpy "S"), e.g. robomimic's /mask/train.
  Dataset write_strings(const std::string& name, const std::vector<std::string>& values);
  /// Unlinks a child (group or dataset); throws if it does not exist.
  void remove(const std::string& name);
  /// Copies an object (group with everything below it, or dataset) from another file/group.
  void copy_from(const Group& src_parent, const std::string& src_name, const std::string& dst_name);

 protected:
  friend class File;
  using Node::Node;
  void check_size(const std::string& name, size_t n, const std::vector<uint64_t>& shape) const;
  std::string child_path(const std::string& name) const;
};

class File : public Group {
 public:
  enum class Mode { ReadOnly, ReadWrite };
  /// Creates (truncating an existing file). Throws ipress::Error naming the path if it cannot.
  static File create(const std::string& path);
  /// Opens an existing file; "not an HDF5 file" and missing files are distinct errors.
  static File open(const std::string& path, Mode mode = Mode::ReadOnly);
  /// True if path exists and has an HDF5 signature.
  static bool is_hdf5(const std::string& path);
  void flush();
  /// Closes now (also done by the destructor); errors surface here instead of being ignored.
  void close();

 private:
  using Group::Group;
};

}  // namespace ipress::data::h5
