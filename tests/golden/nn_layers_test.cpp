// nn layers against PyTorch 1.13 (fixtures from scripts/golden/core.py): forward outputs and the
// gradients of sum(y * gy) w.r.t. the input and every parameter.
// Tolerance (float32): |ours - torch| <= 1e-5 + 1e-4 |torch|.
#include <gtest/gtest.h>

#include "ipress/base/rng.h"
#include "ipress/core/ops.h"
#include "ipress/nn/attention.h"
#include "ipress/nn/conv.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/norm.h"
#include "support/golden.h"

using namespace ipress;
using golden::all_close;
using golden::tensor;

namespace {

constexpr double kRtol = 1e-4, kAtol = 1e-5;

// Loads weight/bias of `c` into the layer, runs forward and backward, compares everything.
void check_layer(nn::UnaryModule& layer, const io::SafetensorsFile& f, const std::string& c) {
  nn::NamedTensors state;
  for (const auto& kv : layer.state_dict()) state.emplace_back(kv.first, tensor(f, c + "." + kv.first));
  layer.load_state_dict(state);
  Tensor x = tensor(f, c + ".x").set_requires_grad();
  Tensor y = layer.forward(x);
  EXPECT_TRUE(all_close(y, tensor(f, c + ".y"), kRtol, kAtol)) << c << " forward";
  sum(mul(y, tensor(f, c + ".gy"))).backward();
  EXPECT_TRUE(all_close(x.grad(), tensor(f, c + ".grad.x"), kRtol, kAtol)) << c << " grad x";
  for (const auto& kv : layer.named_parameters())
    EXPECT_TRUE(all_close(kv.second.grad(), tensor(f, c + ".grad." + kv.first), kRtol, kAtol))
        << c << " grad " << kv.first;
}

}  // namespace

TEST(GoldenLayers, Conv2d) {
  const auto f = golden::load_fixture("core_conv.safetensors");
  Generator gen(0);
  for (const char* c : {"conv2d_plain", "conv2d_strided", "conv2d_dilated", "conv2d_pointwise"}) {
    const auto k = f.get_i64(std::string(c) + ".config");  // kh kw sh sw ph pw dh dw
    nn::Conv2d conv({3, 4, {k[0], k[1]}, {k[2], k[3]}, {k[4], k[5]}, {k[6], k[7]}}, gen);
    check_layer(conv, f, c);
  }
}

TEST(GoldenLayers, Conv1d) {
  const auto f = golden::load_fixture("core_conv.safetensors");
  Generator gen(0);
  for (const char* c : {"conv1d_plain", "conv1d_same", "conv1d_strided", "conv1d_dilated"}) {
    const auto k = f.get_i64(std::string(c) + ".config");  // kernel stride padding dilation
    nn::Conv1d conv({3, 4, k[0], k[1], k[2], k[3]}, gen);
    check_layer(conv, f, c);
  }
}

TEST(GoldenLayers, ConvTranspose1d) {
  const auto f = golden::load_fixture("core_conv.safetensors");
  Generator gen(0);
  for (const char* c : {"convt1d_plain", "convt1d_upsample", "convt1d_outpad", "convt1d_dilated"}) {
    const auto k = f.get_i64(std::string(c) + ".config");  // kernel stride padding output_padding dilation
    nn::ConvTranspose1d conv({3, 4, k[0], k[1], k[2], k[3], k[4]}, gen);
    check_layer(conv, f, c);
  }
}

TEST(GoldenLayers, Linear) {
  const auto f = golden::load_fixture("core_conv.safetensors");
  Generator gen(0);
  nn::Linear lin(5, 4, gen);
  check_layer(lin, f, "linear");
}

TEST(GoldenLayers, BatchNorm2dTrainStepRunningStatsAndEval) {
  const auto f = golden::load_fixture("core_norm.safetensors");
  nn::BatchNorm2d bn(3);
  bn.load_state_dict({{"weight", tensor(f, "bn.weight")},
                      {"bias", tensor(f, "bn.bias")},
                      {"running_mean", tensor(f, "bn.running_mean_before")},
                      {"running_var", tensor(f, "bn.running_var_before")},
                      {"num_batches_tracked", scalar_tensor(0.f)}});
  bn.train();
  Tensor x = tensor(f, "bn.x").set_requires_grad();
  Tensor y = bn.forward(x);
  EXPECT_TRUE(all_close(y, tensor(f, "bn.y"), kRtol, kAtol));
  sum(mul(y, tensor(f, "bn.gy"))).backward();
  EXPECT_TRUE(all_close(x.grad(), tensor(f, "bn.grad.x"), kRtol, kAtol));
  EXPECT_TRUE(all_close(bn.weight.grad(), tensor(f, "bn.grad.weight"), kRtol, kAtol));
  EXPECT_TRUE(all_close(bn.bias.grad(), tensor(f, "bn.grad.bias"), kRtol, kAtol));
  // Running statistics after one step (momentum 0.1, unbiased variance), counter incremented.
  EXPECT_TRUE(all_close(bn.running_mean, tensor(f, "bn.running_mean_after"), kRtol, kAtol));
  EXPECT_TRUE(all_close(bn.running_var, tensor(f, "bn.running_var_after"), kRtol, kAtol));
  EXPECT_EQ(bn.num_batches_tracked.item(), 1.f);
  bn.eval();
  EXPECT_TRUE(all_close(bn.forward(tensor(f, "bn.x_eval")), tensor(f, "bn.y_eval"), kRtol, kAtol));
  EXPECT_EQ(bn.num_batches_tracked.item(), 1.f);
}

TEST(GoldenLayers, GroupNormAndLayerNorm) {
  const auto f = golden::load_fixture("core_norm.safetensors");
  nn::GroupNorm gn(3, 6);
  check_layer(gn, f, "gn");
  nn::LayerNorm ln(8);
  check_layer(ln, f, "ln");
}

TEST(GoldenLayers, MultiheadAttentionSelfAndCross) {
  const auto f = golden::load_fixture("core_attention.safetensors");
  Generator gen(0);
  nn::MultiheadAttention mha({8, 2, true, true}, gen);
  for (const std::string c : {"mha_self", "mha_cross"}) {
    mha.load_state_dict({{"in_proj_weight", tensor(f, c + ".in_proj_weight")},
                         {"in_proj_bias", tensor(f, c + ".in_proj_bias")},
                         {"out_proj.weight", tensor(f, c + ".out_proj_weight")},
                         {"out_proj.bias", tensor(f, c + ".out_proj_bias")}});
    mha.zero_grad();
    Tensor q, kv, y;
    if (c == "mha_self") {
      q = tensor(f, c + ".x").set_requires_grad();
      y = mha.forward(q);
    } else {
      q = tensor(f, c + ".q").set_requires_grad();
      kv = tensor(f, c + ".kv").set_requires_grad();
      y = mha.forward(q, kv, kv);
    }
    EXPECT_TRUE(all_close(y, tensor(f, c + ".y"), kRtol, kAtol)) << c;
    sum(mul(y, tensor(f, c + ".gy"))).backward();
    EXPECT_TRUE(all_close(q.grad(), tensor(f, c + (c == "mha_self" ? ".grad.x" : ".grad.q")), kRtol, kAtol)) << c;
    if (kv.defined()) {
      EXPECT_TRUE(all_close(kv.grad(), tensor(f, c + ".grad.kv"), kRtol, kAtol)) << c;
    }
    EXPECT_TRUE(all_close(mha.in_proj_weight.grad(), tensor(f, c + ".grad.in_proj_weight"), kRtol, kAtol)) << c;
    EXPECT_TRUE(all_close(mha.in_proj_bias.grad(), tensor(f, c + ".grad.in_proj_bias"), kRtol, kAtol)) << c;
    EXPECT_TRUE(all_close(mha.out_proj->weight.grad(), tensor(f, c + ".grad.out_proj_weight"), kRtol, kAtol)) << c;
    EXPECT_TRUE(all_close(mha.out_proj->bias.grad(), tensor(f, c + ".grad.out_proj_bias"), kRtol, kAtol)) << c;
  }
}

TEST(GoldenLayers, MultiheadAttentionSequenceFirstMatchesBatchFirst) {
  const auto f = golden::load_fixture("core_attention.safetensors");
  Generator gen(0);
  nn::MultiheadAttention mha({8, 2, true, false}, gen);
  mha.load_state_dict({{"in_proj_weight", tensor(f, "mha_self.in_proj_weight")},
                       {"in_proj_bias", tensor(f, "mha_self.in_proj_bias")},
                       {"out_proj.weight", tensor(f, "mha_self.out_proj_weight")},
                       {"out_proj.bias", tensor(f, "mha_self.out_proj_bias")}});
  Tensor y = mha.forward(transpose(tensor(f, "mha_self.x"), 0, 1));  // (L,N,E)
  EXPECT_TRUE(all_close(transpose(y, 0, 1), tensor(f, "mha_self.y"), kRtol, kAtol));
}
