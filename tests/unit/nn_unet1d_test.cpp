// nn/unet1d.h: Diffusion Policy's parameter names, the parameter count of the reference notes'
// [256,512,1024] / step-embed 128 / 2-camera config (66.7 M, computed analytically there), the
// sinusoidal embedding's closed form, shapes, FiLM-off variant and shape errors; the FiLM split
// (precompute_global + forward with the cache) against the unsplit forward.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <set>

#include "ipress/base/error.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/nn/unet1d.h"

using namespace ipress;

namespace {

nn::Unet1dOptions small_options() {
  nn::Unet1dOptions o;
  o.input_dim = 2;
  o.global_cond_dim = 6;
  o.diffusion_step_embed_dim = 16;
  o.down_dims = {8, 16, 32};
  return o;
}

}  // namespace

TEST(Unet1d, DiffusionPolicyParameterNames) {
  Generator gen(1);
  nn::ConditionalUnet1D unet(small_options(), gen);
  std::set<std::string> names;
  for (const auto& kv : unet.named_parameters()) names.insert(kv.first);
  for (const char* n : {"diffusion_step_encoder.1.weight", "diffusion_step_encoder.3.bias",
                        "down_modules.0.0.blocks.0.block.0.weight", "down_modules.0.0.blocks.0.block.1.weight",
                        "down_modules.0.0.cond_encoder.1.weight", "down_modules.0.0.residual_conv.weight",
                        "down_modules.0.2.conv.weight", "down_modules.1.2.conv.bias", "mid_modules.1.blocks.1.block.0.bias",
                        "up_modules.0.0.residual_conv.weight", "up_modules.1.2.conv.weight",
                        "final_conv.0.block.0.weight", "final_conv.1.weight"})
    EXPECT_TRUE(names.count(n)) << n;
  EXPECT_FALSE(names.count("down_modules.2.2.conv.weight"));  // last level: Identity
  EXPECT_FALSE(names.count("down_modules.0.1.residual_conv.weight"));  // in == out: identity
  EXPECT_EQ(unet.named_parameters().front().first.rfind("mid_modules.0.", 0), 0u);
  // Upsample is a transposed conv: weight (Cin, Cout, 4)
  for (const auto& kv : unet.named_parameters())
    if (kv.first == "up_modules.0.2.conv.weight") {
      EXPECT_EQ(kv.second.shape(), Shape({16, 16, 4}));
    }
  // FiLM: cond_encoder predicts scale and bias, 2 * out channels
  for (const auto& kv : unet.named_parameters())
    if (kv.first == "mid_modules.0.cond_encoder.1.weight") {
      EXPECT_EQ(kv.second.shape(), Shape({64, 16 + 6}));
    }
}

// Parameter count of the U-Net from its layer list (biases and GroupNorm affine included).
int64_t closed_form_count(int64_t da, int64_t gc, int64_t d, const std::vector<int64_t>& dd, int64_t k) {
  auto conv = [](int64_t i, int64_t o, int64_t kk) { return o * i * kk + o; };
  auto lin = [](int64_t i, int64_t o) { return o * i + o; };
  const int64_t cond = d + gc;
  auto crb = [&](int64_t i, int64_t o) {
    return conv(i, o, k) + 2 * o + conv(o, o, k) + 2 * o + lin(cond, 2 * o) + (i != o ? conv(i, o, 1) : 0);
  };
  std::vector<int64_t> dims = {da};
  dims.insert(dims.end(), dd.begin(), dd.end());
  int64_t n = lin(d, 4 * d) + lin(4 * d, d);
  for (size_t l = 0; l + 1 < dims.size(); ++l) {
    n += crb(dims[l], dims[l + 1]) + crb(dims[l + 1], dims[l + 1]);
    if (l + 2 < dims.size()) n += conv(dims[l + 1], dims[l + 1], 3);  // Downsample1d
  }
  n += 2 * crb(dd.back(), dd.back());
  for (size_t l = dims.size() - 2; l >= 1; --l)
    n += crb(2 * dims[l + 1], dims[l]) + crb(dims[l], dims[l]) + dims[l] * dims[l] * 4 + dims[l];  // + Upsample1d
  n += conv(dd[0], dd[0], k) + 2 * dd[0] + conv(dd[0], da, 1);
  return n;
}

TEST(Unet1d, PaperScaleParameterCount) {
  // The reference notes' PushT hybrid count (Da 2, cond 2 x (64+2), [512,1024,2048], d 128): 251.5 M.
  EXPECT_NEAR(double(closed_form_count(2, 132, 128, {512, 1024, 2048}, 5)) / 1e6, 251.5, 0.05);
  // Our module at [256,512,1024] (Da 10, 2 x (2 x 64 + 9) global cond, d 128; the notes list
  // 66.7 M for this row, the layer list gives 66.92 M, as does PyTorch for the same module).
  nn::Unet1dOptions o;
  o.input_dim = 10;
  o.global_cond_dim = 2 * (2 * 64 + 9);
  Generator gen(2);
  nn::ConditionalUnet1D unet(o, gen);
  EXPECT_EQ(unet.num_parameters(), closed_form_count(10, 274, 128, {256, 512, 1024}, 5));
  EXPECT_NEAR(double(unet.num_parameters()) / 1e6, 66.92, 0.01);
}

TEST(Unet1d, SinusoidalEmbeddingClosedForm) {
  nn::SinusoidalPosEmb emb(8);
  Tensor y = emb.forward(from_vector({0.f, 5.f}));
  ASSERT_EQ(y.shape(), Shape({2, 8}));
  for (int i = 0; i < 4; ++i) {
    const double f = std::exp(-i * std::log(10000.0) / 3.0);
    EXPECT_NEAR(y.at({0, i}), 0.0, 1e-7);
    EXPECT_NEAR(y.at({0, 4 + i}), 1.0, 1e-7);
    EXPECT_NEAR(y.at({1, i}), std::sin(5.0 * f), 1e-6);
    EXPECT_NEAR(y.at({1, 4 + i}), std::cos(5.0 * f), 1e-6);
  }
}

TEST(Unet1d, ShapesWithAndWithoutFilmScaleAndCond) {
  Generator gen(3);
  nn::ConditionalUnet1D unet(small_options(), gen);
  Tensor y = unet.forward(randn({3, 16, 2}, gen), from_vector({0.f, 50.f, 99.f}), randn({3, 6}, gen));
  EXPECT_EQ(y.shape(), Shape({3, 16, 2}));
  auto o = small_options();
  o.cond_predict_scale = false;
  o.global_cond_dim = 0;
  nn::ConditionalUnet1D plain(o, gen);
  EXPECT_EQ(plain.forward(randn({1, 8, 2}, gen), from_vector({1.f}), Tensor()).shape(), Shape({1, 8, 2}));
  for (const auto& kv : plain.named_parameters())
    if (kv.first == "mid_modules.0.cond_encoder.1.weight") {
      EXPECT_EQ(kv.second.shape(), Shape({32, 16}));
    }
}

TEST(Unet1d, Errors) {
  Generator gen(4);
  nn::ConditionalUnet1D unet(small_options(), gen);
  EXPECT_THROW(unet.forward(zeros({1, 6, 2}), from_vector({0.f}), zeros({1, 6})), Error);  // 6 % 4 != 0
  EXPECT_THROW(unet.forward(zeros({1, 8, 3}), from_vector({0.f}), zeros({1, 6})), Error);
  EXPECT_THROW(unet.forward(zeros({1, 8, 2}), from_vector({0.f}), zeros({1, 5})), Error);
  EXPECT_THROW(unet.forward(zeros({1, 8, 2}), from_vector({0.f}), Tensor()), Error);
  EXPECT_THROW(unet.forward(zeros({2, 8, 2}), from_vector({0.f}), zeros({2, 6})), Error);
  auto bad = small_options();
  bad.down_dims = {12, 16};
  EXPECT_THROW(nn::ConditionalUnet1D(bad, gen), Error);
}

// The split is exact algebra (Mish is elementwise), so it differs from the unsplit forward (itself
// checked against PyTorch in nn_unet1d_golden_test) only by float summation order: 1e-5 of the
// output's scale, with and without FiLM scale, over several steps reusing one cache.
TEST(Unet1d, FilmSplitEqualsUnsplitForward) {
  for (bool scale : {true, false}) {
    Generator gen(5);
    auto o = small_options();
    o.cond_predict_scale = scale;
    nn::ConditionalUnet1D unet(o, gen);
    NoGradGuard no_grad;
    const Tensor g = randn({3, 6}, gen);
    const auto cache = unet.precompute_global(g);
    for (float t : {0.f, 37.f, 99.f}) {
      const Tensor x = randn({3, 16, 2}, gen), ts = from_vector({t, t + 0.5f, 2.f});
      const std::vector<float> ref = unet.forward(x, ts, g).to_vector();
      const std::vector<float> split = unet.forward(x, ts, cache).to_vector();
      ASSERT_EQ(ref.size(), split.size());
      double max_ref = 0, max_diff = 0;
      for (size_t i = 0; i < ref.size(); ++i) {
        max_ref = std::max(max_ref, double(std::fabs(ref[i])));
        max_diff = std::max(max_diff, double(std::fabs(ref[i] - split[i])));
      }
      EXPECT_GT(max_ref, 1e-3);
      EXPECT_LE(max_diff, 1e-5 * max_ref) << "scale " << scale << " t " << t;
    }
  }
}

// precompute_global (no autograd) reads each FiLM weight's global half in place instead of
// copying it out with narrow: its global terms are linear() on narrow's copy bit for bit, at
// batch 1 (a single-row product) and 3, with FiLM scale and without. The cache's blocks are in
// down, mid, up order, each level's two residual blocks in turn.
TEST(Unet1d, FilmSplitInPlaceEqualsNarrowedLinear) {
  for (bool scale : {true, false})
    for (int64_t batch : {1, 3}) {
      Generator gen(7);
      auto o = small_options();
      o.cond_predict_scale = scale;
      nn::ConditionalUnet1D unet(o, gen);
      const Tensor g = randn({batch, 6}, gen);
      const auto cache = unet.precompute_global(g);
      std::map<std::string, Tensor> params;
      for (const auto& [name, p] : unet.named_parameters()) params[name] = p;
      std::vector<std::string> blocks;
      for (const char* part : {"down_modules", "up_modules"}) {
        const size_t levels = std::string(part) == "down_modules" ? o.down_dims.size() : o.down_dims.size() - 1;
        for (size_t l = 0; l < levels; ++l)
          for (int r = 0; r < 2; ++r) blocks.push_back(std::string(part) + "." + std::to_string(l) + "." + std::to_string(r));
        if (std::string(part) == "down_modules")
          for (int m = 0; m < 2; ++m) blocks.push_back("mid_modules." + std::to_string(m));
      }
      ASSERT_EQ(cache.blocks.size(), blocks.size());
      NoGradGuard no_grad;
      const Tensor mg = mish(g);
      const int64_t step = o.diffusion_step_embed_dim;
      for (size_t i = 0; i < blocks.size(); ++i) {
        const Tensor& w = params.at(blocks[i] + ".cond_encoder.1.weight");
        const Tensor& b = params.at(blocks[i] + ".cond_encoder.1.bias");
        const std::vector<float> ref = linear(mg, narrow(w, 1, step, w.dim(1) - step), b).to_vector();
        const std::vector<float> got = cache.blocks[i].global_term.to_vector();
        ASSERT_EQ(ref.size(), got.size()) << blocks[i];
        EXPECT_EQ(std::memcmp(ref.data(), got.data(), ref.size() * sizeof(float)), 0)
            << blocks[i] << " batch " << batch << " scale " << scale;
        EXPECT_GT(*std::max_element(ref.begin(), ref.end()), 0.0f);
      }
    }
}

TEST(Unet1d, FilmSplitErrors) {
  Generator gen(6);
  nn::ConditionalUnet1D unet(small_options(), gen);
  const auto cache = unet.precompute_global(zeros({2, 6}));
  EXPECT_THROW(unet.forward(zeros({3, 8, 2}), from_vector({0.f, 0.f, 0.f}), cache), Error);  // batch 2 cache
  EXPECT_THROW(unet.precompute_global(zeros({2, 5})), Error);
  auto o = small_options();
  o.global_cond_dim = 0;
  nn::ConditionalUnet1D plain(o, gen);
  EXPECT_THROW(plain.precompute_global(zeros({1, 1})), Error);
  auto other_opts = small_options();
  other_opts.down_dims = {8, 16};
  nn::ConditionalUnet1D other(other_opts, gen);
  EXPECT_THROW(other.forward(zeros({2, 8, 2}), from_vector({0.f, 0.f}), cache), Error);  // other model's cache
}
