#include "ipress/data/hdf5.h"

#include <cerrno>
#include <hdf5.h>

#include <cstring>
#include <filesystem>
#include <limits>
#include <numeric>
#include <type_traits>

#include "ipress/base/error.h"

namespace ipress::data::h5 {

static_assert(std::is_same_v<hid_t, int64_t>, "hid_t is expected to be 64-bit (HDF5 >= 1.10)");

namespace {

enum Kind { kObject = 0, kFile = 1, kType = 2, kSpace = 3, kPlist = 4, kAttr = 5 };

// HDF5 prints a stack trace on every failed call unless told not to; ipress reports its own errors.
struct SilenceHdf5 {
  SilenceHdf5() {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    // Files come from elsewhere: a filter id in one must not make the library dlopen a plugin
    // (HDF5_PLUGIN_PATH). ipress writes only the built-in deflate and shuffle filters.
    H5PLset_loading_state(0);
  }
};
// The thread-safe libhdf5 keeps an error stack (and its printing) per thread: every thread that
// calls into HDF5 (collect's and evaluate's workers) silences its own.
void silence() { thread_local SilenceHdf5 once; }

Handle checked(hid_t id, int kind, const std::string& what) {
  if (id < 0) throw Error(what);
  return Handle(id, kind);
}
// What the operating system said about a failed write, when it was about the storage (HDF5's own
// error stack is silenced and says nothing the user can act on).
std::string storage_reason() {
  const int err = errno;
  if (err == ENOSPC || err == EFBIG || err == EDQUOT || err == EIO || err == EROFS)
    return std::string(" (") + std::strerror(err) + ")";
  return "";
}

void check(herr_t status, const std::string& what) {
  if (status < 0) throw Error(what + storage_reason());
}

template <typename T>
hid_t native_type() {
  if constexpr (std::is_same_v<T, uint8_t>) return H5T_NATIVE_UINT8;
  if constexpr (std::is_same_v<T, int32_t>) return H5T_NATIVE_INT32;
  if constexpr (std::is_same_v<T, int64_t>) return H5T_NATIVE_INT64;
  if constexpr (std::is_same_v<T, uint64_t>) return H5T_NATIVE_UINT64;
  if constexpr (std::is_same_v<T, float>) return H5T_NATIVE_FLOAT;
  if constexpr (std::is_same_v<T, double>) return H5T_NATIVE_DOUBLE;
}

DType classify(hid_t type) {
  const H5T_class_t cls = H5Tget_class(type);
  const size_t size = H5Tget_size(type);
  if (cls == H5T_STRING) return DType::String;
  if (cls == H5T_FLOAT) return size == 4 ? DType::F32 : size == 8 ? DType::F64 : DType::Other;
  if (cls == H5T_INTEGER) {
    const bool is_signed = H5Tget_sign(type) == H5T_SGN_2;
    if (!is_signed && size == 1) return DType::U8;
    if (is_signed && size == 4) return DType::I32;
    if (is_signed && size == 8) return DType::I64;
  }
  return DType::Other;
}

// Bytes of the file holding obj (0 if unknown).
uint64_t file_bytes(hid_t obj) {
  const hid_t f = H5Iget_file_id(obj);
  if (f < 0) return 0;
  hsize_t size = 0;
  if (H5Fget_filesize(f, &size) < 0) size = 0;
  H5Fclose(f);
  return size;
}

// A read of `elements` values of `bytes_each` stored in obj's file must fit what the file could
// hold: a corrupt dataspace otherwise sizes the buffer (2^60 elements: std::bad_alloc, or the
// machine's memory). `stored_compressed` allows deflate's best ratio (~1032:1) over the file;
// attributes are never compressed. Throws ipress::Error naming `where`.
void check_fits_file(hid_t obj, uint64_t elements, uint64_t bytes_each, bool stored_compressed, const std::string& where) {
  const uint64_t fb = file_bytes(obj);
  if (fb == 0) return;
  const long double need = static_cast<long double>(elements) * static_cast<long double>(bytes_each);
  const long double can = static_cast<long double>(fb) * (stored_compressed ? 1100.0L : 1.0L) + 4096.0L;
  if (need > can)
    throw Error(where + ": claims " + std::to_string(elements) + " values (" + std::to_string(static_cast<double>(need)) +
                " bytes), more than its file of " + std::to_string(fb) + " bytes can hold (corrupt dataspace?)");
}

std::vector<uint64_t> space_shape(hid_t space) {
  const int rank = H5Sget_simple_extent_ndims(space);
  if (rank < 0) throw Error("HDF5: cannot read a dataspace rank");
  std::vector<hsize_t> dims(static_cast<size_t>(rank));
  if (rank > 0) H5Sget_simple_extent_dims(space, dims.data(), nullptr);
  return std::vector<uint64_t>(dims.begin(), dims.end());
}

std::string join_path(const std::string& parent, const std::string& name) {
  if (!name.empty() && name[0] == '/') return name;
  if (parent.empty() || parent == "/") return "/" + name;
  return parent + "/" + name;
}

Handle fixed_string_type(size_t len) {
  Handle t(H5Tcopy(H5T_C_S1), kType);
  H5Tset_size(t.id(), std::max<size_t>(len, 1));
  H5Tset_strpad(t.id(), H5T_STR_NULLPAD);
  H5Tset_cset(t.id(), H5T_CSET_UTF8);
  return t;
}

// Reads n strings of the object's (fixed or variable length) string type via a reader callback.
template <typename ReadFn>
std::vector<std::string> read_string_values(hid_t file_type, size_t n, ReadFn read, const std::string& where) {
  std::vector<std::string> out;
  if (H5Tget_class(file_type) != H5T_STRING) throw Error(where + ": not a string");
  if (H5Tis_variable_str(file_type) > 0) {
    Handle mem(H5Tcopy(H5T_C_S1), kType);
    H5Tset_size(mem.id(), H5T_VARIABLE);
    H5Tset_cset(mem.id(), H5Tget_cset(file_type));
    std::vector<char*> ptrs(n, nullptr);
    check(read(mem.id(), ptrs.data()), where + ": cannot read strings");
    for (char* p : ptrs) {
      out.emplace_back(p ? p : "");
      H5free_memory(p);
    }
  } else {
    const size_t len = H5Tget_size(file_type);
    Handle mem(H5Tcopy(file_type), kType);
    std::vector<char> buf(n * len + 1, '\0');
    check(read(mem.id(), buf.data()), where + ": cannot read strings");
    for (size_t i = 0; i < n; ++i) {
      const char* p = buf.data() + i * len;
      out.emplace_back(p, strnlen(p, len));
    }
  }
  return out;
}

}  // namespace

std::string dtype_name(DType t) {
  switch (t) {
    case DType::U8: return "uint8";
    case DType::I32: return "int32";
    case DType::I64: return "int64";
    case DType::F32: return "float32";
    case DType::F64: return "float64";
    case DType::String: return "string";
    default: return "other";
  }
}


// ---- Handle ------------------------------------------------------------------------------------
Handle::~Handle() {
  if (id_ < 0) return;
  switch (kind_) {
    case kObject: H5Oclose(id_); break;
    case kFile: H5Fclose(id_); break;
    case kType: H5Tclose(id_); break;
    case kSpace: H5Sclose(id_); break;
    case kPlist: H5Pclose(id_); break;
    case kAttr: H5Aclose(id_); break;
  }
}
Handle& Handle::operator=(Handle&& o) noexcept {
  if (this != &o) {
    Handle tmp(std::move(*this));
    id_ = o.id_;
    kind_ = o.kind_;
    o.id_ = -1;
  }
  return *this;
}

// ---- attributes --------------------------------------------------------------------------------
bool Node::has_attr(const std::string& name) const { return H5Aexists(id(), name.c_str()) > 0; }

std::vector<std::string> Node::attr_names() const {
  H5O_info_t info;
  check(H5Oget_info2(id(), &info, H5O_INFO_NUM_ATTRS), where() + ": cannot list attributes");
  std::vector<std::string> names;
  for (hsize_t i = 0; i < info.num_attrs; ++i) {
    const ssize_t len = H5Aget_name_by_idx(id(), ".", H5_INDEX_NAME, H5_ITER_INC, i, nullptr, 0, H5P_DEFAULT);
    std::string s(static_cast<size_t>(std::max<ssize_t>(len, 0)), '\0');
    H5Aget_name_by_idx(id(), ".", H5_INDEX_NAME, H5_ITER_INC, i, s.data(), s.size() + 1, H5P_DEFAULT);
    names.push_back(s);
  }
  return names;
}

namespace {
void write_attr(const Node& node, const std::string& where, const std::string& name, hid_t file_type,
                hid_t mem_type, hid_t space, const void* data) {
  if (H5Aexists(node.id(), name.c_str()) > 0) H5Adelete(node.id(), name.c_str());
  Handle a = checked(H5Acreate2(node.id(), name.c_str(), file_type, space, H5P_DEFAULT, H5P_DEFAULT), kAttr,
                     where + ": cannot create attribute '" + name + "'");
  check(H5Awrite(a.id(), mem_type, data), where + ": cannot write attribute '" + name + "'");
}
}  // namespace

void Node::set_attr(const std::string& name, const std::string& value) {
  silence();
  Handle t(H5Tcopy(H5T_C_S1), kType);
  H5Tset_size(t.id(), H5T_VARIABLE);
  H5Tset_cset(t.id(), H5T_CSET_UTF8);
  Handle s(H5Screate(H5S_SCALAR), kSpace);
  const char* p = value.c_str();
  write_attr(*this, where(), name, t.id(), t.id(), s.id(), &p);
}
void Node::set_attr(const std::string& name, double value) {
  silence();
  Handle s(H5Screate(H5S_SCALAR), kSpace);
  write_attr(*this, where(), name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, s.id(), &value);
}
void Node::set_attr(const std::string& name, int64_t value) {
  silence();
  Handle s(H5Screate(H5S_SCALAR), kSpace);
  write_attr(*this, where(), name, H5T_STD_I64LE, H5T_NATIVE_INT64, s.id(), &value);
}
void Node::set_attr(const std::string& name, uint64_t value) {
  silence();
  Handle s(H5Screate(H5S_SCALAR), kSpace);
  write_attr(*this, where(), name, H5T_STD_U64LE, H5T_NATIVE_UINT64, s.id(), &value);
}
void Node::set_attr(const std::string& name, bool value) {
  silence();
  Handle s(H5Screate(H5S_SCALAR), kSpace);
  const uint8_t v = value ? 1 : 0;
  write_attr(*this, where(), name, H5T_STD_U8LE, H5T_NATIVE_UINT8, s.id(), &v);
}
void Node::set_attr(const std::string& name, const std::vector<std::string>& values) {
  silence();
  size_t len = 1;
  for (const auto& v : values) len = std::max(len, v.size());
  Handle t = fixed_string_type(len);
  std::vector<char> buf(values.size() * len, '\0');
  for (size_t i = 0; i < values.size(); ++i) std::memcpy(buf.data() + i * len, values[i].data(), values[i].size());
  const hsize_t n = values.size();
  Handle s(H5Screate_simple(1, &n, nullptr), kSpace);
  write_attr(*this, where(), name, t.id(), t.id(), s.id(), buf.data());
}

namespace {
// libhdf5 converts a stored number by the bit fields its datatype message declares, without
// checking them against the type's size: a corrupt message (a precision or offset past the size)
// makes H5T__bit_find read out of bounds inside H5Aread / H5Dread (fuzz_dataset, session 18).
void check_number_type(hid_t t, const std::string& what) {
  const H5T_class_t cls = H5Tget_class(t);
  if (cls != H5T_INTEGER && cls != H5T_FLOAT) return;
  const size_t size = H5Tget_size(t), precision = H5Tget_precision(t);
  const int offset = H5Tget_offset(t);
  const size_t bits = 8 * size;
  bool ok = size >= 1 && size <= 16 && precision >= 1 && offset >= 0 && precision <= bits &&
            static_cast<size_t>(offset) <= bits - precision;
  if (ok && cls == H5T_FLOAT) {
    size_t spos = 0, epos = 0, esize = 0, mpos = 0, msize = 0;
    ok = H5Tget_fields(t, &spos, &epos, &esize, &mpos, &msize) >= 0 && spos < bits && esize >= 1 && esize <= 32 &&
         epos < bits && esize <= bits - epos && msize >= 1 && mpos < bits && msize <= bits - mpos;
  }
  if (!ok)
    throw Error(what + ": corrupt number type (" + std::to_string(size) + " bytes, " + std::to_string(precision) +
                " bits at offset " + std::to_string(offset) + ")");
}

Handle open_attr(const Node& node, const std::string& where, const std::string& name) {
  silence();
  if (H5Aexists(node.id(), name.c_str()) <= 0) throw Error(where + ": attribute '" + name + "' not found");
  return checked(H5Aopen(node.id(), name.c_str(), H5P_DEFAULT), kAttr, where + ": cannot open attribute '" + name + "'");
}
template <typename T>
T read_scalar_attr(const Node& node, const std::string& where, const std::string& name) {
  Handle a = open_attr(node, where, name);
  Handle t(H5Aget_type(a.id()), kType);
  const H5T_class_t cls = H5Tget_class(t.id());
  if (cls != H5T_INTEGER && cls != H5T_FLOAT) throw Error(where + ": attribute '" + name + "' is not a number");
  check_number_type(t.id(), where + ": attribute '" + name + "'");
  Handle s(H5Aget_space(a.id()), kSpace);
  if (H5Sget_simple_extent_npoints(s.id()) != 1) throw Error(where + ": attribute '" + name + "' is not a scalar");
  T v{};
  check(H5Aread(a.id(), native_type<T>(), &v), where + ": cannot read attribute '" + name + "'");
  return v;
}
}  // namespace

std::string Node::attr_string(const std::string& name) const {
  const auto v = attr_strings(name);
  if (v.size() != 1) throw Error(where() + ": attribute '" + name + "' is not a single string");
  return v[0];
}
std::vector<std::string> Node::attr_strings(const std::string& name) const {
  Handle a = open_attr(*this, where(), name);
  Handle t(H5Aget_type(a.id()), kType);
  if (H5Tget_class(t.id()) != H5T_STRING) throw Error(where() + ": attribute '" + name + "' is not a string");
  Handle s(H5Aget_space(a.id()), kSpace);
  const hssize_t np = H5Sget_simple_extent_npoints(s.id());
  if (np < 0) throw Error(where() + ": attribute '" + name + "': unreadable dataspace");
  const auto n = static_cast<size_t>(np);
  // a variable-length string is a global-heap id in the attribute (>= 8 bytes)
  check_fits_file(a.id(), n, H5Tis_variable_str(t.id()) > 0 ? 8 : std::max<size_t>(1, H5Tget_size(t.id())), false,
                  where() + ": attribute '" + name + "'");
  return read_string_values(t.id(), n, [&](hid_t mem, void* buf) { return H5Aread(a.id(), mem, buf); },
                            where() + ": attribute '" + name + "'");
}
double Node::attr_double(const std::string& name) const { return read_scalar_attr<double>(*this, where(), name); }
int64_t Node::attr_int(const std::string& name) const { return read_scalar_attr<int64_t>(*this, where(), name); }
uint64_t Node::attr_uint(const std::string& name) const { return read_scalar_attr<uint64_t>(*this, where(), name); }
bool Node::attr_bool(const std::string& name) const { return read_scalar_attr<int64_t>(*this, where(), name) != 0; }

// ---- Dataset -----------------------------------------------------------------------------------
std::vector<uint64_t> Dataset::shape() const {
  Handle s(H5Dget_space(id()), kSpace);
  return space_shape(s.id());
}
uint64_t Dataset::num_elements() const {
  uint64_t n = 1;
  for (uint64_t d : shape()) {
    // a wrapped product would size a buffer smaller than what H5Dread then writes into it
    if (d != 0 && n > std::numeric_limits<uint64_t>::max() / d)
      throw Error(where() + ": its dimensions multiply past 2^64 (corrupt dataspace)");
    n *= d;
  }
  return n;
}
DType Dataset::dtype() const {
  Handle t(H5Dget_type(id()), kType);
  return classify(t.id());
}

void Dataset::check_numbers() const {
  Handle t(H5Dget_type(id()), kType);
  check_number_type(t.id(), where());
  // A compact dataset's values live in its layout message, and libhdf5 copies the dataspace's
  // worth out of it whatever size the message gives (a heap overread in H5D__select_read,
  // fuzz_dataset, session 18).
  Handle dcpl(H5Dget_create_plist(id()), kPlist);
  const H5D_layout_t layout = H5Pget_layout(dcpl.id());
  // Likewise a chunk is copied out at the chunk's full size, however few bytes its filters gave
  // back (fuzz_dataset, session 18: a 96 000-byte chunk copied from the 67 420 bytes of a mic
  // track whose gzip filter a mutation had turned into shuffle). Where every filter keeps the
  // size (shuffle; fletcher32 adds its 4-byte checksum), each stored chunk must have exactly
  // that size; after deflate only libhdf5 can tell.
  bool size_kept = layout == H5D_CHUNKED;
  size_t checksum_bytes = 0;
  for (int i = 0; size_kept && i < H5Pget_nfilters(dcpl.id()); ++i) {
    unsigned flags = 0;
    size_t nelmts = 0;
    unsigned config = 0;
    const H5Z_filter_t filter = H5Pget_filter2(dcpl.id(), static_cast<unsigned>(i), &flags, &nelmts, nullptr, 0, nullptr,
                                               &config);
    if (filter == H5Z_FILTER_FLETCHER32) checksum_bytes += 4;
    else if (filter != H5Z_FILTER_SHUFFLE) size_kept = false;
  }
  if (size_kept) {
    const int rank = H5Pget_chunk(dcpl.id(), H5S_MAX_RANK, nullptr);
    std::vector<hsize_t> chunk(static_cast<size_t>(std::max(rank, 0)));
    if (rank > 0) H5Pget_chunk(dcpl.id(), rank, chunk.data());
    long double chunk_bytes = static_cast<long double>(H5Tget_size(t.id()));
    for (hsize_t c : chunk) chunk_bytes *= static_cast<long double>(c);
    Handle space(H5Dget_space(id()), kSpace);
    hsize_t n = 0;
    if (H5Dget_num_chunks(id(), space.id(), &n) < 0) throw Error(where() + ": unreadable chunk index (corrupt layout)");
    for (hsize_t i = 0; i < n; ++i) {
      unsigned mask = 0;
      haddr_t addr = 0;
      hsize_t size = 0;
      if (H5Dget_chunk_info(id(), space.id(), i, nullptr, &mask, &addr, &size) < 0 ||
          (static_cast<long double>(size) != chunk_bytes + checksum_bytes && static_cast<long double>(size) != chunk_bytes))
        throw Error(where() + ": a chunk of " + std::to_string(size) + " bytes in the file where its filters keep the " +
                    std::to_string(static_cast<uint64_t>(chunk_bytes)) + "-byte chunk size (corrupt layout)");
    }
  }
  if (layout == H5D_COMPACT) {
    const long double need = static_cast<long double>(num_elements()) * static_cast<long double>(H5Tget_size(t.id()));
    const hsize_t stored = H5Dget_storage_size(id());
    if (static_cast<long double>(stored) < need)
      throw Error(where() + ": compact data of " + std::to_string(stored) + " bytes for " + std::to_string(num_elements()) +
                  " values of " + std::to_string(H5Tget_size(t.id())) + " bytes (corrupt layout)");
  }
}

template <typename T>
std::vector<T> Dataset::read() const {
  if (dtype() == DType::String) throw Error(where() + ": is a string dataset, expected numbers");
  check_numbers();
  check_fits_file(id(), num_elements(), sizeof(T), true, where());
  std::vector<T> out(num_elements());
  if (!out.empty())
    check(H5Dread(id(), native_type<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()), where() + ": cannot read");
  return out;
}

template <typename T>
std::vector<T> Dataset::read_rows(uint64_t row, uint64_t count) const {
  check_numbers();
  const auto sh = shape();
  if (sh.empty()) throw Error(where() + ": read_rows on a scalar dataset");
  if (count > sh[0] || row > sh[0] - count)  // (row + count could wrap)
    throw Error(where() + ": rows [" + std::to_string(row) + ", " + std::to_string(row + count) +
                ") out of range (dataset has " + std::to_string(sh[0]) + ")");
  std::vector<hsize_t> start(sh.size(), 0), cnt(sh.begin(), sh.end());
  start[0] = row;
  cnt[0] = count;
  uint64_t n = 1;
  for (hsize_t c : cnt) {
    if (c != 0 && n > std::numeric_limits<uint64_t>::max() / c)
      throw Error(where() + ": its dimensions multiply past 2^64 (corrupt dataspace)");
    n *= c;
  }
  check_fits_file(id(), n, sizeof(T), true, where());
  std::vector<T> out(n);
  if (n == 0) return out;
  Handle fspace(H5Dget_space(id()), kSpace);
  check(H5Sselect_hyperslab(fspace.id(), H5S_SELECT_SET, start.data(), nullptr, cnt.data(), nullptr),
        where() + ": bad row selection");
  Handle mspace(H5Screate_simple(static_cast<int>(cnt.size()), cnt.data(), nullptr), kSpace);
  check(H5Dread(id(), native_type<T>(), mspace.id(), fspace.id(), H5P_DEFAULT, out.data()),
        where() + ": cannot read rows");
  return out;
}

std::vector<std::string> Dataset::read_strings() const {
  Handle t(H5Dget_type(id()), kType);
  check_fits_file(id(), num_elements(), H5Tis_variable_str(t.id()) > 0 ? 8 : std::max<size_t>(1, H5Tget_size(t.id())), true,
                  where());
  return read_string_values(t.id(), num_elements(),
                            [&](hid_t mem, void* buf) { return H5Dread(id(), mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf); },
                            where());
}

// ---- Group -------------------------------------------------------------------------------------
std::string Group::child_path(const std::string& name) const { return join_path(path_, name); }

bool Group::exists(const std::string& name) const {
  silence();
  // H5Lexists needs each intermediate link to exist: check the path component by component.
  size_t pos = 0;
  while (true) {
    const size_t next = name.find('/', pos);
    const std::string prefix = name.substr(0, next);
    if (!prefix.empty() && H5Lexists(id(), prefix.c_str(), H5P_DEFAULT) <= 0) return false;
    if (next == std::string::npos) return true;
    pos = next + 1;
  }
}

namespace {
H5O_type_t object_type(hid_t loc, const std::string& name) {
  H5O_info_t info;
  if (H5Oget_info_by_name2(loc, name.c_str(), &info, H5O_INFO_BASIC, H5P_DEFAULT) < 0) return H5O_TYPE_UNKNOWN;
  return info.type;
}
}  // namespace

bool Group::is_group(const std::string& name) const { return exists(name) && object_type(id(), name) == H5O_TYPE_GROUP; }
bool Group::is_dataset(const std::string& name) const {
  return exists(name) && object_type(id(), name) == H5O_TYPE_DATASET;
}

std::vector<std::string> Group::children() const {
  H5G_info_t info;
  check(H5Gget_info(id(), &info), where() + ": cannot list group");
  std::vector<std::string> names;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    const ssize_t len = H5Lget_name_by_idx(id(), ".", H5_INDEX_NAME, H5_ITER_INC, i, nullptr, 0, H5P_DEFAULT);
    std::string s(static_cast<size_t>(std::max<ssize_t>(len, 0)), '\0');
    H5Lget_name_by_idx(id(), ".", H5_INDEX_NAME, H5_ITER_INC, i, s.data(), s.size() + 1, H5P_DEFAULT);
    names.push_back(s);
  }
  return names;
}

Group Group::create_group(const std::string& name) {
  silence();
  if (exists(name)) throw Error(file_ + ": " + child_path(name) + ": already exists");
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), kPlist);
  H5Pset_create_intermediate_group(lcpl.id(), 1);
  Handle gcpl(H5Pcreate(H5P_GROUP_CREATE), kPlist);
  H5Pset_obj_track_times(gcpl.id(), 0);  // no timestamps: the same content gives the same bytes
  Handle g = checked(H5Gcreate2(id(), name.c_str(), lcpl.id(), gcpl.id(), H5P_DEFAULT), kObject,
                     file_ + ": " + child_path(name) + ": cannot create group");
  return Group(std::move(g), file_, child_path(name));
}

Group Group::require_group(const std::string& name) {
  return is_group(name) ? open_group(name) : create_group(name);
}

Group Group::open_group(const std::string& name) const {
  silence();
  if (!exists(name)) throw Error(file_ + ": " + child_path(name) + ": group not found");
  if (object_type(id(), name) != H5O_TYPE_GROUP) throw Error(file_ + ": " + child_path(name) + ": is not a group");
  Handle g = checked(H5Gopen2(id(), name.c_str(), H5P_DEFAULT), kObject,
                     file_ + ": " + child_path(name) + ": cannot open group");
  return Group(std::move(g), file_, child_path(name));
}

Dataset Group::open_dataset(const std::string& name) const {
  silence();
  if (!exists(name)) throw Error(file_ + ": " + child_path(name) + ": dataset not found");
  if (object_type(id(), name) != H5O_TYPE_DATASET)
    throw Error(file_ + ": " + child_path(name) + ": is not a dataset");
  Handle d = checked(H5Dopen2(id(), name.c_str(), H5P_DEFAULT), kObject,
                     file_ + ": " + child_path(name) + ": cannot open dataset");
  return Dataset(std::move(d), file_, child_path(name));
}

void Group::check_size(const std::string& name, size_t n, const std::vector<uint64_t>& shape) const {
  const uint64_t want = std::accumulate(shape.begin(), shape.end(), uint64_t{1}, std::multiplies<>());
  if (want != n)
    throw Error(file_ + ": " + child_path(name) + ": " + std::to_string(n) + " elements given for a shape of " +
                std::to_string(want));
}

template <typename T>
Dataset Group::write_dataset(const std::string& name, const T* data, const std::vector<uint64_t>& shape,
                             const DatasetOptions& options) {
  silence();
  const std::string where = file_ + ": " + child_path(name);
  if (exists(name)) throw Error(where + ": already exists");
  std::vector<hsize_t> dims(shape.begin(), shape.end());
  Handle space = checked(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), kSpace,
                         where + ": bad shape");
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), kPlist);
  H5Pset_obj_track_times(dcpl.id(), 0);  // no timestamps: the same content gives the same bytes
  bool any_zero = false;
  for (hsize_t d : dims) any_zero |= d == 0;
  if (!options.chunk.empty() && !any_zero) {
    if (options.chunk.size() != dims.size()) throw Error(where + ": chunk rank differs from the dataset rank");
    std::vector<hsize_t> chunk(options.chunk.size());
    for (size_t i = 0; i < chunk.size(); ++i) chunk[i] = std::max<hsize_t>(1, std::min<hsize_t>(options.chunk[i], dims[i]));
    check(H5Pset_chunk(dcpl.id(), static_cast<int>(chunk.size()), chunk.data()), where + ": bad chunk shape");
    if (options.shuffle) check(H5Pset_shuffle(dcpl.id()), where + ": cannot set shuffle");
    if (options.gzip_level > 0) {
      if (H5Zfilter_avail(H5Z_FILTER_DEFLATE) <= 0) throw Error(where + ": gzip (deflate) filter not available");
      check(H5Pset_deflate(dcpl.id(), static_cast<unsigned>(options.gzip_level)), where + ": cannot set gzip");
    }
  } else if (options.gzip_level > 0 && any_zero) {
    // an empty dataset cannot be chunked with a zero-size chunk: store it contiguous
  } else if (options.gzip_level > 0) {
    throw Error(where + ": gzip needs a chunk shape");
  }
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), kPlist);
  H5Pset_create_intermediate_group(lcpl.id(), 1);
  Handle d = checked(H5Dcreate2(id(), name.c_str(), native_type<T>(), space.id(), lcpl.id(), dcpl.id(), H5P_DEFAULT),
                     kObject, where + ": cannot create dataset");
  if (!any_zero)
    check(H5Dwrite(d.id(), native_type<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, data), where + ": cannot write dataset");
  return Dataset(std::move(d), file_, child_path(name));
}

Dataset Group::write_strings(const std::string& name, const std::vector<std::string>& values) {
  silence();
  const std::string where = file_ + ": " + child_path(name);
  if (exists(name)) throw Error(where + ": already exists");
  size_t len = 1;
  for (const auto& v : values) len = std::max(len, v.size());
  Handle t = fixed_string_type(len);
  std::vector<char> buf(values.size() * len + 1, '\0');
  for (size_t i = 0; i < values.size(); ++i) std::memcpy(buf.data() + i * len, values[i].data(), values[i].size());
  const hsize_t n = values.size();
  Handle space(H5Screate_simple(1, &n, nullptr), kSpace);
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), kPlist);
  H5Pset_create_intermediate_group(lcpl.id(), 1);
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), kPlist);
  H5Pset_obj_track_times(dcpl.id(), 0);
  Handle d = checked(H5Dcreate2(id(), name.c_str(), t.id(), space.id(), lcpl.id(), dcpl.id(), H5P_DEFAULT), kObject,
                     where + ": cannot create dataset");
  if (n > 0) check(H5Dwrite(d.id(), t.id(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()), where + ": cannot write");
  return Dataset(std::move(d), file_, child_path(name));
}

void Group::remove(const std::string& name) {
  silence();
  if (!exists(name)) throw Error(file_ + ": " + child_path(name) + ": not found (remove)");
  check(H5Ldelete(id(), name.c_str(), H5P_DEFAULT), file_ + ": " + child_path(name) + ": cannot remove");
}

void Group::copy_from(const Group& src_parent, const std::string& src_name, const std::string& dst_name) {
  silence();
  if (!src_parent.exists(src_name))
    throw Error(src_parent.file_name() + ": " + join_path(src_parent.path(), src_name) + ": not found (copy source)");
  if (exists(dst_name)) throw Error(file_ + ": " + child_path(dst_name) + ": already exists (copy target)");
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), kPlist);
  H5Pset_create_intermediate_group(lcpl.id(), 1);
  check(H5Ocopy(src_parent.id(), src_name.c_str(), id(), dst_name.c_str(), H5P_DEFAULT, lcpl.id()),
        file_ + ": " + child_path(dst_name) + ": cannot copy from " + src_parent.file_name());
}

// ---- File --------------------------------------------------------------------------------------
File File::create(const std::string& path) {
  silence();
  Handle f = checked(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), kFile,
                     path + ": cannot create HDF5 file (directory missing or not writable?)");
  return File(std::move(f), path, "/");
}

File File::open(const std::string& path, Mode mode) {
  silence();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw Error(path + ": no such file");
  if (H5Fis_hdf5(path.c_str()) <= 0) throw Error(path + ": not an HDF5 file");
  Handle f = checked(H5Fopen(path.c_str(), mode == Mode::ReadOnly ? H5F_ACC_RDONLY : H5F_ACC_RDWR, H5P_DEFAULT),
                     kFile, path + ": cannot open HDF5 file (truncated, locked or unreadable?)");
  return File(std::move(f), path, "/");
}

bool File::is_hdf5(const std::string& path) {
  silence();
  std::error_code ec;
  return std::filesystem::exists(path, ec) && H5Fis_hdf5(path.c_str()) > 0;
}

void File::flush() { check(H5Fflush(id(), H5F_SCOPE_GLOBAL), file_ + ": cannot flush"); }

void File::close() {
  if (!handle_.valid()) return;
  // close explicitly so an error is reported rather than swallowed by the destructor
  const herr_t st = H5Fclose(handle_.release());
  if (st < 0) throw Error(file_ + ": error while closing" + (storage_reason().empty() ? " (disk full?)" : storage_reason()));
}

// ---- explicit instantiations -------------------------------------------------------------------
#define IPRESS_H5_INSTANTIATE(T)                                                                         \
  template std::vector<T> Dataset::read<T>() const;                                                      \
  template std::vector<T> Dataset::read_rows<T>(uint64_t, uint64_t) const;                               \
  template Dataset Group::write_dataset<T>(const std::string&, const T*, const std::vector<uint64_t>&,   \
                                           const DatasetOptions&);
IPRESS_H5_INSTANTIATE(uint8_t)
IPRESS_H5_INSTANTIATE(int32_t)
IPRESS_H5_INSTANTIATE(int64_t)
IPRESS_H5_INSTANTIATE(float)
IPRESS_H5_INSTANTIATE(double)
#undef IPRESS_H5_INSTANTIATE

}  // namespace ipress::data::h5
