// Structure-aware: the fuzz input is a program of edits applied, through libhdf5, to a VALID episode
// file or feature cache (the generated seeds: demos, rollouts, a feature cache), so every input is a
// well-formed HDF5 file that breaks the schema: objects deleted, renamed, replaced by groups or by
// datasets of other types and shapes (declared sizes far past the data, empty, extra dimensions),
// NaN / Inf / extreme values written into arrays, attributes removed or rewritten with other types
// and lying values, hard links that alias episodes or make a cycle. fuzz_dataset feeds raw bytes to
// libhdf5 and mostly exercises its parser; this one reaches our validation and readers. Then the
// same readers as fuzz_dataset and fuzz_feature_cache run; bad files must end in an ipress::Error
// naming the file (fuzz_support.h).
#include <fuzzer/FuzzedDataProvider.h>
#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include "fuzz_support.h"

namespace {

std::vector<uint8_t> read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) {
    std::fprintf(stderr, "fuzz_dataset_schema: base file %s missing (build the fuzz_seeds target)\n", path.c_str());
    std::abort();
  }
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

// The valid files the edits start from.
const std::vector<std::vector<uint8_t>>& bases() {
  static const std::vector<std::vector<uint8_t>> b = {read_bytes(IPRESS_FUZZ_SEEDS_DIR "/dataset/demos.h5"),
                                                      read_bytes(IPRESS_FUZZ_SEEDS_DIR "/dataset/rollouts.h5"),
                                                      read_bytes(IPRESS_FUZZ_SEEDS_DIR "/feature_cache/features.h5")};
  return b;
}

struct Objects {
  std::vector<std::string> datasets, groups;
  std::vector<std::pair<std::string, std::string>> attrs;  // (object, attribute)
};

herr_t collect_attr(hid_t, const char* name, const H5A_info_t*, void* data) {
  auto* p = static_cast<std::pair<Objects*, std::string>*>(data);
  p->first->attrs.emplace_back(p->second, name);
  return 0;
}

void collect_attrs(hid_t file, const std::string& object, Objects& out) {
  const hid_t o = H5Oopen(file, object.c_str(), H5P_DEFAULT);
  if (o < 0) return;
  std::pair<Objects*, std::string> p{&out, object};
  hsize_t idx = 0;
  H5Aiterate2(o, H5_INDEX_NAME, H5_ITER_NATIVE, &idx, collect_attr, &p);
  H5Oclose(o);
}

herr_t collect_link(hid_t group, const char* name, const H5L_info_t* info, void* data) {
  if (info->type != H5L_TYPE_HARD) return 0;
  auto* out = static_cast<Objects*>(data);
  const hid_t o = H5Oopen(group, name, H5P_DEFAULT);
  if (o < 0) return 0;
  const H5I_type_t t = H5Iget_type(o);
  H5Oclose(o);
  const std::string path = std::string("/") + name;
  if (t == H5I_DATASET) out->datasets.push_back(path);
  if (t == H5I_GROUP) out->groups.push_back(path);
  return 0;
}

Objects list_objects(hid_t file) {
  Objects out;
  out.groups.push_back("/");
  H5Lvisit(file, H5_INDEX_NAME, H5_ITER_NATIVE, collect_link, &out);
  for (const auto& g : std::vector<std::string>(out.groups)) collect_attrs(file, g, out);
  for (const auto& d : std::vector<std::string>(out.datasets)) collect_attrs(file, d, out);
  return out;
}

template <class V>
const V* pick(FuzzedDataProvider& in, const std::vector<V>& v) {
  if (v.empty()) return nullptr;
  return &v[in.ConsumeIntegralInRange<size_t>(0, v.size() - 1)];
}

// One of the types the schema uses, or one it does not.
hid_t pick_type(FuzzedDataProvider& in) {
  switch (in.ConsumeIntegralInRange(0, 6)) {
    case 0: return H5Tcopy(H5T_NATIVE_UINT8);
    case 1: return H5Tcopy(H5T_NATIVE_INT32);
    case 2: return H5Tcopy(H5T_NATIVE_INT64);
    case 3: return H5Tcopy(H5T_NATIVE_FLOAT);
    case 4: return H5Tcopy(H5T_NATIVE_DOUBLE);
    case 5: return H5Tcopy(H5T_NATIVE_INT16);
    default: {
      const hid_t s = H5Tcopy(H5T_C_S1);
      H5Tset_size(s, H5T_VARIABLE);
      return s;
    }
  }
}

// A dataset at path of a fuzz-chosen type and shape; small ones are filled from the input, large
// ones are declared only (chunked, nothing written: a size that lies about the data).
void create_dataset(hid_t file, const std::string& path, FuzzedDataProvider& in) {
  const int rank = in.ConsumeIntegralInRange(0, 4);
  hsize_t dims[4] = {1, 1, 1, 1};
  hsize_t total = 1;
  for (int i = 0; i < rank; ++i) {
    dims[i] = in.ConsumeBool() ? in.ConsumeIntegralInRange<hsize_t>(0, 8) : in.ConsumeIntegralInRange<hsize_t>(0, 1u << 20);
    total *= dims[i] ? dims[i] : 1;
  }
  const hid_t type = pick_type(in);
  const hid_t space = rank == 0 ? H5Screate(H5S_SCALAR) : H5Screate_simple(rank, dims, nullptr);
  const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  const bool small = total <= 4096 && H5Tis_variable_str(type) <= 0;
  if (!small && rank > 0) {
    hsize_t chunk[4];
    for (int i = 0; i < rank; ++i) chunk[i] = dims[i] ? std::min<hsize_t>(dims[i], 64) : 1;
    H5Pset_chunk(dcpl, rank, chunk);
  }
  const hid_t d = H5Dcreate2(file, path.c_str(), type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  if (d >= 0 && small) {
    std::vector<uint8_t> bytes = in.ConsumeBytes<uint8_t>(total * H5Tget_size(type));
    bytes.resize(total * H5Tget_size(type));
    H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes.data());
  }
  if (d >= 0) H5Dclose(d);
  H5Pclose(dcpl);
  H5Sclose(space);
  H5Tclose(type);
}

// NaN, infinities, extremes and negatives written into one element of a numeric dataset.
void poison_element(hid_t file, const std::string& path, FuzzedDataProvider& in) {
  const hid_t d = H5Dopen2(file, path.c_str(), H5P_DEFAULT);
  if (d < 0) return;
  const hid_t space = H5Dget_space(d), type = H5Dget_type(d);
  const int rank = H5Sget_simple_extent_ndims(space);
  hsize_t dims[H5S_MAX_RANK], start[H5S_MAX_RANK], one[H5S_MAX_RANK];
  H5Sget_simple_extent_dims(space, dims, nullptr);
  bool empty = false;
  for (int i = 0; i < rank; ++i) {
    empty = empty || dims[i] == 0;
    start[i] = dims[i] ? in.ConsumeIntegralInRange<hsize_t>(0, dims[i] - 1) : 0;
    one[i] = 1;
  }
  const H5T_class_t cls = H5Tget_class(type);
  if (!empty && (cls == H5T_FLOAT || cls == H5T_INTEGER) && rank >= 0) {
    const hid_t mem = H5Screate_simple(1, one, nullptr);
    if (rank > 0) H5Sselect_hyperslab(space, H5S_SELECT_SET, start, nullptr, one, nullptr);
    if (cls == H5T_FLOAT) {
      const double menu[] = {std::nan(""), INFINITY, -INFINITY, 1e300, -1e38, -1, 0, 5e-324};
      const double v = menu[in.ConsumeIntegralInRange(0, 7)];
      H5Dwrite(d, H5T_NATIVE_DOUBLE, mem, rank > 0 ? space : H5S_ALL, H5P_DEFAULT, &v);
    } else {
      const int64_t menu[] = {std::numeric_limits<int64_t>::min(), std::numeric_limits<int64_t>::max(), -1, 0,
                              1 << 30, 255, 256};
      const int64_t v = menu[in.ConsumeIntegralInRange(0, 6)];
      H5Dwrite(d, H5T_NATIVE_INT64, mem, rank > 0 ? space : H5S_ALL, H5P_DEFAULT, &v);
    }
    H5Sclose(mem);
  }
  H5Tclose(type);
  H5Sclose(space);
  H5Dclose(d);
}

// An attribute (replacing one of that name) of a fuzz-chosen type: an integer or number that may
// lie (a count past the data, negative), a string (broken JSON, a wrong kind), or a small array.
void write_attribute(hid_t file, const std::string& object, const std::string& name, FuzzedDataProvider& in) {
  const hid_t o = H5Oopen(file, object.c_str(), H5P_DEFAULT);
  if (o < 0) return;
  if (H5Aexists(o, name.c_str()) > 0) H5Adelete(o, name.c_str());
  const int kind = in.ConsumeIntegralInRange(0, 3);
  if (kind == 0 || kind == 1) {
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t type = kind == 0 ? H5T_NATIVE_INT64 : H5T_NATIVE_DOUBLE;
    const hid_t a = H5Acreate2(o, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT);
    if (kind == 0) {
      const int64_t v = in.ConsumeIntegral<int64_t>();
      if (a >= 0) H5Awrite(a, type, &v);
    } else {
      const double v = in.ConsumeFloatingPoint<double>();
      if (a >= 0) H5Awrite(a, type, &v);
    }
    if (a >= 0) H5Aclose(a);
    H5Sclose(space);
  } else if (kind == 2) {
    const std::string text = in.ConsumeRandomLengthString(256);
    const hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, H5T_VARIABLE);
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t a = H5Acreate2(o, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT);
    const char* p = text.c_str();
    if (a >= 0) H5Awrite(a, type, &p), H5Aclose(a);
    H5Sclose(space);
    H5Tclose(type);
  } else {
    const hsize_t n = in.ConsumeIntegralInRange<hsize_t>(0, 6);
    std::vector<int32_t> v(n);
    for (auto& x : v) x = in.ConsumeIntegral<int32_t>();
    const hid_t space = H5Screate_simple(1, &n, nullptr);
    const hid_t a = H5Acreate2(o, name.c_str(), H5T_NATIVE_INT32, space, H5P_DEFAULT, H5P_DEFAULT);
    if (a >= 0) H5Awrite(a, H5T_NATIVE_INT32, v.data()), H5Aclose(a);
    H5Sclose(space);
  }
  H5Oclose(o);
}

// Names the schema looks for, for renames and new objects.
std::string plausible_name(FuzzedDataProvider& in) {
  const char* menu[] = {"demo_0", "demo_1", "demo_9", "rollout_0", "obs", "actions", "wrist_rgb", "button_state",
                        "mic", "audio", "mask", "train", "valid", "embedding", "logits", "predicted_state",
                        "num_samples", "total", "env", ""};
  const std::string base = menu[in.ConsumeIntegralInRange<size_t>(0, std::size(menu) - 1)];
  return base.empty() ? in.ConsumeRandomLengthString(12) : base;
}

void apply_edits(hid_t file, FuzzedDataProvider& in) {
  const int n = in.ConsumeIntegralInRange(1, 8);
  for (int k = 0; k < n && in.remaining_bytes() > 0; ++k) {
    const Objects objs = list_objects(file);
    switch (in.ConsumeIntegralInRange(0, 8)) {
      case 0:  // delete a dataset or group
        if (const auto* p = pick(in, in.ConsumeBool() ? objs.datasets : objs.groups); p && *p != "/")
          H5Ldelete(file, p->c_str(), H5P_DEFAULT);
        break;
      case 1:  // delete an attribute
        if (const auto* a = pick(in, objs.attrs)) H5Adelete_by_name(file, a->first.c_str(), a->second.c_str(), H5P_DEFAULT);
        break;
      case 2:  // a dataset replaced by one of another type and shape
        if (const auto* p = pick(in, objs.datasets)) {
          const std::string path = *p;
          H5Ldelete(file, path.c_str(), H5P_DEFAULT);
          create_dataset(file, path, in);
        }
        break;
      case 3:  // special values in an array
        if (const auto* p = pick(in, objs.datasets)) poison_element(file, *p, in);
        break;
      case 4:  // an attribute rewritten
        if (const auto* a = pick(in, objs.attrs)) write_attribute(file, a->first, a->second, in);
        break;
      case 5:  // a dataset where a group should be, or the other way round
        if (const auto* p = pick(in, in.ConsumeBool() ? objs.datasets : objs.groups); p && *p != "/") {
          const std::string path = *p;
          const bool was_dataset = std::find(objs.datasets.begin(), objs.datasets.end(), path) != objs.datasets.end();
          H5Ldelete(file, path.c_str(), H5P_DEFAULT);
          if (was_dataset) {
            const hid_t g = H5Gcreate2(file, path.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
            if (g >= 0) H5Gclose(g);
          } else {
            create_dataset(file, path, in);
          }
        }
        break;
      case 6:  // a hard link aliasing an object elsewhere (duplicate episodes, or a cycle)
        if (const auto* target = pick(in, in.ConsumeBool() ? objs.groups : objs.datasets))
          if (const auto* where = pick(in, objs.groups)) {
            const std::string link = (*where == "/" ? std::string() : *where) + "/" + plausible_name(in);
            H5Lcreate_hard(file, target->c_str(), file, link.c_str(), H5P_DEFAULT, H5P_DEFAULT);
          }
        break;
      case 7:  // a rename
        if (const auto* p = pick(in, in.ConsumeBool() ? objs.datasets : objs.groups); p && *p != "/") {
          const std::string parent = p->substr(0, p->rfind('/'));
          H5Lmove(file, p->c_str(), file, (parent + "/" + plausible_name(in)).c_str(), H5P_DEFAULT, H5P_DEFAULT);
        }
        break;
      default:  // a new attribute or dataset the schema may or may not expect
        if (const auto* g = pick(in, objs.groups)) {
          const std::string name = plausible_name(in);
          if (in.ConsumeBool()) write_attribute(file, *g, name, in);
          else create_dataset(file, (*g == "/" ? std::string() : *g) + "/" + name, in);
        }
        break;
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace ipress;
  static const bool quiet = (H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr), true);
  (void)quiet;
  FuzzedDataProvider in(data, size);
  const size_t which = in.ConsumeIntegralInRange<size_t>(0, bases().size() - 1);
  const std::vector<uint8_t>& base = bases()[which];
  const std::string path = fuzz::write_input(which == 2 ? "schema_features.h5" : "schema_episodes.h5", base.data(), base.size());
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  if (file < 0) std::abort();  // the base file is valid
  apply_edits(file, in);
  if (H5Fclose(file) < 0) return 0;

  if (which == 2) fuzz::read_feature_cache(path);
  else fuzz::read_episode_file(path);
  return 0;
}
