// Core ops against PyTorch 1.13 (fixtures from scripts/golden/core.py): fused attention, spatial
// softmax (robomimic's formula), activations and losses, forward and gradients of sum(y * gy).
// Tolerance (float32): |ours - torch| <= 1e-5 + 1e-4 |torch|.
#include <gtest/gtest.h>

#include <functional>

#include "ipress/core/ops.h"
#include "support/golden.h"

using namespace ipress;
using golden::all_close;
using golden::tensor;

namespace {
constexpr double kRtol = 1e-4, kAtol = 1e-5;
}

TEST(GoldenOps, ScaledDotProductAttention) {
  const auto f = golden::load_fixture("core_attention.safetensors");
  Tensor q = tensor(f, "sdpa.q").set_requires_grad(), k = tensor(f, "sdpa.k").set_requires_grad(),
         v = tensor(f, "sdpa.v").set_requires_grad();
  Tensor y = scaled_dot_product_attention(q, k, v);
  EXPECT_TRUE(all_close(y, tensor(f, "sdpa.y"), kRtol, kAtol));
  sum(mul(y, tensor(f, "sdpa.gy"))).backward();
  EXPECT_TRUE(all_close(q.grad(), tensor(f, "sdpa.grad.q"), kRtol, kAtol));
  EXPECT_TRUE(all_close(k.grad(), tensor(f, "sdpa.grad.k"), kRtol, kAtol));
  EXPECT_TRUE(all_close(v.grad(), tensor(f, "sdpa.grad.v"), kRtol, kAtol));
}

TEST(GoldenOps, SpatialSoftmax) {
  const auto f = golden::load_fixture("core_attention.safetensors");
  Tensor x = tensor(f, "spatial_softmax.x").set_requires_grad();
  Tensor y = spatial_softmax(x);
  EXPECT_TRUE(all_close(y, tensor(f, "spatial_softmax.y"), kRtol, kAtol));
  sum(mul(y, tensor(f, "spatial_softmax.gy"))).backward();
  EXPECT_TRUE(all_close(x.grad(), tensor(f, "spatial_softmax.grad.x"), kRtol, kAtol));
}

TEST(GoldenOps, Activations) {
  const auto f = golden::load_fixture("core_pointwise.safetensors");
  const std::vector<std::pair<std::string, std::function<Tensor(const Tensor&)>>> ops = {
      {"gelu", [](const Tensor& x) { return gelu(x); }},
      {"mish", [](const Tensor& x) { return mish(x); }},
      {"silu", [](const Tensor& x) { return silu(x); }},
      {"relu", [](const Tensor& x) { return relu(x); }},
      {"sigmoid", [](const Tensor& x) { return sigmoid(x); }},
      {"tanh", [](const Tensor& x) { return ipress::tanh(x); }},
  };
  for (const auto& [name, op] : ops) {
    Tensor x = tensor(f, name + ".x").set_requires_grad();
    Tensor y = op(x);
    EXPECT_TRUE(all_close(y, tensor(f, name + ".y"), kRtol, kAtol)) << name;
    sum(mul(y, tensor(f, name + ".gy"))).backward();
    EXPECT_TRUE(all_close(x.grad(), tensor(f, name + ".grad.x"), kRtol, kAtol)) << name;
  }
}

TEST(GoldenOps, Losses) {
  const auto f = golden::load_fixture("core_pointwise.safetensors");
  auto check = [&](const std::string& c, const Tensor& input, const Tensor& loss) {
    // (scripts/golden/safetensors_io.py stores 0-d tensors with shape (1), via np.ascontiguousarray)
    EXPECT_TRUE(all_close(reshape(loss, {1}), tensor(f, c + ".y"), kRtol, kAtol)) << c;
    mul(loss, tensor(f, c + ".gy")).backward();
    const std::string grad_name = c == "mse" ? ".grad.pred" : ".grad.logits";
    EXPECT_TRUE(all_close(input.grad(), tensor(f, c + grad_name), kRtol, kAtol)) << c;
  };
  {
    Tensor pred = tensor(f, "mse.pred").set_requires_grad();
    check("mse", pred, mse_loss(pred, tensor(f, "mse.target")));
  }
  const std::vector<int64_t> targets = f.get_i64("ce.targets");
  {
    Tensor logits = tensor(f, "ce.logits").set_requires_grad();
    check("ce", logits, cross_entropy(logits, targets));
  }
  {
    Tensor logits = tensor(f, "ce_weighted.logits").set_requires_grad();
    check("ce_weighted", logits, cross_entropy(logits, targets, tensor(f, "ce_weighted.w")));
  }
  {
    Tensor logits = tensor(f, "bce.logits").set_requires_grad();
    check("bce", logits, bce_with_logits(logits, tensor(f, "bce.target")));
  }
  {
    Tensor logits = tensor(f, "bce_pos.logits").set_requires_grad();
    check("bce_pos", logits, bce_with_logits(logits, tensor(f, "bce_pos.target"), tensor(f, "bce_pos.pw")));
  }
}
