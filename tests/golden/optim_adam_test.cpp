// Adam / AdamW against 20-step PyTorch 1.13 trajectories on Sequential(Linear(4,8), Tanh,
// Linear(8,3)) with MSE (fixture core_optim.safetensors from scripts/golden/core.py), for the
// default betas and for betas (0.95, 0.999) with weight decay 0.1.
//  1. Optimiser alone: PyTorch's gradient of every step fed in -> parameters after each step
//     within 1e-6 + 1e-5 |torch| (only float32 rounding differs).
//  2. End to end (our layers, ops, autograd and optimiser): losses and parameters of all 20
//     steps within 1e-5 + 1e-4 |torch|.
#include <gtest/gtest.h>

#include <cstring>
#include <memory>

#include "ipress/base/rng.h"
#include "ipress/core/ops.h"
#include "ipress/nn/activation.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/sequential.h"
#include "ipress/optim/adam.h"
#include "support/golden.h"

using namespace ipress;
using golden::all_close;
using golden::tensor;

namespace {

const char* kCases[] = {"adam_default", "adam_wd", "adamw_default", "adamw_wd"};

std::shared_ptr<nn::Sequential> make_mlp(const io::SafetensorsFile& f) {
  Generator gen(0);
  auto mlp = std::make_shared<nn::Sequential>();
  mlp->push_back(std::make_shared<nn::Linear>(4, 8, gen));
  mlp->push_back(std::make_shared<nn::Tanh>());
  mlp->push_back(std::make_shared<nn::Linear>(8, 3, gen));
  nn::NamedTensors init;
  for (const auto& kv : mlp->state_dict()) init.emplace_back(kv.first, tensor(f, "init." + kv.first));
  mlp->load_state_dict(init);
  return mlp;
}

std::unique_ptr<optim::Adam> make_optimizer(const std::string& c, const io::SafetensorsFile& f,
                                            std::vector<Tensor> params) {
  const auto raw = f.at(c + ".config");
  double d[5];
  std::memcpy(d, raw.bytes.data(), sizeof d);  // exact doubles
  if (c.rfind("adamw", 0) == 0)
    return std::make_unique<optim::AdamW>(std::move(params), optim::AdamWOptions{d[0], d[1], d[2], d[3], d[4]});
  return std::make_unique<optim::Adam>(std::move(params), optim::AdamOptions{d[0], d[1], d[2], d[3], d[4], false});
}

}  // namespace

TEST(GoldenAdam, OptimiserAloneWithTorchGradients) {
  const auto f = golden::load_fixture("core_optim.safetensors");
  for (const std::string c : kCases) {
    auto mlp = make_mlp(f);
    auto opt = make_optimizer(c, f, mlp->parameters());
    for (int step = 1; step <= 20; ++step) {
      const std::string s = c + ".step" + std::to_string(step);
      for (auto& kv : mlp->named_parameters()) kv.second.set_grad(tensor(f, s + ".grad." + kv.first));
      opt->step();
      for (const auto& kv : mlp->named_parameters())
        ASSERT_TRUE(all_close(kv.second, tensor(f, s + ".param." + kv.first), 1e-5, 1e-6)) << s << " " << kv.first;
    }
    EXPECT_EQ(opt->steps(), std::vector<int64_t>(4, 20));
  }
}

TEST(GoldenAdam, TwentyStepTrajectoryEndToEnd) {
  const auto f = golden::load_fixture("core_optim.safetensors");
  const Tensor x = tensor(f, "x"), target = tensor(f, "target");
  for (const std::string c : kCases) {
    auto mlp = make_mlp(f);
    auto opt = make_optimizer(c, f, mlp->parameters());
    for (int step = 1; step <= 20; ++step) {
      const std::string s = c + ".step" + std::to_string(step);
      opt->zero_grad();
      Tensor loss = mse_loss(mlp->forward(x), target);
      loss.backward();
      ASSERT_TRUE(all_close(reshape(loss, {1}), tensor(f, s + ".loss"), 1e-4, 1e-5)) << s;
      opt->step();
      for (const auto& kv : mlp->named_parameters())
        ASSERT_TRUE(all_close(kv.second, tensor(f, s + ".param." + kv.first), 1e-4, 1e-5)) << s << " " << kv.first;
    }
  }
}

TEST(GoldenAdam, DecoupledAndCoupledDecayDiffer) {
  // Guards against the two modes silently collapsing: same gradients, different updates.
  std::vector<float> pa = {1.f, -2.f}, pb = pa, g = {0.5f, 0.5f}, m1(2), v1(2), m2(2), v2(2);
  optim::AdamOptions coupled{0.1, 0.9, 0.999, 1e-8, 0.5, false}, decoupled = coupled;
  decoupled.decoupled_weight_decay = true;
  optim::adam_update(pa.data(), g.data(), m1.data(), v1.data(), 2, 1, coupled);
  optim::adam_update(pb.data(), g.data(), m2.data(), v2.data(), 2, 1, decoupled);
  // Step 1, closed form. Coupled: g' = g + wd p; m/(sqrt(v)) = sign(g') -> p - lr*sign(g').
  EXPECT_NEAR(pa[0], 1.f - 0.1f, 1e-6);    // g' = 0.5 + 0.5 = 1 > 0
  EXPECT_NEAR(pa[1], -2.f + 0.1f, 1e-6);   // g' = 0.5 - 1 = -0.5 < 0
  // Decoupled: p (1 - lr wd) - lr sign(g).
  EXPECT_NEAR(pb[0], 1.f * 0.95f - 0.1f, 1e-6);
  EXPECT_NEAR(pb[1], -2.f * 0.95f - 0.1f, 1e-6);
}
