// data/feature_cache.h: shapes and content (equal to infer_windows on the same checkpoint; state =
// sigmoid(logit) >= threshold), reuse while valid, rebuild when the checkpoint changes, errors.
#include "ipress/ast/features.h"
#include "ipress/data/feature_cache.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>

#include "ipress/ast/click_detector.h"
#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/data/hdf5.h"

#include <hdf5.h>
#include <functional>
#include "unit/click_test_data.h"

using namespace ipress;
using namespace ipress::data;
using namespace ipress::ast;
using testing_support::ClickTempDir;

namespace {
void write_click_ckpt(const std::string& path, uint64_t seed) {
  Generator g(seed);
  nn::AST m(nn::ast_preset("ast-tiny", 298, 128, 1), g);
  audio::NormStats s;
  s.mean = -6.0f;
  s.std = 3.0f;
  ast::save_ast_checkpoint(path, m, s, "click", {"pressed"}, 0, {{"click.threshold", "0.5"}});
}
// The cache of ck over data at out, one thread, quiet.
FeatureCacheOptions cache_options(const std::string& data, const std::string& ck, const std::string& out) {
  FeatureCacheOptions o;
  o.data = data;
  o.ast = ck;
  o.out = out;
  o.batch = 4;
  o.threads = 1;
  o.quiet = true;
  return o;
}
}  // namespace

TEST(FeatureCache, ContentReuseAndRebuild) {
  ClickTempDir dir("features");
  const std::string data = dir.file("d.h5"), ck = dir.file("ck.safetensors"), out = dir.file("f.h5");
  testing_support::write_click_dataset(data, 2);
  write_click_ckpt(ck, 1);
  FeatureCacheOptions o = cache_options(data, ck, out);
  EXPECT_EQ(ensure_feature_cache(o), CacheStatus::Built);
  {
    FeatureCache fc(out);
    EXPECT_EQ(fc.ast_hash(), file_content_hash(ck));
    EXPECT_TRUE(fc.matches(ck));
    EXPECT_EQ(fc.embedding_dim(), 192);
    EXPECT_EQ(fc.num_classes(), 1);
    EXPECT_EQ(fc.ast_task(), "click");
    DatasetReader reader(data);
    ASSERT_EQ(fc.episodes(), reader.episodes());
    // Independent path: the same checkpoint run directly on the windows.
    ast::AstCheckpoint m = ast::load_ast_checkpoint(ck);
    AudioWindows w(reader, {});
    data::WindowOutputs ref = ast::infer_windows(*m.model, w, m.norm, 3);
    int64_t k0 = 0;
    for (const std::string& ep : reader.episodes()) {
      const int64_t T = reader.meta(ep).num_samples;
      EXPECT_EQ(fc.num_steps(ep), T);
      const std::vector<float> e = fc.embedding(ep), l = fc.logits(ep);
      const std::vector<float> pm = fc.embedding(ep, nn::AstPooling::PatchMax);
      const std::vector<uint8_t> s = fc.predicted_state(ep);
      ASSERT_EQ(e.size(), size_t(T * 192));
      ASSERT_EQ(pm.size(), size_t(T * 192));
      ASSERT_EQ(l.size(), size_t(T));
      for (int64_t i = 0; i < T * 192; ++i) ASSERT_NEAR(e[i], ref.embedding[k0 * 192 + i], 1e-5);
      for (int64_t i = 0; i < T * 192; ++i) ASSERT_NEAR(pm[i], ref.patch_max[k0 * 192 + i], 1e-5);
      EXPECT_NE(pm, e);
      for (int64_t t = 0; t < T; ++t) {
        ASSERT_NEAR(l[t], ref.logits[k0 + t], 1e-5);
        EXPECT_EQ(s[t], 1.0 / (1.0 + std::exp(-l[t])) >= 0.5 ? 1 : 0);
      }
      k0 += T;
    }
    EXPECT_THROW(fc.embedding("demo_7"), Error);
  }
  const auto mtime = std::filesystem::last_write_time(out);
  EXPECT_EQ(ensure_feature_cache(o), CacheStatus::Reused);
  EXPECT_EQ(std::filesystem::last_write_time(out), mtime);
  // A different checkpoint at the same path: stale, rebuilt.
  write_click_ckpt(ck, 2);
  EXPECT_FALSE(FeatureCache(out).matches(ck));
  EXPECT_EQ(ensure_feature_cache(o), CacheStatus::Built);
  EXPECT_TRUE(FeatureCache(out).matches(ck));
  EXPECT_EQ(ensure_feature_cache(o), CacheStatus::Reused);
  o.force = true;
  EXPECT_EQ(ensure_feature_cache(o), CacheStatus::Built);
  // A cache of format 1 (before embedding_patch_max): its cls embedding still reads, the
  // patch-max one is an error naming the file, and ensure_feature_cache rebuilds it.
  {
    h5::File f = h5::File::open(out, h5::File::Mode::ReadWrite);
    f.set_attr("format_version", int64_t{1});
  }
  {
    FeatureCache old(out);
    EXPECT_NO_THROW(old.embedding(old.episodes().front()));
    std::string msg;
    try {
      old.embedding(old.episodes().front(), nn::AstPooling::PatchMax);
    } catch (const Error& e) {
      msg = e.what();
    }
    EXPECT_NE(msg.find(out), std::string::npos) << msg;
    EXPECT_NE(msg.find("ipress features --force"), std::string::npos) << msg;
  }
  o.force = false;
  EXPECT_EQ(ensure_feature_cache(o), CacheStatus::Built);
  EXPECT_EQ(ensure_feature_cache(o), CacheStatus::Reused);
  // Not a cache.
  EXPECT_THROW(FeatureCache{data}, Error);
  EXPECT_FALSE(std::filesystem::exists(out + ".tmp"));
}

// Found by fuzz_dataset_schema: a cache whose arrays are not (T, D), (T, C), (T,) was read as it
// was (a scalar embedding came back as one value), so train-policy would index past it.
TEST(FeatureCache, ArraysOfTheWrongShapeAreRefusedNamingTheArray) {
  ClickTempDir dir("features_shape");
  const std::string data = dir.file("d.h5"), ck = dir.file("ck.safetensors"), out = dir.file("f.h5");
  testing_support::write_click_dataset(data, 1);
  write_click_ckpt(ck, 1);
  ensure_feature_cache(cache_options(data, ck, out));
  const std::string ep = FeatureCache(out).episodes().front();
  const int64_t T = FeatureCache(out).num_steps(ep);
  // Replaces /data/<ep>/<name> with a float array of the given shape (rank 0: a scalar).
  auto replace = [&](const char* name, std::vector<hsize_t> dims) {
    const hid_t f = H5Fopen(out.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    const std::string path = "/data/" + ep + "/" + name;
    ASSERT_GE(H5Ldelete(f, path.c_str(), H5P_DEFAULT), 0);
    const hid_t space = dims.empty() ? H5Screate(H5S_SCALAR) : H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
    const hid_t d = H5Dcreate2(f, path.c_str(), H5T_NATIVE_FLOAT, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(d, 0);
    H5Dclose(d);
    H5Sclose(space);
    H5Fclose(f);
  };
  auto message = [&](const std::function<void()>& read) {
    try {
      read();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  replace("embedding", {});
  EXPECT_NE(message([&] { FeatureCache(out).embedding(ep); })
                .find(out + ": /data/" + ep + "/embedding: shape (), expected (" + std::to_string(T) + ", 192)"),
            std::string::npos);
  replace("logits", {static_cast<hsize_t>(T + 1), 1});
  EXPECT_NE(message([&] { FeatureCache(out).logits(ep); })
                .find("/logits: shape (" + std::to_string(T + 1) + ", 1), expected (" + std::to_string(T) + ", 1)"),
            std::string::npos);
  replace("embedding_patch_max", {static_cast<hsize_t>(T), 191});
  EXPECT_NE(message([&] { FeatureCache(out).embedding(ep, nn::AstPooling::PatchMax); }).find("expected (" + std::to_string(T) + ", 192)"),
            std::string::npos);
  replace("predicted_state", {static_cast<hsize_t>(T), 2});
  EXPECT_NE(message([&] { FeatureCache(out).num_steps(ep); }).find("/predicted_state: shape (" + std::to_string(T) + ", 2), expected (T,)"),
            std::string::npos);
  // Nor does a rebuild-on-demand caller trust it: the cache is not valid for its data any more.
  EXPECT_FALSE(feature_cache_valid(out, file_content_hash(ck), DatasetReader(data)));
}
