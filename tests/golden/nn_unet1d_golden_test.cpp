// ConditionalUnet1D against the PyTorch module of scripts/golden/diffusion.py (Diffusion Policy's
// structure and parameter names; input 3, global cond 10, step embed 16, down dims (8,16,32),
// kernel 5, 8 groups, FiLM scale): the fixture's state_dict loads strictly under DP's names, and
// forward output plus the gradients of sum(y * gy) w.r.t. sample, global_cond and every parameter
// match with |ours - torch| <= 1e-5 + 1e-4 |torch| (float32; GCC's FMA contraction and the order
// of sums differ from PyTorch's). Gradients get atol 1e-4 (they are sums over up to 8x64 terms).
#include <gtest/gtest.h>

#include "ipress/core/ops.h"
#include "ipress/nn/unet1d.h"
#include "support/golden.h"

using namespace ipress;
using golden::all_close;
using golden::tensor;

TEST(GoldenUnet1d, ForwardBackwardMatchPyTorch) {
  const auto f = golden::load_fixture("diffusion_unet1d.safetensors");
  const auto c = f.get_i64("config");  // input, global, dsed, down dims x3, kernel, groups
  nn::Unet1dOptions o;
  o.input_dim = c[0];
  o.global_cond_dim = c[1];
  o.diffusion_step_embed_dim = c[2];
  o.down_dims = {c[3], c[4], c[5]};
  o.kernel_size = c[6];
  o.n_groups = c[7];
  Generator gen(0);
  nn::ConditionalUnet1D unet(o, gen);
  EXPECT_EQ(unet.num_parameters(), f.get_i64("param_count")[0]);

  nn::NamedTensors state;
  for (const auto& name : f.names())
    if (name.rfind("param.", 0) == 0) state.emplace_back(name.substr(6), tensor(f, name));
  unet.load_state_dict(state);  // strict: every DP name present, none extra

  Tensor sample = tensor(f, "sample").set_requires_grad();
  Tensor gc = tensor(f, "global_cond").set_requires_grad();
  Tensor y = unet.forward(sample, tensor(f, "timesteps"), gc);
  EXPECT_TRUE(all_close(y, tensor(f, "y"), 1e-4, 1e-5)) << "forward";
  sum(mul(y, tensor(f, "gy"))).backward();
  EXPECT_TRUE(all_close(sample.grad(), tensor(f, "grad.sample"), 1e-4, 1e-4)) << "grad sample";
  EXPECT_TRUE(all_close(gc.grad(), tensor(f, "grad.global_cond"), 1e-4, 1e-4)) << "grad global_cond";
  for (const auto& kv : unet.named_parameters())
    EXPECT_TRUE(all_close(kv.second.grad(), tensor(f, "grad." + kv.first), 1e-4, 1e-4)) << "grad " << kv.first;
}
