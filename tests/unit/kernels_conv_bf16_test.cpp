// conv1d with bfloat16 weights packed once (kernels::conv1d_forward_bf16, nn::Conv1d's
// prepare_bf16_inference): against the naive conv1d run on the weight and input rounded to
// bfloat16 (test::bf16_round, bit by bit), over strides, padding, dilation, batch and every
// output length 1..16; thread-count independence; which shapes and modes take it; the batch-1
// U-Net's error against float32 at the inference tolerance stated in README.
#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/base/threads.h"
#include "ipress/core/autograd.h"
#include "ipress/core/ops.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/gemm.h"
#include "ipress/kernels/naive.h"
#include "ipress/nn/conv.h"
#include "ipress/nn/unet1d.h"
#include "unit/kernels_test_util.h"

namespace ipress::kernels {
namespace {
using test::all_close;
using test::random_vec;
using test::rounded;

struct Case {
  int64_t n, c_in, l, c_out, k, stride, pad, dil;
};

void run_case(const Case& c, uint64_t seed, bool with_bias) {
  Conv1dShape s{c.n, c.c_in, c.l, c.c_out, c.k};
  s.stride = c.stride;
  s.pad = c.pad;
  s.dil = c.dil;
  ASSERT_TRUE(conv1d_bf16_covers(s)) << s.out_l();
  const auto x = random_vec(c.n * c.c_in * c.l, seed), w = random_vec(c.c_out * c.c_in * c.k, seed + 1);
  const auto b = random_vec(c.c_out, seed + 2);
  const Bf16ConvWeights packed = pack_conv1d_weights_bf16(c.c_out, c.c_in, c.k, w.data());
  std::vector<float> y(static_cast<size_t>(c.n * c.c_out * s.out_l()), 7.0f), ref(y.size());
  conv1d_forward_bf16(s, x.data(), packed, with_bias ? b.data() : nullptr, y.data());
  const auto xr = rounded(x), wr = rounded(w);
  conv1d_forward_naive(s, xr.data(), wr.data(), with_bias ? b.data() : nullptr, ref.data());
  // float32 sums of exact bfloat16 products against the naive double sums: float rounding only
  EXPECT_TRUE(all_close(y, ref, 1e-5, 1e-5, 1.0)) << "n " << c.n << " cin " << c.c_in << " l " << c.l << " cout "
                                                  << c.c_out << " k " << c.k << " stride " << c.stride;
}

TEST(KernelsConvBf16, MatchesNaiveOnRoundedWeightsAndInputs) {
  if (!bf16_matmul_available()) GTEST_SKIP() << "this build has no AVX512_BF16";
  uint64_t seed = 1;
  for (int64_t l = 1; l <= 16; ++l) run_case({1, 7, l, 5, 1, 1, 0, 1}, seed++, l % 2 == 0);
  const Case cases[] = {{1, 3, 16, 64, 5, 1, 2, 1},    {1, 64, 16, 128, 5, 1, 2, 1}, {2, 33, 8, 17, 3, 2, 1, 1},
                        {1, 256, 4, 256, 5, 1, 2, 1},  {3, 5, 12, 9, 3, 1, 2, 2},    {1, 130, 16, 70, 3, 2, 1, 1},
                        {1, 512, 8, 1024, 5, 1, 2, 1}, {1, 1, 16, 1, 1, 1, 0, 1}};
  for (const Case& c : cases) {
    run_case(c, seed++, true);
    run_case(c, seed++, false);
  }
}

TEST(KernelsConvBf16, ThreadCountsGiveIdenticalResults) {
  if (!bf16_matmul_available()) GTEST_SKIP() << "this build has no AVX512_BF16";
  Conv1dShape s{1, 512, 16, 1000, 5};
  s.pad = 2;
  const auto x = random_vec(512 * 16, 5), w = random_vec(1000 * 512 * 5, 6), b = random_vec(1000, 7);
  const Bf16ConvWeights packed = pack_conv1d_weights_bf16(1000, 512, 5, w.data());
  std::vector<float> one(1000 * 16), two(1000 * 16);
  {
    const ThreadCountScope t(1);
    conv1d_forward_bf16(s, x.data(), packed, b.data(), one.data());
  }
  {
    const ThreadCountScope t(2);
    conv1d_forward_bf16(s, x.data(), packed, b.data(), two.data());
  }
  EXPECT_EQ(one, two);
}

TEST(KernelsConvBf16, CoversAtMostSixteenPositionsAndChecksTheWeight) {
  if (!bf16_matmul_available()) GTEST_SKIP() << "this build has no AVX512_BF16";
  Conv1dShape s{1, 4, 17, 3, 1};
  EXPECT_FALSE(conv1d_bf16_covers(s));
  const auto w = random_vec(3 * 4, 1);
  const Bf16ConvWeights packed = pack_conv1d_weights_bf16(3, 4, 1, w.data());
  EXPECT_EQ(packed.depth_padded, 32);
  std::vector<float> x(4 * 17), y(3 * 17);
  EXPECT_THROW(conv1d_forward_bf16(s, x.data(), packed, nullptr, y.data()), Error);
  s.l = 16;
  s.c_in = 5;  // not the packed weight's
  EXPECT_THROW(conv1d_forward_bf16(s, x.data(), packed, nullptr, y.data()), Error);
  EXPECT_THROW(pack_conv1d_weights_bf16(0, 4, 1, w.data()), Error);
  // ops: a shape the kernel does not take comes back undefined (the layer then runs float32)
  const Tensor x17 = zeros({1, 4, 17});
  EXPECT_FALSE(conv1d_bf16_weights(x17, packed, Tensor()).defined());
  EXPECT_THROW(conv1d_bf16_weights(zeros({1, 5, 8}), packed, Tensor()), Error);
}

// nn::Conv1d reads the packed copy only without autograd, at kMedium, when prepared.
TEST(KernelsConvBf16, LayerUsesTheCopyOnlyForMediumInference) {
  if (!bf16_matmul_available()) GTEST_SKIP() << "this build has no AVX512_BF16";
  Generator gen(3);
  nn::Conv1d conv({64, 32, 5, 1, 2}, gen);
  const Tensor x = randn({1, 64, 8}, gen);
  std::vector<float> f32;
  {
    NoGradGuard ng;
    f32 = conv.forward(x).to_vector();
  }
  conv.prepare_bf16_inference();
  ASSERT_TRUE(conv.bf16_inference_prepared());
  const MatmulPrecisionScope medium(MatmulPrecision::kMedium);
  std::vector<float> with_copy, with_grad;
  {
    NoGradGuard ng;
    with_copy = conv.forward(x).to_vector();
  }
  with_grad = conv.forward(x).to_vector();  // autograd on: the float32 weight (few columns stay float32)
  EXPECT_EQ(with_grad, f32);
  EXPECT_NE(with_copy, f32);
  EXPECT_TRUE(all_close(with_copy, f32, 0.0, 2e-2));
  // after a change of the weight the copy is stale until prepared again
  {
    NoGradGuard ng;
    conv.weight.copy_(mul(conv.weight, 2.0f));
    conv.prepare_bf16_inference();
    const std::vector<float> doubled = conv.forward(x).to_vector();
    conv.drop_bf16_inference();
    EXPECT_FALSE(conv.bf16_inference_prepared());
    EXPECT_NE(doubled, with_copy);
  }
}

// The batch-1 quick U-Net (8 DDIM-like passes' worth of one forward) with every Conv1d on
// bfloat16 weights: within 2 % of the float32 output's scale (README's inference tolerance).
TEST(KernelsConvBf16, Batch1UnetStaysWithinTheStatedTolerance) {
  if (!bf16_matmul_available()) GTEST_SKIP() << "this build has no AVX512_BF16";
  Generator gen(4);
  nn::Unet1dOptions o;
  o.input_dim = 3;
  o.global_cond_dim = 64;
  o.down_dims = {64, 128, 256};
  nn::ConditionalUnet1D unet(o, gen);
  unet.eval();
  const Tensor x = randn({1, 16, 3}, gen), t = full({1}, 42.0f), cond = randn({1, 64}, gen);
  NoGradGuard ng;
  const std::vector<float> f32 = unet.forward(x, t, cond).to_vector();
  EXPECT_GT(nn::prepare_bf16_inference(unet), 10);
  const MatmulPrecisionScope medium(MatmulPrecision::kMedium);
  const std::vector<float> bf16 = unet.forward(x, t, cond).to_vector();
  EXPECT_NE(bf16, f32);
  EXPECT_TRUE(all_close(bf16, f32, 0.0, 2e-2));
}

}  // namespace
}  // namespace ipress::kernels
