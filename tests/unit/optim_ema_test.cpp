// EmaModel against Diffusion Policy's EMAModel: decay schedule in closed form (and the values
// quoted in shared/reference/diffusion-policy.md), the averaging rule, BatchNorm/frozen
// parameters copied, buffers left alone unless copy_buffers.
#include "ipress/optim/ema.h"

#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"
#include "ipress/nn/linear.h"
#include "ipress/nn/norm.h"
#include "ipress/nn/sequential.h"

using namespace ipress;

namespace {

std::shared_ptr<nn::Sequential> make_model(uint64_t seed) {
  Generator gen(seed);
  auto m = std::make_shared<nn::Sequential>();
  m->push_back(std::make_shared<nn::Linear>(3, 2, gen));
  m->push_back(std::make_shared<nn::BatchNorm2d>(2));
  return m;
}

void set_all(const nn::NamedTensors& ts, float v) {
  for (const auto& kv : ts) {
    Tensor t = kv.second;
    t.fill_(v);
  }
}

}  // namespace

TEST(Ema, DecayScheduleClosedForm) {
  auto m = make_model(1);
  optim::EmaModel ema(*m);
  EXPECT_EQ(ema.decay(0), 0.0);  // first update
  EXPECT_EQ(ema.decay(1), 0.0);  // n = 0
  for (int64_t k = 2; k < 50; ++k) EXPECT_DOUBLE_EQ(ema.decay(k), 1 - std::pow(double(k), -0.75)) << k;
  // The reference's table (n = k - 1).
  EXPECT_NEAR(ema.decay(11), 0.834, 5e-4);
  EXPECT_NEAR(ema.decay(101), 0.9686, 5e-5);
  EXPECT_NEAR(ema.decay(1001), 0.99438, 5e-6);
  EXPECT_NEAR(ema.decay(10001), 0.9990, 5e-5);
  EXPECT_DOUBLE_EQ(ema.decay(300000), 0.9999);  // clamped at max_value
  optim::EmaModel delayed(*m, {10});
  EXPECT_EQ(delayed.decay(11), 0.0);
  EXPECT_DOUBLE_EQ(delayed.decay(12), 1 - std::pow(2.0, -0.75));
}

TEST(Ema, AveragesTrainableCopiesBatchNormAndLeavesBuffers) {
  auto model = make_model(1), averaged = make_model(2);
  averaged->load_state_dict(model->state_dict());
  optim::EmaModel ema(*averaged);
  auto& lin = static_cast<nn::Linear&>((*model)[0]);
  auto& bn = static_cast<nn::BatchNorm2d&>((*model)[1]);
  auto& ema_lin = static_cast<nn::Linear&>((*averaged)[0]);
  auto& ema_bn = static_cast<nn::BatchNorm2d&>((*averaged)[1]);
  lin.bias.set_requires_grad(false);  // frozen: copied

  // Updates 1 and 2 use decay 0: the average becomes the model.
  set_all(model->state_dict(), 1.f);
  ema.step(*model);
  set_all(model->state_dict(), 2.f);
  ema.step(*model);
  EXPECT_EQ(ema.last_decay(), 0.0);
  for (float v : ema_lin.weight.to_vector()) EXPECT_EQ(v, 2.f);
  // Update 3: decay d = 1 - 2^-0.75 for trainable parameters.
  set_all(model->state_dict(), 5.f);
  ema.step(*model);
  const double d = 1 - std::pow(2.0, -0.75);
  EXPECT_DOUBLE_EQ(ema.last_decay(), d);
  EXPECT_EQ(ema.optimization_step(), 3);
  for (float v : ema_lin.weight.to_vector()) EXPECT_NEAR(v, d * 2 + (1 - d) * 5, 1e-6);
  for (float v : ema_lin.bias.to_vector()) EXPECT_EQ(v, 5.f);    // frozen -> copied
  for (float v : ema_bn.weight.to_vector()) EXPECT_EQ(v, 5.f);   // BatchNorm -> copied
  for (float v : ema_bn.running_mean.to_vector()) EXPECT_EQ(v, 0.f);  // buffers never updated
  (void)bn;

  optim::EmaModel copying(*averaged, {0, 1.0, 0.75, 0.0, 0.9999, true});
  copying.step(*model);
  for (float v : ema_bn.running_mean.to_vector()) EXPECT_EQ(v, 5.f);
}

TEST(Ema, RejectsDifferentArchitectures) {
  auto model = make_model(1);
  Generator gen(3);
  nn::Sequential other{std::make_shared<nn::Linear>(3, 4, gen), std::make_shared<nn::BatchNorm2d>(4)};
  optim::EmaModel ema(other);
  EXPECT_THROW(ema.step(*model), Error);
}
