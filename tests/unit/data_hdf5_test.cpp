// data/hdf5.h: round trips of datasets (all numeric types, chunked + gzip + shuffle, row ranges),
// attributes (string, numbers, bool, string list), groups, copying, and error messages that name
// the file and the object.
#include "ipress/data/hdf5.h"

#include <gtest/gtest.h>
#include <hdf5.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "ipress/base/error.h"

#include "support/error_of.h"

namespace fs = std::filesystem;
using namespace ipress::data::h5;
using ipress::testing::error_of;

namespace {

struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() / ("ipress_h5_test_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

}  // namespace

TEST(DataHdf5, DatasetsRoundTripAllTypes) {
  TempDir dir;
  const std::string path = dir.file("a.h5");
  std::vector<float> f(2 * 3 * 5);
  for (size_t i = 0; i < f.size(); ++i) f[i] = 0.25f * static_cast<float>(i) - 3.0f;
  std::vector<uint8_t> u(7 * 4 * 4 * 3);
  for (size_t i = 0; i < u.size(); ++i) u[i] = static_cast<uint8_t>(i * 37);
  std::vector<double> d = {1e-300, -2.5, 3.14159};
  std::vector<int32_t> i32 = {-7, 0, 2147483647};
  std::vector<int64_t> i64 = {-(int64_t{1} << 40), 5};
  {
    File file = File::create(path);
    Group g = file.create_group("data/demo_0");  // intermediate groups are created
    g.write_dataset("actions", f, {2, 3, 5});
    g.write_dataset("obs/wrist_rgb", u, {7, 4, 4, 3}, DatasetOptions{{1, 4, 4, 3}, 4, true});
    g.write_dataset("d", d, {3});
    g.write_dataset("i32", i32, {3});
    g.write_dataset("i64", i64, {2});
    g.write_dataset("empty", std::vector<float>{}, {0, 3}, DatasetOptions{{1, 3}, 4, true});
    file.close();
  }
  File file = File::open(path);
  Group g = file.open_group("data/demo_0");
  EXPECT_TRUE(g.is_dataset("obs/wrist_rgb"));
  EXPECT_TRUE(g.is_group("obs"));
  EXPECT_FALSE(g.exists("obs/nothing"));
  EXPECT_FALSE(g.exists("nothing/deeper"));
  Dataset a = g.open_dataset("actions");
  EXPECT_EQ(a.shape(), (std::vector<uint64_t>{2, 3, 5}));
  EXPECT_EQ(a.dtype(), DType::F32);
  EXPECT_EQ(a.read<float>(), f);
  // numeric conversion on read
  const auto as_double = a.read<double>();
  for (size_t i = 0; i < f.size(); ++i) EXPECT_EQ(as_double[i], static_cast<double>(f[i]));
  Dataset img = g.open_dataset("obs/wrist_rgb");
  EXPECT_EQ(img.dtype(), DType::U8);
  EXPECT_EQ(img.read<uint8_t>(), u);
  const auto rows = img.read_rows<uint8_t>(2, 3);
  ASSERT_EQ(rows.size(), 3u * 48u);
  EXPECT_TRUE(std::equal(rows.begin(), rows.end(), u.begin() + 2 * 48));
  EXPECT_EQ(g.open_dataset("d").read<double>(), d);
  EXPECT_EQ(g.open_dataset("i32").read<int32_t>(), i32);
  EXPECT_EQ(g.open_dataset("i64").read<int64_t>(), i64);
  EXPECT_EQ(g.open_dataset("i64").dtype(), DType::I64);
  EXPECT_EQ(g.open_dataset("empty").shape(), (std::vector<uint64_t>{0, 3}));
  EXPECT_TRUE(g.open_dataset("empty").read<float>().empty());
  EXPECT_EQ(file.children(), (std::vector<std::string>{"data"}));
  EXPECT_NE(error_of([&] { img.read_rows<uint8_t>(5, 3); }).find("out of range"), std::string::npos);
}

TEST(DataHdf5, GzipActuallyCompresses) {
  TempDir dir;
  const std::vector<uint8_t> zeros(64 * 64 * 3 * 20, 7);
  {
    File f = File::create(dir.file("plain.h5"));
    f.write_dataset("x", zeros, {20, 64, 64, 3});
  }
  {
    File f = File::create(dir.file("gz.h5"));
    f.write_dataset("x", zeros, {20, 64, 64, 3}, DatasetOptions{{1, 64, 64, 3}, 4, true});
  }
  // a constant image compresses by far more than 10x; the plain file holds the raw 245 kB
  EXPECT_GT(fs::file_size(dir.file("plain.h5")), zeros.size());
  EXPECT_LT(fs::file_size(dir.file("gz.h5")) * 10, zeros.size());
  EXPECT_EQ(File::open(dir.file("gz.h5")).open_dataset("x").read<uint8_t>(), zeros);
}

TEST(DataHdf5, AttributesRoundTrip) {
  TempDir dir;
  const std::string path = dir.file("attrs.h5");
  {
    File file = File::create(path);
    Group g = file.create_group("data");
    g.set_attr("env", std::string(R"({"a": 1, "name": "tactile"})"));
    g.set_attr("total", int64_t{42});
    g.set_attr("rate_hz", 48000.0);
    g.set_attr("success", true);
    g.set_attr("seed", uint64_t{0xFEDCBA9876543210ull});
    g.set_attr("names", std::vector<std::string>{"demo_0", "demo_10", "x"});
    g.set_attr("total", int64_t{43});  // overwrite
    file.write_strings("mask/train", {"demo_0", "demo_2"});
  }
  File file = File::open(path);
  Group g = file.open_group("data");
  EXPECT_EQ(g.attr_string("env"), R"({"a": 1, "name": "tactile"})");
  EXPECT_EQ(g.attr_int("total"), 43);
  EXPECT_EQ(g.attr_double("total"), 43.0);
  EXPECT_EQ(g.attr_double("rate_hz"), 48000.0);
  EXPECT_TRUE(g.attr_bool("success"));
  EXPECT_EQ(g.attr_uint("seed"), 0xFEDCBA9876543210ull);
  EXPECT_EQ(g.attr_strings("names"), (std::vector<std::string>{"demo_0", "demo_10", "x"}));
  EXPECT_TRUE(g.has_attr("env"));
  EXPECT_FALSE(g.has_attr("nope"));
  EXPECT_EQ(g.attr_names().size(), 6u);
  EXPECT_EQ(file.open_dataset("mask/train").read_strings(), (std::vector<std::string>{"demo_0", "demo_2"}));
  EXPECT_EQ(file.open_dataset("mask/train").dtype(), DType::String);

  const std::string missing = error_of([&] { g.attr_int("nope"); });
  EXPECT_NE(missing.find(path), std::string::npos) << missing;
  EXPECT_NE(missing.find("/data"), std::string::npos) << missing;
  EXPECT_NE(missing.find("'nope' not found"), std::string::npos) << missing;
  EXPECT_NE(error_of([&] { g.attr_int("env"); }).find("not a number"), std::string::npos);
  EXPECT_NE(error_of([&] { g.attr_string("total"); }).find("not a string"), std::string::npos);
}

TEST(DataHdf5, CopyBetweenFiles) {
  TempDir dir;
  {
    File src = File::create(dir.file("src.h5"));
    Group g = src.create_group("demo_0");
    g.set_attr("seed", int64_t{9});
    g.write_dataset("obs/x", std::vector<float>{1, 2, 3}, {3});
  }
  {
    File src = File::open(dir.file("src.h5"));
    File dst = File::create(dir.file("dst.h5"));
    Group data = dst.create_group("data");
    data.copy_from(src, "demo_0", "demo_5");
    EXPECT_NE(error_of([&] { data.copy_from(src, "demo_0", "demo_5"); }).find("already exists"), std::string::npos);
  }
  File dst = File::open(dir.file("dst.h5"));
  Group g = dst.open_group("data/demo_5");
  EXPECT_EQ(g.attr_int("seed"), 9);
  EXPECT_EQ(g.open_dataset("obs/x").read<float>(), (std::vector<float>{1, 2, 3}));
}

TEST(DataHdf5, ErrorsNameFileAndObject) {
  TempDir dir;
  const std::string text = dir.file("not.h5");
  std::ofstream(text) << "hello, not hdf5\n";
  EXPECT_NE(error_of([&] { File::open(text); }).find("not an HDF5 file"), std::string::npos);
  EXPECT_NE(error_of([&] { File::open(dir.file("missing.h5")); }).find("no such file"), std::string::npos);
  EXPECT_FALSE(File::is_hdf5(text));
  EXPECT_NE(error_of([&] { File::create(dir.file("no/such/dir/x.h5")); }).find("cannot create"), std::string::npos);

  const std::string path = dir.file("e.h5");
  File f = File::create(path);
  f.write_dataset("x", std::vector<float>{1, 2}, {2});
  const std::string e1 = error_of([&] { f.open_dataset("data/demo_0/actions"); });
  EXPECT_NE(e1.find(path + ": /data/demo_0/actions: dataset not found"), std::string::npos) << e1;
  EXPECT_NE(error_of([&] { f.open_group("x"); }).find("is not a group"), std::string::npos);
  EXPECT_NE(error_of([&] { f.write_dataset("x", std::vector<float>{1}, {1}); }).find("already exists"),
            std::string::npos);
  EXPECT_NE(error_of([&] { f.write_dataset("y", std::vector<float>{1, 2, 3}, {2}); }).find("3 elements"),
            std::string::npos);
  EXPECT_TRUE(File::is_hdf5(path));
}

// Found by fuzz_dataset (session 18): libhdf5 converts a stored number by the bit fields of its
// datatype message without checking them against the size, and a corrupt precision made
// H5T__bit_find read out of bounds inside H5Aread. The file here is valid but for one field: the
// 64-bit integer type message's precision (bytes: version 1 / class 0, flags, size 8, offset 0,
// precision 64) patched to 65535 bits. Reading it is now one error naming the object.
TEST(DataHdf5, ACorruptNumberTypeIsAnErrorNotAnOutOfBoundsRead) {
  TempDir dir;
  const std::string path = dir.file("corrupt_type.h5");
  {
    File f = File::create(path);
    f.set_attr("count", int64_t{7});
    f.write_dataset<int64_t>("values", std::vector<int64_t>{1, 2, 3}.data(), {3});
  }
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  in.close();
  const std::string message("\x10\x08\x00\x00\x08\x00\x00\x00\x00\x00\x40\x00", 12);
  size_t patched = 0;
  for (size_t at = bytes.find(message); at != std::string::npos; at = bytes.find(message, at + 1)) {
    bytes[at + 10] = '\xff';
    bytes[at + 11] = '\xff';
    ++patched;
  }
  ASSERT_GE(patched, 2u) << "the int64 type messages of the attribute and the dataset";
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
  File f = File::open(path);
  EXPECT_NE(error_of([&] { (void)f.attr_int("count"); }).find(path + ": /: attribute 'count': corrupt number type (8 bytes, 65535 bits"),
            std::string::npos)
      << error_of([&] { (void)f.attr_int("count"); });
  EXPECT_NE(error_of([&] { (void)f.open_dataset("values").read<int64_t>(); }).find("values: corrupt number type"),
            std::string::npos)
      << error_of([&] { (void)f.open_dataset("values").read<int64_t>(); });
}

// Found by fuzz_dataset (session 18): a compact dataset's values live in its layout message, and
// libhdf5 copied the dataspace's worth out of a message whose size field said less (a heap
// overread inside H5Dread). Here the 32-byte compact data of 8 int32 have their size field
// (layout message version 3, class 0 = compact) patched to 16.
TEST(DataHdf5, ACompactDatasetShorterThanItsDataspaceIsAnError) {
  TempDir dir;
  const std::string path = dir.file("corrupt_compact.h5");
  const std::vector<int32_t> values = {0x11111111, 0x22222222, 0x33333333, 0x44444444,
                                       0x55555555, 0x66666666, 0x77777777, 0x08080808};
  {
    const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    const hsize_t n = values.size();
    const hid_t space = H5Screate_simple(1, &n, nullptr);
    const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    H5Pset_layout(dcpl, H5D_COMPACT);
    const hid_t d = H5Dcreate2(f, "values", H5T_STD_I32LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    H5Dwrite(d, H5T_NATIVE_INT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
    H5Dclose(d);
    H5Pclose(dcpl);
    H5Sclose(space);
    H5Fclose(f);
  }
  {
    File f = File::open(path);
    EXPECT_EQ(f.open_dataset("values").read<int32_t>(), values);  // intact, it reads
  }
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  in.close();
  const std::string message = std::string("\x03\x00\x20\x00", 4) + std::string("\x11\x11\x11\x11", 4);
  const size_t at = bytes.find(message);
  ASSERT_NE(at, std::string::npos) << "the compact layout message";
  bytes[at + 2] = '\x10';
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
  File f = File::open(path);
  const std::string e = error_of([&] { (void)f.open_dataset("values").read<int32_t>(); });
  EXPECT_NE(e.find(path + ": /values: compact data of 16 bytes for 8 values of 4 bytes (corrupt layout)"), std::string::npos)
      << e;
}

// Found by fuzz_dataset (session 18): libhdf5 copies a chunk out at its full size however few
// bytes the filters returned; a mutation had turned the mic track's gzip filter into shuffle,
// which keeps the 67 420 stored bytes, and H5Dread copied 96 000 from them (a heap overread).
// Here a shuffle-filtered chunk of 100 floats is written directly (H5Dwrite_chunk) with half its
// bytes; reading it is one error naming the dataset.
TEST(DataHdf5, AChunkShorterThanItsSizeAfterSizeKeepingFiltersIsAnError) {
  TempDir dir;
  const std::string path = dir.file("short_chunk.h5");
  {
    const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    const hsize_t n = 100;
    const hid_t space = H5Screate_simple(1, &n, nullptr);
    const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    H5Pset_chunk(dcpl, 1, &n);
    H5Pset_shuffle(dcpl);
    const hid_t d = H5Dcreate2(f, "mic", H5T_IEEE_F32LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    const std::vector<uint8_t> half(200, 0x3f);
    const hsize_t offset = 0;
    ASSERT_GE(H5Dwrite_chunk(d, H5P_DEFAULT, 0, &offset, half.size(), half.data()), 0);
    H5Dclose(d);
    H5Pclose(dcpl);
    H5Sclose(space);
    H5Fclose(f);
  }
  File f = File::open(path);
  const std::string e = error_of([&] { (void)f.open_dataset("mic").read<float>(); });
  EXPECT_NE(e.find(path + ": /mic: a chunk of 200 bytes in the file where its filters keep the 400-byte chunk size"),
            std::string::npos)
      << e;
  EXPECT_NE(error_of([&] { (void)f.open_dataset("mic").read_rows<float>(0, 10); }).find("corrupt layout"),
            std::string::npos);
}
